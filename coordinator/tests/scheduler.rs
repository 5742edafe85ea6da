//! The scheduler against real worker servers on 127.0.0.1 whose job runner is chosen per test:
//! an application error fails the run after one attempt (no retry), a result for the wrong
//! key is dropped and the job re-dispatched until it runs out of attempts, a good runner's
//! results come back one per condition, sorted, and a worker still busy with a dead
//! coordinator's job is waited for rather than spun through the job's attempts; an address
//! that is not a worker (`UNIMPLEMENTED`) is dropped and its job runs on a real one; a job
//! past its deadline is retried without dropping its (slow, not lost) worker.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use cgps_coordinator::CoordinatorError;
use cgps_coordinator::jobs::{JobBoard, JobState};
use cgps_coordinator::metrics::Metrics;
use cgps_coordinator::scheduler::Scheduler;
use cgps_coordinator::workers::WorkerPool;
use cgps_core::cgps::{
    JobTimings, JobWork, Objective, OptimizeWork, TrajectoryJob, TrajectoryResult, ValidJob,
};
use cgps_proto::client::ClientOptions;
use cgps_proto::pb;
use cgps_testkit::trajectories::smooth_q;
use cgps_worker::{JobError, JobRunner, WorkerSettings, run_worker};
use nalgebra::DMatrix;

/// What the test runner answers.
#[derive(Clone, Copy)]
enum Answer {
    Echo,
    InvalidTask,
    WrongIteration,
    /// Echo after a sleep of [`SLOW`].
    Slow,
}

/// The compute time of [`Answer::Slow`].
const SLOW: Duration = Duration::from_millis(800);

struct TestRunner {
    answer: Answer,
    calls: AtomicUsize,
    /// Jobs inside `run` now (what a worker's heartbeat reports).
    running: AtomicUsize,
}

impl JobRunner for TestRunner {
    fn run(&self, _spec: &str, job: &ValidJob) -> Result<TrajectoryResult, JobError> {
        self.calls.fetch_add(1, Ordering::SeqCst);
        let iteration = match self.answer {
            Answer::InvalidTask => return Err(JobError::InvalidTask("no such robot".into())),
            Answer::WrongIteration => job.iteration + 1,
            Answer::Echo => job.iteration,
            Answer::Slow => {
                self.running.fetch_add(1, Ordering::SeqCst);
                std::thread::sleep(SLOW);
                self.running.fetch_sub(1, Ordering::SeqCst);
                job.iteration
            }
        };
        Ok(TrajectoryResult {
            iteration,
            condition: job.condition,
            q: job.q.clone(),
            samples: job
                .q
                .x_hat()
                .iter()
                .map(|x| DMatrix::from_columns(&[x.clone(), x.clone()]))
                .collect(),
            rollouts: Vec::new(),
            rollout_draws: Vec::new(),
            nominal_cost: job.condition as f64,
            report: None,
            timings: JobTimings::default(),
        })
    }
}

fn job(condition: usize) -> ValidJob {
    let q = smooth_q(3, 2, 1, 0.0);
    ValidJob::try_from(TrajectoryJob {
        iteration: 4,
        condition,
        seed: 1,
        q,
        work: JobWork::Optimize(OptimizeWork {
            objective: Objective::Cost,
            cost_scale: 1.0,
            iterations: 1,
            samples: 2,
            sample_source: Default::default(),
            traj_opt: Default::default(),
            rollouts: Vec::new(),
        }),
    })
    .expect("a valid job")
}

async fn setup(
    answer: Answer,
    workers: usize,
) -> (Scheduler, Arc<TestRunner>, tokio::sync::watch::Sender<bool>) {
    let metrics = Arc::new(Metrics::new());
    let pool = WorkerPool::new(ClientOptions::default(), metrics.clone());
    let runner =
        Arc::new(TestRunner { answer, calls: AtomicUsize::new(0), running: AtomicUsize::new(0) });
    let (stop, stop_rx) = tokio::sync::watch::channel(false);
    for w in 0..workers {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("addr"));
        let settings = WorkerSettings {
            worker_id: format!("w{w}"),
            coordinator_url: "http://127.0.0.1:9".into(),
            advertise_url: url.clone(),
            max_jobs: 1,
            token: None,
            tls_ca: None,
            tls: None,
            drain_timeout: Duration::from_secs(1),
        };
        let mut rx = stop_rx.clone();
        tokio::spawn(run_worker(settings, listener, None, runner.clone(), async move {
            let _ = rx.wait_for(|s| *s).await;
        }));
        pool.register(&format!("w{w}"), &url, 1).expect("register");
    }
    (
        Scheduler { pool, metrics, job_timeout: Duration::from_secs(30), max_attempts: 3 },
        runner,
        stop,
    )
}

#[tokio::test(flavor = "multi_thread")]
async fn results_come_back_one_per_condition_sorted() {
    let (scheduler, runner, _stop) = setup(Answer::Echo, 2).await;
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let jobs = (0..5).map(job).collect();
    let results = scheduler
        .run_jobs("r", &Arc::new("{}".into()), jobs, &mut cancel, &JobBoard::default())
        .await
        .expect("results");
    assert_eq!(results.iter().map(|r| r.condition).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
    assert_eq!(runner.calls.load(Ordering::SeqCst), 5);
    assert_eq!(scheduler.metrics.jobs_dispatched.get(), 5);
    assert_eq!(scheduler.metrics.jobs_retried.get(), 0);
}

#[tokio::test(flavor = "multi_thread")]
async fn an_application_error_fails_the_run_without_a_retry() {
    let (scheduler, runner, _stop) = setup(Answer::InvalidTask, 1).await;
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let e = scheduler
        .run_jobs("r", &Arc::new("{}".into()), vec![job(0)], &mut cancel, &JobBoard::default())
        .await
        .expect_err("fails");
    let CoordinatorError::JobFailed { condition, message, .. } = e else {
        panic!("not a job failure: {e}")
    };
    assert_eq!(condition, 0);
    assert!(message.contains("no such robot") && message.contains("InvalidArgument"), "{message}");
    assert_eq!(runner.calls.load(Ordering::SeqCst), 1, "not retried");
    assert_eq!(scheduler.metrics.jobs_retried.get(), 0);
    assert_eq!(scheduler.metrics.jobs_failed.get(), 1);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_result_for_another_key_is_dropped_and_the_job_redispatched() {
    let (scheduler, runner, _stop) = setup(Answer::WrongIteration, 1).await;
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let e = scheduler
        .run_jobs("r", &Arc::new("{}".into()), vec![job(0)], &mut cancel, &JobBoard::default())
        .await
        .expect_err("fails");
    assert!(e.to_string().contains("gave up after 3 attempts"), "{e}");
    assert_eq!(runner.calls.load(Ordering::SeqCst), 3);
    assert_eq!(scheduler.metrics.results_dropped.get(), 3);
    assert_eq!(scheduler.metrics.jobs_retried.get(), 2);
}

#[tokio::test(flavor = "multi_thread")]
async fn cancel_stops_waiting_for_workers() {
    let (scheduler, _runner, _stop) = setup(Answer::Echo, 0).await;
    let (cancel_tx, mut cancel) = tokio::sync::watch::channel(false);
    let spec = Arc::new(String::from("{}"));
    let board = JobBoard::default();
    let run = scheduler.run_jobs("r", &spec, vec![job(0)], &mut cancel, &board);
    let canceller = async {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let _ = cancel_tx.send(true);
    };
    let (outcome, ()) = tokio::join!(run, canceller);
    assert!(matches!(outcome, Err(CoordinatorError::Cancelled)), "no worker, then cancelled");
    let jobs = board.snapshot().jobs;
    assert_eq!(jobs.len(), 1);
    assert_eq!(jobs[0].state, JobState::Stopped, "the board shows the queued job given up");
}

/// After a coordinator restart, a worker may still be computing a job of the dead
/// coordinator (the compute keeps its slot when the caller goes away), so it answers the new
/// coordinator's first dispatch with RESOURCE_EXHAUSTED. The job must wait for the worker's
/// heartbeat to report a free slot; re-dispatching at once would burn every attempt in
/// milliseconds and fail the run.
#[tokio::test(flavor = "multi_thread")]
async fn a_worker_busy_with_a_dead_coordinators_job_is_waited_for() {
    let (scheduler, runner, _stop) = setup(Answer::Slow, 1).await;
    let url = scheduler.pool.urls()[0].1.clone();
    let channel = cgps_proto::client::lazy_channel(&url, &ClientOptions::default()).expect("url");
    let mut orphan_client = cgps_proto::client::worker(channel);
    let request = pb::OptimizeTrajectoryRequest {
        key: Some(pb::JobKey { run_id: "old".into(), iteration: 4, condition: 1, attempt: 0 }),
        task_spec_json: "{}".into(),
        job: Some(pb::TrajectoryJob::try_from(&*job(1)).expect("encodes")),
    };
    let orphan = tokio::spawn(async move { orphan_client.optimize_trajectory(request).await });
    let started = std::time::Instant::now();
    while runner.running.load(Ordering::SeqCst) == 0 {
        assert!(started.elapsed() < Duration::from_secs(10), "the orphan job never started");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // Its coordinator is gone: the call is reset, the worker keeps computing.
    orphan.abort();
    // The worker's membership loop, as it heartbeats its own count of running jobs.
    let (pool, counts) = (scheduler.pool.clone(), runner.clone());
    let heartbeats = tokio::spawn(async move {
        loop {
            tokio::time::sleep(Duration::from_millis(50)).await;
            pool.heartbeat("w0", true, counts.running.load(Ordering::SeqCst));
        }
    });
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let results = scheduler
        .run_jobs("r", &Arc::new("{}".into()), vec![job(0)], &mut cancel, &JobBoard::default())
        .await
        .expect("the job runs once the orphan has finished");
    heartbeats.abort();
    assert_eq!(results.iter().map(|r| r.condition).collect::<Vec<_>>(), vec![0]);
    assert_eq!(runner.calls.load(Ordering::SeqCst), 2, "the orphan and the job, once each");
    assert_eq!(scheduler.metrics.jobs_retried.get(), 1, "one refusal, then a wait, no spin");
    assert!(started.elapsed() >= SLOW * 2, "the job ran after the orphan, not beside it");
}

/// A server on loopback that is not a worker: it serves only the health service, so every
/// `OptimizeTrajectory` call to it is `UNIMPLEMENTED` (what a mistaken or hostile
/// registration, e.g. one advertising the coordinator's own address, leads to).
async fn not_a_worker() -> String {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let (_reporter, health) = tonic_health::server::health_reporter();
    tokio::spawn(
        tonic::transport::Server::builder()
            .add_service(health)
            .serve_with_incoming(tokio_stream::wrappers::TcpListenerStream::new(listener)),
    );
    url
}

#[tokio::test(flavor = "multi_thread")]
async fn an_address_that_is_not_a_worker_is_dropped_and_its_job_runs_elsewhere() {
    let (scheduler, runner, _stop) = setup(Answer::Echo, 1).await;
    // "a-…" sorts before "w0", so the first job goes to it.
    scheduler.pool.register("a-not-a-worker", &not_a_worker().await, 4).expect("register");
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let board = JobBoard::default();
    let results = scheduler
        .run_jobs("r", &Arc::new("{}".into()), vec![job(0), job(1)], &mut cancel, &board)
        .await
        .expect("the run goes on without the bad address");
    assert_eq!(results.len(), 2);
    assert_eq!(runner.calls.load(Ordering::SeqCst), 2, "both jobs ran on the real worker");
    assert!(scheduler.metrics.jobs_retried.get() >= 1);
    // The dashboard's view of it: both jobs done on the real worker, the retried one with its
    // attempt and the reason; the bad address counted as failing, the worker as doing both.
    let jobs = board.snapshot().jobs;
    assert!(jobs.iter().all(|j| j.state == JobState::Done && j.worker == "w0"), "{jobs:?}");
    let retried: Vec<_> = jobs.iter().filter(|j| j.attempt > 0).collect();
    assert!(!retried.is_empty() && retried.iter().all(|j| !j.last_error.is_empty()), "{jobs:?}");
    let views = scheduler.pool.views();
    let w0 = views.iter().find(|w| w.id == "w0").expect("w0 listed");
    assert_eq!((w0.tally.done, w0.tally.failed), (2, 0));
    assert!(views.iter().all(|w| w.id == "w0"), "the bad address was dropped: {views:?}");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_job_past_its_deadline_is_retried_without_dropping_the_worker() {
    let (mut scheduler, runner, _stop) = setup(Answer::Slow, 1).await;
    // The deadline passes while the worker computes; one attempt only, so
    // the run ends at once and the pool can be inspected.
    scheduler.job_timeout = Duration::from_millis(200);
    scheduler.max_attempts = 1;
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let e = scheduler
        .run_jobs("r", &Arc::new("{}".into()), vec![job(0)], &mut cancel, &JobBoard::default())
        .await
        .expect_err("out of attempts");
    assert!(matches!(e, CoordinatorError::JobFailed { .. }), "{e}");
    assert_eq!(runner.calls.load(Ordering::SeqCst), 1);
    assert_eq!(scheduler.pool.alive(), 1, "a slow worker is not a lost one");
}
