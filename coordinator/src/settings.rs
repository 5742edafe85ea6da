//! The coordinator's settings.

use std::path::PathBuf;
use std::time::Duration;

use cgps_proto::serving::ServerTlsFiles;

/// How the coordinator runs; the defaults are those of `cgps coordinator`.
#[derive(Debug, Clone)]
pub struct CoordinatorSettings {
    /// Where checkpoints live: `<data_dir>/runs/<run_id>/checkpoint.json` (default `./cgps-data`).
    pub data_dir: PathBuf,
    /// The bearer token required on client and worker calls, and sent to workers.
    pub token: Option<String>,
    /// TLS for the gRPC port.
    pub tls: Option<ServerTlsFiles>,
    /// The CA to trust for `https://` worker URLs.
    pub worker_tls_ca: Option<PathBuf>,
    /// The deadline of one job attempt (default 600 s); past it the job is re-dispatched.
    pub job_timeout: Duration,
    /// A worker that has not heartbeated for this long is dropped (default 10 s).
    pub heartbeat_timeout: Duration,
    /// Attempts per job before the run fails (default 8).
    pub max_attempts: u32,
    /// Runs that may be pending or running at once (default 16); a submission past it is
    /// `RESOURCE_EXHAUSTED`, so that one client cannot queue unbounded work.
    pub max_active_runs: usize,
    /// The memory all pending and running runs may hold together, by their estimates
    /// (`RunConfig::memory_bytes`; default 8 GiB). A run that alone needs more is
    /// `INVALID_ARGUMENT`; one that does not fit beside the active runs, `RESOURCE_EXHAUSTED`.
    pub memory_budget_bytes: usize,
}

impl Default for CoordinatorSettings {
    fn default() -> Self {
        Self {
            data_dir: PathBuf::from("./cgps-data"),
            token: None,
            tls: None,
            worker_tls_ca: None,
            job_timeout: Duration::from_secs(600),
            heartbeat_timeout: Duration::from_secs(10),
            max_attempts: 8,
            max_active_runs: 16,
            memory_budget_bytes: 8 << 30,
        }
    }
}

impl CoordinatorSettings {
    /// The interval workers are asked to heartbeat at: a quarter of the timeout, so three
    /// heartbeats can be lost before a worker is dropped.
    pub fn heartbeat_interval(&self) -> Duration {
        (self.heartbeat_timeout / 4).max(Duration::from_millis(50))
    }
}
