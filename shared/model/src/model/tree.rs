//! The model of a planar [`Mechanism`] read from a file (issue 26, `docs/mechanisms.md`): the
//! [`Model`] of a tree of rigid bodies moved by hinge and slide joints and closed by point
//! connections, with the file's coordinates (one per joint, from the drawn pose).
//!
//! Every term is evaluated by one walk from the world to the body that carries a point,
//! carrying the frame's origin, angle, velocity, velocity-quadratic ("bias") acceleration and
//! Jacobians, so that M(q), f(q, v), G(q), the curvatures and the output are exact (no finite
//! difference). With ω the frame's angular rate and r a vector fixed in it, a point moves with
//! ṗ = ȯ + ω r⊥ and has the bias acceleration ä − ω² r; a slide adds 2 ω (R a)⊥ ṡ (Coriolis).
//! The mass matrix is Σ m Jcᵀ Jc + I Jθᵀ Jθ, and since each body's angle is linear in q the
//! forces are f = Σ m Jcᵀ (g − a_c) − K (q − q_ref) − D v (docs/mechanisms.md, "The model").
//! `Ṁ[v] v` is exact too (the walk carries J̇), and so is the momentum-rate derivative: a walk
//! along a given acceleration also carries the frame's angular acceleration α and J̈, with
//! (r⊥)¨ = −α r − ω² r⊥ for r fixed in the frame.

use glam::DVec2;

use super::{Dimensions, Matrix, Model, Vector};
use crate::mechanism::{Body, JointKind, Mechanism};

/// A mechanism whose dimensions do not fit the model's `N`, `L`, `M`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the mechanism has {what} = {found}, the model is built for {expected}")]
pub struct TreeDimensionError {
    /// Which count differs (coordinates, constraints, motors).
    pub what: &'static str,
    /// The mechanism's count.
    pub found: usize,
    /// The model's.
    pub expected: usize,
}

/// The model of a planar mechanism with `N` joints, `L` / 2 loop connections and `M` motors
/// (the output site has `M` = 2 coordinates when the mechanism has two motors; the output is
/// the site's (x, y), so `M` must be 2).
#[derive(Clone, Debug, PartialEq)]
pub struct TreeModel<const N: usize, const L: usize, const M: usize> {
    mechanism: Mechanism,
    /// For each body, the bodies from the world down to it (itself last).
    paths: Vec<Vec<usize>>,
}

/// A point's kinematics at (q, v): world position, velocity, bias acceleration (the
/// acceleration at v' = 0) and its Jacobian, with the carrying frame's angle, rate and angle
/// Jacobian.
#[derive(Clone, Copy, Debug)]
struct Kin<const N: usize> {
    origin: DVec2,
    velocity: DVec2,
    bias: DVec2,
    jacobian: Matrix<2, N>,
    /// The Jacobian's rate along v, J̇ (J̇ v is the bias acceleration).
    jacobian_rate: Matrix<2, N>,
    /// The Jacobian's second rate J̈ along q' = v, v' = a (only in a walk with accelerations,
    /// zero otherwise).
    jacobian_accel: Matrix<2, N>,
    angle: f64,
    rate: f64,
    /// The frame's angular acceleration Jθ a (only in a walk with accelerations).
    accel: f64,
    angle_jacobian: Vector<N>,
}

fn perp(r: DVec2) -> DVec2 {
    DVec2::new(-r.y, r.x)
}

impl<const N: usize> Kin<N> {
    /// The world frame: at rest, no Jacobian.
    fn world() -> Self {
        Self {
            origin: DVec2::ZERO,
            velocity: DVec2::ZERO,
            bias: DVec2::ZERO,
            jacobian: Matrix::<2, N>::zeros(),
            jacobian_rate: Matrix::<2, N>::zeros(),
            jacobian_accel: Matrix::<2, N>::zeros(),
            angle: 0.0,
            rate: 0.0,
            accel: 0.0,
            angle_jacobian: Vector::<N>::zeros(),
        }
    }

    /// The point `r` (world components) away from this frame's origin, fixed in the frame;
    /// with `SECOND`, J̈ too.
    fn moved_by<const SECOND: bool>(&self, r: DVec2) -> Self {
        let mut out = *self;
        out.origin += r;
        out.velocity += self.rate * perp(r);
        out.bias -= self.rate * self.rate * r;
        // r turns with the frame: ṙ = ω r⊥, so (r⊥)˙ = −ω r (the angle Jacobian is constant).
        let rp = perp(r);
        let rp_rate = -self.rate * r;
        for k in 0..N {
            out.jacobian[(0, k)] += rp.x * self.angle_jacobian[k];
            out.jacobian[(1, k)] += rp.y * self.angle_jacobian[k];
            out.jacobian_rate[(0, k)] += rp_rate.x * self.angle_jacobian[k];
            out.jacobian_rate[(1, k)] += rp_rate.y * self.angle_jacobian[k];
        }
        if SECOND {
            let rp_accel = -self.accel * r - self.rate * self.rate * rp;
            out.add_jacobian_accel(rp_accel, &self.angle_jacobian);
        }
        out
    }

    /// J̈ += `w` times the row `angle_jacobian` (each component).
    fn add_jacobian_accel(&mut self, w: DVec2, angle_jacobian: &Vector<N>) {
        for k in 0..N {
            self.jacobian_accel[(0, k)] += w.x * angle_jacobian[k];
            self.jacobian_accel[(1, k)] += w.y * angle_jacobian[k];
        }
    }

    /// The point with coordinates `local` in this frame. The frame's own origin (a hinge at
    /// its body's origin, the common case) is the frame itself: no rotation to evaluate, which
    /// saves two of the three sin/cos of a walk's hinge step.
    fn point<const SECOND: bool>(&self, local: DVec2) -> Self {
        if local == DVec2::ZERO {
            return *self;
        }
        self.moved_by::<SECOND>(DVec2::from_angle(self.angle).rotate(local))
    }
}

impl<const N: usize, const L: usize, const M: usize> TreeModel<N, L, M> {
    /// The model of `mechanism`, which must have `N` joints, `L` / 2 connections and `M`
    /// motors (and `M` = 2: the output is the site's position).
    pub fn new(mechanism: &Mechanism) -> Result<Self, TreeDimensionError> {
        let check = |what, found, expected| {
            if found == expected {
                Ok(())
            } else {
                Err(TreeDimensionError {
                    what,
                    found,
                    expected,
                })
            }
        };
        check("coordinates (joints)", mechanism.coordinates(), N)?;
        check("constraints (2 per connect)", mechanism.constraints(), L)?;
        check("inputs (motors)", mechanism.motors.len(), M)?;
        check("outputs (the site's x and y)", 2, M)?;
        let mut paths: Vec<Vec<usize>> = Vec::with_capacity(mechanism.bodies.len());
        for (i, body) in mechanism.bodies.iter().enumerate() {
            let mut path = body.parent.map_or_else(Vec::new, |p| paths[p].clone());
            path.push(i);
            paths.push(path);
        }
        Ok(Self {
            mechanism: mechanism.clone(),
            paths,
        })
    }

    /// The mechanism the model was built from.
    pub fn mechanism(&self) -> &Mechanism {
        &self.mechanism
    }

    /// The frame of `body` at (q, v): one walk from the world through its ancestors; with
    /// `SECOND`, along the accelerations `accel` too (J̈ and the angular accelerations).
    fn frame<const SECOND: bool>(
        &self,
        body: usize,
        q: &Vector<N>,
        v: &Vector<N>,
        accel: &Vector<N>,
    ) -> Kin<N> {
        let mut kin = Kin::<N>::world();
        for &b in &self.paths[body] {
            let Body {
                placement, joints, ..
            } = &self.mechanism.bodies[b];
            kin = kin.point::<SECOND>(placement.origin);
            kin.angle += placement.angle;
            for &j in joints {
                kin = match self.mechanism.joints[j].kind {
                    JointKind::Hinge { pivot, sign } => {
                        let mut at = kin.point::<SECOND>(pivot);
                        at.angle += sign * q[j];
                        at.rate += sign * v[j];
                        if SECOND {
                            at.accel += sign * accel[j];
                        }
                        at.angle_jacobian[j] += sign;
                        at.point::<SECOND>(-pivot)
                    }
                    JointKind::Slide { axis } => {
                        let a = DVec2::from_angle(kin.angle).rotate(axis);
                        let mut out = kin.moved_by::<SECOND>(a * q[j]);
                        out.velocity += a * v[j];
                        out.bias += 2.0 * kin.rate * perp(a) * v[j];
                        out.jacobian[(0, j)] += a.x;
                        out.jacobian[(1, j)] += a.y;
                        // The offset a q_j also grows along the slide (moved_by took it as
                        // fixed in the frame), and the slide's column turns with the frame.
                        let grow = perp(a) * v[j];
                        let turn = kin.rate * perp(a);
                        for k in 0..N {
                            out.jacobian_rate[(0, k)] += grow.x * kin.angle_jacobian[k];
                            out.jacobian_rate[(1, k)] += grow.y * kin.angle_jacobian[k];
                        }
                        out.jacobian_rate[(0, j)] += turn.x;
                        out.jacobian_rate[(1, j)] += turn.y;
                        if SECOND {
                            // (a⊥ q_j)¨ beyond moved_by's −α r − ω² r⊥: −2 ω a q̇_j + a⊥ q̈_j;
                            // the slide's own column a has a¨ = α a⊥ − ω² a.
                            let (w, a_perp) = (kin.rate, perp(a));
                            out.add_jacobian_accel(
                                -2.0 * w * a * v[j] + a_perp * accel[j],
                                &kin.angle_jacobian,
                            );
                            let column = kin.accel * a_perp - w * w * a;
                            out.jacobian_accel[(0, j)] += column.x;
                            out.jacobian_accel[(1, j)] += column.y;
                        }
                        out
                    }
                };
            }
        }
        kin
    }

    /// The point `local` of `body` at (q, v).
    fn point(&self, body: usize, local: DVec2, q: &Vector<N>, v: &Vector<N>) -> Kin<N> {
        self.frame::<false>(body, q, v, v).point::<false>(local)
    }

    /// The point `local` of `body` at (q, v) with J̈ along the accelerations `accel`.
    fn point_along(
        &self,
        body: usize,
        local: DVec2,
        (q, v): (&Vector<N>, &Vector<N>),
        accel: &Vector<N>,
    ) -> Kin<N> {
        self.frame::<true>(body, q, v, accel).point::<true>(local)
    }
}

/// A file model's dimensions are its const parameters; its name is the same for every file
/// (a feedforward table's identity tells files apart by the hash of every number).
impl<const N: usize, const L: usize, const M: usize> Dimensions for TreeModel<N, L, M> {
    const N: usize = N;
    const L: usize = L;
    const M: usize = M;
    const P: usize = 0;
    const NAME: &'static str = "mechanism";
}

impl<const N: usize, const L: usize, const M: usize> Model<N, L, M> for TreeModel<N, L, M> {
    fn mass_matrix(&self, q: &Vector<N>, out: &mut Matrix<N, N>) {
        let zero = Vector::<N>::zeros();
        *out = Matrix::<N, N>::zeros();
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            let c = self.point(b, body.com, q, &zero);
            *out += c.jacobian.transpose() * c.jacobian * body.mass
                + c.angle_jacobian * c.angle_jacobian.transpose() * body.inertia;
        }
    }

    fn forces(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        *out = Vector::<N>::zeros();
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            let c = self.point(b, body.com, q, v);
            let push = (self.mechanism.gravity - c.bias) * body.mass;
            *out += c.jacobian.transpose() * nalgebra::Vector2::new(push.x, push.y);
        }
        for (j, joint) in self.mechanism.joints.iter().enumerate() {
            out[j] -= joint.stiffness * (q[j] - joint.springref) + joint.damping * v[j];
        }
    }

    fn constraints(&self, q: &Vector<N>, out: &mut Vector<L>) {
        let v = Vector::<N>::zeros();
        for (i, c) in self.mechanism.connects.iter().enumerate() {
            let d = self.point(c.body1, c.anchor1, q, &v).origin
                - self.point(c.body2, c.anchor2, q, &v).origin;
            out[2 * i] = d.x;
            out[2 * i + 1] = d.y;
        }
    }

    fn constraint_jacobian(&self, q: &Vector<N>, out: &mut Matrix<L, N>) {
        let v = Vector::<N>::zeros();
        for (i, c) in self.mechanism.connects.iter().enumerate() {
            let d = self.point(c.body1, c.anchor1, q, &v).jacobian
                - self.point(c.body2, c.anchor2, q, &v).jacobian;
            out.fixed_rows_mut::<2>(2 * i).copy_from(&d);
        }
    }

    fn constraint_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<L>) {
        for (i, c) in self.mechanism.connects.iter().enumerate() {
            let d = self.point(c.body1, c.anchor1, q, v).bias
                - self.point(c.body2, c.anchor2, q, v).bias;
            out[2 * i] = d.x;
            out[2 * i + 1] = d.y;
        }
    }

    fn input_matrix(&self, _q: &Vector<N>, out: &mut Matrix<N, M>) {
        *out = Matrix::<N, M>::zeros();
        for (k, motor) in self.mechanism.motors.iter().enumerate() {
            out[(motor.joint, k)] = motor.gear;
        }
    }

    fn output(&self, q: &Vector<N>, out: &mut Vector<M>) {
        let site = &self.mechanism.site;
        let p = self
            .point(site.body, site.pos, q, &Vector::<N>::zeros())
            .origin;
        out[0] = p.x;
        out[1] = p.y;
    }

    fn output_jacobian(&self, q: &Vector<N>, out: &mut Matrix<M, N>) {
        let site = &self.mechanism.site;
        let j = self
            .point(site.body, site.pos, q, &Vector::<N>::zeros())
            .jacobian;
        out.fixed_rows_mut::<2>(0).copy_from(&j);
    }

    fn output_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<M>) {
        let site = &self.mechanism.site;
        let a = self.point(site.body, site.pos, q, v).bias;
        out[0] = a.x;
        out[1] = a.y;
    }

    /// Exact: Ṁ[v] v = Σ m (J̇ᵀ J v + Jᵀ J̇ v) over the centres of mass (the angle Jacobians
    /// are constant, so the rotational part has no rate).
    fn mass_rate_times_v(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        *out = Vector::<N>::zeros();
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            let c = self.point(b, body.com, q, v);
            *out += (c.jacobian_rate.transpose() * (c.jacobian * v)
                + c.jacobian.transpose() * (c.jacobian_rate * v))
                * body.mass;
        }
    }

    /// Exact. With the angle Jacobians constant, p = Ṁ[v] v + f = Σ m (J̇ᵀ J v + Jᵀ g)
    /// − K (q − q_ref) − D v (the Jᵀ J̇ v of Ṁ v cancels the bias in f), so along q' = v,
    /// v' = a: ṗ = Σ m (J̈ᵀ J v + J̇ᵀ (J̇ v + J a) + J̇ᵀ g) − K v − D a.
    fn free_momentum_rate_derivative(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        a: &Vector<N>,
        out: &mut Vector<N>,
    ) {
        *out = Vector::<N>::zeros();
        let g = self.mechanism.gravity;
        let g = nalgebra::Vector2::new(g.x, g.y);
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            let c = self.point_along(b, body.com, (q, v), a);
            let velocity = c.jacobian * v;
            let accel = c.jacobian_rate * v + c.jacobian * a;
            *out += (c.jacobian_accel.transpose() * velocity
                + c.jacobian_rate.transpose() * (accel + g))
                * body.mass;
        }
        for (j, joint) in self.mechanism.joints.iter().enumerate() {
            out[j] -= joint.stiffness * v[j] + joint.damping * a[j];
        }
    }

    fn energy(&self, q: &Vector<N>, v: &Vector<N>) -> f64 {
        let mut mass = Matrix::<N, N>::zeros();
        self.mass_matrix(q, &mut mass);
        let mut energy = 0.5 * v.dot(&(mass * v));
        for (j, joint) in self.mechanism.joints.iter().enumerate() {
            energy += 0.5 * joint.stiffness * (q[j] - joint.springref).powi(2);
        }
        let zero = Vector::<N>::zeros();
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            let c = self.point(b, body.com, q, &zero).origin;
            energy -= body.mass * self.mechanism.gravity.dot(c);
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanism::{Connect, Frame, Joint, Motor, Site};

    /// A cart on a slanted slide carrying a pendulum (pivot off the body origin, axis −z) and a
    /// second link, the second link's end tied to a point of the world-fixed rail body: every
    /// kind of joint term, checked against central differences of the positions and of M.
    fn slider() -> TreeModel<3, 2, 2> {
        let joint = |name: &str, kind| Joint {
            name: name.to_string(),
            kind,
            stiffness: 0.3,
            springref: 0.1,
            damping: 0.02,
        };
        let body = |name: &str, parent, origin, angle, joints, mass, com: DVec2| Body {
            name: name.to_string(),
            parent,
            placement: Frame { origin, angle },
            joints,
            mass,
            com,
            inertia: 0.01 * mass,
        };
        let bodies = vec![
            body(
                "cart",
                None,
                DVec2::new(0.1, 0.2),
                0.4,
                vec![0],
                1.5,
                DVec2::new(0.05, 0.01),
            ),
            body(
                "arm",
                Some(0),
                DVec2::new(0.02, 0.0),
                0.3,
                vec![1],
                0.7,
                DVec2::new(0.1, -0.02),
            ),
            body(
                "tip",
                Some(1),
                DVec2::new(0.2, 0.0),
                -0.5,
                vec![2],
                0.3,
                DVec2::new(0.07, 0.0),
            ),
        ];
        let joints = vec![
            joint(
                "rail",
                JointKind::Slide {
                    axis: DVec2::new(0.6, 0.8),
                },
            ),
            joint(
                "shoulder",
                JointKind::Hinge {
                    pivot: DVec2::new(0.03, -0.01),
                    sign: -1.0,
                },
            ),
            joint(
                "elbow",
                JointKind::Hinge {
                    pivot: DVec2::ZERO,
                    sign: 1.0,
                },
            ),
        ];
        let mechanism = Mechanism {
            name: "slider".to_string(),
            bodies,
            joints,
            connects: vec![Connect {
                body1: 2,
                body2: 0,
                anchor1: DVec2::new(0.15, 0.0),
                anchor2: DVec2::new(0.3, 0.1),
            }],
            site: Site {
                name: "s".to_string(),
                body: 2,
                pos: DVec2::new(0.15, 0.02),
            },
            motors: vec![
                Motor {
                    name: "f".to_string(),
                    joint: 0,
                    gear: 2.0,
                },
                Motor {
                    name: "t".to_string(),
                    joint: 1,
                    gear: 1.0,
                },
            ],
            gravity: DVec2::new(0.5, -9.81),
        };
        TreeModel::new(&mechanism).unwrap()
    }

    #[test]
    fn jacobians_curvatures_and_coriolis_forces_match_central_differences() {
        let model = slider();
        let q = Vector::<3>::new(0.2, -0.7, 1.1);
        let v = Vector::<3>::new(0.9, -1.3, 2.1);
        let h = 1e-6;
        let (mut g_jac, mut h_jac) = (Matrix::<2, 3>::zeros(), Matrix::<2, 3>::zeros());
        model.constraint_jacobian(&q, &mut g_jac);
        model.output_jacobian(&q, &mut h_jac);
        let position = |f: &dyn Fn(&Vector<3>, &mut Vector<2>), q: &Vector<3>| {
            let mut out = Vector::<2>::zeros();
            f(q, &mut out);
            out
        };
        let g = |q: &Vector<3>, out: &mut Vector<2>| model.constraints(q, out);
        let y = |q: &Vector<3>, out: &mut Vector<2>| model.output(q, out);
        for k in 0..3 {
            let dq = Vector::<3>::from_fn(|i, _| if i == k { h } else { 0.0 });
            let dg = (position(&g, &(q + dq)) - position(&g, &(q - dq))) / (2.0 * h);
            let dy = (position(&y, &(q + dq)) - position(&y, &(q - dq))) / (2.0 * h);
            assert!((dg - g_jac.column(k)).norm() < 1e-8, "G column {k}");
            assert!((dy - h_jac.column(k)).norm() < 1e-8, "H column {k}");
        }
        // Curvature (∂(G v)/∂q) v: the derivative of G(q) v along v.
        let (mut gp, mut gm, mut hp, mut hm) = (g_jac, g_jac, h_jac, h_jac);
        model.constraint_jacobian(&(q + v * h), &mut gp);
        model.constraint_jacobian(&(q - v * h), &mut gm);
        model.output_jacobian(&(q + v * h), &mut hp);
        model.output_jacobian(&(q - v * h), &mut hm);
        let (mut g_curv, mut h_curv) = (Vector::<2>::zeros(), Vector::<2>::zeros());
        model.constraint_curvature(&q, &v, &mut g_curv);
        model.output_curvature(&q, &v, &mut h_curv);
        assert!(
            ((gp - gm) * v / (2.0 * h) - g_curv).norm() < 1e-7,
            "constraint curvature"
        );
        assert!(
            ((hp - hm) * v / (2.0 * h) - h_curv).norm() < 1e-7,
            "output curvature"
        );
        // f = −(Ṁ v − ½ ∂(vᵀ M v)/∂q) − ∂V/∂q − D v, V the springs' and gravity's potential
        // (from the energy at v = 0), by differences of M and of the energy.
        let mass = |q: &Vector<3>| {
            let mut m = Matrix::<3, 3>::zeros();
            model.mass_matrix(q, &mut m);
            m
        };
        let m_dot = (mass(&(q + v * h)) - mass(&(q - v * h))) / (2.0 * h);
        let zero = Vector::<3>::zeros();
        let mut expected = -(m_dot * v);
        for k in 0..3 {
            let dq = Vector::<3>::from_fn(|i, _| if i == k { h } else { 0.0 });
            let kinetic = |q: &Vector<3>| 0.5 * v.dot(&(mass(q) * v));
            expected[k] += (kinetic(&(q + dq)) - kinetic(&(q - dq))) / (2.0 * h);
            expected[k] -=
                (model.energy(&(q + dq), &zero) - model.energy(&(q - dq), &zero)) / (2.0 * h);
            expected[k] -= 0.02 * v[k];
        }
        let mut f = Vector::<3>::zeros();
        model.forces(&q, &v, &mut f);
        assert!(
            (f - expected).norm() < 1e-6 * expected.norm(),
            "{f} against {expected}"
        );
        // Ṁ[v] v against the central difference of M along v, and J̇ v against the bias.
        let mut m_rate = Vector::<3>::zeros();
        model.mass_rate_times_v(&q, &v, &mut m_rate);
        let expected_rate = m_dot * v;
        assert!(
            (m_rate - expected_rate).norm() < 1e-7 * expected_rate.norm(),
            "{m_rate} against {expected_rate}"
        );
        for (b, body) in model.mechanism().bodies.iter().enumerate() {
            let c = model.point(b, body.com, &q, &v);
            let jv = c.jacobian_rate * v;
            assert!(
                (DVec2::new(jv[0], jv[1]) - c.bias).length() < 1e-12,
                "J̇ v of body {b}"
            );
        }
        let mut b = Matrix::<3, 2>::zeros();
        model.input_matrix(&q, &mut b);
        assert_eq!((b[(0, 0)], b[(1, 1)], b.sum()), (2.0, 1.0, 3.0));
    }

    /// ṗ for p = Ṁ[v] v + f along q' = v, v' = a against a central difference of p in time
    /// (step 1e-5 s: truncation about 1e-10 relative), at states that exercise every joint.
    #[test]
    fn the_momentum_rate_derivative_matches_a_central_difference_in_time() {
        let model = slider();
        let p = |q: &Vector<3>, v: &Vector<3>| {
            let (mut rate, mut f) = (Vector::<3>::zeros(), Vector::<3>::zeros());
            model.mass_rate_times_v(q, v, &mut rate);
            model.forces(q, v, &mut f);
            rate + f
        };
        let h = 1e-5;
        for (q, v, a) in [
            ([0.2, -0.7, 1.1], [0.9, -1.3, 2.1], [-4.0, 7.5, 3.0]),
            ([-0.5, 0.3, -2.0], [-2.2, 0.4, -0.6], [1.5, -9.0, 12.0]),
            ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, -3.0]),
        ] {
            let (q, v, a) = (
                Vector::<3>::from(q),
                Vector::<3>::from(v),
                Vector::<3>::from(a),
            );
            let expected =
                (p(&(q + v * h), &(v + a * h)) - p(&(q - v * h), &(v - a * h))) / (2.0 * h);
            let mut rate = Vector::<3>::zeros();
            model.free_momentum_rate_derivative(&q, &v, &a, &mut rate);
            assert!(
                (rate - expected).norm() < 1e-8 * (1.0 + expected.norm()),
                "ṗ = {rate} against {expected}"
            );
        }
    }

    #[test]
    fn a_mechanism_of_other_dimensions_is_refused_by_name() {
        let e = TreeModel::<4, 2, 2>::new(slider().mechanism()).unwrap_err();
        assert_eq!(
            (e.what, e.found, e.expected),
            ("coordinates (joints)", 3, 4)
        );
    }
}
