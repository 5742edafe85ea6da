//! Deterministic random streams.
//!
//! Every random draw in a run comes from a stream derived from `(seed, iteration, condition,
//! purpose)`, never from a shared generator, so results do not depend on how jobs are scheduled
//! or how many threads or workers ran them.

use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;

/// The generator used everywhere in the project.
pub type Rng = ChaCha12Rng;

/// What a stream is used for; each purpose gets an independent stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum StreamPurpose {
    /// Policy parameter initialization.
    PolicyInit = 1,
    /// Sampling x_ti ~ q(x_t) inside a trajectory job (Monte-Carlo policy terms, samples).
    TrajectorySamples = 2,
    /// Rollouts of the stochastic controller.
    Rollouts = 3,
    /// Initial states of conditions.
    Conditions = 4,
    /// Anything a baseline algorithm draws.
    Baseline = 5,
}

/// A stream for `(seed, iteration, condition, purpose)`.
///
/// The 64-bit seed and the three indices are mixed with SplitMix64 into a 256-bit ChaCha key,
/// so neighbouring indices give unrelated streams.
pub fn stream(seed: u64, iteration: u64, condition: u64, purpose: StreamPurpose) -> Rng {
    let mut state = seed ^ 0x6a09_e667_f3bc_c908;
    let mut key = [0u8; 32];
    let words = [iteration, condition, purpose as u64, 0x243f_6a88_85a3_08d3];
    for (chunk, w) in key.chunks_mut(8).zip(words) {
        state = splitmix64(state ^ splitmix64(w));
        chunk.copy_from_slice(&state.to_le_bytes());
    }
    Rng::from_seed(key)
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_differ_by_every_index_and_repeat_exactly() {
        let draw = |s, i, c, p| stream(s, i, c, p).random::<u64>();
        let base = draw(1, 2, 3, StreamPurpose::Rollouts);
        assert_eq!(base, draw(1, 2, 3, StreamPurpose::Rollouts));
        assert_ne!(base, draw(2, 2, 3, StreamPurpose::Rollouts));
        assert_ne!(base, draw(1, 3, 3, StreamPurpose::Rollouts));
        assert_ne!(base, draw(1, 2, 4, StreamPurpose::Rollouts));
        assert_ne!(base, draw(1, 2, 3, StreamPurpose::TrajectorySamples));
    }
}
