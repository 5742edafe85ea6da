//! `cgps coordinator`: the coordinator service.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use cgps_coordinator::{CoordinatorSettings, run_coordinator};
use cgps_proto::serving::{self, ServerTlsFiles};

use crate::connect::server_token;
use crate::telemetry::{self, LogFormat};

/// Run the coordinator: it owns every run (θ, λ, q_i), dispatches trajectory jobs to the
/// registered workers, checkpoints after every iteration and resumes unfinished runs on start.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// gRPC address (client API, worker registry, health, reflection).
    #[arg(long, default_value = "0.0.0.0:50051")]
    pub listen: SocketAddr,
    /// HTTP address of the web dashboard (at /) and Prometheus `/metrics`. Loopback only by
    /// default; give an outside address (e.g. 0.0.0.0:9100 for a scraper) to open it further.
    /// The dashboard's data and actions need the token when one is set; /metrics never does.
    #[arg(long, visible_alias = "dashboard-listen", default_value = "127.0.0.1:9100")]
    pub metrics_listen: SocketAddr,
    /// Where checkpoints live.
    #[arg(long, env = "CGPS_DATA_DIR", default_value = "./cgps-data")]
    pub data_dir: PathBuf,
    /// A file holding the bearer token clients and workers must send (else CGPS_AUTH_TOKEN).
    /// One of a token and --no-auth is required.
    #[arg(long)]
    pub auth_token_file: Option<PathBuf>,
    /// Serve without authentication: any client that reaches the port can submit and cancel
    /// runs and register workers (a warning is logged at start). For a trusted network only.
    #[arg(long)]
    pub no_auth: bool,
    /// PEM certificate for TLS on the gRPC port.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// PEM private key for TLS.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// PEM CA that client certificates must chain to (mutual TLS).
    #[arg(long, requires = "tls_cert")]
    pub tls_client_ca: Option<PathBuf>,
    /// PEM CA to trust for https:// worker URLs.
    #[arg(long)]
    pub worker_tls_ca: Option<PathBuf>,
    /// Log line format.
    #[arg(long, env = "CGPS_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Deadline of one job attempt, seconds; past it the job goes to another worker.
    #[arg(long, default_value_t = 600.0)]
    pub job_timeout: f64,
    /// A worker silent for this many seconds is dropped.
    #[arg(long, default_value_t = 10.0)]
    pub heartbeat_timeout: f64,
    /// Runs that may be pending or running at once; past it, SubmitRun is RESOURCE_EXHAUSTED.
    #[arg(long, default_value_t = 16)]
    pub max_active_runs: usize,
    /// The memory, GiB, that all pending and running runs may hold together, by the estimate
    /// docs/service.md gives ("Admission"); a run that needs more alone is INVALID_ARGUMENT,
    /// one that does not fit beside the others RESOURCE_EXHAUSTED.
    #[arg(long, default_value_t = 8.0)]
    pub memory_budget_gib: f64,
}

fn seconds(flag: &str, v: f64) -> anyhow::Result<Duration> {
    anyhow::ensure!(
        v.is_finite() && v > 0.0,
        "{flag} must be a positive number of seconds, got {v}"
    );
    Ok(Duration::from_secs_f64(v))
}

/// Runs the coordinator until SIGTERM.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let telemetry = telemetry::init(args.log_format, "cgps-coordinator", "info")?;
    let settings = CoordinatorSettings {
        data_dir: args.data_dir,
        token: server_token(
            &args.auth_token_file,
            args.no_auth,
            "any client that reaches this port can submit and cancel runs and register workers",
        )?,
        tls: match (args.tls_cert, args.tls_key) {
            (Some(cert), Some(key)) => {
                Some(ServerTlsFiles { cert, key, client_ca: args.tls_client_ca })
            }
            _ => None,
        },
        worker_tls_ca: args.worker_tls_ca,
        job_timeout: seconds("--job-timeout", args.job_timeout)?,
        heartbeat_timeout: seconds("--heartbeat-timeout", args.heartbeat_timeout)?,
        max_active_runs: {
            anyhow::ensure!(args.max_active_runs >= 1, "--max-active-runs must be at least 1");
            args.max_active_runs
        },
        memory_budget_bytes: {
            let gib = args.memory_budget_gib;
            anyhow::ensure!(
                gib.is_finite() && gib > 0.0 && gib <= 1e6,
                "--memory-budget-gib must be in (0, 1e6], got {gib}"
            );
            (gib * (1u64 << 30) as f64) as usize
        },
        ..CoordinatorSettings::default()
    };
    let listener = serving::bind(args.listen).await?;
    let metrics = serving::bind(args.metrics_listen).await?;
    tracing::info!(grpc = %listener.local_addr()?, metrics = %metrics.local_addr()?, dashboard = %format!("http://{}/", metrics.local_addr()?), "coordinator listening");
    let result =
        run_coordinator(settings, listener, Some(metrics), crate::shutdown::signal()).await;
    telemetry.shutdown().await;
    result?;
    Ok(ExitCode::SUCCESS)
}
