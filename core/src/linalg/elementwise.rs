//! Element-wise helpers on dense matrices: symmetrization, diagonal shifts, differences,
//! u·diag(d)·uᵀ and traces of products.

use nalgebra::{DMatrix, DVector};

use super::specialize::{dim, with_dim};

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
    with_dim!(n, scaled_outer_slices(u.as_slice(), d.as_slice(), out.as_mut_slice(), n, k));
}

/// [`scaled_outer_into`] on column-major slices, with `n` specialized.
fn scaled_outer_slices<const N: usize>(u: &[f64], d: &[f64], o: &mut [f64], n: usize, k: usize) {
    let n = dim::<N>(n);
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
