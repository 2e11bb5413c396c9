//! Fixed-step integrator for the index-3 multibody DAE of `docs/method.md` §1 (system class;
//! holonomic constraints, `P = 0`): classical Runge–Kutta of order 4 on the index-1
//! formulation, followed by projection onto the position and the velocity constraint. Why this
//! method, and what it achieves on
//! benchmark B, is in `docs/integrator.md`.
//!
//! One step of size h from (q, v) with the input u and the extra generalized force `f_ext` held
//! constant (zero-order hold):
//!
//! ```text
//! 1. RK4 on  q' = v,  v' = a0(q, v) + W(q, v) u      (λ eliminated, G v' = −(Gv)'v)
//! 2. q ← q − Gᵀ (G Gᵀ)⁻¹ g(q)                         Gauss–Newton, until ‖g‖∞ ≤ tol_q
//! 3. v ← v − M⁻¹Gᵀ (G M⁻¹ Gᵀ)⁻¹ G v                   M-orthogonal (exact, linear)
//! ```
//!
//! Step 1 alone drifts off the constraint manifold (the index-1 form only keeps g'' = 0); steps
//! 2 and 3 bring the state back to `g = 0`, `G v = 0` to round-off without lowering the order
//! (Hairer, Lubich, Wanner, *Geometric Numerical Integration*, §IV.4, projection methods).
//! The velocity projection in the metric of M removes the constraint-violating part with the
//! least change of kinetic energy.

use funnelrt_model::model::dynamics::{DynamicsError, constrained_acceleration};
use funnelrt_model::model::{Matrix, Model, Vector};
use nalgebra::Cholesky;

/// Why a step could not be taken. The state is left unchanged when a step fails.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The input held a NaN or an infinity.
    #[error("non-finite input")]
    NonFiniteInput,
    /// The state (or the state after the step) held a NaN or an infinity.
    #[error("non-finite state")]
    NonFiniteState,
    /// M or G M⁻¹ Gᵀ could not be factored at a stage of the step.
    #[error("dynamics: {0}")]
    Dynamics(#[from] DynamicsError),
    /// The position projection did not reach its tolerance within the iteration bound.
    #[error("position projection did not converge: |g| = {residual:e} m")]
    ProjectionNotConverged {
        /// ‖g(q)‖∞ after the last iteration.
        residual: f64,
    },
}

/// Settings of the projected RK4 integrator (plain data, `Copy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedRk4 {
    /// Stop the position projection when ‖g(q)‖∞ ≤ this (constraint units, m). Default 1e-13,
    /// a few hundred ulps of the benchmarks' lengths and three orders below the 1e-10 the
    /// plant must keep.
    pub position_tolerance: f64,
    /// Upper bound on Gauss–Newton iterations per step (default 4; one suffices on B at 1 ms,
    /// the drift of one RK4 step being ~1e-12 and convergence quadratic).
    pub max_projection_iterations: u32,
}

impl Default for ProjectedRk4 {
    fn default() -> Self {
        Self {
            position_tolerance: 1e-13,
            max_projection_iterations: 4,
        }
    }
}

fn finite<const R: usize>(x: &Vector<R>) -> bool {
    x.iter().all(|e| e.is_finite())
}

impl ProjectedRk4 {
    /// Advances (q, v) by one step of `h` seconds with `u` and `f_ext` held constant.
    /// On error the state is unchanged.
    ///
    /// # Allocation
    /// None: four `constrained_acceleration` evaluations and the projections on stack matrices; the
    /// number of iterations is bounded by `max_projection_iterations`.
    #[allow(clippy::too_many_arguments)]
    pub fn step<const N: usize, const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &mut Vector<N>,
        v: &mut Vector<N>,
        u: &Vector<M>,
        f_ext: &Vector<N>,
        h: f64,
    ) -> Result<(), StepError> {
        if !finite(u) || !finite(f_ext) {
            return Err(StepError::NonFiniteInput);
        }
        if !finite(q) || !finite(v) {
            return Err(StepError::NonFiniteState);
        }
        let accel = |q: &Vector<N>, v: &Vector<N>| -> Result<Vector<N>, StepError> {
            Ok(constrained_acceleration(model, q, v, u, f_ext)?)
        };
        let (q0, v0) = (*q, *v);
        let half = 0.5 * h;
        let a1 = accel(&q0, &v0)?;
        let (q2, v2) = (q0 + v0 * half, v0 + a1 * half);
        let a2 = accel(&q2, &v2)?;
        let (q3, v3) = (q0 + v2 * half, v0 + a2 * half);
        let a3 = accel(&q3, &v3)?;
        let (q4, v4) = (q0 + v3 * h, v0 + a3 * h);
        let a4 = accel(&q4, &v4)?;
        let sixth = h / 6.0;
        let mut q_new = q0 + (v0 + (v2 + v3) * 2.0 + v4) * sixth;
        let mut v_new = v0 + (a1 + (a2 + a3) * 2.0 + a4) * sixth;
        if !finite(&q_new) || !finite(&v_new) {
            return Err(StepError::NonFiniteState);
        }
        self.project(model, &mut q_new, &mut v_new)?;
        *q = q_new;
        *v = v_new;
        Ok(())
    }

    /// Projects (q, v) onto g(q) = 0 (Gauss–Newton, minimum Euclidean change of q) and then onto
    /// G(q) v = 0 (M-orthogonal). Used after every step and to make a given initial state
    /// consistent. On error (q, v) may be partly projected.
    ///
    /// # Allocation
    /// None.
    pub fn project<const N: usize, const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &mut Vector<N>,
        v: &mut Vector<N>,
    ) -> Result<(), StepError> {
        if L == 0 {
            return Ok(());
        }
        let mut g = Vector::<L>::zeros();
        let mut g_jac = Matrix::<L, N>::zeros();
        let mut converged = false;
        for _ in 0..=self.max_projection_iterations {
            model.constraints(q, &mut g);
            if !finite(&g) {
                return Err(StepError::NonFiniteState);
            }
            if g.amax() <= self.position_tolerance {
                converged = true;
                break;
            }
            model.constraint_jacobian(q, &mut g_jac);
            let ggt = Cholesky::new(g_jac * g_jac.transpose())
                .ok_or(StepError::Dynamics(DynamicsError::ConstraintsSingular))?;
            *q -= g_jac.transpose() * ggt.solve(&g);
        }
        if !converged {
            return Err(StepError::ProjectionNotConverged { residual: g.amax() });
        }
        let mut mass = Matrix::<N, N>::zeros();
        model.mass_matrix(q, &mut mass);
        model.constraint_jacobian(q, &mut g_jac);
        let mass_chol = Cholesky::new(mass)
            .ok_or(StepError::Dynamics(DynamicsError::MassNotPositiveDefinite))?;
        let minv_gt = mass_chol.solve(&g_jac.transpose());
        let a = Cholesky::new(g_jac * minv_gt)
            .ok_or(StepError::Dynamics(DynamicsError::ConstraintsSingular))?;
        *v -= minv_gt * a.solve(&(g_jac * *v));
        Ok(())
    }
}

/// Constraint residuals ‖g(q)‖₂ (m) and ‖G(q) v‖₂ (m/s) of a state: the drift the plant reports.
///
/// # Allocation
/// None.
pub fn constraint_residuals<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
    v: &Vector<N>,
) -> (f64, f64) {
    let mut g = Vector::<L>::zeros();
    let mut g_jac = Matrix::<L, N>::zeros();
    model.constraints(q, &mut g);
    model.constraint_jacobian(q, &mut g_jac);
    (g.norm(), (g_jac * v).norm())
}
