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
    // The code of the last failed registration: a new kind of failure is a warning, its
    // repetitions (a coordinator not up yet, retried with backoff) are debug lines.
    let mut last_failure = None;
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
                last_failure = None;
                Duration::from_millis(ms)
            }
            Err(s) if s.code() == Code::FailedPrecondition => {
                return Err(WorkerError::Refused(s.message().to_string()));
            }
            Err(s) => {
                let reason = describe(&s);
                if last_failure != Some(s.code()) {
                    tracing::warn!(code = ?s.code(), %reason, "registration failed; retrying");
                } else {
                    tracing::debug!(code = ?s.code(), %reason, "registration failed; retrying");
                }
                last_failure = Some(s.code());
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

/// A failed call's message with its causes (a TLS handshake error sits in the transport
/// error's sources, not in the status message), and what to check for a refused token.
fn describe(s: &tonic::Status) -> String {
    let mut text = s.message().to_string();
    let mut source = std::error::Error::source(s);
    while let Some(e) = source {
        text.push_str(": ");
        text.push_str(&e.to_string());
        source = e.source();
    }
    if s.code() == Code::Unauthenticated {
        text.push_str(" (the coordinator refused this worker's token: check --auth-token-file or CGPS_AUTH_TOKEN)");
    }
    text
}
