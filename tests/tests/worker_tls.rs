//! TLS on the worker's own port: a worker serving with a certificate signed by a test CA
//! (`--tls-cert/--tls-key`, advertising an `https://` URL) gets its jobs from a coordinator
//! that trusts the CA (`--worker-tls-ca`), so a run completes over TLS; a plaintext call to
//! the worker's port is refused, and a coordinator that does not trust the CA refuses the
//! worker's registration (its check of the worker fails the handshake) before sending a job.

use std::path::{Path, PathBuf};
use std::time::Duration;

use cgps_proto::client::{self, ClientOptions};
use cgps_proto::pb;
use cgps_proto::serving;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::certs::TestCa;
use cgps_tests::clients::{get_run, submit, wait_workers, watch_all};
use cgps_tests::config;
use cgps_tests::prometheus;

/// A test CA and a server certificate for 127.0.0.1 signed by it: (ca, cert, key) files.
/// A test CA and a worker certificate it signs: (CA, certificate, key).
fn test_ca(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let ca = TestCa::new(dir);
    let (cert, key) = ca.leaf("worker");
    (ca.ca, cert, key)
}

fn dispatched(metrics: &str) -> f64 {
    let m = prometheus::parse(&prometheus::scrape(metrics).expect("scrape")).expect("parses");
    m.value("cgps_jobs_dispatched_total", &[]).unwrap_or(0.0)
}

#[tokio::test(flavor = "multi_thread")]
async fn a_tls_worker_serves_a_coordinator_that_trusts_its_ca_and_refuses_plaintext() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (ca, cert, key) = test_ca(dir.path());
    let ca_arg = ca.display().to_string();
    let port = free_port();
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        port,
        &["--worker-tls-ca", &ca_arg],
        &[],
    );
    let (_worker, worker_port) = Worker::start_tls(dir.path(), &coordinator.url, &cert, &key, &[]);
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));

    let mut c = cgps_tests::clients::coordinator(&coordinator.url, None);
    submit(&mut c, "worker-over-tls", &config("swimmer-tiny.toml")).await;
    watch_all(&mut c, "worker-over-tls", 0, Duration::from_secs(120)).await;
    let run = get_run(&mut c, "worker-over-tls").await;
    assert_eq!(run.state(), pb::RunState::Succeeded, "{run:?}");
    assert!(dispatched(&coordinator.metrics) >= 1.0);

    // The worker's port speaks TLS only: a plaintext health check fails, one over TLS with
    // the CA passes.
    let plain =
        client::lazy_channel(&format!("http://127.0.0.1:{worker_port}"), &ClientOptions::default())
            .expect("channel");
    let mut plain = tonic_health::pb::health_client::HealthClient::new(plain);
    let check = || tonic_health::pb::HealthCheckRequest { service: String::new() };
    assert!(plain.check(check()).await.is_err(), "plaintext is refused by the TLS port");
    let options = ClientOptions { tls: Some(serving::client_tls(&ca).expect("CA")), token: None };
    let tls = client::lazy_channel(&format!("https://127.0.0.1:{worker_port}"), &options)
        .expect("channel");
    let status = tonic_health::pb::health_client::HealthClient::new(tls)
        .check(check())
        .await
        .expect("health over TLS")
        .into_inner()
        .status();
    assert_eq!(status, tonic_health::pb::health_check_response::ServingStatus::Serving);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_coordinator_that_does_not_trust_the_workers_ca_cannot_use_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (_ca, cert, key) = test_ca(dir.path());
    // Another CA: the coordinator trusts it, not the one that signed the worker.
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).expect("dir");
    let (other_ca, _, _) = test_ca(&other);
    let other_arg = other_ca.display().to_string();
    let port = free_port();
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        port,
        &["--worker-tls-ca", &other_arg],
        &[],
    );
    let (worker, _) = Worker::start_tls(dir.path(), &coordinator.url, &cert, &key, &[]);
    // The coordinator checks a registering worker over the connection jobs would use: the
    // handshake fails, so the worker is refused before any job is sent, and both sides say so.
    let said =
        coordinator.proc.wait_log("refused a worker's registration", Duration::from_secs(20));
    assert!(said.contains("health check") || said.contains("does not serve"), "{said}");
    let said = worker.proc.wait_log("registration failed; retrying", Duration::from_secs(20));
    assert!(said.contains("does not answer as a worker"), "{said}");
    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    assert_eq!(m.value("cgps_workers_alive", &[]), Some(0.0), "the worker never joined");
    assert_eq!(dispatched(&coordinator.metrics), 0.0, "no job was sent to it");
}
