//! Packed `repeated double` with explicit shapes ⇄ nalgebra values.
//!
//! A series of T matrices of r×c is stored time step major, each matrix column-major (the
//! layout of `DMatrix::as_slice`), so packing is a copy of contiguous slices.

use nalgebra::{DMatrix, DVector};
use prost::bytes::Bytes;

use crate::doubles::{Doubles, read_wire};
use crate::status::FieldError;

/// The doubles of a packed field, decoded (`[f64]`, prost's generated messages) or in wire
/// bytes ([`Doubles`], the bulk messages).
pub trait Packed {
    /// A reader of the doubles.
    fn reader(&self) -> Reader<'_>;
}

/// Reads items out of a packed field.
pub enum Reader<'a> {
    /// Decoded doubles.
    Values(&'a [f64]),
    /// Little-endian wire bytes, 8 per double.
    Wire(Bytes),
}

impl Reader<'_> {
    /// The number of doubles.
    fn count(&self) -> usize {
        match self {
            Reader::Values(v) => v.len(),
            Reader::Wire(b) => b.len() / 8,
        }
    }

    /// Doubles `start..start + out.len()` into `out` (within [`Reader::count`]).
    fn read_into(&self, start: usize, out: &mut [f64]) {
        match self {
            Reader::Values(v) => out.copy_from_slice(&v[start..start + out.len()]),
            Reader::Wire(b) => read_wire(b, start, out),
        }
    }
}

impl Packed for [f64] {
    fn reader(&self) -> Reader<'_> {
        Reader::Values(self)
    }
}

impl Packed for Vec<f64> {
    fn reader(&self) -> Reader<'_> {
        Reader::Values(self)
    }
}

impl Packed for Doubles {
    fn reader(&self) -> Reader<'_> {
        // A reference count for received doubles; doubles still shared with core values (a
        // message converted and read back without being sent) are written out once here.
        Reader::Wire(self.to_bytes())
    }
}

/// Concatenates T vectors (each of the same length) into one packed field.
pub fn pack_vectors(vs: &[DVector<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(vs.iter().map(|v| v.len()).sum());
    for v in vs {
        out.extend_from_slice(v.as_slice());
    }
    out
}

/// Concatenates T matrices (each column-major) into one field of wire bytes.
pub fn pack_matrix_doubles(ms: &[DMatrix<f64>]) -> Doubles {
    Doubles::from_slices(ms.iter().map(|m| m.as_slice()))
}

/// Checks that a field holds exactly `count` items of `len` doubles each.
fn check_shape(field: &str, doubles: usize, count: usize, len: usize) -> Result<(), FieldError> {
    let expected =
        count.checked_mul(len).ok_or_else(|| FieldError::new(field, "shape overflows"))?;
    if doubles != expected {
        return Err(FieldError::new(
            field,
            format!("expected {count} x {len} = {expected} doubles, got {doubles}"),
        ));
    }
    Ok(())
}

/// Whether every value is finite: without early exit, so that it vectorizes.
fn all_finite(values: &[f64]) -> bool {
    values.iter().fold(true, |ok, v| ok & v.is_finite())
}

/// Checks that every value is finite; `offset` is the index of `values[0]` in its field.
fn check_finite(field: &str, values: &[f64], offset: usize) -> Result<(), FieldError> {
    // The scan runs right after each item is written, while it is in cache.
    if all_finite(values) {
        return Ok(());
    }
    let i = values.iter().position(|v| !v.is_finite()).unwrap_or(0);
    Err(FieldError::new(field, format!("value {} is not finite ({})", offset + i, values[i])))
}

/// Checks that `data` holds exactly `count` items of `len` doubles each, all finite.
pub fn check_len(field: &str, data: &[f64], count: usize, len: usize) -> Result<(), FieldError> {
    check_shape(field, data.len(), count, len)?;
    check_finite(field, data, 0)
}

/// Splits a packed field into `count` vectors of length `len`, all finite.
pub fn unpack_vectors(
    field: &str,
    data: &(impl Packed + ?Sized),
    count: usize,
    len: usize,
) -> Result<Vec<DVector<f64>>, FieldError> {
    let data = data.reader();
    check_shape(field, data.count(), count, len)?;
    (0..count)
        .map(|i| {
            let mut v = DVector::zeros(len);
            data.read_into(i * len, v.as_mut_slice());
            check_finite(field, v.as_slice(), i * len)?;
            Ok(v)
        })
        .collect()
}

/// Splits a packed field into `count` column-major matrices of `rows`×`cols`, all finite.
pub fn unpack_matrices(
    field: &str,
    data: &(impl Packed + ?Sized),
    count: usize,
    rows: usize,
    cols: usize,
) -> Result<Vec<DMatrix<f64>>, FieldError> {
    let len = rows.checked_mul(cols).ok_or_else(|| FieldError::new(field, "shape overflows"))?;
    let data = data.reader();
    check_shape(field, data.count(), count, len)?;
    (0..count)
        .map(|i| {
            let mut m = DMatrix::zeros(rows, cols);
            data.read_into(i * len, m.as_mut_slice());
            check_finite(field, m.as_slice(), i * len)?;
            Ok(m)
        })
        .collect()
}

/// Splits a packed field of `count` lower triangles (for each column j, rows j..k of column
/// j) into symmetric k×k matrices, mirroring each triangle; all values finite.
pub fn unpack_lower_triangles(
    field: &str,
    data: &(impl Packed + ?Sized),
    count: usize,
    k: usize,
) -> Result<Vec<DMatrix<f64>>, FieldError> {
    let len = k.checked_mul(k + 1).ok_or_else(|| FieldError::new(field, "shape overflows"))? / 2;
    let data = data.reader();
    check_shape(field, data.count(), count, len)?;
    (0..count)
        .map(|i| {
            let mut m = DMatrix::zeros(k, k);
            let values = m.as_mut_slice();
            let mut start = i * len;
            for j in 0..k {
                data.read_into(start, &mut values[j * k + j..(j + 1) * k]);
                start += k - j;
            }
            // Row j right of the diagonal from column j below it.
            for j in 0..k {
                for r in j + 1..k {
                    values[r * k + j] = values[j * k + r];
                }
            }
            // The whole matrix in one scan (the mirrored entries are copies); the short
            // columns one by one would not vectorize. On failure, find the packed index.
            if !all_finite(values) {
                let mut start = i * len;
                for j in 0..k {
                    check_finite(field, &values[j * k + j..(j + 1) * k], start)?;
                    start += k - j;
                }
            }
            Ok(m)
        })
        .collect()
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
