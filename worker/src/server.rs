//! The whole worker process: gRPC server, membership loop, metrics endpoint and draining.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use cgps_proto::auth::ServerAuth;
use cgps_proto::client::{self, ClientOptions};
use cgps_proto::limits::{CONNECTION_WINDOW_BYTES, MAX_FRAME_BYTES, STREAM_WINDOW_BYTES};
use cgps_proto::pb::worker_server::WorkerServer;
use cgps_proto::serving::ServerTlsFiles;
use cgps_proto::{MAX_JOB_MESSAGE_BYTES, serving};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Server;

use crate::error::WorkerError;
use crate::membership;
use crate::runner::JobRunner;
use crate::service::{WorkerService, WorkerState};

/// How long, once the running jobs are done, their responses may take to reach the
/// coordinator before shutdown closes the connections: a coordinator cut off by the network
/// never acknowledges them.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(5);

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerSettings {
    /// The worker's id (unique per process, e.g. hostname and pid).
    pub worker_id: String,
    /// The coordinator's URL, e.g. `http://coordinator:50051`.
    pub coordinator_url: String,
    /// The URL the coordinator reaches this worker at.
    pub advertise_url: String,
    /// Jobs run at once (default: the number of cores).
    pub max_jobs: usize,
    /// The bearer token required on incoming calls and sent on outgoing ones.
    pub token: Option<String>,
    /// The CA to trust when the coordinator URL is `https://`.
    pub tls_ca: Option<PathBuf>,
    /// TLS for this worker's own gRPC port (the coordinator then calls an `https://` advertise
    /// URL and trusts the issuing CA with `--worker-tls-ca`); `None` serves plain text.
    pub tls: Option<ServerTlsFiles>,
    /// How long a draining worker waits for its running jobs before it exits anyway (their
    /// calls then fail and the coordinator re-dispatches them).
    pub drain_timeout: Duration,
}

/// Runs a worker on `listener` (and `/metrics` on `metrics_listener`) until `shutdown`
/// resolves, then drains: health turns NOT_SERVING, new jobs are refused with UNAVAILABLE (the
/// coordinator sends them elsewhere), a last heartbeat says the worker accepts no more jobs,
/// running jobs finish (up to `drain_timeout`), and the function returns.
pub async fn run_worker(
    settings: WorkerSettings,
    listener: TcpListener,
    metrics_listener: Option<TcpListener>,
    runner: Arc<dyn JobRunner>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), WorkerError> {
    let state = Arc::new(WorkerState::new(settings.worker_id.clone(), settings.max_jobs.max(1)));
    let options = ClientOptions {
        // The worker's own certificate, when it has one, is also its client certificate
        // toward the coordinator, for a coordinator that requires one (mutual TLS).
        tls: match &settings.tls_ca {
            Some(ca) => Some(serving::client_tls_with_identity(
                ca,
                settings.tls.as_ref().map(|t| (t.cert.as_path(), t.key.as_path())),
            )?),
            None => None,
        },
        token: settings.token.clone(),
    };
    let channel = client::lazy_channel(&settings.coordinator_url, &options)
        .map_err(|reason| WorkerError::Setting { name: "--coordinator".into(), reason })?;

    let (stop_tx, stop_rx) = watch::channel(false);
    // A refusal for good (a protocol version mismatch) stops the worker: it could never
    // receive a job.
    let (refused_tx, mut refused_rx) = tokio::sync::oneshot::channel::<WorkerError>();
    let membership = tokio::spawn({
        let maintain = membership::maintain(
            client::registry(channel),
            settings.advertise_url.clone(),
            state.clone(),
            stop_rx.clone(),
        );
        async move {
            if let Err(e) = maintain.await {
                tracing::error!(error = %e, "the coordinator refused this worker; stopping");
                let _ = refused_tx.send(e);
            }
        }
    });
    let refusal = std::sync::Arc::new(std::sync::Mutex::new(None));

    let metrics_task = metrics_listener.map(|l| {
        let state = state.clone();
        let mut stop = stop_rx.clone();
        tokio::spawn(serving::serve_metrics(
            l,
            Arc::new(move || state.metrics.render()),
            async move {
                let _ = stop.wait_for(|s| *s).await;
            },
        ))
    });

    let (health, health_service) = serving::health().await;
    health.set_serving::<WorkerServer<WorkerService>>().await;
    let services = ["cgps.v1.Worker", "grpc.health.v1.Health"];
    let reflection_error = |e: serving::ReflectionError| WorkerError::Setting {
        name: "reflection".into(),
        reason: e.to_string(),
    };
    let reflection = serving::reflection_v1(&services).map_err(reflection_error)?;
    let reflection_v1alpha = serving::reflection_v1alpha(&services).map_err(reflection_error)?;
    let worker = WorkerServer::new(WorkerService::new(state.clone(), runner))
        .max_decoding_message_size(MAX_JOB_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_JOB_MESSAGE_BYTES);

    let drain_state = state.clone();
    let drain_timeout = settings.drain_timeout;
    let refusal_slot = refusal.clone();
    let drained = async move {
        tokio::select! {
            _ = shutdown => {}
            refused = &mut refused_rx => {
                if let Ok(e) = refused {
                    *refusal_slot.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                }
            }
        }
        tracing::info!(
            running = drain_state.running(),
            "draining: refusing new jobs, finishing running ones"
        );
        drain_state.draining.store(true, Ordering::SeqCst);
        health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
        health.set_not_serving::<WorkerServer<WorkerService>>().await;
        // The membership loop sends a last heartbeat with `accepting = false` and ends.
        let _ = stop_tx.send(true);
        let deadline = Instant::now() + drain_timeout;
        while drain_state.running() > 0 && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };

    let tls = settings.tls.as_ref().map(|t| t.acceptor()).transpose().map_err(|e| {
        WorkerError::Setting { name: "--tls-cert/--tls-key".into(), reason: e.to_string() }
    })?;
    let mut builder = Server::builder()
        .tcp_nodelay(true)
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
        .max_frame_size(MAX_FRAME_BYTES);
    let router = builder
        .add_service(health_service)
        .add_service(reflection)
        .add_service(reflection_v1alpha)
        .add_service(InterceptedService::new(worker, ServerAuth::new(settings.token.as_deref())));
    serving::serve_router(router, listener, tls, drained, SHUTDOWN_GRACE).await?;

    let _ = tokio::time::timeout(Duration::from_secs(5), membership).await;
    if let Some(t) = metrics_task {
        t.abort();
    }
    match refusal.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
