//! Products of small dense matrices, `out = alpha a b + beta out` and its variants, by plain
//! loops into preallocated buffers.

use nalgebra::DMatrix;

use super::specialize::{dim, with_dim};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::test_matrices::random_spd;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        random_spd(n, seed, 0.1)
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
    fn specialized_products_match_the_run_time_dimension() {
        // The same arithmetic in the same order: bitwise equal results.
        for n in 1..=8 {
            let a = spd(n, 21);
            let b = DMatrix::from_fn(n, 3, |i, j| (i as f64 + 1.0) * 0.37 - j as f64);
            let mut fixed = vec![0.0; n * 3];
            let mut run_time = vec![0.0; n * 3];
            with_dim!(n, mul_slices(a.as_slice(), b.as_slice(), &mut fixed, n, n, 3));
            mul_slices::<0>(a.as_slice(), b.as_slice(), &mut run_time, n, n, 3);
            assert_eq!(fixed, run_time);
        }
    }
}
