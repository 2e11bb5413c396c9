//! A banded matrix with Gaussian elimination by partial pivoting, for the Newton systems of the
//! collocation BVP (block-bidiagonal with boundary rows: bandwidth a few times the state
//! dimension, never a dense matrix of the whole grid).
//!
//! Storage follows LAPACK's `gbtrf`: row i keeps the columns `i − kl ..= i + kl + ku`, the
//! extra `kl` columns on the right hold the fill-in of row interchanges. Work and memory are
//! O(n · kl · (kl + ku)).

/// An n×n matrix with `kl` sub- and `ku` super-diagonals, plus room for pivoting fill-in.
#[derive(Clone, Debug, PartialEq)]
pub struct BandMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    width: usize,
    data: Vec<f64>,
}

/// Elimination met a (numerically) zero pivot in this column: the matrix is singular.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("banded system is singular at column {column}")]
pub struct SingularPivot {
    /// The column whose pivot vanished.
    pub column: usize,
}

impl BandMatrix {
    /// A zero matrix of order `n` with `kl` sub- and `ku` super-diagonals.
    pub fn zeros(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        Self {
            n,
            kl,
            ku,
            width,
            data: vec![0.0; n * width],
        }
    }

    /// Order of the matrix.
    pub fn order(&self) -> usize {
        self.n
    }

    /// Sets every entry to zero, keeping the allocation.
    pub fn clear(&mut self) {
        self.data.fill(0.0);
    }

    fn index(&self, i: usize, j: usize) -> usize {
        debug_assert!(j + self.kl >= i && j <= i + self.kl + self.ku);
        i * self.width + (j + self.kl - i)
    }

    /// Adds `x` to entry (i, j).
    ///
    /// # Panics
    /// If (i, j) lies outside the band `i − kl ≤ j ≤ i + ku` (a structural bug of the caller).
    pub fn add(&mut self, i: usize, j: usize, x: f64) {
        assert!(
            i < self.n && j < self.n && j + self.kl >= i && j <= i + self.ku,
            "entry ({i}, {j}) outside the band (kl = {}, ku = {})",
            self.kl,
            self.ku
        );
        let k = self.index(i, j);
        self.data[k] += x;
    }

    /// LU factorization with partial pivoting in place: U in the band (with fill), the
    /// multipliers of L below the diagonal, the row interchanges in `pivots` (LAPACK `gbtrf`).
    /// `pivots` is refilled with one entry per row (no allocation once it has the capacity).
    pub fn factor(&mut self, pivots: &mut Vec<usize>) -> Result<(), SingularPivot> {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        pivots.clear();
        let scale = self.data.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        let tiny = 1e-300_f64.max(1e-15 * scale);
        for k in 0..n {
            let last_row = (k + kl).min(n - 1);
            let last_col = (k + kl + ku).min(n - 1);
            let mut p = k;
            let mut best = self.data[self.index(k, k)].abs();
            for r in k + 1..=last_row {
                let v = self.data[self.index(r, k)].abs();
                if v > best {
                    best = v;
                    p = r;
                }
            }
            if best.is_nan() || best <= tiny {
                return Err(SingularPivot { column: k });
            }
            pivots.push(p);
            if p != k {
                for j in k..=last_col {
                    let (a, c) = (self.index(k, j), self.index(p, j));
                    self.data.swap(a, c);
                }
            }
            let pivot = self.data[self.index(k, k)];
            for r in k + 1..=last_row {
                let irk = self.index(r, k);
                let factor = self.data[irk] / pivot;
                self.data[irk] = factor;
                if factor == 0.0 {
                    continue;
                }
                for j in k + 1..=last_col {
                    let (rj, kj) = (self.index(r, j), self.index(k, j));
                    self.data[rj] -= factor * self.data[kj];
                }
            }
        }
        Ok(())
    }

    /// Solves `A x = b` in place with the factors of [`Self::factor`] (`b` becomes x).
    ///
    /// # Allocation
    /// None.
    pub fn solve(&self, pivots: &[usize], b: &mut [f64]) {
        assert_eq!(b.len(), self.n, "right-hand side length");
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        for (k, &p) in pivots.iter().enumerate() {
            b.swap(k, p);
            let bk = b[k];
            for (r, br) in b
                .iter_mut()
                .enumerate()
                .take((k + kl).min(n - 1) + 1)
                .skip(k + 1)
            {
                *br -= self.data[self.index(r, k)] * bk;
            }
        }
        for i in (0..n).rev() {
            let last_col = (i + kl + ku).min(n - 1);
            let mut s = b[i];
            for (j, bj) in b.iter().enumerate().take(last_col + 1).skip(i + 1) {
                s -= self.data[self.index(i, j)] * bj;
            }
            b[i] = s / self.data[self.index(i, i)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dense Gaussian elimination with partial pivoting, the independent reference.
    fn dense_solve(a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut a: Vec<Vec<f64>> = a.to_vec();
        let mut b = b.to_vec();
        for k in 0..n {
            let p = (k..n)
                .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
                .unwrap();
            a.swap(k, p);
            b.swap(k, p);
            let (top, below) = a.split_at_mut(k + 1);
            let pivot_row = &top[k];
            for (i, row) in below.iter_mut().enumerate() {
                let f = row[k] / pivot_row[k];
                for (x, p) in row[k..].iter_mut().zip(&pivot_row[k..]) {
                    *x -= f * p;
                }
                b[k + 1 + i] -= f * b[k];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|j| a[i][j] * x[j]).sum();
            x[i] = (b[i] - s) / a[i][i];
        }
        x
    }

    #[test]
    fn banded_solve_agrees_with_dense_elimination_on_a_matrix_that_needs_pivoting() {
        let (n, kl, ku) = (23, 3, 2);
        let mut band = BandMatrix::zeros(n, kl, ku);
        let mut dense = vec![vec![0.0; n]; n];
        let mut seed = 12345_u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        for (i, row) in dense.iter_mut().enumerate() {
            for (j, entry) in row.iter_mut().enumerate() {
                if j + kl >= i && j <= i + ku {
                    // Small diagonal: partial pivoting must swap rows.
                    let x = if i == j { 1e-3 * rand() } else { rand() };
                    *entry = x;
                    band.add(i, j, x);
                }
            }
        }
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let want = dense_solve(&dense, &b);
        let mut x = b.clone();
        let mut pivots = Vec::new();
        band.factor(&mut pivots).unwrap();
        band.solve(&pivots, &mut x);
        let err = x
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "max difference {err}");
        // Residual of the original system.
        for (i, row) in dense.iter().enumerate() {
            let r: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum::<f64>() - b[i];
            assert!(r.abs() < 1e-12, "row {i}: {r}");
        }
    }

    #[test]
    fn a_singular_banded_matrix_is_reported_not_divided_by() {
        let mut band = BandMatrix::zeros(3, 1, 1);
        band.add(0, 0, 1.0);
        band.add(1, 0, 1.0);
        band.add(2, 2, 1.0);
        assert_eq!(
            band.factor(&mut Vec::new()),
            Err(SingularPivot { column: 1 })
        );
    }
}
