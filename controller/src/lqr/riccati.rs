//! The discrete Riccati recursion of a time-varying linear system, solved backward offline.
//!
//! For `z_{k+1} = A_k z_k + B_k w_k` and the cost `Σ_k (z_kᵀ Q_k z_k + w_kᵀ R w_k) + z_Kᵀ P_K z_K`
//! the optimal input is `w_k = −K_k z_k` with (Anderson & Moore, *Optimal Control: Linear
//! Quadratic Methods*, §2.4)
//!
//! ```text
//! K_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k
//! P_k = Q_k + A_kᵀ P_{k+1} (A_k − B_k K_k)
//! ```
//!
//! and the optimal cost from z_0 is `z_0ᵀ P_0 z_0`. The terminal weight P_K is the stationary
//! solution of the last system (the algebraic Riccati equation, found by iterating the same
//! recursion until it stops changing), so the gains at the end of the horizon are those of the
//! infinite-horizon regulator that holds the final rest state. Offline, dynamic sizes.

use nalgebra::DMatrix;

/// One stage of the recursion: the system and state weight at grid point k.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// A_k (r×r).
    pub a: DMatrix<f64>,
    /// B_k (r×m).
    pub b: DMatrix<f64>,
    /// Q_k (r×r), symmetric positive semidefinite.
    pub q: DMatrix<f64>,
}

/// Why the recursion failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RiccatiError {
    /// R + BᵀPB lost positive definiteness at stage k (R not positive definite or P blew up).
    #[error("stage {stage}: R + B^T P B is not positive definite")]
    NotPositiveDefinite {
        /// The stage index.
        stage: usize,
    },
    /// The stationary iteration did not settle (the last system is not stabilizable).
    #[error(
        "the algebraic Riccati iteration did not converge in {iterations} steps (relative change {change:e})"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Last relative change of P.
        change: f64,
    },
}

/// One backward step: (K, P) from P_{k+1}.
fn backward_step(
    stage: &Stage,
    r: &DMatrix<f64>,
    p_next: &DMatrix<f64>,
    index: usize,
) -> Result<(DMatrix<f64>, DMatrix<f64>), RiccatiError> {
    let bt_p = stage.b.transpose() * p_next;
    let s = r + &bt_p * &stage.b;
    let chol = s
        .cholesky()
        .ok_or(RiccatiError::NotPositiveDefinite { stage: index })?;
    let k = chol.solve(&(&bt_p * &stage.a));
    let closed = &stage.a - &stage.b * &k;
    let p = &stage.q + stage.a.transpose() * p_next * closed;
    // Symmetrize: the recursion is symmetric in exact arithmetic only.
    let p = (&p + p.transpose()) * 0.5;
    Ok((k, p))
}

/// The stationary P of a constant system: the backward recursion iterated until the relative
/// change of P falls below `tol` (at most `max_iterations` steps).
pub fn stationary(
    stage: &Stage,
    r: &DMatrix<f64>,
    tol: f64,
    max_iterations: usize,
) -> Result<DMatrix<f64>, RiccatiError> {
    let mut p = stage.q.clone();
    let mut change = f64::INFINITY;
    for _ in 0..max_iterations {
        let (_, next) = backward_step(stage, r, &p, usize::MAX)?;
        change = (&next - &p).norm() / next.norm().max(f64::MIN_POSITIVE);
        p = next;
        if change <= tol {
            return Ok(p);
        }
    }
    Err(RiccatiError::NotConverged {
        iterations: max_iterations,
        change,
    })
}

/// The gains K_0 … K_{K−1} of the stages and P_0, backward from the terminal weight `p_final`.
pub fn backward(
    stages: &[Stage],
    r: &DMatrix<f64>,
    p_final: DMatrix<f64>,
) -> Result<(Vec<DMatrix<f64>>, DMatrix<f64>), RiccatiError> {
    let mut gains = vec![DMatrix::zeros(0, 0); stages.len()];
    let mut p = p_final;
    for (k, stage) in stages.iter().enumerate().rev() {
        let (gain, next) = backward_step(stage, r, &p, k)?;
        gains[k] = gain;
        p = next;
    }
    Ok((gains, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scalar algebraic Riccati equation p = q + a²p − a²b²p²/(r + b²p) in closed form:
    /// b²p² + (r − a²r − qb²) p − qr = 0, the positive root.
    fn scalar_dare(a: f64, b: f64, q: f64, r: f64) -> f64 {
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa)
    }

    #[test]
    fn the_stationary_solution_of_an_unstable_scalar_system_is_the_closed_form_root() {
        let (a, b, q, r) = (1.05, 0.3, 2.0, 0.5);
        let stage = Stage {
            a: DMatrix::from_element(1, 1, a),
            b: DMatrix::from_element(1, 1, b),
            q: DMatrix::from_element(1, 1, q),
        };
        let p = stationary(&stage, &DMatrix::from_element(1, 1, r), 1e-15, 10_000).unwrap();
        let exact = scalar_dare(a, b, q, r);
        assert!(
            (p[(0, 0)] - exact).abs() < 1e-12 * exact,
            "{} vs {exact}",
            p[(0, 0)]
        );
    }

    /// The algebraic Riccati equation Aᵀ P A − P − Aᵀ P B (R + BᵀPB)⁻¹ Bᵀ P A + Q = 0 holds for
    /// the stationary solution of a sampled double integrator, and the closed loop is stable.
    #[test]
    fn the_stationary_solution_of_a_double_integrator_solves_the_algebraic_equation() {
        let h = 0.01;
        let stage = Stage {
            a: DMatrix::from_row_slice(2, 2, &[1.0, h, 0.0, 1.0]),
            b: DMatrix::from_row_slice(2, 1, &[0.5 * h * h, h]),
            q: DMatrix::from_row_slice(2, 2, &[10.0, 0.0, 0.0, 1.0]),
        };
        let r = DMatrix::from_element(1, 1, 0.1);
        let p = stationary(&stage, &r, 1e-14, 200_000).unwrap();
        let (a, b) = (&stage.a, &stage.b);
        let s = &r + b.transpose() * &p * b;
        let residual = a.transpose() * &p * a
            - &p
            - a.transpose() * &p * b * s.try_inverse().unwrap() * b.transpose() * &p * a
            + &stage.q;
        assert!(
            residual.norm() < 1e-9 * p.norm(),
            "residual {}",
            residual.norm()
        );
        let k = (&r + b.transpose() * &p * b).try_inverse().unwrap() * b.transpose() * &p * a;
        let closed = a - b * k;
        let radius = closed
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0, "closed-loop spectral radius {radius}");
    }

    /// On a time-varying system, the cost of the recursion's gains from z_0, summed along the
    /// simulated closed loop, is z_0ᵀ P_0 z_0, and perturbing any gain raises it.
    #[test]
    fn the_gains_minimize_the_simulated_finite_horizon_cost() {
        let stages: Vec<Stage> = (0..40)
            .map(|k| {
                let t = k as f64 * 0.05;
                Stage {
                    a: DMatrix::from_row_slice(2, 2, &[1.0 + 0.1 * t.sin(), 0.05, -0.2, 0.98]),
                    b: DMatrix::from_row_slice(2, 1, &[0.01, 0.05 + 0.02 * t.cos()]),
                    q: DMatrix::from_row_slice(2, 2, &[1.0 + t, 0.1, 0.1, 0.5]),
                }
            })
            .collect();
        let r = DMatrix::from_element(1, 1, 0.3);
        let p_final = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 1.0]);
        let (gains, p0) = backward(&stages, &r, p_final.clone()).unwrap();
        let z0 = DMatrix::from_row_slice(2, 1, &[0.7, -0.4]);
        let cost = |gains: &[DMatrix<f64>]| -> f64 {
            let mut z = z0.clone();
            let mut sum = 0.0;
            for (stage, k) in stages.iter().zip(gains) {
                let w = -k * &z;
                sum += (z.transpose() * &stage.q * &z)[(0, 0)] + (w.transpose() * &r * &w)[(0, 0)];
                z = &stage.a * &z + &stage.b * w;
            }
            sum + (z.transpose() * &p_final * &z)[(0, 0)]
        };
        let optimal = cost(&gains);
        let predicted = (z0.transpose() * &p0 * &z0)[(0, 0)];
        assert!(
            (optimal - predicted).abs() < 1e-12 * predicted,
            "{optimal} vs {predicted}"
        );
        for k in [0, 7, 39] {
            for delta in [-1e-3, 1e-3] {
                let mut perturbed = gains.clone();
                perturbed[k][(0, 1)] += delta;
                assert!(cost(&perturbed) > optimal, "gain {k} perturbed by {delta}");
            }
        }
    }
}
