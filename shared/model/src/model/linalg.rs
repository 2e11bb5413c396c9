//! Small dense solves on fixed-size matrices where nalgebra's generic decompositions need
//! type-level dimension bounds that const-generic code cannot state (LU needs `DimMin`).

use super::{Matrix, Vector};

/// Solves `a x = b` by Gaussian elimination with partial pivoting. Returns `None` when a pivot
/// falls below `1e-14 · max|a|` (numerically singular) or `a` holds a non-finite entry.
///
/// # Allocation
/// None: works on copies of the stack matrices.
pub fn solve<const K: usize, const C: usize>(
    a: &Matrix<K, K>,
    b: &Matrix<K, C>,
) -> Option<Matrix<K, C>> {
    let mut a = *a;
    let mut x = *b;
    // max |a_ij| over the entries in storage order, NaN skipped (nalgebra's `amax`), written
    // out over the slice: the generic matrix iterator costs more than the elimination.
    let entries = a.as_slice();
    let scale = entries
        .iter()
        .skip(1)
        .fold(entries.first().map_or(0.0, |e| e.abs()), |m, e| {
            m.max(e.abs())
        });
    if !scale.is_finite() {
        return None;
    }
    let tiny = 1e-14 * scale;
    for col in 0..K {
        // The first row with the largest |a_rc| (partial pivoting).
        let (mut pivot_row, mut pivot) = (col, -1.0);
        for r in col..K {
            let candidate = a[(r, col)].abs();
            if candidate > pivot {
                (pivot_row, pivot) = (r, candidate);
            }
        }
        if pivot <= tiny {
            return None;
        }
        a.swap_rows(col, pivot_row);
        x.swap_rows(col, pivot_row);
        for r in col + 1..K {
            let factor = a[(r, col)] / a[(col, col)];
            if factor != 0.0 {
                for c in col..K {
                    a[(r, c)] -= factor * a[(col, c)];
                }
                for c in 0..C {
                    x[(r, c)] -= factor * x[(col, c)];
                }
            }
        }
    }
    for col in (0..K).rev() {
        for c in 0..C {
            let mut s = x[(col, c)];
            for k in col + 1..K {
                s -= a[(col, k)] * x[(k, c)];
            }
            x[(col, c)] = s / a[(col, col)];
        }
    }
    Some(x)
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
}
