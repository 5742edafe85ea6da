//! The `cgps.v1.Worker` service: one `OptimizeTrajectory` call runs one job.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use cgps_core::cgps::ValidJob;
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

/// Counts a job as running from its start until the blocking compute ends (dropped there),
/// even when the caller has gone away in between.
struct Running {
    gauge: prometheus_client::metrics::gauge::Gauge,
    seconds: prometheus_client::metrics::histogram::Histogram,
    start: Instant,
}

impl Running {
    fn start(metrics: &WorkerMetrics) -> Self {
        metrics.jobs_running.inc();
        Self {
            gauge: metrics.jobs_running.clone(),
            seconds: metrics.job_seconds.clone(),
            start: Instant::now(),
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.gauge.dec();
        self.seconds.observe(self.start.elapsed().as_secs_f64());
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
        let wire = req.job.ok_or_else(|| FieldError::new("job", "is required"))?;
        let state = self.state.clone();
        let runner = self.runner.clone();
        let spec = req.task_spec_json;
        let span = tracing::Span::current();
        let running = Running::start(&state.metrics);
        // Decoding (which checks every A_t and S_t) and the compute both run on the blocking
        // pool. The permit moves into the blocking task: if the caller gives up (deadline),
        // the job still holds its slot until the compute really ends.
        let outcome = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let _running = running;
            span.in_scope(|| {
                let job: ValidJob = wire.try_into().map_err(|e: FieldError| e.within("job"))?;
                if job.iteration != key.iteration || job.condition != key.condition as usize {
                    return Err(FieldError::new(
                        "key",
                        "iteration and condition differ from the job's",
                    ));
                }
                // The result is converted here too (its q_i and samples are shared with the
                // message, and copied into it as it is encoded).
                Ok((
                    key,
                    runner
                        .run(&spec, &job)
                        .map(|r| (r.timings.total, pb::TrajectoryResult::from(r))),
                ))
            })
        })
        .await;
        let (key, result) = match outcome {
            Ok(Ok((key, Ok(result)))) => (key, result),
            Ok(Ok((_, Err(e)))) => {
                self.state.metrics.jobs_failed.inc();
                tracing::warn!(error = %e, "job failed");
                return Err(job_error_status(&e));
            }
            Ok(Err(bad_request)) => {
                self.state.metrics.jobs_failed.inc();
                return Err(bad_request.into());
            }
            Err(join) => {
                self.state.metrics.jobs_failed.inc();
                return Err(Status::internal(format!("job panicked: {join}")));
            }
        };
        self.state.metrics.jobs_completed.inc();
        tracing::info!(seconds = result.0, "job done");
        Ok(Response::new(pb::OptimizeTrajectoryResponse {
            key: Some(key),
            result: Some(result.1),
            worker_id: self.state.worker_id.clone(),
        }))
    }
}
