//! Coordinator restart: SIGKILL the coordinator after an iteration's checkpoint and start it
//! again on the same port and data dir. The run resumes after the checkpointed iteration,
//! GetRun and WatchRun report the truth right after the restart (never a stale RUNNING for a
//! finished run), the workers re-register on their own, and the final policy is bitwise the
//! one of an uninterrupted run.

use std::time::Duration;

use cgps_proto::pb;
use cgps_testkit::procs::free_port;
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{
    self, get_run, iterations, policy_bits, states, submit, wait_workers, watch_all,
    watch_to_first_iteration,
};
use cgps_tests::config;
use tokio_stream::StreamExt;

fn checkpointed_iterations(data: &std::path::Path, run: &str) -> u64 {
    let text = std::fs::read_to_string(data.join("runs").join(run).join("checkpoint.json"))
        .expect("checkpoint exists");
    let v: serde_json::Value = serde_json::from_str(&text).expect("checkpoint is JSON");
    v["cgps"]["run"]["iteration"].as_u64().expect("an iteration counter")
}

#[tokio::test(flavor = "multi_thread")]
async fn restart_after_a_checkpoint_resumes_and_ends_bitwise_equal() {
    let dir = tempfile::tempdir().expect("temp dir");
    let data = dir.path().join("data");
    let port = free_port();
    let mut coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let _workers: Vec<Worker> =
        (0..2).map(|_| Worker::start(dir.path(), &coordinator.url, 1, &[], &[])).collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    let text = config("swimmer-slow.toml");

    submit(&mut c, "uninterrupted", &text).await;
    watch_all(&mut c, "uninterrupted", 0, Duration::from_secs(300)).await;
    let reference = policy_bits(&mut c, "uninterrupted").await;

    // Kill the coordinator as soon as the first iteration's event is out: its checkpoint is
    // on disk by then (events are published after their checkpoint).
    submit(&mut c, "restarted", &text).await;
    let _stream = watch_to_first_iteration(&mut c, "restarted").await;
    coordinator.proc.kill();
    let k = checkpointed_iterations(&data, "restarted");
    assert!((1..3).contains(&k), "killed after iteration {k} of 3");

    coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let mut c = clients::coordinator(&coordinator.url, None);
    let after = get_run(&mut c, "restarted").await;
    assert!(
        matches!(after.state(), pb::RunState::Running | pb::RunState::Succeeded),
        "resumed, not failed: {after:?}"
    );
    assert!(after.completed_iterations >= k);
    let done = get_run(&mut c, "uninterrupted").await;
    assert_eq!(
        done.state(),
        pb::RunState::Succeeded,
        "a finished run stays finished after a restart"
    );
    assert_eq!(done.completed_iterations, 3);

    // The workers find the new coordinator by themselves (heartbeat NOT_FOUND → register).
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(30));
    let events = watch_all(&mut c, "restarted", 0, Duration::from_secs(300)).await;
    // Workers still computing the killed coordinator's jobs refuse the new coordinator's first
    // dispatch (RESOURCE_EXHAUSTED); the job must wait for a free slot, not burn its attempts.
    let refusals = coordinator.proc.log_text().matches("ResourceExhausted").count();
    eprintln!("dispatches refused by workers busy with the killed coordinator's jobs: {refusals}");
    let its: Vec<u64> = iterations(&events).iter().map(|r| r.iteration).collect();
    assert_eq!(its, vec![0, 1, 2], "every iteration exactly once across the restart");
    let st = states(&events);
    let resumed = format!("resumed from the checkpoint after iteration {k}");
    assert!(st.iter().any(|(s, m)| *s == pb::RunState::Running && *m == resumed), "states: {st:?}");
    assert_eq!(st.last().map(|s| s.0), Some(pb::RunState::Succeeded));
    assert_eq!(
        policy_bits(&mut c, "restarted").await,
        reference,
        "final θ bitwise equal to the uninterrupted run"
    );

    // A restart after the end: GetRun says SUCCEEDED at once, WatchRun replays and ends.
    coordinator.proc.kill();
    let coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let mut c = clients::coordinator(&coordinator.url, None);
    let run = get_run(&mut c, "restarted").await;
    assert_eq!(run.state(), pb::RunState::Succeeded);
    let replay = watch_all(&mut c, "restarted", 0, Duration::from_secs(10)).await;
    assert_eq!(replay.len(), events.len(), "the whole history, and the stream ends");
    assert_eq!(policy_bits(&mut c, "restarted").await, reference);
}

/// SIGTERM with a client watching a running run: the watch stream would never end on its own,
/// and a graceful shutdown that waited for it would hang until the supervisor's kill. The
/// coordinator exits within its grace period, and the run resumes on the next start.
#[tokio::test(flavor = "multi_thread")]
async fn sigterm_with_a_watch_stream_open_exits_and_the_run_resumes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let data = dir.path().join("data");
    let port = free_port();
    let mut coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let _worker = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, None);
    let text = config("swimmer-slow.toml").replace("iterations = 3", "iterations = 200");
    submit(&mut c, "watched", &text).await;
    let mut stream = watch_to_first_iteration(&mut c, "watched").await;
    // Far more than the grace period, far less than a run of 200 iterations.
    assert_eq!(
        coordinator.proc.terminate(Duration::from_secs(30)),
        Some(0),
        "the coordinator exits cleanly on SIGTERM with a watcher attached"
    );
    // The watcher sees its stream end (with or without a status), not a hang.
    let ended = tokio::time::timeout(Duration::from_secs(10), async {
        while let Some(Ok(_)) = stream.next().await {}
    })
    .await;
    assert!(ended.is_ok(), "the watch stream did not end when the coordinator exited");

    let coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let mut c = clients::coordinator(&coordinator.url, None);
    let run = get_run(&mut c, "watched").await;
    assert_eq!(run.state(), pb::RunState::Running, "resumed: {run:?}");
}
