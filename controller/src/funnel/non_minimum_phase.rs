//! The non-minimum-phase funnel law (`docs/funnel-feedback.md` §3–§5): the funnel chain on the
//! new output ỹ = (c_1ᵀ δy, …, c_{M−1}ᵀ δy, χ) of vector relative degree (2, …, 2, 3), with the
//! funnel of each new output sized from the funnel of the original output y so that y stays in
//! its own funnel.
//!
//! Per step, from the measured (q, v, y) and the schedule at t (`docs/funnel-feedback.md` §4):
//!
//! ```text
//! δy = y − y_ref,  δy' = h'(q) v − y_ref',  δz = C q − c − z_ref,  δz' = C v − z_ref'
//! ν  = δz' − hᵀ δy',   χ = l1 δz + ν + kᵀ δy
//! χ'_meas = l1' δz + l1 δz' + ν'_obs + k'ᵀ δy + kᵀ δy'      (ν'_obs: rate observer, τ_d)
//! r̂  = low-pass_τr(χ'_meas − λχ − pᵀδy),   χ' = λχ + pᵀδy + r̂
//! χ'' = λ'χ + λχ' + p'ᵀδy + pᵀδy'
//! χ-chain:  e0 = ϕχ χ,  e1 = ϕχ χ'/ω + α(e0²) e0,  e2 = ϕχ χ''/ω² + α(e1²) e1
//!           v_M = (ω³/ϕχ) k α(e2²) e2
//! other j:  e0 = ϕc c_jᵀδy,  e1 = ϕc c_jᵀδy'/ω + α(e0²) e0,   v_j = (ω²/ϕc) k α(e1²) e1
//! u_fb = −(A S)⁻¹ v
//! ```
//!
//! No model force and no model acceleration enters online: the only acceleration term (ν') is the
//! measured rate of velocity signals, and of its difference to the linear identity
//! χ' = λχ + pᵀδy only the slow part r̂ (the model residual under mismatch) is used; r̂ is the
//! extra term of the funnel bound for y (`docs/funnel-feedback.md` §5).

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::ControlSpec;
use funnelrt_shared::signals::{Command, ControlStatus, Measurement};

use super::feedback_command;
use super::gain::{FunnelCounters, FunnelGain};
use super::schedule::NewOutputSchedule;
use crate::ControlLaw;
use crate::internal::InternalCoordinates;

/// Largest per-sample gain T ω k α of the top level: e ← e (1 − T ω k α) flips sign beyond 2.
/// Measured on B-mismatch (`docs/funnel-feedback.md` §6): a limit of 1 loses the funnel at 70 Hz,
/// 2 holds it down to 60 Hz, 4 and no limit lose it at 70 Hz.
pub const PER_SAMPLE_GAIN_LIMIT: f64 = 2.0;

/// The constants of the chain: time scale, gain and the funnel sizes of the new outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainDesign {
    /// Time scale ω (1/s).
    pub omega: f64,
    /// Top-level gain k (dimensionless).
    pub gain: f64,
    /// α with its saturation.
    pub alpha: FunnelGain,
    /// Design bound ē0 on the χ-chain's level 0.
    pub level0_bound: f64,
    /// Funnel radius of each c_jᵀδy per unit radius of y (dimensionless).
    pub scale_other: f64,
    /// Funnel radius of χ per unit radius of y.
    pub scale_chi: f64,
    /// Time constant of the rate observer for ν' (s).
    pub rate_time_constant: f64,
    /// Time constant of the low-pass on the model residual of χ' (s).
    pub residual_time_constant: f64,
}

impl ChainDesign {
    /// Sizes the new outputs' funnels (`docs/funnel-feedback.md` §5): with R the recovery
    /// factor, ‖δy‖ ≤ R ‖(c_jᵀδy, p̂ᵀδy)‖, each of the M new components is given radius
    /// ρ_y/(R √M), and |p̂ᵀδy| = |χ' − λχ − r̂|/|p| ≤ ρχ (ω(1 + α(ē0²) ē0) + λ ē0)/|p| + |r̂|/|p|
    /// while |e0| ≤ ē0 and |e1| < 1.
    pub fn new<const M: usize>(
        schedule: &NewOutputSchedule<M>,
        spec: &ControlSpec,
        sample_period: f64,
    ) -> Self {
        let (omega, gain, level0_bound) = (spec.time_scale, spec.gain, spec.level0_bound);
        // Sampled top level: e ← e (1 − T ω k α) per sample; α is capped where T ω k α reaches
        // the per-sample limit (docs/funnel-feedback.md §6).
        let alpha = FunnelGain::new(
            spec.alpha_max
                .min(PER_SAMPLE_GAIN_LIMIT / (sample_period * omega * gain)),
        );
        let per_component = 1.0 / (schedule.recovery * (M as f64).sqrt());
        let e0 = level0_bound;
        let worst = schedule
            .samples()
            .iter()
            .map(|s| s.p.norm() / (omega * (1.0 + e0 / (1.0 - e0 * e0)) + s.lambda.max(0.0) * e0))
            .fold(f64::INFINITY, f64::min);
        Self {
            omega,
            gain,
            alpha,
            level0_bound,
            scale_other: per_component,
            scale_chi: per_component * worst,
            rate_time_constant: spec.rate_time_constant,
            residual_time_constant: spec.residual_time_constant,
        }
    }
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

/// The non-minimum-phase funnel law for one internal degree of freedom.
#[derive(Clone, Debug)]
pub struct NonMinimumPhaseFunnel<Mo, const N: usize, const L: usize, const M: usize> {
    model: Mo,
    coords: InternalCoordinates<N, 1>,
    schedule: NewOutputSchedule<M>,
    funnel: ExponentialFunnel,
    design: ChainDesign,
    counters: FunnelCounters,
    last: ChainLevels,
    observer: RateObserver,
    residual: LowPass,
}

impl<Mo, const N: usize, const L: usize, const M: usize> NonMinimumPhaseFunnel<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// The law for the schedule built along the reference (model: h'(q) only online).
    pub fn new(
        model: Mo,
        coords: InternalCoordinates<N, 1>,
        schedule: NewOutputSchedule<M>,
        funnel: ExponentialFunnel,
        design: ChainDesign,
    ) -> Self {
        Self {
            model,
            coords,
            schedule,
            funnel,
            design,
            counters: FunnelCounters::default(),
            last: ChainLevels::default(),
            observer: RateObserver::new(design.rate_time_constant),
            residual: LowPass::new(design.residual_time_constant),
        }
    }

    /// The chain design in use.
    pub fn design(&self) -> &ChainDesign {
        &self.design
    }

    /// The schedule in use.
    pub fn schedule(&self) -> &NewOutputSchedule<M> {
        &self.schedule
    }

    /// How often the boundary behaviour was used so far.
    pub fn counters(&self) -> FunnelCounters {
        self.counters
    }

    /// The funnel variables of the last step.
    pub fn last_levels(&self) -> ChainLevels {
        self.last
    }

    /// u_fb for the measurement, status bits into `status`.
    ///
    /// # Allocation
    /// None.
    pub fn feedback(&mut self, meas: &Measurement<N, M>, status: &mut ControlStatus) -> Vector<M> {
        let t = meas.t.as_secs_f64();
        let s = self.schedule.at(t, status);
        let d = &self.design;
        let mut h_jac = Matrix::<M, N>::zeros();
        self.model.output_jacobian(&meas.q, &mut h_jac);
        let dy = meas.y - s.y;
        let ddy = h_jac * meas.v - s.dy;
        let dz = self.coords.position_level(&meas.q)[0] - s.z;
        let ddz = (self.coords.position * meas.v)[0] - s.dz;
        // ν = δz' − hᵀδy' is the only part of χ whose rate needs accelerations: its rate comes
        // from the measured velocities through the derivative filter.
        let nu = ddz - s.h.dot(&ddy);
        let dnu = self.observer.rate(t, nu);
        let chi = s.l1 * dz + nu + s.k.dot(&dy);
        // χ' from the measurements, and its model-based part λχ + pᵀδy (exact for the
        // linearization): their difference is the model residual r, of which the law uses the
        // low-pass part r̂ (time constant τ_r) — see docs/funnel-feedback.md §4.
        let chi1_measured = s.dl1 * dz + s.l1 * ddz + dnu + s.dk.dot(&dy) + s.k.dot(&ddy);
        let chi1_model = s.lambda * chi + s.p.dot(&dy);
        let residual = self.residual.filter(t, chi1_measured - chi1_model);
        let chi1 = chi1_model + residual;
        let chi2 = s.dlambda * chi + s.lambda * chi1 + s.dp.dot(&dy) + s.p.dot(&ddy);
        let rho = self.funnel.radius(t);
        let (w, w2, w3) = (d.omega, d.omega * d.omega, d.omega * d.omega * d.omega);
        let mut v = Vector::<M>::zeros();

        let phi = 1.0 / (d.scale_chi * rho);
        let e0 = phi * chi;
        let e1 = phi * chi1 / w + d.alpha.scaled(e0, status);
        let e2 = phi * chi2 / w2 + d.alpha.scaled(e1, status);
        v[M - 1] = w3 / phi * d.gain * d.alpha.scaled(e2, status);

        let phi = 1.0 / (d.scale_other * rho);
        let mut other = [0.0f64; 2];
        for j in 0..M - 1 {
            let c = self.schedule.directions.row(j).transpose();
            let e0 = phi * c.dot(&dy);
            let e1 = phi * c.dot(&ddy) / w + d.alpha.scaled(e0, status);
            v[j] = w2 / phi * d.gain * d.alpha.scaled(e1, status);
            other = [other[0].max(e0.abs()), other[1].max(e1.abs())];
        }
        self.last = ChainLevels {
            chi,
            chi_levels: [e0, e1, e2],
            other_levels: other,
        };
        -(s.gain_inv * v)
    }
}

/// A first-order low-pass x_f ← x_f + (1 − e^{−Δt/τ}) (x − x_f), starting at its first input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass {
    tau: f64,
    value: f64,
    t_prev: Option<f64>,
}

impl LowPass {
    /// A filter with time constant τ (s, > 0).
    pub fn new(tau: f64) -> Self {
        Self {
            tau,
            value: 0.0,
            t_prev: None,
        }
    }

    /// Feeds x at time t (s), returns the filtered value.
    ///
    /// # Allocation
    /// None.
    pub fn filter(&mut self, t: f64, x: f64) -> f64 {
        match self.t_prev.filter(|&tp| t > tp) {
            Some(tp) => self.value += -(-(t - tp) / self.tau).exp_m1() * (x - self.value),
            None => self.value = x,
        }
        self.t_prev = Some(t);
        self.value
    }
}

/// The rate of a measured signal from its samples: a first-order filter with time constant τ
/// (the "disturbance observer" of `docs/funnel-feedback.md` §4), exact for ramps at any
/// sample period: with β = 1 − e^{−Δt/τ}, the rate is β (x − x_f)/Δt and x_f ← x_f + β (x − x_f).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateObserver {
    tau: f64,
    filtered: f64,
    t_prev: Option<f64>,
}

impl RateObserver {
    /// An observer with time constant τ (s, > 0); it starts at the first sample with rate 0.
    pub fn new(tau: f64) -> Self {
        Self {
            tau,
            filtered: 0.0,
            t_prev: None,
        }
    }

    /// Feeds the sample x at time t (s) and returns the rate estimate (unit of x per s).
    ///
    /// # Allocation
    /// None.
    pub fn rate(&mut self, t: f64, x: f64) -> f64 {
        let Some(t_prev) = self.t_prev.filter(|&tp| t > tp) else {
            self.filtered = x;
            self.t_prev = Some(t);
            return 0.0;
        };
        let dt = t - t_prev;
        let beta = -(-dt / self.tau).exp_m1();
        let rate = beta * (x - self.filtered) / dt;
        self.filtered += beta * (x - self.filtered);
        self.t_prev = Some(t);
        rate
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
        let mut counters = self.counters;
        *out = feedback_command(meas, &mut counters, |status| self.feedback(meas, status));
        self.counters = counters;
    }

    /// α(e0²), α(e1²), α(e2²) of the χ-chain of the last step (saturated like the law).
    fn gains(&self, out: &mut [f64]) {
        let mut ignored = ControlStatus::OK;
        for (slot, e) in out.iter_mut().zip(self.last.chi_levels) {
            *slot = self.design.alpha.eval(e * e, &mut ignored);
        }
    }
}
