//! Planar kinematics in absolute angles.
//!
//! With every body's orientation a generalized coordinate (an absolute angle from the +x axis),
//! each point of a planar linkage is an affine combination of unit vectors,
//! `p(q) = base + Σᵢ cᵢ e(qᵢ)` with `e(t) = (cos t, sin t)`. Its Jacobian column i is
//! `cᵢ e⊥(qᵢ)` and the velocity-quadratic part of its acceleration is `−Σᵢ cᵢ vᵢ² e(qᵢ)`: all
//! kinematics of the five-bar (bodies' centres of mass, loop closure, tool tip) follows from this
//! one type, exactly and without finite differences.

use glam::DVec2;

use super::dynamics::MomentumRatePartials;
use super::{Matrix, Vector};

/// A point `p(q) = base + Σᵢ coef[i] e(q[i])` of a planar mechanism, lengths in m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleChain<const N: usize> {
    /// Constant offset (m).
    pub base: DVec2,
    /// Lever length multiplying the unit vector of each angle coordinate (m).
    pub coef: [f64; N],
}

impl<const N: usize> AngleChain<N> {
    /// The angles with a lever, with their levers: a chain of a five-bar body uses one to four
    /// of the five angles, and every sin/cos skipped here is most of the cost of the others.
    fn levers(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.coef
            .iter()
            .enumerate()
            .filter(|(_, c)| **c != 0.0)
            .map(|(i, c)| (i, *c))
    }

    /// Position p(q) (m).
    pub fn position(&self, q: &Vector<N>) -> DVec2 {
        self.levers()
            .fold(self.base, |p, (i, c)| p + c * DVec2::from_angle(q[i]))
    }

    /// Jacobian ∂p/∂q (m/rad), written into a 2×N matrix (zero columns for angles without a
    /// lever).
    pub fn jacobian(&self, q: &Vector<N>, out: &mut Matrix<2, N>) {
        out.fill(0.0);
        for (i, c) in self.levers() {
            let d = c * DVec2::from_angle(q[i]).perp();
            out[(0, i)] = d.x;
            out[(1, i)] = d.y;
        }
    }

    /// Velocity-quadratic acceleration term (∂(∂p/∂q · v)/∂q) v (m/s²).
    pub fn curvature(&self, q: &Vector<N>, v: &Vector<N>) -> DVec2 {
        self.levers().fold(DVec2::ZERO, |a, (i, c)| {
            a - c * v[i] * v[i] * DVec2::from_angle(q[i])
        })
    }

    /// [`Self::jacobian`] from the unit vectors `e` of [`unit_vectors`] (no sin/cos).
    pub fn jacobian_from(&self, e: &[DVec2; N], out: &mut Matrix<2, N>) {
        out.fill(0.0);
        for (i, c) in self.levers() {
            let d = c * e[i].perp();
            out[(0, i)] = d.x;
            out[(1, i)] = d.y;
        }
    }

    /// [`Self::curvature`] from the unit vectors `e` of [`unit_vectors`] (no sin/cos).
    pub fn curvature_from(&self, e: &[DVec2; N], v: &Vector<N>) -> DVec2 {
        self.levers()
            .fold(DVec2::ZERO, |a, (i, c)| a - c * v[i] * v[i] * e[i])
    }

    /// The chain translated by `offset`.
    pub fn shifted(&self, offset: DVec2) -> Self {
        Self {
            base: self.base + offset,
            coef: self.coef,
        }
    }

    /// The chain plus a lever `length` along angle coordinate `index`.
    pub fn extended(&self, index: usize, length: f64) -> Self {
        let mut coef = self.coef;
        coef[index] += length;
        Self {
            base: self.base,
            coef,
        }
    }
}

/// The unit vectors e(qᵢ) = (cos qᵢ, sin qᵢ) of every angle coordinate: the one place the
/// dynamics evaluates sin and cos.
pub fn unit_vectors<const N: usize>(q: &Vector<N>) -> [DVec2; N] {
    std::array::from_fn(|i| DVec2::from_angle(q[i]))
}

/// The inertia of rigid bodies whose centres of mass are [`AngleChain`]s, reduced to constants.
///
/// Body b's centre-of-mass Jacobian has columns `c_bi e⊥(qᵢ)`, so its share of the mass matrix
/// `m_b JᵀJ` has entries `m_b c_bi c_bj cos(qᵢ − qⱼ)`. Summed over the bodies,
///
/// ```text
/// M(q)ᵢⱼ = Kᵢⱼ (e(qᵢ)·e(qⱼ)) + δᵢⱼ Iᵢ,            Kᵢⱼ = Σ_b m_b c_bi c_bj
/// f(q, v)ᵢ = Σⱼ Kᵢⱼ vⱼ² (e⊥(qᵢ)·e(qⱼ)) − g cos qᵢ Σ_b m_b c_bi
/// ```
///
/// (Kane: `f = −Σ_b m_b Jᵀ (J'v + g e_y)`, with `J'v = −Σⱼ c_bj vⱼ² e(qⱼ)`), where Iᵢ sums the
/// central inertias of the bodies whose orientation is angle i. K and the gravity levers are
/// fixed when the model is built; an evaluation then needs one sin/cos per angle and no
/// per-body Jacobian products.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngleInertia<const N: usize> {
    /// Kᵢⱼ = Σ_b m_b c_bi c_bj (kg·m²).
    coupling: [[f64; N]; N],
    /// Σ_b m_b c_bi (kg·m), the lever of gravity on angle i.
    gravity_lever: [f64; N],
    /// Central inertia Iᵢ of the bodies oriented by angle i (kg·m²).
    rotational: [f64; N],
}

impl<const N: usize> AngleInertia<N> {
    /// The inertia of bodies given as (centre of mass, mass in kg, index of the angle that is
    /// the body's orientation, central inertia in kg·m²).
    pub fn of_bodies<'a>(
        bodies: impl Iterator<Item = (&'a AngleChain<N>, f64, usize, f64)>,
    ) -> Self {
        let mut out = Self {
            coupling: [[0.0; N]; N],
            gravity_lever: [0.0; N],
            rotational: [0.0; N],
        };
        for (com, mass, angle, inertia) in bodies {
            for i in 0..N {
                out.gravity_lever[i] += mass * com.coef[i];
                for j in 0..N {
                    out.coupling[i][j] += mass * com.coef[i] * com.coef[j];
                }
            }
            out.rotational[angle] += inertia;
        }
        out
    }

    /// M(q) from the unit vectors `e` of [`unit_vectors`].
    pub fn mass_matrix(&self, e: &[DVec2; N], out: &mut Matrix<N, N>) {
        for i in 0..N {
            for j in i..N {
                let m = self.coupling[i][j] * e[i].dot(e[j]);
                out[(i, j)] = m;
                out[(j, i)] = m;
            }
            out[(i, i)] += self.rotational[i];
        }
    }

    /// f(q, v): velocity-quadratic and gravity (g along −y, m/s²) forces, from the unit
    /// vectors `e` of [`unit_vectors`].
    pub fn forces(&self, e: &[DVec2; N], v: &Vector<N>, g: f64, out: &mut Vector<N>) {
        for i in 0..N {
            let perp = e[i].perp();
            let mut f = -g * e[i].x * self.gravity_lever[i];
            for j in 0..N {
                if j != i {
                    f += self.coupling[i][j] * v[j] * v[j] * perp.dot(e[j]);
                }
            }
            out[i] = f;
        }
    }
}

impl<const N: usize> AngleInertia<N> {
    /// Ṁ(q)[v] v from the unit vectors `e` of [`unit_vectors`], exactly: with
    /// d/dt (e(qᵢ)·e(qⱼ)) = (e⊥(qᵢ)·e(qⱼ)) (vᵢ − vⱼ),
    ///
    /// ```text
    /// (Ṁ v)ᵢ = Σⱼ Kᵢⱼ (e⊥(qᵢ)·e(qⱼ)) (vᵢ − vⱼ) vⱼ
    /// ```
    ///
    /// Only the rows with `rows[i]` are computed (the others are set to zero): a caller that
    /// reads a few rows, such as a momentum selector, does not pay for the rest. Each row is
    /// the same sum whether or not the others are computed.
    pub fn mass_rate_times_v(
        &self,
        e: &[DVec2; N],
        v: &Vector<N>,
        rows: &[bool; N],
        out: &mut Vector<N>,
    ) {
        for i in 0..N {
            if !rows[i] {
                out[i] = 0.0;
                continue;
            }
            let perp = e[i].perp();
            let mut r = 0.0;
            for j in 0..N {
                if j != i {
                    r += self.coupling[i][j] * perp.dot(e[j]) * (v[i] - v[j]) * v[j];
                }
            }
            out[i] = r;
        }
    }

    /// The rate of p = Ṁ(q)[v] v + f(q, v) (velocity-quadratic and gravity forces, g along −y
    /// in m/s²) along q' = v, v' = a, exactly, from the unit vectors `e`. With
    /// σᵢⱼ = e⊥(qᵢ)·e(qⱼ) = sin(qⱼ − qᵢ) and γᵢⱼ = e(qᵢ)·e(qⱼ), p is
    /// pᵢ = vᵢ Σⱼ Kᵢⱼ σᵢⱼ vⱼ − g cᵢ cos qᵢ (cᵢ the gravity lever), σ̇ᵢⱼ = γᵢⱼ (vⱼ − vᵢ), so
    ///
    /// ```text
    /// ṗᵢ = aᵢ Σⱼ Kᵢⱼ σᵢⱼ vⱼ + vᵢ Σⱼ Kᵢⱼ (γᵢⱼ (vⱼ − vᵢ) vⱼ + σᵢⱼ aⱼ) + g cᵢ sin qᵢ vᵢ
    /// ```
    ///
    /// written into `out` as its drift (the a-free part) and ∂p/∂v (the coefficients of a),
    /// every entry of it, in the caller's storage (returned by value the partials cost a
    /// `memcpy` of their 30 numbers on the law's step). Pairs with Kᵢⱼ = 0 (angles of no
    /// common body: 6 of the five-bar's 10) are skipped: their terms are zero, so the sums are
    /// the same, at about two thirds of the cost. Only the rows with `rows[i]` are computed
    /// (the others are set to zero), as in [`Self::mass_rate_times_v`].
    pub fn momentum_rate_partials_into(
        &self,
        e: &[DVec2; N],
        v: &Vector<N>,
        g: f64,
        rows: &[bool; N],
        out: &mut MomentumRatePartials<N>,
    ) {
        let jac = &mut out.velocity_jacobian;
        for i in 0..N {
            if !rows[i] {
                out.drift[i] = 0.0;
                for j in 0..N {
                    jac[(i, j)] = 0.0;
                }
                continue;
            }
            let perp = e[i].perp();
            let (mut sigma_v, mut rest) = (0.0, 0.0);
            for j in 0..N {
                let k = self.coupling[i][j];
                if j != i && k != 0.0 {
                    let sigma = perp.dot(e[j]);
                    sigma_v += k * sigma * v[j];
                    rest += k * e[i].dot(e[j]) * (v[j] - v[i]) * v[j];
                    jac[(i, j)] = v[i] * k * sigma;
                } else {
                    jac[(i, j)] = 0.0;
                }
            }
            jac[(i, i)] = sigma_v;
            out.drift[i] = v[i] * rest + g * self.gravity_lever[i] * e[i].y * v[i];
        }
    }
}

/// Writes a planar vector into two consecutive entries of a fixed-size vector.
pub fn put2<const R: usize>(out: &mut Vector<R>, row: usize, p: DVec2) {
    out[row] = p.x;
    out[row + 1] = p.y;
}
