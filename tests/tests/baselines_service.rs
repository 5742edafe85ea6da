//! ISGPS, adapted ISGPS and variational GPS through the service: each trains a tiny swimmer
//! on a coordinator with two worker processes, and its policy is bitwise the one `cgps train`
//! computes in process. A SIGKILL of a worker in the middle of an adapted-ISGPS job (whose
//! work is an optimization followed by two rollout draws) changes nothing either.

use std::path::Path;
use std::time::Duration;

use cgps_core::policy::GaussianMlpPolicy;
use cgps_proto::pb;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker, run_cli, train_records};
use cgps_tests::clients::{
    self, get_run, iterations, submit, wait_running, wait_workers, watch_all,
};
use cgps_tests::{config, prometheus};

/// The tiny swimmer with `method`, three iterations (ISGPS's initialization, one accepted or
/// rejected candidate and its Φ, and the final θ*) and small sample pools.
fn method_config(method: &str) -> String {
    config("swimmer-tiny.toml")
        .replace("[cgps]\n", &format!("[cgps]\nalgorithm = \"{method}\"\n"))
        .replace("iterations = 2", "iterations = 3")
        + "\n[cgps.isgps]\nguiding_samples = 4\npolicy_samples = 3\nactive_policy_samples = 4\nmax_iterations = 20\n"
}

/// The policy `cgps train` computes in process for `text`.
fn trained_locally(
    dir: &Path,
    name: &str,
    text: &str,
) -> (GaussianMlpPolicy, Vec<serde_json::Value>) {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("config written");
    let out = dir.join(format!("local-{name}"));
    let records = train_records(&path, "1", &out);
    (GaussianMlpPolicy::load(out.join("policy.json")).expect("local policy"), records)
}

/// The policy of the service's run `run_id`, through `cgps export`.
fn exported(dir: &Path, coordinator: &str, run_id: &str) -> GaussianMlpPolicy {
    let path = dir.join(format!("{run_id}.json"));
    let (code, _) = run_cli(&[
        "export",
        run_id,
        "--coordinator",
        coordinator,
        "--out",
        path.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, Some(0), "export of {run_id}");
    GaussianMlpPolicy::load(&path).expect("exported policy")
}

#[tokio::test(flavor = "multi_thread")]
async fn each_baseline_trains_through_the_service_as_in_process() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let _workers: Vec<Worker> =
        (0..2).map(|_| Worker::start(dir.path(), &coordinator.url, 1, &[], &[])).collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);

    for method in ["isgps", "isgps_adapted", "vgps"] {
        let text = method_config(method);
        submit(&mut c, method, &text).await;
        let events = watch_all(&mut c, method, 0, Duration::from_secs(300)).await;
        let run = get_run(&mut c, method).await;
        assert_eq!(run.state(), pb::RunState::Succeeded, "{method}: {events:?}");
        let records = iterations(&events);
        assert_eq!(records.len(), 3, "{method}");
        for r in &records {
            assert!(r.cost_policy.iter().all(|c| c.is_finite()), "{method}: {r:?}");
            let ess = &r.effective_sample_size;
            if method.starts_with("isgps") {
                // One profile per condition, one value per step, each in [1, N].
                assert_eq!(ess.len(), 2, "{method}: ESS per condition");
                for e in ess {
                    assert_eq!(e.per_step.len(), 30, "{method}: ESS per step");
                    assert!(e.per_step.iter().all(|v| (1.0 - 1e-9..=40.0).contains(v)), "{e:?}");
                }
            } else {
                assert!(ess.is_empty(), "{method} has no importance weights");
            }
        }
        let (local, local_records) = trained_locally(dir.path(), method, &text);
        assert_eq!(
            exported(dir.path(), &coordinator.url, method),
            local,
            "{method}: the service's policy is bitwise the in-process one"
        );
        assert_eq!(local_records.len(), 3);
    }
    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    let ess = m.value("cgps_run_effective_sample_size_min", &[("run", "isgps")]);
    assert!(ess.is_some_and(|v| v >= 1.0 - 1e-9), "the ESS gauge of the ISGPS run: {ess:?}");
    assert_eq!(m.value("cgps_jobs_failed_total", &[]), Some(0.0));
}

#[tokio::test(flavor = "multi_thread")]
async fn sigkill_of_a_worker_mid_adapted_isgps_job_leaves_the_policy_bitwise_unchanged() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let _survivor = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    let mut victim = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    // Longer jobs than the smoke's, so that the kill lands inside one.
    let text = method_config("isgps_adapted").replace("horizon = 30", "horizon = 80");

    submit(&mut c, "reference", &text).await;
    watch_all(&mut c, "reference", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "reference").await.state(), pb::RunState::Succeeded);

    submit(&mut c, "faulty", &text).await;
    wait_running(&victim.metrics);
    victim.proc.kill();
    let events = watch_all(&mut c, "faulty", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "faulty").await.state(), pb::RunState::Succeeded, "{events:?}");

    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    let retried = m.value("cgps_jobs_retried_total", &[]).expect("retry counter");
    assert!(retried >= 1.0, "the lost job was retried (cgps_jobs_retried_total = {retried})");
    assert_eq!(
        exported(dir.path(), &coordinator.url, "faulty"),
        exported(dir.path(), &coordinator.url, "reference"),
        "final policy bitwise equal to the no-fault run"
    );
}
