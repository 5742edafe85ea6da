//! A 5-unit walker run in the stance frame (`[task] stance_frame`, the demonstration with a
//! fixed ankle torque sum), through the real service: `cgps train` with an embedded
//! coordinator and workers over loopback gRPC. The coordinator gives the policy the task's
//! mirror, the workers receive it over gRPC, and the saved policy carries it. π and q agree
//! in iteration 0, and one worker or two give the same policy file, bit for bit.

use std::path::Path;

use cgps_core::policy::GaussianMlpPolicy;
use cgps_testkit::services::{numbers, train_records};

fn config() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test/walker-stance-smoke.toml")
}

fn train(workers: &str, out: &Path) -> Vec<serde_json::Value> {
    train_records(&config(), workers, out)
}

#[test]
fn a_stance_frame_run_keeps_its_mirror_and_does_not_depend_on_the_worker_count() {
    let dir = tempfile::tempdir().expect("scratch dir");
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    let records = train("2", &two);
    assert_eq!(records.len(), 2, "one record per iteration");
    let first = &records[0];
    let (q, pi) = (numbers(&first["cost_q"]), numbers(&first["cost_policy"]));
    eprintln!("iteration 0: q {q:?}, policy {pi:?}");
    for i in 0..q.len() {
        assert!((pi[i] / q[i] - 1.0).abs() < 0.1, "condition {i}: policy {} vs q {}", pi[i], q[i]);
    }

    let policy = GaussianMlpPolicy::load(two.join("policy.json")).expect("policy loads");
    let mirror = policy.mirror().expect("the policy has the task's mirror");
    assert_eq!(mirror.switch, 18, "the stance-leg feature follows the 18 physical entries");
    assert!(!policy.input_indices().contains(&18), "the stance leg is not an input");
    assert_eq!(policy.widths()[1], 5);

    train("1", &one);
    let bytes = |run: &Path| std::fs::read(run.join("policy.json")).expect("policy.json");
    assert!(bytes(&one) == bytes(&two), "1 and 2 workers gave different policies");
}
