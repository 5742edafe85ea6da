//! A walker run that starts from the policy fitted to the demonstration, with q_i that follow
//! it (`[task.init.demo_policy] follow_policy = true`), through the real service: `cgps train`
//! with an embedded coordinator and workers over loopback gRPC. The run starts where the
//! fitted policy is: π and q agree in iteration 0, more closely than when the q_i track the
//! demonstration instead. One worker or two give the same policy file, bit for bit.

use std::path::Path;

use cgps_testkit::services::{numbers, train_records as train};

fn config() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test/walker-follow-smoke.toml")
}

#[test]
fn a_walker_run_starts_from_the_fitted_policy_and_does_not_depend_on_the_worker_count() {
    let dir = tempfile::tempdir().expect("scratch dir");
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    let records = train(&config(), "2", &two);
    assert_eq!(records.len(), 2, "one record per iteration");

    // q_0 is the fitted policy's own linearization, so after iteration 0 the two still agree:
    // π's cost is within 10% of q's and the KL is small on both conditions.
    let first = &records[0];
    let (q, pi, kl) =
        (numbers(&first["cost_q"]), numbers(&first["cost_policy"]), numbers(&first["kl"]));
    eprintln!("iteration 0: q {q:?}, policy {pi:?}, KL {kl:?}");
    for i in 0..q.len() {
        assert!((pi[i] / q[i] - 1.0).abs() < 0.1, "condition {i}: policy {} vs q {}", pi[i], q[i]);
        assert!(kl[i] < 1.0, "condition {i}: KL {} nats per step", kl[i]);
    }

    // The same run with q_i that track the demonstration with DDP instead starts further from
    // the policy.
    let text = std::fs::read_to_string(config()).expect("config");
    assert!(text.contains("follow_policy = true"));
    let tracking = dir.path().join("tracking.toml");
    std::fs::write(&tracking, text.replace("follow_policy = true", "follow_policy = false"))
        .expect("write config");
    let tracked = train(&tracking, "2", &dir.path().join("tracked"));
    let kl_tracked = numbers(&tracked[0]["kl"]);
    eprintln!("iteration 0 with tracked q_i: KL {kl_tracked:?}");
    for i in 0..kl.len() {
        assert!(kl[i] < 0.5 * kl_tracked[i], "condition {i}: KL {} vs {}", kl[i], kl_tracked[i]);
    }

    train(&config(), "1", &one);
    let policy = |run: &Path| std::fs::read(run.join("policy.json")).expect("policy.json");
    assert!(policy(&one) == policy(&two), "1 and 2 workers gave different policies");
}
