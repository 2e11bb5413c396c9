//! Planar kinematics in absolute angles.
//!
//! With every body's orientation a generalized coordinate (an absolute angle from the +x axis),
//! each point of a planar linkage is an affine combination of unit vectors,
//! `p(q) = base + Σᵢ cᵢ e(qᵢ)` with `e(t) = (cos t, sin t)`. Its Jacobian column i is
//! `cᵢ e⊥(qᵢ)` and the velocity-quadratic part of its acceleration is `−Σᵢ cᵢ vᵢ² e(qᵢ)`: all
//! kinematics of the five-bar (bodies' centres of mass, loop closure, tool tip) follows from this
//! one type, exactly and without finite differences.

use glam::DVec2;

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

/// Writes a planar vector into two consecutive entries of a fixed-size vector.
pub fn put2<const R: usize>(out: &mut Vector<R>, row: usize, p: DVec2) {
    out[row] = p.x;
    out[row + 1] = p.y;
}
