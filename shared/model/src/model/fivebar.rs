//! Benchmark B of `docs/benchmark-systems.md` ("B. Five-bar linkage carrying an elastic
//! tool"): a planar five-bar parallel manipulator whose end point P carries an elastic tool; the
//! output is the tool tip T. A DAE with one kinematic loop.
//!
//! `q = (θ1, θ2, φ1, φ2, ψ)`, absolute angles from +x (rad): cranks, distal links, tool.
//! Cranks (length l1, mass mc) turn about A1 = (−a, 0) and A2 = (a, 0), driven by torques u1, u2;
//! distal links (l2, md) run from the crank tips B_i to P_i; the loop closes with
//! `g(q) = P1 − P2 = 0`. The tool (L, mt) is pivoted at P with a torsional spring k (rest angle
//! δ0) and damper d acting between the tool and distal link 2. All bodies are uniform slender
//! rods. Gravity g acts along −y (zero in the horizontal plane of the benchmark).

use glam::DVec2;

use super::dynamics::{MomentumRatePartials, StateTerms};
use super::planar::{AngleChain, AngleInertia, put2, unit_vectors};
use super::{Dimensions, Matrix, Model, Vector};
use crate::param::{ParamError, check_nonnegative, check_positive};

/// Number of generalized coordinates of the five-bar.
pub const N: usize = 5;
/// Number of holonomic constraints (planar loop closure P1 = P2).
pub const L: usize = 2;
/// Number of inputs (crank torques) and outputs (tip coordinates).
pub const M: usize = 2;

/// Index of each generalized coordinate in `q`.
pub mod idx {
    /// Crank 1 angle θ1.
    pub const THETA1: usize = 0;
    /// Crank 2 angle θ2.
    pub const THETA2: usize = 1;
    /// Distal link 1 angle φ1.
    pub const PHI1: usize = 2;
    /// Distal link 2 angle φ2.
    pub const PHI2: usize = 3;
    /// Tool angle ψ.
    pub const PSI: usize = 4;
}

/// Physical parameters of the five-bar with elastic tool (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct FiveBarParams {
    /// Half the distance between the base joints (m), > 0.
    pub a: f64,
    /// Crank length (m), > 0.
    pub l1: f64,
    /// Distal link length (m), > 0.
    pub l2: f64,
    /// Tool length from P to the tip (m), > 0.
    #[cfg_attr(feature = "serde", serde(rename = "L"))]
    pub tool_length: f64,
    /// Crank mass (kg), > 0.
    pub mc: f64,
    /// Distal link mass (kg), > 0.
    pub md: f64,
    /// Tool mass (kg), > 0.
    pub mt: f64,
    /// Torsional spring stiffness between tool and distal link 2 (N·m/rad), ≥ 0.
    pub k: f64,
    /// Torsional damper coefficient (N·m·s/rad), ≥ 0.
    pub d: f64,
    /// Gravitational acceleration along −y (m/s²), ≥ 0; 0 in the horizontal plane.
    pub g: f64,
}

impl FiveBarParams {
    /// Checks every field against its physical range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("a", self.a)?;
        check_positive("l1", self.l1)?;
        check_positive("l2", self.l2)?;
        check_positive("L", self.tool_length)?;
        check_positive("mc", self.mc)?;
        check_positive("md", self.md)?;
        check_positive("mt", self.mt)?;
        check_nonnegative("k", self.k)?;
        check_nonnegative("d", self.d)?;
        check_nonnegative("g", self.g)
    }
}

/// One rigid body: its centre of mass as a chain, mass, inertia about the centre of mass and the
/// index of the angle coordinate that is its orientation.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Body {
    com: AngleChain<N>,
    mass: f64,
    inertia: f64,
    angle: usize,
}

/// The five-bar model: parameters, the spring rest angle δ0 and the precomputed chains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiveBar {
    /// The parameters the model was built from.
    pub params: FiveBarParams,
    /// Rest angle δ0 of the tool spring, ψ − φ2 at zero spring torque (rad). A property of the
    /// joint: perturbed plants keep the nominal value.
    pub delta0: f64,
    bodies: [Body; 5],
    /// The bodies' inertia in absolute angles, from which M(q) and f(q, v) follow with one
    /// sin/cos per angle.
    inertia: AngleInertia<N>,
    /// Loop closure P1 − P2.
    closure: AngleChain<N>,
    /// Tool tip T.
    tip: AngleChain<N>,
    /// End point P = P2.
    end_point: AngleChain<N>,
}

fn rod(com: AngleChain<N>, mass: f64, length: f64, angle: usize) -> Body {
    Body {
        com,
        mass,
        inertia: mass * length * length / 12.0,
        angle,
    }
}

impl FiveBar {
    /// Builds the model from validated parameters and the spring rest angle δ0 (rad).
    pub fn new(params: FiveBarParams, delta0: f64) -> Result<Self, ParamError> {
        use idx::*;
        params.validate()?;
        if !delta0.is_finite() {
            return Err(ParamError::new("delta0", delta0, "finite (rad)"));
        }
        let p = &params;
        let a1 = AngleChain {
            base: DVec2::new(-p.a, 0.0),
            coef: [0.0; N],
        };
        let a2 = AngleChain {
            base: DVec2::new(p.a, 0.0),
            coef: [0.0; N],
        };
        let b1 = a1.extended(THETA1, p.l1);
        let b2 = a2.extended(THETA2, p.l1);
        let p1 = b1.extended(PHI1, p.l2);
        let p2 = b2.extended(PHI2, p.l2);
        let bodies = [
            rod(a1.extended(THETA1, 0.5 * p.l1), p.mc, p.l1, THETA1),
            rod(a2.extended(THETA2, 0.5 * p.l1), p.mc, p.l1, THETA2),
            rod(b1.extended(PHI1, 0.5 * p.l2), p.md, p.l2, PHI1),
            rod(b2.extended(PHI2, 0.5 * p.l2), p.md, p.l2, PHI2),
            rod(
                p2.extended(PSI, 0.5 * p.tool_length),
                p.mt,
                p.tool_length,
                PSI,
            ),
        ];
        let mut closure_coef = [0.0; N];
        for (c, (x, y)) in closure_coef
            .iter_mut()
            .zip(p1.coef.iter().zip(p2.coef.iter()))
        {
            *c = x - y;
        }
        let closure = AngleChain {
            base: p1.base - p2.base,
            coef: closure_coef,
        };
        let tip = p2.extended(PSI, p.tool_length);
        let inertia =
            AngleInertia::of_bodies(bodies.iter().map(|b| (&b.com, b.mass, b.angle, b.inertia)));
        Ok(Self {
            params,
            delta0,
            bodies,
            inertia,
            closure,
            tip,
            end_point: p2,
        })
    }

    /// Crank tip B_i (i = 0, 1) for a crank angle θ (m).
    fn crank_tip(&self, i: usize, theta: f64) -> DVec2 {
        let sign = if i == 0 { -1.0 } else { 1.0 };
        DVec2::new(sign * self.params.a, 0.0) + self.params.l1 * DVec2::from_angle(theta)
    }

    /// Inverse kinematics of the linkage: the angles `(θ1, θ2, φ1, φ2)` that put the end point at
    /// `p` in the assembly mode of `docs/benchmark-systems.md` (both elbows outward: B1 left of
    /// the line A1→P, B2 right of A2→P), or `None` when P is out of reach of a leg.
    pub fn linkage_ik(&self, p: DVec2) -> Option<[f64; 4]> {
        let (l1, l2) = (self.params.l1, self.params.l2);
        let mut angles = [0.0; 4];
        for i in 0..2 {
            let base = DVec2::new(
                if i == 0 {
                    -self.params.a
                } else {
                    self.params.a
                },
                0.0,
            );
            let to_p = p - base;
            let dist = to_p.length();
            if dist > l1 + l2 || dist < (l1 - l2).abs() || dist == 0.0 {
                return None;
            }
            // Angle at the base between A→P and A→B (law of cosines), elbow outward.
            let cos_beta = (l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist);
            let beta = cos_beta.clamp(-1.0, 1.0).acos();
            let dir = to_p.y.atan2(to_p.x);
            let theta = if i == 0 { dir + beta } else { dir - beta };
            let b = self.crank_tip(i, theta);
            angles[i] = theta;
            angles[2 + i] = (p.y - b.y).atan2(p.x - b.x);
        }
        Some(angles)
    }

    /// Assembled configuration with the end point at `p` and tool angle ψ (rad).
    pub fn assemble(&self, p: DVec2, psi: f64) -> Option<Vector<N>> {
        let [t1, t2, f1, f2] = self.linkage_ik(p)?;
        Some(Vector::<N>::from([t1, t2, f1, f2, psi]))
    }

    /// Assembled configuration at rest with the tool at its spring rest angle (ψ = φ2 + δ0) and
    /// the tip at `tip` (m), found by Newton's method on the end point from `p_guess`.
    /// `None` if the iteration does not converge to 1e-14 m or leaves the workspace.
    pub fn assemble_at_tip(&self, tip: DVec2, p_guess: DVec2) -> Option<Vector<N>> {
        let residual = |p: DVec2| -> Option<DVec2> {
            let q = self.assemble(p, 0.0)?;
            let psi = q[idx::PHI2] + self.delta0;
            Some(p + self.params.tool_length * DVec2::from_angle(psi) - tip)
        };
        let mut p = p_guess;
        for _ in 0..50 {
            let r = residual(p)?;
            if r.length() < 1e-14 {
                let q = self.assemble(p, 0.0)?;
                return self.assemble(p, q[idx::PHI2] + self.delta0);
            }
            let h = 1e-7;
            let jx =
                (residual(p + DVec2::new(h, 0.0))? - residual(p - DVec2::new(h, 0.0))?) / (2.0 * h);
            let jy =
                (residual(p + DVec2::new(0.0, h))? - residual(p - DVec2::new(0.0, h))?) / (2.0 * h);
            let det = jx.x * jy.y - jy.x * jx.y;
            if det.abs() < 1e-14 {
                return None;
            }
            let dx = (r.x * jy.y - jy.x * r.y) / det;
            let dy = (jx.x * r.y - r.x * jx.y) / det;
            p -= DVec2::new(dx, dy);
        }
        None
    }

    /// End point P = P2 (m).
    pub fn end_point(&self, q: &Vector<N>) -> DVec2 {
        self.end_point.position(q)
    }

    /// Tool tip T (m).
    pub fn tip(&self, q: &Vector<N>) -> DVec2 {
        self.tip.position(q)
    }

    /// Adds the spring-damper torque τ = −k(ψ − φ2 − δ0) − d(ψ' − φ2') (N·m): +τ on the tool,
    /// −τ on distal link 2.
    fn add_spring_torque(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        let deflection = q[idx::PSI] - q[idx::PHI2] - self.delta0;
        let rate = v[idx::PSI] - v[idx::PHI2];
        let tau = -self.params.k * deflection - self.params.d * rate;
        out[idx::PSI] += tau;
        out[idx::PHI2] -= tau;
    }

    /// The rate of p = Ṁ[v] v + f along (v, a) from the unit vectors `e` of the angles: the
    /// inertia's part from the closed-form M(q) and f(q, v) plus the rate of the spring-damper
    /// torque, τ' = −k(ψ' − φ2') − d(ψ'' − φ2''), with the signs of [`Self::add_spring_torque`].
    /// Only the rows with `rows[i]` are computed; the others are zero. Written into `p` (every
    /// entry), the storage of the caller's terms.
    fn momentum_rate_partials_into(
        &self,
        e: &[DVec2; N],
        v: &Vector<N>,
        rows: &[bool; N],
        p: &mut MomentumRatePartials<N>,
    ) {
        use idx::{PHI2, PSI};
        self.inertia
            .momentum_rate_partials_into(e, v, self.params.g, rows, p);
        let stiffness = -self.params.k * (v[PSI] - v[PHI2]);
        let d = self.params.d;
        if rows[PSI] {
            p.drift[PSI] += stiffness;
            p.velocity_jacobian[(PSI, PSI)] -= d;
            p.velocity_jacobian[(PSI, PHI2)] += d;
        }
        if rows[PHI2] {
            p.drift[PHI2] -= stiffness;
            p.velocity_jacobian[(PHI2, PSI)] += d;
            p.velocity_jacobian[(PHI2, PHI2)] -= d;
        }
    }
}

impl Dimensions for FiveBar {
    const N: usize = N;
    const L: usize = L;
    const M: usize = M;
    const P: usize = 0;
    const NAME: &'static str = "fivebar";
}

impl Model<N, L, M> for FiveBar {
    fn mass_matrix(&self, q: &Vector<N>, out: &mut Matrix<N, N>) {
        self.inertia.mass_matrix(&unit_vectors(q), out);
    }

    fn forces(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        self.inertia.forces(&unit_vectors(q), v, self.params.g, out);
        self.add_spring_torque(q, v, out);
    }

    /// One sin/cos per angle for all four terms.
    fn dynamics_terms(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        mass: &mut Matrix<N, N>,
        forces: &mut Vector<N>,
        g_jac: &mut Matrix<L, N>,
        g_curv: &mut Vector<L>,
    ) {
        let e = unit_vectors(q);
        self.inertia.mass_matrix(&e, mass);
        self.inertia.forces(&e, v, self.params.g, forces);
        self.add_spring_torque(q, v, forces);
        self.closure.jacobian_from(&e, g_jac);
        put2(g_curv, 0, self.closure.curvature_from(&e, v));
    }

    /// Exact, from the closed-form M(q) (one sin/cos per angle).
    fn mass_rate_times_v(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        self.inertia
            .mass_rate_times_v(&unit_vectors(q), v, &[true; N], out);
    }

    /// Exact: the closed-form rate of the state's momentum partials, applied to `a`.
    fn free_momentum_rate_derivative(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        a: &Vector<N>,
        out: &mut Vector<N>,
    ) {
        let mut partials = MomentumRatePartials::zeros();
        self.momentum_rate_partials_into(&unit_vectors(q), v, &[true; N], &mut partials);
        *out = partials.rate(a);
    }

    /// One sin/cos per angle for every term; Ṁ[v] v and the momentum-rate partials only in
    /// the rows `out.momentum_rows` selects (zero in the others).
    fn state_terms(&self, q: &Vector<N>, v: &Vector<N>, out: &mut StateTerms<N, L, M>) {
        let e = unit_vectors(q);
        self.inertia.mass_matrix(&e, &mut out.mass);
        self.inertia.forces(&e, v, self.params.g, &mut out.forces);
        self.add_spring_torque(q, v, &mut out.forces);
        self.closure.jacobian_from(&e, &mut out.constraint_jacobian);
        put2(
            &mut out.constraint_curvature,
            0,
            self.closure.curvature_from(&e, v),
        );
        self.input_matrix(q, &mut out.input);
        self.tip.jacobian_from(&e, &mut out.output_jacobian);
        put2(&mut out.output_curvature, 0, self.tip.curvature_from(&e, v));
        let rows = out.momentum_rows;
        self.inertia
            .mass_rate_times_v(&e, v, &rows, &mut out.mass_rate_times_v);
        // In place: returned by value, the partials cost a `memcpy` of their 30 numbers.
        let partials = out
            .momentum_rate_partials
            .get_or_insert_with(MomentumRatePartials::zeros);
        self.momentum_rate_partials_into(&e, v, &rows, partials);
    }

    fn constraints(&self, q: &Vector<N>, out: &mut Vector<L>) {
        put2(out, 0, self.closure.position(q));
    }

    fn constraint_jacobian(&self, q: &Vector<N>, out: &mut Matrix<L, N>) {
        self.closure.jacobian(q, out);
    }

    fn constraint_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<L>) {
        put2(out, 0, self.closure.curvature(q, v));
    }

    fn input_matrix(&self, _q: &Vector<N>, out: &mut Matrix<N, M>) {
        out.fill(0.0);
        out[(idx::THETA1, 0)] = 1.0;
        out[(idx::THETA2, 1)] = 1.0;
    }

    fn output(&self, q: &Vector<N>, out: &mut Vector<M>) {
        put2(out, 0, self.tip.position(q));
    }

    fn output_jacobian(&self, q: &Vector<N>, out: &mut Matrix<M, N>) {
        self.tip.jacobian(q, out);
    }

    fn output_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<M>) {
        put2(out, 0, self.tip.curvature(q, v));
    }

    fn energy(&self, q: &Vector<N>, v: &Vector<N>) -> f64 {
        let mut kinetic = 0.0;
        let mut potential = 0.0;
        let mut jac = Matrix::<2, N>::zeros();
        for body in &self.bodies {
            body.com.jacobian(q, &mut jac);
            let vel = jac * v;
            let omega = v[body.angle];
            kinetic += 0.5 * body.mass * vel.norm_squared() + 0.5 * body.inertia * omega * omega;
            potential += body.mass * self.params.g * body.com.position(q).y;
        }
        let deflection = q[idx::PSI] - q[idx::PHI2] - self.delta0;
        kinetic + potential + 0.5 * self.params.k * deflection * deflection
    }
}
