//! Boundary conditions of the inverse-model BVP (`docs/feedforward.md` §3).
//!
//! Stable inversion (classical): at the start the internal state lies on the unstable manifold
//! of the initial equilibrium, at the end on the stable manifold of the final one. Linearized,
//! `z(t_a) − z_a ∈ E_u(A_a)` and `z(t_b) − z_b ∈ E_s(A_b)`, with E_u, E_s the unstable and
//! stable invariant subspaces of the internal dynamics' Jacobian at the equilibria. The spectral
//! projectors come from the matrix sign function (Newton's iteration X ← (cX + (cX)⁻¹)/2 with
//! determinant scaling), which needs no eigenvectors and works for any dimension:
//! P_u = (I + sign A)/2, P_s = (I − sign A)/2; `x ∈ E_u ⇔ P_s x = 0`, so the conditions are the
//! rows of an orthonormal basis of the row space of P_s (at the start) and of P_u (at the end).

use funnelrt_shared::model::linalg::solve;
use funnelrt_shared::model::{Matrix, Vector};

/// The matrix sign function of `a`, or `None` when `a` has an eigenvalue on (or numerically
/// near) the imaginary axis, where the stable/unstable splitting does not exist.
pub fn matrix_sign<const D: usize>(a: &Matrix<D, D>) -> Option<Matrix<D, D>> {
    let mut x = *a;
    for _ in 0..100 {
        let inv = solve(&x, &Matrix::<D, D>::identity())?;
        // Norm scaling c = sqrt(‖X⁻¹‖/‖X‖) speeds up the first iterations.
        let c = (inv.norm() / x.norm()).sqrt();
        let next = (x * c + inv / c) * 0.5;
        let change = (next - x).norm() / next.norm();
        x = next;
        if change < 1e-14 {
            return Some(x);
        }
    }
    // Converges quadratically away from the imaginary axis; no convergence means none.
    ((x * x - Matrix::<D, D>::identity()).norm() < 1e-8).then_some(x)
}

/// The stable/unstable splitting of a linearization.
#[derive(Clone, Debug, PartialEq)]
pub struct Splitting<const D: usize> {
    /// Dimension of the unstable subspace.
    pub unstable: usize,
    /// Projector onto the unstable subspace along the stable one.
    pub unstable_projector: Matrix<D, D>,
    /// Projector onto the stable subspace along the unstable one.
    pub stable_projector: Matrix<D, D>,
}

impl<const D: usize> Splitting<D> {
    /// Splits the spectrum of `a`; `None` if `a` has eigenvalues on the imaginary axis.
    pub fn of(a: &Matrix<D, D>) -> Option<Self> {
        let sign = matrix_sign(a)?;
        let eye = Matrix::<D, D>::identity();
        let unstable_projector = (eye + sign) * 0.5;
        let unstable = unstable_projector.trace().round().max(0.0) as usize;
        Some(Self {
            unstable,
            unstable_projector,
            stable_projector: (eye - sign) * 0.5,
        })
    }
}

/// An orthonormal basis (as rows) of the row space of `p`, of the given rank, by modified
/// Gram–Schmidt with largest-remaining-row pivoting.
pub fn row_basis<const D: usize>(p: &Matrix<D, D>, rank: usize) -> Vec<Vector<D>> {
    let mut rows: Vec<Vector<D>> = (0..D).map(|i| p.row(i).transpose()).collect();
    let mut basis = Vec::with_capacity(rank);
    for _ in 0..rank {
        let (best, _) = rows
            .iter()
            .enumerate()
            .map(|(i, r)| (i, r.norm()))
            .fold((0, -1.0), |b, c| if c.1 > b.1 { c } else { b });
        let v = rows[best] / rows[best].norm();
        for r in rows.iter_mut() {
            *r -= v * v.dot(r);
        }
        basis.push(v);
    }
    basis
}

/// Real eigenvalues of a 2×2 matrix (sorted, largest first), `None` if complex.
pub fn real_eigenvalues_2x2(a: &Matrix<2, 2>) -> Option<[f64; 2]> {
    let tr = a.trace();
    let det = a.determinant();
    let disc = tr * tr / 4.0 - det;
    (disc >= 0.0).then(|| [tr / 2.0 + disc.sqrt(), tr / 2.0 - disc.sqrt()])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sign_projectors_split_a_saddle_along_its_eigenvectors() {
        // Eigenvalues 3 (eigenvector (1, 1)) and −2 (eigenvector (1, −4)).
        let v = Matrix::<2, 2>::new(1.0, 1.0, 1.0, -4.0);
        let d = Matrix::<2, 2>::new(3.0, 0.0, 0.0, -2.0);
        let a = v * d * v.try_inverse().unwrap();
        let s = Splitting::of(&a).unwrap();
        assert_eq!(s.unstable, 1);
        let eu = Vector::<2>::new(1.0, 1.0);
        let es = Vector::<2>::new(1.0, -4.0);
        assert!((s.unstable_projector * eu - eu).norm() < 1e-12);
        assert!((s.unstable_projector * es).norm() < 1e-12);
        let rows = row_basis(&s.stable_projector, 1);
        assert!(rows[0].dot(&eu).abs() < 1e-12, "start condition admits E_u");
        assert!((rows[0].norm() - 1.0).abs() < 1e-12);
        assert!(matrix_sign(&Matrix::<2, 2>::new(0.0, 1.0, -1.0, 0.0)).is_none());
    }
}
