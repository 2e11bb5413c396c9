//! Small dense solves on fixed-size matrices where nalgebra's generic decompositions need
//! type-level dimension bounds that const-generic code cannot state (LU needs `DimMin`).

use super::{Matrix, Vector};

/// Solves `a x = b` by Gaussian elimination with partial pivoting. Returns `None` when a pivot
/// falls below `1e-14 · max|a|` (numerically singular) or `a` holds a non-finite entry.
/// For finite `a` the arithmetic is that of the textbook elimination on nalgebra matrices it
/// replaced, in the same order (bit for bit).
///
/// # Allocation
/// None: works on array copies of the stack matrices.
// Indices, not iterators: the loops read as the elimination is written (a_rc, x_rc).
#[allow(clippy::needless_range_loop)]
pub fn solve<const K: usize, const C: usize>(
    a: &Matrix<K, K>,
    b: &Matrix<K, C>,
) -> Option<Matrix<K, C>> {
    // max |a_ij| by comparisons: the same value as a fold of `f64::max`, whose NaN handling
    // costs ten instructions an entry; a NaN entry (which `>` never takes) is refused by the
    // sum, an infinite one by the scale.
    let entries = a.as_slice();
    let (mut scale, mut sum) = (0.0f64, 0.0f64);
    for e in entries {
        let magnitude = e.abs();
        if magnitude > scale {
            scale = magnitude;
        }
        sum += e;
    }
    if !scale.is_finite() || sum.is_nan() {
        return None;
    }
    let tiny = 1e-14 * scale;
    // Plain column-major arrays (`a[c][r]` is a_rc) indexed over fixed ranges, so that the
    // compiler drops the index checks.
    let mut a = a.data.0;
    let mut x = b.data.0;
    for col in 0..K {
        // The first row with the largest |a_rc| (partial pivoting).
        let (mut pivot_row, mut pivot) = (col, -1.0);
        for r in col..K {
            let candidate = a[col][r].abs();
            if candidate > pivot {
                (pivot_row, pivot) = (r, candidate);
            }
        }
        if pivot <= tiny {
            return None;
        }
        // The rows' entries left of `col` are never read again: swap from `col` on.
        if pivot_row != col {
            for c in col..K {
                a[c].swap(col, pivot_row);
            }
            for c in 0..C {
                x[c].swap(col, pivot_row);
            }
        }
        let diagonal = a[col][col];
        for r in col + 1..K {
            let factor = a[col][r] / diagonal;
            if factor != 0.0 {
                // a_r,col itself is never read again either.
                for c in col + 1..K {
                    a[c][r] -= factor * a[c][col];
                }
                for c in 0..C {
                    x[c][r] -= factor * x[c][col];
                }
            }
        }
    }
    for col in (0..K).rev() {
        for c in 0..C {
            let mut s = x[c][col];
            for k in col + 1..K {
                s -= a[k][col] * x[c][k];
            }
            x[c][col] = s / a[col][col];
        }
    }
    Some(Matrix::from_data(nalgebra::ArrayStorage(x)))
}

/// Solves `a x = b` for one right-hand side; see [`solve`].
pub fn solve_vector<const K: usize>(a: &Matrix<K, K>, b: &Vector<K>) -> Option<Vector<K>> {
    solve(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_agrees_with_the_product_and_rejects_singular_matrices() {
        let a = Matrix::<3, 3>::new(0.0, 2.0, 1.0, 1.0, -1.0, 4.0, 3.0, 0.5, -2.0);
        let x = Vector::<3>::new(1.0, -2.0, 0.5);
        let got = solve_vector(&a, &(a * x)).expect("regular");
        assert!((got - x).norm() < 1e-14);
        let singular = Matrix::<2, 2>::new(1.0, 2.0, 2.0, 4.0);
        assert!(solve_vector(&singular, &Vector::<2>::new(1.0, 1.0)).is_none());
        let nan = Matrix::<2, 2>::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(solve_vector(&nan, &Vector::<2>::new(1.0, 1.0)).is_none());
    }

    #[test]
    fn solve_pivots_like_nalgebras_lu_on_a_five_by_five_with_several_right_hand_sides() {
        // A zero leading entry and rows out of order: every column needs its pivot search.
        let a = Matrix::<5, 5>::from_row_slice(&[
            0.0, 1.0, 2.0, -1.0, 0.5, //
            3.0, -2.0, 0.0, 1.0, 1.0, //
            1.0, 4.0, -1.0, 0.0, 2.0, //
            -2.0, 0.5, 3.0, 2.0, 0.0, //
            0.5, 0.0, 1.0, -3.0, 4.0,
        ]);
        let b = Matrix::<5, 2>::from_fn(|i, j| i as f64 - 2.0 * j as f64 + 0.25);
        let ours = solve(&a, &b).expect("regular");
        let lu = a.lu().solve(&b).expect("regular");
        assert!(
            (ours - lu).norm() < 1e-13 * lu.norm(),
            "{ours} against {lu}"
        );
        assert!((a * ours - b).norm() < 1e-13 * b.norm());
    }
}
