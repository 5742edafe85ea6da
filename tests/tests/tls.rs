//! TLS: a coordinator serving with a certificate signed by a test CA; a worker and a client that
//! trust the CA work over https://, and a plaintext client is refused by the TLS port.

use std::time::Duration;

use cgps_proto::client::{self, ClientOptions};
use cgps_proto::pb;
use cgps_proto::serving;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker, run_cli};
use cgps_tests::certs::TestCa;
use cgps_tests::clients::{get_run, submit, wait_workers, watch_all};
use cgps_tests::config;

#[tokio::test(flavor = "multi_thread")]
async fn a_tls_coordinator_trains_with_a_worker_and_a_client_that_trust_its_ca() {
    let dir = tempfile::tempdir().expect("temp dir");
    let test_ca = TestCa::new(dir.path());
    let (cert, key) = test_ca.leaf("server");
    let ca = test_ca.ca.clone();
    let path = |p: &std::path::Path| p.to_str().expect("utf-8").to_string();

    let port = free_port();
    let (cert_arg, key_arg, ca_arg) = (path(&cert), path(&key), path(&ca));
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        port,
        &["--tls-cert", &cert_arg, "--tls-key", &key_arg],
        &[],
    );
    let url = format!("https://127.0.0.1:{port}");
    let _worker = Worker::start(dir.path(), &url, 1, &["--tls-ca", &ca_arg], &[]);
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));

    let options = ClientOptions { tls: Some(serving::client_tls(&ca).expect("CA")), token: None };
    let mut c = client::coordinator(client::lazy_channel(&url, &options).expect("channel"));
    submit(&mut c, "over-tls", &config("swimmer-tiny.toml")).await;
    watch_all(&mut c, "over-tls", 0, Duration::from_secs(120)).await;
    assert_eq!(get_run(&mut c, "over-tls").await.state(), pb::RunState::Succeeded);

    // The container healthcheck's probe works against a TLS port when given the CA.
    let (code, out) = run_cli(&["health", &url, "--tls-ca", &ca_arg]);
    assert_eq!((code, out.trim()), (Some(0), "SERVING"), "{out}");
    let (code, out) = run_cli(&["health", &url]);
    assert_eq!(code, Some(1), "without the CA the handshake fails: {out}");

    let mut plain = cgps_tests::clients::coordinator(&format!("http://127.0.0.1:{port}"), None);
    assert!(
        plain.list_runs(pb::ListRunsRequest {}).await.is_err(),
        "plaintext is refused by the TLS port"
    );

    // Both refused handshakes (a client without the CA, a plaintext client) are in the
    // coordinator's log with the reason and the peer's address.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let failures = loop {
        let log = coordinator.proc.log_text();
        let failures: Vec<String> = log
            .lines()
            .filter(|l| l.contains("TLS handshake failed"))
            .map(str::to_string)
            .collect();
        if failures.len() >= 2 || std::time::Instant::now() > deadline {
            break failures;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(failures.len() >= 2, "refused handshakes not logged: {failures:?}");
    for line in &failures {
        assert!(line.contains("WARN") && line.contains("\"peer\":\"127.0.0.1:"), "{line}");
        assert!(line.contains("\"error\":"), "{line}");
    }
    // A client that does not trust the certificate hangs up (all the server can know); a
    // plaintext one sends what is not a TLS record.
    assert!(failures.iter().any(|l| l.contains("eof")), "{failures:?}");
    assert!(failures.iter().any(|l| l.contains("InvalidContentType")), "{failures:?}");
}

/// Mutual TLS: a coordinator that requires client certificates (`--tls-client-ca`) serves a
/// worker that presents its own certificate and a client command given `--tls-cert/--tls-key`;
/// the same command without a certificate fails the handshake.
#[tokio::test(flavor = "multi_thread")]
async fn a_coordinator_that_requires_client_certificates_serves_those_that_present_one() {
    let dir = tempfile::tempdir().expect("temp dir");
    let test_ca = TestCa::new(dir.path());
    let path = |p: &std::path::Path| p.to_str().expect("utf-8").to_string();
    let leaf = |name: &str| {
        let (cert, key) = test_ca.leaf(name);
        (path(&cert), path(&key))
    };
    let ca = test_ca.ca.clone();
    let (server_cert, server_key) = leaf("server");
    let (worker_cert, worker_key) = leaf("worker");
    let (client_cert, client_key) = leaf("client");
    let ca_arg = path(&ca);

    let port = free_port();
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        port,
        &[
            "--tls-cert",
            &server_cert,
            "--tls-key",
            &server_key,
            "--tls-client-ca",
            &ca_arg,
            "--worker-tls-ca",
            &ca_arg,
        ],
        &[],
    );
    let url = format!("https://127.0.0.1:{port}");
    let (_worker, _) = Worker::start_tls(
        dir.path(),
        &url,
        std::path::Path::new(&worker_cert),
        std::path::Path::new(&worker_key),
        &["--tls-ca", &ca_arg],
    );
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));

    let with_cert = ["--coordinator", &url, "--tls-ca", &ca_arg, "--tls-cert", &client_cert];
    let with_cert: Vec<&str> = with_cert.into_iter().chain(["--tls-key", &client_key]).collect();
    let tiny = dir.path().join("tiny.toml");
    std::fs::write(&tiny, config("swimmer-tiny.toml")).expect("config");
    let mut submit_args = vec!["submit", tiny.to_str().expect("utf-8"), "--wait"];
    submit_args.extend(&with_cert);
    let (code, out) = run_cli(&submit_args);
    assert_eq!(code, Some(0), "a client with a certificate submits and waits: {out}");
    let mut runs = vec!["runs"];
    runs.extend(&with_cert);
    let (code, listing) = run_cli(&runs);
    assert_eq!(code, Some(0), "{listing}");
    assert!(listing.contains("succeeded"), "{listing}");
    let (code, out) = run_cli(&["runs", "--coordinator", &url, "--tls-ca", &ca_arg]);
    assert_ne!(code, Some(0), "without a client certificate the handshake fails: {out}");
    let (code, out) = run_cli(&[
        "health",
        &url,
        "--tls-ca",
        &ca_arg,
        "--tls-cert",
        &client_cert,
        "--tls-key",
        &client_key,
    ]);
    assert_eq!((code, out.trim()), (Some(0), "SERVING"), "{out}");
}
