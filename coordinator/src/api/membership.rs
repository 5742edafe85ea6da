//! `cgps.v1.WorkerRegistry`.

use std::sync::Arc;
use std::time::Duration;

use cgps_proto::PROTOCOL_VERSION;
use cgps_proto::pb::{self, worker_registry_server::WorkerRegistry};
use cgps_proto::status::invalid_argument;
use tonic::{Request, Response, Status};

use crate::workers::WorkerPool;

/// How long a registering worker's advertised address has to answer its health check.
const PROBE_TIMEOUT: Duration = Duration::from_secs(5);

/// The membership API.
pub struct RegistryApi {
    pool: Arc<WorkerPool>,
    heartbeat_interval: Duration,
}

impl RegistryApi {
    /// The API over `pool`, asking workers to heartbeat every `heartbeat_interval`.
    pub fn new(pool: Arc<WorkerPool>, heartbeat_interval: Duration) -> Self {
        Self { pool, heartbeat_interval }
    }
}

#[tonic::async_trait]
impl WorkerRegistry for RegistryApi {
    #[tracing::instrument(skip_all, fields(worker = %request.get_ref().worker_id))]
    async fn register(
        &self,
        request: Request<pb::RegisterRequest>,
    ) -> Result<Response<pb::RegisterResponse>, Status> {
        let peer = request.remote_addr().map_or_else(|| "unknown".into(), |a| a.to_string());
        let pb::RegisterRequest { worker_id, advertise_url, max_jobs, protocol_version } =
            request.into_inner();
        if protocol_version != PROTOCOL_VERSION {
            let reason = format!(
                "worker speaks protocol {protocol_version}, this coordinator speaks {PROTOCOL_VERSION}"
            );
            tracing::warn!(%peer, worker = %worker_id, %reason, "refused a worker's registration");
            return Err(Status::failed_precondition(reason));
        }
        if worker_id.is_empty() || worker_id.len() > 256 {
            return Err(invalid_argument("worker_id", "must be 1-256 characters"));
        }
        if max_jobs == 0 {
            return Err(invalid_argument("max_jobs", "must be at least 1"));
        }
        if !(advertise_url.starts_with("http://") || advertise_url.starts_with("https://")) {
            return Err(invalid_argument("advertise_url", "must be an http:// or https:// URL"));
        }
        if let Err(reason) = self.pool.probe(&advertise_url, PROBE_TIMEOUT).await {
            tracing::warn!(%peer, worker = %worker_id, %reason, "refused a worker's registration");
            // UNAVAILABLE, not FAILED_PRECONDITION: a worker retries it (with backoff, logging
            // the reason), so a transient failure of the check does not end a good worker.
            return Err(Status::unavailable(format!(
                "the advertised address does not answer as a worker: {reason}"
            )));
        }
        self.pool
            .register(&worker_id, &advertise_url, max_jobs as usize)
            .map_err(|reason| invalid_argument("advertise_url", &reason))?;
        Ok(Response::new(pb::RegisterResponse {
            heartbeat_interval_ms: self.heartbeat_interval.as_millis() as u64,
            protocol_version: PROTOCOL_VERSION,
        }))
    }

    async fn heartbeat(
        &self,
        request: Request<pb::HeartbeatRequest>,
    ) -> Result<Response<pb::HeartbeatResponse>, Status> {
        let req = request.into_inner();
        if self.pool.heartbeat(&req.worker_id, req.accepting, req.running_jobs as usize) {
            Ok(Response::new(pb::HeartbeatResponse {}))
        } else {
            Err(Status::not_found(format!("unknown worker {:?}: register again", req.worker_id)))
        }
    }
}
