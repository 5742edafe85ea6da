//! Every command has a useful `--help`, and the binary this package builds is the one the
//! cross-crate process tests in `tests/` run.

use std::process::Command;

const COMMANDS: [&str; 11] = [
    "train",
    "coordinator",
    "worker",
    "health",
    "submit",
    "watch",
    "runs",
    "cancel",
    "export",
    "eval",
    "render",
];

#[test]
fn every_command_has_help_with_its_flags() {
    let bin = env!("CARGO_BIN_EXE_cgps");
    let top = Command::new(bin).arg("--help").output().expect("cgps runs");
    assert!(top.status.success());
    let top = String::from_utf8_lossy(&top.stdout);
    for c in COMMANDS {
        assert!(top.contains(c), "top-level help lists {c}");
        let out = Command::new(bin).args([c, "--help"]).output().expect("cgps runs");
        assert!(out.status.success(), "{c} --help exits 0");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.lines().count() > 4, "{c} --help says something:\n{text}");
    }
    let coordinator = String::from_utf8_lossy(
        &Command::new(bin).args(["coordinator", "--help"]).output().expect("runs").stdout,
    )
    .to_string();
    for flag in [
        "--listen",
        "--metrics-listen",
        "--data-dir",
        "--auth-token-file",
        "--tls-cert",
        "--job-timeout",
    ] {
        assert!(coordinator.contains(flag), "coordinator --help lists {flag}");
    }
    assert!(coordinator.contains("[alias: --dashboard-listen]"), "{coordinator}");
    assert!(coordinator.contains("[default: 127.0.0.1:9100]"), "the dashboard on loopback");
    let train = String::from_utf8_lossy(
        &Command::new(bin).args(["train", "--help"]).output().expect("runs").stdout,
    )
    .to_string();
    assert!(train.contains("--dashboard-listen") && train.contains("[default: 127.0.0.1:0]"));
}

#[test]
fn health_of_nothing_listening_exits_1() {
    let out = Command::new(env!("CARGO_BIN_EXE_cgps"))
        .args(["health", "127.0.0.1:1", "--timeout", "1"])
        .output()
        .expect("cgps runs");
    assert_eq!(out.status.code(), Some(1));
}
