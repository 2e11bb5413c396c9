//! The minimum-phase funnel law for relative degree 2 (`docs/method.md` §5, funnel
//! feedback; Berger–Ilchmann–Ryan 2021; `docs/funnel-feedback.md` §2):
//!
//! ```text
//! e = y − y_ref,   e0 = ϕ e,   w = ϕ e' + α(‖e0‖²) e0,   u_fb = −k α(‖w‖²) w
//! ```
//!
//! MIMO with N(s) = −s, which needs the high-frequency gain S = h' W of
//! [`AffineDynamics`] to have a positive definite symmetric part along the reference
//! ([`check_minimum_phase`]), or, decoupled (`[control] decouple`), u_fb = −k α(‖w‖²) S(q)⁻¹ w
//! with an invertible S. y is measured; y' = h'(q) v is formed from the measured (q, v)
//! through the controller's nominal kinematics. Only ϕ itself enters the law (no derivative
//! of ϕ).

use nalgebra::Cholesky;

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::model::dynamics::AffineDynamics;
use funnelrt_shared::model::linalg::solve_vector;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::signals::{Command, ControlStatus, Measurement, Tracking};

use super::feedback_command;
use super::gain::{FunnelCounters, FunnelGain};
use crate::ControlLaw;
use crate::internal::condition_number;

/// Largest condition number of S the decoupled law accepts along the reference.
pub const MAX_DECOUPLING_CONDITION: f64 = 1e6;

/// Why the minimum-phase law does not apply to a model along its reference.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssumptionError {
    /// The dynamics could not be evaluated at a reference state.
    #[error("t = {t} s: {source}")]
    Dynamics {
        /// Reference time (s).
        t: f64,
        /// What failed.
        source: funnelrt_shared::model::dynamics::DynamicsError,
    },
    /// S + Sᵀ is not positive definite: u_fb = −k α w does not push y'' against w, the
    /// relative degree is not 2 or the sign of the gain is unknown.
    #[error(
        "t = {t} s: the high-frequency gain S = {gain:?} (row-major) is not positive definite; \
         the funnel law with N(s) = -s needs S + S^T > 0"
    )]
    GainNotPositiveDefinite {
        /// Reference time (s).
        t: f64,
        /// S there, row by row.
        gain: Vec<f64>,
    },
    /// The decoupled law's S is (nearly) singular: S⁻¹ w is not defined.
    #[error(
        "t = {t} s: the high-frequency gain S = {gain:?} (row-major) has condition number \
         {condition:.3e} (allowed < 1e6): [control] decouple = true needs an invertible S"
    )]
    GainSingular {
        /// Reference time (s).
        t: f64,
        /// S there, row by row.
        gain: Vec<f64>,
        /// Its condition number.
        condition: f64,
    },
    /// The internal dynamics along the reference have an eigenvalue with positive real part.
    #[error(
        "t = {t} s: the internal dynamics are unstable (eigenvalue {eigenvalue:.4} 1/s): the \
         minimum-phase funnel law cannot hold the funnel; set [control] law = \"non-minimum-phase\""
    )]
    NotMinimumPhase {
        /// Reference time (s).
        t: f64,
        /// Largest real part of the frozen-time internal-dynamics eigenvalues (1/s).
        eigenvalue: f64,
    },
}

/// Checks the assumptions of the minimum-phase law at reference states `(t, q, v, σ)`:
/// S + Sᵀ > 0 (relative degree 2, known sign) and σ < 0, σ the largest real part of the
/// frozen-time eigenvalues of the linearized internal dynamics there (stable internal dynamics).
pub fn check_minimum_phase<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    states: impl IntoIterator<Item = (f64, Vector<N>, Vector<N>, f64)>,
) -> Result<(), AssumptionError> {
    check_minimum_phase_with(model, states, false)
}

/// [`check_minimum_phase`] for the law with or without decoupling: `decoupled` asks for an
/// invertible S (Frobenius condition number below [`MAX_DECOUPLING_CONDITION`]) instead of S + Sᵀ > 0,
/// since the decoupled law's high-frequency gain is S S⁻¹ = I on the nominal model.
pub fn check_minimum_phase_with<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    states: impl IntoIterator<Item = (f64, Vector<N>, Vector<N>, f64)>,
    decoupled: bool,
) -> Result<(), AssumptionError> {
    for (t, q, v, eigenvalue) in states {
        let dyn_ = AffineDynamics::evaluate(model, &q, &v, &Vector::<N>::zeros())
            .map_err(|source| AssumptionError::Dynamics { t, source })?;
        let gain = || dyn_.gain.transpose().iter().copied().collect();
        if decoupled {
            let condition = condition_number(&dyn_.gain);
            if condition.is_nan() || condition >= MAX_DECOUPLING_CONDITION {
                return Err(AssumptionError::GainSingular {
                    t,
                    gain: gain(),
                    condition,
                });
            }
        } else {
            let sym: Matrix<M, M> = (dyn_.gain + dyn_.gain.transpose()) * 0.5;
            let margin = Matrix::<M, M>::identity() * (1e-12 * dyn_.gain.norm());
            if Cholesky::new(sym - margin).is_none() {
                return Err(AssumptionError::GainNotPositiveDefinite { t, gain: gain() });
            }
        }
        if eigenvalue >= 0.0 || eigenvalue.is_nan() {
            return Err(AssumptionError::NotMinimumPhase { t, eigenvalue });
        }
    }
    Ok(())
}

/// What is fixed after setup: the nominal kinematics (h'(q) for y' only), the reference, the
/// funnel and the gains. Borrowed immutably by the step (`CONTRIBUTING.md` §1).
#[derive(Clone, Debug)]
pub struct MinimumPhaseParams<Mo, const N: usize, const L: usize, const M: usize> {
    /// The nominal model (only h'(q) is used online).
    pub model: Mo,
    /// y_ref and its derivatives.
    pub reference: Reference<M>,
    /// The funnel of y.
    pub funnel: ExponentialFunnel,
    /// Gain k > 0 (dimensionless).
    pub gain: f64,
    /// α with its saturation.
    pub alpha: FunnelGain,
    /// Whether u_fb is decoupled through the nominal S(q)⁻¹ ([`MinimumPhaseFunnel::decoupled`]).
    pub decouple: bool,
}

/// What the step changes: the warning counters, the last levels and the first breach.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MinimumPhaseState {
    /// Warning counters.
    pub counters: FunnelCounters,
    /// Squared norms of the funnel variables of the last step, (ϕ²‖e‖², ‖w‖²).
    pub last_levels: [f64; 2],
    /// The first step at which a level was measured on or outside its funnel.
    pub first_breach: Option<super::FirstBreach>,
}

/// The relative-degree-2 funnel law on y: immutable parameters and a small state
/// (`CONTRIBUTING.md` §1).
#[derive(Clone, Debug)]
pub struct MinimumPhaseFunnel<Mo, const N: usize, const L: usize, const M: usize> {
    /// Fixed after setup.
    pub params: MinimumPhaseParams<Mo, N, L, M>,
    /// Changed by every step.
    pub state: MinimumPhaseState,
}

impl<Mo, const N: usize, const L: usize, const M: usize> MinimumPhaseFunnel<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// The law with gain k > 0 for `reference` in `funnel`, α saturated at `alpha`.
    /// Call [`check_minimum_phase`] first.
    pub fn new(
        model: Mo,
        reference: Reference<M>,
        funnel: ExponentialFunnel,
        gain: f64,
        alpha: FunnelGain,
    ) -> Self {
        Self {
            params: MinimumPhaseParams {
                model,
                reference,
                funnel,
                gain,
                alpha,
                decouple: false,
            },
            state: MinimumPhaseState::default(),
        }
    }

    /// The law with u_fb = −k α(‖w‖²) S(q)⁻¹ w (`decouple`), S = h'(q) W(q) the nominal
    /// high-frequency gain at the measured state: the plant then sees the gain S_true S⁻¹ ≈ I,
    /// which a MIMO output whose own S has no positive definite symmetric part needs. Call
    /// [`check_minimum_phase_with`] with `decoupled = true` first.
    pub fn decoupled(mut self, decouple: bool) -> Self {
        self.params.decouple = decouple;
        self
    }

    /// How often the boundary behaviour was used so far.
    pub fn counters(&self) -> FunnelCounters {
        self.state.counters
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> MinimumPhaseParams<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// One step of the law: the command for `meas` into `out`, the state advanced.
    ///
    /// # Allocation
    /// None.
    pub fn step(
        &self,
        state: &mut MinimumPhaseState,
        meas: &Measurement<N, M>,
        out: &mut Command<M>,
    ) {
        *out = feedback_command(meas, |status| self.feedback(state, meas, status));
        state.counters.record(out.status);
        if state.first_breach.is_none() && out.status.contains(ControlStatus::FUNNEL_BREACH) {
            let [e0, w] = state.last_levels;
            state.first_breach = Some(super::FirstBreach::of_levels(
                meas.t.as_secs_f64(),
                &["e0", "w"],
                &[e0.sqrt(), w.sqrt()],
            ));
        }
    }

    /// u_fb and the tracking error for measured (t, q, v, y), status bits into `status`, the
    /// levels into `state`.
    ///
    /// # Allocation
    /// None.
    pub fn feedback(
        &self,
        state: &mut MinimumPhaseState,
        meas: &Measurement<N, M>,
        status: &mut ControlStatus,
    ) -> (Vector<M>, Option<Tracking<M>>) {
        let t = meas.t.as_secs_f64();
        let r = self.reference.evaluate(t);
        let mut h_jac = Matrix::<M, N>::zeros();
        self.model.output_jacobian(&meas.q, &mut h_jac);
        let e = meas.y - r[0];
        let de = h_jac * meas.v - r[1];
        let radius = self.funnel.radius(t);
        let phi = 1.0 / radius;
        let e0 = e * phi;
        let w = de * phi + self.alpha.scaled_vector(&e0, status);
        state.last_levels = [e0.norm_squared(), w.norm_squared()];
        let mut u_fb = self.alpha.scaled_vector(&w, status) * -self.gain;
        if self.decouple {
            // S(q) at the measured state; a state where it cannot be formed or inverted is a
            // bad measurement (the command falls back to the safe behaviour).
            let solved = AffineDynamics::evaluate(&self.model, &meas.q, &meas.v, &Vector::zeros())
                .ok()
                .and_then(|d| solve_vector(&d.gain, &u_fb));
            match solved {
                Some(x) if x.iter().all(|c| c.is_finite()) => u_fb = x,
                _ => {
                    status.insert(ControlStatus::BAD_MEASUREMENT);
                    u_fb = Vector::zeros();
                }
            }
        }
        (u_fb, Some(Tracking { e, funnel: radius }))
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> ControlLaw<N, M>
    for MinimumPhaseFunnel<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// # Allocation
    /// None.
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.params.step(&mut self.state, meas, out);
    }

    fn first_breach(&self) -> Option<super::FirstBreach> {
        self.state.first_breach
    }

    /// α(ϕ²‖e‖²) and α(‖w‖²) of the last step (saturated like the law).
    fn gains(&self, out: &mut [f64]) {
        let mut ignored = ControlStatus::OK;
        for (slot, s) in out.iter_mut().zip(self.state.last_levels) {
            *slot = self.params.alpha.eval(s, &mut ignored);
        }
    }
}
