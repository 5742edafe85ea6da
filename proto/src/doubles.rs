//! [`Doubles`]: the values of a packed `repeated double` field, without a copy of their own.
//!
//! A walker job or result is 2–2.7 MB, almost all of it in a few such fields, so each copy of
//! them costs about a tenth of a millisecond. Received, a field is a reference-counted slice
//! of the message buffer that tonic hands the decoder (no copy), and the conversion to core's
//! matrices reads each double once from there. Sent, a field refers to core's values (shared,
//! not copied) and the encoder writes them straight into the message.

use std::fmt;
use std::sync::Arc;

use prost::bytes::{BufMut, Bytes};

/// Doubles held as a series of slices elsewhere (core's vectors and matrices, column-major),
/// read one slice after another.
pub trait Slices: Send + Sync + 'static {
    /// Calls `f` on each slice, in order.
    fn each(&self, f: &mut dyn FnMut(&[f64]));
}

/// The doubles of a packed `repeated double` field. Equality is bitwise (a NaN equals the same
/// NaN).
#[derive(Clone, Default)]
pub struct Doubles(Repr);

#[derive(Clone)]
enum Repr {
    /// Little-endian, 8 bytes each, as on the wire.
    Wire(Bytes),
    /// `len` doubles still in the slices of `source`.
    Shared { source: Arc<dyn Slices>, len: usize },
}

impl Default for Repr {
    fn default() -> Self {
        Repr::Wire(Bytes::new())
    }
}

impl Doubles {
    /// The doubles of `bytes`, which must hold a whole number of them.
    pub(crate) fn from_wire(bytes: Bytes) -> Self {
        debug_assert_eq!(bytes.len() % 8, 0, "a packed double field of {} bytes", bytes.len());
        Self(Repr::Wire(bytes))
    }

    /// The slices one after another, copied into wire bytes (for values that are borrowed;
    /// [`Self::shared`] avoids the copy).
    pub fn from_slices<'a>(slices: impl IntoIterator<Item = &'a [f64]> + Clone) -> Self {
        let total: usize = slices.clone().into_iter().map(<[f64]>::len).sum();
        let mut bytes = Vec::with_capacity(total * 8);
        for slice in slices {
            // Compiles to a copy on a little-endian machine.
            bytes.extend(slice.iter().flat_map(|v| v.to_le_bytes()));
        }
        Self(Repr::Wire(Bytes::from(bytes)))
    }

    /// The doubles of `source`, shared rather than copied: they are written when the message
    /// is encoded.
    pub fn shared(source: Arc<dyn Slices>) -> Self {
        let mut len = 0;
        source.each(&mut |s| len += s.len());
        Self(Repr::Shared { source, len })
    }

    /// The number of doubles.
    pub fn len(&self) -> usize {
        match &self.0 {
            Repr::Wire(bytes) => bytes.len() / 8,
            Repr::Shared { len, .. } => *len,
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes the doubles little-endian, 8 bytes each: the field's wire bytes.
    pub fn write_to(&self, buf: &mut impl BufMut) {
        match &self.0 {
            Repr::Wire(bytes) => buf.put_slice(bytes),
            Repr::Shared { source, .. } => source.each(&mut |s| put_doubles(s, buf)),
        }
    }

    /// The wire bytes, `8 × len()` of them (written out when the doubles are shared).
    pub fn to_bytes(&self) -> Bytes {
        match &self.0 {
            Repr::Wire(bytes) => bytes.clone(),
            Repr::Shared { len, .. } => {
                let mut out = Vec::with_capacity(len * 8);
                self.write_to(&mut out);
                Bytes::from(out)
            }
        }
    }

    /// The doubles as a vector.
    pub fn to_vec(&self) -> Vec<f64> {
        match &self.0 {
            Repr::Wire(bytes) => bytes.chunks_exact(8).map(read).collect(),
            Repr::Shared { source, len } => {
                let mut out = Vec::with_capacity(*len);
                source.each(&mut |s| out.extend_from_slice(s));
                out
            }
        }
    }

    /// These doubles followed by the wire bytes `more` (a field that appears twice in a
    /// message is the concatenation of both, as for any repeated field).
    pub(crate) fn append(&mut self, more: &[u8]) {
        let mut joined = Vec::with_capacity(self.len() * 8 + more.len());
        self.write_to(&mut joined);
        joined.extend_from_slice(more);
        self.0 = Repr::Wire(Bytes::from(joined));
    }
}

/// `values` little-endian into `buf`.
fn put_doubles(values: &[f64], buf: &mut impl BufMut) {
    // Through a stack block: one `put_slice` per 4 KiB rather than one per double (each a
    // capacity check in `BufMut`).
    const BLOCK: usize = 512;
    let mut block = [0u8; BLOCK * 8];
    for chunk in values.chunks(BLOCK) {
        for (b, v) in block.chunks_exact_mut(8).zip(chunk) {
            b.copy_from_slice(&v.to_le_bytes());
        }
        buf.put_slice(&block[..chunk.len() * 8]);
    }
}

/// Doubles `start..start + out.len()` of the wire bytes `bytes` into `out`; panics when that
/// is beyond them (callers check the field's length first).
pub fn read_wire(bytes: &[u8], start: usize, out: &mut [f64]) {
    let bytes = &bytes[start * 8..(start + out.len()) * 8];
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
        *o = read(b);
    }
}

/// One little-endian double from exactly 8 bytes.
fn read(b: &[u8]) -> f64 {
    let mut le = [0u8; 8];
    le.copy_from_slice(b);
    f64::from_le_bytes(le)
}

impl PartialEq for Doubles {
    fn eq(&self, other: &Self) -> bool {
        self.len() == other.len() && self.to_bytes() == other.to_bytes()
    }
}

impl Eq for Doubles {}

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
        f.debug_list().entries(self.to_vec()).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Parts(Vec<Vec<f64>>);

    impl Slices for Parts {
        fn each(&self, f: &mut dyn FnMut(&[f64])) {
            self.0.iter().for_each(|s| f(s));
        }
    }

    fn values() -> Vec<f64> {
        (0..1300)
            .map(|i| (i as f64 * 0.37).sin() * 1e3)
            .chain([f64::NAN, -0.0, f64::INFINITY, f64::MIN_POSITIVE])
            .collect()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn shared_and_wire_doubles_hold_the_same_bits() {
        let values = values();
        let shared =
            Doubles::shared(Arc::new(Parts(vec![values[..700].to_vec(), values[700..].to_vec()])));
        let wire = Doubles::from_slices([&values[..5], &values[5..]]);
        assert_eq!(shared.len(), values.len());
        assert_eq!(bits(&shared.to_vec()), bits(&values));
        assert_eq!(bits(&wire.to_vec()), bits(&values));
        assert_eq!(shared.to_bytes(), wire.to_bytes());
        assert_eq!(shared, wire);
        assert_eq!(wire.to_bytes()[..8], values[0].to_le_bytes());
        let mut out = [0.0; 3];
        read_wire(&shared.to_bytes(), 1301, &mut out);
        assert_eq!(bits(&out), bits(&values[1301..1304]));
    }

    #[test]
    fn append_concatenates() {
        let mut d = Doubles::shared(Arc::new(Parts(vec![vec![1.0], vec![2.0]])));
        d.append(&Doubles::from(vec![3.0]).to_bytes());
        assert_eq!(d.to_vec(), vec![1.0, 2.0, 3.0]);
    }
}
