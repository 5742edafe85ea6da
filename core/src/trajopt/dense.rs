//! Small dense kernels that work in preallocated buffers: Cholesky factorization and solves,
//! small products and matrix helpers (the Jacobi eigendecomposition is in `jacobi.rs`).
//!
//! The backward passes call these once or several times per time step on m×m (m ≈ 6) and m×n
//! matrices. nalgebra's decompositions take their input by value and allocate their results,
//! which would allocate on every time step; these kernels write into buffers owned by a pass
//! workspace instead. They are plain loops, so their results are bitwise reproducible.

use nalgebra::{DMatrix, DVector};

pub use super::jacobi::jacobi_eigen;

/// Calls `$f::<N>` with the runtime dimension `$n` turned into the constant `N` when it is
/// 1–8 (the action dimensions of the tasks), and `$f::<0>` (dimension read at run time)
/// otherwise. With a constant dimension the kernels' short loops unroll and vectorize; the
/// arithmetic and its order are the same, so the results are bitwise the same.
macro_rules! with_dim {
    ($n:expr, $f:ident($($arg:expr),* $(,)?)) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*),
            8 => $f::<8>($($arg),*),
            _ => $f::<0>($($arg),*),
        }
    };
}
pub(super) use with_dim;

/// The dimension a kernel specialized by [`with_dim`] works with: `N`, or `n` when `N` is 0.
#[inline(always)]
pub(super) fn dim<const N: usize>(n: usize) -> usize {
    debug_assert!(N == 0 || N == n);
    if N == 0 { n } else { N }
}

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
    with_dim!(r, gemm_slices(alpha, a, b, beta, out, r, inner, c));
}

/// [`gemm_small`] on column-major slices, with `r` (the rows, the inner loop) specialized.
#[allow(clippy::too_many_arguments)]
fn gemm_slices<const N: usize>(
    alpha: f64,
    a: &[f64],
    b: &[f64],
    beta: f64,
    out: &mut [f64],
    r: usize,
    inner: usize,
    c: usize,
) {
    let r = dim::<N>(r);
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

/// `out = alpha a b + beta out` for the n×n-sized products of the passes (n ≈ 18), without
/// the general gemm's packing buffers (matrixmultiply allocates them in every call, so a pass
/// through nalgebra's gemm allocates at every time step).
///
/// `out` is computed in blocks of 8 rows (and one block of the remaining rows) by two columns,
/// each block's sums held in registers over the whole inner dimension; `pulp` runs the loop in
/// a copy compiled for the widest vector instructions of the CPU (AVX-512 or AVX2, detected
/// at run time). Every element sums its products in [`gemm_small`]'s order with separate
/// multiplies and adds, so the result is bitwise [`gemm_small`]'s on every path.
pub fn gemm_into(
    alpha: f64,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    beta: f64,
    out: &mut DMatrix<f64>,
) {
    let (r, inner) = a.shape();
    let c = b.ncols();
    assert_eq!(b.nrows(), inner, "gemm_into: inner dimensions");
    assert_eq!(out.shape(), (r, c), "gemm_into: output shape");
    pulp::Arch::new().dispatch(Gemm {
        alpha,
        a: a.as_slice(),
        b: b.as_slice(),
        beta,
        out: out.as_mut_slice(),
        r,
        inner,
        c,
    });
}

/// The arguments of [`gemm_into`], as the operation `pulp` compiles once per target.
struct Gemm<'a> {
    alpha: f64,
    a: &'a [f64],
    b: &'a [f64],
    beta: f64,
    out: &'a mut [f64],
    r: usize,
    inner: usize,
    c: usize,
}

impl pulp::WithSimd for Gemm<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(mut self, _simd: S) {
        let full = self.r / 8 * 8;
        for i0 in (0..full).step_by(8) {
            gemm_block::<8>(&mut self, i0);
        }
        match self.r - full {
            1 => gemm_block::<1>(&mut self, full),
            2 => gemm_block::<2>(&mut self, full),
            3 => gemm_block::<3>(&mut self, full),
            4 => gemm_block::<4>(&mut self, full),
            5 => gemm_block::<5>(&mut self, full),
            6 => gemm_block::<6>(&mut self, full),
            7 => gemm_block::<7>(&mut self, full),
            _ => {}
        }
    }
}

/// Rows `i0 .. i0 + H` of [`gemm_into`]'s product, two columns at a time.
#[inline(always)]
fn gemm_block<const H: usize>(g: &mut Gemm<'_>, i0: usize) {
    let (r, inner, c, alpha, beta) = (g.r, g.inner, g.c, g.alpha, g.beta);
    let start = |out: &[f64], j: usize| {
        let column = &out[i0 + j * r..][..H];
        let mut acc = [0.0; H];
        if beta != 0.0 {
            for (acc, &o) in acc.iter_mut().zip(column) {
                *acc = if beta == 1.0 { o } else { o * beta };
            }
        }
        acc
    };
    let mut j = 0;
    while j + 2 <= c {
        let (mut acc0, mut acc1) = (start(g.out, j), start(g.out, j + 1));
        let (b0, b1) = (&g.b[j * inner..][..inner], &g.b[(j + 1) * inner..][..inner]);
        for k in 0..inner {
            let a_column = &g.a[i0 + k * r..][..H];
            let (x0, x1) = (alpha * b0[k], alpha * b1[k]);
            for i in 0..H {
                acc0[i] += a_column[i] * x0;
                acc1[i] += a_column[i] * x1;
            }
        }
        g.out[i0 + j * r..][..H].copy_from_slice(&acc0);
        g.out[i0 + (j + 1) * r..][..H].copy_from_slice(&acc1);
        j += 2;
    }
    if j < c {
        let mut acc = start(g.out, j);
        let b0 = &g.b[j * inner..][..inner];
        for (k, &bk) in b0.iter().enumerate() {
            let a_column = &g.a[i0 + k * r..][..H];
            let x = alpha * bk;
            for i in 0..H {
                acc[i] += a_column[i] * x;
            }
        }
        g.out[i0 + j * r..][..H].copy_from_slice(&acc);
    }
}

/// `out = a b` for small matrices, by plain loops (no packing overhead, unlike the general
/// gemm, which matters at 6×6).
pub fn mul_small_into(a: &DMatrix<f64>, b: &DMatrix<f64>, out: &mut DMatrix<f64>) {
    let (r, inner) = a.shape();
    let c = b.ncols();
    let (a, b, out) = (a.as_slice(), b.as_slice(), out.as_mut_slice());
    with_dim!(r, mul_slices(a, b, out, r, inner, c));
}

/// [`mul_small_into`] on column-major slices, with `r` (the inner loop) specialized.
fn mul_slices<const N: usize>(
    a: &[f64],
    b: &[f64],
    out: &mut [f64],
    r: usize,
    inner: usize,
    c: usize,
) {
    let r = dim::<N>(r);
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
    with_dim!(inner, tr_mul_slices(a, b, out, r, inner, c));
}

/// [`tr_mul_small_into`] on column-major slices, with `inner` (the dot products) specialized.
fn tr_mul_slices<const N: usize>(
    a: &[f64],
    b: &[f64],
    out: &mut [f64],
    r: usize,
    inner: usize,
    c: usize,
) {
    let inner = dim::<N>(inner);
    for j in 0..c {
        let b_column = &b[j * inner..(j + 1) * inner];
        for i in 0..r {
            let a_column = &a[i * inner..(i + 1) * inner];
            out[i + j * r] = a_column.iter().zip(b_column).map(|(x, y)| x * y).sum();
        }
    }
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A random SPD matrix B Bᵀ + shift·I from an LCG seeded with `seed` (the kernels' tests).
    pub(crate) fn random_spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
        let mut s = seed;
        let b = DMatrix::from_fn(n, n, |_, _| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        });
        &b * b.transpose() + DMatrix::identity(n, n) * shift
    }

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
    fn gemm_into_is_gemm_small_bitwise() {
        let mut s = 5u64;
        let mut rand = |r: usize, c: usize| {
            DMatrix::from_fn(r, c, |_, _| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            })
        };
        // Full 8-row blocks, remainders of every size, odd column counts, empty inner.
        let shapes = [(18, 18, 18), (18, 6, 18), (6, 18, 18), (24, 12, 18), (1, 1, 1), (9, 5, 3)];
        let more = [(7, 3, 5), (16, 2, 1), (3, 0, 4), (17, 13, 11)];
        for (r, inner, c) in shapes.into_iter().chain(more) {
            for (alpha, beta) in [(1.0, 0.0), (1.0, 1.0), (-0.7, 0.5), (2.0, 1.0)] {
                let (a, b, start) = (rand(r, inner), rand(inner, c), rand(r, c));
                let (mut fast, mut plain) = (start.clone(), start.clone());
                gemm_into(alpha, &a, &b, beta, &mut fast);
                gemm_small(alpha, &a, &b, beta, &mut plain);
                assert_eq!(fast.as_slice(), plain.as_slice(), "{r}x{inner}x{c}");
                let reference = &a * &b * alpha + &start * beta;
                assert!((&fast - &reference).amax() < 1e-13, "{r}x{inner}x{c}");
            }
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let mut a = spd(4, 5);
        a[(2, 2)] = -1.0;
        let mut l = DMatrix::zeros(4, 4);
        assert!(!cholesky_into(&a, &mut l));
    }

    #[test]
    fn specialized_kernels_match_the_run_time_dimension() {
        // The same arithmetic in the same order: bitwise equal results.
        for n in 1..=8 {
            let a = spd(n, 21);
            let b = DMatrix::from_fn(n, 3, |i, j| (i as f64 + 1.0) * 0.37 - j as f64);
            let mut fixed = vec![0.0; n * 3];
            let mut run_time = vec![0.0; n * 3];
            with_dim!(n, mul_slices(a.as_slice(), b.as_slice(), &mut fixed, n, n, 3));
            mul_slices::<0>(a.as_slice(), b.as_slice(), &mut run_time, n, n, 3);
            assert_eq!(fixed, run_time);
            let mut l = DMatrix::zeros(n, n);
            assert!(cholesky_into(&a, &mut l));
            let mut l0 = vec![0.0; n * n];
            assert!(cholesky_slices::<0>(n, a.as_slice(), &mut l0));
            assert_eq!(l.as_slice(), &l0[..]);
        }
    }
}
