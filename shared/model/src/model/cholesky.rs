//! The Cholesky factorization of a small fixed-size symmetric positive definite matrix, written
//! out over plain arrays.
//!
//! nalgebra's `Cholesky` runs its loops over dynamically sized views (`rows_range(j..)`), whose
//! per-column bookkeeping costs more than the arithmetic at N = 5. This type performs the same
//! operations in the same order (column j of L: subtract L_jk times column k for k = 0, 1, …,
//! j − 1, then the square root of the diagonal and one division per entry below it; the solve:
//! forward substitution, then the transposed back substitution with its dot products summed
//! from 0 in increasing row order), so its factor and its solutions are bit for bit those of
//! nalgebra's (`tests` below), at a fraction of the instructions.

use super::Matrix;

/// The lower Cholesky factor L of A = L Lᵀ (N×N, column-major: `l[j][i]` is L_ij for i ≥ j;
/// the entries above the diagonal hold A's and are never read).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedCholesky<const N: usize> {
    l: [[f64; N]; N],
}

impl<const N: usize> FixedCholesky<N> {
    /// Storage for [`Self::factor_from`]: the factor of the identity.
    pub fn identity() -> Self {
        Self {
            l: Matrix::<N, N>::identity().data.0,
        }
    }

    /// Factors the lower triangle of `a`; `None` where a pivot is zero, negative or NaN (`a` not
    /// numerically positive definite), as nalgebra's `Cholesky::new`.
    ///
    /// # Allocation
    /// None.
    pub fn new(a: &Matrix<N, N>) -> Option<Self> {
        let mut factor = Self::identity();
        factor.factor_from(a).then_some(factor)
    }

    /// [`Self::new`] into this storage (no factor returned by value, for a caller that keeps
    /// it): `false` where a pivot is zero, negative or NaN, and then the storage holds no
    /// factor.
    ///
    /// # Allocation
    /// None.
    ///
    /// # Inlining
    /// Never inlined: where LLVM inlined them into `AffineDynamics::from_terms_into` (a
    /// code-generation choice that changed with a merge, not with this code), the factorization
    /// and the solves below cost ≈ 450 instructions more per law step than as calls of their
    /// own (callgrind, `docs/benchmarks.md`, seventh pass).
    #[inline(never)]
    pub fn factor_from(&mut self, a: &Matrix<N, N>) -> bool {
        self.l = a.data.0;
        let l = &mut self.l;
        for j in 0..N {
            for k in 0..j {
                let factor = l[k][j];
                let column_k = l[k];
                for i in j..N {
                    l[j][i] -= factor * column_k[i];
                }
            }
            let diag = l[j][j];
            // nalgebra's test: a non-zero diagonal with a real square root.
            if diag.is_nan() || diag <= 0.0 {
                return false;
            }
            let denom = diag.sqrt();
            l[j][j] = denom;
            for entry in l[j].iter_mut().skip(j + 1) {
                *entry /= denom;
            }
        }
        true
    }

    /// Overwrites each column of `b` with the solution x of A x = b.
    ///
    /// # Allocation
    /// None.
    ///
    /// # Inlining
    /// Never inlined, as [`Self::factor_from`].
    #[inline(never)]
    pub fn solve_in_place<const C: usize>(&self, b: &mut Matrix<N, C>) {
        let l = &self.l;
        for column in b.data.0.iter_mut() {
            // L y = b.
            for i in 0..N {
                let coeff = column[i] / l[i][i];
                column[i] = coeff;
                for j in i + 1..N {
                    column[j] -= coeff * l[i][j];
                }
            }
            // Lᵀ x = y.
            for i in (0..N).rev() {
                let mut dot = 0.0;
                for k in i + 1..N {
                    dot += l[i][k] * column[k];
                }
                column[i] = (column[i] - dot) / l[i][i];
            }
        }
    }

    /// The solution x of A x = b.
    ///
    /// # Allocation
    /// None.
    pub fn solve<const C: usize>(&self, b: &Matrix<N, C>) -> Matrix<N, C> {
        let mut x = *b;
        self.solve_in_place(&mut x);
        x
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Cholesky;

    use super::*;

    /// A deterministic symmetric positive definite N×N matrix: B Bᵀ + N I from a pseudo-random B.
    fn spd<const N: usize>(seed: u64) -> Matrix<N, N> {
        let mut state = seed;
        let b = Matrix::<N, N>::from_fn(|_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        });
        b * b.transpose() + Matrix::<N, N>::identity() * (N as f64) * 0.01
    }

    fn agree_bitwise<const N: usize>(seed: u64) {
        let a = spd::<N>(seed);
        let rhs = Matrix::<N, 3>::from_fn(|i, j| (i as f64 + 1.0) * 0.37 - j as f64 * 1.1);
        let ours = FixedCholesky::new(&a).expect("positive definite");
        let theirs = Cholesky::new(a).expect("positive definite");
        for j in 0..N {
            for i in j..N {
                assert_eq!(ours.l[j][i].to_bits(), theirs.l()[(i, j)].to_bits());
            }
        }
        let (x, y) = (ours.solve(&rhs), theirs.solve(&rhs));
        for (p, q) in x.iter().zip(y.iter()) {
            assert_eq!(p.to_bits(), q.to_bits(), "{x} against {y}");
        }
        assert!((a * x - rhs).norm() < 1e-10 * rhs.norm());
    }

    #[test]
    fn factor_and_solutions_are_bit_for_bit_nalgebras() {
        for seed in 1..50 {
            agree_bitwise::<5>(seed);
            agree_bitwise::<2>(seed);
            agree_bitwise::<3>(seed);
        }
    }

    #[test]
    fn matrices_that_are_not_positive_definite_are_refused() {
        let indefinite = Matrix::<2, 2>::new(1.0, 2.0, 2.0, 1.0);
        assert!(FixedCholesky::new(&indefinite).is_none());
        assert!(Cholesky::new(indefinite).is_none());
        let singular = Matrix::<2, 2>::new(1.0, 1.0, 1.0, 1.0);
        assert!(FixedCholesky::new(&singular).is_none());
        let nan = Matrix::<2, 2>::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(FixedCholesky::new(&nan).is_none());
    }
}
