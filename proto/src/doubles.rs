//! [`Doubles`]: the values of a packed `repeated double` field, kept in their wire bytes.
//!
//! A received walker job or result is 2–2.7 MB, almost all of it in a few such fields. tonic
//! hands the decoder the whole message in one buffer; decoding a field into a `Doubles` takes a
//! reference-counted slice of that buffer instead of copying it into a `Vec<f64>`, and the
//! conversion to core's matrices then reads each double once, straight from the message. On
//! the sending side the conversion from core writes the bytes once, and the encoder copies
//! them into the message as one slice.

use std::fmt;

use prost::bytes::Bytes;

/// Doubles per block when writing them (a stack buffer of 4 KiB).
const BLOCK: usize = 512;

/// The doubles of a packed `repeated double` field: little-endian, 8 bytes each, as on the
/// wire. Equality is bitwise (a NaN equals the same NaN).
#[derive(Clone, Default, PartialEq, Eq)]
pub struct Doubles(Bytes);

impl Doubles {
    /// The doubles of `bytes`, which must hold a whole number of them.
    pub(crate) fn from_wire(bytes: Bytes) -> Self {
        debug_assert_eq!(bytes.len() % 8, 0, "a packed double field of {} bytes", bytes.len());
        Self(bytes)
    }

    /// The slices one after another, in one allocation.
    pub fn from_slices<'a>(slices: impl IntoIterator<Item = &'a [f64]> + Clone) -> Self {
        let total: usize = slices.clone().into_iter().map(<[f64]>::len).sum();
        let mut bytes = Vec::with_capacity(total * 8);
        let mut block = [0u8; BLOCK * 8];
        for slice in slices {
            for chunk in slice.chunks(BLOCK) {
                for (b, v) in block.chunks_exact_mut(8).zip(chunk) {
                    b.copy_from_slice(&v.to_le_bytes());
                }
                bytes.extend_from_slice(&block[..chunk.len() * 8]);
            }
        }
        Self(Bytes::from(bytes))
    }

    /// The number of doubles.
    pub fn len(&self) -> usize {
        self.0.len() / 8
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The wire bytes: `8 × len()` of them.
    pub fn as_bytes(&self) -> &[u8] {
        &self.0
    }

    /// The doubles in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.0.chunks_exact(8).map(read)
    }

    /// Doubles `start..start + out.len()` into `out`; panics when that is beyond [`Self::len`]
    /// (callers check the field's length first).
    pub fn read_into(&self, start: usize, out: &mut [f64]) {
        let bytes = &self.0[start * 8..(start + out.len()) * 8];
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
            *o = read(b);
        }
    }

    /// The doubles as a vector.
    pub fn to_vec(&self) -> Vec<f64> {
        self.iter().collect()
    }

    /// These doubles followed by `more` (a field that appears twice in a message is the
    /// concatenation of both, as for any repeated field).
    pub(crate) fn append(&mut self, more: &[u8]) {
        let mut joined = Vec::with_capacity(self.0.len() + more.len());
        joined.extend_from_slice(&self.0);
        joined.extend_from_slice(more);
        self.0 = Bytes::from(joined);
    }
}

/// One little-endian double from exactly 8 bytes.
fn read(b: &[u8]) -> f64 {
    let mut le = [0u8; 8];
    le.copy_from_slice(b);
    f64::from_le_bytes(le)
}

impl From<&[f64]> for Doubles {
    fn from(values: &[f64]) -> Self {
        Self::from_slices([values])
    }
}

impl From<Vec<f64>> for Doubles {
    fn from(values: Vec<f64>) -> Self {
        Self::from(values.as_slice())
    }
}

impl FromIterator<f64> for Doubles {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        Self::from(iter.into_iter().collect::<Vec<f64>>())
    }
}

impl fmt::Debug for Doubles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_bitwise_across_blocks() {
        let values: Vec<f64> = (0..1300)
            .map(|i| (i as f64 * 0.37).sin() * 1e3)
            .chain([f64::NAN, -0.0, f64::INFINITY, f64::MIN_POSITIVE])
            .collect();
        let d = Doubles::from_slices([&values[..700], &values[700..]]);
        assert_eq!(d.len(), values.len());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&d.to_vec()), bits(&values));
        let mut out = [0.0; 3];
        d.read_into(1301, &mut out);
        assert_eq!(bits(&out), bits(&values[1301..1304]));
        assert_eq!(d.as_bytes()[..8], values[0].to_le_bytes());
    }

    #[test]
    fn append_concatenates() {
        let mut d = Doubles::from(vec![1.0, 2.0]);
        d.append(Doubles::from(vec![3.0]).as_bytes());
        assert_eq!(d.to_vec(), vec![1.0, 2.0, 3.0]);
    }
}
