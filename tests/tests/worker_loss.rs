//! Worker loss: SIGKILL a worker process in the middle of a job. The job is re-dispatched
//! with the next attempt number, the run completes, the retry counter counts it, and the
//! final policy is bitwise the one of a run without faults (jobs are deterministic in
//! (seed, iteration, condition), so which worker ran which attempt does not matter).

use std::time::Duration;

use cgps_proto::pb;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{
    self, get_run, policy_bits, submit, wait_running, wait_workers, watch_all,
};
use cgps_tests::{config, prometheus};

#[tokio::test(flavor = "multi_thread")]
async fn sigkill_of_a_worker_mid_job_is_retried_and_the_policy_is_bitwise_unchanged() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let survivor = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    let mut victim = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    let text = config("swimmer-slow.toml");

    submit(&mut c, "reference", &text).await;
    watch_all(&mut c, "reference", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "reference").await.state(), pb::RunState::Succeeded);
    let reference = policy_bits(&mut c, "reference").await;

    submit(&mut c, "faulty", &text).await;
    // Kill the victim while it is computing a job of the faulty run.
    wait_running(&victim.metrics);
    victim.proc.kill();

    let events = watch_all(&mut c, "faulty", 0, Duration::from_secs(300)).await;
    let run = get_run(&mut c, "faulty").await;
    assert_eq!(run.state(), pb::RunState::Succeeded, "events: {events:?}");
    assert_eq!(run.completed_iterations, 3);

    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    let retried = m.value("cgps_jobs_retried_total", &[]).expect("retry counter");
    assert!(retried >= 1.0, "the lost job was retried (cgps_jobs_retried_total = {retried})");
    assert_eq!(m.value("cgps_jobs_failed_total", &[]), Some(0.0));
    assert_eq!(m.value("cgps_workers_alive", &[]), Some(1.0), "the dead worker was dropped");
    let dispatched = m.value("cgps_jobs_dispatched_total", &[]).expect("dispatch counter");
    assert_eq!(
        dispatched,
        12.0 + retried,
        "2 runs x 3 iterations x 2 conditions, plus the retries"
    );

    assert_eq!(
        policy_bits(&mut c, "faulty").await,
        reference,
        "final θ bitwise equal to the no-fault run"
    );
    drop(survivor);
}

#[tokio::test(flavor = "multi_thread")]
async fn sigterm_drains_a_worker_mid_job_and_the_run_completes_unchanged() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let _survivor = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    let mut drained = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    let text = config("swimmer-slow.toml");

    submit(&mut c, "reference", &text).await;
    watch_all(&mut c, "reference", 0, Duration::from_secs(300)).await;
    let reference = policy_bits(&mut c, "reference").await;

    submit(&mut c, "drained", &text).await;
    wait_running(&drained.metrics);
    // The draining worker refuses new jobs, finishes the running one and exits 0.
    assert_eq!(
        drained.proc.terminate(Duration::from_secs(60)),
        Some(0),
        "{}",
        drained.proc.log_text()
    );
    assert!(drained.proc.log_text().contains("draining"));

    watch_all(&mut c, "drained", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "drained").await.state(), pb::RunState::Succeeded);
    assert_eq!(policy_bits(&mut c, "drained").await, reference);
    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    assert_eq!(m.value("cgps_jobs_failed_total", &[]), Some(0.0));
}
