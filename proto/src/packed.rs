//! The two messages that carry a job's bulk, `TrajectoryDistribution` and `StateSamples`, with
//! a hand-written `prost::Message` whose packed `repeated double` fields are [`Doubles`]: kept
//! in their wire bytes when received, and in core's matrices when sent.
//!
//! prost's generated code reads a packed double field one element at a time through the
//! `Buf` trait (a bounds check, an `advance` and a possible `Vec` growth per double), and a
//! job and its result are almost entirely doubles, so that per-element loop would dominate
//! receiving them (docs/perf/service.md has the sizes and timings). Here a packed field becomes a reference-counted slice of the received
//! message (`Buf::copy_to_bytes`, which for tonic's buffer shares it rather than copying), and
//! the conversions in [`crate::convert`] read the doubles from there into core's matrices,
//! once. Encoding writes a field from wherever its doubles are, in one pass.
//!
//! The wire format is unchanged: these are the messages of `cgps.proto` (`build.rs` maps them
//! here with `extern_path`), fields and tags as declared there, proto3 defaults omitted.
//! Anything outside the fast path (an unpacked element, a length that is not a whole number
//! of doubles or that runs past the message) goes to prost's own decoder, so malformed input
//! gets prost's errors.

use prost::bytes::{Buf, BufMut};
use prost::encoding::{self, DecodeContext, WireType};
use prost::{DecodeError, Message};

pub use crate::doubles::Doubles;

/// A trajectory distribution q_i (Eq. 6 of the design): the nominal trajectory, the feedback
/// gains, the conditional action covariances and the state marginals, each per time step.
/// Matrices are column-major, time step major.
#[derive(Clone, PartialEq, Default, Debug)]
pub struct TrajectoryDistribution {
    /// The horizon T.
    pub horizon: u32,
    /// The state dimension n.
    pub state_dim: u32,
    /// The action dimension m.
    pub action_dim: u32,
    /// Nominal states x̂_t: T·n.
    pub x_hat: Doubles,
    /// Nominal actions û_t: T·m.
    pub u_hat: Doubles,
    /// Feedback gains K_t (Eq. 4, 7): T·m·n, each m×n column-major.
    pub big_k: Doubles,
    /// Conditional action covariances A_t (Eq. 8): T·m·m.
    pub a_cov: Doubles,
    /// State marginal covariances S_t: T·n·n.
    pub s_cov: Doubles,
    /// Mean of p(x_1): n.
    pub initial_mean: Doubles,
    /// Covariance of p(x_1): n·n.
    pub initial_cov: Doubles,
    /// A_t by its lower triangle, T·m(m+1)/2 (for each t and column j, rows j..m); set
    /// instead of `a_cov` when every A_t is exactly symmetric.
    pub a_cov_lower: Doubles,
    /// S_t by its lower triangle, T·n(n+1)/2, as `a_cov_lower`.
    pub s_cov_lower: Doubles,
}

/// States sampled from q(x_t): the same number at every time step.
#[derive(Clone, PartialEq, Default, Debug)]
pub struct StateSamples {
    /// The horizon T.
    pub horizon: u32,
    /// Samples per time step N.
    pub per_step: u32,
    /// The state dimension n.
    pub state_dim: u32,
    /// T·N·n: sample j of time step t starts at (t·N + j)·n.
    pub states: Doubles,
}

/// A packed `repeated double` field; nothing for an empty one (proto3).
fn encode_doubles(tag: u32, values: &Doubles, buf: &mut impl BufMut) {
    if values.is_empty() {
        return;
    }
    encoding::encode_key(tag, WireType::LengthDelimited, buf);
    encoding::encode_varint((values.len() * 8) as u64, buf);
    values.write_to(buf);
}

fn doubles_len(tag: u32, values: &Doubles) -> usize {
    if values.is_empty() {
        return 0;
    }
    let bytes = values.len() * 8;
    encoding::key_len(tag) + encoding::encoded_len_varint(bytes as u64) + bytes
}

/// A varint at the start of `bytes`: its value and width, if it is complete there.
fn peek_varint(bytes: &[u8]) -> Option<(u64, usize)> {
    let mut value = 0u64;
    for (i, &b) in bytes.iter().take(10).enumerate() {
        value |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Some((value, i + 1));
        }
    }
    None
}

/// Appends a packed double field to `values`: as a slice of the message when it is a whole
/// number of doubles within it, else through prost's element-wise decoder.
fn merge_doubles(
    wire_type: WireType,
    values: &mut Doubles,
    buf: &mut impl Buf,
    ctx: DecodeContext,
) -> Result<(), DecodeError> {
    if wire_type == WireType::LengthDelimited
        && let Some((len, width)) = peek_varint(buf.chunk())
        && let Ok(len) = usize::try_from(len)
        && len % 8 == 0
        && len <= buf.remaining() - width
    {
        buf.advance(width);
        let bytes = buf.copy_to_bytes(len);
        if values.is_empty() {
            *values = Doubles::from_wire(bytes);
        } else {
            values.append(&bytes);
        }
        return Ok(());
    }
    let mut more = Vec::new();
    encoding::double::merge_repeated(wire_type, &mut more, buf, ctx)?;
    values.append(&Doubles::from(more).to_bytes());
    Ok(())
}

/// A `uint32` field; nothing for 0 (proto3).
fn encode_u32(tag: u32, v: u32, buf: &mut impl BufMut) {
    if v != 0 {
        encoding::uint32::encode(tag, &v, buf);
    }
}

fn u32_len(tag: u32, v: u32) -> usize {
    if v != 0 { encoding::uint32::encoded_len(tag, &v) } else { 0 }
}

/// Names the field in a decode error, as prost's generated code does.
fn within(message: &'static str, field: &'static str) -> impl FnOnce(DecodeError) -> DecodeError {
    move |mut e| {
        e.push(message, field);
        e
    }
}

impl Message for TrajectoryDistribution {
    fn encode_raw(&self, buf: &mut impl BufMut) {
        encode_u32(1, self.horizon, buf);
        encode_u32(2, self.state_dim, buf);
        encode_u32(3, self.action_dim, buf);
        encode_doubles(4, &self.x_hat, buf);
        encode_doubles(5, &self.u_hat, buf);
        encode_doubles(6, &self.big_k, buf);
        encode_doubles(7, &self.a_cov, buf);
        encode_doubles(8, &self.s_cov, buf);
        encode_doubles(9, &self.initial_mean, buf);
        encode_doubles(10, &self.initial_cov, buf);
        encode_doubles(11, &self.a_cov_lower, buf);
        encode_doubles(12, &self.s_cov_lower, buf);
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), DecodeError> {
        const NAME: &str = "TrajectoryDistribution";
        match tag {
            1 => encoding::uint32::merge(wire_type, &mut self.horizon, buf, ctx)
                .map_err(within(NAME, "horizon")),
            2 => encoding::uint32::merge(wire_type, &mut self.state_dim, buf, ctx)
                .map_err(within(NAME, "state_dim")),
            3 => encoding::uint32::merge(wire_type, &mut self.action_dim, buf, ctx)
                .map_err(within(NAME, "action_dim")),
            4 => merge_doubles(wire_type, &mut self.x_hat, buf, ctx).map_err(within(NAME, "x_hat")),
            5 => merge_doubles(wire_type, &mut self.u_hat, buf, ctx).map_err(within(NAME, "u_hat")),
            6 => merge_doubles(wire_type, &mut self.big_k, buf, ctx).map_err(within(NAME, "big_k")),
            7 => merge_doubles(wire_type, &mut self.a_cov, buf, ctx).map_err(within(NAME, "a_cov")),
            8 => merge_doubles(wire_type, &mut self.s_cov, buf, ctx).map_err(within(NAME, "s_cov")),
            9 => merge_doubles(wire_type, &mut self.initial_mean, buf, ctx)
                .map_err(within(NAME, "initial_mean")),
            10 => merge_doubles(wire_type, &mut self.initial_cov, buf, ctx)
                .map_err(within(NAME, "initial_cov")),
            11 => merge_doubles(wire_type, &mut self.a_cov_lower, buf, ctx)
                .map_err(within(NAME, "a_cov_lower")),
            12 => merge_doubles(wire_type, &mut self.s_cov_lower, buf, ctx)
                .map_err(within(NAME, "s_cov_lower")),
            _ => encoding::skip_field(wire_type, tag, buf, ctx),
        }
    }

    fn encoded_len(&self) -> usize {
        u32_len(1, self.horizon)
            + u32_len(2, self.state_dim)
            + u32_len(3, self.action_dim)
            + doubles_len(4, &self.x_hat)
            + doubles_len(5, &self.u_hat)
            + doubles_len(6, &self.big_k)
            + doubles_len(7, &self.a_cov)
            + doubles_len(8, &self.s_cov)
            + doubles_len(9, &self.initial_mean)
            + doubles_len(10, &self.initial_cov)
            + doubles_len(11, &self.a_cov_lower)
            + doubles_len(12, &self.s_cov_lower)
    }

    fn clear(&mut self) {
        *self = Self::default();
    }
}

impl Message for StateSamples {
    fn encode_raw(&self, buf: &mut impl BufMut) {
        encode_u32(1, self.horizon, buf);
        encode_u32(2, self.per_step, buf);
        encode_u32(3, self.state_dim, buf);
        encode_doubles(4, &self.states, buf);
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), DecodeError> {
        const NAME: &str = "StateSamples";
        match tag {
            1 => encoding::uint32::merge(wire_type, &mut self.horizon, buf, ctx)
                .map_err(within(NAME, "horizon")),
            2 => encoding::uint32::merge(wire_type, &mut self.per_step, buf, ctx)
                .map_err(within(NAME, "per_step")),
            3 => encoding::uint32::merge(wire_type, &mut self.state_dim, buf, ctx)
                .map_err(within(NAME, "state_dim")),
            4 => {
                merge_doubles(wire_type, &mut self.states, buf, ctx).map_err(within(NAME, "states"))
            }
            _ => encoding::skip_field(wire_type, tag, buf, ctx),
        }
    }

    fn encoded_len(&self) -> usize {
        u32_len(1, self.horizon)
            + u32_len(2, self.per_step)
            + u32_len(3, self.state_dim)
            + doubles_len(4, &self.states)
    }

    fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What prost generates for the same declaration: the reference wire format.
    #[derive(Clone, PartialEq, prost::Message)]
    struct Reference {
        #[prost(uint32, tag = "1")]
        horizon: u32,
        #[prost(uint32, tag = "2")]
        state_dim: u32,
        #[prost(uint32, tag = "3")]
        action_dim: u32,
        #[prost(double, repeated, tag = "4")]
        x_hat: Vec<f64>,
        #[prost(double, repeated, tag = "5")]
        u_hat: Vec<f64>,
        #[prost(double, repeated, tag = "6")]
        big_k: Vec<f64>,
        #[prost(double, repeated, tag = "7")]
        a_cov: Vec<f64>,
        #[prost(double, repeated, tag = "8")]
        s_cov: Vec<f64>,
        #[prost(double, repeated, tag = "9")]
        initial_mean: Vec<f64>,
        #[prost(double, repeated, tag = "10")]
        initial_cov: Vec<f64>,
        #[prost(double, repeated, tag = "11")]
        a_cov_lower: Vec<f64>,
        #[prost(double, repeated, tag = "12")]
        s_cov_lower: Vec<f64>,
    }

    /// The same fields, each element as its own unpacked field (legal protobuf for a
    /// repeated scalar, which a decoder must accept).
    #[derive(Clone, PartialEq, prost::Message)]
    struct Unpacked {
        #[prost(uint32, tag = "1")]
        horizon: u32,
        #[prost(double, repeated, packed = "false", tag = "4")]
        x_hat: Vec<f64>,
        #[prost(double, repeated, packed = "false", tag = "8")]
        s_cov: Vec<f64>,
    }

    fn values(len: usize, seed: f64) -> Vec<f64> {
        (0..len).map(|i| (i as f64 * 0.37 + seed).sin() * 1e3).collect()
    }

    fn reference() -> Reference {
        Reference {
            horizon: 300,
            state_dim: 4,
            action_dim: 2,
            x_hat: values(1200, 0.1),
            u_hat: values(600, 0.2),
            // NaN and signed zero travel bitwise (the receiving conversion refuses NaN, the
            // codec must not alter it first).
            big_k: [vec![f64::NAN, -0.0, f64::MIN_POSITIVE], values(2397, 0.3)].concat(),
            a_cov: values(1200, 0.4),
            s_cov: values(4800, 0.5),
            initial_mean: Vec::new(),
            initial_cov: values(16, 0.6),
            // Both forms of the covariances at once: the codec carries fields, the
            // conversion decides what they may hold together.
            a_cov_lower: values(900, 0.7),
            s_cov_lower: values(3000, 0.8),
        }
    }

    fn ours(r: &Reference) -> TrajectoryDistribution {
        TrajectoryDistribution {
            horizon: r.horizon,
            state_dim: r.state_dim,
            action_dim: r.action_dim,
            x_hat: r.x_hat.as_slice().into(),
            u_hat: r.u_hat.as_slice().into(),
            big_k: r.big_k.as_slice().into(),
            a_cov: r.a_cov.as_slice().into(),
            s_cov: r.s_cov.as_slice().into(),
            initial_mean: r.initial_mean.as_slice().into(),
            initial_cov: r.initial_cov.as_slice().into(),
            a_cov_lower: r.a_cov_lower.as_slice().into(),
            s_cov_lower: r.s_cov_lower.as_slice().into(),
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn wire_bits(d: &Doubles) -> Vec<u64> {
        d.to_vec().iter().map(|x| x.to_bits()).collect()
    }

    fn same(a: &TrajectoryDistribution, r: &Reference) -> bool {
        (a.horizon, a.state_dim, a.action_dim) == (r.horizon, r.state_dim, r.action_dim)
            && wire_bits(&a.x_hat) == bits(&r.x_hat)
            && wire_bits(&a.u_hat) == bits(&r.u_hat)
            && wire_bits(&a.big_k) == bits(&r.big_k)
            && wire_bits(&a.a_cov) == bits(&r.a_cov)
            && wire_bits(&a.s_cov) == bits(&r.s_cov)
            && wire_bits(&a.initial_mean) == bits(&r.initial_mean)
            && wire_bits(&a.initial_cov) == bits(&r.initial_cov)
            && wire_bits(&a.a_cov_lower) == bits(&r.a_cov_lower)
            && wire_bits(&a.s_cov_lower) == bits(&r.s_cov_lower)
    }

    #[test]
    fn encoding_is_byte_for_byte_what_prost_generates() {
        let r = reference();
        let mine = ours(&r);
        assert_eq!(mine.encoded_len(), r.encoded_len());
        assert_eq!(mine.encode_to_vec(), r.encode_to_vec());
        assert_eq!(TrajectoryDistribution::default().encode_to_vec(), Vec::<u8>::new());
    }

    #[test]
    fn decoding_prost_bytes_gives_the_same_values_bitwise() {
        let r = reference();
        let back = TrajectoryDistribution::decode(r.encode_to_vec().as_slice()).expect("decodes");
        assert!(same(&back, &r));
    }

    #[test]
    fn a_field_split_across_chunks_and_unpacked_elements_decode_too() {
        let r = reference();
        let bytes = r.encode_to_vec();
        // Split inside the big_k field: its bytes are gathered from both chunks.
        let (a, b) = bytes.split_at(bytes.len() / 3);
        let back = TrajectoryDistribution::decode(a.chain(b)).expect("decodes from two chunks");
        assert!(same(&back, &r));
        let unpacked = Unpacked { horizon: 3, x_hat: values(5, 0.7), s_cov: values(9, 0.8) };
        let back =
            TrajectoryDistribution::decode(unpacked.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(wire_bits(&back.x_hat), bits(&unpacked.x_hat));
        assert_eq!(wire_bits(&back.s_cov), bits(&unpacked.s_cov));
    }

    #[test]
    fn malformed_packed_fields_are_decode_errors() {
        let mut bytes = Reference { x_hat: values(3, 0.0), ..Reference::default() }.encode_to_vec();
        // 24 bytes of doubles claimed as 23: not a whole number of doubles.
        bytes[1] = 23;
        bytes.pop();
        assert!(TrajectoryDistribution::decode(bytes.as_slice()).is_err());
        // Truncated: the length says more than there is.
        let bytes = Reference { s_cov: values(10, 0.0), ..Reference::default() }.encode_to_vec();
        assert!(TrajectoryDistribution::decode(&bytes[..bytes.len() - 4]).is_err());
    }

    #[test]
    fn samples_round_trip_bitwise() {
        let s =
            StateSamples { horizon: 7, per_step: 3, state_dim: 5, states: values(105, 1.0).into() };
        let back = StateSamples::decode(s.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(back, s);
    }

    #[test]
    fn a_field_that_appears_twice_is_concatenated() {
        let first = Reference { x_hat: values(3, 0.1), ..Reference::default() };
        let second = Reference { x_hat: values(2, 0.2), ..Reference::default() };
        let bytes = [first.encode_to_vec(), second.encode_to_vec()].concat();
        let back = TrajectoryDistribution::decode(bytes.as_slice()).expect("decodes");
        assert_eq!(wire_bits(&back.x_hat), bits(&[first.x_hat, second.x_hat].concat()));
    }

    #[test]
    fn decoding_from_a_shared_buffer_takes_slices_of_it() {
        let r = reference();
        let bytes = prost::bytes::Bytes::from(r.encode_to_vec());
        let back = TrajectoryDistribution::decode(bytes.clone()).expect("decodes");
        assert!(same(&back, &r));
        // The field's bytes lie inside the message's own buffer: nothing was copied.
        let range = bytes.as_ptr_range();
        assert!(range.contains(&back.s_cov.to_bytes().as_ptr()));
    }
}
