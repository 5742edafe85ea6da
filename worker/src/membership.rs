//! Registration and heartbeats.
//!
//! The worker registers, then heartbeats at the interval the coordinator asks for. A
//! heartbeat answered NOT_FOUND means the coordinator restarted and lost its membership table:
//! the worker registers again. Unreachable coordinators are retried with a capped backoff, so
//! workers may start before the coordinator.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use cgps_proto::PROTOCOL_VERSION;
use cgps_proto::client::AuthChannel;
use cgps_proto::pb::{self, worker_registry_client::WorkerRegistryClient};
use tokio::sync::watch;
use tonic::Code;

use crate::error::WorkerError;
use crate::service::WorkerState;

/// Every RPC to the coordinator gets this deadline.
const CALL_TIMEOUT: Duration = Duration::from_secs(5);
/// The longest wait between two registration attempts.
const MAX_BACKOFF: Duration = Duration::from_secs(2);

/// Keeps the worker registered until `stop` turns true; a final heartbeat then tells the
/// coordinator that the worker accepts no more jobs. Returns an error only when the
/// coordinator refuses the worker for good (protocol version).
pub async fn maintain(
    mut client: WorkerRegistryClient<AuthChannel>,
    advertise_url: String,
    state: Arc<WorkerState>,
    mut stop: watch::Receiver<bool>,
) -> Result<(), WorkerError> {
    let mut backoff = Duration::from_millis(50);
    'register: loop {
        if *stop.borrow() {
            return Ok(());
        }
        let mut req = tonic::Request::new(pb::RegisterRequest {
            worker_id: state.worker_id.clone(),
            advertise_url: advertise_url.clone(),
            max_jobs: u32::try_from(state.max_jobs).unwrap_or(u32::MAX),
            protocol_version: PROTOCOL_VERSION,
        });
        req.set_timeout(CALL_TIMEOUT);
        let interval = match client.register(req).await {
            Ok(resp) => {
                let ms = resp.into_inner().heartbeat_interval_ms.clamp(50, 60_000);
                tracing::info!(worker = %state.worker_id, url = %advertise_url, "registered with the coordinator");
                backoff = Duration::from_millis(50);
                Duration::from_millis(ms)
            }
            Err(s) if s.code() == Code::FailedPrecondition => {
                return Err(WorkerError::Refused(s.message().to_string()));
            }
            Err(s) => {
                tracing::debug!(error = %s.message(), "registration failed; retrying");
                tokio::select! {
                    _ = tokio::time::sleep(backoff) => {}
                    _ = stop.changed() => {}
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
                continue 'register;
            }
        };
        loop {
            tokio::select! {
                _ = tokio::time::sleep(interval) => {}
                _ = stop.changed() => {}
            }
            let stopping = *stop.borrow();
            let mut req = tonic::Request::new(pb::HeartbeatRequest {
                worker_id: state.worker_id.clone(),
                running_jobs: u32::try_from(state.running()).unwrap_or(u32::MAX),
                accepting: !state.draining.load(Ordering::SeqCst) && !stopping,
            });
            req.set_timeout(CALL_TIMEOUT);
            match client.heartbeat(req).await {
                Ok(_) => {}
                Err(s) if s.code() == Code::NotFound => {
                    tracing::info!(
                        "coordinator does not know this worker (restarted?); registering again"
                    );
                    continue 'register;
                }
                Err(s) => tracing::debug!(error = %s.message(), "heartbeat failed"),
            }
            if stopping {
                return Ok(());
            }
        }
    }
}
