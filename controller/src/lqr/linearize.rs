//! The plant's DAE linearized along the table's reference, sampled at the control period and
//! reduced to coordinates consistent with the loop closure.
//!
//! With x = (q, v) the index-1 dynamics are x' = F(x, u) = (v, a(q, v, u)) (`AffineDynamics`,
//! λ eliminated). At each control sample t_k of the table's reference (q_ref, v_ref, u_ff):
//!
//! ```text
//! A_c = ∂F/∂x, B_c = ∂F/∂u                     (central differences)
//! [Φ_k Γ_k] = top rows of exp([A_c B_c; 0 0] T)  (zero-order hold over one period)
//! ```
//!
//! Errors that satisfy the linearized constraints g = 0, G v = 0 lie in the kernel of
//! `C = [G 0; ∂(Gv)/∂q G]`, of dimension r = 2(N − L); its orthonormal basis Z_k (2N×r, the
//! eigenvectors of CᵀC to the r smallest eigenvalues) gives the minimal coordinates
//! z = Z_kᵀ δx. The reduced system is
//!
//! ```text
//! z_{k+1} = (Z_{k+1}ᵀ Φ_k Z_k) z_k + (Z_{k+1}ᵀ Γ_k) w_k
//! ```
//!
//! The basis may turn or flip from one sample to the next; the gains in full coordinates,
//! K_k Z_kᵀ, do not depend on that choice.

use funnelrt_shared::model::dynamics::{DynamicsError, constrained_acceleration};
use funnelrt_shared::model::{Matrix, Model, Vector};
use nalgebra::DMatrix;

/// Relative step of the central differences (of the coordinate's magnitude, at least 1).
const DIFFERENCE_STEP: f64 = 1e-6;

/// One point of the reference: state and the input held from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferencePoint<const N: usize, const M: usize> {
    /// Time (s).
    pub t: f64,
    /// q_ref.
    pub q: Vector<N>,
    /// v_ref.
    pub v: Vector<N>,
    /// The held input u_ff.
    pub u: Vector<M>,
}

/// The sampled linearization at one reference point, in full coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledLinearization {
    /// Φ (2N×2N): state transition over one period.
    pub phi: DMatrix<f64>,
    /// Γ (2N×M): input to state over one period.
    pub gamma: DMatrix<f64>,
    /// Z (2N×r): orthonormal basis of the constraint-consistent errors.
    pub basis: DMatrix<f64>,
    /// h'(q_ref) (M×N): the output Jacobian, for the output weight.
    pub output_jacobian: DMatrix<f64>,
}

fn step_size(x: f64) -> f64 {
    DIFFERENCE_STEP * x.abs().max(1.0)
}

/// x' = F(x, u) at (q, v, u).
fn rate<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
    v: &Vector<N>,
    u: &Vector<M>,
) -> Result<DMatrix<f64>, DynamicsError> {
    let a = constrained_acceleration(model, q, v, u, &Vector::<N>::zeros())?;
    Ok(DMatrix::from_iterator(
        2 * N,
        1,
        v.iter().chain(a.iter()).copied(),
    ))
}

/// The sampled, reduced-ready linearization at `point` for hold period `period` (s).
pub fn linearize<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    point: &ReferencePoint<N, M>,
    period: f64,
) -> Result<SampledLinearization, DynamicsError> {
    let (q, v, u) = (point.q, point.v, point.u);
    let n2 = 2 * N;
    let mut aug = DMatrix::<f64>::zeros(n2 + M, n2 + M);
    for j in 0..n2 {
        let x = if j < N { q[j] } else { v[j - N] };
        let h = step_size(x);
        let (mut qp, mut vp, mut qm, mut vm) = (q, v, q, v);
        if j < N {
            qp[j] += h;
            qm[j] -= h;
        } else {
            vp[j - N] += h;
            vm[j - N] -= h;
        }
        let col = (rate(model, &qp, &vp, &u)? - rate(model, &qm, &vm, &u)?) / (2.0 * h);
        aug.view_mut((0, j), (n2, 1)).copy_from(&col);
    }
    for j in 0..M {
        let h = step_size(u[j]);
        let (mut up, mut um) = (u, u);
        up[j] += h;
        um[j] -= h;
        let col = (rate(model, &q, &v, &up)? - rate(model, &q, &v, &um)?) / (2.0 * h);
        aug.view_mut((0, n2 + j), (n2, 1)).copy_from(&col);
    }
    let flow = (aug * period).exp();
    let mut h_jac = Matrix::<M, N>::zeros();
    model.output_jacobian(&q, &mut h_jac);
    Ok(SampledLinearization {
        phi: flow.view((0, 0), (n2, n2)).into_owned(),
        gamma: flow.view((0, n2), (n2, M)).into_owned(),
        basis: constraint_tangent_basis(model, &q, &v),
        output_jacobian: DMatrix::from_iterator(M, N, h_jac.iter().copied()),
    })
}

/// Orthonormal basis (2N×2(N−L)) of the errors (δq, δv) that keep g = 0 and G v = 0 to first
/// order at (q, v).
pub fn constraint_tangent_basis<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
    v: &Vector<N>,
) -> DMatrix<f64> {
    let n2 = 2 * N;
    if L == 0 {
        return DMatrix::identity(n2, n2);
    }
    let mut g_jac = Matrix::<L, N>::zeros();
    model.constraint_jacobian(q, &mut g_jac);
    let mut c = DMatrix::<f64>::zeros(2 * L, n2);
    for i in 0..L {
        for j in 0..N {
            c[(i, j)] = g_jac[(i, j)];
            c[(L + i, N + j)] = g_jac[(i, j)];
        }
    }
    // ∂(G(q) v)/∂q by central differences.
    for j in 0..N {
        let h = step_size(q[j]);
        let (mut qp, mut qm) = (*q, *q);
        qp[j] += h;
        qm[j] -= h;
        let (mut gp, mut gm) = (Matrix::<L, N>::zeros(), Matrix::<L, N>::zeros());
        model.constraint_jacobian(&qp, &mut gp);
        model.constraint_jacobian(&qm, &mut gm);
        let d = (gp * v - gm * v) / (2.0 * h);
        for i in 0..L {
            c[(L + i, j)] = d[i];
        }
    }
    let eigen = (c.transpose() * &c).symmetric_eigen();
    let mut order: Vec<usize> = (0..n2).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let r = n2 - 2 * L;
    DMatrix::from_fn(n2, r, |i, j| eigen.eigenvectors[(i, order[j])])
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::model::fivebar::{FiveBar, FiveBarParams};
    use glam::DVec2;

    fn fivebar() -> (FiveBar, Vector<5>) {
        let p = FiveBarParams {
            a: 0.1,
            l1: 0.2,
            l2: 0.25,
            tool_length: 0.15,
            mc: 0.8,
            md: 0.6,
            mt: 0.4,
            k: 0.1,
            d: 0.005,
            g: 0.0,
        };
        let model = FiveBar::new(p, 0.3).unwrap();
        let q = model.assemble(DVec2::new(0.01, 0.33), 1.9).unwrap();
        (model, q)
    }

    /// Moving the five-bar along a basis direction for a short time keeps the loop closed to
    /// second order: the basis spans the constraint-consistent errors.
    #[test]
    fn the_tangent_basis_keeps_the_loop_closed_to_first_order() {
        let (model, q) = fivebar();
        let mut g_jac = Matrix::<2, 5>::zeros();
        model.constraint_jacobian(&q, &mut g_jac);
        // A consistent velocity: the null space of G.
        let basis_q = constraint_tangent_basis(&model, &q, &Vector::<5>::zeros());
        assert_eq!(basis_q.shape(), (10, 6));
        let v = Vector::<5>::from_iterator((0..5).map(|i| basis_q[(i, 0)]));
        let z = constraint_tangent_basis(&model, &q, &v);
        assert!((z.transpose() * &z - DMatrix::identity(6, 6)).norm() < 1e-12);
        for j in 0..6 {
            let eps = 1e-6;
            let dq = Vector::<5>::from_iterator((0..5).map(|i| eps * z[(i, j)]));
            let dv = Vector::<5>::from_iterator((0..5).map(|i| eps * z[(5 + i, j)]));
            let mut g = Vector::<2>::zeros();
            model.constraints(&(q + dq), &mut g);
            let mut g0 = Vector::<2>::zeros();
            model.constraints(&q, &mut g0);
            let mut gj = Matrix::<2, 5>::zeros();
            model.constraint_jacobian(&(q + dq), &mut gj);
            let gv0 = g_jac * v;
            assert!(
                (g - g0).norm() < 1e-10,
                "direction {j}: g moved {}",
                (g - g0).norm()
            );
            let gv = gj * (v + dv) - gv0;
            assert!(gv.norm() < 1e-10, "direction {j}: G v moved {}", gv.norm());
        }
    }
}
