//! Constrained dynamics at one state, by block elimination with fixed-size factorizations.
//!
//! From `M v' = f + Gᵀ λ + B u + f_ext` and the acceleration-level constraint
//! `G v' = −(G v)' v`, the multipliers and the accelerations are affine in u:
//!
//! ```text
//! λ  = λ0 − Λ u,        A = G M⁻¹ Gᵀ,  λ0 = A⁻¹(−(Gv)'v − G M⁻¹ f),  Λ = A⁻¹ G M⁻¹ B
//! v' = a0 + W u,        a0 = M⁻¹(f + Gᵀ λ0),  W = M⁻¹(B − Gᵀ Λ)
//! y'' = h' v' + (h'v)'v = b + S u,   b = h' a0 + (h'v)'v,   S = h' W
//! ```
//!
//! S is the Schur complement of `docs/method.md` §2 (internal dynamics without the DAE), the
//! high-frequency gain of the output y = h(q).
//! The servo-constraint inverse model solves `S u = y_ref'' − b` (`docs/method.md` §4,
//! feedforward by servo-constraints). The plant integrates the same `v' = a0 + W u` through
//! [`constrained_acceleration`], which forms it for one given u (`v' = M⁻¹(r + Gᵀλ)`,
//! `r = f + B u`, `λ = A⁻¹(−(Gv)'v − G M⁻¹ r)`) without the output terms and the columns of W:
//! the same equations, equal to round-off.
//! Only M and A need to be positive definite (Cholesky); S is solved by pivoted elimination.

use nalgebra::Cholesky;

use super::cholesky::FixedCholesky;
use super::linalg::solve_vector;
use super::{Matrix, Model, Vector};

/// Every term of a model at one state (q, v), from one [`Model::state_terms`] call: the
/// dynamics (M, f, G, (Gv)'v, B), the output's Jacobian and curvature, and Ṁ[v] v. A law that
/// needs several of them at the measured state evaluates the model once and reads them here.
/// Plain data, `Copy`, on the stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateTerms<const N: usize, const L: usize, const M: usize> {
    /// Mass matrix M(q).
    pub mass: Matrix<N, N>,
    /// Applied and velocity-dependent forces f(q, v).
    pub forces: Vector<N>,
    /// Constraint Jacobian G(q).
    pub constraint_jacobian: Matrix<L, N>,
    /// Constraint curvature (∂(G v)/∂q) v.
    pub constraint_curvature: Vector<L>,
    /// Input matrix B(q).
    pub input: Matrix<N, M>,
    /// Output Jacobian h'(q).
    pub output_jacobian: Matrix<M, N>,
    /// Output curvature (∂(h' v)/∂q) v.
    pub output_curvature: Vector<M>,
    /// Ṁ(q)[v] v.
    pub mass_rate_times_v: Vector<N>,
    /// The rate of p = Ṁ[v] v + f along q' = v, v' = a as an affine function of a, for a model
    /// that has it in closed form (the five-bar); `None`: the caller differentiates with
    /// [`Model::free_momentum_rate_derivative`].
    pub momentum_rate_partials: Option<MomentumRatePartials<N>>,
    /// Which rows of Ṁ[v] v and of the momentum-rate partials the caller reads: an input of
    /// [`Model::state_terms`], every row unless set ([`Self::of_rows`]). A law that reads
    /// them only through a momentum selector N (η2' = N (Ṁ[v] v + f), η2'' = N ṗ) selects
    /// N's non-zero columns; a model may then leave the other rows zero (the five-bar does),
    /// so they must not be read. The selected rows are the same numbers either way.
    pub momentum_rows: [bool; N],
}

/// The rate of p(q, v) = Ṁ(q)[v] v + f(q, v) along q' = v, v' = a at one state:
/// ṗ = (∂p/∂q) v + (∂p/∂v) a, affine in a. Evaluated with the other terms of the state, it
/// gives ṗ for any accelerations without evaluating the model again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumRatePartials<const N: usize> {
    /// (∂p/∂q) v.
    pub drift: Vector<N>,
    /// ∂p/∂v.
    pub velocity_jacobian: Matrix<N, N>,
}

impl<const N: usize> MomentumRatePartials<N> {
    /// Drift and ∂p/∂v zero: storage for a model that writes the partials in place.
    pub fn zeros() -> Self {
        Self {
            drift: Vector::zeros(),
            velocity_jacobian: Matrix::zeros(),
        }
    }

    /// ṗ along the accelerations `a`.
    pub fn rate(&self, a: &Vector<N>) -> Vector<N> {
        self.drift + self.velocity_jacobian * a
    }
}

impl<const N: usize, const L: usize, const M: usize> StateTerms<N, L, M> {
    /// All terms zero: storage for [`Model::state_terms`].
    pub fn zeros() -> Self {
        Self {
            mass: Matrix::zeros(),
            forces: Vector::zeros(),
            constraint_jacobian: Matrix::zeros(),
            constraint_curvature: Vector::zeros(),
            input: Matrix::zeros(),
            output_jacobian: Matrix::zeros(),
            output_curvature: Vector::zeros(),
            mass_rate_times_v: Vector::zeros(),
            momentum_rate_partials: None,
            momentum_rows: [true; N],
        }
    }

    /// The terms of `model` at (q, v).
    ///
    /// # Allocation
    /// None.
    pub fn of(model: &impl Model<N, L, M>, q: &Vector<N>, v: &Vector<N>) -> Self {
        Self::of_rows(model, q, v, [true; N])
    }

    /// [`Self::of`] for a caller that reads only the rows `rows` of Ṁ[v] v and of the
    /// momentum-rate partials ([`Self::momentum_rows`]).
    ///
    /// # Allocation
    /// None.
    pub fn of_rows(
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        v: &Vector<N>,
        rows: [bool; N],
    ) -> Self {
        let mut terms = Self::zeros();
        terms.momentum_rows = rows;
        model.state_terms(q, v, &mut terms);
        terms
    }
}

/// The affine-in-u dynamics of a model at one state (q, v). Plain data, `Copy`, on the stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AffineDynamics<const N: usize, const L: usize, const M: usize> {
    /// Acceleration with zero input, constraints satisfied (1/s² per coordinate unit).
    pub a0: Vector<N>,
    /// Acceleration per unit input (N×M).
    pub w: Matrix<N, M>,
    /// Constraint multipliers with zero input.
    pub lambda0: Vector<L>,
    /// Multiplier change per unit input: λ = λ0 − Λ u (L×M).
    pub lambda_gain: Matrix<L, M>,
    /// Output acceleration with zero input, b = h' a0 + (h'v)'v.
    pub output_drift: Vector<M>,
    /// Output acceleration per unit input, S = h' W (the high-frequency gain).
    pub gain: Matrix<M, M>,
}

/// The factorizations behind [`AffineDynamics`] at one configuration q: the Cholesky factors
/// of M(q) and of A = G M⁻¹ Gᵀ, with G and M⁻¹ Gᵀ. Plain data, `Copy`, on the stack.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicsFactors<const N: usize, const L: usize> {
    mass: FixedCholesky<N>,
    constraint: FixedCholesky<L>,
    constraint_jacobian: Matrix<L, N>,
    minv_gt: Matrix<N, L>,
}

impl<const N: usize, const L: usize> DynamicsFactors<N, L> {
    /// Storage for [`AffineDynamics::from_terms_into`]: identity factors, zero Jacobians.
    pub fn zeros() -> Self {
        Self {
            mass: FixedCholesky::identity(),
            constraint: FixedCholesky::identity(),
            constraint_jacobian: Matrix::zeros(),
            minv_gt: Matrix::zeros(),
        }
    }

    /// The accelerations a generalized force F causes when the constraints' reactions keep
    /// G v' = 0: from M a = F + Gᵀ λ and G a = 0, λ = −A⁻¹ G M⁻¹ F and
    /// a = P F = M⁻¹ F − M⁻¹ Gᵀ A⁻¹ G M⁻¹ F. One solve with each factor, no factorization.
    ///
    /// # Allocation
    /// None.
    pub fn constrained_response(&self, force: &Vector<N>) -> Vector<N> {
        let mut minv_f = *force;
        self.mass.solve_in_place(&mut minv_f);
        let mut lambda = self.constraint_jacobian * minv_f;
        self.constraint.solve_in_place(&mut lambda);
        minv_f - self.minv_gt * lambda
    }
}

/// Why the dynamics could not be evaluated at a state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    /// M(q) is not numerically positive definite.
    #[error("mass matrix is not positive definite")]
    MassNotPositiveDefinite,
    /// G M⁻¹ Gᵀ is singular: the constraints are redundant at this configuration.
    #[error("constraint Jacobian loses rank (G M^-1 G^T singular)")]
    ConstraintsSingular,
}

impl<const N: usize, const L: usize, const M: usize> AffineDynamics<N, L, M> {
    /// Evaluates the dynamics at (q, v) with the extra generalized force `f_ext` (disturbances;
    /// zero for the nominal model).
    ///
    /// # Allocation
    /// None: two Cholesky factorizations of N×N and L×L stack matrices.
    pub fn evaluate(
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        v: &Vector<N>,
        f_ext: &Vector<N>,
    ) -> Result<Self, DynamicsError> {
        Self::from_terms(&StateTerms::of(model, q, v), f_ext)
    }

    /// [`Self::evaluate`] from the terms of one [`Model::state_terms`] call (Ṁ[v] v is not
    /// used): the same arithmetic, for a caller that needs the terms for more than this.
    ///
    /// # Allocation
    /// None: two Cholesky factorizations of N×N and L×L stack matrices.
    pub fn from_terms(
        terms: &StateTerms<N, L, M>,
        f_ext: &Vector<N>,
    ) -> Result<Self, DynamicsError> {
        Self::from_terms_factored(terms, f_ext).map(|(dynamics, _)| dynamics)
    }

    /// [`Self::from_terms`] and the factorizations it made ([`DynamicsFactors`]), for a
    /// caller that solves with M and G M⁻¹ Gᵀ again at the same configuration.
    ///
    /// # Allocation
    /// None: two Cholesky factorizations of N×N and L×L stack matrices.
    pub fn from_terms_factored(
        terms: &StateTerms<N, L, M>,
        f_ext: &Vector<N>,
    ) -> Result<(Self, DynamicsFactors<N, L>), DynamicsError> {
        let mut dynamics = Self::zeros();
        let mut factors = DynamicsFactors::zeros();
        Self::from_terms_into(terms, f_ext, &mut dynamics, &mut factors)?;
        Ok((dynamics, factors))
    }

    /// All terms zero: storage for [`Self::from_terms_into`].
    pub fn zeros() -> Self {
        Self {
            a0: Vector::zeros(),
            w: Matrix::zeros(),
            lambda0: Vector::zeros(),
            lambda_gain: Matrix::zeros(),
            output_drift: Vector::zeros(),
            gain: Matrix::zeros(),
        }
    }

    /// [`Self::from_terms_factored`] written into caller-owned storage (`out`, `factors`):
    /// the same arithmetic in the same order, without moving the dynamics and the factors
    /// through a returned value (on the law's step that move was ≈ 150 instructions of
    /// `memcpy`, `docs/benchmarks.md`). On an error, `out` and `factors` hold no meaning.
    ///
    /// # Allocation
    /// None: two Cholesky factorizations of N×N and L×L stack matrices.
    pub fn from_terms_into(
        terms: &StateTerms<N, L, M>,
        f_ext: &Vector<N>,
        out: &mut Self,
        factors: &mut DynamicsFactors<N, L>,
    ) -> Result<(), DynamicsError> {
        let g_jac = &terms.constraint_jacobian;
        // The factorizations written out for fixed size: nalgebra's arithmetic in its order
        // (bit for bit), without its dynamically sized views.
        if !factors.mass.factor_from(&terms.mass) {
            return Err(DynamicsError::MassNotPositiveDefinite);
        }
        let mut minv_f = terms.forces + f_ext;
        factors.mass.solve_in_place(&mut minv_f);
        factors.minv_gt = g_jac.transpose();
        factors.mass.solve_in_place(&mut factors.minv_gt);
        let mut minv_b = terms.input;
        factors.mass.solve_in_place(&mut minv_b);
        let minv_gt = &factors.minv_gt;
        if !factors.constraint.factor_from(&(g_jac * minv_gt)) {
            return Err(DynamicsError::ConstraintsSingular);
        }
        out.lambda0 = -terms.constraint_curvature - g_jac * minv_f;
        factors.constraint.solve_in_place(&mut out.lambda0);
        out.lambda_gain = g_jac * minv_b;
        factors.constraint.solve_in_place(&mut out.lambda_gain);
        out.a0 = minv_f + minv_gt * out.lambda0;
        out.w = minv_b - minv_gt * out.lambda_gain;
        out.output_drift = terms.output_jacobian * out.a0 + terms.output_curvature;
        out.gain = terms.output_jacobian * out.w;
        factors.constraint_jacobian = *g_jac;
        Ok(())
    }

    /// Accelerations v' for input u (the plant's own evaluation is
    /// [`constrained_acceleration`]).
    pub fn acceleration(&self, u: &Vector<M>) -> Vector<N> {
        self.a0 + self.w * u
    }

    /// The input that gives the output acceleration `y_dd` (servo-constraint at acceleration
    /// level), or `None` when S is singular.
    pub fn servo_input(&self, y_dd: &Vector<M>) -> Option<Vector<M>> {
        solve_vector(&self.gain, &(y_dd - self.output_drift))
    }
}

/// The accelerations v' of the constrained dynamics at (q, v) for one input u and extra force
/// `f_ext`: what the plant integrates, equal to `AffineDynamics::evaluate(..).acceleration(u)`
/// to round-off at less than half its cost (no output Jacobian and curvature, no solve per
/// input column).
///
/// # Allocation
/// None: two Cholesky factorizations of N×N and L×L stack matrices.
pub fn constrained_acceleration<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
    v: &Vector<N>,
    u: &Vector<M>,
    f_ext: &Vector<N>,
) -> Result<Vector<N>, DynamicsError> {
    let mut mass = Matrix::<N, N>::zeros();
    let mut r = Vector::<N>::zeros();
    let mut g_jac = Matrix::<L, N>::zeros();
    let mut g_curv = Vector::<L>::zeros();
    let mut b = Matrix::<N, M>::zeros();
    model.dynamics_terms(q, v, &mut mass, &mut r, &mut g_jac, &mut g_curv);
    model.input_matrix(q, &mut b);
    r += f_ext + b * u;
    let mass_chol = Cholesky::new(mass).ok_or(DynamicsError::MassNotPositiveDefinite)?;
    let minv_r = mass_chol.solve(&r);
    let minv_gt = mass_chol.solve(&g_jac.transpose());
    let a_chol = Cholesky::new(g_jac * minv_gt).ok_or(DynamicsError::ConstraintsSingular)?;
    let lambda = a_chol.solve(&(-g_curv - g_jac * minv_r));
    Ok(minv_r + minv_gt * lambda)
}
