//! A run still in its start-up (the initial trajectories, minutes of compute for a long walker
//! horizon) is cancelled at once, its start-up's compute stops within seconds, and a small run
//! submitted beside it starts and finishes.

use std::io::Write as _;
use std::time::{Duration, Instant};

use cgps_proto::pb;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{self, get_run, submit, watch_all};
use cgps_tests::config;

/// The walker tracking its demonstration over 20 000 steps on two conditions: its DDP runs for
/// minutes before the run's first iteration.
const LONG_START: &str = "[task]\nhorizon = 20000\n[task.robot]\nkind = \"walker\"\n\
    [[task.train]]\ninitial = { seed = 1, position_std = 0.01 }\n\
    [[task.train]]\ninitial = { seed = 2, position_std = 0.01 }\n\
    [cgps]\niterations = 1\nsamples_per_condition = 2\n[cgps.policy]\nhidden = [5]\n";

#[tokio::test(flavor = "multi_thread")]
async fn a_starting_run_is_cancelled_at_once_and_does_not_hold_up_another() {
    let dir = tempfile::tempdir().expect("temp dir");
    let coordinator =
        Coordinator::start(dir.path(), &dir.path().join("data"), free_port(), &[], &[]);
    let _worker = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    let mut c = clients::coordinator(&coordinator.url, None);

    submit(&mut c, "long", LONG_START).await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert_eq!(get_run(&mut c, "long").await.state, pb::RunState::Pending as i32);
    let asked = Instant::now();
    let reply = c
        .cancel_run(pb::CancelRunRequest { run_id: "long".into() })
        .await
        .expect("cancel")
        .into_inner();
    let took = asked.elapsed();
    assert_eq!(reply.state, pb::RunState::Cancelled as i32, "the reply is the state it led to");
    assert!(took < Duration::from_secs(1), "cancelled in {took:?}");

    // The long start-up's compute stops too: its threads see the run's cancel flag.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !coordinator.proc.log_text().contains("start-up work stopped after the run was cancelled")
    {
        assert!(
            Instant::now() < deadline,
            "the start-up's compute still runs 20 s after the cancel"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let stopped = asked.elapsed();
    let _ =
        writeln!(std::io::stderr().lock(), "start-up compute stopped {stopped:?} after the cancel");

    // A small run starts and ends.
    let started = Instant::now();
    submit(&mut c, "small", &config("swimmer-tiny.toml")).await;
    let events = watch_all(&mut c, "small", 0, Duration::from_secs(120)).await;
    let run = get_run(&mut c, "small").await;
    assert_eq!(run.state, pb::RunState::Succeeded as i32, "{events:?}");
    assert!(started.elapsed() < Duration::from_secs(90), "took {:?}", started.elapsed());
    assert_eq!(get_run(&mut c, "long").await.state, pb::RunState::Cancelled as i32);

    // The coordinator's peak memory so far, with the long start-up's and the small run's
    // work, stays under the admission estimate of the two runs together.
    let status = std::fs::read_to_string(format!("/proc/{}/status", coordinator.proc.pid()))
        .expect("the coordinator's /proc status");
    let peak_kib: usize = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmHWM");
    let estimate = [LONG_START.to_string(), config("swimmer-tiny.toml")]
        .iter()
        .map(|t| cgps_coordinator::RunConfig::parse(t).expect("parses").memory_bytes())
        .sum::<usize>();
    let mut err = std::io::stderr().lock();
    let _ = writeln!(
        err,
        "coordinator peak memory {} MiB; admission estimate of the two runs {} MiB",
        peak_kib >> 10,
        estimate >> 20
    );
    assert!(peak_kib << 10 < estimate, "peak {peak_kib} KiB against an estimate of {estimate} B");
}
