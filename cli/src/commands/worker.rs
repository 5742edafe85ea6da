//! `cgps worker`: a worker service.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use cgps_proto::serving::{self, ServerTlsFiles};
use cgps_worker::{SimRunner, WorkerSettings, run_worker};

use crate::connect::server_token;
use crate::telemetry::{self, LogFormat};

/// Run a worker: it registers with the coordinator and runs trajectory jobs (Algorithm 2 on
/// one condition each), at most --max-jobs at a time. SIGTERM drains it: no new jobs, running
/// ones finish, then it exits.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The coordinator's gRPC URL.
    #[arg(long, env = "CGPS_COORDINATOR")]
    pub coordinator: String,
    /// gRPC address of the worker service.
    #[arg(long, default_value = "0.0.0.0:50052")]
    pub listen: SocketAddr,
    /// The URL the coordinator reaches this worker at (default http://<hostname>:<listen port>,
    /// https:// with --tls-cert).
    #[arg(long, env = "CGPS_ADVERTISE")]
    pub advertise: Option<String>,
    /// Prometheus `/metrics` address.
    #[arg(long, default_value = "0.0.0.0:9101")]
    pub metrics_listen: SocketAddr,
    /// Jobs run at once (default: the number of cores).
    #[arg(long)]
    pub max_jobs: Option<usize>,
    /// A file holding the bearer token (else CGPS_AUTH_TOKEN). One of a token and --no-auth
    /// is required.
    #[arg(long)]
    pub auth_token_file: Option<PathBuf>,
    /// Serve and register without authentication: anyone who reaches the worker's port can
    /// send it jobs (a warning is logged at start). For a trusted network only.
    #[arg(long)]
    pub no_auth: bool,
    /// PEM CA to trust for an https:// coordinator URL.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// PEM certificate chain: serve the worker's gRPC port over TLS (the coordinator trusts
    /// its CA with --worker-tls-ca).
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Log line format.
    #[arg(long, env = "CGPS_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Seconds a draining worker waits for its running jobs before it exits.
    #[arg(long, default_value_t = 60.0)]
    pub drain_timeout: f64,
}

/// The machine's host name (for ids and the default advertise URL).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".to_string())
}

/// The default job slots: the number of cores.
pub fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// Runs the worker until SIGTERM, then drains.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let telemetry = telemetry::init(args.log_format, "cgps-worker", "info")?;
    anyhow::ensure!(
        args.drain_timeout.is_finite() && args.drain_timeout >= 0.0,
        "--drain-timeout must be >= 0"
    );
    let listener = serving::bind(args.listen).await?;
    let port = listener.local_addr()?.port();
    let host = hostname();
    let tls = match (args.tls_cert, args.tls_key) {
        (Some(cert), Some(key)) => Some(ServerTlsFiles { cert, key, client_ca: None }),
        _ => None,
    };
    let scheme = if tls.is_some() { "https" } else { "http" };
    let settings = WorkerSettings {
        worker_id: format!("{host}-{}", std::process::id()),
        coordinator_url: args.coordinator,
        advertise_url: args.advertise.unwrap_or_else(|| format!("{scheme}://{host}:{port}")),
        max_jobs: args.max_jobs.unwrap_or_else(cores).max(1),
        token: server_token(
            &args.auth_token_file,
            args.no_auth,
            "anyone who reaches this port can send the worker jobs",
        )?,
        tls_ca: args.tls_ca,
        tls,
        drain_timeout: Duration::from_secs_f64(args.drain_timeout),
    };
    let metrics = serving::bind(args.metrics_listen).await?;
    tracing::info!(grpc = %listener.local_addr()?, metrics = %metrics.local_addr()?, advertise = %settings.advertise_url,
        max_jobs = settings.max_jobs, "worker listening");
    let result = run_worker(
        settings,
        listener,
        Some(metrics),
        Arc::new(SimRunner::new()),
        crate::shutdown::signal(),
    )
    .await;
    telemetry.shutdown().await;
    result?;
    Ok(ExitCode::SUCCESS)
}
