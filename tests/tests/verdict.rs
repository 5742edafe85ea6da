//! The verdict of a finished run over the real service: a coordinator and a worker process
//! train a tiny swimmer run; the run publishes the final policy's task test once, just before
//! its last state change; `GetRun` carries it (also after a coordinator restart, from the
//! checkpoint); its costs are the ones the last iteration recorded; and `cgps watch` and
//! `cgps submit --wait` end with it and exit by it under `--require-success`.

use std::time::Duration;

use cgps_core::verdict::Verdict;
use cgps_proto::pb;
use cgps_testkit::procs::{cgps_bin, free_port};
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{self, get_run, iterations, submit, wait_workers, watch_all};
use cgps_tests::config;

#[tokio::test(flavor = "multi_thread")]
async fn a_finished_run_carries_its_verdict_in_events_get_run_and_exit_status() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (data, port) = (dir.path().join("data"), free_port());
    let mut coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let _worker = Worker::start(dir.path(), &coordinator.url, 1, &[], &[]);
    wait_workers(&coordinator.metrics, 1.0, Duration::from_secs(20));

    let mut c = clients::coordinator(&coordinator.url, None);
    submit(&mut c, "judged", &config("swimmer-tiny.toml")).await;
    let events = watch_all(&mut c, "judged", 0, Duration::from_secs(120)).await;

    // One verdict event, right before the final state change.
    let kinds: Vec<&str> = events
        .iter()
        .map(|e| match &e.kind {
            Some(pb::run_event::Kind::Iteration(_)) => "iteration",
            Some(pb::run_event::Kind::State(_)) => "state",
            Some(pb::run_event::Kind::Verdict(_)) => "verdict",
            None => "none",
        })
        .collect();
    assert_eq!(kinds.iter().filter(|k| **k == "verdict").count(), 1, "{kinds:?}");
    assert_eq!(&kinds[kinds.len() - 2..], ["verdict", "state"], "{kinds:?}");

    // GetRun's verdict: every condition, with the costs of the last iteration's record.
    let run = get_run(&mut c, "judged").await;
    assert_eq!(run.state(), pb::RunState::Succeeded);
    let wire = run.verdict.clone().expect("a finished run has a verdict");
    let verdict = Verdict::try_from(wire.clone()).expect("the verdict decodes");
    assert_eq!(verdict.iteration, 2);
    let last = iterations(&events).pop().expect("records");
    let train: Vec<_> =
        verdict.conditions.iter().filter(|c| c.split == cgps_core::Split::Train).collect();
    let test: Vec<_> =
        verdict.conditions.iter().filter(|c| c.split == cgps_core::Split::Test).collect();
    assert_eq!((train.len(), test.len()), (2, 1));
    for (i, c) in train.iter().enumerate() {
        assert_eq!(c.condition, i);
        assert_eq!(c.q_cost, Some(last.cost_q[i]), "q's cost of the last iteration");
        assert_eq!(c.policy_cost, last.cost_policy[i], "the same rollout as the evaluation");
    }
    assert_eq!(test[0].q_cost, None);
    assert_eq!(test[0].policy_cost, last.cost_policy_test[0]);
    assert!(!verdict.criterion.is_empty());
    for c in &verdict.conditions {
        assert!(c.mean_forward_velocity.is_finite());
        assert!(!c.fell, "the swimmer never falls");
        assert_eq!(c.passed, c.mean_forward_velocity >= 0.8 * 0.4, "{c:?}");
    }

    // `cgps watch` ends with the verdict; --require-success exits 3 exactly when the policy
    // fails the task test, and without it a finished run exits 0.
    let watch = |extra: &[&str]| {
        std::process::Command::new(cgps_bin())
            .args(["watch", "judged", "--coordinator", &coordinator.url])
            .args(extra)
            .output()
            .expect("cgps watch runs")
    };
    let plain = watch(&[]);
    let text = String::from_utf8_lossy(&plain.stdout).to_string();
    assert_eq!(plain.status.code(), Some(0), "{text}");
    let last_line = text.lines().last().expect("output");
    assert!(last_line.contains("finished all its iterations"), "{last_line}");
    assert!(last_line.contains(&verdict.summary()), "{last_line}");
    assert_eq!(text.lines().filter(|l| l.starts_with("held-out")).count(), 1, "{text}");
    let strict = watch(&["--require-success"]);
    assert_eq!(strict.status.code(), Some(if verdict.solved() { 0 } else { 3 }));

    // `cgps submit --wait` of a run whose policy cannot swim yet (one iteration): exit 3.
    let short = dir.path().join("short.toml");
    std::fs::write(&short, config("swimmer-tiny.toml").replace("iterations = 2", "iterations = 1"))
        .expect("write config");
    let submitted = std::process::Command::new(cgps_bin())
        .arg("submit")
        .arg(&short)
        .args(["--run-id", "short", "--wait", "--require-success"])
        .args(["--coordinator", &coordinator.url])
        .output()
        .expect("cgps submit runs");
    let stderr = String::from_utf8_lossy(&submitted.stderr);
    let short_run = get_run(&mut c, "short").await;
    let short_verdict =
        Verdict::try_from(short_run.verdict.expect("verdict")).expect("the verdict decodes");
    assert!(!short_verdict.solved(), "one iteration of a 30-step swimmer does not swim");
    assert_eq!(submitted.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("does NOT solve the task"), "{stderr}");

    // After a restart the verdict comes from the checkpoint, unchanged.
    coordinator.proc.kill();
    let coordinator = Coordinator::start(dir.path(), &data, port, &[], &[]);
    let mut c = clients::coordinator(&coordinator.url, None);
    let again = get_run(&mut c, "judged").await;
    assert_eq!(again.verdict, Some(wire), "the verdict survives a restart");
    let replay = watch_all(&mut c, "judged", 0, Duration::from_secs(20)).await;
    assert_eq!(replay.len(), events.len(), "a resumed, finished run publishes nothing new");
}
