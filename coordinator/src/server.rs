//! The whole coordinator process: gRPC (client API, worker registry, health, reflection),
//! the dashboard and `/metrics`, the heartbeat reaper, and resumption of unfinished runs.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use cgps_proto::auth::ServerAuth;
use cgps_proto::client::ClientOptions;
use cgps_proto::limits::{CONNECTION_WINDOW_BYTES, MAX_FRAME_BYTES, STREAM_WINDOW_BYTES};
use cgps_proto::pb::coordinator_server::CoordinatorServer;
use cgps_proto::pb::worker_registry_server::WorkerRegistryServer;
use cgps_proto::{MAX_CLIENT_MESSAGE_BYTES, MAX_JOB_MESSAGE_BYTES, serving};
use tokio::net::TcpListener;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Server;

use crate::api::{CoordinatorApi, RegistryApi};
use crate::dashboard::{self, Dashboard};
use crate::driver::DriverContext;
use crate::error::CoordinatorError;
use crate::metrics::Metrics;
use crate::registry::RunRegistry;
use crate::scheduler::Scheduler;
use crate::settings::CoordinatorSettings;
use crate::workers::WorkerPool;

/// How long requests in flight may go on after shutdown starts: watch streams do not end on
/// their own, and clients see them end when the connection closes.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

/// Runs a coordinator on `listener` (and the dashboard and `/metrics` on `http_listener`)
/// until `shutdown` resolves. On start it resumes every unfinished run found under the data
/// dir. On shutdown
/// health turns NOT_SERVING, run drivers stop (their runs resume from their last checkpoint
/// on the next start) and in-flight calls finish.
pub async fn run_coordinator(
    settings: CoordinatorSettings,
    listener: TcpListener,
    http_listener: Option<TcpListener>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), CoordinatorError> {
    std::fs::create_dir_all(&settings.data_dir)?;
    let metrics = Arc::new(Metrics::new());
    let options = ClientOptions {
        tls: match &settings.worker_tls_ca {
            Some(ca) => Some(serving::client_tls(ca)?),
            None => None,
        },
        token: settings.token.clone(),
    };
    let pool = WorkerPool::new(options, metrics.clone());
    let scheduler = Scheduler {
        pool: pool.clone(),
        metrics: metrics.clone(),
        job_timeout: settings.job_timeout,
        max_attempts: settings.max_attempts.max(1),
    };
    let ctx = Arc::new(DriverContext {
        scheduler,
        data_dir: settings.data_dir.clone(),
        metrics: metrics.clone(),
        max_active_runs: settings.max_active_runs.max(1),
        memory_budget_bytes: settings.memory_budget_bytes,
    });
    let runs = RunRegistry::new(ctx);
    let resumed = runs.resume_all();
    tracing::info!(resumed, data_dir = %settings.data_dir.display(), "coordinator starting");

    let reaper = {
        let pool = pool.clone();
        let timeout = settings.heartbeat_timeout;
        tokio::spawn(async move {
            let mut tick = tokio::time::interval((timeout / 4).max(Duration::from_millis(50)));
            loop {
                tick.tick().await;
                pool.reap(timeout);
            }
        })
    };
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let auth = ServerAuth::new(settings.token.as_deref());
    let http_task = http_listener.map(|l| {
        let dashboard = Dashboard::new(runs.clone(), pool.clone(), metrics.clone(), auth.clone());
        let mut stop = stop_rx.clone();
        tokio::spawn(async move {
            let stopped = async move {
                let _ = stop.wait_for(|s| *s).await;
            };
            if let Err(e) = dashboard::serve(l, dashboard, stopped).await {
                tracing::error!(error = %e, "the dashboard's HTTP server stopped");
            }
        })
    });

    let (health, health_service) = serving::health().await;
    health.set_serving::<CoordinatorServer<CoordinatorApi>>().await;
    health.set_serving::<WorkerRegistryServer<RegistryApi>>().await;
    let services = ["cgps.v1.Coordinator", "cgps.v1.WorkerRegistry", "grpc.health.v1.Health"];
    let reflection_error =
        |e: serving::ReflectionError| CoordinatorError::Internal(format!("reflection: {e}"));
    let reflection = serving::reflection_v1(&services).map_err(reflection_error)?;
    let reflection_v1alpha = serving::reflection_v1alpha(&services).map_err(reflection_error)?;
    let client_api = CoordinatorServer::new(CoordinatorApi::new(runs.clone()))
        .max_decoding_message_size(MAX_CLIENT_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_JOB_MESSAGE_BYTES);
    let registry_api =
        WorkerRegistryServer::new(RegistryApi::new(pool.clone(), settings.heartbeat_interval()))
            .max_decoding_message_size(MAX_CLIENT_MESSAGE_BYTES);

    let tls = settings.tls.as_ref().map(|t| t.acceptor()).transpose()?;
    let mut builder = Server::builder()
        .tcp_nodelay(true)
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
        .max_frame_size(MAX_FRAME_BYTES);
    let runs_for_stop = runs.clone();
    let stopping = async move {
        shutdown.await;
        tracing::info!("shutting down: runs resume from their checkpoints on the next start");
        health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
        health.set_not_serving::<CoordinatorServer<CoordinatorApi>>().await;
        runs_for_stop.stop_all();
        let _ = stop_tx.send(true);
    };
    let router = builder
        .add_service(health_service)
        .add_service(reflection)
        .add_service(reflection_v1alpha)
        .add_service(InterceptedService::new(client_api, auth.clone()))
        .add_service(InterceptedService::new(registry_api, auth));
    let served = serving::serve_router(router, listener, tls, stopping, SHUTDOWN_GRACE).await;
    reaper.abort();
    runs.stop_all();
    if let Some(t) = http_task {
        t.abort();
    }
    served?;
    Ok(())
}
