//! Real `cgps` processes.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The `cgps` binary: `$CGPS_BIN`, or the one built next to this test
/// (`target/<profile>/cgps`). `cargo test` at the workspace root builds it, because the `cgps`
/// package has integration tests of its own; when it is missing (a single package's tests) it
/// is built with the cargo that runs the tests. Looked up once per test process.
pub fn cgps_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(bin) = std::env::var_os("CGPS_BIN") {
            return PathBuf::from(bin);
        }
        let exe = std::env::current_exe().expect("test executable path");
        let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>");
        let bin = dir.join(format!("cgps{}", std::env::consts::EXE_SUFFIX));
        if !bin.exists() {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
            let status = Command::new(cargo)
                .args(["build", "--release", "-p", "cgps", "--locked"])
                .current_dir(repo)
                .status()
                .expect("running cargo build for the cgps binary");
            assert!(status.success(), "cargo build --release -p cgps failed");
        }
        assert!(bin.exists(), "no cgps binary at {}", bin.display());
        bin
    })
    .clone()
}

/// A port free on 127.0.0.1 right now, for a process that is told its address on the command
/// line (and keeps it across a restart).
///
/// Ports are taken below the kernel's ephemeral range (`ip_local_port_range`), never from it:
/// a port from `bind(127.0.0.1:0)` is released before the child binds it, and in that window
/// the kernel may hand the same number to any outgoing connection as its source port. Below
/// the range only another listener can take it, and each candidate is checked by binding it.
/// A process never hands out the same port twice; the start differs per test process.
pub fn free_port() -> u16 {
    use std::sync::Mutex;
    static NEXT: Mutex<Option<u32>> = Mutex::new(None);
    let low = ephemeral_low().max(12_000);
    let (base, span) = (10_000u32, u32::from(low) - 10_000);
    let mut next = NEXT.lock().unwrap_or_else(|e| e.into_inner());
    let mut offset = next.unwrap_or_else(|| (std::process::id() as u32).wrapping_mul(7919) % span);
    for _ in 0..span {
        let port = (base + offset % span) as u16;
        offset = (offset + 1) % span;
        if TcpListener::bind(("127.0.0.1", port)).is_ok() {
            *next = Some(offset);
            return port;
        }
    }
    panic!("no free port on 127.0.0.1 in {base}..{low}");
}

/// The first port of the kernel's ephemeral range (32768 when it cannot be read).
fn ephemeral_low() -> u16 {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|w| w.parse().ok()))
        .unwrap_or(32_768)
}

/// A child process whose stderr goes to a log file; killed when dropped.
pub struct Proc {
    child: Option<Child>,
    /// The log file (JSON lines).
    pub log: PathBuf,
}

impl Proc {
    /// Starts `cgps args...` with `env`, logging to `log`.
    pub fn start(args: &[String], env: &[(&str, String)], log: &Path) -> Self {
        let file = std::fs::File::create(log).expect("log file");
        let mut cmd = Command::new(cgps_bin());
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(file)
            .env("RUST_LOG", "info");
        for (k, v) in env {
            cmd.env(k, v);
        }
        let child = cmd.spawn().expect("cgps starts");
        Self { child: Some(child), log: log.to_path_buf() }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// SIGKILL, and reap.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then wait for the exit (SIGKILL after `timeout`); returns the exit code.
    pub fn terminate(&mut self, timeout: Duration) -> Option<i32> {
        let mut c = self.child.take()?;
        let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).status();
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = c.try_wait() {
                return status.code();
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until a log line contains `needle`; returns the line.
    pub fn wait_log(&self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(f) = std::fs::File::open(&self.log) {
                for line in BufReader::new(f).lines().map_while(Result::ok) {
                    if line.contains(needle) {
                        return line;
                    }
                }
            }
            assert!(
                Instant::now() < deadline,
                "no log line with {needle:?} in {}:\n{}",
                self.log.display(),
                self.log_text()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The whole log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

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
        let log = dir.join(format!("coordinator-{port}-{}.log", unique()));
        let proc = Proc::start(&args, env, &log);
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
        let (port, metrics_port) = (free_port(), free_port());
        let mut args: Vec<String> = vec![
            "worker".into(),
            "--coordinator".into(),
            coordinator_url.into(),
            "--listen".into(),
            format!("127.0.0.1:{port}"),
            "--advertise".into(),
            format!("http://127.0.0.1:{port}"),
            "--metrics-listen".into(),
            format!("127.0.0.1:{metrics_port}"),
            "--max-jobs".into(),
            max_jobs.to_string(),
            "--log-format".into(),
            "json".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let log = dir.join(format!("worker-{port}.log"));
        let proc = Proc::start(&args, env, &log);
        proc.wait_log("worker listening", Duration::from_secs(20));
        Self { proc, metrics: format!("127.0.0.1:{metrics_port}") }
    }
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
