//! The README's first command, as a newcomer types it: `cgps train configs/swimmer.toml`
//! (the release binary, the default number of workers). The run must end with a verdict
//! that says the swimmer swims, and `cgps eval` on the saved policy must agree on every
//! training and held-out condition. It takes a few minutes on two cores.

use std::path::Path;
use std::process::Command;

use cgps_testkit::procs::cgps_bin;
use cgps_testkit::services::run_cli;

#[test]
fn the_readme_swimmer_trains_a_policy_that_swims_on_every_condition() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(repo.join("README.md")).expect("README.md");
    assert!(
        readme.contains("cargo run --release -p cgps -- train configs/swimmer.toml"),
        "the README's first command is the one this test runs"
    );
    let dir = tempfile::tempdir().expect("scratch dir");
    let out = dir.path().join("swimmer");
    let run = Command::new(cgps_bin())
        .current_dir(&repo)
        .args(["train", "configs/swimmer.toml", "--no-progress", "--require-success", "--out"])
        .arg(&out)
        .output()
        .expect("cgps train runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(run.status.code(), Some(0), "cgps train --require-success failed");
    let last = stdout.lines().last().expect("output");
    assert!(
        last.contains("finished all its iterations") && last.contains("the policy SOLVES the task"),
        "the last line is the verdict: {last}"
    );
    assert_eq!(stdout.lines().filter(|l| l.starts_with("iteration ")).count(), 120);

    // The run directory's verdict: six conditions, each passed, with costs and velocities.
    let verdict: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("verdict.json")).expect("verdict.json"),
    )
    .expect("verdict.json is JSON");
    assert_eq!(verdict["solved"], true);
    let conditions = verdict["conditions"].as_array().expect("conditions");
    assert_eq!(conditions.len(), 6);
    for c in conditions {
        assert_eq!(c["passed"], true, "{c}");
        assert!(c["mean_forward_velocity"].as_f64().expect("velocity") >= 0.32, "{c}");
        let held_out = c["split"] == "test";
        assert_eq!(c["q_cost"].is_null(), held_out, "q's cost exists for training only: {c}");
    }
    let events = std::fs::read_to_string(out.join("events.jsonl")).expect("events.jsonl");
    assert_eq!(events.lines().filter(|l| l.contains("\"verdict\"")).count(), 1);

    // `cgps eval` on the saved policy agrees, condition by condition.
    let policy = out.join("policy.json");
    let (code, table) = run_cli(&[
        "eval",
        "--policy",
        policy.to_str().expect("utf-8 path"),
        "--config",
        repo.join("configs/swimmer.toml").to_str().expect("utf-8 path"),
    ]);
    eprintln!("{table}");
    assert_eq!(code, Some(0));
    let rows: Vec<&str> =
        table.lines().filter(|l| l.starts_with("train") || l.starts_with("held-out")).collect();
    assert_eq!(rows.len(), 6, "{table}");
    for (row, c) in rows.iter().zip(conditions) {
        assert!(row.trim_end().ends_with("passed"), "{row}");
        let cost: f64 = row.split_whitespace().nth(2).expect("cost").parse().expect("number");
        let recorded = c["policy_cost"].as_f64().expect("cost");
        assert!((cost - recorded).abs() <= 1e-3 * recorded, "{row} vs {c}");
    }
}
