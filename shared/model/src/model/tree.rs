//! The model of a planar [`Mechanism`] read from a file (issue 26, `docs/mechanisms.md`): the
//! [`Model`] of a tree of rigid bodies moved by hinge and slide joints and closed by point
//! connections, with the file's coordinates (one per joint, from the drawn pose).
//!
//! Every evaluation makes one walk over the bodies at the state ([`Walk`]: each body frame's
//! origin, rotation, rate and bias acceleration, each joint's axis point or direction, one
//! sin/cos per body) and reads every point it needs from it, so that M(q), f(q, v), G(q), the
//! curvatures and the output are exact (no finite difference) and the terms of one state share
//! one walk ([`Model::state_terms`], [`Model::dynamics_terms`]). A hinge k through the world
//! point a_k moves a point p with the Jacobian column s_k (p − a_k)⊥, a slide with its direction.
//! The mass matrix is Σ m Jcᵀ Jc + I Jθᵀ Jθ (the rotational part constant, since each body's
//! angle is linear in q), and the forces f = Σ m Jcᵀ (g − a_c) − K (q − q_ref) − D v
//! (docs/mechanisms.md, "The model"). `Ṁ[v] v` is exact, and so are the momentum-rate partials
//! (drift and ∂p/∂v of ṗ, p = Ṁ[v] v + f), in closed form from the same walk.

use glam::DVec2;

use super::dynamics::{MomentumRatePartials, StateTerms};
use super::tree_walk::{MAX_BODIES, PointKin, Walk, perp};
use super::{Dimensions, Matrix, Model, Vector};
use crate::mechanism::{JointKind, Mechanism};

/// A mechanism whose dimensions do not fit the model's `N`, `L`, `M` (or with more bodies than
/// the model's walk holds).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the mechanism has {what} = {found}, the model is built for {}{expected}", if *at_most { "at most " } else { "" })]
pub struct TreeDimensionError {
    /// Which count differs (coordinates, constraints, motors, bodies).
    pub what: &'static str,
    /// The mechanism's count.
    pub found: usize,
    /// The model's.
    pub expected: usize,
    /// Whether `expected` is an upper bound (the bodies) rather than the exact count.
    pub at_most: bool,
}

/// The model of a planar mechanism with `N` joints, `L` / 2 loop connections and `M` motors
/// (the output site has `M` = 2 coordinates when the mechanism has two motors; the output is
/// the site's (x, y), so `M` must be 2).
#[derive(Clone, Debug, PartialEq)]
pub struct TreeModel<const N: usize, const L: usize, const M: usize> {
    mechanism: Mechanism,
    /// For each body, the joints from the world down to it (ascending: the file lists the
    /// joints depth first).
    paths: Vec<Vec<usize>>,
    /// B: each motor's gear in its joint's row (constant).
    input: Matrix<N, M>,
    /// Σ I_b Jθ_b Jθ_bᵀ, the rotational part of M (constant: each angle is linear in q).
    rotational_mass: Matrix<N, N>,
    /// Each joint's kind, by coordinate (a copy next to the walk's other inputs).
    kinds: [JointKind; N],
}

/// Which of the per-body sums an evaluation wants: each `Some` is written (every entry).
struct BodySums<'a, const N: usize> {
    mass: Option<&'a mut Matrix<N, N>>,
    forces: Option<&'a mut Vector<N>>,
    mass_rate: Option<&'a mut Vector<N>>,
    /// The momentum-rate partials in the selected rows (the others zero).
    partials: Option<(&'a mut MomentumRatePartials<N>, &'a [bool; N])>,
}

impl<const N: usize, const L: usize, const M: usize> TreeModel<N, L, M> {
    /// The model of `mechanism`, which must have `N` joints, `L` / 2 connections and `M`
    /// motors (and `M` = 2: the output is the site's position), and at most
    /// [`MAX_BODIES`] bodies.
    pub fn new(mechanism: &Mechanism) -> Result<Self, TreeDimensionError> {
        let check = |what, found, expected| {
            if found == expected {
                Ok(())
            } else {
                Err(TreeDimensionError {
                    what,
                    found,
                    expected,
                    at_most: false,
                })
            }
        };
        check("coordinates (joints)", mechanism.coordinates(), N)?;
        check("constraints (2 per connect)", mechanism.constraints(), L)?;
        check("inputs (motors)", mechanism.motors.len(), M)?;
        check("outputs (the site's x and y)", 2, M)?;
        if mechanism.bodies.len() > MAX_BODIES {
            return Err(TreeDimensionError {
                what: "bodies",
                found: mechanism.bodies.len(),
                expected: MAX_BODIES,
                at_most: true,
            });
        }
        let mut paths: Vec<Vec<usize>> = Vec::with_capacity(mechanism.bodies.len());
        let mut rotational_mass = Matrix::<N, N>::zeros();
        for body in &mechanism.bodies {
            let mut path = body.parent.map_or_else(Vec::new, |p| paths[p].clone());
            path.extend(&body.joints);
            let mut angle = Vector::<N>::zeros();
            for &j in &path {
                if let JointKind::Hinge { sign, .. } = mechanism.joints[j].kind {
                    angle[j] = sign;
                }
            }
            rotational_mass += angle * angle.transpose() * body.inertia;
            paths.push(path);
        }
        let mut input = Matrix::<N, M>::zeros();
        for (k, motor) in mechanism.motors.iter().enumerate() {
            input[(motor.joint, k)] = motor.gear;
        }
        Ok(Self {
            mechanism: mechanism.clone(),
            paths,
            input,
            rotational_mass,
            kinds: std::array::from_fn(|j| mechanism.joints[j].kind),
        })
    }

    /// The mechanism the model was built from.
    pub fn mechanism(&self) -> &Mechanism {
        &self.mechanism
    }

    /// The walk at (q, v) into `walk`.
    fn walk<const VEL: bool>(&self, walk: &mut Walk<N>, q: &Vector<N>, v: &Vector<N>) {
        walk.fill::<VEL>(&self.mechanism, &self.kinds, q, v);
    }

    /// The point `local` of `body` from `walk` (with `RATE`, its J̇ too).
    fn point<const VEL: bool, const RATE: bool>(
        &self,
        walk: &Walk<N>,
        body: usize,
        local: DVec2,
    ) -> PointKin<N> {
        walk.point::<VEL, RATE>(&self.kinds, body, &self.paths[body], local)
    }

    /// The sums over the bodies' centres of mass that `sums` asks for, from one walk at
    /// (q, v) (with velocities unless only the mass matrix is asked for):
    /// M = Σ m Jᵀ J + Σ I Jθ Jθᵀ; f = Σ m Jᵀ (g − β) − K (q − q_ref) − D v (β = J̇ v the
    /// centre's bias acceleration); Ṁ[v] v = Σ m (J̇ᵀ ṗ + Jᵀ β); the momentum-rate partials
    /// ([`Self::add_momentum_partials`]). `RATE` (the points' J̇) must be set when Ṁ[v] v or
    /// the partials are asked for.
    fn body_sums<const VEL: bool, const RATE: bool>(
        &self,
        walk: &Walk<N>,
        (q, v): (&Vector<N>, &Vector<N>),
        sums: BodySums<'_, N>,
    ) {
        let BodySums {
            mut mass,
            mut forces,
            mut mass_rate,
            mut partials,
        } = sums;
        debug_assert!(RATE || (mass_rate.is_none() && partials.is_none()));
        if let Some(out) = mass.as_deref_mut() {
            *out = self.rotational_mass;
        }
        if let Some(out) = forces.as_deref_mut() {
            *out = Vector::<N>::zeros();
        }
        if let Some(out) = mass_rate.as_deref_mut() {
            *out = Vector::<N>::zeros();
        }
        if let Some((out, _)) = partials.as_mut() {
            **out = MomentumRatePartials::zeros();
        }
        let mech = &self.mechanism;
        for (b, body) in mech.bodies.iter().enumerate() {
            let path = self.paths[b].as_slice();
            let c = self.point::<VEL, RATE>(walk, b, body.com);
            let m = body.mass;
            if let Some(out) = mass.as_deref_mut() {
                for (i, &r) in path.iter().enumerate() {
                    for &s in &path[i..] {
                        let e = m * c.jacobian[r].dot(c.jacobian[s]);
                        out[(r, s)] += e;
                        if s != r {
                            out[(s, r)] += e;
                        }
                    }
                }
            }
            if let Some(out) = forces.as_deref_mut() {
                let push = (mech.gravity - c.bias) * m;
                for &k in path {
                    out[k] += c.jacobian[k].dot(push);
                }
            }
            if let Some(out) = mass_rate.as_deref_mut() {
                for &k in path {
                    out[k] += m * (c.jacobian_rate[k].dot(c.velocity) + c.jacobian[k].dot(c.bias));
                }
            }
            if let Some((out, rows)) = partials.as_mut() {
                for &k in path {
                    if rows[k] {
                        self.add_momentum_partials(walk, &c, m, path, k, out);
                    }
                }
            }
        }
        for (j, joint) in mech.joints.iter().enumerate() {
            if let Some(out) = forces.as_deref_mut() {
                out[j] -= joint.stiffness * (q[j] - joint.springref) + joint.damping * v[j];
            }
            if let Some((out, rows)) = partials.as_mut()
                && rows[j]
            {
                out.drift[j] -= joint.stiffness * v[j];
                out.velocity_jacobian[(j, j)] -= joint.damping;
            }
        }
    }

    /// Row `k` of the momentum-rate partials from one body (centre `c`, mass `m`, joints
    /// `path`). For p = Ṁ[v] v + f = Σ m (J̇ᵀ ṗ + Jᵀ g) − K (q − q_ref) − D v, along q' = v,
    /// v' = a: ṗ = Σ m (J̈ᵀ ṗ + J̇ᵀ (β + J a + g)) − K v − D a (the springs' part is added by the
    /// caller), written as drift + (∂p/∂v) a. A hinge's column of J̈ is s_k (p̈ − ä_k)⊥ with
    /// p̈ = β + J a and ä_k = β_k + J_k a: drift s_k (β − β_k)⊥·ṗ and the row −s_k ṗ⊥ᵀ (J − J_k),
    /// where (J − J_k) keeps J's columns from k on and has s_m (p − a_k)⊥ for a hinge m before k
    /// (ṗ⊥·(s_m (p − a_k)⊥) = s_m ṗ·(p − a_k)) and 0 for a slide. A slide's column of J̈ is
    /// α_k u_k⊥ − ω_k² u_k, α_k = Jθ_k a the angular acceleration of its frame: drift
    /// −ω_k² u_k·ṗ and the row (u_k⊥·ṗ) Jθ_kᵀ.
    fn add_momentum_partials(
        &self,
        walk: &Walk<N>,
        c: &PointKin<N>,
        m: f64,
        path: &[usize],
        k: usize,
        out: &mut MomentumRatePartials<N>,
    ) {
        let joints = &self.mechanism.joints;
        let jk = &walk.joints[k];
        let rate_k = c.jacobian_rate[k];
        let own = rate_k.dot(c.bias + self.mechanism.gravity);
        match joints[k].kind {
            JointKind::Hinge { sign, .. } => {
                out.drift[k] += m * (sign * perp(c.bias - jk.bias).dot(c.velocity) + own);
                let turn = perp(c.velocity);
                let lever = c.velocity.dot(c.position - jk.point);
                for &n in path {
                    let w = if n >= k {
                        turn.dot(c.jacobian[n])
                    } else if let JointKind::Hinge { sign: s_n, .. } = joints[n].kind {
                        s_n * lever
                    } else {
                        0.0
                    };
                    out.velocity_jacobian[(k, n)] += m * (rate_k.dot(c.jacobian[n]) - sign * w);
                }
            }
            JointKind::Slide { .. } => {
                let u = jk.direction;
                out.drift[k] += m * (-jk.frame_rate * jk.frame_rate * u.dot(c.velocity) + own);
                let across = perp(u).dot(c.velocity);
                for &n in path {
                    let mut e = rate_k.dot(c.jacobian[n]);
                    if n < k
                        && let JointKind::Hinge { sign: s_n, .. } = joints[n].kind
                    {
                        e += across * s_n;
                    }
                    out.velocity_jacobian[(k, n)] += m * e;
                }
            }
        }
    }

    /// The two anchors of connection `i` from `walk`.
    fn anchors<const VEL: bool>(&self, walk: &Walk<N>, i: usize) -> (PointKin<N>, PointKin<N>) {
        let c = &self.mechanism.connects[i];
        (
            self.point::<VEL, false>(walk, c.body1, c.anchor1),
            self.point::<VEL, false>(walk, c.body2, c.anchor2),
        )
    }

    /// The output site from `walk`.
    fn site<const VEL: bool>(&self, walk: &Walk<N>) -> PointKin<N> {
        let site = &self.mechanism.site;
        self.point::<VEL, false>(walk, site.body, site.pos)
    }

    /// G and, with `VEL`, the constraint curvature from `walk`.
    fn constraint_terms<const VEL: bool>(
        &self,
        walk: &Walk<N>,
        g_jac: &mut Matrix<L, N>,
        g_curv: Option<&mut Vector<L>>,
    ) {
        let mut g_curv = g_curv;
        for i in 0..self.mechanism.connects.len() {
            let (a, b) = self.anchors::<VEL>(walk, i);
            write_jacobian(&a.jacobian, &b.jacobian, 2 * i, g_jac);
            if let Some(out) = g_curv.as_deref_mut() {
                let d = a.bias - b.bias;
                out[2 * i] = d.x;
                out[2 * i + 1] = d.y;
            }
        }
    }
}

/// Rows `row` and `row + 1` of `out`: the columns `a` minus `b` (x, then y).
fn write_jacobian<const N: usize, const R: usize>(
    a: &[DVec2; N],
    b: &[DVec2; N],
    row: usize,
    out: &mut Matrix<R, N>,
) {
    for k in 0..N {
        let d = a[k] - b[k];
        out[(row, k)] = d.x;
        out[(row + 1, k)] = d.y;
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
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        let sums = BodySums {
            mass: Some(out),
            forces: None,
            mass_rate: None,
            partials: None,
        };
        self.body_sums::<false, false>(&walk, (q, q), sums);
    }

    fn forces(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let sums = BodySums {
            mass: None,
            forces: Some(out),
            mass_rate: None,
            partials: None,
        };
        self.body_sums::<true, false>(&walk, (q, v), sums);
    }

    fn constraints(&self, q: &Vector<N>, out: &mut Vector<L>) {
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        for (i, c) in self.mechanism.connects.iter().enumerate() {
            let d = walk.position(c.body1, c.anchor1) - walk.position(c.body2, c.anchor2);
            out[2 * i] = d.x;
            out[2 * i + 1] = d.y;
        }
    }

    fn constraint_jacobian(&self, q: &Vector<N>, out: &mut Matrix<L, N>) {
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        self.constraint_terms::<false>(&walk, out, None);
    }

    fn constraint_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<L>) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let mut g_jac = Matrix::<L, N>::zeros();
        self.constraint_terms::<true>(&walk, &mut g_jac, Some(out));
    }

    fn input_matrix(&self, _q: &Vector<N>, out: &mut Matrix<N, M>) {
        *out = self.input;
    }

    fn output(&self, q: &Vector<N>, out: &mut Vector<M>) {
        let site = &self.mechanism.site;
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        let p = walk.position(site.body, site.pos);
        out[0] = p.x;
        out[1] = p.y;
    }

    fn output_jacobian(&self, q: &Vector<N>, out: &mut Matrix<M, N>) {
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        let s = self.site::<false>(&walk);
        write_jacobian(&s.jacobian, &[DVec2::ZERO; N], 0, out);
    }

    fn output_curvature(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<M>) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let a = self.site::<true>(&walk).bias;
        out[0] = a.x;
        out[1] = a.y;
    }

    /// One walk for the four terms.
    fn dynamics_terms(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        mass: &mut Matrix<N, N>,
        forces: &mut Vector<N>,
        g_jac: &mut Matrix<L, N>,
        g_curv: &mut Vector<L>,
    ) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let sums = BodySums {
            mass: Some(mass),
            forces: Some(forces),
            mass_rate: None,
            partials: None,
        };
        self.body_sums::<true, false>(&walk, (q, v), sums);
        self.constraint_terms::<true>(&walk, g_jac, Some(g_curv));
    }

    /// Exact: Ṁ[v] v = Σ m (J̇ᵀ J v + Jᵀ J̇ v) over the centres of mass (the angle Jacobians
    /// are constant, so the rotational part has no rate).
    fn mass_rate_times_v(&self, q: &Vector<N>, v: &Vector<N>, out: &mut Vector<N>) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let sums = BodySums {
            mass: None,
            forces: None,
            mass_rate: Some(out),
            partials: None,
        };
        self.body_sums::<true, true>(&walk, (q, v), sums);
    }

    /// Exact: the closed-form momentum-rate partials of the state applied to `a`.
    fn free_momentum_rate_derivative(
        &self,
        q: &Vector<N>,
        v: &Vector<N>,
        a: &Vector<N>,
        out: &mut Vector<N>,
    ) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let mut partials = MomentumRatePartials::zeros();
        let sums = BodySums {
            mass: None,
            forces: None,
            mass_rate: None,
            partials: Some((&mut partials, &[true; N])),
        };
        self.body_sums::<true, true>(&walk, (q, v), sums);
        *out = partials.rate(a);
    }

    /// One walk for every term; Ṁ[v] v in every row, the momentum-rate partials only in the
    /// rows `out.momentum_rows` selects (zero in the others).
    fn state_terms(&self, q: &Vector<N>, v: &Vector<N>, out: &mut StateTerms<N, L, M>) {
        let mut walk = Walk::zeroed();
        self.walk::<true>(&mut walk, q, v);
        let rows = out.momentum_rows;
        let partials = out
            .momentum_rate_partials
            .get_or_insert_with(MomentumRatePartials::zeros);
        let sums = BodySums {
            mass: Some(&mut out.mass),
            forces: Some(&mut out.forces),
            mass_rate: Some(&mut out.mass_rate_times_v),
            partials: Some((partials, &rows)),
        };
        self.body_sums::<true, true>(&walk, (q, v), sums);
        self.constraint_terms::<true>(
            &walk,
            &mut out.constraint_jacobian,
            Some(&mut out.constraint_curvature),
        );
        out.input = self.input;
        let s = self.site::<true>(&walk);
        write_jacobian(&s.jacobian, &[DVec2::ZERO; N], 0, &mut out.output_jacobian);
        out.output_curvature[0] = s.bias.x;
        out.output_curvature[1] = s.bias.y;
    }

    fn energy(&self, q: &Vector<N>, v: &Vector<N>) -> f64 {
        let mut mass = Matrix::<N, N>::zeros();
        self.mass_matrix(q, &mut mass);
        let mut energy = 0.5 * v.dot(&(mass * v));
        for (j, joint) in self.mechanism.joints.iter().enumerate() {
            energy += 0.5 * joint.stiffness * (q[j] - joint.springref).powi(2);
        }
        let mut walk = Walk::zeroed();
        self.walk::<false>(&mut walk, q, q);
        for (b, body) in self.mechanism.bodies.iter().enumerate() {
            energy -= body.mass * self.mechanism.gravity.dot(walk.position(b, body.com));
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanism::{Body, Connect, Frame, Joint, Motor, Site};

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
                sites: None,
            }],
            site: Site {
                name: "s".to_string(),
                body: 2,
                pos: DVec2::new(0.15, 0.02),
            },
            anchor_sites: Vec::new(),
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
        let mut walk = Walk::zeroed();
        model.walk::<true>(&mut walk, &q, &v);
        for (b, body) in model.mechanism().bodies.iter().enumerate() {
            let c = model.point::<true, true>(&walk, b, body.com);
            let jv: DVec2 = (0..3).map(|k| c.jacobian_rate[k] * v[k]).sum();
            let j_v: DVec2 = (0..3).map(|k| c.jacobian[k] * v[k]).sum();
            assert!((jv - c.bias).length() < 1e-12, "J̇ v of body {b}");
            assert!((j_v - c.velocity).length() < 1e-12, "J v of body {b}");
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

    /// The one-walk evaluations (`state_terms`, `dynamics_terms`) give the single methods'
    /// numbers, and the partials of the selected rows are those of the full partials.
    #[test]
    fn one_walk_for_every_term_equals_the_single_evaluations() {
        let model = slider();
        let q = Vector::<3>::new(0.2, -0.7, 1.1);
        let v = Vector::<3>::new(0.9, -1.3, 2.1);
        let a = Vector::<3>::new(-4.0, 7.5, 3.0);
        let mut terms = StateTerms::zeros();
        terms.momentum_rows = [false, false, true];
        model.state_terms(&q, &v, &mut terms);
        let mut single = StateTerms::<3, 2, 2>::zeros();
        model.mass_matrix(&q, &mut single.mass);
        model.forces(&q, &v, &mut single.forces);
        model.constraint_jacobian(&q, &mut single.constraint_jacobian);
        model.constraint_curvature(&q, &v, &mut single.constraint_curvature);
        model.input_matrix(&q, &mut single.input);
        model.output_jacobian(&q, &mut single.output_jacobian);
        model.output_curvature(&q, &v, &mut single.output_curvature);
        model.mass_rate_times_v(&q, &v, &mut single.mass_rate_times_v);
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-14 * (1.0 + y.abs());
        let same = |x: &[f64], y: &[f64]| x.iter().zip(y).all(|(x, y)| close(*x, *y));
        assert!(same(terms.mass.as_slice(), single.mass.as_slice()));
        assert!(same(terms.forces.as_slice(), single.forces.as_slice()));
        assert!(same(
            terms.constraint_jacobian.as_slice(),
            single.constraint_jacobian.as_slice()
        ));
        assert!(same(
            terms.constraint_curvature.as_slice(),
            single.constraint_curvature.as_slice()
        ));
        assert_eq!(terms.input, single.input);
        assert!(same(
            terms.output_jacobian.as_slice(),
            single.output_jacobian.as_slice()
        ));
        assert!(same(
            terms.output_curvature.as_slice(),
            single.output_curvature.as_slice()
        ));
        assert!(same(
            terms.mass_rate_times_v.as_slice(),
            single.mass_rate_times_v.as_slice()
        ));
        let mut full = Vector::<3>::zeros();
        model.free_momentum_rate_derivative(&q, &v, &a, &mut full);
        let selected = terms.momentum_rate_partials.unwrap().rate(&a);
        assert!(close(selected[2], full[2]), "{selected} against {full}");
        assert_eq!((selected[0], selected[1]), (0.0, 0.0));
        let (mut mass, mut f, mut g_jac, mut g_curv) = (
            Matrix::<3, 3>::zeros(),
            Vector::<3>::zeros(),
            Matrix::<2, 3>::zeros(),
            Vector::<2>::zeros(),
        );
        model.dynamics_terms(&q, &v, &mut mass, &mut f, &mut g_jac, &mut g_curv);
        assert_eq!(
            (mass, f, g_jac, g_curv),
            (
                terms.mass,
                terms.forces,
                terms.constraint_jacobian,
                terms.constraint_curvature
            )
        );
    }

    #[test]
    fn a_mechanism_with_more_bodies_than_the_walk_holds_is_refused() {
        let mut mechanism = slider().mechanism().clone();
        let extra = mechanism.bodies[2].clone();
        while mechanism.bodies.len() <= MAX_BODIES {
            let mut body = extra.clone();
            body.joints.clear();
            mechanism.bodies.push(body);
        }
        let e = TreeModel::<3, 2, 2>::new(&mechanism).unwrap_err();
        assert_eq!(
            e.to_string(),
            "the mechanism has bodies = 9, the model is built for at most 8"
        );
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
