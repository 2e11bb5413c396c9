//! The draws of a sweep: one plant variant per draw from a `[sweep]` range set, each from its own
//! random stream seeded by (sweep seed, draw index), so that a draw is the same whatever the
//! thread count and whichever other draws are made.

use funnelrt_plant::noise::GaussianNoise;
use funnelrt_shared::scenario::Disturbance;
use funnelrt_shared::sweep::SweepRanges;

/// One drawn plant variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    /// Index of the draw (0-based).
    pub index: usize,
    /// Drawn absolute values of the swept parameters, in the order of the range set's `params`.
    pub params: Vec<f64>,
    /// The drawn constant disturbance, if the range set has one.
    pub disturbance: Option<Disturbance>,
    /// Initial offset (m): the tip displacement (x, y) for the five-bar, the car position
    /// displacement (dx, 0) for the car.
    pub offset: [f64; 2],
    /// Seed of the plant's sensor noise.
    pub noise_seed: u64,
    /// Size of the model mismatch in [0, 1]: max over the swept parameters of
    /// |value/nominal − 1| / r (1 = at a corner of the range box; 0 without swept parameters).
    pub mismatch: f64,
    /// What a falsification draw draws on top ([`falsified`]); `None` in a plain sweep.
    pub falsified: Option<Falsified>,
}

/// The run settings a falsification draw (`sweep --falsify`) draws on top of a plain draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Falsified {
    /// Standard deviation of the velocity sensor noise, uniform in [0, [`MAX_V_STD`]].
    pub v_std: f64,
    /// Control rate (Hz), a whole number uniform in [`RATE_HZ`].
    pub rate_hz: f64,
}

/// Share of the funnel's initial radius ε0 inside which a falsification draw puts the initial
/// offset (any direction and length on the five-bar's disk; either sign on the car).
pub const OFFSET_SHARE: f64 = 0.9;

/// The largest velocity noise standard deviation a falsification draw draws.
pub const MAX_V_STD: f64 = 1e-3;

/// The control rates (Hz) a falsification draw draws from.
pub const RATE_HZ: [f64; 2] = [50.0, 1000.0];

/// Salt of the falsification stream, so that the plain draw's values stay those of `draw`.
const FALSIFY_SALT: u64 = 0xF415_1F1E_D5EE_D000;

/// Draw `plain` made a falsification draw: its initial offset redrawn inside
/// [`OFFSET_SHARE`]·`eps0` and a velocity noise level and control rate drawn, from a second
/// stream of (seed, index) so that the plain values are unchanged.
pub fn falsified(mut plain: Draw, seed: u64, eps0: f64, planar: bool) -> Draw {
    let mut rng = GaussianNoise::new(stream_seed(seed ^ FALSIFY_SALT, plain.index));
    let reach = OFFSET_SHARE * eps0;
    plain.offset = if planar {
        let radius = reach * rng.uniform_open0().sqrt();
        let (s, c) = (std::f64::consts::TAU * rng.uniform_open0()).sin_cos();
        [radius * c, radius * s]
    } else {
        [between(-reach, reach, rng.uniform_open0()), 0.0]
    };
    plain.falsified = Some(Falsified {
        v_std: between(0.0, MAX_V_STD, rng.uniform_open0()),
        rate_hz: between(RATE_HZ[0], RATE_HZ[1], rng.uniform_open0()).round(),
    });
    plain
}

/// The seed of draw `index`'s stream: SplitMix64's increment times (index + 1) mixed into the
/// sweep seed (the stream's own SplitMix64 seeding decorrelates neighbouring seeds).
fn stream_seed(seed: u64, index: usize) -> u64 {
    seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Uniform in [lo, hi] from `u` in (0, 1].
fn between(lo: f64, hi: f64, u: f64) -> f64 {
    lo + (hi - lo) * u
}

/// Draw `index` of a sweep with `seed` from `ranges`; `planar` says whether the initial offset is
/// a tip displacement in the plane (five-bar) or a car position displacement (car).
pub fn draw(ranges: &SweepRanges, seed: u64, index: usize, planar: bool) -> Draw {
    let mut rng = GaussianNoise::new(stream_seed(seed, index));
    let mut mismatch = 0.0_f64;
    let params = ranges
        .params
        .iter()
        .map(|p| {
            let r = p.relative * (2.0 * rng.uniform_open0() - 1.0);
            if p.relative > 0.0 {
                mismatch = mismatch.max(r.abs() / p.relative);
            }
            p.nominal * (1.0 + r)
        })
        .collect();
    let disturbance = ranges.disturbance.as_ref().map(|d| {
        let pick = (rng.uniform_open0() * d.coordinates.len() as f64).ceil() as usize;
        Disturbance {
            coordinate: d.coordinates[pick.clamp(1, d.coordinates.len()) - 1],
            value: between(-d.amplitude, d.amplitude, rng.uniform_open0()),
            t_start: between(d.t_start[0], d.t_start[1], rng.uniform_open0()),
        }
    });
    let offset = if planar {
        // Uniform on the disk: radius R·sqrt(U), angle 2πU.
        let radius = ranges.initial_offset * rng.uniform_open0().sqrt();
        let (s, c) = (std::f64::consts::TAU * rng.uniform_open0()).sin_cos();
        [radius * c, radius * s]
    } else {
        [
            between(
                -ranges.initial_offset,
                ranges.initial_offset,
                rng.uniform_open0(),
            ),
            0.0,
        ]
    };
    let noise_seed = (rng.uniform_open0() * (1u64 << 53) as f64) as u64;
    Draw {
        index,
        params,
        disturbance,
        offset,
        noise_seed,
        mismatch,
        falsified: None,
    }
}
