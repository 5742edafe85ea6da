//! The Figure 1 pipeline in CI: a shortened swimmer run through the real service (`cgps
//! train`: an embedded coordinator and two workers over loopback gRPC) whose policy cost and
//! KL must fall, and `cgps experiment` on it writing its plot and results page.

use std::path::Path;

use cgps_testkit::procs::cgps_bin;
use cgps_testkit::services::run_cli;

fn configs() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test")
}

fn mean(v: &serde_json::Value) -> f64 {
    let xs: Vec<f64> = v.as_array().expect("array").iter().filter_map(|x| x.as_f64()).collect();
    assert!(!xs.is_empty(), "empty per-condition list");
    xs.iter().sum::<f64>() / xs.len() as f64
}

#[test]
fn shortened_swimmer_run_lowers_policy_cost_and_kl() {
    let out = tempfile::tempdir().expect("scratch dir");
    let run = out.path().join("run");
    let status = std::process::Command::new(cgps_bin())
        .arg("train")
        .arg(configs().join("swimmer-smoke.toml"))
        .args(["--workers", "2", "--no-progress", "--out"])
        .arg(&run)
        .status()
        .expect("cgps train runs");
    assert!(status.success(), "cgps train failed");

    let events = std::fs::read_to_string(run.join("events.jsonl")).expect("events.jsonl");
    let records: Vec<serde_json::Value> = events
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("JSON line"))
        .filter_map(|v| v.get("iteration").cloned())
        .collect();
    assert_eq!(records.len(), 8, "one record per iteration");
    let (first, last) = (&records[0], &records[records.len() - 1]);
    let (cost0, cost1) = (mean(&first["cost_policy"]), mean(&last["cost_policy"]));
    let (kl0, kl1) = (mean(&first["kl"]), mean(&last["kl"]));
    eprintln!("policy cost {cost0} -> {cost1}, KL {kl0} -> {kl1}");
    assert!(cost1 < cost0, "the policy's cost did not fall: {cost0} -> {cost1}");
    assert!(kl1 < kl0, "the KL did not fall: {kl0} -> {kl1}");
    for file in ["policy.json", "progress.csv", "cost.svg", "config.toml"] {
        assert!(run.join(file).exists(), "{file} missing from the run directory");
    }

    // `cgps eval` of the saved policy reproduces the run's last evaluation on every training
    // condition, and reports a velocity and the task's verdict for each.
    let (code, table) = run_cli(&[
        "eval",
        "--policy",
        &run.join("policy.json").display().to_string(),
        "--config",
        &run.join("config.toml").display().to_string(),
    ]);
    assert_eq!(code, Some(0), "cgps eval failed:\n{table}");
    let train: Vec<Vec<&str>> = table
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.first() == Some(&"train"))
        .collect();
    let recorded = last["cost_policy"].as_array().expect("cost_policy list");
    assert_eq!(train.len(), recorded.len(), "one eval row per training condition:\n{table}");
    for (row, want) in train.iter().zip(recorded) {
        assert_eq!(
            row.len(),
            8,
            "split, condition, policy cost, q cost, ratio, velocity, fell, task:\n{table}"
        );
        let cost: f64 = row[2].parse().expect("a cost");
        let want = want.as_f64().expect("a number");
        // The table prints four decimals.
        assert!((cost - want).abs() <= 1e-4 + 1e-5 * want.abs(), "eval {cost} vs run {want}");
        let _velocity: f64 = row[5].parse().expect("a velocity");
        assert!(["no", "yes"].contains(&row[6]), "fell {:?}", row[6]);
        assert!(["passed", "slow", "fell"].contains(&row[7]), "task {:?}", row[7]);
    }
}

#[test]
fn experiment_writes_plot_and_results_page() {
    let out = tempfile::tempdir().expect("scratch dir");
    let spec = out.path().join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "max_cost = 1000.0\nmethods = [\"cgps\", \"dagger\"]\n[[task]]\nname = \"smoke\"\nconfig = \"{}\"\n",
            configs().join("swimmer-smoke.toml").display()
        ),
    )
    .expect("spec");
    let results = out.path().join("docs").join("RESULTS.md");
    let status = std::process::Command::new(cgps_bin())
        .arg("experiment")
        .arg(&spec)
        .arg("--out")
        .arg(out.path().join("runs"))
        .arg("--results")
        .arg(&results)
        .args(["--workers", "2"])
        .status()
        .expect("cgps experiment runs");
    assert!(status.success(), "cgps experiment failed");
    let page = std::fs::read_to_string(&results).expect("results page");
    assert!(page.contains("| smoke | cgps |"), "{page}");
    assert!(page.contains("| smoke | dagger |"), "{page}");
    let plot = std::fs::read_to_string(out.path().join("docs/results/smoke.svg")).expect("plot");
    assert_eq!(
        plot.matches("<polyline").count(),
        5,
        "cgps and dagger on training and held-out conditions, and the initial example"
    );
    assert!(out.path().join("docs/results/smoke-cgps-train.svg").exists(), "CGPS rollout render");
    assert!(Path::new(&out.path().join("runs/smoke/dagger/run/policy.json")).exists());
}
