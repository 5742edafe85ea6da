//! Shape and value checks shared by every constructor in the crate.
//!
//! They turn a bad input into a [`CoreError`] naming the quantity, so that no caller needs to
//! panic on data it did not produce itself.
//!
//! The definiteness tests run on every received trajectory distribution (T = 500 state
//! covariances of 18×18 and action covariances of 6×6 for the walker, twice per job), so they
//! work on the column-major slices in place and factorize in one reused buffer
//! ([`Definiteness`]) rather than cloning each matrix.

use nalgebra::{DMatrix, DVector};

use crate::error::{CoreError, Result};

/// Checks that `v` has length `len` and only finite entries.
pub fn vector(what: impl Fn() -> String, v: &DVector<f64>, len: usize) -> Result<()> {
    if v.len() != len {
        return Err(CoreError::DimensionMismatch {
            what: what(),
            expected: len.to_string(),
            got: v.len().to_string(),
        });
    }
    finite(what, v.as_slice())
}

/// Checks that `m` is `rows`×`cols` with only finite entries.
pub fn matrix(what: impl Fn() -> String, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(CoreError::DimensionMismatch {
            what: what(),
            expected: format!("{rows}x{cols}"),
            got: format!("{}x{}", m.nrows(), m.ncols()),
        });
    }
    finite(what, m.as_slice())
}

/// Checks that every value is finite.
pub fn finite(what: impl Fn() -> String, values: &[f64]) -> Result<()> {
    if all_finite(values) { Ok(()) } else { Err(CoreError::NonFinite { what: what() }) }
}

/// Checks that a value such as a dual variable λ is finite and ≥ 0.
pub fn non_negative(name: impl Fn() -> String, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(CoreError::InvalidParameter {
            name: name(),
            reason: format!("must be finite and >= 0, got {value}"),
        })
    }
}

/// Whether every value is finite (neither NaN nor ±∞).
///
/// Without early exit and over independent lanes, so that it vectorizes: the inputs are
/// finite in all but the error case, which then costs no more than the common one.
fn all_finite(values: &[f64]) -> bool {
    let mut ok = [true; 4];
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for (lane, v) in ok.iter_mut().zip(c) {
            // `!(|v| < ∞)` is true for NaN as well as for ±∞.
            *lane &= v.abs() < f64::INFINITY;
        }
    }
    ok.iter().all(|&o| o) && chunks.remainder().iter().all(|v| v.is_finite())
}

/// Checks that a slice of per-time-step items has `len` entries.
pub fn count<T>(what: &str, items: &[T], len: usize) -> Result<()> {
    if items.len() != len {
        return Err(CoreError::DimensionMismatch {
            what: what.to_string(),
            expected: format!("{len} time steps"),
            got: format!("{} time steps", items.len()),
        });
    }
    Ok(())
}

/// Relative tolerance on asymmetry: `|M - Mᵀ| <= SYMMETRY_TOL * max(1, |M|)` entrywise.
const SYMMETRY_TOL: f64 = 1e-8;

/// Relative shift of the PSD test: M is accepted when M + PSD_SHIFT·max(1, |M|)·I is
/// positive definite.
const PSD_SHIFT: f64 = 1e-9;

/// Checks that a square matrix is symmetric positive definite (by a Cholesky factorization).
///
/// Allocates one buffer; to check many matrices, reuse a [`Definiteness`].
pub fn spd(what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
    Definiteness::default().spd(what, t, m)
}

/// Checks that a square matrix is symmetric positive semidefinite: its smallest eigenvalue is
/// above `-1e-9` times its scale, tested by a Cholesky factorization of M + 1e-9·scale·I.
///
/// Cholesky rather than eigenvalues because every received trajectory distribution checks T
/// state covariances (500 of 18×18 for the walker): the factorization is an order of magnitude
/// cheaper, and it succeeds exactly when the shifted matrix is positive definite.
///
/// Allocates one buffer; to check many matrices, reuse a [`Definiteness`].
pub fn psd(what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
    Definiteness::default().psd(what, t, m)
}

/// The SPD and PSD tests of [`spd`] and [`psd`] with one factorization buffer kept across
/// calls, so that checking the T covariances of a trajectory allocates once, not T times.
///
/// The tests are exactly those of `nalgebra`'s `Cholesky::new` on a copy of the matrix (for
/// PSD, of M + shift·I): the same operations in the same order, so a matrix passes here if and
/// only if it passes there, including at the tolerance's edge.
#[derive(Debug, Default)]
pub struct Definiteness {
    /// The lower triangle being factorized, n×n column-major.
    factor: Vec<f64>,
}

impl Definiteness {
    /// A workspace with no buffer yet; it grows to the largest matrix checked.
    pub fn new() -> Self {
        Self::default()
    }

    /// Checks that a square matrix is symmetric positive definite; see [`spd`].
    pub fn spd(&mut self, what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
        self.spd_exact(what, t, m).map(drop)
    }

    /// [`Self::spd`], also telling whether the matrix equals its transpose bit for bit (the
    /// symmetry test reads both triangles anyway): `Ok(true)` when it does.
    pub fn spd_exact(&mut self, what: &str, t: usize, m: &DMatrix<f64>) -> Result<bool> {
        let n = square(what, t, m)?;
        let values = m.as_slice();
        let exact = symmetric(what, t, values, n, amax(values).max(1.0))?;
        // The matrix as it is (nalgebra factorizes a clone).
        let l = self.lower_triangle(values, n);
        if !cholesky_in_place(l, n) {
            return Err(CoreError::NotPositiveDefinite { what: what.to_string(), t });
        }
        Ok(exact)
    }

    /// Checks that a square matrix is symmetric positive semidefinite; see [`psd`].
    pub fn psd(&mut self, what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
        self.psd_exact(what, t, m).map(drop)
    }

    /// [`Self::psd`], also telling whether the matrix equals its transpose bit for bit:
    /// `Ok(true)` when it does.
    pub fn psd_exact(&mut self, what: &str, t: usize, m: &DMatrix<f64>) -> Result<bool> {
        let n = square(what, t, m)?;
        let values = m.as_slice();
        let scale = amax(values).max(1.0);
        let exact = symmetric(what, t, values, n, scale)?;
        if n == 0 {
            return Ok(exact);
        }
        // M + shift·I as nalgebra forms it: the diagonal gets 1·shift and every other entry
        // 0·shift (+0 for a finite scale, NaN for an infinite one).
        let shift = PSD_SHIFT * scale;
        let (on, off) = (1.0 * shift, 0.0 * shift);
        let l = self.lower_triangle(values, n);
        for j in 0..n {
            let col = &mut l[j * n + j..(j + 1) * n];
            col[0] += on;
            for v in &mut col[1..] {
                *v += off;
            }
        }
        if !cholesky_in_place(l, n) {
            return Err(CoreError::NotPositiveDefinite { what: what.to_string(), t });
        }
        Ok(exact)
    }

    /// The buffer as an n×n column-major matrix holding the lower triangle (diagonal included)
    /// of `values`; the strict upper triangle is left as it was and never read.
    fn lower_triangle(&mut self, values: &[f64], n: usize) -> &mut [f64] {
        if self.factor.len() < n * n {
            self.factor.resize(n * n, 0.0);
        }
        let l = &mut self.factor[..n * n];
        for j in 0..n {
            let range = j * n + j..(j + 1) * n;
            l[range.clone()].copy_from_slice(&values[range]);
        }
        l
    }
}

/// Whether the Cholesky factorization of the n×n column-major `l` succeeds, reading and
/// overwriting its lower triangle only.
///
/// Left-looking by columns, as `nalgebra::Cholesky::new`: column j is updated by
/// `col_j[j..] += (−L_jk)·col_k[j..]` for k = 0..j in that order, then its pivot must be
/// strictly positive (a zero or negative pivot, or NaN, fails) and the entries below it are
/// divided by its square root.
fn cholesky_in_place(l: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (done, rest) = l.split_at_mut(j * n);
        let col_j = &mut rest[j..n];
        // Columns k < j are final. Four of them are applied in one pass over col_j, each
        // entry still taking its updates in the order k = 0, 1, …, so the values are those
        // of one pass per k while col_j is loaded and stored a quarter as often.
        let col = |k: usize| &done[k * n + j..(k + 1) * n];
        let mut k = 0;
        while k + 4 <= j {
            let len = col_j.len();
            // Each of length `len`, which lets the loop below run without bounds checks.
            let (x0, x1, x2, x3) =
                (&col(k)[..len], &col(k + 1)[..len], &col(k + 2)[..len], &col(k + 3)[..len]);
            let (f0, f1, f2, f3) = (-x0[0], -x1[0], -x2[0], -x3[0]);
            for i in 0..len {
                let mut y = col_j[i];
                y += f0 * x0[i];
                y += f1 * x1[i];
                y += f2 * x2[i];
                y += f3 * x3[i];
                col_j[i] = y;
            }
            k += 4;
        }
        for k in k..j {
            let x = col(k);
            let factor = -x[0];
            for (y, x) in col_j.iter_mut().zip(x) {
                *y += factor * x;
            }
        }
        let pivot = col_j[0];
        // Refused unless > 0: nalgebra's "not zero and has a real square root".
        if pivot.is_nan() || pivot <= 0.0 {
            return false;
        }
        let denom = pivot.sqrt();
        col_j[0] = denom;
        for y in &mut col_j[1..] {
            *y /= denom;
        }
    }
    true
}

/// The order of a square matrix, or the error of the definiteness tests for a non-square one
/// (which nalgebra's Cholesky would have panicked on).
fn square(what: &str, t: usize, m: &DMatrix<f64>) -> Result<usize> {
    if m.nrows() != m.ncols() {
        return Err(CoreError::DimensionMismatch {
            what: format!("{what} at t = {t}"),
            expected: "a square matrix".into(),
            got: format!("{}x{}", m.nrows(), m.ncols()),
        });
    }
    Ok(m.nrows())
}

/// The largest |value|, NaNs ignored (0 for none), as `nalgebra`'s `amax` once clamped to
/// at least 1. Four independent lanes, so that it vectorizes.
fn amax(values: &[f64]) -> f64 {
    let mut lanes = [0.0_f64; 4];
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for (lane, v) in lanes.iter_mut().zip(c) {
            let a = v.abs();
            // A NaN compares false and leaves the lane as it was.
            if a > *lane {
                *lane = a;
            }
        }
    }
    let mut max = lanes.iter().fold(0.0_f64, |m, &a| if a > m { a } else { m });
    for v in chunks.remainder() {
        let a = v.abs();
        if a > max {
            max = a;
        }
    }
    max
}

/// Checks `|M_ij − M_ji| <= SYMMETRY_TOL·scale` for every pair, on the n×n column-major
/// `values`: `Ok(true)` when moreover every pair is equal bit for bit (so −0.0 against 0.0
/// is a difference).
fn symmetric(what: &str, t: usize, values: &[f64], n: usize, scale: f64) -> Result<bool> {
    let tol = SYMMETRY_TOL * scale;
    let mut exact = true;
    for j in 0..n.saturating_sub(1) {
        // Column j below the diagonal, M_ij for i > j, against row j right of it, M_ji.
        let below = &values[j * n + j + 1..(j + 1) * n];
        let right = values[(j + 1) * n + j..].iter().step_by(n);
        let mut asymmetric = false;
        for (a, b) in below.iter().zip(right) {
            asymmetric |= (a - b).abs() > tol;
            exact &= a.to_bits() == b.to_bits();
        }
        if asymmetric {
            return Err(CoreError::NotPositiveDefinite { what: format!("{what} (asymmetric)"), t });
        }
    }
    Ok(exact)
}
