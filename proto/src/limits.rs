//! Message-size limits and the protocol version, shared by both ends of every connection.

/// The version of `cgps.v1` this build speaks; a worker whose version differs is refused at
/// registration, so that a job never reaches code that decodes it differently.
pub const PROTOCOL_VERSION: u32 = 1;

/// The largest job or job result on the wire, in bytes (both directions, both ends).
///
/// A job carries q_i, T × (n + m + nm + m² + n²) doubles, plus the policy; a result carries the
/// new q_i and the rollouts' states, actions and costs. The limit is large enough for long
/// walker horizons and for cost-weighted regression's many rollouts on one condition, small
/// enough that a garbage length cannot allocate gigabytes; a run whose jobs would need more is
/// refused at submit (docs/service.md has the sizes).
pub const MAX_JOB_MESSAGE_BYTES: usize = 256 << 20;

/// The largest client request the coordinator accepts (configs are a few kilobytes) and the
/// largest response a client accepts (policies, event batches).
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 4 << 20;

/// The longest `config_toml` a SubmitRun may carry. Checked in the handler so that an oversized
/// config is named as a field violation rather than a transport error.
pub const MAX_CONFIG_BYTES: usize = 1 << 20;

/// The largest horizon, state or action dimension, and the largest sample or rollout count,
/// accepted from the wire.
pub const MAX_DIM: usize = 100_000;

/// The most Algorithm 2 iterations one job may ask for.
pub const MAX_JOB_ITERATIONS: usize = 10_000;

/// The number of doubles of one walker-sized job payload for horizon `t`, state dimension
/// `n` and action dimension `m` (the q_i part only): T × (n + m + nm + m² + n²).
pub fn trajectory_doubles(t: usize, n: usize, m: usize) -> usize {
    t * (n + m + n * m + m * m + n * n)
}

/// The largest HTTP/2 frame each end accepts, bytes. The default 16 KiB cuts a 2.7 MB result
/// into about 170 DATA frames, each a separate trip through the HTTP/2 codec on both ends; at
/// 1 MiB a walker job or result is three frames.
pub const MAX_FRAME_BYTES: u32 = 1 << 20;

/// HTTP/2 stream flow-control window, bytes. The default 64 KiB makes a 4 MB job take dozens
/// of window updates (round trips) even on loopback; a window of the job size sends it in one go.
pub const STREAM_WINDOW_BYTES: u32 = 8 << 20;

/// HTTP/2 connection flow-control window, bytes: room for a few jobs in flight at once.
pub const CONNECTION_WINDOW_BYTES: u32 = 32 << 20;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_limit_fits_a_long_walker_job_with_samples() {
        let (t, n, m, samples) = (1000, 18, 6, 50);
        let bytes = 8 * (trajectory_doubles(t, n, m) * 2 + t * samples * n);
        assert!(bytes < MAX_JOB_MESSAGE_BYTES, "{bytes} bytes do not fit");
    }
}
