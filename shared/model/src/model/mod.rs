//! Multibody models in the form of `docs/method.md` §1 (system class):
//!
//! ```text
//! q' = v
//! M(q) v' = f(q, v) + J(q)ᵀ μ + G(q)ᵀ λ + B(q) u
//! 0 = J(q) v + j(q)          (P non-holonomic constraints)
//! 0 = g(q)                   (L holonomic constraints, G = ∂g/∂q)
//! y = h(q)                   (M outputs, M inputs)
//! ```
//!
//! A model is an immutable value built once from its parameters; every evaluation writes into
//! caller-owned fixed-size storage, allocates nothing and cannot fail. Dimensions are const
//! generic parameters of the [`Model`] trait, so solvers written against it work on stack
//! matrices of the right size for every model, and associated constants of [`Dimensions`], so
//! that the one place that picks a model ([`system`]) can name them.

pub mod car;
pub mod cholesky;
pub mod dynamics;
pub mod fivebar;
pub mod linalg;
pub mod planar;
pub mod system;
pub mod tree;
pub mod tree_walk;

use nalgebra::{SMatrix, SVector};

/// Generalized coordinates or velocities of an `N`-coordinate model.
pub type Vector<const N: usize> = SVector<f64, N>;
/// A dense fixed-size matrix with `R` rows and `C` columns.
pub type Matrix<const R: usize, const C: usize> = SMatrix<f64, R, C>;

/// The dimensions of a mechanism as associated constants, and its name: what code that picked
/// the model once ([`with_system!`](crate::with_system) with a type name) passes as const generic arguments,
/// `f::<{ Mdl::N }, { Mdl::M }>()`, instead of writing each model's numbers at the call site.
///
/// Apart from [`Model`], whose dimensions are const generic parameters: stable Rust cannot bound
/// `Model<{ Self::N }, ..>`. The two agree wherever it matters: a call `f::<Mdl, { Mdl::N },
/// ..>` whose bound is `Mdl: Model<N, L, M, P>` does not compile for a model whose constants
/// differ from its [`Model`] impl.
pub trait Dimensions {
    /// Generalized coordinates N.
    const N: usize;
    /// Holonomic constraints L.
    const L: usize;
    /// Inputs M (and as many outputs).
    const M: usize;
    /// Non-holonomic constraints P.
    const P: usize;
    /// Internal coordinates K = N − L − M of the position level η1 (`docs/method.md` §3): what
    /// the M servo constraints y = y_ref leave free. With P = 0 the velocity level η2 has as
    /// many, and the internal state (η1, η2) 2K entries.
    const K: usize = Self::N - Self::L - Self::M;
    /// The name of the model as a scenario's `model` field and a feedforward table's identity
    /// write it.
    const NAME: &'static str;
}

/// Step of the default [`Model::mass_rate_times_v`], relative to |v| (rad or m).
const MASS_DERIVATIVE_STEP: f64 = 1e-3;

/// Time step of the default [`Model::free_momentum_rate_derivative`] (s).
const MOMENTUM_RATE_STEP: f64 = 1e-4;

/// A multibody model with `N` generalized coordinates, `L` holonomic constraints, `M` inputs
/// (and as many outputs) and `P` non-holonomic constraints (default 0).
///
/// Conventions: `f` holds every force that is not a constraint reaction or an input
/// (Coriolis/centrifugal, springs, dampers, gravity), already on the right-hand side.
/// The `*_curvature` functions return the velocity-quadratic part of the second time
/// derivative, `(∂(G(q) v)/∂q) v`, so that `d²g/dt² = G v' + (G v)' v`.
///
/// # Allocation
/// None in any method: implementations write into the given storage.
pub trait Model<const N: usize, const L: usize, const M: usize, const P: usize = 0> {
    /// Mass matrix M(q), symmetric positive definite.
    fn mass_matrix(&self, q: &Vector<N>, out: &mut Matrix<N, N>);
    /// Applied and velocity-dependent generalized forces f(q, v) (right-hand side).
    fn forces(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>);
    /// Holonomic constraint residual g(q).
    fn constraints(&self, q: &Vector<N>, out: &mut Vector<L>);
    /// Holonomic constraint Jacobian G(q) = ∂g/∂q.
    fn constraint_jacobian(&self, q: &Vector<N>, out: &mut Matrix<L, N>);
    /// Velocity-quadratic term (∂(G(q) v)/∂q) v of the constraint acceleration.
    fn constraint_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<L>);
    /// Input matrix B(q): generalized force per unit input.
    fn input_matrix(&self, q: &Vector<N>, out: &mut Matrix<N, M>);
    /// Output y = h(q).
    fn output(&self, q: &Vector<N>, out: &mut Vector<M>);
    /// Output Jacobian h'(q) = ∂h/∂q.
    fn output_jacobian(&self, q: &Vector<N>, out: &mut Matrix<M, N>);
    /// Velocity-quadratic term (∂(h'(q) v)/∂q) v of the output acceleration.
    fn output_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<M>);
    /// M(q), f(q, v), G(q) and the constraint curvature (∂(G v)/∂q) v at one state in one
    /// call: what the constrained dynamics needs at every integrator stage. The default calls
    /// the four methods; a model whose terms share work (the five-bar's sin and cos of each
    /// angle) overrides it.
    fn dynamics_terms(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        mass: &mut Matrix<N, N>,
        forces: &mut Vector<N>,
        g_jac: &mut Matrix<L, N>,
        g_curv: &mut Vector<L>,
    ) {
        self.mass_matrix(q, mass);
        self.forces(q, v, forces);
        self.constraint_jacobian(q, g_jac);
        self.constraint_curvature(q, v, g_curv);
    }
    /// Total mechanical energy (kinetic plus potential, including springs) in J; conserved
    /// when dampers and inputs are zero. Used to check integrators.
    fn energy(&self, q: &Vector<N>, v: &Vector<N>) -> f64;

    /// `Ṁ(q)[v] v`: the mass matrix differentiated along v, times v. The default is a
    /// five-point central difference of [`Self::mass_matrix`] (truncation O(h⁴) with
    /// h = 1e-3/|v|, about 1e-12 relative); a model with M(q) in closed form overrides it
    /// with the exact derivative.
    fn mass_rate_times_v(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        let norm = v.norm();
        if norm == 0.0 {
            *out = Vector::<N>::zeros();
            return;
        }
        let h = MASS_DERIVATIVE_STEP / norm;
        let mut m = [Matrix::<N, N>::zeros(); 4];
        for (k, s) in [-2.0, -1.0, 1.0, 2.0].iter().enumerate() {
            self.mass_matrix(&(q + v * (s * h)), &mut m[k]);
        }
        let dm = (m[0] - m[1] * 8.0 + m[2] * 8.0 - m[3]) / (12.0 * h);
        *out = dm * v;
    }

    /// The rate of p(q, v) = Ṁ(q)[v] v + f(q, v) (the rate of the momentum M v without the
    /// inputs and the constraint reactions) along the trajectory q' = v, v' = `a`. The default
    /// is a central difference in time (step 1e-4 s: truncation about 1e-9 relative, with the
    /// round-off of the default [`Self::mass_rate_times_v`] about 1e-9); a model with M and f
    /// in closed form overrides it with the exact derivative ∂p/∂q v + ∂p/∂v a.
    fn free_momentum_rate_derivative(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        a: &Vector<N>,
        out: &mut Vector<N>,
    ) {
        let h = MOMENTUM_RATE_STEP;
        let p = |q: &Vector<N>, v: &Vector<N>| {
            let mut rate = Vector::<N>::zeros();
            let mut f = Vector::<N>::zeros();
            self.mass_rate_times_v(q, v, &mut rate);
            self.forces(q, v, &mut f);
            rate + f
        };
        let ahead = p(&(q + v * h), &(v + a * h));
        let behind = p(&(q - v * h), &(v - a * h));
        *out = (ahead - behind) / (2.0 * h);
    }

    /// Every term of the dynamics and the output at one state in one call
    /// ([`dynamics::StateTerms`]): what a control law needs of the model at the measured
    /// state. The default calls [`Self::dynamics_terms`] and the single methods; a model whose
    /// terms share work (the five-bar's sin and cos of each angle) overrides it. `out` brings
    /// [`dynamics::StateTerms::momentum_rows`], the rows of Ṁ[v] v and of the momentum-rate
    /// partials the caller reads; a model may skip the others (the default computes them).
    ///
    /// # Allocation
    /// None.
    fn state_terms(&self, q: &Vector<N>, v: &Vector<N>, out: &mut dynamics::StateTerms<N, L, M>) {
        self.dynamics_terms(
            q,
            v,
            &mut out.mass,
            &mut out.forces,
            &mut out.constraint_jacobian,
            &mut out.constraint_curvature,
        );
        self.input_matrix(q, &mut out.input);
        self.output_jacobian(q, &mut out.output_jacobian);
        self.output_curvature(q, v, &mut out.output_curvature);
        self.mass_rate_times_v(q, v, &mut out.mass_rate_times_v);
    }

    /// Non-holonomic constraint matrix J(q). Models with `P = 0` keep the default.
    fn nonholonomic_jacobian(&self, q: &Vector<N>, out: &mut Matrix<P, N>) {
        const {
            assert!(
                P == 0,
                "a model with P > 0 must implement nonholonomic_jacobian"
            )
        };
        let _ = (q, out);
    }
    /// Non-holonomic constraint offset j(q) in `0 = J(q) v + j(q)`.
    fn nonholonomic_offset(&self, q: &Vector<N>, out: &mut Vector<P>) {
        const {
            assert!(
                P == 0,
                "a model with P > 0 must implement nonholonomic_offset"
            )
        };
        let _ = (q, out);
    }
    /// Velocity-dependent part of d/dt (J(q) v + j(q)) at fixed v': (∂(J v + j)/∂q) v.
    fn nonholonomic_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<P>) {
        const {
            assert!(
                P == 0,
                "a model with P > 0 must implement nonholonomic_curvature"
            )
        };
        let _ = (q, v, out);
    }
}
