//! `cgps coordinator` and `cgps worker` processes on loopback, and `cgps` runs to the end.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::procs::{Proc, cgps_bin, free_port};

/// A running coordinator.
pub struct Coordinator {
    /// The process.
    pub proc: Proc,
    /// Its gRPC URL.
    pub url: String,
    /// Its `/metrics` address.
    pub metrics: String,
    /// Its gRPC port (kept across restarts).
    pub port: u16,
}

impl Coordinator {
    /// Starts a coordinator on `port` with checkpoints in `data_dir`.
    pub fn start(
        dir: &Path,
        data_dir: &Path,
        port: u16,
        extra: &[&str],
        env: &[(&str, String)],
    ) -> Self {
        let metrics_port = free_port();
        let mut args: Vec<String> = vec![
            "coordinator".into(),
            "--listen".into(),
            format!("127.0.0.1:{port}"),
            "--metrics-listen".into(),
            format!("127.0.0.1:{metrics_port}"),
            "--data-dir".into(),
            data_dir.display().to_string(),
            "--log-format".into(),
            "json".into(),
            "--heartbeat-timeout".into(),
            "2".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        args.extend(no_auth(extra, env));
        let log = dir.join(format!("coordinator-{port}-{}.log", unique()));
        let proc = Proc::spawn("coordinator", &mut cgps(&args, env), &log);
        proc.wait_log("coordinator listening", Duration::from_secs(20));
        Self {
            proc,
            url: format!("http://127.0.0.1:{port}"),
            metrics: format!("127.0.0.1:{metrics_port}"),
            port,
        }
    }
}

/// A running worker.
pub struct Worker {
    /// The process.
    pub proc: Proc,
    /// Its `/metrics` address.
    pub metrics: String,
}

impl Worker {
    /// Starts a worker of `max_jobs` slots registered with `coordinator_url`.
    pub fn start(
        dir: &Path,
        coordinator_url: &str,
        max_jobs: usize,
        extra: &[&str],
        env: &[(&str, String)],
    ) -> Self {
        Self::spawn(dir, coordinator_url, max_jobs, "http", free_port(), extra, env)
    }

    /// Starts a worker of one slot that serves TLS with `cert` and `key` on a fresh port and
    /// advertises it as https://; returns it and that port.
    pub fn start_tls(
        dir: &Path,
        coordinator_url: &str,
        cert: &Path,
        key: &Path,
        extra: &[&str],
    ) -> (Self, u16) {
        let port = free_port();
        let (cert, key) = (cert.display().to_string(), key.display().to_string());
        let mut args = vec!["--tls-cert", cert.as_str(), "--tls-key", key.as_str()];
        args.extend(extra);
        (Self::spawn(dir, coordinator_url, 1, "https", port, &args, &[]), port)
    }

    fn spawn(
        dir: &Path,
        coordinator_url: &str,
        max_jobs: usize,
        scheme: &str,
        port: u16,
        extra: &[&str],
        env: &[(&str, String)],
    ) -> Self {
        let metrics_port = free_port();
        let mut args: Vec<String> = vec![
            "worker".into(),
            "--coordinator".into(),
            coordinator_url.into(),
            "--listen".into(),
            format!("127.0.0.1:{port}"),
            "--advertise".into(),
            format!("{scheme}://127.0.0.1:{port}"),
            "--metrics-listen".into(),
            format!("127.0.0.1:{metrics_port}"),
            "--max-jobs".into(),
            max_jobs.to_string(),
            "--log-format".into(),
            "json".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        args.extend(no_auth(extra, env));
        let log = dir.join(format!("worker-{port}.log"));
        let proc = Proc::spawn("worker", &mut cgps(&args, env), &log);
        proc.wait_log("worker listening", Duration::from_secs(20));
        Self { proc, metrics: format!("127.0.0.1:{metrics_port}") }
    }
}

/// `--no-auth` for a service started with neither a token file nor `CGPS_AUTH_TOKEN`: the
/// services refuse to serve without authentication unless told to.
fn no_auth(extra: &[&str], env: &[(&str, String)]) -> Option<String> {
    let has_token = extra.contains(&"--auth-token-file")
        || env.iter().any(|(k, _)| *k == "CGPS_AUTH_TOKEN")
        || std::env::var_os("CGPS_AUTH_TOKEN").is_some();
    (!has_token).then(|| "--no-auth".to_string())
}

/// `cgps args...` with `env` on top of this process's environment, logging at info level.
pub fn cgps(args: &[String], env: &[(&str, String)]) -> Command {
    let mut cmd = Command::new(cgps_bin());
    cmd.args(args).env("RUST_LOG", "info");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd
}

fn unique() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

/// Runs `cgps args...` to completion; returns (exit code, stdout).
pub fn run_cli(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(cgps_bin()).args(args).output().expect("cgps runs");
    (out.status.code(), String::from_utf8_lossy(&out.stdout).to_string())
}

/// The iteration records of a finished run directory: the `iteration` field of every line of
/// its `events.jsonl` that has one, in order.
pub fn iteration_records(run_dir: &Path) -> Vec<serde_json::Value> {
    let events = std::fs::read_to_string(run_dir.join("events.jsonl")).expect("events.jsonl");
    events
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("JSON line"))
        .filter_map(|v| v.get("iteration").cloned())
        .collect()
}

/// Runs `cgps train CONFIG --workers N --no-progress --out OUT` to completion (it must succeed)
/// and returns the run's iteration records.
pub fn train_records(config: &Path, workers: &str, out: &Path) -> Vec<serde_json::Value> {
    let status = Command::new(cgps_bin())
        .arg("train")
        .arg(config)
        .args(["--workers", workers, "--no-progress", "--out"])
        .arg(out)
        .status()
        .expect("cgps train runs");
    assert!(status.success(), "cgps train --workers {workers} failed");
    iteration_records(out)
}

/// A JSON array of numbers as f64s.
pub fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect()
}
