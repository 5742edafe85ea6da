//! A 5-unit walker run whose initial q_i keep their torques to a 5-dimensional subspace
//! (`[task.init.action_subspace]`), through the real service: `cgps train` with an embedded
//! coordinator and workers over loopback gRPC. The coordinator logs each condition's initial
//! trajectory as it finishes (they are optimized in parallel), q's cost in iteration 0 is
//! close to that of q_i tracking with all six torques, and one worker or two give the same
//! policy file, bit for bit.

use std::path::Path;

use cgps_tests::procs::{cgps_bin, iteration_records};

fn config() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test/walker-subspace-smoke.toml")
}

/// Runs `cgps train` on the smoke config; returns its log (stderr) and the iteration records.
fn train(workers: &str, out: &Path) -> (String, Vec<serde_json::Value>) {
    train_config(&config(), workers, out)
}

fn train_config(config: &Path, workers: &str, out: &Path) -> (String, Vec<serde_json::Value>) {
    let output = std::process::Command::new(cgps_bin())
        .arg("train")
        .arg(config)
        .args(["--workers", workers, "--no-progress", "--log-format", "json", "--out"])
        .arg(out)
        .env("RUST_LOG", "warn,cgps_coordinator=info")
        .output()
        .expect("cgps train runs");
    let log = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "cgps train --workers {workers} failed:\n{log}");
    (log, iteration_records(out))
}

#[test]
fn a_walker_run_starts_from_q_i_in_a_torque_subspace_and_does_not_depend_on_the_worker_count() {
    let dir = tempfile::tempdir().expect("scratch dir");
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    let (log, records) = train("2", &two);
    assert_eq!(records.len(), 2, "one record per iteration");

    // One log line per condition, each naming its condition and DDP iterations.
    let mut conditions: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["fields"]["message"] == "initial trajectory optimized")
        .map(|v| {
            assert!(v["fields"]["ddp_iterations"].as_u64().expect("iterations") >= 1);
            assert_eq!(v["fields"]["of"].as_u64(), Some(2));
            v["fields"]["condition"].as_u64().expect("condition")
        })
        .collect();
    conditions.sort();
    assert_eq!(conditions, [0, 1], "one progress line per condition:\n{log}");

    // The restriction keeps the gait: q_0's costs are within 20% of those of the same run
    // with q_i that track the demonstration with all six torques.
    let costs = |r: &serde_json::Value| -> Vec<f64> {
        r["cost_q"].as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
    };
    let text = std::fs::read_to_string(config()).expect("config");
    let full = dir.path().join("full.toml");
    let without = text.replace("[task.init.action_subspace]\ndimension = 5\n", "");
    assert_ne!(without, text, "the config keeps its subspace section");
    std::fs::write(&full, without).expect("write config");
    let (_, tracked) = train_config(&full, "2", &dir.path().join("full"));
    let (q, q_full) = (costs(&records[0]), costs(&tracked[0]));
    eprintln!("iteration 0: q's costs {q:?}, with six torques {q_full:?}");
    for i in 0..q.len() {
        assert!((q[i] / q_full[i] - 1.0).abs() < 0.2, "condition {i}: {} vs {}", q[i], q_full[i]);
    }

    train("1", &one);
    let policy = |run: &Path| std::fs::read(run.join("policy.json")).expect("policy.json");
    assert!(policy(&one) == policy(&two), "1 and 2 workers gave different policies");
}
