//! Packed `repeated double` with explicit shapes ⇄ nalgebra values.
//!
//! A series of T matrices of r×c is stored time step major, each matrix column-major (the
//! layout of `DMatrix::as_slice`), so packing is a copy of contiguous slices.

use nalgebra::{DMatrix, DVector};

use crate::status::FieldError;

/// Concatenates T vectors (each of the same length) into one packed field.
pub fn pack_vectors(vs: &[DVector<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(vs.iter().map(|v| v.len()).sum());
    for v in vs {
        out.extend_from_slice(v.as_slice());
    }
    out
}

/// Concatenates T matrices (each column-major) into one packed field.
pub fn pack_matrices(ms: &[DMatrix<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(ms.iter().map(|m| m.len()).sum());
    for m in ms {
        out.extend_from_slice(m.as_slice());
    }
    out
}

/// Checks that `data` holds exactly `count` items of `len` doubles each, all finite.
pub fn check_len(field: &str, data: &[f64], count: usize, len: usize) -> Result<(), FieldError> {
    let expected =
        count.checked_mul(len).ok_or_else(|| FieldError::new(field, "shape overflows"))?;
    if data.len() != expected {
        return Err(FieldError::new(
            field,
            format!("expected {count} x {len} = {expected} doubles, got {}", data.len()),
        ));
    }
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(FieldError::new(field, format!("value {i} is not finite ({})", data[i])));
    }
    Ok(())
}

/// Splits a packed field into `count` vectors of length `len`.
pub fn unpack_vectors(
    field: &str,
    data: &[f64],
    count: usize,
    len: usize,
) -> Result<Vec<DVector<f64>>, FieldError> {
    check_len(field, data, count, len)?;
    if len == 0 {
        return Ok(vec![DVector::zeros(0); count]);
    }
    Ok(data.chunks_exact(len).map(DVector::from_column_slice).collect())
}

/// Splits a packed field into `count` column-major matrices of `rows`×`cols`.
pub fn unpack_matrices(
    field: &str,
    data: &[f64],
    count: usize,
    rows: usize,
    cols: usize,
) -> Result<Vec<DMatrix<f64>>, FieldError> {
    let len = rows.checked_mul(cols).ok_or_else(|| FieldError::new(field, "shape overflows"))?;
    check_len(field, data, count, len)?;
    if len == 0 {
        return Ok(vec![DMatrix::zeros(rows, cols); count]);
    }
    Ok(data.chunks_exact(len).map(|c| DMatrix::from_column_slice(rows, cols, c)).collect())
}

/// A wire `uint32` count or dimension as `usize`, refusing values above `max` (so that a
/// garbage shape cannot make a receiver allocate without bound).
pub fn dim(field: &str, value: u32, max: usize) -> Result<usize, FieldError> {
    let v = value as usize;
    if v > max {
        return Err(FieldError::new(field, format!("{v} exceeds the limit {max}")));
    }
    Ok(v)
}

/// A `usize` as a wire `uint32`, saturating (shapes in this project are far below 2³²).
pub fn wire(v: usize) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}
