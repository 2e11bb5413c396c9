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
    /// Position p(q) (m).
    pub fn position(&self, q: &Vector<N>) -> DVec2 {
        (0..N).fold(self.base, |p, i| p + self.coef[i] * DVec2::from_angle(q[i]))
    }

    /// Jacobian ∂p/∂q (m/rad), written into a 2×N matrix.
    pub fn jacobian(&self, q: &Vector<N>, out: &mut Matrix<2, N>) {
        for i in 0..N {
            let d = self.coef[i] * DVec2::from_angle(q[i]).perp();
            out[(0, i)] = d.x;
            out[(1, i)] = d.y;
        }
    }

    /// Velocity-quadratic acceleration term (∂(∂p/∂q · v)/∂q) v (m/s²).
    pub fn curvature(&self, q: &Vector<N>, v: &Vector<N>) -> DVec2 {
        (0..N).fold(DVec2::ZERO, |a, i| {
            a - self.coef[i] * v[i] * v[i] * DVec2::from_angle(q[i])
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
