//! End to end: a coordinator and two worker processes train a tiny swimmer run submitted over
//! gRPC; the run is watched to completion, its policy fetched, and the metrics of all three
//! processes parse and count what happened.

use std::time::Duration;

use cgps_proto::pb;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker, run_cli};
use cgps_tests::clients::{
    self, get_run, iterations, policy_bits, states, submit, wait_workers, watch_all,
};
use cgps_tests::{config, prometheus};

#[tokio::test(flavor = "multi_thread")]
async fn swimmer_run_with_two_worker_processes_completes_and_metrics_count_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let workers: Vec<Worker> =
        (0..2).map(|_| Worker::start(dir.path(), &coordinator.url, 1, &[], &[])).collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));

    let mut c = clients::coordinator(&coordinator.url, None);
    let text = config("swimmer-tiny.toml");
    let run = submit(&mut c, "e2e", &text).await;
    assert_eq!(run.run_id, "e2e");
    assert_eq!(run.total_iterations, 2);

    // The same id and config again is an idempotent no-op.
    let again = c
        .submit_run(pb::SubmitRunRequest { run_id: "e2e".into(), config_toml: text.clone() })
        .await
        .expect("idempotent resubmission")
        .into_inner();
    assert!(!again.created);
    // The same id with another config is refused.
    let other = text.replace("seed = 7", "seed = 8");
    let conflict =
        c.submit_run(pb::SubmitRunRequest { run_id: "e2e".into(), config_toml: other }).await;
    assert_eq!(conflict.expect_err("conflict").code(), tonic::Code::AlreadyExists);

    let events = watch_all(&mut c, "e2e", 0, Duration::from_secs(120)).await;
    let seqs: Vec<u64> = events.iter().map(|e| e.sequence).collect();
    assert_eq!(seqs, (0..events.len() as u64).collect::<Vec<_>>(), "events numbered without gaps");
    let records = iterations(&events);
    assert_eq!(records.iter().map(|r| r.iteration).collect::<Vec<_>>(), vec![0, 1]);
    for r in &records {
        assert_eq!(r.cost_q.len(), 2, "one cost per training condition");
        assert_eq!(r.cost_policy_test.len(), 1, "one cost per held-out condition");
        assert!(r.cost_q.iter().all(|v| v.is_finite()));
    }
    let st: Vec<pb::RunState> = states(&events).into_iter().map(|(s, _)| s).collect();
    assert_eq!(st, vec![pb::RunState::Pending, pb::RunState::Running, pb::RunState::Succeeded]);

    let summary = get_run(&mut c, "e2e").await;
    assert_eq!(summary.state(), pb::RunState::Succeeded);
    assert_eq!(summary.completed_iterations, 2);
    assert!(!policy_bits(&mut c, "e2e").await.is_empty());

    // `cgps export` writes a policy file the core loader accepts; `cgps runs` lists the run.
    let policy_path = dir.path().join("policy.json");
    let (code, _) = run_cli(&[
        "export",
        "e2e",
        "--coordinator",
        &coordinator.url,
        "--out",
        policy_path.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, Some(0));
    assert!(cgps_core::policy::GaussianMlpPolicy::load(&policy_path).is_ok());
    let (code, listing) = run_cli(&["runs", "--coordinator", &coordinator.url]);
    assert_eq!(code, Some(0));
    assert!(listing.contains("e2e") && listing.contains("succeeded"), "{listing}");
    let (code, _) = run_cli(&["health", &format!("127.0.0.1:{}", coordinator.port)]);
    assert_eq!(code, Some(0), "coordinator SERVING");

    // Metrics: 2 iterations × 2 conditions = 4 job attempts, no retries.
    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    assert_eq!(m.types.get("cgps_jobs_dispatched").map(String::as_str), Some("counter"));
    assert_eq!(m.value("cgps_jobs_dispatched_total", &[]), Some(4.0));
    assert_eq!(m.value("cgps_jobs_retried_total", &[]), Some(0.0));
    assert_eq!(m.value("cgps_jobs_failed_total", &[]), Some(0.0));
    assert_eq!(m.value("cgps_workers_alive", &[]), Some(2.0));
    assert_eq!(m.value("cgps_job_duration_seconds_count", &[]), Some(4.0));
    assert_eq!(m.value("cgps_policy_fit_seconds_count", &[]), Some(2.0));
    assert_eq!(m.value("cgps_iteration", &[("run", "e2e")]), Some(2.0));
    for g in ["cgps_run_cost_q", "cgps_run_cost_policy", "cgps_run_kl", "cgps_run_lambda_mean"] {
        assert!(m.value(g, &[("run", "e2e")]).is_some_and(f64::is_finite), "{g}");
    }
    let mut completed = 0.0;
    for w in &workers {
        let wm = prometheus::parse(&prometheus::scrape(&w.metrics).expect("scrape"))
            .expect("valid text");
        completed += wm.value("cgps_worker_jobs_completed_total", &[]).expect("counter");
        assert_eq!(wm.value("cgps_worker_jobs_running", &[]), Some(0.0));
    }
    assert_eq!(completed, 4.0, "the workers completed every job exactly once");
}

#[tokio::test(flavor = "multi_thread")]
async fn reflection_lists_the_services_and_cancel_stops_a_run() {
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let _worker = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));

    let channel = tonic::transport::Endpoint::from_shared(coordinator.url.clone())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut reflection = ServerReflectionClient::new(channel);
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = reflection
        .server_reflection_info(tokio_stream::iter([request]))
        .await
        .expect("reflection")
        .into_inner();
    let response =
        tokio_stream::StreamExt::next(&mut stream).await.expect("an answer").expect("ok");
    let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
        panic!("not a service list")
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    for s in ["cgps.v1.Coordinator", "cgps.v1.WorkerRegistry", "grpc.health.v1.Health"] {
        assert!(names.iter().any(|n| n == s), "{s} in {names:?}");
    }
    assert!(!names.iter().any(|n| n == "cgps.v1.Worker"), "the coordinator serves no Worker");
    // The older protocol version, which many clients speak, lists the same services.
    {
        use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
        let channel = tonic::transport::Endpoint::from_shared(coordinator.url.clone())
            .expect("url")
            .connect()
            .await
            .expect("connect");
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut stream = ServerReflectionClient::new(channel)
            .server_reflection_info(tokio_stream::iter([request]))
            .await
            .expect("v1alpha reflection")
            .into_inner();
        let response =
            tokio_stream::StreamExt::next(&mut stream).await.expect("an answer").expect("ok");
        let Some(MessageResponse::ListServicesResponse(list)) = response.message_response else {
            panic!("not a service list")
        };
        let alpha: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
        let (mut a, mut b) = (alpha.clone(), names.clone());
        a.sort();
        b.sort();
        assert_eq!(a, b, "v1 and v1alpha list the same services");
    }

    let mut c = clients::coordinator(&coordinator.url, None);
    submit(&mut c, "to-cancel", &config("swimmer-slow.toml")).await;
    // Cancelled once it is iterating, so that the reply can say the run stopped.
    let mut stream = c
        .watch_run(pb::WatchRunRequest { run_id: "to-cancel".into(), from_sequence: 0 })
        .await
        .expect("watch")
        .into_inner();
    while let Some(event) = tokio_stream::StreamExt::next(&mut stream).await {
        if matches!(event.expect("event").kind, Some(pb::run_event::Kind::Iteration(_))) {
            break;
        }
    }
    let (code, out) = run_cli(&["cancel", "to-cancel", "--coordinator", &coordinator.url]);
    assert_eq!(code, Some(0), "{out}");
    assert_eq!(out.trim(), "to-cancel cancelled", "the reply carries the stopped state");
    let events = watch_all(&mut c, "to-cancel", 0, Duration::from_secs(120)).await;
    assert_eq!(states(&events).last().map(|s| s.0), Some(pb::RunState::Cancelled));
    assert_eq!(get_run(&mut c, "to-cancel").await.state(), pb::RunState::Cancelled);
    // `cgps watch` of a cancelled run replays it and exits 1.
    let (code, out) = run_cli(&["watch", "to-cancel", "--coordinator", &coordinator.url]);
    assert_eq!(code, Some(1));
    assert!(out.contains("cancelled"), "{out}");
}
