//! The `cgps.v1.Worker` service: one `OptimizeTrajectory` call runs one job.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use cgps_core::cgps::TrajectoryJob;
use cgps_proto::pb::{self, worker_server::Worker};
use cgps_proto::{FieldError, core_error_status, trace_context};
use tokio::sync::Semaphore;
use tonic::{Request, Response, Status};
use tracing::Instrument;

use crate::metrics::WorkerMetrics;
use crate::runner::{JobError, JobRunner};

/// What the service, the membership loop and the drain logic share.
pub struct WorkerState {
    /// This worker's id, as registered.
    pub worker_id: String,
    /// At most this many jobs run at once.
    pub max_jobs: usize,
    /// One permit per job slot.
    pub slots: Arc<Semaphore>,
    /// Set on SIGTERM: new jobs are refused (UNAVAILABLE) so the coordinator re-dispatches them.
    pub draining: AtomicBool,
    /// The metrics.
    pub metrics: WorkerMetrics,
}

impl WorkerState {
    /// A worker with `max_jobs` slots.
    pub fn new(worker_id: String, max_jobs: usize) -> Self {
        Self {
            worker_id,
            max_jobs,
            slots: Arc::new(Semaphore::new(max_jobs)),
            draining: AtomicBool::new(false),
            metrics: WorkerMetrics::new(),
        }
    }

    /// Jobs running now.
    pub fn running(&self) -> usize {
        self.max_jobs - self.slots.available_permits()
    }
}

/// The gRPC service.
pub struct WorkerService {
    state: Arc<WorkerState>,
    runner: Arc<dyn JobRunner>,
}

impl WorkerService {
    /// A service running jobs with `runner`.
    pub fn new(state: Arc<WorkerState>, runner: Arc<dyn JobRunner>) -> Self {
        Self { state, runner }
    }
}

fn job_error_status(e: &JobError) -> Status {
    match e {
        JobError::InvalidTask(reason) => {
            Status::from(FieldError::new("task_spec_json", reason.clone()))
        }
        JobError::Mismatch { field, reason } => {
            Status::from(FieldError::new(field.clone(), reason.clone()))
        }
        JobError::Compute(core) => core_error_status("job", core),
    }
}

#[tonic::async_trait]
impl Worker for WorkerService {
    async fn optimize_trajectory(
        &self,
        request: Request<pb::OptimizeTrajectoryRequest>,
    ) -> Result<Response<pb::OptimizeTrajectoryResponse>, Status> {
        let key = request.get_ref().key.clone().unwrap_or_default();
        let span = tracing::info_span!(
            "job",
            otel.kind = "server",
            run = %key.run_id,
            iteration = key.iteration,
            condition = key.condition,
            attempt = key.attempt,
            worker = %self.state.worker_id,
        );
        trace_context::set_remote_parent(&span, request.metadata());
        self.run(request.into_inner()).instrument(span).await
    }
}

impl WorkerService {
    async fn run(
        &self,
        req: pb::OptimizeTrajectoryRequest,
    ) -> Result<Response<pb::OptimizeTrajectoryResponse>, Status> {
        if self.state.draining.load(Ordering::SeqCst) {
            return Err(Status::unavailable("worker is draining; send the job elsewhere"));
        }
        let Ok(permit) = self.state.slots.clone().try_acquire_owned() else {
            return Err(Status::resource_exhausted(format!(
                "worker is running its {} jobs",
                self.state.max_jobs
            )));
        };
        let key = req.key.ok_or_else(|| FieldError::new("key", "is required"))?;
        let job: TrajectoryJob = req
            .job
            .ok_or_else(|| FieldError::new("job", "is required"))?
            .try_into()
            .map_err(|e: FieldError| e.within("job"))?;
        if job.iteration != key.iteration || job.condition != key.condition as usize {
            return Err(
                FieldError::new("key", "iteration and condition differ from the job's").into()
            );
        }
        let state = self.state.clone();
        let runner = self.runner.clone();
        let spec = req.task_spec_json;
        let span = tracing::Span::current();
        state.metrics.jobs_running.inc();
        let start = Instant::now();
        // The permit moves into the blocking task: if the caller gives up (deadline), the job
        // still holds its slot until the compute really ends.
        let outcome = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            span.in_scope(|| runner.run(&spec, &job))
        })
        .await;
        self.state.metrics.jobs_running.dec();
        self.state.metrics.job_seconds.observe(start.elapsed().as_secs_f64());
        let result = match outcome {
            Ok(Ok(result)) => result,
            Ok(Err(e)) => {
                self.state.metrics.jobs_failed.inc();
                tracing::warn!(error = %e, "job failed");
                return Err(job_error_status(&e));
            }
            Err(join) => {
                self.state.metrics.jobs_failed.inc();
                return Err(Status::internal(format!("job panicked: {join}")));
            }
        };
        self.state.metrics.jobs_completed.inc();
        tracing::debug!(seconds = result.timings.total, "job done");
        Ok(Response::new(pb::OptimizeTrajectoryResponse {
            key: Some(key),
            result: Some((&result).into()),
            worker_id: self.state.worker_id.clone(),
        }))
    }
}
