//! The draws of a sweep: one plant variant per draw from a `[sweep]` range set, each from its own
//! random stream seeded by (sweep seed, draw index), so that a draw is the same whatever the
//! thread count and whichever other draws are made.

use funnelrt_plant::noise::GaussianNoise;
use funnelrt_shared::scenario::Disturbance;
use funnelrt_shared::sweep::{FalsifyDisturbanceRange, SweepRanges};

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
    /// Control rate (Hz), one of [`RATE_GRID_HZ`] (each equally likely).
    pub rate_hz: f64,
    /// The step or pulse added on any coordinate, when the range set has a
    /// `falsify_disturbance`.
    pub added: Option<AddedDisturbance>,
}

/// A falsification draw's added disturbance: a step, or a pulse (the step switched off again).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AddedDisturbance {
    /// The coordinate, the value and the switch-on time.
    pub step: Disturbance,
    /// A pulse's switch-off time (s); `None` for a step.
    pub t_end: Option<f64>,
}

impl AddedDisturbance {
    /// As the plant's constant disturbances: the step, and for a pulse the opposite step at its
    /// end (the plant sums the disturbances switched on).
    pub fn steps(&self) -> impl Iterator<Item = Disturbance> {
        let off = self.t_end.map(|t_start| Disturbance {
            value: -self.step.value,
            t_start,
            ..self.step
        });
        std::iter::once(self.step).chain(off)
    }
}

/// Share of the funnel's initial radius ε0 inside which a falsification draw puts the initial
/// offset (any direction and length on the five-bar's disk; either sign on the car).
pub const OFFSET_SHARE: f64 = 0.9;

/// The largest velocity noise standard deviation a falsification draw draws.
pub const MAX_V_STD: f64 = 1e-3;

/// The control rates (Hz) a falsification draw draws from: the R10 preferred numbers from 50
/// to 1000 Hz (ten per decade, about 26 % apart). A grid, not a continuum, so that a sweep sets
/// the law up once per rate (fourteen designs) instead of once per draw; the grid's steps are
/// finer than the spread of the lowest admissible rates the certificate compares with.
pub const RATE_GRID_HZ: [f64; 14] = [
    50.0, 63.0, 80.0, 100.0, 125.0, 160.0, 200.0, 250.0, 315.0, 400.0, 500.0, 630.0, 800.0, 1000.0,
];

/// Salt of the falsification stream, so that the plain draw's values stay those of `draw`.
const FALSIFY_SALT: u64 = 0xF415_1F1E_D5EE_D000;

/// Draw `plain` made a falsification draw: its initial offset redrawn inside
/// [`OFFSET_SHARE`]·`eps0`, a velocity noise level, a control rate and, with `added`, a step or
/// pulse on any coordinate drawn, from a second stream of (seed, index) so that the plain
/// values are unchanged.
pub fn falsified(
    mut plain: Draw,
    seed: u64,
    eps0: f64,
    planar: bool,
    added: Option<&FalsifyDisturbanceRange>,
) -> Draw {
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
        rate_hz: RATE_GRID_HZ[grid_index(rng.uniform_open0(), RATE_GRID_HZ.len())],
        added: added.map(|range| {
            let drawn: Vec<usize> = (0..range.amplitudes.len())
                .filter(|&i| range.amplitudes[i] > 0.0)
                .collect();
            let coordinate = drawn[grid_index(rng.uniform_open0(), drawn.len())];
            let amplitude = range.amplitudes[coordinate];
            let value = between(-amplitude, amplitude, rng.uniform_open0());
            let t_start = between(range.t_start[0], range.t_start[1], rng.uniform_open0());
            let pulse = rng.uniform_open0() <= 0.5;
            let width = between(
                range.pulse_width[0],
                range.pulse_width[1],
                rng.uniform_open0(),
            );
            AddedDisturbance {
                step: Disturbance {
                    coordinate,
                    value,
                    t_start,
                },
                t_end: pulse.then_some(t_start + width),
            }
        }),
    });
    plain
}

/// The seed of draw `index`'s stream: SplitMix64's increment times (index + 1) mixed into the
/// sweep seed (the stream's own SplitMix64 seeding decorrelates neighbouring seeds).
fn stream_seed(seed: u64, index: usize) -> u64 {
    seed ^ (index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// The index in 0..`len` that `u` in (0, 1] picks, each equally likely.
fn grid_index(u: f64, len: usize) -> usize {
    ((u * len as f64).ceil() as usize).clamp(1, len) - 1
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
        let pick = grid_index(rng.uniform_open0(), d.coordinates.len());
        Disturbance {
            coordinate: d.coordinates[pick],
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
