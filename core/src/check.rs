//! Shape and value checks shared by every constructor in the crate.
//!
//! They turn a bad input into a [`CoreError`] naming the quantity, so that no caller needs to
//! panic on data it did not produce itself.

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
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(CoreError::NonFinite { what: what() })
    }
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

/// Checks that a square matrix is symmetric positive definite (by a Cholesky factorization).
pub fn spd(what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
    symmetric(what, t, m)?;
    if m.clone().cholesky().is_none() {
        return Err(CoreError::NotPositiveDefinite { what: what.to_string(), t });
    }
    Ok(())
}

/// Checks that a square matrix is symmetric positive semidefinite: its smallest eigenvalue is
/// above `-1e-9` times its scale, tested by a Cholesky factorization of M + 1e-9·scale·I.
///
/// Cholesky rather than eigenvalues because every received trajectory distribution checks T
/// state covariances (500 of 18×18 for the walker): the factorization is an order of magnitude
/// cheaper, and it succeeds exactly when the shifted matrix is positive definite.
pub fn psd(what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
    symmetric(what, t, m)?;
    let n = m.nrows();
    if n == 0 {
        return Ok(());
    }
    let scale = m.amax().max(1.0);
    let shifted = m + DMatrix::identity(n, n) * (1e-9 * scale);
    if shifted.cholesky().is_none() {
        return Err(CoreError::NotPositiveDefinite { what: what.to_string(), t });
    }
    Ok(())
}

fn symmetric(what: &str, t: usize, m: &DMatrix<f64>) -> Result<()> {
    let scale = m.amax().max(1.0);
    for i in 0..m.nrows() {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > SYMMETRY_TOL * scale {
                return Err(CoreError::NotPositiveDefinite {
                    what: format!("{what} (asymmetric)"),
                    t,
                });
            }
        }
    }
    Ok(())
}
