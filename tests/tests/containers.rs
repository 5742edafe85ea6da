//! The image and the stack as containers, for real, with podman: `deploy/image.sh` builds the
//! image (its base from `debootstrap` when podman lacks it) and `deploy/podman.sh up` starts a
//! coordinator on its volume and two workers on a bridge network of their own, with the
//! compose file's command lines. A swimmer run is submitted from the host (the published
//! loopback port) and from a container; then, each on a run of its own, a worker container is
//! killed mid-job, the coordinator container is stopped and started again mid-run, and a
//! worker is disconnected from the network mid-job and reconnected. Every run ends with the
//! policy of the first, bit for bit, which is also the policy of `cgps train`. The health
//! checks pass for both roles, the containers run as the uid the Kubernetes manifests expect,
//! and their logs are JSON lines whose job lines carry the trace id of their run.
//!
//! Jaeger, Prometheus and Grafana are not started: their images cannot be had without a
//! registry, and `deploy/podman.sh` runs only the cgps part of the compose stack.
//!
//! Where podman cannot run containers (not installed, no privilege) the test says so on stderr
//! and ends; with `CGPS_REQUIRE_CONTAINERS=1` (set by `.ci/run`) that is a failure instead.

use std::collections::BTreeSet;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use cgps_proto::pb;
use cgps_testkit::procs::{cgps_bin, free_port, repo};
use cgps_tests::clients::{
    self, get_run, policy_bits, submit, wait_running, wait_workers, watch_all,
    watch_to_first_iteration, workers_alive,
};
use cgps_tests::{config, prometheus};
use serde::Deserialize as _;

const TOKEN: &str = "container-test-token";

/// Iterations of each run: long enough that every fault lands mid-run.
const ITERATIONS: u64 = 30;

/// Says why the test does not run, loudly (outside the harness's capture), or fails when
/// containers are required.
fn skip(why: &str) {
    if std::env::var_os("CGPS_REQUIRE_CONTAINERS").is_some_and(|v| v == "1") {
        panic!("containers are required (CGPS_REQUIRE_CONTAINERS=1) but {why}");
    }
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED container test: {why}");
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn describe(what: &str, out: &Output) -> String {
    format!(
        "{what}: {}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// One stack of `deploy/podman.sh`, named after this test process; taken down (volume and
/// image too) on drop.
struct Stack {
    name: String,
    image: String,
    port: u16,
    runtime: Option<PathBuf>,
}

impl Stack {
    fn new() -> Self {
        let name = format!("cgps-test-{}", std::process::id());
        // The scripts' choice of runtime (see deploy/podman-lib.sh).
        let runtime = std::env::var_os("CGPS_PODMAN_RUNTIME").map(PathBuf::from).or_else(|| {
            ["/usr/sbin/runc", "/usr/bin/runc"].iter().map(PathBuf::from).find(|p| p.exists())
        });
        Stack { image: format!("localhost/{name}:latest"), name, port: free_port(), runtime }
    }

    fn podman(&self, args: &[&str]) -> Output {
        let mut cmd = Command::new("podman");
        if let Some(r) = &self.runtime {
            cmd.arg("--runtime").arg(r);
        }
        cmd.args(args).output().expect("podman runs")
    }

    fn must(&self, args: &[&str]) -> String {
        let out = self.podman(args);
        assert!(out.status.success(), "{}", describe(&format!("podman {}", args.join(" ")), &out));
        stdout(&out)
    }

    fn script(&self, script: &str, args: &[&str]) -> Output {
        Command::new("bash")
            .arg(repo().join("deploy").join(script))
            .args(args)
            .env("CGPS_STACK", &self.name)
            .env("CGPS_IMAGE", &self.image)
            .env("CGPS_PORT", self.port.to_string())
            .env("CGPS_AUTH_TOKEN", TOKEN)
            .output()
            .expect("bash runs")
    }

    fn script_must(&self, script: &str, args: &[&str]) -> Output {
        let out = self.script(script, args);
        assert!(
            out.status.success(),
            "{}",
            describe(&format!("{script} {}", args.join(" ")), &out)
        );
        out
    }

    fn coordinator(&self) -> String {
        format!("{}-coordinator", self.name)
    }

    fn worker(&self, k: usize) -> String {
        format!("{}-worker-{k}", self.name)
    }

    /// A container's address on the stack's network, which the host can reach.
    fn ip(&self, container: &str) -> String {
        let format =
            format!("{{{{(index .NetworkSettings.Networks \"{}\").IPAddress}}}}", self.name);
        self.must(&["inspect", "--format", &format, container])
    }

    fn coordinator_metrics(&self) -> String {
        format!("{}:9100", self.ip(&self.coordinator()))
    }

    fn healthy(&self, container: &str) -> bool {
        self.podman(&["healthcheck", "run", container]).status.success()
    }

    fn wait_healthy(&self, container: &str) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !self.healthy(container) {
            assert!(Instant::now() < deadline, "{container} not healthy within 60 s");
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// The real uid of a container's first process.
    fn uid(&self, container: &str) -> String {
        let status = self.must(&["exec", container, "cat", "/proc/1/status"]);
        let line = status.lines().find(|l| l.starts_with("Uid:")).expect("a Uid line");
        line.split_whitespace().nth(1).expect("the real uid").to_string()
    }

    fn logs(&self, container: &str) -> Vec<serde_json::Value> {
        let out = self.podman(&["logs", container]);
        assert!(out.status.success(), "{}", describe("podman logs", &out));
        // The container's stderr and stdout, both.
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                serde_json::from_str(l).unwrap_or_else(|e| {
                    panic!("{container} logged a line that is not JSON ({e}): {l}")
                })
            })
            .collect()
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        let _ = self.script("podman.sh", &["down", "--volumes"]);
        let _ = self.podman(&["rmi", "-f", &self.image]);
    }
}

/// Can this machine run a container at all? `Err` says why not.
fn podman_works() -> Result<(), String> {
    let out =
        Command::new("podman").args(["info", "--format", "{{.Host.OCIRuntime.Name}}"]).output();
    match out {
        Err(e) => Err(format!("podman is not installed ({e})")),
        Ok(o) if !o.status.success() => Err(describe("podman info", &o)),
        Ok(_) => Ok(()),
    }
}

fn sha256(path: &Path) -> String {
    let out = Command::new("sha256sum").arg(path).output().expect("sha256sum runs");
    stdout(&out).split_whitespace().next().expect("a digest").to_string()
}

/// The host's cgps binary, against the stack's published port, with the stack's token.
fn host_cgps(args: &[&str]) -> Output {
    Command::new(cgps_bin()).args(args).env("CGPS_AUTH_TOKEN", TOKEN).output().expect("cgps runs")
}

fn retried(metrics: &str) -> f64 {
    let m = prometheus::parse(&prometheus::scrape(metrics).expect("scrape")).expect("valid text");
    m.value("cgps_jobs_retried_total", &[]).expect("retry counter")
}

#[tokio::test(flavor = "multi_thread")]
async fn the_image_runs_the_stack_and_survives_kills_restarts_and_disconnects() {
    if let Err(why) = podman_works() {
        return skip(&why);
    }
    let stack = Stack::new();
    let dir = tempfile::tempdir().expect("temp dir");

    // --- the image ------------------------------------------------------------------------
    let started = Instant::now();
    let bin = cgps_bin();
    let built = stack
        .script("image.sh", &["--binary", bin.to_str().expect("UTF-8"), "--tag", &stack.image]);
    if !built.status.success() && String::from_utf8_lossy(&built.stderr).contains("needs root") {
        return skip("the base image is missing and building it needs root");
    }
    assert!(built.status.success(), "{}", describe("deploy/image.sh", &built));
    let size: u64 = stack
        .must(&["image", "inspect", "--format", "{{.Size}}", &stack.image])
        .parse()
        .expect("a size");
    eprintln!(
        "image {}: {} MB, built in {:.1} s (observability services not started: no registry)",
        stack.image,
        size / 1_000_000,
        started.elapsed().as_secs_f64()
    );

    let phase = |what: &str| eprintln!("[{:6.1} s] {what}", started.elapsed().as_secs_f64());
    phase("image built");

    // --- the stack ------------------------------------------------------------------------
    stack.script_must("podman.sh", &["up", "--workers", "2"]);
    let coordinator = stack.coordinator();
    let workers = [stack.worker(1), stack.worker(2)];
    for c in std::iter::once(&coordinator).chain(&workers) {
        assert!(stack.healthy(c), "{c}: podman healthcheck run reports unhealthy");
    }
    // The coordinator's check is the image's own HEALTHCHECK.
    let test =
        stack.must(&["inspect", "--format", "{{json .Config.Healthcheck.Test}}", &coordinator]);
    assert_eq!(test, r#"["CMD","cgps","health","127.0.0.1:50051"]"#);

    // The uid the manifests run as (runAsUser), and the one the processes have.
    let manifests = [("coordinator.yaml", &coordinator), ("worker.yaml", &workers[0])];
    for (file, container) in manifests {
        let text =
            std::fs::read_to_string(repo().join("deploy/k8s/base").join(file)).expect("manifest");
        let want = serde_yaml_ng::Deserializer::from_str(&text)
            .map(|d| serde_yaml_ng::Value::deserialize(d).expect("YAML"))
            .find_map(|d| d["spec"]["template"]["spec"]["securityContext"]["runAsUser"].as_u64())
            .unwrap_or_else(|| panic!("{file} sets no runAsUser"))
            .to_string();
        assert_eq!(stack.uid(container), want, "{container} runs as the uid of {file}");
        assert_ne!(want, "0");
    }

    let url = format!("http://127.0.0.1:{}", stack.port);
    let mut c = clients::coordinator(&url, Some(TOKEN));
    let metrics = stack.coordinator_metrics();
    wait_workers(&metrics, 2.0, Duration::from_secs(30));
    let text = config("swimmer-slow.toml")
        .replace("iterations = 3", &format!("iterations = {ITERATIONS}"));
    assert!(text.contains(&format!("iterations = {ITERATIONS}")));
    let config_path = dir.path().join("swimmer.toml");
    std::fs::write(&config_path, &text).expect("write the config");

    phase("stack up");
    // --- from the host, and the same config trained by `cgps train` -----------------------
    submit(&mut c, "from-host", &text).await;
    watch_all(&mut c, "from-host", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "from-host").await.state(), pb::RunState::Succeeded);
    let reference = policy_bits(&mut c, "from-host").await;
    let exported = dir.path().join("from-host.json");
    let out = host_cgps(&[
        "export",
        "from-host",
        "--coordinator",
        &url,
        "--out",
        exported.to_str().expect("UTF-8"),
    ]);
    assert!(out.status.success(), "{}", describe("cgps export", &out));
    let train_dir = dir.path().join("train");
    let out = host_cgps(&[
        "train",
        config_path.to_str().expect("UTF-8"),
        "--workers",
        "2",
        "--no-progress",
        "--out",
        train_dir.to_str().expect("UTF-8"),
    ]);
    assert!(out.status.success(), "{}", describe("cgps train", &out));
    let (containerized, trained) = (sha256(&exported), sha256(&train_dir.join("policy.json")));
    eprintln!("policy sha256: containers {containerized}, cgps train {trained}");
    assert_eq!(containerized, trained, "the containers' policy file is cgps train's");

    phase("runs from the host and cgps train done");
    // --- from a container -----------------------------------------------------------------
    let out = stack.script_must(
        "podman.sh",
        &["submit", config_path.to_str().expect("UTF-8"), "--run-id", "from-container"],
    );
    let events = String::from_utf8_lossy(&out.stderr);
    assert!(events.contains("finished all its iterations"), "{}", describe("submit", &out));
    assert_eq!(policy_bits(&mut c, "from-container").await, reference);

    phase("run from a container done");
    // --- a worker container killed mid-job ------------------------------------------------
    let before = retried(&metrics);
    submit(&mut c, "worker-killed", &text).await;
    wait_running(&format!("{}:9101", stack.ip(&workers[0])));
    stack.must(&["kill", &workers[0]]);
    let events = watch_all(&mut c, "worker-killed", 0, Duration::from_secs(300)).await;
    assert_eq!(
        get_run(&mut c, "worker-killed").await.state(),
        pb::RunState::Succeeded,
        "{events:?}"
    );
    assert_eq!(policy_bits(&mut c, "worker-killed").await, reference, "bitwise the first policy");
    assert!(retried(&metrics) > before, "the killed worker's job was retried");
    stack.must(&["start", &workers[0]]);
    stack.wait_healthy(&workers[0]);
    wait_workers(&metrics, 2.0, Duration::from_secs(30));

    phase("worker kill done");
    // --- the coordinator container stopped and started on its volume, mid-run -------------
    submit(&mut c, "coordinator-restarted", &text).await;
    drop(watch_to_first_iteration(&mut c, "coordinator-restarted").await);
    stack.must(&["stop", "--time", "20", &coordinator]);
    phase("coordinator stopped");
    stack.must(&["start", &coordinator]);
    stack.wait_healthy(&coordinator);
    let resumed = get_run(&mut c, "coordinator-restarted").await;
    assert!(
        resumed.completed_iterations < ITERATIONS,
        "the restart was not mid-run ({} iterations done)",
        resumed.completed_iterations
    );
    let metrics = stack.coordinator_metrics();
    let events = watch_all(&mut c, "coordinator-restarted", 0, Duration::from_secs(300)).await;
    let run = get_run(&mut c, "coordinator-restarted").await;
    assert_eq!(run.state(), pb::RunState::Succeeded, "{events:?}");
    assert_eq!(run.completed_iterations, ITERATIONS);
    assert_eq!(
        policy_bits(&mut c, "coordinator-restarted").await,
        reference,
        "bitwise the first policy"
    );
    wait_workers(&metrics, 2.0, Duration::from_secs(30));

    phase("coordinator restart done");
    // --- a worker disconnected from the network mid-job, then reconnected ------------------
    let before = retried(&metrics);
    submit(&mut c, "worker-disconnected", &text).await;
    wait_running(&format!("{}:9101", stack.ip(&workers[0])));
    stack.must(&["network", "disconnect", &stack.name, &workers[0]]);
    let deadline = Instant::now() + Duration::from_secs(60);
    while workers_alive(&metrics) != Some(1.0) {
        assert!(Instant::now() < deadline, "the disconnected worker was never dropped");
        std::thread::sleep(Duration::from_millis(100));
    }
    phase("disconnected worker dropped");
    stack.must(&["network", "connect", &stack.name, &workers[0]]);
    wait_workers(&metrics, 2.0, Duration::from_secs(60));
    let events = watch_all(&mut c, "worker-disconnected", 0, Duration::from_secs(300)).await;
    assert_eq!(
        get_run(&mut c, "worker-disconnected").await.state(),
        pb::RunState::Succeeded,
        "{events:?}"
    );
    assert_eq!(
        policy_bits(&mut c, "worker-disconnected").await,
        reference,
        "bitwise the first policy"
    );
    assert!(retried(&metrics) > before, "the cut worker's job went elsewhere");

    phase("disconnect done");
    // --- logs -----------------------------------------------------------------------------
    let coordinator_traces: BTreeSet<String> = stack
        .logs(&coordinator)
        .iter()
        .filter_map(|l| l.get("trace_id").and_then(|t| t.as_str()).map(str::to_string))
        .collect();
    assert!(!coordinator_traces.is_empty(), "no coordinator line carries a trace id");
    for w in &workers {
        let jobs: Vec<serde_json::Value> =
            stack.logs(w).into_iter().filter(|l| l["fields"]["message"] == "job done").collect();
        assert!(!jobs.is_empty(), "{w} logged no job");
        for job in &jobs {
            let trace =
                job["trace_id"].as_str().unwrap_or_else(|| panic!("{w}: no trace id in {job}"));
            assert!(trace.len() == 32 && trace.bytes().all(|b| b.is_ascii_hexdigit()), "{trace}");
            assert!(
                coordinator_traces.contains(trace),
                "{w}'s job line is in trace {trace}, which no coordinator line is in"
            );
        }
    }
    phase("logs checked");
    drop(stack);
    phase("stack down");
}
