//! Small dense kernels that work in preallocated buffers: Cholesky factorization and solves,
//! a cyclic Jacobi symmetric eigendecomposition, and matrix helpers.
//!
//! The backward passes call these once or several times per time step on m×m (m ≈ 6) and m×n
//! matrices. nalgebra's decompositions take their input by value and allocate their results,
//! which would allocate on every time step; these kernels write into buffers owned by a pass
//! workspace instead. They are plain loops, so their results are bitwise reproducible.

use nalgebra::{DMatrix, DVector};

/// Factorizes the symmetric matrix `a` as `a = L Lᵀ`, writing the lower factor into `l` (the
/// strict upper triangle of `l` is zeroed). Returns `false` when `a` is not positive definite
/// (a pivot is not strictly positive and finite).
pub fn cholesky_into(a: &DMatrix<f64>, l: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let a = a.as_slice();
    let l = l.as_mut_slice();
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
fn solve_column(l: &[f64], inv_diag: &[f64], n: usize, b: &mut [f64]) {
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
        let l = l.as_slice();
        for column in b.as_mut_slice().chunks_exact_mut(n) {
            solve_column(l, inv_diag, n, column);
        }
    });
}

/// Overwrites the vector `b` with `(L Lᵀ)⁻¹ b`.
pub fn cholesky_solve_vec_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    with_inv_diag(l, |inv_diag| solve_column(l.as_slice(), inv_diag, n, b.as_mut_slice()));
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

/// `out = alpha a b + beta out` by plain loops over contiguous columns: for products with a
/// dimension of a few (m ≈ 6) this beats the general gemm, which packs its operands into
/// freshly allocated buffers on every call.
pub fn gemm_small(
    alpha: f64,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    beta: f64,
    out: &mut DMatrix<f64>,
) {
    let (r, inner) = a.shape();
    let c = b.ncols();
    debug_assert_eq!(b.nrows(), inner);
    debug_assert_eq!(out.shape(), (r, c));
    let (a, b, out) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    for j in 0..c {
        let column = &mut out[j * r..(j + 1) * r];
        if beta == 0.0 {
            column.fill(0.0);
        } else if beta != 1.0 {
            column.iter_mut().for_each(|o| *o *= beta);
        }
        for k in 0..inner {
            let bkj = alpha * b[k + j * inner];
            let a_column = &a[k * r..(k + 1) * r];
            for (o, x) in column.iter_mut().zip(a_column) {
                *o += x * bkj;
            }
        }
    }
}

/// `out = a b` for small matrices, by plain loops (no packing overhead, unlike the general
/// gemm, which matters at 6×6).
pub fn mul_small_into(a: &DMatrix<f64>, b: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let (r, inner) = a.shape();
    let c = b.ncols();
    let (a, b, out) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    out.fill(0.0);
    for j in 0..c {
        let column = &mut out[j * r..(j + 1) * r];
        for k in 0..inner {
            let bkj = b[k + j * inner];
            let a_column = &a[k * r..(k + 1) * r];
            for (o, x) in column.iter_mut().zip(a_column) {
                *o += x * bkj;
            }
        }
    }
}

/// `out = aᵀ b` for small matrices, by dot products of columns.
pub fn tr_mul_small_into(a: &DMatrix<f64>, b: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let (inner, r) = a.shape();
    let c = b.ncols();
    let (a, b, out) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    for j in 0..c {
        let b_column = &b[j * inner..(j + 1) * inner];
        for i in 0..r {
            let a_column = &a[i * inner..(i + 1) * inner];
            out[i + j * r] = a_column.iter().zip(b_column).map(|(x, y)| x * y).sum();
        }
    }
}

/// Symmetric eigendecomposition by cyclic Jacobi rotations: on return `a` is overwritten,
/// `values` holds the eigenvalues and the columns of `vectors` the orthonormal eigenvectors,
/// so the input equals `vectors · diag(values) · vectorsᵀ`.
///
/// Jacobi is used instead of a QR-based solver because it reaches full relative accuracy on
/// the small matrices of Eq. 8, runs without allocating, and converges in one or two sweeps
/// when the input is nearly diagonal (a warm start, see [`super::eq8::Eq8Solver`]). Returns
/// `false` if the sweeps did not reduce the off-diagonal mass to roundoff (not expected for
/// finite input).
pub fn jacobi_eigen(
    a: &mut DMatrix<f64>,
    values: &mut DVector<f64>,
    vectors: &mut DMatrix<f64>,
) -> bool {
    const MAX_SWEEPS: usize = 60;
    let n = a.nrows();
    vectors.fill_with_identity();
    let a = a.as_mut_slice();
    let v = vectors.as_mut_slice();
    let total: f64 = a.iter().map(|x| x * x).sum();
    let mut converged = n <= 1;
    for sweep in 0..MAX_SWEEPS {
        let mut off = 0.0;
        for q in 1..n {
            for p in 0..q {
                off += a[p + q * n] * a[p + q * n];
            }
        }
        if off <= 1e-32 * total || off == 0.0 {
            converged = true;
            break;
        }
        // The first sweeps skip entries well below the average off-diagonal size (the
        // threshold strategy of cyclic Jacobi), which saves rotations on warm starts.
        let skip_below = if sweep < 3 { 0.2 * (off / (n * n) as f64).sqrt() } else { 0.0 };
        for q in 1..n {
            for p in 0..q {
                let apq = a[p + q * n];
                let (app, aqq) = (a[p + p * n], a[q + q * n]);
                // An entry below roundoff of its diagonal moves the eigenvalues only at second
                // order: drop it instead of rotating (this is what ends warm-started sweeps).
                if apq.abs() <= 1e-3 * f64::EPSILON * (app.abs() + aqq.abs()) {
                    a[p + q * n] = 0.0;
                    a[q + p * n] = 0.0;
                    continue;
                }
                if apq.abs() < skip_below {
                    continue;
                }
                let theta = (aqq - app) / (2.0 * apq);
                // t = tan of the rotation angle, the smaller root of t² + 2θt − 1 = 0.
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // Rotate rows/columns p and q of the symmetric matrix, keeping it symmetric.
                for k in 0..n {
                    if k == p || k == q {
                        continue;
                    }
                    let akp = a[k + p * n];
                    let akq = a[k + q * n];
                    let new_p = c * akp - s * akq;
                    let new_q = s * akp + c * akq;
                    a[k + p * n] = new_p;
                    a[p + k * n] = new_p;
                    a[k + q * n] = new_q;
                    a[q + k * n] = new_q;
                }
                a[p + p * n] = app - t * apq;
                a[q + q * n] = aqq + t * apq;
                a[p + q * n] = 0.0;
                a[q + p * n] = 0.0;
                for k in 0..n {
                    let vkp = v[k + p * n];
                    let vkq = v[k + q * n];
                    v[k + p * n] = c * vkp - s * vkq;
                    v[k + q * n] = s * vkp + c * vkq;
                }
            }
        }
    }
    for i in 0..n {
        values[i] = a[i + i * n];
    }
    converged
}

/// Replaces `m` by `(m + mᵀ) / 2`, removing the roundoff asymmetry of products like `Aᵀ V A`.
pub fn symmetrize(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// `m += p + pᵀ` for square matrices.
pub fn add_with_transpose(m: &mut DMatrix<f64>, p: &DMatrix<f64>) {
    let n = m.nrows();
    for j in 0..n {
        for i in 0..n {
            m[(i, j)] += p[(i, j)] + p[(j, i)];
        }
    }
}

/// Adds `mu` to every diagonal entry.
pub fn add_diagonal(m: &mut DMatrix<f64>, mu: f64) {
    for i in 0..m.nrows().min(m.ncols()) {
        m[(i, i)] += mu;
    }
}

/// max_ij |a_ij − b_ij| for equally shaped matrices.
pub fn max_abs_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Writes `u · diag(d) · uᵀ` into `out` (u square n×n, d length n).
pub fn scaled_outer_into(u: &DMatrix<f64>, d: &DVector<f64>, out: &mut DMatrix<f64>) {
    let n = u.nrows();
    let k = u.ncols();
    let (u, d, o) = (u.as_slice(), d.as_slice(), out.as_mut_slice());
    for j in 0..n {
        for i in j..n {
            let mut s = 0.0;
            for c in 0..k {
                s += u[i + c * n] * d[c] * u[j + c * n];
            }
            o[i + j * n] = s;
            o[j + i * n] = s;
        }
    }
}

/// tr(a b) for square matrices of the same size, without forming the product.
pub fn trace_of_product(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    // tr(AB) = Σ_ij A_ij B_ji.
    let n = a.nrows();
    let mut s = 0.0;
    for i in 0..n {
        for j in 0..a.ncols() {
            s += a[(i, j)] * b[(j, i)];
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        let mut s = seed;
        let b = DMatrix::from_fn(n, n, |_, _| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        });
        &b * b.transpose() + DMatrix::identity(n, n) * 0.1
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
    fn small_products_match_nalgebra() {
        let a = spd(6, 11) + DMatrix::from_fn(6, 6, |i, j| (i as f64) - 0.3 * j as f64);
        let b = DMatrix::from_fn(6, 4, |i, j| (i * j) as f64 * 0.1 - 1.0);
        let mut out = DMatrix::zeros(6, 4);
        mul_small_into(&a, &b, &mut out);
        assert!((&out - &a * &b).amax() < 1e-12);
        let before = out.clone();
        gemm_small(-0.5, &a, &b, 2.0, &mut out);
        assert!((&out - (&before * 2.0 - &a * &b * 0.5)).amax() < 1e-12);
        tr_mul_small_into(&a, &b, &mut out);
        assert!((&out - a.transpose() * &b).amax() < 1e-12);
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let mut a = spd(4, 5);
        a[(2, 2)] = -1.0;
        let mut l = DMatrix::zeros(4, 4);
        assert!(!cholesky_into(&a, &mut l));
    }

    #[test]
    fn jacobi_reconstructs_the_matrix() {
        let a = spd(7, 9) - DMatrix::identity(7, 7) * 0.4;
        let mut work = a.clone();
        let mut values = DVector::zeros(7);
        let mut vectors = DMatrix::zeros(7, 7);
        assert!(jacobi_eigen(&mut work, &mut values, &mut vectors));
        let mut rebuilt = DMatrix::zeros(7, 7);
        scaled_outer_into(&vectors, &values, &mut rebuilt);
        assert!((&rebuilt - &a).amax() < 1e-13);
        assert!((vectors.transpose() * &vectors - DMatrix::identity(7, 7)).amax() < 1e-13);
    }
}
