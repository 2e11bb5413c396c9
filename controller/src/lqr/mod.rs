//! The `ff+lqr` baseline's feedback: a time-varying LQR on the state error along the
//! feedforward table's (q_ref, v_ref) trajectory (`docs/lqr.md`).
//!
//! Offline ([`LqrParams::new`]): the nominal model is linearized at every control sample of the
//! table in coordinates consistent with the loop closure ([`linearize`]), and the Riccati
//! recursion is solved backward on that grid ([`riccati`]) from the stationary solution at the
//! table's final rest state. The state is augmented by the integral of the measured output
//! error, `ξ_{k+1} = ξ_k + T (y_k − y_ref(t_k))` (integral action: without it a constant
//! disturbance or a wrong link length leaves a constant tip error, since the state error is
//! regulated against the NOMINAL kinematics). The gains are stored beside the table in full
//! coordinates,
//!
//! ```text
//! u_fb = −K_q(t_k) (q − q_ref) − K_v(t_k) (v − v_ref) − K_ξ(t_k) ξ
//! ```
//!
//! where the output component of δq = q − q_ref is taken from the measured output error instead
//! of the nominal kinematics, `δq ← δq + h'⁺ (y − y_ref − h' δq)` (h' = h'(q_ref),
//! h'⁺ = h'ᵀ(h'h'ᵀ)⁻¹): with a wrong link length the nominal kinematics misplace the tip by
//! millimetres, the tip sensor does not.
//!
//! Online ([`LqrParams::step`]): one table lookup for (y_ref, q_ref, v_ref) at the sample time,
//! one gain lookup, a few small products, the integrator update. It uses the measured q, v and
//! y, the same measurement the funnel laws get.

pub mod linearize;
pub mod riccati;

use std::sync::Arc;

use funnelrt_shared::model::dynamics::DynamicsError;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::LqrWeights;
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::{FeedforwardTable, Interpolation, TableError};
use nalgebra::DMatrix;

use crate::ControlLaw;
use crate::funnel::feedback_command;
use crate::funnel::gain::FunnelCounters;
use linearize::{ReferencePoint, linearize};
use riccati::{RiccatiError, Stage};

/// Why the LQR could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LqrSetupError {
    /// The table does not fit the model.
    #[error(transparent)]
    Table(#[from] TableError),
    /// The nominal dynamics could not be evaluated at a reference sample.
    #[error("ff+lqr: linearization at t = {t} s: {source}")]
    Dynamics {
        /// Reference time (s).
        t: f64,
        /// What failed.
        source: DynamicsError,
    },
    /// h'(q_ref) lost rank at a sample: the measured output cannot correct the state error.
    #[error("ff+lqr: the output Jacobian h'(q_ref) is singular along the reference")]
    OutputJacobianSingular,
    /// The Riccati recursion failed.
    #[error("ff+lqr: Riccati: {0}")]
    Riccati(#[from] RiccatiError),
}

/// Feedback gains at one control sample, in full coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LqrGain<const N: usize, const M: usize> {
    /// K_q (input per coordinate error).
    pub q: Matrix<M, N>,
    /// K_v (input per velocity error).
    pub v: Matrix<M, N>,
    /// K_ξ (input per integrated output error).
    pub integral: Matrix<M, M>,
    /// h'(q_ref) (M×N), the nominal output Jacobian at this sample.
    pub output_jacobian: Matrix<M, N>,
    /// Its pseudo-inverse h'ᵀ(h' h'ᵀ)⁻¹ (N×M).
    pub output_inverse: Matrix<N, M>,
}

/// Everything fixed after setup: the table, its interpolation, the gain grid.
#[derive(Clone, Debug)]
pub struct LqrParams<const N: usize, const M: usize> {
    table: Arc<FeedforwardTable>,
    interpolation: Interpolation,
    /// Time of gain 0 (s), the table's first row.
    t0: f64,
    /// Control period T (s), the gain grid's spacing.
    period: f64,
    /// K at t0 + k T, k = 0 … K; the last one is the stationary gain at the final rest state.
    gains: Vec<LqrGain<N, M>>,
}

/// What changes per step: the integral of the output error and the status counters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LqrState<const M: usize> {
    /// ξ = Σ T (y − y_ref) over the past samples (m·s).
    pub integral: Vector<M>,
    /// The update T (y − y_ref) the last step added to ξ, undone when that step's command is
    /// clamped to the actuator limit (anti-windup, `docs/robustness.md` §2).
    pub last_increment: Vector<M>,
    /// Status counts over the run (non-finite measurements, steps outside the table).
    pub counters: FunnelCounters,
}

impl<const M: usize> Default for LqrState<M> {
    fn default() -> Self {
        Self {
            integral: Vector::zeros(),
            last_increment: Vector::zeros(),
            counters: FunnelCounters::default(),
        }
    }
}

/// The LQR feedback law: immutable, shareable parameters and a small state.
#[derive(Clone, Debug)]
pub struct LqrFeedback<const N: usize, const M: usize> {
    /// The gains and the reference.
    pub params: Arc<LqrParams<N, M>>,
    /// The integrator and the counters.
    pub state: LqrState<M>,
}

/// The nominal model linearized over one control period at every control sample of `table`
/// (the held input read `u_offset` seconds after the sample, as the feedforward law reads it).
fn linearize_along<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    table: &FeedforwardTable,
    period: f64,
    u_offset: f64,
    interpolation: Interpolation,
) -> Result<Vec<linearize::SampledLinearization>, LqrSetupError> {
    let layout = table.layout();
    let t0 = table.t0();
    let t_end = t0 + (table.len().saturating_sub(1)) as f64 * table.sample_period();
    let samples = ((t_end - t0) / period + 1e-9).floor() as usize;
    let point = |k: usize| -> ReferencePoint<N, M> {
        let t = t0 + k as f64 * period;
        let (mut q, mut v, mut u) = (
            Vector::<N>::zeros(),
            Vector::<N>::zeros(),
            Vector::<M>::zeros(),
        );
        let st = table.stencil(t, interpolation);
        table.columns_at(&st, layout.q(), q.as_mut_slice());
        table.columns_at(&st, layout.v(), v.as_mut_slice());
        table.u_ff_at(t + u_offset, interpolation, &mut u);
        ReferencePoint { t, q, v, u }
    };
    (0..=samples)
        .map(|k| {
            let p = point(k);
            linearize(model, &p, period)
                .map_err(|source| LqrSetupError::Dynamics { t: p.t, source })
        })
        .collect()
}

/// The augmented stage from sample `l` to sample `next`: z_{k+1} = Z'ΦZ z + Z'Γ w,
/// ξ_{k+1} = ξ + T h' δq, with the state weight of `weights` in the reduced coordinates.
fn stage<const N: usize, const M: usize>(
    l: &linearize::SampledLinearization,
    next: &linearize::SampledLinearization,
    weights: &LqrWeights,
    period: f64,
) -> Stage {
    let r = l.basis.ncols();
    let mut a = DMatrix::<f64>::identity(r + M, r + M);
    a.view_mut((0, 0), (r, r))
        .copy_from(&(next.basis.transpose() * &l.phi * &l.basis));
    let h_z = &l.output_jacobian * l.basis.view((0, 0), (N, r));
    a.view_mut((r, 0), (M, r)).copy_from(&(h_z * period));
    let mut b = DMatrix::<f64>::zeros(r + M, M);
    b.view_mut((0, 0), (r, M))
        .copy_from(&(next.basis.transpose() * &l.gamma));
    Stage {
        a,
        b,
        q: stage_weight::<N, M>(l, weights),
    }
}

/// The stage's state weight: h'h·w_y + w_q on δq, w_v on δv, in the reduced coordinates of
/// `l`, and w_ξ on the integrator.
fn stage_weight<const N: usize, const M: usize>(
    l: &linearize::SampledLinearization,
    weights: &LqrWeights,
) -> DMatrix<f64> {
    let h = &l.output_jacobian;
    let mut w = DMatrix::<f64>::zeros(2 * N, 2 * N);
    let wq = h.transpose() * h * weights.output_weight
        + DMatrix::identity(N, N) * weights.position_weight;
    w.view_mut((0, 0), (N, N)).copy_from(&wq);
    w.view_mut((N, N), (N, N))
        .copy_from(&(DMatrix::identity(N, N) * weights.velocity_weight));
    let r = l.basis.ncols();
    let mut q = DMatrix::<f64>::identity(r + M, r + M) * weights.integral_weight;
    q.view_mut((0, 0), (r, r))
        .copy_from(&(l.basis.transpose() * w * &l.basis));
    q
}

/// The gain of one sample in the full coordinates: the reduced gain `k` mapped back through
/// `l`'s basis, with the output Jacobian and its right inverse the law uses on δq.
fn full_gain<const N: usize, const M: usize>(
    k: &DMatrix<f64>,
    l: &linearize::SampledLinearization,
) -> Result<LqrGain<N, M>, LqrSetupError> {
    let r = l.basis.ncols();
    let full = k.view((0, 0), (M, r)) * l.basis.transpose();
    let h = &l.output_jacobian;
    let h_inv = h.transpose()
        * (h * h.transpose())
            .try_inverse()
            .ok_or(LqrSetupError::OutputJacobianSingular)?;
    Ok(LqrGain {
        q: Matrix::<M, N>::from_fn(|i, j| full[(i, j)]),
        v: Matrix::<M, N>::from_fn(|i, j| full[(i, N + j)]),
        integral: Matrix::<M, M>::from_fn(|i, j| k[(i, r + j)]),
        output_jacobian: Matrix::<M, N>::from_fn(|i, j| h[(i, j)]),
        output_inverse: Matrix::<N, M>::from_fn(|i, j| h_inv[(i, j)]),
    })
}

/// Iteration bound and tolerance of the stationary Riccati solution at the final rest state.
const STATIONARY_ITERATIONS: usize = 200_000;
const STATIONARY_TOLERANCE: f64 = 1e-13;

impl<const N: usize, const M: usize> LqrParams<N, M> {
    /// Linearizes the nominal `model` along `table` every `period` seconds (reading the held
    /// input `u_offset` seconds after each sample, as the feedforward law does) and solves the
    /// Riccati recursion with `weights`.
    pub fn new<const L: usize>(
        model: &impl Model<N, L, M>,
        table: Arc<FeedforwardTable>,
        period: f64,
        u_offset: f64,
        interpolation: Interpolation,
        weights: &LqrWeights,
    ) -> Result<Self, LqrSetupError> {
        let layout = table.layout();
        if layout.n != N || layout.m != M {
            return Err(TableError::Dimensions {
                m: layout.m,
                n: layout.n,
                e: layout.e,
                want_m: M,
                want_n: N,
                want_e: layout.e,
            }
            .into());
        }
        let t0 = table.t0();
        let lin = linearize_along(model, &table, period, u_offset, interpolation)?;
        let samples = lin.len() - 1;
        let r = DMatrix::identity(M, M) * weights.input_weight;
        let stage = |k: usize, next: usize| stage::<N, M>(&lin[k], &lin[next], weights, period);
        let last = stage(samples, samples);
        let p_final = riccati::stationary(&last, &r, STATIONARY_TOLERANCE, STATIONARY_ITERATIONS)?;
        let stages: Vec<Stage> = (0..samples).map(|k| stage(k, k + 1)).collect();
        let (mut reduced, _) = riccati::backward(&stages, &r, p_final.clone())?;
        let (k_final, _) = riccati::backward(std::slice::from_ref(&last), &r, p_final)?;
        reduced.extend(k_final);
        let gains = reduced
            .iter()
            .zip(&lin)
            .map(|(k, l)| full_gain(k, l))
            .collect::<Result<_, LqrSetupError>>()?;
        Ok(Self {
            table,
            interpolation,
            t0,
            period,
            gains,
        })
    }

    /// The gains, one per control sample from the table's first row.
    pub fn gains(&self) -> &[LqrGain<N, M>] {
        &self.gains
    }

    /// The gain used at time `t` (s): the nearest sample, the last after the table's end.
    fn gain_at(&self, t: f64) -> &LqrGain<N, M> {
        let k = ((t - self.t0) / self.period).round();
        let k = if k.is_finite() && k > 0.0 {
            k as usize
        } else {
            0
        };
        &self.gains[k.min(self.gains.len() - 1)]
    }

    /// u_fb for the measurement `meas`, then the integrator update, counting into `state`.
    /// A non-finite measurement gives u_fb = 0 and leaves the integrator as it was.
    ///
    /// # Allocation
    /// None: one table stencil, three small products.
    pub fn step(&self, state: &mut LqrState<M>, meas: &Measurement<N, M>, out: &mut Command<M>) {
        let (integral, increment) = (&mut state.integral, &mut state.last_increment);
        *increment = Vector::zeros();
        *out = feedback_command(meas, |status| {
            let t = meas.t.as_secs_f64();
            let layout = self.table.layout();
            let st = self.table.stencil(t, self.interpolation);
            let (mut q_ref, mut v_ref) = (Vector::<N>::zeros(), Vector::<N>::zeros());
            let mut y_ref = Vector::<M>::zeros();
            self.table.columns_at(&st, layout.q(), q_ref.as_mut_slice());
            self.table.columns_at(&st, layout.v(), v_ref.as_mut_slice());
            self.table.columns_at(&st, layout.y(), y_ref.as_mut_slice());
            status.insert(st.status);
            let k = self.gain_at(t);
            // The output part of δq from the measured y, the rest from the nominal kinematics.
            let e_y = meas.y - y_ref;
            let dq = meas.q - q_ref;
            let dq = dq + k.output_inverse * (e_y - k.output_jacobian * dq);
            let u = -(k.q * dq + k.v * (meas.v - v_ref) + k.integral * *integral);
            *increment = e_y * self.period;
            *integral += *increment;
            // No funnel of its own: the tracking error is added by `Tracked` around ff+lqr.
            (u, None)
        });
        state.counters.record(out.status);
    }
}

impl<const N: usize, const M: usize> LqrFeedback<N, M> {
    /// A law with fresh counters over shared parameters.
    pub fn new(params: Arc<LqrParams<N, M>>) -> Self {
        Self {
            params,
            state: LqrState::default(),
        }
    }
}

impl<const N: usize, const M: usize> ControlLaw<N, M> for LqrFeedback<N, M> {
    /// # Allocation
    /// None (see [`LqrParams::step`]).
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.params.step(&mut self.state, meas, out);
    }

    /// Conditional integration: a step whose command was clamped does not advance ξ.
    fn input_clamped(&mut self, _applied: &Command<M>) {
        self.state.integral -= self.state.last_increment;
        self.state.last_increment = Vector::zeros();
    }
}
