//! The top levels of the non-minimum-phase law with the implemented, bounded gain
//! (`docs/funnel-feedback.md` §10): how the chains' top levels are coupled through the
//! true-to-nominal high-frequency gain, and the smallest box |e_top,i| ≤ E they keep in
//! continuous time and per sample under a bounded drift. Setup only.
//!
//! In scaled time τ = ωt the top levels obey de/dτ = −k(t) M Â(e) + g, with Â the implemented
//! gain function ([`TopLevelGain`]: A inside the linear point e*, its tangent up to |e| = 1,
//! constant beyond), M = D Γ̃_true Γ̃⁻¹ D⁻¹ the coupling (D the levels' units; the identity for
//! the nominal plant) and g the drift: everything in the top level's rate but the input, per
//! unit of the gain share k(t)/k. The box is invariant when M is row diagonally dominant with a
//! margin δ and the authority k δ Â(E) exceeds the drift; [`sampled_box`] is the per-sample
//! version with the input held over one period.

use funnelrt_shared::model::Matrix;
use funnelrt_shared::signals::ControlStatus;

use super::gain::{TopLevelGain, chain_gain_slope, chain_gain_slope_inverse};

/// Bounds on the coupling matrix M of the top levels along the reference: the range of its
/// diagonal, the largest off-diagonal row sum, and the smallest row dominance.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Coupling {
    /// min_i M_ii, max_i M_ii over the rows checked.
    pub diagonal: [f64; 2],
    /// max_i Σ_{j≠i} |M_ij| over the rows checked.
    pub off_diagonal: f64,
    /// min over rows and i of M_ii − Σ_{j≠i} |M_ij| (the row dominance δ; > 0 is needed).
    pub dominance: f64,
}

impl Coupling {
    /// The nominal coupling, the identity.
    pub fn nominal() -> Self {
        Self {
            diagonal: [1.0, 1.0],
            off_diagonal: 0.0,
            dominance: 1.0,
        }
    }

    /// The bounds of one matrix M.
    pub fn of<const M: usize>(m: &Matrix<M, M>) -> Self {
        let mut c = Self {
            diagonal: [f64::INFINITY, f64::NEG_INFINITY],
            off_diagonal: 0.0,
            dominance: f64::INFINITY,
        };
        for i in 0..M {
            let off: f64 = (0..M).filter(|&j| j != i).map(|j| m[(i, j)].abs()).sum();
            let d = m[(i, i)];
            c.diagonal = [c.diagonal[0].min(d), c.diagonal[1].max(d)];
            c.off_diagonal = c.off_diagonal.max(off);
            c.dominance = c.dominance.min(d - off);
        }
        c
    }

    /// The worst of two bounds (over rows of the reference). NaN propagates to a failing value.
    pub fn worst(self, other: Self) -> Self {
        let nan = |x: f64, y: f64, f: fn(f64, f64) -> f64| {
            if x.is_nan() || y.is_nan() {
                f64::NAN
            } else {
                f(x, y)
            }
        };
        Self {
            diagonal: [
                nan(self.diagonal[0], other.diagonal[0], f64::min),
                nan(self.diagonal[1], other.diagonal[1], f64::max),
            ],
            off_diagonal: nan(self.off_diagonal, other.off_diagonal, f64::max),
            dominance: nan(self.dominance, other.dominance, f64::min),
        }
    }
}

/// Â(e) of the implemented top-level gain (no status: setup arithmetic).
fn gain_value(top: &TopLevelGain, e: f64) -> f64 {
    let mut status = ControlStatus::OK;
    top.scaled(e, &mut status)
}

/// Â′(e) for 0 ≤ e < 1: A′ inside the linear point, A′(e*) beyond.
fn gain_slope(top: &TopLevelGain, e: f64) -> f64 {
    chain_gain_slope(e.min(top.linear_point()))
}

/// Points of the grid of E on which the boxes are searched (E = j/BOX_GRID, j ≤ BOX_GRID − 1).
const BOX_GRID: usize = 10_000;

/// The smallest E on the grid j/[`BOX_GRID`] in (0, 1) with k δ Â(E) ≥ k d, i.e. δ Â(E) ≥
/// `drift` (the drift relative to the gain, d = ḡ/k): the continuous-time top levels keep
/// |e_i| ≤ E when they start there. `None` when δ ≤ 0 or no E < 1 suffices.
pub fn continuous_box(coupling: &Coupling, drift: f64, top: &TopLevelGain) -> Option<f64> {
    let delta = coupling.dominance;
    if delta.is_nan() || delta <= 0.0 || drift.is_nan() {
        return None;
    }
    (1..BOX_GRID)
        .map(|j| j as f64 / BOX_GRID as f64)
        .find(|&e| delta * gain_value(top, e) >= drift)
}

/// The box the sampled top levels keep: |e_i(t)| ≤ `level` at and between the samples (between
/// them e_i is (1 − θ) e_i(t_n) + θ (the held step) + θ c′ (drift), θ ∈ [0, 1], so the bound of
/// the step bounds the path too).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SampledBox {
    /// E: |e_i(t)| ≤ E for all t once it holds at a sample.
    pub level: f64,
}

/// max_{0 ≤ s ≤ E} |s − c Â(s)| for c > 0 (s − c Â(s) is concave on [0, 1): Â is convex there).
fn largest_step_image(c: f64, e: f64, top: &TopLevelGain, peak: f64) -> f64 {
    let f = |s: f64| s - c * gain_value(top, s);
    let high = f(peak.min(e)).max(0.0);
    high.max(-f(e))
}

/// The s in [0, 1) where s − c Â(s) peaks (c > 0): 0 when c ≥ 1, 1 when the slope never
/// reaches 1/c, else the point where Â′(s) = 1/c (Â′ increases up to e*, then is constant).
fn step_image_peak(c: f64, top: &TopLevelGain) -> f64 {
    if c >= 1.0 {
        0.0
    } else if 1.0 / c > gain_slope(top, top.linear_point()) {
        1.0
    } else {
        chain_gain_slope_inverse(1.0 / c)
    }
}

/// The smallest E on the grid j/[`BOX_GRID`] in (0, 1) that the sampled top levels keep:
/// with h = T ω, c = h k (`product`), the share k(t)/k ∈ [`least_share`, 1] and the drift
/// relative to the gain d = ḡ/k (`drift`), every row i and every sample satisfies
///
/// ```text
/// max_{|s| ≤ E} |s − c' m Â(s)| + c' (r Â(E) + d) ≤ E,   c' ∈ {c·least_share, c}, m ∈ [m_min, m_max]
/// ```
///
/// (r the largest off-diagonal row sum; the left side is convex in c' and in m, so the
/// corners are the worst case). `None` when the diagonal is not positive or no E < 1 satisfies
/// it.
pub fn sampled_box(
    product: f64,
    least_share: f64,
    coupling: &Coupling,
    drift: f64,
    top: &TopLevelGain,
) -> Option<SampledBox> {
    if !box_inputs_valid(product, coupling, drift) {
        return None;
    }
    first_sampled_box(product, least_share, coupling, drift, top, 1.0)
        .map(|level| SampledBox { level })
}

/// Whether [`sampled_box`] can search at all: a positive diagonal, finite coupling and drift
/// and a positive product.
fn box_inputs_valid(product: f64, coupling: &Coupling, drift: f64) -> bool {
    let [m_lo, m_hi] = coupling.diagonal;
    let r = coupling.off_diagonal;
    m_lo > 0.0 && m_hi.is_finite() && r.is_finite() && drift.is_finite() && product > 0.0
}

/// The E of [`sampled_box`] if it is at most `limit`, searched only up to `limit` (the same
/// grid and condition: with valid inputs, `sampled_box(..).is_some_and(|b| b.level <= limit)`
/// without scanning the grid beyond `limit`, which a rate that fails would scan in full). The
/// inputs are checked by the caller ([`box_inputs_valid`]).
fn first_sampled_box(
    product: f64,
    least_share: f64,
    coupling: &Coupling,
    drift: f64,
    top: &TopLevelGain,
    limit: f64,
) -> Option<f64> {
    let [m_lo, m_hi] = coupling.diagonal;
    let r = coupling.off_diagonal;
    let mut corners = [(0.0, 0.0); 4];
    for (slot, (c, m)) in corners.iter_mut().zip([
        (product * least_share, m_lo),
        (product * least_share, m_hi),
        (product, m_lo),
        (product, m_hi),
    ]) {
        *slot = (c, c * m);
    }
    let peaks = corners.map(|(_, cm)| step_image_peak(cm, top));
    (1..BOX_GRID)
        .map(|j| j as f64 / BOX_GRID as f64)
        .take_while(|&e| e <= limit)
        .find(|&e| {
            let a = gain_value(top, e);
            corners.iter().zip(&peaks).all(|(&(c, cm), &peak)| {
                largest_step_image(cm, e, top, peak) + c * (r * a + drift) <= e
            })
        })
}

/// Relative width of the bracket at which [`lowest_rate_for_box`] stops (0.001 Hz at 1 kHz).
const RATE_TOLERANCE: f64 = 1e-6;

/// The lowest rate (Hz) at which [`sampled_box`] keeps the top levels within `target` (`None`:
/// within the linear point e* the law takes at that rate, where the implemented gain is still
/// the barrier's A), for the product ω k (`omega_gain`, 1/s) and the linear point of each rate
/// (T ω k A′(e*) = `contraction_limit`); by bisection on [ω k/limit, 10⁶ Hz], which assumes
/// the box grows as the rate falls (`controller/tests/top_level_invariance.rs` checks it on a
/// rate grid). `None` when even 10⁶ Hz does not suffice.
pub fn lowest_rate_for_box(
    omega_gain: f64,
    least_share: f64,
    coupling: &Coupling,
    drift: f64,
    target: Option<f64>,
    contraction_limit: f64,
) -> Option<f64> {
    let fits = |rate: f64| {
        let product = omega_gain / rate;
        if product >= contraction_limit {
            return false;
        }
        let top = TopLevelGain::new(chain_gain_slope_inverse(contraction_limit / product));
        let limit = target.unwrap_or(top.linear_point());
        box_inputs_valid(product, coupling, drift)
            && first_sampled_box(product, least_share, coupling, drift, &top, limit).is_some()
    };
    let (mut lo, mut hi) = (omega_gain / contraction_limit, 1e6);
    if !fits(hi) {
        return None;
    }
    // Geometric bisection to the relative width RATE_TOLERANCE (24 halvings of the bracket's
    // logarithm instead of 50 arithmetic ones: the falsification sweep calls this per draw).
    while hi > lo * (1.0 + RATE_TOLERANCE) {
        let mid = (lo * hi).sqrt();
        if fits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The lemma's worst case of the lower levels' share of the top level's drift (per unit of
/// scaled time; `docs/funnel-feedback.md` §10, step T2), with the top levels in |e| ≤ `top`:
/// for the χ chain μ̄ (E + A(ē1)) + A′(ē1) D1 with D1 = μ̄ (ē1 + A(ē0)) + E + A(ē1) +
/// A′(ē0) (μ̄ ē0 + ē1 + A(ē0)) the bound on |de1/dτ|; for a c chain μ̄ (E + A(ē0)) +
/// A′(ē0) (μ̄ ē0 + E + A(ē0)). Returns [χ, c].
pub fn lower_level_drift(mu: f64, [bound0, bound1]: [f64; 2], top: f64) -> [f64; 2] {
    use super::gain::chain_gain as a;
    let slope = chain_gain_slope;
    let level1_rate = mu * (bound1 + a(bound0))
        + top
        + a(bound1)
        + slope(bound0) * (mu * bound0 + bound1 + a(bound0));
    [
        mu * (top + a(bound1)) + slope(bound1) * level1_rate,
        mu * (top + a(bound0)) + slope(bound0) * (mu * bound0 + top + a(bound0)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_issue_counterexample_has_an_identity_symmetric_part_and_negative_dominance() {
        let m = Matrix::<2, 2>::new(1.0, 3.0, -3.0, 1.0);
        let c = Coupling::of(&m);
        assert_eq!(c.dominance, -2.0);
        assert_eq!(c.diagonal, [1.0, 1.0]);
        assert_eq!(c.off_diagonal, 3.0);
        let sym = 0.5 * (m + m.transpose());
        assert_eq!(sym, Matrix::<2, 2>::identity());
        assert_eq!(
            Coupling::of(&Matrix::<2, 2>::identity()),
            Coupling::nominal()
        );
    }

    #[test]
    fn the_continuous_box_is_where_the_authority_meets_the_drift() {
        let top = TopLevelGain::new(0.8);
        let e = continuous_box(&Coupling::nominal(), 0.5, &top).unwrap();
        assert!(gain_value(&top, e) >= 0.5 && gain_value(&top, e - 1e-4) < 0.5);
        let refused = Coupling::of(&Matrix::<2, 2>::new(1.0, 3.0, -3.0, 1.0));
        assert_eq!(continuous_box(&refused, 0.0, &top), None);
    }
}
