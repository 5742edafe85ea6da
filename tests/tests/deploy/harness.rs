//! The harness of `deploy_entrypoint.rs`: the deploy files, the Dockerfile reader, the rewrite
//! of container addresses and paths to loopback ports and scratch directories, and the
//! processes started from the deploy files' command lines.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

pub use cgps_testkit::procs::Proc;
use cgps_testkit::procs::{cgps_bin, free_port, http_get, repo, run_with_limit};

// ------------------------------------------------------------------------------------------
// Files
// ------------------------------------------------------------------------------------------

/// A file under `deploy/`, read whole.
pub fn deploy_file(rel: &str) -> String {
    let path = repo().join("deploy").join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

// ------------------------------------------------------------------------------------------
// Dockerfile
// ------------------------------------------------------------------------------------------

/// A Dockerfile split into instructions (continuation lines joined, comments dropped).
pub fn dockerfile_instructions(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut current = String::new();
    for line in text.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with('#') || (current.is_empty() && trimmed.is_empty()) {
            continue;
        }
        if let Some(head) = trimmed.strip_suffix('\\') {
            current.push_str(head);
            current.push(' ');
            continue;
        }
        current.push_str(trimmed);
        let (word, rest) = current.split_once(' ').unwrap_or((&current, ""));
        out.push((word.to_uppercase(), rest.trim().to_string()));
        current.clear();
    }
    out
}

/// The JSON list of strings of an exec-form instruction: `["cgps", "health", "..."]`.
pub fn json_strings(text: &str) -> Vec<String> {
    serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("expected an exec-form JSON list of strings in {text:?}: {e}"))
}

/// The instruction's argument, the last one wins as in Docker.
pub fn last_instruction<'a>(instructions: &'a [(String, String)], word: &str) -> &'a str {
    instructions
        .iter()
        .rev()
        .find(|(w, _)| w == word)
        .map(|(_, rest)| rest.as_str())
        .unwrap_or_else(|| panic!("no {word} in deploy/Dockerfile"))
}

/// `ENV A=1 B=2` of the runtime stage (after the last `FROM`).
pub fn dockerfile_env(instructions: &[(String, String)]) -> BTreeMap<String, String> {
    let last_from = instructions.iter().rposition(|(w, _)| w == "FROM").expect("a FROM");
    let mut env = BTreeMap::new();
    for (_, rest) in instructions[last_from..].iter().filter(|(w, _)| w == "ENV") {
        for pair in rest.split_whitespace() {
            let (k, v) = pair.split_once('=').unwrap_or_else(|| panic!("ENV without `=`: {pair}"));
            env.insert(k.to_string(), env_word(v));
        }
    }
    env
}

/// An `ENV` value: bare, or in one pair of double quotes. Anything that needs the shell's
/// quoting rules (single quotes, escapes, spaces) is refused rather than guessed at.
fn env_word(v: &str) -> String {
    let inner = match v.strip_prefix('"') {
        Some(rest) => rest.strip_suffix('"').unwrap_or_else(|| panic!("unclosed quote: {v}")),
        None => v,
    };
    assert!(
        !inner.contains(['"', '\'', '\\', '$']),
        "ENV value outside what this reader handles: {v}"
    );
    inner.to_string()
}

// ------------------------------------------------------------------------------------------
// From container to loopback
// ------------------------------------------------------------------------------------------

/// What a command line inside a container names that does not exist on this machine, mapped
/// to what stands in for it here: each stack gets its own loopback ports and scratch paths.
pub struct Loopback {
    /// The coordinator's gRPC port.
    pub coordinator_grpc: u16,
    /// The coordinator's metrics port.
    pub coordinator_metrics: u16,
    /// The worker's gRPC port.
    pub worker_grpc: u16,
    /// The worker's metrics port.
    pub worker_metrics: u16,
    /// Nothing listens here: the OTLP endpoint goes nowhere, as when Jaeger is down.
    pub otlp: u16,
    /// Where the container paths (data volume, config, token file) are mapped.
    pub scratch: tempfile::TempDir,
    /// The run config the stack's `cgps submit` sends.
    pub run_config: PathBuf,
}

impl Loopback {
    /// Fresh loopback ports and a scratch directory for one stack.
    pub fn new(tag: &str) -> Self {
        Self {
            coordinator_grpc: free_port(),
            coordinator_metrics: free_port(),
            worker_grpc: free_port(),
            worker_metrics: free_port(),
            otlp: free_port(),
            scratch: tempfile::Builder::new()
                .prefix(&format!("cgps-deploy-{tag}-"))
                .tempdir()
                .expect("creating a scratch directory"),
            run_config: repo().join("deploy/k8s/components/submit-example/run.toml"),
        }
    }

    /// A path inside the scratch directory.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.scratch.path().join(rel)
    }

    /// The (from, to) pairs, most specific first.
    pub fn pairs(&self) -> Vec<(String, String)> {
        let c = format!("127.0.0.1:{}", self.coordinator_grpc);
        let w = format!("127.0.0.1:{}", self.worker_grpc);
        vec![
            ("0.0.0.0:50051".into(), c.clone()),
            ("127.0.0.1:50051".into(), c.clone()),
            ("cgps-coordinator:50051".into(), c.clone()),
            ("coordinator:50051".into(), c),
            ("0.0.0.0:9100".into(), format!("127.0.0.1:{}", self.coordinator_metrics)),
            ("0.0.0.0:50052".into(), w.clone()),
            ("127.0.0.1:50052".into(), w),
            ("0.0.0.0:9101".into(), format!("127.0.0.1:{}", self.worker_metrics)),
            ("jaeger:4317".into(), format!("127.0.0.1:{}", self.otlp)),
            ("/etc/cgps/run/run.toml".into(), self.run_config.display().to_string()),
            ("/etc/cgps/run.toml".into(), self.run_config.display().to_string()),
            ("/etc/cgps/auth".into(), self.path("auth").display().to_string()),
            ("/var/lib/cgps".into(), self.path("data").display().to_string()),
        ]
    }

    /// `s` with every container address and path replaced by its stand-in.
    pub fn rewrite(&self, s: &str) -> String {
        let mut out = s.to_string();
        for (from, to) in self.pairs() {
            out = out.replace(&from, &to);
        }
        for leftover in ["0.0.0.0", "/var/lib/cgps", "/etc/cgps", "coordinator:", "jaeger:", "$("] {
            assert!(
                !out.contains(leftover),
                "`{s}` still names `{leftover}` after the loopback rewrite"
            );
        }
        out
    }

    /// [`Self::rewrite`] on every argument.
    pub fn rewrite_all(&self, args: &[String]) -> Vec<String> {
        args.iter().map(|a| self.rewrite(a)).collect()
    }

    /// [`Self::rewrite`] on every value.
    pub fn rewrite_env(&self, env: &BTreeMap<String, String>) -> BTreeMap<String, String> {
        env.iter().map(|(k, v)| (k.clone(), self.rewrite(v))).collect()
    }

    /// Writes `token` where the stack's token file is mapped.
    pub fn write_token(&self, token: &str) {
        let dir = self.path("auth");
        std::fs::create_dir_all(&dir).expect("auth dir");
        std::fs::write(dir.join("token"), token).expect("writing the token file");
    }
}

// ------------------------------------------------------------------------------------------
// Processes
// ------------------------------------------------------------------------------------------

/// A command with a clean environment: the deploy file's variables, and a PATH that finds
/// `cgps` first (the image has it on PATH, so `sh -c "cgps ..."` must work the same way).
pub fn command(argv: &[String], env: &BTreeMap<String, String>) -> Command {
    let (program, args) = argv.split_first().expect("an empty command line");
    let bin_dir = cgps_bin().parent().expect("binary has a directory").to_path_buf();
    let path = format!("{}:/usr/bin:/bin", bin_dir.display());
    let program =
        if program == "cgps" { cgps_bin().display().to_string() } else { program.clone() };
    let mut cmd = Command::new(program);
    cmd.args(args).env_clear().env("PATH", path).envs(env);
    cmd
}

/// Starts `argv` with `env`, logging to a file in `lo`'s scratch directory.
pub fn spawn(name: &str, argv: &[String], env: &BTreeMap<String, String>, lo: &Loopback) -> Proc {
    Proc::spawn(name, &mut command(argv, env), &lo.path(&format!("{name}.log")))
}

/// Runs a command to the end, killing it after `limit`.
pub fn run(argv: &[String], env: &BTreeMap<String, String>, limit: Duration) -> Output {
    run_with_limit(&mut command(argv, env), limit)
}

/// Repeats the deploy file's own health check until it passes, as Docker and the kubelet do.
pub fn wait_healthy(process: &mut Proc, health: &[String], env: &BTreeMap<String, String>) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        process.assert_alive();
        let out = run(health, env, Duration::from_secs(30));
        if out.status.success() {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{health:?} never passed for {}; last stderr: {}\nprocess log:\n{}",
            process.name,
            String::from_utf8_lossy(&out.stderr),
            process.log_text()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// `cgps submit ... --wait` to the end: it must succeed within the limit.
pub fn submit_and_wait(
    argv: &[String],
    env: &BTreeMap<String, String>,
    stack: &mut [&mut Proc],
) -> String {
    assert!(argv.iter().any(|a| a == "--wait"), "the submit command should wait: {argv:?}");
    let out = run(argv, env, Duration::from_secs(600));
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    if !out.status.success() {
        let logs: Vec<String> =
            stack.iter().map(|p| format!("--- {}:\n{}", p.name, p.log_text())).collect();
        panic!(
            "{argv:?} failed with {}\nstdout:\n{stdout}\nstderr:\n{}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr),
            logs.join("\n")
        );
    }
    for p in stack.iter_mut() {
        p.assert_alive();
    }
    stdout
}

/// Asserts that `/metrics` on `port` answers with Prometheus text naming cgps metrics.
pub fn assert_metrics_served(port: u16, what: &str) {
    let (status, body) = http_get(port, "/metrics").expect("scraping /metrics");
    assert!(status.contains(" 200"), "{what} /metrics answered {status:?}");
    assert!(
        body.lines().any(|l| l.starts_with("cgps_")),
        "{what} /metrics has no cgps_ samples:\n{body}"
    );
}

/// The port of a `host:port` address.
pub fn port_of(addr: &str) -> u16 {
    addr.rsplit(':')
        .next()
        .and_then(|p| p.trim_end_matches('/').parse().ok())
        .unwrap_or_else(|| panic!("no port in {addr:?}"))
}

/// The value after `flag` in a command line.
pub fn flag<'a>(argv: &'a [String], name: &str) -> &'a str {
    argv.windows(2)
        .find(|w| w[0] == name)
        .map(|w| w[1].as_str())
        .unwrap_or_else(|| panic!("no {name} in {argv:?}"))
}

/// The bearer token the deploy stacks are started with.
pub const TEST_TOKEN: &str = "deploy-entrypoint-test-token";
