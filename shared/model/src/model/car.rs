//! Benchmark A of `docs/benchmark-systems.md` ("A. Mass on a car"): a car driven by a force
//! carries an inclined rail on which a mass slides, tied to the car by a spring and a damper.
//! Horizontal plane, no constraints.
//!
//! `q = (x, s)`: car position and slider position along the rail (m).
//! `M = [[m1 + m2, m2 cos α], [m2 cos α, m2]]`, `f = (0, −k s − d s')`, `B = (1, 0)ᵀ`,
//! `y = x + κ s`. With `κ = cos α` the output is the slider's horizontal position (minimum phase);
//! with `κ = 2` the zero dynamics are unstable.

use super::{Dimensions, Matrix, Model, Vector};
use crate::param::{ParamError, check_nonnegative, check_positive};

/// Number of generalized coordinates of the car model.
pub const N: usize = 2;
/// Number of holonomic constraints of the car model (none).
pub const L: usize = 0;
/// Number of inputs and outputs of the car model.
pub const M: usize = 1;

/// Physical parameters of the mass-on-car model.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct CarParams {
    /// Car mass m1 (kg), > 0.
    pub m1: f64,
    /// Slider mass m2 (kg), > 0.
    pub m2: f64,
    /// Spring stiffness k along the rail (N/m), ≥ 0.
    pub k: f64,
    /// Damper coefficient d along the rail (N·s/m), ≥ 0.
    pub d: f64,
    /// Rail inclination α against the direction of travel (rad), in (0, π/2].
    pub alpha: f64,
    /// Output weight κ in y = x + κ s (dimensionless), κ cos α ≠ 1.
    pub kappa: f64,
}

impl CarParams {
    /// Checks every field against its physical range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("m1", self.m1)?;
        check_positive("m2", self.m2)?;
        check_nonnegative("k", self.k)?;
        check_nonnegative("d", self.d)?;
        if !(self.alpha > 0.0 && self.alpha <= std::f64::consts::FRAC_PI_2) {
            return Err(ParamError::new(
                "alpha",
                self.alpha,
                "0 < alpha <= pi/2 (rad)",
            ));
        }
        if !self.kappa.is_finite() || (1.0 - self.kappa * self.alpha.cos()).abs() < 1e-9 {
            return Err(ParamError::new(
                "kappa",
                self.kappa,
                "finite with kappa*cos(alpha) != 1 (else the input does not reach the output)",
            ));
        }
        Ok(())
    }
}

/// The mass-on-car model: immutable parameters plus the derived constants of the mass matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Car {
    /// The parameters the model was built from.
    pub params: CarParams,
    mass: Matrix<N, N>,
}

impl Car {
    /// The rest configuration q0 = 0: car at the origin, slider at the spring's rest length
    /// (the spring force −k s vanishes there for every parameter set). The one definition of
    /// the car's rest state ([`crate::scenario::System::Car`] carries it).
    pub fn rest() -> Vector<N> {
        Vector::zeros()
    }

    /// Builds the model from validated parameters.
    pub fn new(params: CarParams) -> Result<Self, ParamError> {
        params.validate()?;
        let c = params.m2 * params.alpha.cos();
        let mass = Matrix::<N, N>::new(params.m1 + params.m2, c, c, params.m2);
        Ok(Self { params, mass })
    }

    /// High-frequency gain Γ = (1 − κ cos α)/(m1 + m2 sin²α) of `docs/benchmark-systems.md`.
    pub fn high_frequency_gain(&self) -> f64 {
        let p = &self.params;
        (1.0 - p.kappa * p.alpha.cos()) / (p.m1 + p.m2 * p.alpha.sin().powi(2))
    }
}

impl Dimensions for Car {
    const N: usize = N;
    const L: usize = L;
    const M: usize = M;
    const P: usize = 0;
    const NAME: &'static str = "car";
}

impl Model<N, L, M> for Car {
    fn mass_matrix(&self, _q: &Vector<N>, out: &mut Matrix<N, N>) {
        *out = self.mass;
    }
    fn forces(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        *out = Vector::<N>::new(0.0, -self.params.k * q[1] - self.params.d * v[1]);
    }
    fn constraints(&self, _q: &Vector<N>, _out: &mut Vector<L>) {}
    fn constraint_jacobian(&self, _q: &Vector<N>, _out: &mut Matrix<L, N>) {}
    fn constraint_curvature(&self, _q: &Vector<N>, _v: &Vector<N>, _out: &mut Vector<L>) {}
    fn input_matrix(&self, _q: &Vector<N>, out: &mut Matrix<N, M>) {
        *out = Matrix::<N, M>::new(1.0, 0.0);
    }
    fn output(&self, q: &Vector<N>, out: &mut Vector<M>) {
        out[0] = q[0] + self.params.kappa * q[1];
    }
    fn output_jacobian(&self, _q: &Vector<N>, out: &mut Matrix<M, N>) {
        *out = Matrix::<M, N>::new(1.0, self.params.kappa);
    }
    fn output_curvature(&self, _q: &Vector<N>, _v: &Vector<N>, out: &mut Vector<M>) {
        out[0] = 0.0;
    }
    fn energy(&self, q: &Vector<N>, v: &Vector<N>) -> f64 {
        0.5 * v.dot(&(self.mass * v)) + 0.5 * self.params.k * q[1] * q[1]
    }
}
