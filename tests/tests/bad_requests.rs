//! Bad requests: non-finite or negative hyperparameters, an unknown task, a zero horizon, an
//! unknown field, oversized payloads, garbage bytes, bad ids and missing or wrong tokens.
//! Each gets the right status code and, where it applies, INVALID_ARGUMENT with a
//! `google.rpc.BadRequest` field violation naming the field. No run is created and no job
//! dispatched for any of them, the server stays healthy, and a run in progress finishes
//! undisturbed.

use std::time::Duration;

use bytes::{Buf, BufMut};
use cgps_proto::pb;
use cgps_proto::status::field_violations;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker, run_cli};
use cgps_tests::clients::{self, get_run, submit, wait_workers, watch_all};
use cgps_tests::{config, prometheus};
use tonic::Code;
use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};

const TOKEN: &str = "test-token-5b1f";

/// A codec that sends and receives raw bytes, to put garbage on the wire.
#[derive(Clone, Default)]
struct RawCodec;
struct RawEncoder;
struct RawDecoder;

impl Encoder for RawEncoder {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn encode(&mut self, item: Vec<u8>, dst: &mut EncodeBuf<'_>) -> Result<(), tonic::Status> {
        dst.put_slice(&item);
        Ok(())
    }
}

impl Decoder for RawDecoder {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn decode(&mut self, src: &mut DecodeBuf<'_>) -> Result<Option<Vec<u8>>, tonic::Status> {
        let v = src.chunk().to_vec();
        src.advance(v.len());
        Ok(Some(v))
    }
}

impl Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawEncoder;
    type Decoder = RawDecoder;
    fn encoder(&mut self) -> RawEncoder {
        RawEncoder
    }
    fn decoder(&mut self) -> RawDecoder {
        RawDecoder
    }
}

async fn raw_submit(url: &str, body: Vec<u8>) -> tonic::Status {
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.expect("ready");
    let mut req = tonic::Request::new(body);
    req.metadata_mut().insert("authorization", format!("Bearer {TOKEN}").parse().expect("ascii"));
    let path =
        tonic::codegen::http::uri::PathAndQuery::from_static("/cgps.v1.Coordinator/SubmitRun");
    grpc.unary(req, path, RawCodec).await.expect_err("garbage must be refused")
}

/// Submits and expects INVALID_ARGUMENT with a violation whose field starts with `field`.
async fn expect_field(
    c: &mut pb::coordinator_client::CoordinatorClient<cgps_proto::client::AuthChannel>,
    case: &str,
    config_toml: String,
    field: &str,
) {
    let s = c
        .submit_run(pb::SubmitRunRequest {
            run_id: format!("bad-{}", case.replace(' ', "-")),
            config_toml,
        })
        .await
        .expect_err(case);
    assert_eq!(s.code(), Code::InvalidArgument, "{case}: {s:?}");
    let v = field_violations(&s);
    assert_eq!(v.len(), 1, "{case}: one field violation: {s:?}");
    assert!(v[0].0.starts_with(field), "{case}: field {:?} should start with {field:?}", v[0].0);
    assert!(s.message().contains(&v[0].0), "{case}: the message names the field: {}", s.message());
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_requests_get_the_right_status_and_disturb_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let token_file = dir.path().join("token");
    std::fs::write(&token_file, format!("{TOKEN}\n")).expect("token file");
    let token_arg = token_file.to_str().expect("utf-8");
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        free_port(),
        &["--auth-token-file", token_arg, "--max-active-runs", "1"],
        &[],
    );
    let _workers: Vec<Worker> = (0..2)
        .map(|_| {
            Worker::start(dir.path(), &coordinator.url, 1, &["--auth-token-file", token_arg], &[])
        })
        .collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    // A worker with the wrong token never joins, and both sides say why.
    let wrong_file = dir.path().join("wrong-token");
    std::fs::write(&wrong_file, "not-the-token\n").expect("token file");
    let wrong_arg = wrong_file.to_str().expect("utf-8");
    let refused =
        Worker::start(dir.path(), &coordinator.url, 1, &["--auth-token-file", wrong_arg], &[]);
    let said = refused.proc.wait_log("refused this worker's token", Duration::from_secs(20));
    assert!(said.contains("Unauthenticated"), "{said}");
    let said = coordinator.proc.wait_log("bad bearer token", Duration::from_secs(20));
    assert!(said.contains("127.0.0.1:"), "the coordinator names the peer: {said}");
    drop(refused);
    // A worker of another protocol version is refused, and the coordinator says so.
    let options = cgps_proto::client::ClientOptions { tls: None, token: Some(TOKEN.into()) };
    let channel = cgps_proto::client::lazy_channel(&coordinator.url, &options).expect("channel");
    let refusal = cgps_proto::client::registry(channel.clone())
        .register(pb::RegisterRequest {
            worker_id: "from-the-future".into(),
            advertise_url: "http://127.0.0.1:9".into(),
            max_jobs: 1,
            protocol_version: cgps_proto::PROTOCOL_VERSION + 1,
        })
        .await
        .expect_err("another protocol");
    assert_eq!(refusal.code(), Code::FailedPrecondition, "{refusal:?}");
    let said =
        coordinator.proc.wait_log("refused a worker's registration", Duration::from_secs(20));
    assert!(said.contains("from-the-future") && said.contains("127.0.0.1:"), "{said}");
    // An address that does not answer as a worker (here the coordinator's own) is refused
    // at registration, so no job is ever sent there.
    let rogue = cgps_proto::client::registry(channel)
        .register(pb::RegisterRequest {
            worker_id: "rogue-self".into(),
            advertise_url: coordinator.url.clone(),
            max_jobs: 4,
            protocol_version: cgps_proto::PROTOCOL_VERSION,
        })
        .await
        .expect_err("not a worker");
    assert_eq!(rogue.code(), Code::Unavailable, "{rogue:?}");
    assert!(rogue.message().contains("does not serve cgps.v1.Worker"), "{rogue:?}");
    let said = coordinator.proc.wait_log("rogue-self", Duration::from_secs(20));
    assert!(said.contains("refused a worker's registration"), "{said}");
    let mut c = clients::coordinator(&coordinator.url, Some(TOKEN));

    let good = config("swimmer-slow.toml");
    submit(&mut c, "good", &good).await;
    // One active run at a time on this coordinator: another is refused while "good" runs,
    // and "good" itself can still be resubmitted (idempotently).
    let second = c
        .submit_run(pb::SubmitRunRequest {
            run_id: "second".into(),
            config_toml: config("swimmer-tiny.toml"),
        })
        .await;
    let second = second.expect_err("over the limit");
    assert_eq!(second.code(), Code::ResourceExhausted, "{second:?}");
    let again = c
        .submit_run(pb::SubmitRunRequest { run_id: "good".into(), config_toml: good.clone() })
        .await
        .expect("the same run again");
    assert!(!again.into_inner().created);

    let tiny = config("swimmer-tiny.toml");
    let with = |find: &str, replace: &str| {
        assert!(tiny.contains(find), "the test config holds {find:?}");
        tiny.replacen(find, replace, 1)
    };
    expect_field(
        &mut c,
        "nan eta",
        with("[cgps]\n", "[cgps.duals]\neta = nan\n\n[cgps]\n"),
        "config.cgps.duals.eta",
    )
    .await;
    expect_field(
        &mut c,
        "inf std",
        with("hidden = [5]", "hidden = [5]\ninit_std = inf"),
        "config.cgps.policy.init_std",
    )
    .await;
    expect_field(
        &mut c,
        "negative std",
        with("hidden = [5]", "hidden = [5]\nmin_std = -0.1"),
        "config.cgps.policy.min_std",
    )
    .await;
    expect_field(
        &mut c,
        "negative iterations",
        with("iterations = 2", "iterations = -2"),
        "config.cgps.iterations",
    )
    .await;
    expect_field(
        &mut c,
        "unknown task",
        with("kind = \"swimmer\"", "kind = \"hexapod\""),
        "config.task.robot",
    )
    .await;
    expect_field(
        &mut c,
        "zero horizon",
        with("horizon = 30", "horizon = 0"),
        "config.task.horizon",
    )
    .await;
    // Limits a job would hit on the worker are checked at submit.
    expect_field(
        &mut c,
        "a billion samples",
        with("samples_per_condition = 4", "samples_per_condition = 1000000000"),
        "config.cgps.samples_per_condition",
    )
    .await;
    // A run that alone needs more memory than the coordinator's budget for all runs (8 GiB):
    // 30 conditions of 100000 steps hold about 10 GiB of trajectory distributions.
    let many = format!(
        "{}{}",
        with("horizon = 30", "horizon = 100000"),
        "\n[[task.train]]\ninitial = { seed = 9 }\n".repeat(28)
    );
    expect_field(&mut c, "more memory than the budget", many, "config.task.horizon").await;
    // Under every count limit, but a result that no job message can carry.
    expect_field(
        &mut c,
        "results too large for one message",
        with("samples_per_condition = 4", "samples_per_condition = 90000"),
        "config.cgps.samples_per_condition",
    )
    .await;
    expect_field(
        &mut c,
        "too many inner iterations",
        with("samples_per_condition = 4", "samples_per_condition = 4\ninner_iterations = 100000"),
        "config.cgps.inner_iterations",
    )
    .await;
    expect_field(&mut c, "typo", with("iterations = 2", "iteratons = 2"), "config.cgps").await;
    expect_field(&mut c, "not toml", "[task\nrobot = ".to_string(), "config").await;
    expect_field(
        &mut c,
        "large config",
        format!("{tiny}\n# {}\n", "x".repeat(2 << 20)),
        "config_toml",
    )
    .await;

    let bad_id = c
        .submit_run(pb::SubmitRunRequest { run_id: "../escape".into(), config_toml: tiny.clone() })
        .await;
    let bad_id = bad_id.expect_err("path-like id");
    assert_eq!(bad_id.code(), Code::InvalidArgument);
    assert_eq!(field_violations(&bad_id)[0].0, "run_id");
    // An id no run can have is a bad request, not an unknown run, on every call that takes one.
    let bad_get = c.get_run(pb::GetRunRequest { run_id: "../x".into() }).await;
    let bad_get = bad_get.expect_err("path-like id");
    assert_eq!(bad_get.code(), Code::InvalidArgument, "{bad_get:?}");
    assert_eq!(field_violations(&bad_get)[0].0, "run_id");
    let bad_cancel = c.cancel_run(pb::CancelRunRequest { run_id: String::new() }).await;
    assert_eq!(bad_cancel.expect_err("empty id").code(), Code::InvalidArgument);
    let unknown = c.get_run(pb::GetRunRequest { run_id: "no-such-run".into() }).await;
    assert_eq!(unknown.expect_err("unknown").code(), Code::NotFound);

    // Over the server's message limit (sent by a client without the limit): refused by the
    // transport before any handler runs.
    let huge = prost::Message::encode_to_vec(&pb::SubmitRunRequest {
        run_id: "huge".into(),
        config_toml: "#".repeat(5 << 20),
    });
    let huge = raw_submit(&coordinator.url, huge).await;
    assert_eq!(huge.code(), Code::OutOfRange, "{huge:?}");
    // The client's own limit refuses it before sending.
    let local = c
        .submit_run(pb::SubmitRunRequest {
            run_id: "huge".into(),
            config_toml: "#".repeat(5 << 20),
        })
        .await;
    assert!(local.is_err());

    // Bytes that are not a protobuf message.
    let garbage = raw_submit(&coordinator.url, vec![0xff; 64]).await;
    assert_eq!(garbage.code(), Code::Internal, "{garbage:?}");
    assert!(
        garbage.message().contains("decode") || garbage.message().contains("invalid"),
        "{garbage:?}"
    );

    // Tokens: missing and wrong are UNAUTHENTICATED, on every method.
    let mut anonymous = clients::coordinator(&coordinator.url, None);
    let s = anonymous.list_runs(pb::ListRunsRequest {}).await.expect_err("no token");
    assert_eq!(s.code(), Code::Unauthenticated);
    let s = anonymous
        .submit_run(pb::SubmitRunRequest { run_id: "x".into(), config_toml: tiny.clone() })
        .await;
    assert_eq!(s.expect_err("no token").code(), Code::Unauthenticated);
    let mut wrong = clients::coordinator(&coordinator.url, Some("test-token-5b1e"));
    let s =
        wrong.get_run(pb::GetRunRequest { run_id: "good".into() }).await.expect_err("wrong token");
    assert_eq!(s.code(), Code::Unauthenticated);

    // Health stays open and SERVING.
    let (code, out) = run_cli(&["health", &format!("127.0.0.1:{}", coordinator.port)]);
    assert_eq!(code, Some(0), "{out}");

    // Nothing was created, the good run finishes, and only its jobs were dispatched.
    watch_all(&mut c, "good", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "good").await.state(), pb::RunState::Succeeded);
    let runs = c.list_runs(pb::ListRunsRequest {}).await.expect("list").into_inner().runs;
    assert_eq!(runs.iter().map(|r| r.run_id.as_str()).collect::<Vec<_>>(), vec!["good"]);
    let m = prometheus::parse(&prometheus::scrape(&coordinator.metrics).expect("scrape"))
        .expect("valid text");
    assert_eq!(
        m.value("cgps_jobs_dispatched_total", &[]),
        Some(6.0),
        "3 iterations x 2 conditions of the good run"
    );
}

/// Runs that fit the memory budget alone but not together: the second is refused with
/// `RESOURCE_EXHAUSTED` while the first is active, and the message says how much each needs.
#[tokio::test(flavor = "multi_thread")]
async fn runs_over_the_memory_budget_together_are_resource_exhausted() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = config("swimmer-slow.toml");
    let need = cgps_coordinator::RunConfig::parse(&text).expect("parses").memory_bytes();
    let budget = format!("{}", 1.5 * need as f64 / (1u64 << 30) as f64);
    let coordinator = Coordinator::start(
        dir.path(),
        &dir.path().join("data"),
        free_port(),
        &["--memory-budget-gib", &budget],
        &[],
    );
    let mut c = clients::coordinator(&coordinator.url, None);
    submit(&mut c, "first", &text).await;
    let second = c
        .submit_run(pb::SubmitRunRequest { run_id: "second".into(), config_toml: text.clone() })
        .await
        .expect_err("over the budget beside the first");
    assert_eq!(second.code(), Code::ResourceExhausted, "{second:?}");
    assert!(second.message().contains("budget"), "{second:?}");
    let cancel = c.cancel_run(pb::CancelRunRequest { run_id: "first".into() }).await;
    cancel.expect("cancelled");
    // Once the first has ended, the same run fits.
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        let again = c
            .submit_run(pb::SubmitRunRequest { run_id: "second".into(), config_toml: text.clone() })
            .await;
        match again {
            Ok(_) => break,
            Err(s)
                if s.code() == Code::ResourceExhausted && std::time::Instant::now() < deadline =>
            {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(s) => panic!("the second run should fit once the first ended: {s:?}"),
        }
    }
}
