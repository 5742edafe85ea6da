//! One iteration's jobs → workers: every attempt has a deadline, a lost or slow worker's job
//! is re-dispatched with the next attempt number, an application error fails the run at once,
//! and only the first good result per condition is kept.
//!
//! Retrying is safe because a job is deterministic in `(seed, iteration, condition)`: any
//! attempt on any worker returns bitwise the same result.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use cgps_core::cgps::{TrajectoryJob, TrajectoryResult, ValidJob};
use cgps_proto::pb;
use futures::stream::{FuturesUnordered, StreamExt};
use tokio::sync::watch;
use tonic::Code;
use tracing::Instrument;

use crate::error::CoordinatorError;
use crate::jobs::{JobBoard, JobState, StopUnfinished};
use crate::metrics::Metrics;
use crate::workers::{Lease, WorkerPool};

/// What the scheduler needs besides the jobs.
#[derive(Clone)]
pub struct Scheduler {
    /// The workers.
    pub pool: Arc<WorkerPool>,
    /// The metrics.
    pub metrics: Arc<Metrics>,
    /// Deadline of one attempt.
    pub job_timeout: Duration,
    /// Attempts per job before the run fails.
    pub max_attempts: u32,
}

/// How an attempt ended.
enum Outcome {
    Done(Box<TrajectoryResult>),
    /// Worth another attempt (lost worker, deadline, refusal, malformed answer).
    Retry(String),
    /// Not worth another attempt: the run fails.
    Fatal(String),
}

/// Whether a failed call is the job's deadline passing: `DEADLINE_EXCEEDED` from the worker,
/// or the client's own `grpc-timeout` timer, which tonic reports as `CANCELLED` with the
/// message of its `TimeoutExpired` error.
fn is_deadline(status: &tonic::Status) -> bool {
    match status.code() {
        Code::DeadlineExceeded => true,
        Code::Cancelled => status.message() == tonic::TimeoutExpired(()).to_string(),
        _ => false,
    }
}

/// Whether a worker's status means the job itself is bad (no retry can help). `UNIMPLEMENTED`
/// is not among them: a worker serves `OptimizeTrajectory`, so that answer means the address
/// is not a worker of this protocol (a mistaken or hostile registration), and the worker is
/// dropped and the job sent elsewhere.
fn is_application_error(code: Code) -> bool {
    matches!(code, Code::InvalidArgument | Code::FailedPrecondition | Code::OutOfRange)
}

impl Scheduler {
    /// Runs every job to a result, in any order, and returns the results sorted by condition.
    ///
    /// Waits for workers when none is free. Returns early with `Cancelled` when `cancel`
    /// turns true, or `JobFailed` on an application error or when a job runs out of attempts.
    /// `board` shows where each job stands meanwhile.
    pub async fn run_jobs(
        &self,
        run_id: &str,
        task_spec_json: &Arc<String>,
        jobs: Vec<ValidJob>,
        cancel: &mut watch::Receiver<bool>,
        board: &JobBoard,
    ) -> Result<Vec<TrajectoryResult>, CoordinatorError> {
        if let Some(first) = jobs.first() {
            board.start(first.iteration, jobs.iter().map(|j| j.condition));
        }
        // However this returns (or its future is dropped), no job is left showing as queued or
        // running; after a full round every job is done and this changes nothing.
        let _stop = StopUnfinished(board);
        let jobs: Vec<Arc<ValidJob>> = jobs.into_iter().map(Arc::new).collect();
        let mut results: Vec<Option<TrajectoryResult>> = vec![None; jobs.len()];
        let mut remaining = jobs.len();
        let mut queue: VecDeque<(usize, u32)> = (0..jobs.len()).map(|i| (i, 0)).collect();
        let mut slots = self.pool.subscribe();
        // Declared before `in_flight`, so dropped after it: the run keeps its place until its
        // leases are given back.
        let demand = self.pool.demand(run_id);
        let mut in_flight = FuturesUnordered::new();

        while remaining > 0 {
            slots.borrow_and_update();
            demand.set_waiting(queue.len());
            while let Some(&(idx, attempt)) = queue.front() {
                let Some(lease) = demand.try_acquire() else { break };
                queue.pop_front();
                board.set(idx, attempt, Some(&lease.worker_id), JobState::Running);
                let worker = lease.worker_id.clone();
                in_flight.push(
                    self.attempt(lease, run_id, task_spec_json.clone(), jobs[idx].clone(), attempt)
                        .map_idx(idx, attempt, worker),
                );
            }
            tokio::select! {
                Some((idx, attempt, worker, outcome)) = in_flight.next(), if !in_flight.is_empty() => {
                    let job = &jobs[idx];
                    self.pool.tally(&worker, matches!(outcome, Outcome::Done(_)));
                    match outcome {
                        Outcome::Done(result) if results[idx].is_some() => {
                            self.metrics.results_dropped.inc();
                            tracing::debug!(condition = result.condition, attempt, "late duplicate result dropped");
                        }
                        Outcome::Done(result) if result.iteration != job.iteration || result.condition != job.condition => {
                            // A result for another key is dropped, and the job still needs one.
                            self.metrics.results_dropped.inc();
                            let message = format!(
                                "result for iteration {} condition {} answered the job of iteration {} condition {}",
                                result.iteration, result.condition, job.iteration, job.condition
                            );
                            if let Some(e) = self.requeue(&mut queue, idx, attempt, job, message, board) {
                                return Err(e);
                            }
                        }
                        Outcome::Done(result) => {
                            results[idx] = Some(*result);
                            remaining -= 1;
                            board.set(idx, attempt, None, JobState::Done);
                        }
                        Outcome::Retry(message) => {
                            if results[idx].is_some() {
                                continue;
                            }
                            if let Some(e) = self.requeue(&mut queue, idx, attempt, job, message, board) {
                                return Err(e);
                            }
                        }
                        Outcome::Fatal(message) => {
                            self.metrics.jobs_failed.inc();
                            board.set(idx, attempt, None, JobState::Failed);
                            return Err(CoordinatorError::JobFailed { iteration: job.iteration, condition: job.condition, message });
                        }
                    }
                }
                changed = slots.changed(), if !queue.is_empty() => {
                    if changed.is_err() {
                        return Err(CoordinatorError::ShuttingDown);
                    }
                }
                _ = cancelled(cancel) => return Err(CoordinatorError::Cancelled),
            }
        }
        Ok(results.into_iter().flatten().collect())
    }

    /// Queues the next attempt of job `idx`, or gives the run's error when the job is out of
    /// attempts.
    fn requeue(
        &self,
        queue: &mut VecDeque<(usize, u32)>,
        idx: usize,
        attempt: u32,
        job: &TrajectoryJob,
        message: String,
        board: &JobBoard,
    ) -> Option<CoordinatorError> {
        if attempt + 1 >= self.max_attempts {
            self.metrics.jobs_failed.inc();
            board.set(idx, attempt, None, JobState::Failed);
            return Some(CoordinatorError::JobFailed {
                iteration: job.iteration,
                condition: job.condition,
                message: format!("gave up after {} attempts; last: {message}", attempt + 1),
            });
        }
        tracing::warn!(condition = job.condition, attempt, %message, "job attempt failed; re-dispatching");
        self.metrics.jobs_retried.inc();
        queue.push_back((idx, attempt + 1));
        board.retry(idx, attempt + 1, &message);
        None
    }

    /// One attempt of one job on the leased worker.
    fn attempt(
        &self,
        lease: Lease,
        run_id: &str,
        task_spec_json: Arc<String>,
        job: Arc<ValidJob>,
        attempt: u32,
    ) -> impl std::future::Future<Output = Outcome> + use<> {
        let span = tracing::info_span!(
            "dispatch",
            otel.kind = "client",
            run = run_id,
            iteration = job.iteration,
            condition = job.condition,
            attempt,
            worker = %lease.worker_id,
        );
        let key = pb::JobKey {
            run_id: run_id.to_string(),
            iteration: job.iteration,
            condition: u32::try_from(job.condition).unwrap_or(u32::MAX),
            attempt,
        };
        let metrics = self.metrics.clone();
        let timeout = self.job_timeout;
        async move {
            metrics.jobs_dispatched.inc();
            let started = Instant::now();
            // Converting a job is one copy of its doubles: done here, per attempt (retries are
            // rare), since a hop to the blocking pool and back costs more than the copy on a
            // loaded machine (docs/perf/service.md).
            let wire = match pb::TrajectoryJob::try_from(&**job) {
                Ok(w) => w,
                Err(e) => return Outcome::Fatal(format!("cannot encode the job: {e}")),
            };
            let mut request = tonic::Request::new(pb::OptimizeTrajectoryRequest {
                key: Some(key),
                task_spec_json: task_spec_json.as_ref().clone(),
                job: Some(wire),
            });
            request.set_timeout(timeout);
            let mut client = lease.client.clone();
            // The gRPC deadline travels to the worker; the local timeout also covers a worker
            // that never answers at all. A worker dropped from the pool meanwhile (its link
            // cut: no heartbeats, and no reset to fail the call) is not waited for; the call is
            // dropped with it, so a late answer is never applied.
            let call = tokio::time::timeout(
                timeout + Duration::from_secs(1),
                client.optimize_trajectory(request),
            );
            let answer = tokio::select! {
                answer = call => answer,
                () = lease.lost() => {
                    return Outcome::Retry(format!(
                        "{} was dropped (missed heartbeats) while running the job",
                        lease.worker_id
                    ));
                }
            };
            match answer {
                Err(_) => {
                    Outcome::Retry(format!("no answer from {} within {timeout:?}", lease.worker_id))
                }
                Ok(Ok(response)) => {
                    let worker = lease.worker_id.clone();
                    // The worker is free again as soon as its answer is in: release the slot
                    // before decoding, so the next job overlaps with the decode.
                    drop(lease);
                    let Some(result) = response.into_inner().result else {
                        return Outcome::Retry(format!("empty result from {worker}"));
                    };
                    // Decoding checks every A_t and S_t of q_i (milliseconds for a walker).
                    let decoded = tokio::task::spawn_blocking(move || {
                        TrajectoryResult::try_from(result).map_err(|e| e.within("result"))
                    })
                    .await;
                    match decoded {
                        Ok(Ok(result)) => {
                            metrics.job_duration.observe(started.elapsed().as_secs_f64());
                            Outcome::Done(Box::new(result))
                        }
                        Ok(Err(e)) => {
                            Outcome::Retry(format!("malformed result from {worker}: {e}"))
                        }
                        Err(e) => Outcome::Retry(format!(
                            "decoding the result from {worker} panicked: {e}"
                        )),
                    }
                }
                Ok(Err(status)) => {
                    let code = status.code();
                    let message =
                        format!("{} ({code:?}) from {}", status.message(), lease.worker_id);
                    if is_application_error(code) {
                        Outcome::Fatal(message)
                    } else {
                        match code {
                            Code::Unavailable if status.message().contains("draining") => {
                                lease.mark_not_accepting()
                            }
                            // The job's deadline passed: the worker is slow, not lost (a dead
                            // one fails the call at once, or stops heartbeating).
                            _ if is_deadline(&status) => {}
                            // Busy with jobs this pool did not lease (a previous coordinator's
                            // jobs still running after a restart): wait for its heartbeat to
                            // report a free slot instead of re-dispatching at once.
                            Code::ResourceExhausted => lease.mark_full(),
                            // A reset connection, a refused connect, an unauthenticated worker:
                            // drop it until it registers again.
                            _ => lease.mark_lost(),
                        }
                        Outcome::Retry(message)
                    }
                }
            }
        }
        .instrument(span)
    }
}

/// Resolves when `cancel` turns true; never, when its sender is gone (nobody can cancel).
async fn cancelled(cancel: &mut watch::Receiver<bool>) {
    if cancel.wait_for(|c| *c).await.is_err() {
        std::future::pending::<()>().await;
    }
}

/// Tags an attempt's outcome with its job index, attempt number and worker.
trait MapIdx: std::future::Future<Output = Outcome> + Sized {
    fn map_idx(
        self,
        idx: usize,
        attempt: u32,
        worker: String,
    ) -> impl std::future::Future<Output = (usize, u32, String, Outcome)> {
        async move { (idx, attempt, worker, self.await) }
    }
}

impl<F: std::future::Future<Output = Outcome>> MapIdx for F {}
