//! `configs/walker.toml`, the walker config a user starts from, shortened to fit CI: the same
//! config with a 1.2 s horizon and three iterations, trained with `cgps train`. Its verdict
//! must show no fall on any training or held-out condition. (The whole config, 3 s and 50
//! iterations, is the Figure 1 run `configs/walker-10.toml`; docs/RESULTS.md has its verdict.)

use std::path::Path;
use std::process::Command;

use cgps_testkit::procs::cgps_bin;

#[test]
fn the_readme_walker_shortened_does_not_fall_on_any_condition() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(repo.join("configs/walker.toml")).expect("walker.toml");
    let mut config: toml::Table = toml::from_str(&text).expect("TOML");
    let task = config.get_mut("task").and_then(|t| t.as_table_mut()).expect("[task]");
    task.insert("horizon".into(), toml::Value::Integer(120));
    let cgps = config.get_mut("cgps").and_then(|t| t.as_table_mut()).expect("[cgps]");
    cgps.insert("iterations".into(), toml::Value::Integer(3));
    let dir = tempfile::tempdir().expect("scratch dir");
    let path = dir.path().join("walker-short.toml");
    std::fs::write(&path, toml::to_string(&config).expect("TOML")).expect("write config");

    let out = dir.path().join("run");
    let run = Command::new(cgps_bin())
        .arg("train")
        .arg(&path)
        .args(["--workers", "2", "--no-progress", "--out"])
        .arg(&out)
        .output()
        .expect("cgps train runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(run.status.code(), Some(0), "the run finished");
    assert_eq!(stdout.lines().filter(|l| l.starts_with("iteration ")).count(), 3);

    let verdict: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("verdict.json")).expect("verdict.json"),
    )
    .expect("JSON");
    let conditions = verdict["conditions"].as_array().expect("conditions");
    assert_eq!(conditions.len(), 6, "four training and two held-out conditions");
    for c in conditions {
        assert!(c["failure"].is_null(), "the rollout ran to the end: {c}");
        assert_eq!(c["fell"], false, "{c}");
        assert!(c["mean_forward_velocity"].as_f64().expect("velocity") > 0.3, "walks: {c}");
    }
}
