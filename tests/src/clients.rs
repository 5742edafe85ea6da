//! gRPC clients and event streams for the tests.

use std::time::{Duration, Instant};

use cgps_proto::client::{self, AuthChannel, ClientOptions};
use cgps_proto::pb::{self, coordinator_client::CoordinatorClient};
use tokio_stream::StreamExt;

use crate::prometheus;

/// A Coordinator client to `url`, sending `token` if any.
pub fn coordinator(url: &str, token: Option<&str>) -> CoordinatorClient<AuthChannel> {
    let options = ClientOptions { tls: None, token: token.map(str::to_string) };
    client::coordinator(client::lazy_channel(url, &options).expect("valid URL"))
}

/// Submits `config_toml` as `run_id`; panics with the status on refusal.
pub async fn submit(
    c: &mut CoordinatorClient<AuthChannel>,
    run_id: &str,
    config_toml: &str,
) -> pb::Run {
    let req = pb::SubmitRunRequest { run_id: run_id.into(), config_toml: config_toml.into() };
    match c.submit_run(req).await {
        Ok(r) => r.into_inner().run.expect("a run"),
        Err(s) => panic!("submit {run_id} refused: {s:?}"),
    }
}

/// Every event of a run from `from`, until the stream ends (the run ended) or `timeout`.
pub async fn watch_all(
    c: &mut CoordinatorClient<AuthChannel>,
    run_id: &str,
    from: u64,
    timeout: Duration,
) -> Vec<pb::RunEvent> {
    let stream = c
        .watch_run(pb::WatchRunRequest { run_id: run_id.into(), from_sequence: from })
        .await
        .expect("watch starts")
        .into_inner();
    let collect = async move {
        let mut stream = stream;
        let mut events = Vec::new();
        while let Some(e) = stream.next().await {
            events.push(e.expect("event"));
        }
        events
    };
    tokio::time::timeout(timeout, collect).await.expect("the run ends in time")
}

/// Watches `run_id` until its first iteration event (up to two minutes), and returns the
/// stream, still open.
pub async fn watch_to_first_iteration(
    c: &mut CoordinatorClient<AuthChannel>,
    run_id: &str,
) -> tonic::Streaming<pb::RunEvent> {
    let mut stream = c
        .watch_run(pb::WatchRunRequest { run_id: run_id.into(), from_sequence: 0 })
        .await
        .expect("watch")
        .into_inner();
    loop {
        let e = tokio::time::timeout(Duration::from_secs(120), stream.next())
            .await
            .expect("an event")
            .expect("open")
            .expect("ok");
        if matches!(e.kind, Some(pb::run_event::Kind::Iteration(_))) {
            return stream;
        }
    }
}

/// The iteration records among `events`.
pub fn iterations(events: &[pb::RunEvent]) -> Vec<pb::IterationRecord> {
    events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::Iteration(r)) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

/// The state changes among `events`, as (state, message).
pub fn states(events: &[pb::RunEvent]) -> Vec<(pb::RunState, String)> {
    events
        .iter()
        .filter_map(|e| match &e.kind {
            Some(pb::run_event::Kind::State(s)) => Some((s.state(), s.message.clone())),
            _ => None,
        })
        .collect()
}

/// Every number of a run's policy (layers, normalization, σ) as bit patterns, for bitwise
/// comparisons.
pub async fn policy_bits(c: &mut CoordinatorClient<AuthChannel>, run_id: &str) -> Vec<u64> {
    let p = c
        .get_policy(pb::GetPolicyRequest { run_id: run_id.into() })
        .await
        .expect("a policy")
        .into_inner()
        .policy
        .expect("policy set");
    let mut v: Vec<f64> = Vec::new();
    for l in &p.layers {
        v.extend(&l.weights);
        v.extend(&l.bias);
    }
    v.extend(&p.input_mean);
    v.extend(&p.input_std);
    v.extend(&p.sigma);
    v.iter().map(|x| x.to_bits()).collect()
}

/// The live workers the coordinator whose `/metrics` is at `metrics` counts, if it answers.
pub fn workers_alive(metrics: &str) -> Option<f64> {
    let m = prometheus::parse(&prometheus::scrape(metrics).ok()?).ok()?;
    m.value("cgps_workers_alive", &[])
}

/// Waits until the coordinator whose `/metrics` is at `metrics` counts `n` live workers.
pub fn wait_workers(metrics: &str, n: f64, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while workers_alive(metrics) != Some(n) {
        assert!(Instant::now() < deadline, "{n} workers did not register within {timeout:?}");
        std::thread::sleep(Duration::from_millis(25));
    }
}

/// The run's summary.
pub async fn get_run(c: &mut CoordinatorClient<AuthChannel>, run_id: &str) -> pb::Run {
    c.get_run(pb::GetRunRequest { run_id: run_id.into() })
        .await
        .expect("the run exists")
        .into_inner()
}

/// Waits (up to two minutes) until the worker whose `/metrics` is at `addr` runs a job.
pub fn wait_running(addr: &str) {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let running = prometheus::scrape(addr)
            .ok()
            .and_then(|t| prometheus::parse(&t).ok())
            .and_then(|m| m.value("cgps_worker_jobs_running", &[]));
        if running.is_some_and(|r| r >= 1.0) {
            return;
        }
        assert!(Instant::now() < deadline, "the worker never ran a job");
        std::thread::sleep(Duration::from_millis(3));
    }
}
