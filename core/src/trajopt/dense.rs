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
    l.fill(0.0);
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    true
}

/// Overwrites `b` (n×p) with `(L Lᵀ)⁻¹ b`, given the lower Cholesky factor `l` (n×n).
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    for c in 0..b.ncols() {
        // Forward substitution: L y = b.
        for i in 0..n {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
        // Backward substitution: Lᵀ x = y.
        for i in (0..n).rev() {
            let mut s = b[(i, c)];
            for k in (i + 1)..n {
                s -= l[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

/// Overwrites the vector `b` with `(L Lᵀ)⁻¹ b`.
pub fn cholesky_solve_vec_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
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
    linv.fill(0.0);
    for c in 0..n {
        linv[(c, c)] = 1.0 / l[(c, c)];
        for i in (c + 1)..n {
            let mut s = 0.0;
            for k in c..i {
                s -= l[(i, k)] * linv[(k, c)];
            }
            linv[(i, c)] = s / l[(i, i)];
        }
    }
}

/// log|L Lᵀ| from the lower Cholesky factor.
pub fn cholesky_log_det(l: &DMatrix<f64>) -> f64 {
    2.0 * (0..l.nrows()).map(|i| l[(i, i)].ln()).sum::<f64>()
}

/// Symmetric eigendecomposition by cyclic Jacobi rotations: on return `a` is overwritten,
/// `values` holds the eigenvalues and the columns of `vectors` the orthonormal eigenvectors,
/// so the input equals `vectors · diag(values) · vectorsᵀ`.
///
/// Jacobi is used instead of a QR-based solver because it reaches full relative accuracy on
/// the small matrices of Eq. 8 and runs without allocating. Returns `false` if the sweeps did
/// not reduce the off-diagonal mass to roundoff (not expected for finite input).
pub fn jacobi_eigen(
    a: &mut DMatrix<f64>,
    values: &mut DVector<f64>,
    vectors: &mut DMatrix<f64>,
) -> bool {
    const MAX_SWEEPS: usize = 60;
    let n = a.nrows();
    vectors.fill_with_identity();
    let total: f64 = a.iter().map(|v| v * v).sum();
    let mut converged = n <= 1;
    for _ in 0..MAX_SWEEPS {
        let mut off = 0.0;
        for q in 1..n {
            for p in 0..q {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off <= 1e-32 * total || off == 0.0 {
            converged = true;
            break;
        }
        for q in 1..n {
            for p in 0..q {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[(k, p)];
                    let akq = a[(k, q)];
                    a[(k, p)] = c * akp - s * akq;
                    a[(k, q)] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[(p, k)];
                    let aqk = a[(q, k)];
                    a[(p, k)] = c * apk - s * aqk;
                    a[(q, k)] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = vectors[(k, p)];
                    let vkq = vectors[(k, q)];
                    vectors[(k, p)] = c * vkp - s * vkq;
                    vectors[(k, q)] = s * vkp + c * vkq;
                }
            }
        }
    }
    for i in 0..n {
        values[i] = a[(i, i)];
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
    for j in 0..n {
        for i in j..n {
            let mut s = 0.0;
            for c in 0..k {
                s += u[(i, c)] * d[c] * u[(j, c)];
            }
            out[(i, j)] = s;
            out[(j, i)] = s;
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
