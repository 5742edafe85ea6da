//! `cgps.v1.Coordinator`.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use cgps_proto::limits::MAX_CONFIG_BYTES;
use cgps_proto::pb::{self, coordinator_server::Coordinator};
use cgps_proto::status::invalid_argument;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status};

use crate::events::now_ms;
use crate::registry::{RunRegistry, SubmitError};
use crate::run::RunHandle;
use crate::run_config::RunConfig;

/// The client API.
pub struct CoordinatorApi {
    runs: Arc<RunRegistry>,
    next_id: AtomicU64,
}

impl CoordinatorApi {
    /// The API over `runs`.
    pub fn new(runs: Arc<RunRegistry>) -> Self {
        Self { runs, next_id: AtomicU64::new(0) }
    }

    /// The run `run_id` names: `INVALID_ARGUMENT` for an id no run can have, `NOT_FOUND` for
    /// a valid id of no run.
    fn run(&self, run_id: &str) -> Result<Arc<RunHandle>, Status> {
        check_run_id(run_id)?;
        self.runs.get(run_id).ok_or_else(|| Status::not_found(format!("no run with id {run_id:?}")))
    }
}

/// How long `CancelRun` (and the dashboard's cancel) waits for the run to stop before it
/// answers.
pub const CANCEL_REPLY_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

/// Checks a client-chosen run id: 1–64 characters of `[A-Za-z0-9._-]`, not starting with a
/// dot (ids name directories under the data dir).
pub fn check_run_id(id: &str) -> Result<(), Status> {
    let ok = !id.is_empty()
        && id.len() <= 64
        && !id.starts_with('.')
        && id.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(invalid_argument(
            "run_id",
            "must be 1-64 characters of [A-Za-z0-9._-], not starting with '.'",
        ))
    }
}

#[tonic::async_trait]
impl Coordinator for CoordinatorApi {
    #[tracing::instrument(skip_all, fields(run = %request.get_ref().run_id))]
    async fn submit_run(
        &self,
        request: Request<pb::SubmitRunRequest>,
    ) -> Result<Response<pb::SubmitRunResponse>, Status> {
        let pb::SubmitRunRequest { run_id, config_toml } = request.into_inner();
        let run_id = if run_id.is_empty() {
            format!("run-{}-{}", now_ms(), self.next_id.fetch_add(1, Ordering::Relaxed))
        } else {
            check_run_id(&run_id)?;
            run_id
        };
        if config_toml.len() > MAX_CONFIG_BYTES {
            return Err(invalid_argument(
                "config_toml",
                &format!("{} bytes, more than the limit of {MAX_CONFIG_BYTES}", config_toml.len()),
            ));
        }
        let config =
            RunConfig::parse(&config_toml).map_err(|e| invalid_argument(&e.field, &e.reason))?;
        match self.runs.submit(run_id, config).await {
            Ok((run, created)) => {
                Ok(Response::new(pb::SubmitRunResponse { run: Some(run.to_pb()), created }))
            }
            Err(SubmitError::Conflict(id)) => {
                Err(Status::already_exists(format!("run {id} exists with a different config")))
            }
            Err(SubmitError::Storage(e)) => Err(Status::internal(e.to_string())),
            Err(e @ (SubmitError::Full(_) | SubmitError::OverBudget(..))) => {
                Err(Status::resource_exhausted(e.to_string()))
            }
            Err(e @ SubmitError::TooLarge(..)) => {
                Err(invalid_argument("config.task.horizon", &e.to_string()))
            }
        }
    }

    #[tracing::instrument(skip_all, fields(run = %request.get_ref().run_id))]
    async fn get_run(
        &self,
        request: Request<pb::GetRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        Ok(Response::new(self.run(&request.get_ref().run_id)?.to_pb()))
    }

    #[tracing::instrument(skip_all)]
    async fn list_runs(
        &self,
        _request: Request<pb::ListRunsRequest>,
    ) -> Result<Response<pb::ListRunsResponse>, Status> {
        Ok(Response::new(pb::ListRunsResponse {
            runs: self.runs.list().iter().map(|r| r.to_pb()).collect(),
        }))
    }

    type WatchRunStream =
        std::pin::Pin<Box<dyn Stream<Item = Result<pb::RunEvent, Status>> + Send + 'static>>;

    #[tracing::instrument(skip_all, fields(run = %request.get_ref().run_id))]
    async fn watch_run(
        &self,
        request: Request<pb::WatchRunRequest>,
    ) -> Result<Response<Self::WatchRunStream>, Status> {
        let pb::WatchRunRequest { run_id, from_sequence } = request.into_inner();
        let run = self.run(&run_id)?;
        let id = run.id.clone();
        let events = run.follow(from_sequence).map(move |e| Ok(e.to_pb(&id)));
        Ok(Response::new(Box::pin(events)))
    }

    #[tracing::instrument(skip_all, fields(run = %request.get_ref().run_id))]
    async fn cancel_run(
        &self,
        request: Request<pb::CancelRunRequest>,
    ) -> Result<Response<pb::Run>, Status> {
        let run = self.run(&request.get_ref().run_id)?;
        run.cancel_and_wait(CANCEL_REPLY_WAIT).await;
        Ok(Response::new(run.to_pb()))
    }

    #[tracing::instrument(skip_all, fields(run = %request.get_ref().run_id))]
    async fn get_policy(
        &self,
        request: Request<pb::GetPolicyRequest>,
    ) -> Result<Response<pb::GetPolicyResponse>, Status> {
        let run = self.run(&request.get_ref().run_id)?;
        let Some((iteration, policy)) = run.policy() else {
            return Err(Status::failed_precondition(format!(
                "run {} has no policy yet (no iteration finished)",
                run.id
            )));
        };
        Ok(Response::new(pb::GetPolicyResponse {
            run_id: run.id.clone(),
            iteration,
            policy: Some((&policy).into()),
        }))
    }
}
