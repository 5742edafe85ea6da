//! Cholesky factorization A = L Lᵀ of symmetric positive definite matrices, and the solves,
//! inverses and log-determinants computed from L, into preallocated buffers.

use nalgebra::{DMatrix, DVector};

use super::elementwise::symmetrize;
use super::specialize::{dim, with_dim};

/// Factorizes the symmetric matrix `a` as `a = L Lᵀ`, writing the lower factor into `l` (the
/// strict upper triangle of `l` is zeroed). Returns `false` when `a` is not positive definite
/// (a pivot is not strictly positive and finite).
pub fn cholesky_into(a: &DMatrix<f64>, l: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    with_dim!(n, cholesky_slices(n, a.as_slice(), l.as_mut_slice()))
}

fn cholesky_slices<const N: usize>(n: usize, a: &[f64], l: &mut [f64]) -> bool {
    let n = dim::<N>(n);
    let (a, l) = (&a[..n * n], &mut l[..n * n]);
    l.fill(0.0);
    // Column-major: entry (i, j) is at i + j n.
    for j in 0..n {
        let mut d = a[j + j * n];
        for k in 0..j {
            d -= l[j + k * n] * l[j + k * n];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        l[j + j * n] = d;
        for i in (j + 1)..n {
            let mut s = a[i + j * n];
            for k in 0..j {
                s -= l[i + k * n] * l[j + k * n];
            }
            l[i + j * n] = s / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place for one column `b` (length n), `l` column-major n×n, with the
/// reciprocals of L's diagonal precomputed in `inv_diag` (divisions dominate otherwise).
fn solve_column<const N: usize>(l: &[f64], inv_diag: &[f64], n: usize, b: &mut [f64]) {
    let n = dim::<N>(n);
    let (l, inv_diag, b) = (&l[..n * n], &inv_diag[..n], &mut b[..n]);
    // Forward substitution L y = b.
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i + k * n] * b[k];
        }
        b[i] = s * inv_diag[i];
    }
    // Backward substitution Lᵀ x = y: row i of Lᵀ is column i of L, contiguous.
    for i in (0..n).rev() {
        let column = &l[i * n..(i + 1) * n];
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= column[k] * b[k];
        }
        b[i] = s * inv_diag[i];
    }
}

/// The largest factor for which the reciprocals of the diagonal live on the stack.
const STACK_DIM: usize = 32;

/// Calls `f` with the reciprocals of L's diagonal, on the stack when n ≤ 32.
fn with_inv_diag<R>(l: &DMatrix<f64>, f: impl FnOnce(&[f64]) -> R) -> R {
    let n = l.nrows();
    if n <= STACK_DIM {
        let mut buf = [0.0; STACK_DIM];
        for (i, d) in buf.iter_mut().take(n).enumerate() {
            *d = 1.0 / l[(i, i)];
        }
        f(&buf[..n])
    } else {
        let buf: Vec<f64> = (0..n).map(|i| 1.0 / l[(i, i)]).collect();
        f(&buf)
    }
}

/// Overwrites `b` (n×p) with `(L Lᵀ)⁻¹ b`, given the lower Cholesky factor `l` (n×n).
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    if n == 0 {
        return;
    }
    with_inv_diag(l, |inv_diag| {
        with_dim!(n, solve_columns(l.as_slice(), inv_diag, n, b.as_mut_slice()))
    });
}

/// Every column of `b` (column-major, n rows) through [`solve_column`].
fn solve_columns<const N: usize>(l: &[f64], inv_diag: &[f64], n: usize, b: &mut [f64]) {
    for column in b.chunks_exact_mut(dim::<N>(n)) {
        solve_column::<N>(l, inv_diag, n, column);
    }
}

/// Overwrites the vector `b` with `(L Lᵀ)⁻¹ b`.
pub fn cholesky_solve_vec_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    with_inv_diag(l, |inv_diag| solve_column::<0>(l.as_slice(), inv_diag, n, b.as_mut_slice()));
}

/// Writes `(L Lᵀ)⁻¹` into `inv`, given the lower Cholesky factor `l`.
pub fn cholesky_inverse_into(l: &DMatrix<f64>, inv: &mut DMatrix<f64>) {
    inv.fill_with_identity();
    cholesky_solve_in_place(l, inv);
    symmetrize(inv);
}

/// Writes `L⁻¹` (lower triangular) into `linv`, given the lower Cholesky factor `l`.
pub fn lower_inverse_into(l: &DMatrix<f64>, linv: &mut DMatrix<f64>) {
    let n = l.nrows();
    let l = l.as_slice();
    let linv = linv.as_mut_slice();
    linv.fill(0.0);
    for c in 0..n {
        linv[c + c * n] = 1.0 / l[c + c * n];
        for i in (c + 1)..n {
            let mut s = 0.0;
            for k in c..i {
                s -= l[i + k * n] * linv[k + c * n];
            }
            linv[i + c * n] = s / l[i + i * n];
        }
    }
}

/// log|L Lᵀ| from the lower Cholesky factor.
pub fn cholesky_log_det(l: &DMatrix<f64>) -> f64 {
    2.0 * (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_matrices::random_spd;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        random_spd(n, seed, 0.1)
    }

    #[test]
    fn cholesky_solve_and_inverse_match_nalgebra() {
        let a = spd(6, 3);
        let mut l = DMatrix::zeros(6, 6);
        assert!(cholesky_into(&a, &mut l));
        assert!((&l * l.transpose() - &a).amax() < 1e-12);
        let mut inv = DMatrix::zeros(6, 6);
        cholesky_inverse_into(&l, &mut inv);
        let reference = a.clone().try_inverse().expect("spd is invertible");
        assert!((&inv - &reference).amax() < 1e-10);
        let mut linv = DMatrix::zeros(6, 6);
        lower_inverse_into(&l, &mut linv);
        assert!((&linv * &l - DMatrix::identity(6, 6)).amax() < 1e-12);
        let log_det = a.clone().determinant().ln();
        assert!((cholesky_log_det(&l) - log_det).abs() < 1e-10);
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let mut a = spd(4, 5);
        a[(2, 2)] = -1.0;
        let mut l = DMatrix::zeros(4, 4);
        assert!(!cholesky_into(&a, &mut l));
    }

    #[test]
    fn specialized_cholesky_matches_the_run_time_dimension() {
        // The same arithmetic in the same order: bitwise equal results.
        for n in 1..=8 {
            let a = spd(n, 21);
            let mut l = DMatrix::zeros(n, n);
            assert!(cholesky_into(&a, &mut l));
            let mut l0 = vec![0.0; n * n];
            assert!(cholesky_slices::<0>(n, a.as_slice(), &mut l0));
            assert_eq!(l.as_slice(), &l0[..]);
        }
    }
}
