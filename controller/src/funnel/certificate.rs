//! The setup certificate of the non-minimum-phase law (`docs/funnel-feedback.md` §6): the
//! sampled-data criterion on the top levels, computed for the scenario along the reference, with
//! the lowest admissible control rate and the slack of every condition. Setup only (allocates).

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::table::TableSample;

use super::bias_range::BiasRange;
use super::gain::{chain_gain, chain_gain_slope, first_reaching};
use super::non_minimum_phase::{CONTRACTION_LIMIT, ChainDesign, TOP_LEVEL_RANGE};
use super::schedule::NewOutputSchedule;

/// A⁻¹(a) for a ≥ 0: the e in [0, 1) with e/(1 − e²) = a.
pub fn chain_gain_inverse(a: f64) -> f64 {
    if a <= 0.0 {
        0.0
    } else {
        (-1.0 + (1.0 + 4.0 * a * a).sqrt()) / (2.0 * a)
    }
}

/// Margin every condition of the level lemma must hold by (`docs/funnel-feedback.md` §5a).
pub const LEMMA_MARGIN: f64 = 0.05;

/// sup_t ϕ′(t)/ϕ(t) of the exponential funnel ϕ = 1/ρ, ρ = (ε0 − ε∞) e^{−t/τ} + ε∞ (1/s):
/// ϕ′/ϕ = −ρ′/ρ decreases in t, so the supremum is its value at t = 0, (ε0 − ε∞)/(τ ε0). The
/// new outputs' funnels are constant multiples of ϕ and share it.
pub fn funnel_growth_rate(funnel: &ExponentialFunnel) -> f64 {
    (funnel.eps0 - funnel.eps_inf) / (funnel.tau * funnel.eps0)
}

/// Slack of condition C0 of the lemma at ē0: A(ē0) − μ̄ ē0 − 1 (μ̄ = sup ϕ′/ϕ / ω). Positive:
/// |e0| ≤ ē0 is invariant whenever |e1| < 1.
pub fn level0_slack(bound: f64, mu: f64) -> f64 {
    chain_gain(bound) - mu * bound - 1.0
}

/// Slack of condition C1 at (ē0, ē1): A(ē1) − 1 − μ̄ (ē1 + A(ē0)) − A′(ē0)(ē1 + μ̄ ē0 + A(ē0)).
/// Positive: |e1| ≤ ē1 is invariant whenever |e2| < 1 and |e0| ≤ ē0.
pub fn level1_slack(bound0: f64, bound1: f64, mu: f64) -> f64 {
    let a0 = chain_gain(bound0);
    chain_gain(bound1)
        - 1.0
        - mu * (bound1 + a0)
        - chain_gain_slope(bound0) * (bound1 + mu * bound0 + a0)
}

/// The smallest bound in (0, 1) whose slack reaches `margin` (the slacks increase with the bound
/// towards +∞ at 1).
fn smallest_bound(margin: f64, slack: impl Fn(f64) -> f64) -> f64 {
    first_reaching(margin, slack)
}

/// The rate λ of the new output's unstable mode along the reference: its range and the largest
/// |λ′| (1/s, 1/s²), which condition C2 of the lemma needs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ModeRate {
    /// min_t λ, max_t λ (1/s).
    pub range: [f64; 2],
    /// max_t |λ′| by differences between the schedule's rows (1/s²).
    pub max_rate: f64,
}

impl ModeRate {
    /// λ along `schedule`.
    pub fn of<const M: usize>(schedule: &NewOutputSchedule<M>) -> Self {
        let s = schedule.samples();
        let range = s
            .iter()
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], x| {
                [lo.min(x.lambda), hi.max(x.lambda)]
            });
        let max_rate = s
            .windows(2)
            .map(|w| ((w[1].lambda - w[0].lambda) / schedule.period()).abs())
            .fold(0.0, f64::max);
        Self { range, max_rate }
    }
}

/// Points of the grid of e0 on which C2 is evaluated along its boundary segment.
const REACH_GRID: usize = 20_001;

/// Points of the grid of λ over its range on which C2 is evaluated (ends included).
const MODE_GRID: usize = 9;

/// Slack of condition C2 at the bound Q̄ on S = ω (A(e0) − e1) + λ e0 (= −ϕχ (χ1 − λχ), 1/s):
/// the smallest over the part of the boundary S = Q̄ inside the box |e0| ≤ ē0, |e1| ≤ ē1 (on
/// grids of e0 and of λ over its range, at μ = μ̄) of
/// (λ − ωμ) w − ω (1 + A(e1)) − λ μ e0 − |λ′| ē0/ω,  w = (Q̄ − λ e0)/ω,  e1 = A(e0) − w,
/// which bounds −dS/dτ there from below (`docs/funnel-feedback.md` §5a); at a fixed boundary
/// point it is λ w − μ Q̄ − ω (1 + A(e1)) − |λ′| ē0/ω, decreasing in μ, so μ̄ is the worst
/// case. +∞ when the boundary misses the box. Positive: |S| ≤ Q̄ is invariant while the box
/// holds and |e2| < 1.
pub fn reach_slack(
    reach: f64,
    [bound0, bound1]: [f64; 2],
    mu: f64,
    omega: f64,
    mode: &ModeRate,
) -> f64 {
    let drift = mode.max_rate * bound0 / omega;
    let mut slack = f64::INFINITY;
    let [lo, hi] = mode.range;
    for k in 0..MODE_GRID {
        let lambda = lo + (hi - lo) * k as f64 / (MODE_GRID - 1) as f64;
        for i in 0..REACH_GRID {
            let e0 = bound0 * (2.0 * i as f64 / (REACH_GRID - 1) as f64 - 1.0);
            let w = (reach - lambda * e0) / omega;
            let e1 = chain_gain(e0) - w;
            if e1.abs() > bound1 {
                continue;
            }
            let rate =
                omega * (1.0 + chain_gain(e1)) + lambda * mu * e0 - (lambda - omega * mu) * w;
            slack = slack.min(-rate - drift);
        }
    }
    slack
}

/// ω (1 + A(ē0)) + |λ| ē0 at the largest |λ|: the bound on |S| from the box alone.
pub fn box_reach(bound0: f64, omega: f64, mode: &ModeRate) -> f64 {
    let lambda = mode.range[0].abs().max(mode.range[1].abs());
    omega * (1.0 + chain_gain(bound0)) + lambda * bound0
}

/// The a-priori bounds of the lower levels (`docs/funnel-feedback.md` §5a) for one scenario.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LevelBounds {
    /// μ̄ = sup ϕ′/ϕ / ω (dimensionless, scaled time).
    pub mu: f64,
    /// The scenario's `control.level0_bound`, if it sets one.
    pub level0_requested: Option<f64>,
    /// ē0: the requested bound, else the smallest bound with C0 slack [`LEMMA_MARGIN`]. Level 0
    /// of every chain stays within it while level 1 stays in (−1, 1); it sizes the new outputs'
    /// funnels (§5).
    pub level0: f64,
    /// Slack of C0 at ē0 (below [`LEMMA_MARGIN`] only for a requested bound, which setup then
    /// refuses).
    pub level0_slack: f64,
    /// ē1: the smallest bound of the χ chain's level 1 with C1 slack ≥ [`LEMMA_MARGIN`]; level 1
    /// stays within it while |e0| ≤ ē0 and the top level stays in (−1, 1).
    pub level1: f64,
    /// Slack of C1 at (ē0, ē1).
    pub level1_slack: f64,
    /// The rate of the unstable mode that C2 uses.
    pub mode: ModeRate,
    /// Q̄: the smallest bound on |S| = ϕχ |χ1 − λχ| (1/s) with C2 slack ≥ [`LEMMA_MARGIN`] ω,
    /// at most the box's [`box_reach`]. It sizes the χ funnel (§5).
    pub reach: f64,
    /// The box's bound ω (1 + A(ē0)) + |λ| ē0 (1/s), for comparison.
    pub box_reach: f64,
    /// Slack of C2 at Q̄ (1/s; +∞ when Q̄ is the box's bound).
    pub reach_slack: f64,
}

impl LevelBounds {
    /// The bounds for the scenario's requested ē0 (`None`: the smallest the lemma gives), the
    /// funnel, ω and the rate of the unstable mode along the reference.
    pub fn evaluate(
        requested: Option<f64>,
        funnel: &ExponentialFunnel,
        omega: f64,
        mode: ModeRate,
    ) -> Self {
        let mu = funnel_growth_rate(funnel) / omega;
        let level0 =
            requested.unwrap_or_else(|| smallest_bound(LEMMA_MARGIN, |b| level0_slack(b, mu)));
        let level1 = smallest_bound(LEMMA_MARGIN, |b| level1_slack(level0, b, mu));
        let boxed = box_reach(level0, omega, &mode);
        let slack_at = |q: f64| reach_slack(q, [level0, level1], mu, omega, &mode);
        // Bisection on (0, box]: the slack grows with Q̄ (the boundary moves to more negative e1).
        let (mut lo, mut hi) = (0.0, boxed);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if slack_at(mid) < LEMMA_MARGIN * omega {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Self {
            mu,
            level0_requested: requested,
            level0,
            level0_slack: level0_slack(level0, mu),
            level1,
            level1_slack: level1_slack(level0, level1, mu),
            mode,
            reach: hi,
            box_reach: boxed,
            reach_slack: slack_at(hi),
        }
    }

    /// True when the lemma holds: C0 at ē0 with the margin (a requested ē0 may fail it), and
    /// ē0, ē1 below [`LEVEL_BOUND_LIMIT`] (room for the top level).
    pub fn feasible(&self) -> bool {
        self.level0_slack >= LEMMA_MARGIN - 1e-12
            && self.level0 < LEVEL_BOUND_LIMIT
            && self.level1 < LEVEL_BOUND_LIMIT
    }
}

/// The bounds and the slacks of their conditions in words, with what to change in the scenario
/// (the text of setup's and the coverage check's refusal when [`LevelBounds::feasible`] fails).
impl std::fmt::Display for LevelBounds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "e0 <= {:.4} (C0: A(e0) - mu e0 - 1 = {:.4}, needs >= {LEMMA_MARGIN}{}), e1 <= {:.4} \
             (C1 slack {:.4}; both bounds below {LEVEL_BOUND_LIMIT} to leave the top level room) \
             for mu = sup(phi'/phi)/time_scale = {:.3} from [funnel] and control.time_scale; \
             raise control.time_scale or [funnel] tau{}",
            self.level0,
            self.level0_slack,
            match self.level0_requested {
                Some(b) => format!(" at control.level0_bound = {b}"),
                None => String::new(),
            },
            self.level1,
            self.level1_slack,
            self.mu,
            if self.level0_requested.is_some() {
                ", or raise control.level0_bound (or remove it: setup then takes the smallest \
                 bound C0 allows)"
            } else {
                ""
            }
        )
    }
}

/// Largest a-priori bound setup accepts: beyond it the level is at the boundary numerically
/// (α > 500) and the bound says nothing.
pub const LEVEL_BOUND_LIMIT: f64 = 0.999;

/// How the new outputs' funnels are sized from the funnel of y (`docs/funnel-feedback.md` §5)
/// and the radius of y they certify.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FunnelSizing {
    /// R = max_t ‖[c_jᵀ; p̂ᵀ]⁻¹‖₂ (dimensionless).
    pub recovery: f64,
    /// Funnel radius of χ per unit radius of y.
    pub scale_chi: f64,
    /// Funnel radius of each c_jᵀδy per unit radius of y.
    pub scale_other: f64,
    /// The radius of y the chains certify, per unit ρ_y (plus the residual term of (5.2)),
    /// evaluated row by row from the funnel sizes ([`ChainDesign::certified_radius`]); at most
    /// 1: the prescribed funnel.
    pub certified_radius_factor: f64,
    /// With the adaptive bias: the range's bounds of |p| and R (`docs/funnel-feedback.md` §3b;
    /// the funnels are sized with them under `size_for_range`); `None` without it.
    pub bias: Option<BiasRange>,
    /// With the adaptive bias: the radius of y certified for every bias of its range
    /// ([`ChainDesign::certified_radius_biased`]; at most 1 under `size_for_range`, above 1
    /// when the funnels are sized at b = 0); `None` without it.
    pub certified_radius_factor_biased: Option<f64>,
}

impl FunnelSizing {
    /// The sizing of `design` along `schedule`.
    pub fn of<const M: usize>(design: &ChainDesign, schedule: &NewOutputSchedule<M>) -> Self {
        Self {
            recovery: design.recovery,
            scale_chi: design.scale_chi,
            scale_other: design.scale_other,
            certified_radius_factor: design.certified_radius(schedule),
            bias: design.bias_range,
            certified_radius_factor_biased: design.certified_radius_biased::<M>(),
        }
    }
}

/// Everything setup computed and checked for the non-minimum-phase law of one scenario.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Certificate {
    /// The a-priori bounds of the lower levels with the slacks of their conditions.
    pub levels: LevelBounds,
    /// The funnel sizes of the new outputs and the radius of y they certify.
    pub sizing: FunnelSizing,
    /// The sampled-data criterion of the top levels.
    pub sampled: SampledCriterion,
}

impl std::fmt::Display for Certificate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (l, z, s) = (&self.levels, &self.sizing, &self.sampled);
        write!(
            f,
            "levels: e0 <= {:.3} (C0 slack {:.3}), e1 <= {:.3} (C1 slack {:.3}), \
             |phi (chi1 - lambda chi)| <= {:.2} 1/s (C2; box {:.2}), mu = {:.3}; \
             certified radius of y {:.4} of the funnel (R = {:.3}{}); ",
            l.level0,
            l.level0_slack,
            l.level1,
            l.level1_slack,
            l.reach,
            l.box_reach,
            l.mu,
            z.certified_radius_factor,
            z.recovery,
            match (z.bias, z.certified_radius_factor_biased) {
                (Some(b), Some(f)) => format!(
                    "; for every adaptive bias b <= {}, |b'| <= {:.3} 1/s: {f:.4}, |p| >= {:.3}, \
                     R <= {:.3}",
                    b.max, b.rate, b.p_min, b.recovery
                ),
                _ => String::new(),
            }
        )?;
        write!(
            f,
            "sampled top levels: T w k = {:.3} (k(t)/k >= {:.3}), linear point e* = {:.3}, \
             needed level {:.3} \
             (feedforward demand A = {:.3} / {:.3}), lowest admissible rate {:.1} Hz, rate {} Hz \
             ({})",
            s.product,
            s.least_gain_share,
            s.linear_point,
            s.needed_level,
            s.feedforward_demand[0],
            s.feedforward_demand[1],
            s.lowest_admissible_rate_hz,
            s.rate_hz,
            if s.covered() {
                "covered"
            } else {
                "NOT covered: raise control.rate_hz"
            }
        )
    }
}

/// The sampled-data criterion of the top levels, evaluated for one scenario and rate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SampledCriterion {
    /// The scenario's control rate (Hz).
    pub rate_hz: f64,
    /// T ω k.
    pub product: f64,
    /// The least share k(t)/k of the top-level gain, (ε∞/ε0)^β at t = 0 (1 without the
    /// funnel-following gain, `docs/funnel-feedback.md` §4 item 5). The criterion is
    /// evaluated at the full gain k, where the per-sample factor is smallest.
    pub least_gain_share: f64,
    /// The limit on the local per-sample gain T ω k A′(e) ([`CONTRACTION_LIMIT`]).
    pub contraction_limit: f64,
    /// The top levels' linear point e*: T ω k A′(e*) = limit.
    pub linear_point: f64,
    /// max_t of the value A(e_top) the top level of the χ chain and of the other chains must
    /// hold to produce the feedforward input when the law runs without it (0 with it):
    /// ϕχ |(A S u_ff)_M| / (ω³ k(t)) and ϕc |(A S u_ff)_j| / (ω² k(t)), k(t) the gain at the
    /// row's time (`docs/funnel-feedback.md` §4 item 5).
    pub feedforward_demand: [f64; 2],
    /// The level the top level must reach with the continuous-time gain function:
    /// max(ē_top = [`TOP_LEVEL_RANGE`], A⁻¹(demand)).
    pub needed_level: f64,
    /// The lowest admissible rate ω k A′(needed level)/limit (Hz).
    pub lowest_admissible_rate_hz: f64,
    /// rate − lowest admissible rate (Hz): negative when the scenario's rate is not covered.
    pub rate_slack_hz: f64,
}

impl SampledCriterion {
    /// The criterion for `design` along the reference rows (feedforward demand counted unless
    /// the law runs with the feedforward).
    pub fn evaluate<const N: usize, const M: usize, const E: usize>(
        design: &ChainDesign,
        schedule: &NewOutputSchedule<M>,
        funnel: &ExponentialFunnel,
        rows: &[TableSample<N, M, E>],
        rate_hz: f64,
        with_feedforward: bool,
    ) -> Self {
        let (w, k) = (design.omega, design.gain);
        let mut demand = [0.0f64; 2];
        if !with_feedforward {
            for (row, s) in rows.iter().zip(schedule.samples()) {
                let Some(gain) = s.gain_inv.try_inverse() else {
                    continue;
                };
                let v = gain * row.u_ff;
                let rho = funnel.radius(row.t);
                let k = k * design.gain_factor(funnel, row.t);
                demand[0] =
                    demand[0].max(v[M - 1].abs() / (design.scale_chi * rho * w.powi(3) * k));
                for j in 0..M - 1 {
                    demand[1] = demand[1].max(v[j].abs() / (design.scale_other * rho * w * w * k));
                }
            }
        }
        let needed = demand
            .iter()
            .map(|&a| chain_gain_inverse(a))
            .fold(TOP_LEVEL_RANGE, f64::max);
        let lowest = w * k * chain_gain_slope(needed) / CONTRACTION_LIMIT;
        Self {
            rate_hz,
            product: w * k / rate_hz,
            least_gain_share: design.gain_factor(funnel, 0.0),
            contraction_limit: CONTRACTION_LIMIT,
            linear_point: design.top.linear_point(),
            feedforward_demand: demand,
            needed_level: needed,
            lowest_admissible_rate_hz: lowest,
            rate_slack_hz: rate_hz - lowest,
        }
    }

    /// True when the scenario's rate is at or above the lowest admissible rate.
    pub fn covered(&self) -> bool {
        self.rate_slack_hz >= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_inverse_gain_function_inverts_a() {
        for e in [0.0, 0.1, 0.5, 0.78, 0.99] {
            assert!((chain_gain_inverse(chain_gain(e)) - e).abs() < 1e-12, "{e}");
        }
    }

    #[test]
    fn failed_level_bounds_are_said_in_words_by_setup_and_by_the_coverage_check() {
        // A funnel shrinking far faster than the chain's time scale: C0 cannot hold.
        let funnel = ExponentialFunnel {
            eps0: 0.05,
            eps_inf: 0.001,
            tau: 0.0005,
        };
        let mode = ModeRate {
            range: [3.0, 4.0],
            max_rate: 1.0,
        };
        let levels = LevelBounds::evaluate(Some(0.1), &funnel, 12.0, mode);
        assert!(!levels.feasible(), "{levels:?}");
        let coverage = super::super::coverage::CoverageError::Levels(Box::new(levels.clone()));
        for text in [levels.to_string(), coverage.to_string()] {
            assert!(
                !text.contains("LevelBounds") && !text.contains('{'),
                "{text}"
            );
            assert!(
                text.contains("e0 <= 0.1000")
                    && text.contains("at control.level0_bound = 0.1")
                    && text.contains("raise control.time_scale or [funnel] tau"),
                "{text}"
            );
        }
    }
}
