//! What the adaptive bias can do to the new output's p, bounded over its whole range
//! (`docs/funnel-feedback.md` §3b, "the bias certified over its range"): with the bias b(t) ∈
//! [0, b_max] and its rate |b′| ≤ b′_max (the filter's bound,
//! [`super::adaptive_bias::filter_rate_bounds`]) the law's p is
//! p_b = p₀ + b (κ′ − λκ) + b′ κ, affine in (b, b′) at every reference row. The sizing (5.1)
//! takes two numbers from p: min_t |p| and R = max_t ‖[c_jᵀ; p̂ᵀ]⁻¹‖₂. This module bounds both
//! over every (b, b′) of the range by interval arithmetic on a grid of cells in b (exact bounds
//! per cell, not samples), so that the funnels sized with them certify (5.2) for every bias the
//! law can produce. Setup only (allocates nothing but returns plain numbers).

use funnelrt_shared::model::Vector;

use super::schedule::NewOutputSchedule;

/// Cells of the grid in b on which the bounds are taken (each cell's bound is exact for the
/// cell, so the number only decides how tight they are).
pub const BIAS_CELLS: usize = 64;

/// The bounds of the sizing's quantities over the bias range.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct BiasRange {
    /// b_max (dimensionless).
    pub max: f64,
    /// b′_max = ω_b b_max / e (1/s).
    pub rate: f64,
    /// b″_max = ω_b² b_max (1 + e⁻²) (1/s²).
    pub acceleration: f64,
    /// A lower bound of |p_b| over every row, b ∈ [0, b_max] and |b′| ≤ b′_max.
    pub p_min: f64,
    /// An upper bound of ‖[c_jᵀ; p̂_bᵀ]⁻¹‖₂ over the same set (dimensionless).
    pub recovery: f64,
    /// The same two at b = b′ = 0 (the unbiased schedule), for comparison.
    pub unbiased: [f64; 2],
}

/// Why the bias range cannot be bounded: p may vanish or turn into the span of the c_j.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "control.adaptive_bias: at t = {t} s the bias range (max = {max}, rate bound {rate:.3} 1/s) \
     may cancel p (lower bound of |p| {p_low:.3e}) or turn it into the c directions (cos {cos:.3}); \
     allowed: a smaller max or bandwidth"
)]
pub struct BiasRangeError {
    /// Time of the row (s).
    pub t: f64,
    /// b_max.
    pub max: f64,
    /// b′_max (1/s).
    pub rate: f64,
    /// The lower bound of |p| there.
    pub p_low: f64,
    /// The upper bound of ‖C p̂‖ there (≥ 1 or undefined: refused).
    pub cos: f64,
}

impl BiasRange {
    /// The bounds along the UNBIASED `schedule` (its κ, κ′, λ, p₀ and directions) for
    /// b ∈ [0, `max`], |b′| ≤ `rate` and the bound `acceleration` on |b″| (reported only: b″
    /// does not enter p).
    ///
    /// Per row, with v = κ′ − λκ and a cell [b_i, b_i + h] of centre b_c,
    /// |p_b| ≥ |p₀ + b_c v| − (h/2)|v| − b′_max |κ| and ‖C p_b‖ ≤ ‖C(p₀ + b_c v)‖ +
    /// (h/2)‖C v‖ + b′_max ‖C κ‖ (κ is along the free direction, so the last term vanishes up
    /// to rounding), C the rows c_jᵀ. [C; p̂ᵀ] has the singular values 1 and √(1 ± ‖C p̂‖), hence
    /// R ≤ 1/√(1 − a) with a the ratio of the two bounds.
    pub fn of<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        max: f64,
        rate: f64,
        acceleration: f64,
    ) -> Result<Self, BiasRangeError> {
        let c_norm = |x: &Vector<M>| {
            (0..M - 1)
                .map(|j| schedule.directions.row(j).transpose().dot(x).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let recovery_of = |a: f64| 1.0 / (1.0 - a).sqrt();
        let h = max / BIAS_CELLS as f64;
        let (mut p_min, mut recovery) = (f64::INFINITY, 0.0f64);
        let (mut p_min0, mut recovery0) = (f64::INFINITY, 0.0f64);
        for (i, s) in schedule.samples().iter().enumerate() {
            let kappa = s.kappa[0];
            let v = s.kappa[1] - kappa * s.lambda;
            p_min0 = p_min0.min(s.p.norm());
            recovery0 = recovery0.max(recovery_of(c_norm(&s.p) / s.p.norm()));
            for cell in 0..BIAS_CELLS {
                let centre = s.p + v * ((cell as f64 + 0.5) * h);
                let low = centre.norm() - 0.5 * h * v.norm() - rate * kappa.norm();
                let high = c_norm(&centre) + 0.5 * h * c_norm(&v) + rate * c_norm(&kappa);
                let a = high / low;
                if !(low > 0.0 && a < 1.0) {
                    return Err(BiasRangeError {
                        t: schedule.t0() + i as f64 * schedule.period(),
                        max,
                        rate,
                        p_low: low,
                        cos: a,
                    });
                }
                p_min = p_min.min(low);
                recovery = recovery.max(recovery_of(a));
            }
        }
        Ok(Self {
            max,
            rate,
            acceleration,
            p_min,
            recovery,
            unbiased: [p_min0, recovery0],
        })
    }
}
