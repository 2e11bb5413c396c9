//! The non-minimum-phase funnel law (`docs/funnel-feedback.md` §3–§5): the funnel chain on the
//! new output ỹ = (c_1ᵀ δy, …, c_{M−1}ᵀ δy, χ) of vector relative degree (2, …, 2, 3), with the
//! funnel of each new output sized from the funnel of the original output y so that y stays in
//! its own funnel.
//!
//! Per step, from the measured (q, v, y) and the schedule at t (`docs/funnel-feedback.md` §4),
//! in the momentum chart (z, η2) = (C q − c, N M(q) v):
//!
//! ```text
//! δz = C q − c − z_ref,   δz' = C v − z_ref',        δη2 = N M(q) v − η2_ref,
//! δη2' = η2'(q, v) − η2_ref'   (the nominal model: N Ṁ v + N f, no u, no multiplier)
//! δy = ŷ − y_ref,         δy' = h'(q) v − y_ref',    δy'' = rate observer of δy' (τ_d)
//! ŷ' = h'(q) v + (y − ŷ)/τ_y                  (complementary filter of the tip sensor y)
//! a = a0(q, v) + W(q) S⁻¹ (y_ref'' + δy'' − b(q, v))   (accelerations consistent with δy'')
//!     + [G; h'; N M]⁻¹ (0, 0, r̂)        (with `residual_acceleration`: N M a = η2' − N Ṁ v + r̂)
//! δz'' = C a − z_ref'',   δη2'' = d/dt η2'(q, v) along (v, a) − η2_ref''
//! χ, χ', χ'' = the Leibniz rule on χ = m δz + n δη2 + kᵀ δy    (true derivatives, nominal model)
//! r̂, r̂' = momentum observer of η2' − η2'(q, v) (τ_d, then low-passes τ_r, τ_s; r̂' exact)
//! χ1 = χ' + n r̂,   χ2 = χ'' + n' r̂ + n r̂'  (= χ1'; on the true plant up to the observer's
//!                                           lag with `residual_acceleration`)
//! χ-chain:  e0 = ϕχ χ,  e1 = ϕχ χ1/ω + α(e0²) e0,  e2 = ϕχ χ2/ω² + α(e1²) e1
//!           v_M = (ω³/ϕχ) k(t) A_top(e2)
//! other j:  e0 = ϕc c_jᵀδy,  e1 = ϕc c_jᵀδy'/ω + α(e0²) e0,   v_j = (ω²/ϕc) k(t) A_top(e1)
//! k(t) = k (ε∞/ρ_y(t))^β                  (β = `funnel_gain_exponent`; k once the funnel is narrow)
//! u_fb = −(A S)⁻¹ v
//! ```
//!
//! χ' is a function of the measured state alone (the momentum chart has no relative-degree-1
//! path at any state); χ'' needs accelerations only in the direction of the output's, which
//! the observer supplies; its error is multiplied by the u-coefficient of χ'', which vanishes
//! on the reference (`docs/funnel-feedback.md` §4, the bound). Under mismatch the nominal
//! η2' misses part of the true rate; the momentum observer estimates that residual without
//! differentiating a measurement, and level 2 is the exact rate of level 1.

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::model::dynamics::{AffineDynamics, DynamicsFactors, StateTerms};
use funnelrt_shared::model::linalg::solve_vector;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::{ControlSpec, Scenario};
use funnelrt_shared::signals::{Command, ControlStatus, Measurement, Tracking};

use super::adaptive_bias::{AdaptiveBias, AdaptiveBiasDesign, BiasTooLarge, filter_rate_bounds};
use super::bias_range::{BiasRange, BiasRangeError};
use super::certificate::{Certificate, LevelBounds, ModeRate};
use super::decay::DecayFactor;
use super::gain::{
    FunnelCounters, FunnelGain, TopLevelGain, chain_gain_slope, chain_gain_slope_inverse,
};
use super::replan::{PlanStart, Replan};
use super::schedule::NewOutputSchedule;
use super::start::{
    PLAN_DRIFT_SHARE, PLAN_FILL, PLAN_SPLITS, PlannedStart, REOPENED_LEVEL, START_MARGIN,
    StartWidening,
};
use super::{FirstBreach, feedback_command};
use crate::ControlLaw;
use crate::internal::InternalCoordinates;

/// Largest local per-sample gain T ω k A′(e) the sampled top level may have
/// (`docs/funnel-feedback.md` §6): the local factor 1 − T ω k A′(e) stays in [−0.5, 1), so the
/// top level contracts by at least half per sample around any operating point; the other half of
/// the stability interval (T ω k A′ < 2) is the margin for the drift between samples (the input
/// is held while the lower levels and the funnel move).
pub const CONTRACTION_LIMIT: f64 = 1.5;

/// Range |e| ≤ ē_top of the top level on which the sampled law must keep the continuous-time
/// gain function A (the barrier): the lowest admissible rate is where the linear point e* of
/// [`TopLevelGain`] reaches ē_top (or the level the feedforward demand needs, if higher). A
/// design value, not a proven bound (`docs/funnel-feedback.md` §6): with 0.5 (71 Hz on B) the
/// criterion was optimistic for fb on B-mismatch (top level breached at 80 Hz), with 0.6
/// (107 Hz) it is conservative for fb and ff+fb there.
pub const TOP_LEVEL_RANGE: f64 = 0.6;

/// Why the chain cannot be sampled at the scenario's rate.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "the sampled top level needs T * time_scale * gain < {CONTRACTION_LIMIT} (no contraction even \
     at e = 0 otherwise; here {product:.3}); lowest admissible rate {lowest_rate_hz:.1} Hz"
)]
pub struct SampledCriterionError {
    /// T ω k.
    pub product: f64,
    /// The lowest admissible rate without feedforward demand, ω k A′(ē_top)/limit (Hz).
    pub lowest_rate_hz: f64,
}

/// The constants of the chain: time scale, gains, the sampled-data criterion and the funnel
/// sizes of the new outputs. Immutable after setup.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainDesign {
    /// Time scale ω (1/s).
    pub omega: f64,
    /// Top-level gain k (dimensionless): its value once the funnel has shrunk to ε∞.
    pub gain: f64,
    /// Exponent β of the top-level gain's dependence on the funnel, k(t) = k (ε∞/ρ(t))^β
    /// ([`Self::gain_factor`]).
    pub funnel_gain_exponent: f64,
    /// α of the lower levels (no rate-dependent cap: saturation only at `alpha_max`).
    pub alpha: FunnelGain,
    /// The top level's gain function with its linear point from the sampled criterion.
    pub top: TopLevelGain,
    /// Bound ē0 on the chains' level 0 (the lemma's, `docs/funnel-feedback.md` §5a), which
    /// sizes the funnels.
    pub level0_bound: f64,
    /// Bound ē1 on the χ chain's level 1 (the lemma's; 1, the funnel itself, until
    /// [`Self::for_scenario`] sets it): the first sample's levels must start inside it
    /// (hypothesis (I), [`super::start::StartWidening`]).
    pub level1_bound: f64,
    /// Q̄: the lemma's bound on S = ϕχ |χ1 − λχ| (1/s), which sizes the χ funnel.
    pub reach: f64,
    /// R = max_t ‖[c_jᵀ; p̂ᵀ]⁻¹‖₂: ‖δy‖ ≤ R ‖(c_jᵀδy, p̂ᵀδy)‖ (dimensionless).
    pub recovery: f64,
    /// Funnel radius of each c_jᵀδy per unit radius of y (dimensionless).
    pub scale_other: f64,
    /// Funnel radius of χ per unit radius of y.
    pub scale_chi: f64,
    /// Time constant of the rate observer of δy' and of the momentum observer's first
    /// stage (s).
    pub rate_time_constant: f64,
    /// Time constant of the momentum observer's low-pass stage (s).
    pub residual_time_constant: f64,
    /// Time constant of the momentum observer's third stage (s; 0: none).
    pub smoothing_time_constant: f64,
    /// Whether level 2 differentiates along accelerations that carry the momentum residual r̂
    /// in the unobserved (unactuated momentum) direction (`docs/funnel-feedback.md` §4).
    pub residual_acceleration: bool,
    /// Time constant of the complementary filter of the tip sensor (s).
    pub sensor_time_constant: f64,
    /// The bias that follows the plant (`[control.adaptive_bias]`), if any.
    pub adaptive_bias: Option<AdaptiveBiasDesign>,
    /// With the adaptive bias: the bounds of |p| and R over its range (the funnels are sized
    /// with them when `size_for_range` is set, [`Self::size_for_bias`]).
    pub bias_range: Option<BiasRange>,
}

/// Why the chain could not be sized for a scenario ([`ChainDesign::for_scenario`]).
#[derive(Debug)]
pub enum ChainSizingError {
    /// A condition of the level lemma fails (the bounds and slacks computed).
    Levels(Box<LevelBounds>),
    /// The sampled-data criterion fails at the scenario's control rate.
    Rate(SampledCriterionError),
    /// The adaptive bias's largest value cancels p somewhere (b_max λ ≥ 1).
    Bias(BiasTooLarge),
    /// The adaptive bias's range (b and b′) may cancel p or turn it into the c directions.
    BiasRange(BiasRangeError),
}

impl ChainDesign {
    /// The level lemma's bounds for `schedule` under `scenario`'s funnel and `[control]`,
    /// refused where a condition fails, and the chain sized with them at the control rate:
    /// the one sizing step the law's setup and the coverage check share.
    pub fn for_scenario<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        scenario: &Scenario,
    ) -> Result<(LevelBounds, Self), ChainSizingError> {
        let levels = Self::level_bounds(schedule, scenario)?;
        Self::sized(schedule, scenario, levels)
    }

    /// The level lemma's bounds for `schedule` under `scenario`'s funnel and `[control]`,
    /// refused where a condition fails: the part of [`Self::for_scenario`] that does not depend
    /// on the control rate (a sweep over rates computes it once).
    pub fn level_bounds<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        scenario: &Scenario,
    ) -> Result<LevelBounds, ChainSizingError> {
        let c = &scenario.control;
        let levels = LevelBounds::evaluate(
            c.level0_bound,
            &scenario.funnel,
            c.time_scale,
            ModeRate::of(schedule),
        );
        if !levels.feasible() {
            return Err(ChainSizingError::Levels(Box::new(levels)));
        }
        Ok(levels)
    }

    /// The chain sized at `scenario`'s control rate with the lemma's bounds `levels` of
    /// [`Self::level_bounds`] (and the adaptive bias's design): the rate-dependent part of
    /// [`Self::for_scenario`].
    pub fn sized<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        scenario: &Scenario,
        levels: LevelBounds,
    ) -> Result<(LevelBounds, Self), ChainSizingError> {
        let c = &scenario.control;
        let mut design = Self::new(
            schedule,
            c,
            scenario.control_period(),
            [levels.level0, levels.reach],
        )
        .map_err(ChainSizingError::Rate)?;
        design.level1_bound = levels.level1;
        if let Some(spec) = &c.adaptive_bias {
            let observer = [c.rate_time_constant, c.residual_time_constant];
            design.adaptive_bias = Some(
                AdaptiveBiasDesign::of(spec, observer, schedule.lambda_max)
                    .map_err(ChainSizingError::Bias)?,
            );
            let [rate, acceleration] = filter_rate_bounds(spec.max, spec.bandwidth);
            let range = BiasRange::of(schedule, spec.max, rate, acceleration)
                .map_err(ChainSizingError::BiasRange)?;
            design.bias_range = Some(range);
            if spec.size_for_range {
                design.size_for_bias(range);
            }
        }
        Ok((levels, design))
    }

    /// Resizes the funnels of the new outputs for every bias the adaptive bias can produce
    /// (`docs/funnel-feedback.md` §3b): (5.1) with the range's lower bound of |p| and upper
    /// bound of R in place of the unbiased min |p| and R, so that (5.2) holds with F ≤ 1 for
    /// every b ∈ [0, b_max] and |b′| ≤ b′_max. The χ funnel narrows by
    /// (p_min,b / p_min,0)(R₀ / R_b), the c funnels by R₀ / R_b.
    pub fn size_for_bias(&mut self, range: BiasRange) {
        let [p_min0, _] = range.unbiased;
        let ratio = self.recovery / range.recovery;
        self.scale_chi *= ratio * range.p_min / p_min0;
        self.scale_other *= ratio;
        self.recovery = range.recovery;
        self.bias_range = Some(range);
    }

    /// The radius of y, per unit ρ_y, that the chains certify with this design's funnel sizes
    /// for every bias of its range (the residual term of (5.2) aside): R_b √((M − 1)(ē0 ρc)²
    /// + (ρχ Q̄/p_min,b)²) with the range's bounds; `None` without the adaptive bias.
    pub fn certified_radius_biased<const M: usize>(&self) -> Option<f64> {
        self.bias_range.map(|range| {
            let others = (M - 1) as f64 * (self.level0_bound * self.scale_other).powi(2);
            let chi = self.scale_chi * self.reach / range.p_min;
            range.recovery * (others + chi * chi).sqrt()
        })
    }

    /// Sizes the new outputs' funnels (`docs/funnel-feedback.md` §5, (5.1)) with the level
    /// lemma's bounds (§5a): ē0 on every level 0 and Q̄ (`reach`, 1/s) on
    /// S = ϕχ |χ1 − λχ|. With R = max_t ‖[c_jᵀ; p̂ᵀ]⁻¹‖₂, ‖δy‖ ≤ R ‖(c_jᵀδy, p̂ᵀδy)‖;
    /// |c_jᵀδy| ≤ ē0 ρc, and with χ1 = χ' + n r̂ and χ' = λχ + pᵀδy + O(δ²),
    /// |p̂ᵀδy| ≤ ρχ Q̄/|p| + |n r̂|/|p|. The share σ (`control.chi_share`) of the unit budget
    /// goes to χ, √(1 − σ²) to the others, so that y stays in ρ_y (plus the residual term).
    /// The top level's linear point solves T ω k A′(e*) = [`CONTRACTION_LIMIT`]
    /// (`docs/funnel-feedback.md` §6).
    pub fn new<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        spec: &ControlSpec,
        sample_period: f64,
        [level0_bound, reach]: [f64; 2],
    ) -> Result<Self, SampledCriterionError> {
        let (omega, gain) = (spec.time_scale, spec.gain);
        let product = sample_period * omega * gain;
        let lowest_admissible_rate =
            omega * gain * chain_gain_slope(TOP_LEVEL_RANGE) / CONTRACTION_LIMIT;
        if product >= CONTRACTION_LIMIT || product.is_nan() {
            return Err(SampledCriterionError {
                product,
                lowest_rate_hz: lowest_admissible_rate,
            });
        }
        let top = TopLevelGain::new(chain_gain_slope_inverse(CONTRACTION_LIMIT / product));
        let recovery = spectral_recovery(schedule);
        let others = (M - 1) as f64;
        let share = if M == 1 {
            1.0
        } else {
            spec.chi_share.unwrap_or(1.0 / (M as f64).sqrt())
        };
        let p_min = schedule
            .samples()
            .iter()
            .map(|s| s.p.norm())
            .fold(f64::INFINITY, f64::min);
        let scale_other = if M == 1 {
            1.0 / recovery
        } else {
            (1.0 - share * share).sqrt() / (recovery * level0_bound * others.sqrt())
        };
        Ok(Self {
            omega,
            gain,
            funnel_gain_exponent: spec.funnel_gain_exponent,
            alpha: FunnelGain::new(spec.alpha_max),
            top,
            level0_bound,
            level1_bound: 1.0,
            reach,
            recovery,
            scale_other,
            scale_chi: share * p_min / (recovery * reach),
            rate_time_constant: spec.rate_time_constant,
            residual_time_constant: spec.residual_time_constant,
            smoothing_time_constant: spec.smoothing_time_constant,
            residual_acceleration: spec.residual_acceleration,
            sensor_time_constant: spec.sensor_time_constant,
            adaptive_bias: None,
            bias_range: None,
        })
    }

    /// k(t)/k = (ε∞/ρ(t))^β in (0, 1]: the share of the top-level gain at time `t`
    /// (`docs/funnel-feedback.md` §4, item 5). While the funnel is wide the chains correct an
    /// error with less than the full gain; 1 once ρ = ε∞, and at every time for β = 0.
    ///
    /// # Allocation
    /// None.
    pub fn gain_factor(&self, funnel: &ExponentialFunnel, t: f64) -> f64 {
        if self.funnel_gain_exponent == 0.0 {
            1.0
        } else {
            (funnel.eps_inf / funnel.radius(t)).powf(self.funnel_gain_exponent)
        }
    }

    /// [`Self::gain_factor`] with the exponent β/G for a start whose level funnels were widened
    /// by G ≥ 1 ([`super::start::StartWidening`]), 1 (the full gain) for a planned start (G =
    /// F′ < 1, `docs/funnel-feedback.md` §5d): the gentle early gain is for a start that fits;
    /// a start that needs widening is corrected at nearly the full gain, which the
    /// non-minimum-phase undershoot of a large offset needs (`docs/funnel-feedback.md` §5c). In
    /// [(ε∞/ε0)^β, 1] like the share itself, so the theorem's gain bounds are unchanged.
    ///
    /// # Allocation
    /// None.
    pub fn started_gain_factor(&self, funnel: &ExponentialFunnel, t: f64, widening: f64) -> f64 {
        // A planned start (widening F′ < 1, `docs/funnel-feedback.md` §5d) runs the full gain:
        // its chains start at zero against the plan and must carry the plan's acceleration,
        // whose drift on the top levels the authority condition bounds at the full gain.
        if widening < 1.0 {
            1.0
        } else if self.funnel_gain_exponent == 0.0 || widening == 1.0 {
            self.gain_factor(funnel, t)
        } else {
            (funnel.eps_inf / funnel.radius(t)).powf(self.funnel_gain_exponent / widening)
        }
    }

    /// The radius of y, per unit ρ_y, that the chains certify with this design's funnel sizes
    /// while every level 0 stays within ē0 and S within Q̄ (the residual term of (5.2) aside):
    /// max_t R √((M − 1)(ē0 ρc)² + (ρχ Q̄/|p|)²) per unit ρ_y, row by row along the reference.
    /// At most 1 when the sizing is right: the certificate covers the prescribed funnel.
    pub fn certified_radius<const M: usize>(&self, schedule: &NewOutputSchedule<M>) -> f64 {
        let others = (M - 1) as f64 * (self.level0_bound * self.scale_other).powi(2);
        schedule
            .samples()
            .iter()
            .map(|s| {
                let chi = self.scale_chi * self.reach / s.p.norm();
                self.recovery * (others + chi * chi).sqrt()
            })
            .fold(0.0, f64::max)
    }
}

impl ChainDesign {
    /// The chains' levels for `signals` on the radius `rho` (the level funnels are ρχ = βχ ρ and
    /// ρc = βc ρ): e0 = ϕ x0, e1 = ϕ x1/ω + α(e0²) e0, e2 = ϕ x2/ω² + α(e1²) e1 for χ, and the
    /// first two for each c chain (only the first M − 1 entries of `signals.other` are used).
    ///
    /// # Allocation
    /// None.
    pub fn levels<const M: usize>(
        &self,
        signals: &ChainSignals<M>,
        rho: f64,
        status: &mut ControlStatus,
    ) -> ([f64; 3], [[f64; 2]; M]) {
        let w = self.omega;
        let phi_chi = 1.0 / (self.scale_chi * rho);
        let [x0, x1, x2] = signals.chi;
        let e0 = phi_chi * x0;
        let e1 = phi_chi * x1 / w + self.alpha.scaled(e0, status);
        let e2 = phi_chi * x2 / (w * w) + self.alpha.scaled(e1, status);
        let phi_other = 1.0 / (self.scale_other * rho);
        let mut other = [[0.0; 2]; M];
        for (slot, [y0, y1]) in other.iter_mut().zip(signals.other).take(M - 1) {
            let e0 = phi_other * y0;
            *slot = [e0, phi_other * y1 / w + self.alpha.scaled(e0, status)];
        }
        ([e0, e1, e2], other)
    }

    /// The largest share |e_k|/bound_k of the levels on the radius `rho`, over the bounds the
    /// theorem's hypothesis (I) asks of the start: ē0 on every level 0, ē1 on χ's level 1, Q̄
    /// on S = ϕχ |χ1 − λχ|, ē_top = [`TOP_LEVEL_RANGE`] on every top level (where the sampled
    /// top level keeps the continuous-time gain function, §6). NaN for a non-finite level.
    ///
    /// # Allocation
    /// None.
    pub fn start_share<const M: usize>(&self, signals: &ChainSignals<M>, rho: f64) -> f64 {
        let mut ignored = ControlStatus::OK;
        let ([e0, e1, e2], other) = self.levels(signals, rho, &mut ignored);
        let [x0, x1, _] = signals.chi;
        let reach = (x1 - signals.lambda * x0).abs() / (self.scale_chi * rho);
        let mut worst = (e0.abs() / self.level0_bound)
            .max(e1.abs() / self.level1_bound)
            .max(reach / self.reach)
            .max(e2.abs() / TOP_LEVEL_RANGE);
        for [c0, c1] in other.iter().take(M - 1) {
            worst = worst
                .max(c0.abs() / self.level0_bound)
                .max(c1.abs() / TOP_LEVEL_RANGE);
        }
        let finite = [e0, e1, e2, reach].iter().all(|x| x.is_finite());
        if finite { worst } else { f64::NAN }
    }
}

impl ChainDesign {
    /// The largest |e_k| of the chains' levels and of ‖δy‖/ρ on the radius `rho` (as a share of
    /// each one's funnel; NaN for a non-finite level).
    ///
    /// # Allocation
    /// None.
    pub fn largest_level<const M: usize>(
        &self,
        signals: &ChainSignals<M>,
        dy: &Vector<M>,
        rho: f64,
    ) -> f64 {
        let mut ignored = ControlStatus::OK;
        let (chi, other) = self.levels(signals, rho, &mut ignored);
        other
            .iter()
            .take(M - 1)
            .flatten()
            .chain(chi.iter())
            .fold(dy.norm() / rho, |w, e| {
                if e.is_nan() { f64::NAN } else { w.max(e.abs()) }
            })
    }
}

/// The chains' unscaled signals at one step: (χ, χ1, χ2), (c_jᵀδy, c_jᵀδy′) per c chain (the
/// first M − 1 entries) and the unstable mode's rate λ(t) (1/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainSignals<const M: usize> {
    /// χ, level 1 χ1 and level 2 χ2 of the new output.
    pub chi: [f64; 3],
    /// c_jᵀδy and c_jᵀδy′.
    pub other: [[f64; 2]; M],
    /// λ(t).
    pub lambda: f64,
}

/// max_t ‖[c_jᵀ; p̂(t)ᵀ]⁻¹‖₂ along the reference: the factor from the new outputs to ‖δy‖ in
/// the Euclidean norm (the schedule's `recovery` is the larger Frobenius norm). Setup only
/// (allocates).
fn spectral_recovery<const M: usize>(schedule: &NewOutputSchedule<M>) -> f64 {
    schedule
        .samples()
        .iter()
        .filter_map(|s| {
            let mut a = schedule.directions;
            a.set_row(M - 1, &(s.p / s.p.norm()).transpose());
            a.try_inverse()
        })
        .map(|inv| {
            let gram = inv.transpose() * inv;
            nalgebra::DMatrix::from_fn(M, M, |a, b| gram[(a, b)])
                .symmetric_eigenvalues()
                .max()
                .sqrt()
        })
        .fold(0.0, f64::max)
}

/// The chain's funnel variables at the last step, for recordings and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChainLevels {
    /// The new output χ.
    pub chi: f64,
    /// e0, e1, e2 of the χ-chain.
    pub chi_levels: [f64; 3],
    /// max_j of |e0|, |e1| over the other channels.
    pub other_levels: [f64; 2],
}

impl ChainLevels {
    /// Names of the levels in the order of [`Self::magnitudes`].
    pub const NAMES: [&'static str; 5] = ["chi e0", "chi e1", "chi e2", "c e0", "c e1"];

    /// |e| of every level, in the order of [`Self::NAMES`].
    pub fn magnitudes(&self) -> [f64; 5] {
        let [a, b, c] = self.chi_levels;
        let [d, e] = self.other_levels;
        [a.abs(), b.abs(), c.abs(), d, e]
    }
}

/// What is fixed after setup: the nominal kinematics, the internal coordinates, the schedule
/// along the reference, the funnel and the chain design. Borrowed immutably by the step.
#[derive(Clone, Debug)]
pub struct NonMinimumPhaseParams<Mo, const N: usize, const L: usize, const M: usize> {
    /// The nominal model: the step evaluates all its terms at the measured state once
    /// ([`StateTerms`]) for every level.
    pub model: Mo,
    /// η1 = C q − c.
    pub coords: InternalCoordinates<N, 1>,
    /// The new output along the reference.
    pub schedule: NewOutputSchedule<M>,
    /// The funnel of the original output.
    pub funnel: ExponentialFunnel,
    /// Gains, sampled-data criterion and funnel sizes.
    pub design: ChainDesign,
    /// What setup computed and checked for this scenario (reported, not used by the step).
    pub certificate: Certificate,
}

/// What the step changes: the observer and filter states, the warning counters, the last
/// levels and the first breach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NonMinimumPhaseState<const M: usize> {
    /// Warning counters.
    pub counters: FunnelCounters,
    /// The funnel variables of the last step.
    pub last: ChainLevels,
    /// Rate observer of δy' (gives δy'').
    pub output_rate: RateObserver<M>,
    /// Momentum observer of the residual of η2' (measured momentum against the model's rate).
    pub momentum: MomentumObserver,
    /// Complementary filter of the tip sensor.
    pub sensor: ComplementaryFilter<M>,
    /// The first step at which a level was measured on or outside its funnel.
    pub first_breach: Option<FirstBreach>,
    /// The bias that follows the plant, if the design has one.
    pub bias: Option<AdaptiveBias>,
    /// The widening of the level funnels chosen at the first sample, and again at the first
    /// sample after a resume (hypothesis (I); [`super::start`]).
    pub start: Option<StartWidening>,
    /// Whether the next step is the first after a resume: it keeps the widening in force while
    /// every level is inside its funnel, re-plans the reference from the measurement where the
    /// output error is outside the prescribed funnel ([`Replan`]), and chooses the widening
    /// again from the error otherwise.
    pub resumed: bool,
    /// The reference re-planned at the last resume whose error was outside the funnels, while
    /// it lasts (`docs/faults.md` §2).
    pub replan: Option<Replan<M>>,
}

impl<const M: usize> NonMinimumPhaseState<M> {
    /// After a gap in the measurements ([`ControlLaw::resume`]): every filter starts over from
    /// the next sample instead of integrating across the gap; the learned residual and bias
    /// are kept (bumpless); the next step keeps the level funnels' widening while every level
    /// is inside its funnel; where the output error is outside the prescribed funnel it
    /// re-plans the reference from the measurement it takes ([`Replan`]), so that the chains
    /// start inside at their own scale; otherwise (or where no plan can be made) it chooses the
    /// widening again from the error, as at the first sample, and re-opens the funnel of y if
    /// the error is outside it ([`StartWidening`]).
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.output_rate.resume();
        self.sensor.resume();
        self.momentum.resume();
        if let Some(bias) = self.bias.as_mut() {
            bias.resume();
        }
        self.resumed = true;
    }
}

/// The non-minimum-phase funnel law for one internal degree of freedom: immutable parameters
/// and a small state (`CONTRIBUTING.md` §1).
#[derive(Clone, Debug)]
pub struct NonMinimumPhaseFunnel<Mo, const N: usize, const L: usize, const M: usize> {
    /// Fixed after setup.
    pub params: NonMinimumPhaseParams<Mo, N, L, M>,
    /// Changed by every step.
    pub state: NonMinimumPhaseState<M>,
}

impl<Mo, const N: usize, const L: usize, const M: usize> NonMinimumPhaseFunnel<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// The law for the schedule built along the reference.
    pub fn new(params: NonMinimumPhaseParams<Mo, N, L, M>) -> Self {
        let d = params.design;
        Self {
            params,
            state: NonMinimumPhaseState {
                counters: FunnelCounters::default(),
                last: ChainLevels::default(),
                output_rate: RateObserver::new(d.rate_time_constant),
                sensor: ComplementaryFilter::new(d.sensor_time_constant),
                momentum: MomentumObserver::new([
                    d.rate_time_constant,
                    d.residual_time_constant,
                    d.smoothing_time_constant,
                ]),
                first_breach: None,
                bias: d.adaptive_bias.map(AdaptiveBias::new),
                start: None,
                resumed: false,
                replan: None,
            },
        }
    }

    /// How often the boundary behaviour was used so far.
    pub fn counters(&self) -> FunnelCounters {
        self.state.counters
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> NonMinimumPhaseParams<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// One step of the law: the command for `meas` into `out`, the state advanced.
    ///
    /// # Allocation
    /// None.
    pub fn step(
        &self,
        state: &mut NonMinimumPhaseState<M>,
        meas: &Measurement<N, M>,
        out: &mut Command<M>,
    ) {
        *out = feedback_command(meas, |status| self.feedback(state, meas, status));
        state.counters.record(out.status);
        if state.first_breach.is_none() && out.status.contains(ControlStatus::FUNNEL_BREACH) {
            state.first_breach = Some(FirstBreach::of_levels(
                meas.t.as_secs_f64(),
                &ChainLevels::NAMES,
                &state.last.magnitudes(),
            ));
        }
    }

    /// u_fb and the tracking error for the measurement (the error the funnel acts on: the
    /// filtered tip sensor against the reference output, with y's funnel radius; while a
    /// re-planned reference lasts, that radius plus ‖d(t)‖), status bits into `status`.
    ///
    /// At the first sample after a resume whose output error is outside the prescribed funnel
    /// the step is made twice: once to measure the state against the reference in force, then,
    /// from the state before it, on the reference re-planned from that measurement
    /// ([`Replan`]), with the level funnels' widening chosen again so that it holds the plan's
    /// offset ‖d(t0)‖ at most at one half of the widened radius. At the first sample of a run
    /// whose levels do not fit the prescribed level funnels, the step is made again on a start
    /// planned from the measurement inside a share of the prescribed funnel
    /// ([`Self::planned_start`]).
    ///
    /// # Allocation
    /// None.
    pub fn feedback(
        &self,
        state: &mut NonMinimumPhaseState<M>,
        meas: &Measurement<N, M>,
        status: &mut ControlStatus,
    ) -> (Vector<M>, Option<Tracking<M>>) {
        if !state.resumed {
            if state.start.is_some() {
                return self.chain_feedback(state, meas, status, &mut None, None);
            }
            return self.planned_start(state, meas, status);
        }
        let before = *state;
        let mut probe_status = *status;
        let mut probe = None;
        let first = self.chain_feedback(state, meas, &mut probe_status, &mut probe, None);
        match probe.as_ref().and_then(Replan::choose) {
            Some(plan) => {
                *state = before;
                state.replan = Some(plan);
                // The chains start on the plan at zero, but the observers restarted at the gap
                // still converge on the state it left: the widening is chosen again, on the
                // plan's offset too (below), so that the chains act on that at the scale of the
                // error instead of the prescribed funnel's.
                state.start = None;
                self.chain_feedback(state, meas, status, &mut None, None)
            }
            None => {
                *status = probe_status;
                first
            }
        }
    }

    /// The first sample of a run (`docs/funnel-feedback.md` §5d): where its levels fit the
    /// prescribed level funnels (G = 1) the step as measured; otherwise, for the largest law's
    /// share F′ of [`PLAN_SPLITS`] whose plan from the measurement keeps ‖d‖ within
    /// [`PLAN_FILL`] of the rest of the prescribed funnel, whose drift on the top levels fits
    /// [`PLAN_DRIFT_SHARE`] of their authority on ρ̃ ([`Replan::choose_within_where`]) and whose
    /// levels then fit their funnels on F′ ρ_y, the step on that plan; where none does, the
    /// widened start of [`StartWidening::choose_first`].
    ///
    /// # Allocation
    /// None (at most 1 + [`PLAN_SPLITS`]`.len()` steps, at the first sample only).
    fn planned_start(
        &self,
        state: &mut NonMinimumPhaseState<M>,
        meas: &Measurement<N, M>,
        status: &mut ControlStatus,
    ) -> (Vector<M>, Option<Tracking<M>>) {
        let before = *state;
        let mut probe_status = *status;
        let mut probe = None;
        let first = self.chain_feedback(state, meas, &mut probe_status, &mut probe, None);
        if let Some(start) = probe {
            let error = start.error[0].norm();
            let rho = self.funnel.radius(start.t0);
            let p_norm = start.outputs.row(M - 1).norm();
            let c = super::certificate::funnel_growth_rate(&self.funnel);
            let d = &self.design;
            let mut unit = ControlStatus::OK;
            let drift_limit = PLAN_DRIFT_SHARE * d.top.scaled(d.top.linear_point(), &mut unit);
            for split in PLAN_SPLITS {
                let fill = PLAN_FILL * (1.0 - split) * rho;
                // No plan inside the envelope can start on the measured χ where the undershoot
                // it needs exceeds what the envelope allows (`PlannedStart::undershoot_need`).
                let need = PlannedStart::undershoot_need(start.chi, start.lambda, p_norm, fill, c);
                if error >= fill || need.is_nan() || need > 1.0 {
                    continue;
                }
                let growth_share = PlannedStart::growth_share(&self.funnel, start.t0, split);
                if growth_share.is_nan() || growth_share > 1.0 {
                    continue;
                }
                let envelope =
                    |s: f64| PLAN_FILL * PlannedStart::envelope(&self.funnel, start.t0, split, s);
                // The authority condition (§5d): the plan's acceleration A d″ is a drift on the
                // top levels, in level units on ρ̃ = ρ_y − envelope relative to the gain k.
                let scale = |i: usize, s: f64| {
                    let t = start.t0 + s;
                    let rho_tilde = self.funnel.radius(t)
                        - PlannedStart::envelope(&self.funnel, start.t0, split, s);
                    let per_level = if i + 1 == M {
                        d.scale_chi * d.omega * d.omega * d.omega
                    } else {
                        d.scale_other * d.omega * d.omega
                    };
                    // At the planned start's full gain ([`ChainDesign::started_gain_factor`]).
                    1.0 / (per_level * rho_tilde * d.gain)
                };
                let Some(plan) =
                    // No input share: the authority condition bounds what the plan's
                    // acceleration does to the chains, in the chains' own units (§5d claim 4).
                    Replan::choose_within_where(&start, f64::INFINITY, envelope, |plan| {
                        plan.level_drift(scale) <= drift_limit
                    })
                else {
                    continue;
                };
                let planned = PlannedStart {
                    split,
                    duration: plan.duration,
                    envelope_share: PLAN_FILL * plan.envelope_share(envelope),
                    demanded_input: plan.demanded_input,
                    growth_share,
                    top_drift: plan.level_drift(scale),
                };
                let after_probe = *state;
                *state = before;
                state.replan = Some(plan);
                let mut planned_status = *status;
                let out =
                    self.chain_feedback(state, meas, &mut planned_status, &mut None, Some(planned));
                if state.start.is_some_and(|s| s.holds) {
                    *status = planned_status;
                    return out;
                }
                *state = after_probe;
            }
        }
        *status = probe_status;
        first
    }

    /// [`Self::feedback`] on the reference in force (re-planned or not); at a resume whose
    /// output error is outside the prescribed funnel, what a re-plan starts from into `probe`.
    ///
    /// # Allocation
    /// None.
    fn chain_feedback(
        &self,
        state: &mut NonMinimumPhaseState<M>,
        meas: &Measurement<N, M>,
        status: &mut ControlStatus,
        probe: &mut Option<PlanStart<M>>,
        planned: Option<PlannedStart>,
    ) -> (Vector<M>, Option<Tracking<M>>) {
        let t = meas.t.as_secs_f64();
        let mut s = self.schedule.at(t, status);
        // A re-planned reference offsets y_ref by d(t) while it lasts (`super::replan`).
        if state.replan.is_some_and(|p| !p.active(t)) {
            state.replan = None;
        }
        let plan = state.replan.map(|p| p.at(t));
        if let Some(at) = &plan {
            for (y, d) in s.y.iter_mut().zip(&at.offset) {
                *y += d;
            }
        }
        let d = &self.design;
        let (q, v) = (&meas.q, &meas.v);
        // The nominal model at the measured state, evaluated once for every level; of Ṁ[v] v
        // and the momentum-rate partials only the rows the momentum selector reads.
        // Filled in place, not returned by `StateTerms::of_rows`: the move cost ≈ 110
        // instructions of `memcpy` a step (`docs/benchmarks.md`, sixth pass).
        let mut terms = StateTerms::zeros();
        terms.momentum_rows = self.coords.momentum_rows();
        self.model.state_terms(q, v, &mut terms);
        let mut dev = s.deviation_from(&terms, &self.coords, q, v, &meas.y);
        // The tip sensor through the complementary filter with the kinematic rate δy'.
        dev.y[0] = state.sensor.update(t, &meas.y, &(dev.y[1] + s.y[1])) - s.y[0];
        // The momentum residual r̂ (what the nominal model's η2' misses) and its exact rate:
        // level 1 = χ' + n r̂, level 2 its derivative χ'' + n' r̂ + n r̂'.
        let eta2 = dev.eta2[0] + s.eta2[0];
        let (r_hat, dr_hat) = state.momentum.update(t, eta2, dev.eta2[1] + s.eta2[1]);
        // δy'' from the measured velocities; the accelerations of the nominal model that go
        // with it (and, with `residual_acceleration`, the residual r̂ in the unactuated
        // momentum's direction, which δy'' does not see) give δz'' and δη2''.
        dev.y[2] = state.output_rate.rate(t, &dev.y[1]);
        let residual = d.residual_acceleration.then_some(r_hat);
        let accel = self.acceleration(&terms, &(s.y[2] + dev.y[2]), residual, status);
        dev.z[2] = (self.coords.position * accel)[0] - s.z[2];
        dev.eta2[2] =
            self.coords
                .momentum_rate_derivative_from(&self.model, &terms, (q, v), &accel)[0]
                - s.eta2[2];
        if let Some(bias) = state.bias.as_mut() {
            let scale = s.p.dot(&s.kappa[0]).signum() * s.kappa[0].norm();
            let c = self.schedule.directions.row(0).transpose();
            let regressor = Vector::<2>::new(s.kappa[0].dot(&dev.y[1]), scale * c.dot(&dev.y[1]));
            let at_rest = s.z[1].abs() < bias.rest_tolerance() && s.y[1].norm() < 1e-9;
            let b = bias.update(t, &regressor, s.n[0] * r_hat, at_rest);
            s.apply_bias(b, &self.schedule.directions);
        }
        let [mut chi, model1, model2] = s.new_output(&dev);
        let mut chi1 = model1 + s.n[0] * r_hat;
        let mut chi2 = model2 + s.n[1] * r_hat + s.n[0] * dr_hat;
        // Against a re-planned reference, χ − χ_p: the new output above took δy − d, so what is
        // left to subtract is χ_p − kᵀd and its rates.
        let planned_chi = if let Some(at) = &plan {
            let (k, d) = (&s.k, &at.offset);
            let offset = k[0].dot(&d[0]);
            chi -= at.chi[0] - offset;
            chi1 -= at.chi[1] - k[1].dot(&d[0]) - k[0].dot(&d[1]);
            chi2 -= at.chi[2] - k[2].dot(&d[0]) - 2.0 * k[1].dot(&d[1]) - k[0].dot(&d[2]);
            at.chi[0] - offset
        } else {
            0.0
        };
        let (w2, w3) = (d.omega * d.omega, d.omega * d.omega * d.omega);
        let mut signals = ChainSignals {
            chi: [chi, chi1, chi2],
            other: [[0.0; 2]; M],
            lambda: s.lambda,
        };
        for (j, slot) in signals.other.iter_mut().enumerate().take(M - 1) {
            let c = self.schedule.directions.row(j).transpose();
            *slot = [c.dot(&dev.y[0]), c.dot(&dev.y[1])];
        }
        // Hypothesis (I): the level funnels start wide enough for the first sample's levels,
        // and again for the first after a gap or a restart (`super::start`); ρ̃ = ρ_y when
        // the start fits. An error outside the funnel of y re-opens that funnel too.
        let prescribed = self.funnel.radius(t);
        let resumed = std::mem::take(&mut state.resumed);
        if let Some(start) = state.start {
            let restarted = t < start.t0;
            if restarted || (resumed && !self.inside(&start, &signals, &dev.y[0], t)) {
                state.start = None;
                // The output error outside the prescribed funnel at a resume (against the
                // reference in force): what a re-plan starts from, against y_ref itself. Levels
                // outside with the error inside (a short gap, the machine's own) are met by the
                // widening below: re-planning those during the motion, with the frozen
                // coefficients of t0, lost the loop under load.
                // While a plan is in force a resume does not re-plan: a plan made mid-way
                // through another's correction (the load's short gaps in two processes) jumped
                // the input to 2.4 N·m and lost the loop; the widening below re-opens the funnel
                // of y − d from the error instead.
                let error_outside = dev.y[0].norm() >= prescribed && plan.is_none();
                let offset = plan.map_or([Vector::<M>::zeros(); 3], |at| at.offset);
                let mut outputs = self.schedule.directions;
                outputs.set_row(M - 1, &s.p.transpose());
                *probe = (resumed && !restarted && error_outside).then(|| PlanStart {
                    t0: t,
                    error: [dev.y[0] + offset[0], dev.y[1] + offset[1]],
                    chi: chi + planned_chi,
                    lambda: s.lambda,
                    outputs,
                    inverse_gain: s.gain_inv * outputs,
                });
            }
        }
        let start = match state.start {
            Some(start) => start,
            None => {
                let error = dev.y[0].norm();
                let mut start = if let Some(plan) = planned {
                    // A start planned inside the prescribed funnel: the chains on F′ ρ_y(t0)
                    // against y_ref + d (`docs/funnel-feedback.md` §5d).
                    let share = d.start_share(&signals, plan.split * prescribed);
                    StartWidening::planned(&self.funnel, t, plan, share)
                } else if resumed {
                    // After a gap: the smallest widening that puts the error and every level at
                    // most at REOPENED_LEVEL of its funnel (`docs/faults.md` §2); on a plan,
                    // the plan's offset ‖d‖ too.
                    let offset = plan.map_or(0.0, |at| at.offset[0].norm());
                    StartWidening::choose(&self.funnel, t, error, |r| {
                        let levels = d.largest_level(&signals, &dev.y[0], r);
                        // NaN (a non-finite level) stays NaN: no widening fits it.
                        let share = if levels.is_nan() {
                            levels
                        } else {
                            levels.max(offset / r)
                        };
                        START_MARGIN / REOPENED_LEVEL * share
                    })
                } else {
                    let start = StartWidening::choose_first(&self.funnel, t, error, |r| {
                        d.start_share(&signals, r)
                    });
                    if start.factor > 1.0 {
                        // What a start planned from the measurement starts from.
                        let mut outputs = self.schedule.directions;
                        outputs.set_row(M - 1, &s.p.transpose());
                        *probe = Some(PlanStart {
                            t0: t,
                            error: [dev.y[0], dev.y[1]],
                            chi,
                            lambda: s.lambda,
                            outputs,
                            inverse_gain: s.gain_inv * outputs,
                        });
                    }
                    start
                };
                start.after_gap = resumed;
                state.start = Some(start);
                start
            }
        };
        let rho = start.radius(&self.funnel, t);
        // After a gap the gain follows the widened radius, k (ε∞/ρ̃)^β, so that a loop that
        // resumes far from its reference corrects gently (the input bound of `docs/faults.md`);
        // at the first sample [`ChainDesign::started_gain_factor`].
        let share = if start.after_gap {
            d.gain_factor(&self.funnel, t) * (prescribed / rho).powf(d.funnel_gain_exponent)
        } else {
            d.started_gain_factor(&self.funnel, t, start.factor)
        };
        let k = d.gain * share;
        let ([e0, e1, e2], levels) = d.levels(&signals, rho, status);
        let mut cmd = Vector::<M>::zeros();
        // The level funnels' scalings ϕχ = 1/(βχ ρ̃) and ϕc = 1/(βc ρ̃) of [`ChainDesign::levels`].
        let phi_chi = 1.0 / (d.scale_chi * rho);
        cmd[M - 1] = w3 / phi_chi * k * d.top.scaled(e2, status);
        let phi_other = 1.0 / (d.scale_other * rho);
        let mut other = [0.0f64; 2];
        for (j, [e0, e1]) in levels.iter().copied().enumerate().take(M - 1) {
            cmd[j] = w2 / phi_other * k * d.top.scaled(e1, status);
            other = [other[0].max(e0.abs()), other[1].max(e1.abs())];
        }
        state.last = ChainLevels {
            chi,
            chi_levels: [e0, e1, e2],
            other_levels: other,
        };
        // Against y_ref itself, in the funnel of y widened by the plan's offset while it lasts:
        // ‖δy‖ ≤ ‖d‖ + ‖δy − d‖.
        // A planned start's offset lies within the prescribed funnel's share left to it (§5d):
        // that funnel is reported, not widened.
        let (error, opened) = match &plan {
            Some(at) if start.plan.is_some() => (dev.y[0] + at.offset[0], 0.0),
            Some(at) => (dev.y[0] + at.offset[0], at.offset[0].norm()),
            None => (dev.y[0], 0.0),
        };
        let tracking = Tracking {
            e: error,
            funnel: start.output_radius(prescribed, rho) + opened,
        };
        let u = -(s.gain_inv * cmd);
        (u, Some(tracking))
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> NonMinimumPhaseParams<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// Whether the error `dy` and every level of the chains (`signals`) are strictly inside
    /// their funnels at `t` under the widening `start` in force: after a gap the law keeps that
    /// widening then (no jump of the command), and chooses it again from the error otherwise.
    ///
    /// # Allocation
    /// None.
    fn inside(
        &self,
        start: &StartWidening,
        signals: &ChainSignals<M>,
        dy: &Vector<M>,
        t: f64,
    ) -> bool {
        let rho = start.radius(&self.funnel, t);
        let output = dy.norm() / start.output_radius(self.funnel.radius(t), rho);
        output < 1.0 && self.design.largest_level(signals, dy, rho) < 1.0
    }

    /// The accelerations of the nominal model at the state of `terms` (the model's terms at the
    /// measured (q, v)) whose output acceleration is `ddy`: v' = a0 + W S⁻¹ (ddy − b), plus,
    /// with `residual` = Some(r), the acceleration change that carries the momentum residual r
    /// ([`residual_acceleration`], from the same factorizations of M and G M⁻¹ Gᵀ). Where the
    /// nominal dynamics cannot be evaluated (a measurement far off the model's manifold) the
    /// zero-input accelerations or zero, with [`ControlStatus::BAD_MEASUREMENT`].
    ///
    /// # Allocation
    /// None.
    pub fn acceleration(
        &self,
        terms: &StateTerms<N, L, M>,
        ddy: &Vector<M>,
        residual: Option<f64>,
        status: &mut ControlStatus,
    ) -> Vector<N> {
        // Written into storage here rather than returned: the move of the dynamics and its
        // factors cost more than their products (`docs/benchmarks.md`, sixth pass).
        let mut dynamics = AffineDynamics::zeros();
        let mut factors = DynamicsFactors::zeros();
        let zero_force = Vector::zeros();
        if AffineDynamics::from_terms_into(terms, &zero_force, &mut dynamics, &mut factors).is_err()
        {
            status.insert(ControlStatus::BAD_MEASUREMENT);
            return Vector::<N>::zeros();
        }
        let mut accel = match dynamics.servo_input(ddy) {
            Some(u) => dynamics.acceleration(&u),
            None => {
                status.insert(ControlStatus::BAD_MEASUREMENT);
                dynamics.a0
            }
        };
        if let Some(r) = residual {
            let output = &terms.output_jacobian;
            match residual_from_factors(&dynamics, &factors, output, &self.coords, r) {
                Some(da) => accel += da,
                None => status.insert(ControlStatus::BAD_MEASUREMENT),
            }
        }
        accel
    }
}

/// The acceleration change that carries the momentum residual `r` (the part of the unactuated
/// momentum's rate the nominal model misses) and nothing else: Δa with G Δa = 0 (the
/// constraints), h′ Δa = 0 (the output acceleration, which the law's rate observer already
/// sees) and N M Δa = r, i.e. the solution of [G; h′; N M] Δa = (0, 0, r) (the chart matrix of
/// `InternalCoordinates::recover`), at the configuration q of the nominal `model`. Added to the
/// accelerations level 2 differentiates along, it makes level 2 the rate of level 1 on the
/// true plant up to the observer's lag (`docs/funnel-feedback.md` §4). `None` where M or
/// G M⁻¹ Gᵀ is not positive definite or S is singular.
///
/// # Allocation
/// None.
pub fn residual_acceleration<Mo, const N: usize, const L: usize, const M: usize>(
    model: &Mo,
    coords: &InternalCoordinates<N, 1>,
    q: &Vector<N>,
    r: f64,
) -> Option<Vector<N>>
where
    Mo: Model<N, L, M>,
{
    let terms = StateTerms::of(model, q, &Vector::zeros());
    let (dynamics, factors) = AffineDynamics::from_terms_factored(&terms, &Vector::zeros()).ok()?;
    residual_from_factors(&dynamics, &factors, &terms.output_jacobian, coords, r)
}

/// [`residual_acceleration`] through the factorizations the dynamics made, instead of an
/// elimination of the N×N chart matrix (`docs/benchmarks.md`, issue 24). With P the
/// constrained response ([`DynamicsFactors::constrained_response`]: G P = 0) and
/// W = P B, S = h′ W of `dynamics`: Δa = s (I − W S⁻¹ h′) P Nᵀ. Then G Δa = 0 (G P = 0,
/// G W = 0), h′ Δa = s (h′ P Nᵀ − S S⁻¹ h′ P Nᵀ) = 0, and, because N Gᵀ = 0 and N B = 0 (the
/// momentum selector's defining property), N M P = N and N M W = 0, so N M Δa = s N Nᵀ = r
/// with s = r / (N Nᵀ). `None` where S is singular.
fn residual_from_factors<const N: usize, const L: usize, const M: usize>(
    dynamics: &AffineDynamics<N, L, M>,
    factors: &DynamicsFactors<N, L>,
    output: &Matrix<M, N>,
    coords: &InternalCoordinates<N, 1>,
    r: f64,
) -> Option<Vector<N>> {
    let response = factors.constrained_response(&coords.momentum.transpose());
    let correction = solve_vector(&dynamics.gain, &(output * response))?;
    Some((response - dynamics.w * correction) * (r / coords.momentum.norm_squared()))
}

/// The residual of the momentum rate, d = η2'_true − η2'(q, v) (the part of the unactuated
/// momentum's rate the nominal model does not explain), estimated without differentiating a
/// measurement: a momentum observer ξ' = η2'(q, v) + r1, r1 = (η2 − ξ)/τ1 (r1 is then the
/// first-order low-pass of d with τ1), followed by two low-pass stages r2' = (r1 − r2)/τ2 and
/// r̂' = (r2 − r̂)/τ3. The rate r̂' is known exactly and reads r2, not r1: the measured
/// momentum's noise, which r1 carries unfiltered (times 1/τ1), reaches the law's level 2 only
/// through the low-pass τ2 (`docs/funnel-feedback.md` §4). With τ3 = 0 there is no third
/// stage: r̂ = r2, r̂' = (r1 − r2)/τ2.
///
/// The first stage is sampled as the low-pass of the step's mean residual, r1 ← r1 + (1 −
/// e^{−Δt/τ1}) (d̄ − r1) with d̄ = Δη2/Δt − ½ (η2'(t_prev) + η2'(t)): at a constant Δt this is
/// the observer of ξ (the same numbers up to rounding), and unlike an ξ carried between steps
/// its fixed point r1 = d does not depend on Δt, so a longer step (a state the controller
/// missed on a loaded machine) does not read as a jump of the residual (`docs/faults.md` §2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumObserver {
    tau: [DecayFactor; 3],
    /// η2 and η2'(q, v) at the last sample: what the next step's mean residual d̄ is read from.
    momentum: f64,
    rate: f64,
    correction: f64,
    filtered: f64,
    smoothed: f64,
    /// The third stage's last rate r̂': what [`Self::resume`] continues.
    smoothed_rate: f64,
    t_prev: Option<f64>,
}

impl MomentumObserver {
    /// An observer with the time constants (τ1, τ2, τ3) (s; τ1, τ2 > 0, τ3 ≥ 0, 0 for no
    /// third stage); it starts at its first sample with zero residual.
    pub fn new(tau: [f64; 3]) -> Self {
        Self {
            tau: tau.map(DecayFactor::new),
            momentum: 0.0,
            rate: 0.0,
            correction: 0.0,
            filtered: 0.0,
            smoothed: 0.0,
            smoothed_rate: 0.0,
            t_prev: None,
        }
    }

    /// After a gap in the samples: no residual is read across the gap (the next sample only
    /// starts the next step's difference); the residual's stages (r1, r2, r̂) and the rate r̂'
    /// are kept, so r̂ and r̂' continue where they were (bumpless: a zero r̂' at that sample
    /// moved level 2 by n r̂', 30 units of its funnel on B-mismatch during the motion).
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.t_prev = None;
    }

    /// Feeds the measured momentum η2 and the model's rate η2'(q, v) at time t; returns
    /// (r̂, r̂').
    ///
    /// # Allocation
    /// None.
    pub fn update(&mut self, t: f64, eta2: f64, model_rate: f64) -> (f64, f64) {
        // The third stage's rate is its change over the step divided by Δt (exact for the
        // sampled stage, → (r2 − r̂)/τ3 for Δt ≪ τ3); its value at the end of the step,
        // e^{−Δt/τ3} times that, would vanish for Δt ≫ τ3.
        let (first, third_rate) = match self.t_prev.filter(|&tp| t > tp) {
            Some(tp) => {
                let dt = t - tp;
                // The mean residual over the step: the momentum's change less the trapezoidal
                // rule in the model rate (the part that varies along the reference), exact to
                // O(Δt²) on the nominal model.
                let residual = (eta2 - self.momentum) / dt - 0.5 * (self.rate + model_rate);
                let first = self.correction + self.tau[0].at(dt) * (residual - self.correction);
                self.filtered += self.tau[1].at(dt) * (first - self.filtered);
                let step = if self.tau[2].tau() > 0.0 {
                    self.tau[2].at(dt) * (self.filtered - self.smoothed)
                } else {
                    0.0
                };
                self.smoothed += step;
                self.smoothed_rate = step / dt;
                (first, self.smoothed_rate)
            }
            None => {
                // Time that does not advance is a restarted plant: its residual is not the old
                // one. The first sample (all zero), or one after [`Self::resume`], keeps them.
                if self.t_prev.is_some() {
                    self.correction = 0.0;
                    self.filtered = 0.0;
                    self.smoothed = 0.0;
                    self.smoothed_rate = 0.0;
                }
                (self.correction, self.smoothed_rate)
            }
        };
        self.momentum = eta2;
        self.rate = model_rate;
        self.correction = first;
        self.t_prev = Some(t);
        if self.tau[2].tau() > 0.0 {
            (self.smoothed, third_rate)
        } else {
            (self.filtered, (first - self.filtered) / self.tau[1].tau())
        }
    }
}

/// The tip output from its sensor and the rate of the nominal kinematics: ŷ' = h'(q) v +
/// (y − ŷ)/τ. The sensor's noise is low-passed with τ; the motion the kinematics explain passes
/// without lag (`docs/funnel-feedback.md` §4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComplementaryFilter<const K: usize> {
    tau: DecayFactor,
    estimate: Vector<K>,
    rate: Vector<K>,
    t_prev: Option<f64>,
}

impl<const K: usize> ComplementaryFilter<K> {
    /// A filter with time constant τ (s, > 0); it starts at its first sample.
    pub fn new(tau: f64) -> Self {
        Self {
            tau: DecayFactor::new(tau),
            estimate: Vector::<K>::zeros(),
            rate: Vector::<K>::zeros(),
            t_prev: None,
        }
    }

    /// After a gap in the samples: the estimate starts over at the next sensor sample.
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.t_prev = None;
    }

    /// Feeds the sensor sample y and the kinematic rate at time t; returns the estimate.
    ///
    /// # Allocation
    /// None.
    pub fn update(&mut self, t: f64, y: &Vector<K>, rate: &Vector<K>) -> Vector<K> {
        match self.t_prev.filter(|&tp| t > tp) {
            Some(tp) => {
                let dt = t - tp;
                self.estimate += (self.rate + rate) * (0.5 * dt);
                self.estimate += (y - self.estimate) * self.tau.at(dt);
            }
            None => self.estimate = *y,
        }
        self.rate = *rate;
        self.t_prev = Some(t);
        self.estimate
    }
}

/// The rate of a measured signal from its samples: a first-order filter with time constant τ
/// (the "disturbance observer" of `docs/funnel-feedback.md` §4), exact for ramps at any
/// sample period: with β = 1 − e^{−Δt/τ}, the rate is the low-pass of the difference
/// quotient, rate ← rate + β ((x − x_prev)/Δt − rate). (At a constant Δt this equals the
/// filter x_f ← x_f + β (x − x_f) with rate β (x − x_f)/Δt, up to rounding; unlike that form
/// its fixed point on a ramp does not depend on Δt, so a longer step, a state missed on a
/// loaded machine, does not bump the rate.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateObserver<const K: usize> {
    tau: DecayFactor,
    /// The last sample: what the next difference quotient is read from.
    last: Vector<K>,
    t_prev: Option<f64>,
    /// The last rate returned: what [`Self::resume`] continues.
    rate: Vector<K>,
}

impl<const K: usize> RateObserver<K> {
    /// An observer with time constant τ (s, > 0); it starts at the first sample with rate 0.
    pub fn new(tau: f64) -> Self {
        Self {
            tau: DecayFactor::new(tau),
            last: Vector::<K>::zeros(),
            t_prev: None,
            rate: Vector::<K>::zeros(),
        }
    }

    /// After a gap in the samples: instead of reading the whole change across the gap as one
    /// rate, the next sample only starts the next difference, and the rate continues from its
    /// last value (bumpless).
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.t_prev = None;
    }

    /// Feeds the sample x at time t (s) and returns the rate estimate (unit of x per s).
    ///
    /// # Allocation
    /// None.
    pub fn rate(&mut self, t: f64, x: &Vector<K>) -> Vector<K> {
        match self.t_prev.filter(|&tp| t > tp) {
            Some(tp) => {
                let dt = t - tp;
                let quotient = (x - self.last) / dt;
                self.rate += (quotient - self.rate) * self.tau.at(dt);
            }
            // Time that does not advance is a restarted plant: its rate starts over at 0. The
            // first sample (rate 0), or one after [`Self::resume`], keeps the rate.
            None if self.t_prev.is_some() => self.rate = Vector::<K>::zeros(),
            None => {}
        }
        self.last = *x;
        self.t_prev = Some(t);
        self.rate
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> ControlLaw<N, M>
    for NonMinimumPhaseFunnel<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// # Allocation
    /// None.
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.params.step(&mut self.state, meas, out);
    }

    /// A(e)/e of the χ-chain's levels of the last step: α(e0²), α(e1²) and the top level's
    /// (sampled) gain (saturated like the law).
    fn gains(&self, out: &mut [f64]) {
        let mut ignored = ControlStatus::OK;
        let d = &self.params.design;
        let [e0, e1, e2] = self.state.last.chi_levels;
        let top = if e2 == 0.0 {
            1.0
        } else {
            d.top.scaled(e2, &mut ignored) / e2
        };
        let values = [
            d.alpha.eval(e0 * e0, &mut ignored),
            d.alpha.eval(e1 * e1, &mut ignored),
            top,
        ];
        for (slot, a) in out.iter_mut().zip(values) {
            *slot = a;
        }
    }

    fn first_breach(&self) -> Option<FirstBreach> {
        self.state.first_breach
    }

    /// The setup certificate with the first sample's check of hypothesis (I) under `initial`.
    fn certificate(&self) -> Option<serde_json::Value> {
        let mut value = serde_json::to_value(&self.params.certificate).ok()?;
        if let (Some(map), Some(start)) = (value.as_object_mut(), self.state.start) {
            map.insert("initial".into(), serde_json::to_value(start).ok()?);
        }
        Some(value)
    }

    /// The rate observer, the tip sensor's filter and the momentum observer start over on the
    /// next sample; the momentum residual r̂ and the adaptive bias (estimate and b) are kept;
    /// the next step keeps the widening of the level funnels in force while every level is
    /// inside its funnel, else chooses it again from the error, and an error outside the
    /// funnel re-opens it ([`StartWidening`]).
    fn resume(&mut self) {
        self.state.resume();
    }
}

#[cfg(test)]
mod tests {
    use super::{MomentumObserver, RateObserver};
    use funnelrt_shared::model::Vector;

    /// A ramp of slope 0.3 sampled at 1 kHz, a 200 ms gap, the ramp again with an offset (the
    /// plant moved on): the resumed observer goes on at the ramp's rate from its first sample,
    /// where the gap read as one step would give the offset as a rate.
    #[test]
    fn a_resumed_rate_observer_continues_the_rate_instead_of_reading_the_gap() {
        let ramp = |t: f64, offset: f64| Vector::<1>::new(0.3 * t + offset);
        let run = |resume: bool| {
            let mut obs = RateObserver::<1>::new(0.005);
            for k in 0..200 {
                let t = k as f64 * 1e-3;
                obs.rate(t, &ramp(t, 0.0));
            }
            if resume {
                obs.resume();
            }
            [0.4, 0.401, 0.402].map(|t| obs.rate(t, &ramp(t, 0.01))[0])
        };
        for r in run(true) {
            assert!((r - 0.3).abs() < 1e-9, "resumed rate {r}");
        }
        let across = run(false)[0];
        assert!(
            (across - 0.3).abs() > 0.04,
            "the gap read as a step: {across}"
        );
    }

    /// A ramp of slope 0.3 at 1 kHz, then steps of 2, 3 and 4 ms (states missed, no resume):
    /// the rate stays the ramp's; the observer that carried a lag sustaining the last rate at
    /// the last Δt read the first 4 ms step as 1.17 times the slope.
    #[test]
    fn a_longer_step_does_not_bump_the_rate() {
        let mut obs = RateObserver::<1>::new(0.005);
        let mut t = 0.0;
        for _ in 0..200 {
            obs.rate(t, &Vector::<1>::new(0.3 * t));
            t += 1e-3;
        }
        for dt in [2e-3, 3e-3, 4e-3, 1e-3] {
            t += dt;
            let r = obs.rate(t, &Vector::<1>::new(0.3 * t))[0];
            assert!((r - 0.3).abs() < 1e-9, "after a {dt} s step: {r}");
        }
    }

    /// A constant residual d (η2 = d t, zero model rate) at 1 kHz, then a 4 ms step: r̂ stays d
    /// and r̂' zero; the observer of ξ carried between steps read it as r1 = 0.76 d.
    #[test]
    fn a_longer_step_does_not_bump_the_residual() {
        let d = 0.3;
        let mut obs = MomentumObserver::new([0.005, 0.01, 0.005]);
        let mut t = 0.0;
        for _ in 0..500 {
            obs.update(t, d * t, 0.0);
            t += 1e-3;
        }
        for dt in [4e-3, 1e-3, 3e-3] {
            t += dt;
            let (r_hat, dr_hat) = obs.update(t, d * t, 0.0);
            assert!((r_hat - d).abs() < 1e-9, "after a {dt} s step: r̂ = {r_hat}");
            assert!(dr_hat.abs() < 1e-6, "after a {dt} s step: r̂' = {dr_hat}");
        }
    }

    /// A residual ramping at 0.5/s: after a resume, r̂' at the first sample is the last one
    /// (bumpless), not zero.
    #[test]
    fn a_resumed_momentum_observer_continues_the_residuals_rate() {
        let mut obs = MomentumObserver::new([0.005, 0.01, 0.005]);
        let eta2 = |t: f64| 0.25 * t * t;
        let mut last = (0.0, 0.0);
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            last = obs.update(t, eta2(t), 0.0);
        }
        obs.resume();
        let (r_hat, dr_hat) = obs.update(0.6, eta2(0.6), 0.0);
        assert_eq!(
            (r_hat, dr_hat),
            last,
            "the resumed sample continues r̂ and r̂'"
        );
        assert!((dr_hat - 0.5).abs() < 0.05, "r̂' = {dr_hat}");
    }

    /// Feeds `eta2(k)` at `rate_hz` with a zero model rate; returns every (r̂, r̂').
    fn run(
        tau: [f64; 3],
        rate_hz: f64,
        steps: usize,
        eta2: impl Fn(usize) -> f64,
    ) -> Vec<(f64, f64)> {
        let mut obs = MomentumObserver::new(tau);
        (0..steps)
            .map(|k| obs.update(k as f64 / rate_hz, eta2(k), 0.0))
            .collect()
    }

    /// Deterministic white noise in [−1, 1) (xorshift), enough for a standard deviation.
    fn noise(k: usize) -> f64 {
        let mut x = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        for _ in 0..3 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
        }
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    fn rms(x: &[(f64, f64)]) -> f64 {
        (x.iter().map(|(_, r)| r * r).sum::<f64>() / x.len() as f64).sqrt()
    }

    #[test]
    fn the_third_stage_recovers_a_constant_residual_and_its_rate_is_its_change_per_step() {
        // η2 = d t with a zero model rate: the residual is d.
        let d = 0.3;
        for rate_hz in [1000.0, 80.0] {
            let out = run(
                [0.005, 0.01, 0.005],
                rate_hz,
                (rate_hz * 0.5) as usize,
                |k| d * k as f64 / rate_hz,
            );
            let (r_hat, dr_hat) = *out.last().unwrap();
            assert!((r_hat - d).abs() < 1e-9, "{rate_hz} Hz: r̂ = {r_hat}");
            assert!(dr_hat.abs() < 1e-6, "{rate_hz} Hz: r̂' = {dr_hat}");
            // The rate is the exact rate of the sampled stage: summed over the steps it gives
            // r̂'s change (the rate at the end of each step would fall short at 80 Hz, where
            // Δt = 12.5 ms exceeds τ3).
            let summed: f64 = out.iter().map(|(_, r)| r / rate_hz).sum();
            assert!(
                (summed - r_hat).abs() < 1e-12,
                "{rate_hz} Hz: {summed} vs {r_hat}"
            );
        }
    }

    #[test]
    fn the_third_stage_low_passes_the_measured_momentums_noise_in_the_rate() {
        let steps = 20_000;
        let two = rms(&run([0.005, 0.01, 0.0], 1000.0, steps, noise)[1000..]);
        let three = rms(&run([0.005, 0.01, 0.005], 1000.0, steps, noise)[1000..]);
        // Two stages pass the noise with 1/(τ1 τ2) per sample; the third stage's rate reads
        // the τ2-filtered value instead: about √(Δt/(2 τ2)) τ2/τ3 = 0.45 of it here.
        assert!(three < 0.6 * two, "r̂' noise {three:.3e} against {two:.3e}");
        assert!(three > 0.2 * two, "r̂' noise {three:.3e} against {two:.3e}");
    }
}

/// The observers and the gain schedule of the law, each against its closed form.
#[cfg(test)]
mod observer_tests {
    use super::{ChainDesign, ComplementaryFilter, RateObserver};
    use crate::funnel::gain::{FunnelGain, TopLevelGain};
    use funnelrt_shared::funnel::ExponentialFunnel;
    use funnelrt_shared::model::Vector;

    /// Feeds `x(t)` at `rate_hz` for `steps` samples; returns every rate estimate.
    fn rates(tau: f64, rate_hz: f64, steps: usize, x: impl Fn(f64) -> f64) -> Vec<f64> {
        let mut obs = RateObserver::<1>::new(tau);
        (0..steps)
            .map(|k| {
                let t = k as f64 / rate_hz;
                obs.rate(t, &Vector::<1>::new(x(t)))[0]
            })
            .collect()
    }

    #[test]
    fn the_rate_observer_is_exact_for_a_ramp_at_any_sample_period() {
        for rate_hz in [1000.0, 80.0, 20.0] {
            let r = rates(0.005, rate_hz, 200, |t| 0.3 - 2.5 * t);
            assert_eq!(r[0], 0.0, "{rate_hz} Hz: the first sample has no rate");
            let last = *r.last().unwrap();
            assert!((last + 2.5).abs() < 1e-9, "{rate_hz} Hz: {last}");
        }
    }

    #[test]
    fn the_rate_observer_answers_a_step_with_its_first_order_decay() {
        // x jumps by h after the first sample: the rate is β h/Δt, then decays by 1 − β per
        // sample, β = 1 − e^{−Δt/τ}; summed over the samples it gives the step.
        let (tau, dt, h) = (0.01, 1e-3, 0.2);
        let r = rates(tau, 1.0 / dt, 400, |t| if t > 0.0 { h } else { 0.0 });
        let beta = 1.0 - (-dt / tau).exp();
        for (k, rk) in r.iter().enumerate().skip(1).take(50) {
            let want = beta * h / dt * (1.0 - beta).powi(k as i32 - 1);
            assert!((rk - want).abs() < 1e-9 * want.abs(), "{k}: {rk} vs {want}");
        }
        let area: f64 = r.iter().map(|rk| rk * dt).sum();
        assert!((area - h).abs() < 1e-9, "{area}");
    }

    #[test]
    fn the_rate_observer_low_passes_a_sine_like_a_first_order_filter() {
        // The derivative of sin ωt through 1/(τ s + 1): amplitude ω/√(1 + (ωτ)²).
        let (tau, omega) = (0.02, 2.0 * std::f64::consts::PI * 10.0);
        let r = rates(tau, 10_000.0, 20_000, |t| (omega * t).sin());
        let amplitude = r[10_000..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let want = omega / (1.0 + (omega * tau).powi(2)).sqrt();
        assert!(
            (amplitude / want - 1.0).abs() < 1e-2,
            "{amplitude} vs {want}"
        );
    }

    #[test]
    fn the_rate_observer_starts_over_when_time_does_not_advance() {
        let mut obs = RateObserver::<1>::new(0.005);
        for k in 0..10 {
            obs.rate(k as f64 * 1e-3, &Vector::<1>::new(k as f64));
        }
        assert_eq!(obs.rate(0.0, &Vector::<1>::new(5.0))[0], 0.0);
        // Restarted on x = 5: a constant has no rate.
        assert_eq!(obs.rate(1e-3, &Vector::<1>::new(5.0))[0], 0.0);
    }

    #[test]
    fn the_complementary_filter_follows_the_kinematics_without_lag() {
        // Exact kinematic rate, noise-free sensor: only the trapezoid's O(Δt²) error remains.
        let mut f = ComplementaryFilter::<1>::new(0.02);
        let dt = 1e-3;
        let mut worst = 0.0f64;
        for k in 0..2000 {
            let t = k as f64 * dt;
            let y = Vector::<1>::new((5.0 * t).sin());
            let rate = Vector::<1>::new(5.0 * (5.0 * t).cos());
            worst = worst.max((f.update(t, &y, &rate) - y)[0].abs());
        }
        assert!(worst < 1e-5, "{worst}");
    }

    #[test]
    fn the_complementary_filter_takes_a_sensor_step_with_its_time_constant() {
        // Kinematics at rest, sensor steps by h: ŷ = h (1 − e^{−t/τ}) on the grid.
        let (tau, dt, h) = (0.02, 1e-3, 0.01);
        let mut f = ComplementaryFilter::<1>::new(tau);
        let zero = Vector::<1>::zeros();
        f.update(0.0, &zero, &zero);
        for k in 1..100 {
            let t = k as f64 * dt;
            let got = f.update(t, &Vector::<1>::new(h), &zero)[0];
            let want = h * (1.0 - (-t / tau).exp());
            assert!((got - want).abs() < 1e-15, "{k}: {got} vs {want}");
        }
    }

    #[test]
    fn a_kinematic_rate_bias_leaves_the_complementary_filter_off_by_about_bias_times_tau() {
        // Steady state of e ← (e + b Δt)(1 − β): e = b Δt (1 − β)/β ≈ b τ.
        let (tau, dt, b) = (0.02, 1e-3, 0.5);
        let mut f = ComplementaryFilter::<1>::new(tau);
        let (y, rate) = (Vector::<1>::new(0.1), Vector::<1>::new(b));
        let mut e = 0.0;
        for k in 0..2000 {
            e = f.update(k as f64 * dt, &y, &rate)[0] - 0.1;
        }
        let beta = 1.0 - (-dt / tau).exp();
        let want = b * dt * (1.0 - beta) / beta;
        assert!((e - want).abs() < 1e-12, "{e} vs {want}");
        assert!((want / (b * tau) - 1.0).abs() < 0.03, "{want}");
    }

    fn design(exponent: f64) -> ChainDesign {
        ChainDesign {
            omega: 12.0,
            gain: 4.0,
            funnel_gain_exponent: exponent,
            alpha: FunnelGain::new(10.0),
            top: TopLevelGain::new(0.5),
            level0_bound: 0.5,
            level1_bound: 1.0,
            reach: 1.0,
            recovery: 1.0,
            scale_other: 0.1,
            scale_chi: 0.99,
            rate_time_constant: 0.005,
            residual_time_constant: 0.01,
            smoothing_time_constant: 0.0,
            residual_acceleration: false,
            sensor_time_constant: 0.02,
            adaptive_bias: None,
            bias_range: None,
        }
    }

    #[test]
    fn the_gain_factor_follows_the_funnel_and_is_one_once_it_has_shrunk() {
        let funnel = ExponentialFunnel {
            eps0: 0.02,
            eps_inf: 0.002,
            tau: 0.2,
        };
        // β = 0: the full gain at every time.
        for t in [0.0, 0.1, 3.0] {
            assert_eq!(design(0.0).gain_factor(&funnel, t), 1.0);
        }
        // β = 0.5: (ε∞/ρ(t))^½ with ρ(t) = (ε0 − ε∞) e^{−t/τ} + ε∞, by hand.
        let d = design(0.5);
        assert!((d.gain_factor(&funnel, 0.0) - 0.1f64.sqrt()).abs() < 1e-15);
        let rho = 0.018 * (-0.5f64).exp() + 0.002;
        assert!((d.gain_factor(&funnel, 0.1) - (0.002 / rho).sqrt()).abs() < 1e-15);
        assert!((d.gain_factor(&funnel, 10.0) - 1.0).abs() < 1e-9);
        // Rising with time, never above 1.
        let k: Vec<f64> = (0..50)
            .map(|i| d.gain_factor(&funnel, i as f64 * 0.02))
            .collect();
        assert!(k.windows(2).all(|w| w[0] < w[1] && w[1] <= 1.0), "{k:?}");
    }
}
