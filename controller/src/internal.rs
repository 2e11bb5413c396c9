//! Internal dynamics of a model with position output, in the coordinates of `docs/method.md` §3
//! (coordinates of the internal dynamics; derivation in `docs/internal-dynamics.md`).
//!
//! With K = N − L − M internal degrees of freedom (P = 0: no non-holonomic constraints in the
//! benchmark class we run), the state (q, v) on the constraint manifold is equivalent to
//! (y, y', η) with
//!
//! ```text
//! η1 = ψ(q) = C q − c            position level, C ∈ R^{K×N} constant, [G; h'; C] invertible
//! η2 = N M(q) v                  velocity level, N ∈ R^{K×N} constant, N [Gᵀ B] = 0
//! ```
//!
//! Both satisfy η'K = 0 (`docs/method.md` §2, internal dynamics without the DAE): their rates
//! contain neither the multipliers nor u,
//!
//! ```text
//! η1' = C v
//! η2' = N Ṁ(q)[v] v + N f(q, v)           (Ṁ[v] = directional derivative of M along v)
//! ```
//!
//! For the inverse model the solver uses the equivalent chart z = (η1, η1') (the map
//! η2 ↔ η1' at fixed (q, y') is the linear bijection through v): its rate follows from the
//! servo-constraint input exactly, without differentiating M,
//!
//! ```text
//! z' = (η1', C v'),  v' = a0 + W u_ff,  S u_ff = y_ref'' − b   (docs/method.md §4, AffineDynamics)
//! ```
//!
//! # Coordinates of the benchmarks
//! - Car (A): η1 = s (slider), N = (0, 1): η2 = m2 cos α x' + m2 s', the slider's momentum along
//!   the rail.
//! - Five-bar (B): η1 = ψ − φ2 − δ0 (the spring deflection, zero at every rest), N = e_ψᵀ:
//!   η2 is the tool's row of M v, its angular momentum about P. The loop Jacobian G has a zero
//!   ψ column and B acts on θ1, θ2 only, so N [Gᵀ B] = 0.
//!
//! # API for the feedback law
//! [`InternalCoordinates::eta`] maps a measured (q, v) to η; [`InternalCoordinates::eta_rates`]
//! is the right-hand side of the internal dynamics at (q, v); [`ZeroDynamics::rate`] is the
//! internal dynamics driven by a reference sample, in the chart z; [`ZeroDynamics::jacobians`]
//! linearizes it along the reference (z' ≈ A z + B_y y + B_dy y' + B_ddy y'' around a sample).

use funnelrt_shared::model::car::Car;
use funnelrt_shared::model::dynamics::{
    AffineDynamics, DynamicsError, MomentumRatePartials, StateTerms,
};
use funnelrt_shared::model::fivebar::{FiveBar, idx};
use funnelrt_shared::model::linalg::{solve, solve_vector};
use funnelrt_shared::model::{Matrix, Model, Vector};

/// Why the internal coordinates could not be inverted or the dynamics evaluated at a state.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum InternalError {
    /// [G; h'; C] is numerically singular: (y, η1) are no coordinates here.
    #[error(
        "[G; h'; C] is singular (condition number {condition:.3e}): (y, eta) are no coordinates here"
    )]
    ChartSingular {
        /// Frobenius condition number of [G; h'; C] (∞ when not invertible).
        condition: f64,
    },
    /// Newton's method for q from (y, η1) did not converge.
    #[error(
        "no configuration with the requested output and internal coordinates (Newton residual {residual:.3e})"
    )]
    NoConfiguration {
        /// Last residual norm.
        residual: f64,
    },
    /// The high-frequency gain S is singular: the relative degree is not (2, .., 2).
    #[error("the high-frequency gain S is singular (condition number {condition:.3e})")]
    GainSingular {
        /// Frobenius condition number of S.
        condition: f64,
    },
    /// M or G M⁻¹ Gᵀ lost definiteness.
    #[error("{0}")]
    Dynamics(#[from] DynamicsError),
}

/// Frobenius-norm condition number ‖A‖_F ‖A⁻¹‖_F of a square matrix (∞ if singular). An upper
/// bound on the 2-norm condition number within a factor K; cheap for small fixed sizes.
pub fn condition_number<const K: usize>(a: &Matrix<K, K>) -> f64 {
    match solve(a, &Matrix::<K, K>::identity()) {
        Some(inv) => a.norm() * inv.norm(),
        None => f64::INFINITY,
    }
}

/// Determinant by Gaussian elimination with partial pivoting (0 for a singular matrix). Its
/// sign, followed along a reference, detects a singularity between two samples that the
/// condition number at the samples can miss (`docs/feedforward.md` §1).
pub fn determinant<const K: usize>(a: &Matrix<K, K>) -> f64 {
    let mut a = *a;
    let mut det = 1.0;
    for col in 0..K {
        let pivot_row = (col..K)
            .max_by(|&i, &j| a[(i, col)].abs().total_cmp(&a[(j, col)].abs()))
            .unwrap_or(col);
        if a[(pivot_row, col)] == 0.0 {
            return 0.0;
        }
        if pivot_row != col {
            a.swap_rows(col, pivot_row);
            det = -det;
        }
        det *= a[(col, col)];
        for r in col + 1..K {
            let factor = a[(r, col)] / a[(col, col)];
            for c in col..K {
                a[(r, c)] -= factor * a[(col, c)];
            }
        }
    }
    det
}

/// Condition numbers above which a matrix counts as singular for the relative-degree checks.
pub const MAX_CONDITION: f64 = 1e10;

/// The linear internal coordinates of one model: η1 = C q − c, η2 = N M(q) v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InternalCoordinates<const N: usize, const K: usize> {
    /// C: the position-level selector (K×N, dimensionless).
    pub position: Matrix<K, N>,
    /// c: offset of η1 so that η1 = 0 at the natural rest (rad or m).
    pub offset: Vector<K>,
    /// N: the momentum selector (K×N) with N [Gᵀ B] = 0.
    pub momentum: Matrix<K, N>,
}

impl InternalCoordinates<2, 1> {
    /// Car (A): η1 = s, η2 = (0, 1) M v.
    pub fn car(_model: &Car) -> Self {
        Self {
            position: Matrix::<1, 2>::new(0.0, 1.0),
            offset: Vector::<1>::zeros(),
            momentum: Matrix::<1, 2>::new(0.0, 1.0),
        }
    }
}

impl InternalCoordinates<5, 1> {
    /// Five-bar (B): η1 = ψ − φ2 − δ0 (spring deflection), η2 = e_ψᵀ M v.
    pub fn fivebar(model: &FiveBar) -> Self {
        let mut position = Matrix::<1, 5>::zeros();
        position[idx::PSI] = 1.0;
        position[idx::PHI2] = -1.0;
        let mut momentum = Matrix::<1, 5>::zeros();
        momentum[idx::PSI] = 1.0;
        Self {
            position,
            offset: Vector::<1>::new(model.delta0),
            momentum,
        }
    }
}

impl<const N: usize, const K: usize> InternalCoordinates<N, K> {
    /// η1 = C q − c.
    pub fn position_level(&self, q: &Vector<N>) -> Vector<K> {
        self.position * q - self.offset
    }

    /// η2 = N M v from the mass matrix M(q).
    pub fn momentum_level(&self, mass: &Matrix<N, N>, v: &Vector<N>) -> Vector<K> {
        self.momentum * mass * v
    }

    /// The coordinates where the momentum selector N has a non-zero entry: the only rows of
    /// Ṁ[v] v and of the momentum-rate partials that η2' and η2'' read
    /// ([`StateTerms::momentum_rows`]; on the five-bar, N = e_ψ selects one row of five).
    pub fn momentum_rows(&self) -> [bool; N] {
        std::array::from_fn(|i| (0..K).any(|k| self.momentum[(k, i)] != 0.0))
    }

    /// η2' = N (Ṁ[v] v + f) from `Ṁ(q)[v] v` and the forces f(q, v) (`docs/method.md` §3).
    pub fn momentum_rate(&self, mass_rate_times_v: &Vector<N>, forces: &Vector<N>) -> Vector<K> {
        self.momentum * (mass_rate_times_v + forces)
    }

    /// η = (η1, η2) at (q, v), written as two K-vectors.
    ///
    /// # Allocation
    /// None.
    pub fn eta<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        v: &Vector<N>,
    ) -> (Vector<K>, Vector<K>) {
        let mut mass = Matrix::<N, N>::zeros();
        model.mass_matrix(q, &mut mass);
        (self.position_level(q), self.momentum_level(&mass, v))
    }

    /// Rates (η1', η2') at (q, v): `docs/method.md` §3, independent of u and of the multipliers.
    ///
    /// # Allocation
    /// None.
    pub fn eta_rates<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        v: &Vector<N>,
    ) -> (Vector<K>, Vector<K>) {
        let mut f = Vector::<N>::zeros();
        let mut mass_rate = Vector::<N>::zeros();
        model.forces(q, v, &mut f);
        model.mass_rate_times_v(q, v, &mut mass_rate);
        (self.position * v, self.momentum_rate(&mass_rate, &f))
    }

    /// η2'' at (q, v) along the accelerations `accel`: the rate of η2'(q, v) on the trajectory
    /// q' = v, v' = accel, N times [`Model::free_momentum_rate_derivative`] (exact for the
    /// five-bar, a central difference in time for models without the closed form). Used for
    /// the second rate of the new output (`docs/funnel-feedback.md` §4).
    ///
    /// # Allocation
    /// None.
    pub fn momentum_rate_derivative<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        v: &Vector<N>,
        accel: &Vector<N>,
    ) -> Vector<K> {
        let mut rate = Vector::<N>::zeros();
        model.free_momentum_rate_derivative(q, v, accel, &mut rate);
        self.momentum * rate
    }

    /// [`Self::momentum_rate_derivative`] with the model's `terms` at (q, v): from their
    /// momentum-rate partials where the model has them (no second evaluation of the model),
    /// otherwise by [`Model::free_momentum_rate_derivative`].
    ///
    /// # Allocation
    /// None.
    pub fn momentum_rate_derivative_from<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        terms: &StateTerms<N, L, M>,
        (q, v): (&Vector<N>, &Vector<N>),
        accel: &Vector<N>,
    ) -> Vector<K> {
        match &terms.momentum_rate_partials {
            Some(partials) => self.selected_momentum_rate(partials, accel),
            None => self.momentum_rate_derivative(model, q, v, accel),
        }
    }

    /// N ṗ = N (drift + (∂p/∂v) a) from the momentum-rate partials, over N's non-zero columns
    /// only (on B one row of five: the law selects those rows of the partials,
    /// [`Self::momentum_rows`], and the others are zero): each selected row's sum in the order
    /// of nalgebra's products (j = 0, 1, …), so for finite accelerations the result is the full
    /// product `N * partials.rate(a)` without its 5×5 product and the rows N multiplies by zero
    /// (`docs/benchmarks.md`, fifth pass; the recordings are compared there).
    ///
    /// # Allocation
    /// None.
    fn selected_momentum_rate(
        &self,
        partials: &MomentumRatePartials<N>,
        accel: &Vector<N>,
    ) -> Vector<K> {
        let mut out = Vector::<K>::zeros();
        for (k, slot) in out.iter_mut().enumerate() {
            let mut sum = 0.0;
            for i in 0..N {
                let n = self.momentum[(k, i)];
                if n == 0.0 {
                    continue;
                }
                let mut row = 0.0;
                for j in 0..N {
                    row += partials.velocity_jacobian[(i, j)] * accel[j];
                }
                sum += n * (partials.drift[i] + row);
            }
            *slot = sum;
        }
        out
    }

    /// The N×N matrix [G; h'; C] at q and the position residual [g; h − y; C q − c − η1].
    fn chart<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        y: &Vector<M>,
        eta1: &Vector<K>,
    ) -> (Matrix<N, N>, Vector<N>) {
        const { assert!(L + M + K == N, "K must be N - L - M") };
        let mut g = Vector::<L>::zeros();
        let mut gj = Matrix::<L, N>::zeros();
        let mut h = Vector::<M>::zeros();
        let mut hj = Matrix::<M, N>::zeros();
        model.constraints(q, &mut g);
        model.constraint_jacobian(q, &mut gj);
        model.output(q, &mut h);
        model.output_jacobian(q, &mut hj);
        let mut jac = Matrix::<N, N>::zeros();
        let mut res = Vector::<N>::zeros();
        jac.view_mut((0, 0), (L, N)).copy_from(&gj);
        jac.view_mut((L, 0), (M, N)).copy_from(&hj);
        jac.view_mut((L + M, 0), (K, N)).copy_from(&self.position);
        res.rows_mut(0, L).copy_from(&g);
        res.rows_mut(L, M).copy_from(&(h - y));
        res.rows_mut(L + M, K)
            .copy_from(&(self.position_level(q) - eta1));
        (jac, res)
    }

    /// q with g(q) = 0, h(q) = y, ψ(q) = η1, by Newton's method from `q_guess` (to 1e-13).
    ///
    /// # Allocation
    /// None.
    pub fn recover_configuration<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        y: &Vector<M>,
        eta1: &Vector<K>,
        q_guess: &Vector<N>,
    ) -> Result<(Vector<N>, Matrix<N, N>), InternalError> {
        let mut q = *q_guess;
        let mut residual = f64::INFINITY;
        for _ in 0..30 {
            let (jac, res) = self.chart(model, &q, y, eta1);
            residual = res.norm();
            if residual < 1e-13 {
                return Ok((q, jac));
            }
            // `ok_or_else`: the condition number (an inverse) only for the error, not for
            // every successful Newton step.
            let step = solve_vector(&jac, &res).ok_or_else(|| InternalError::ChartSingular {
                condition: condition_number(&jac),
            })?;
            q -= step;
            if !q.iter().all(|x| x.is_finite()) {
                break;
            }
        }
        Err(InternalError::NoConfiguration { residual })
    }

    /// (q, v) from (y, y', η1, η2): `docs/method.md` §3, q by Newton, v from
    /// [G; h'; N M] v = (0, y', η2).
    pub fn recover<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        y: &Vector<M>,
        dy: &Vector<M>,
        eta: (&Vector<K>, &Vector<K>),
        q_guess: &Vector<N>,
    ) -> Result<(Vector<N>, Vector<N>), InternalError> {
        let (q, jac) = self.recover_configuration(model, y, eta.0, q_guess)?;
        let v = self.recover_velocity(model, &q, jac, dy, eta.1)?;
        Ok((q, v))
    }

    /// The velocity half of [`Self::recover`]: v from [G; h'; N M] v = (0, y', η2) at the
    /// configuration `q`, with `jac` the chart Jacobian [`Self::recover_configuration`] returned
    /// with it. Split off so that a caller that moves only (y', η2) (the coverage's difference
    /// quotients) solves for q once.
    ///
    /// # Allocation
    /// None.
    pub fn recover_velocity<const L: usize, const M: usize>(
        &self,
        model: &impl Model<N, L, M>,
        q: &Vector<N>,
        mut jac: Matrix<N, N>,
        dy: &Vector<M>,
        eta2: &Vector<K>,
    ) -> Result<Vector<N>, InternalError> {
        let mut mass = Matrix::<N, N>::zeros();
        model.mass_matrix(q, &mut mass);
        jac.view_mut((L + M, 0), (K, N))
            .copy_from(&(self.momentum * mass));
        let mut rhs = Vector::<N>::zeros();
        rhs.rows_mut(L, M).copy_from(dy);
        rhs.rows_mut(L + M, K).copy_from(eta2);
        solve_vector(&jac, &rhs).ok_or_else(|| InternalError::ChartSingular {
            condition: condition_number(&jac),
        })
    }
}

/// The internal dynamics driven by a reference: z = (η1, η1') ∈ R^D, D = 2K, with
/// z' = (η1', C v') along the servo-constraint y = y_ref (`docs/internal-dynamics.md` §3).
#[derive(Debug)]
pub struct ZeroDynamics<'a, Mdl, const N: usize, const L: usize, const M: usize, const K: usize> {
    /// The model (immutable).
    pub model: &'a Mdl,
    /// The internal coordinates.
    pub coords: InternalCoordinates<N, K>,
}

// Manual impls: a shared reference is Copy whatever the model type is.
impl<Mdl, const N: usize, const L: usize, const M: usize, const K: usize> Clone
    for ZeroDynamics<'_, Mdl, N, L, M, K>
{
    fn clone(&self) -> Self {
        *self
    }
}
impl<Mdl, const N: usize, const L: usize, const M: usize, const K: usize> Copy
    for ZeroDynamics<'_, Mdl, N, L, M, K>
{
}

/// Everything the servo-constraint fixes at one time: the reference state and input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoState<const N: usize, const M: usize, const K: usize> {
    /// Configuration q.
    pub q: Vector<N>,
    /// Velocities v.
    pub v: Vector<N>,
    /// Accelerations v'.
    pub dv: Vector<N>,
    /// Servo-constraint input u_ff.
    pub u: Vector<M>,
    /// η1'' = C v'.
    pub eta1_dd: Vector<K>,
    /// Condition number of the chart [G; h'; C].
    pub chart_condition: f64,
    /// Condition number of the high-frequency gain S.
    pub gain_condition: f64,
    /// det [G; h'; C]: a sign change between two samples means the chart is singular in between.
    pub chart_determinant: f64,
    /// det S: a sign change between two samples means S is singular in between.
    pub gain_determinant: f64,
}

/// A reference sample: y_ref and its first two derivatives at one time.
pub type OutputSample<const M: usize> = [Vector<M>; 3];

impl<'a, Mdl, const N: usize, const L: usize, const M: usize, const K: usize>
    ZeroDynamics<'a, Mdl, N, L, M, K>
where
    Mdl: Model<N, L, M>,
{
    /// The internal dynamics of `model` in the coordinates `coords`.
    pub fn new(model: &'a Mdl, coords: InternalCoordinates<N, K>) -> Self {
        Self { model, coords }
    }

    /// The servo state at the reference sample `yref` = (y, y', y'') and internal state
    /// (η1, η1'), Newton warm-started from `q_guess`. With `check` the condition numbers of
    /// [G; h'; C] and S are computed and compared with [`MAX_CONDITION`].
    ///
    /// # Allocation
    /// None.
    pub fn servo_state(
        &self,
        yref: &OutputSample<M>,
        eta1: &Vector<K>,
        eta1_d: &Vector<K>,
        q_guess: &Vector<N>,
        check: bool,
    ) -> Result<ServoState<N, M, K>, InternalError> {
        let (q, jac) = self
            .coords
            .recover_configuration(self.model, &yref[0], eta1, q_guess)?;
        self.servo_at(yref, q, &jac, eta1_d, check)
    }

    /// The servo state at a configuration `q` already on (y, η1), with its chart matrix `jac`
    /// = `[G; h'; C](q)` from [`InternalCoordinates::recover_configuration`]: the part of
    /// [`Self::servo_state`] after Newton's method (η1' enters only here, linearly through v).
    ///
    /// # Allocation
    /// None.
    pub fn servo_at(
        &self,
        yref: &OutputSample<M>,
        q: Vector<N>,
        jac: &Matrix<N, N>,
        eta1_d: &Vector<K>,
        check: bool,
    ) -> Result<ServoState<N, M, K>, InternalError> {
        let mut rhs = Vector::<N>::zeros();
        rhs.rows_mut(L, M).copy_from(&yref[1]);
        rhs.rows_mut(L + M, K).copy_from(eta1_d);
        let chart_condition = if check { condition_number(jac) } else { 0.0 };
        if chart_condition > MAX_CONDITION {
            return Err(InternalError::ChartSingular {
                condition: chart_condition,
            });
        }
        let v = solve_vector(jac, &rhs).ok_or_else(|| InternalError::ChartSingular {
            condition: condition_number(jac),
        })?;
        let dynamics = AffineDynamics::evaluate(self.model, &q, &v, &Vector::<N>::zeros())?;
        let gain_condition = if check {
            condition_number(&dynamics.gain)
        } else {
            0.0
        };
        if gain_condition > MAX_CONDITION {
            return Err(InternalError::GainSingular {
                condition: gain_condition,
            });
        }
        let u = dynamics
            .servo_input(&yref[2])
            .ok_or_else(|| InternalError::GainSingular {
                condition: condition_number(&dynamics.gain),
            })?;
        let dv = dynamics.acceleration(&u);
        let (chart_determinant, gain_determinant) = if check {
            (determinant(jac), determinant(&dynamics.gain))
        } else {
            (0.0, 0.0)
        };
        Ok(ServoState {
            q,
            v,
            dv,
            u,
            eta1_dd: self.coords.position * dv,
            chart_condition,
            gain_condition,
            chart_determinant,
            gain_determinant,
        })
    }

    /// z' at z = (η1, η1') for the reference sample `yref`, with the servo state it implies.
    pub fn rate<const D: usize>(
        &self,
        yref: &OutputSample<M>,
        z: &Vector<D>,
        q_guess: &Vector<N>,
    ) -> Result<(Vector<D>, ServoState<N, M, K>), InternalError> {
        const { assert!(D == 2 * K, "D must be 2K") };
        let eta1 = z.fixed_rows::<K>(0).into_owned();
        let eta1_d = z.fixed_rows::<K>(K).into_owned();
        let s = self.servo_state(yref, &eta1, &eta1_d, q_guess, false)?;
        let mut dz = Vector::<D>::zeros();
        dz.fixed_rows_mut::<K>(0).copy_from(&eta1_d);
        dz.fixed_rows_mut::<K>(K).copy_from(&s.eta1_dd);
        Ok((dz, s))
    }

    /// Jacobian ∂z'/∂z at (yref, z) by central differences (step 1e-6 per component).
    pub fn state_jacobian<const D: usize>(
        &self,
        yref: &OutputSample<M>,
        z: &Vector<D>,
        q_guess: &Vector<N>,
    ) -> Result<Matrix<D, D>, InternalError> {
        let h = 1e-6;
        let mut a = Matrix::<D, D>::zeros();
        for j in 0..D {
            let mut zp = *z;
            let mut zm = *z;
            zp[j] += h;
            zm[j] -= h;
            let (fp, _) = self.rate(yref, &zp, q_guess)?;
            let (fm, _) = self.rate(yref, &zm, q_guess)?;
            a.set_column(j, &((fp - fm) / (2.0 * h)));
        }
        Ok(a)
    }

    /// Linearization of the internal dynamics along a reference sample:
    /// `δz' ≈ A δz + B_y δy + B_dy δy' + B_ddy δy''`, returned as (A, [B_y, B_dy, B_ddy]),
    /// by central differences. The feedback's new output is built from the unstable part of A.
    pub fn jacobians<const D: usize>(
        &self,
        yref: &OutputSample<M>,
        z: &Vector<D>,
        q_guess: &Vector<N>,
    ) -> Result<(Matrix<D, D>, [Matrix<D, M>; 3]), InternalError> {
        let a = self.state_jacobian(yref, z, q_guess)?;
        let h = 1e-6;
        let mut b = [Matrix::<D, M>::zeros(); 3];
        for (order, bk) in b.iter_mut().enumerate() {
            for j in 0..M {
                let mut yp = *yref;
                let mut ym = *yref;
                yp[order][j] += h;
                ym[order][j] -= h;
                let (fp, _) = self.rate(&yp, z, q_guess)?;
                let (fm, _) = self.rate(&ym, z, q_guess)?;
                bk.set_column(j, &((fp - fm) / (2.0 * h)));
            }
        }
        Ok((a, b))
    }

    /// The equilibrium η1 of the internal dynamics at the output at rest `y` (y' = y'' = 0),
    /// by Newton's method on η1'' = 0 from η1 = 0; with the configuration there.
    pub fn equilibrium(
        &self,
        y: &Vector<M>,
        q_guess: &Vector<N>,
    ) -> Result<(Vector<K>, Vector<N>), InternalError> {
        let rest = [*y, Vector::<M>::zeros(), Vector::<M>::zeros()];
        let zero = Vector::<K>::zeros();
        let mut eta1 = Vector::<K>::zeros();
        let mut q = *q_guess;
        for _ in 0..30 {
            let s = self.servo_state(&rest, &eta1, &zero, &q, false)?;
            q = s.q;
            if s.eta1_dd.norm() < 1e-13 {
                return Ok((eta1, q));
            }
            let h = 1e-6;
            let mut jac = Matrix::<K, K>::zeros();
            for j in 0..K {
                let mut ep = eta1;
                ep[j] += h;
                let sp = self.servo_state(&rest, &ep, &zero, &q, false)?;
                jac.set_column(j, &((sp.eta1_dd - s.eta1_dd) / h));
            }
            eta1 -= solve_vector(&jac, &s.eta1_dd).ok_or(InternalError::NoConfiguration {
                residual: s.eta1_dd.norm(),
            })?;
        }
        Err(InternalError::NoConfiguration {
            residual: f64::INFINITY,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn condition_number_and_determinant_agree_with_hand_values() {
        assert!((condition_number(&Matrix::<3, 3>::identity()) - 3.0).abs() < 1e-14);
        let s = Matrix::<2, 2>::new(1.0, 2.0, 2.0, 4.0);
        assert!(condition_number(&s).is_infinite());
        assert_eq!(determinant(&s), 0.0);
        let a = Matrix::<3, 3>::new(0.0, 2.0, 1.0, 1.0, -1.0, 4.0, 3.0, 0.5, -2.0);
        let want = 0.0 * (2.0 - 2.0) - 2.0 * (-2.0 - 12.0) + 1.0 * (0.5 + 3.0);
        assert!(
            (determinant(&a) - want).abs() < 1e-12,
            "{}",
            determinant(&a)
        );
    }

    #[test]
    fn the_selected_momentum_rate_is_the_full_products_bit_for_bit() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/b-nominal.toml");
        let scenario = funnelrt_shared::scenario::Scenario::load(path).unwrap();
        let funnelrt_shared::scenario::System::FiveBar { model, rest, .. } = scenario.system else {
            panic!("B is a five-bar")
        };
        let coords = InternalCoordinates::fivebar(&model);
        let q0 = rest;
        for step in 0..40 {
            let x = step as f64 * 0.37;
            let q = q0 + Vector::<5>::from_fn(|i, _| 0.05 * (x + i as f64).sin());
            let v = Vector::<5>::from_fn(|i, _| 0.8 * (1.3 * x - i as f64).cos());
            let accel = Vector::<5>::from_fn(|i, _| 20.0 * (0.7 * x + 2.0 * i as f64).sin());
            // The law's evaluation (only N's rows) and the full one give the same number.
            let rows = StateTerms::of_rows(&model, &q, &v, coords.momentum_rows());
            let full = StateTerms::of(&model, &q, &v);
            let want = coords.momentum * full.momentum_rate_partials.unwrap().rate(&accel);
            let got = coords.selected_momentum_rate(&rows.momentum_rate_partials.unwrap(), &accel);
            assert_eq!(got[0].to_bits(), want[0].to_bits(), "{got} against {want}");
        }
    }
}
