//! Network partitions, not just kills: the coordinator and two workers each in a network
//! namespace of their own, joined by a bridge, with a swimmer run across them. A worker's link
//! is cut in the middle of its job (the link taken down: no reset, its packets vanish) and
//! healed; then the coordinator is cut from every worker for longer than the heartbeat
//! timeout, and healed. The run finishes with the policy of a run without faults, bit for bit,
//! and no job is dispatched beyond the retries of the lost ones.
//!
//! Namespaces need root. Where they cannot be created the test says so on stderr (outside the
//! test harness's capture, so that it shows in every run) and ends there.

use std::io::Write as _;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use cgps_proto::pb;
use cgps_testkit::procs::{Proc, cgps_bin};
use cgps_tests::clients::{
    self, get_run, policy_bits, submit, wait_running, wait_workers, watch_all, workers_alive,
};
use cgps_tests::{config, prometheus};

/// Iterations of each run: enough that the faulted run is still going after both faults and
/// the re-registrations between them, on an idle machine too.
const ITERATIONS: u64 = 80;

/// The coordinator's ports inside its namespace.
const GRPC_PORT: u16 = 50051;
const METRICS_PORT: u16 = 9100;

/// Runs `ip args`, and says whether it worked (its stderr on failure).
fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

fn must(args: &[&str]) {
    ip(args).unwrap_or_else(|e| panic!("{e}"));
}

/// Three namespaces (coordinator, worker 1, worker 2) on a bridge in the coordinator's, and a
/// link from this process's namespace to the bridge for the test's own client. Removed on drop.
struct Net {
    coordinator: String,
    workers: [String; 2],
    /// The coordinator's side of each worker's link (on the bridge).
    worker_links: [String; 2],
    host_link: String,
    /// 10.78.S.0/24.
    subnet: u8,
}

impl Net {
    fn create() -> Result<Self, String> {
        let id = std::process::id() % 10_000;
        let subnet = (20 + id % 200) as u8;
        let coordinator = format!("cgps-p{id}-c");
        let workers = [format!("cgps-p{id}-w1"), format!("cgps-p{id}-w2")];
        ip(&["netns", "add", &coordinator])?;
        let net = Self {
            coordinator,
            workers: workers.clone(),
            worker_links: [format!("p{id}c1"), format!("p{id}c2")],
            host_link: format!("p{id}h"),
            subnet,
        };
        for w in &workers {
            ip(&["netns", "add", w])?;
        }
        let c = net.coordinator.as_str();
        must(&["-n", c, "link", "set", "lo", "up"]);
        must(&["-n", c, "link", "add", "br0", "type", "bridge"]);
        must(&["-n", c, "addr", "add", &format!("{}/24", net.addr(1)), "dev", "br0"]);
        must(&["-n", c, "link", "set", "br0", "up"]);
        for (i, w) in workers.iter().enumerate() {
            let (near, far) = (&net.worker_links[i], format!("p{id}w{}", i + 1));
            must(&["link", "add", near, "type", "veth", "peer", "name", &far]);
            must(&["link", "set", near, "netns", c]);
            must(&["link", "set", &far, "netns", w]);
            must(&["-n", c, "link", "set", near, "master", "br0", "up"]);
            must(&["-n", w, "link", "set", "lo", "up"]);
            must(&["-n", w, "addr", "add", &format!("{}/24", net.addr(2 + i as u8)), "dev", &far]);
            must(&["-n", w, "link", "set", &far, "up"]);
        }
        let far = format!("p{id}hb");
        must(&["link", "add", &net.host_link, "type", "veth", "peer", "name", &far]);
        must(&["link", "set", &far, "netns", c]);
        must(&["-n", c, "link", "set", &far, "master", "br0", "up"]);
        must(&["addr", "add", &format!("{}/24", net.addr(254)), "dev", &net.host_link]);
        must(&["link", "set", &net.host_link, "up"]);
        Ok(net)
    }

    fn addr(&self, host: u8) -> String {
        format!("10.78.{}.{host}", self.subnet)
    }

    /// Takes worker `i`'s link down (`up` false) or brings it back.
    fn link(&self, i: usize, up: bool) {
        let state = if up { "up" } else { "down" };
        must(&["-n", &self.coordinator, "link", "set", &self.worker_links[i], state]);
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        let _ = ip(&["link", "del", &self.host_link]);
        for ns in self.workers.iter().chain([&self.coordinator]) {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

/// `cgps args…` inside namespace `ns`, logging to `log`.
fn spawn_in(ns: &str, name: &str, args: &[String], log: &Path) -> Proc {
    let mut cmd = Command::new("ip");
    cmd.args(["netns", "exec", ns]).arg(cgps_bin()).args(args).env("RUST_LOG", "info");
    let proc = Proc::spawn(name, &mut cmd, log);
    proc.wait_log("listening", Duration::from_secs(20));
    proc
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn partitions_and_heals_leave_the_policy_bitwise_unchanged() {
    let net = match Net::create() {
        Ok(net) => net,
        Err(e) => {
            let mut err = std::io::stderr().lock();
            let _ = writeln!(err, "SKIPPED partition test: network namespaces unavailable: {e}");
            return;
        }
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (caddr, grpc) = (net.addr(1), format!("{}:{GRPC_PORT}", net.addr(1)));
    let metrics = format!("{caddr}:{METRICS_PORT}");
    let data = dir.path().join("data").display().to_string();
    let coordinator_args = strings(&[
        "coordinator",
        "--listen",
        &grpc,
        "--metrics-listen",
        &metrics,
        "--data-dir",
        &data,
        "--heartbeat-timeout",
        "2",
        "--log-format",
        "json",
        "--no-auth",
    ]);
    let _coordinator =
        spawn_in(&net.coordinator, "coordinator", &coordinator_args, &dir.path().join("c.log"));
    let url = format!("http://{grpc}");
    let mut workers = Vec::new();
    let mut worker_metrics = Vec::new();
    for (i, ns) in net.workers.iter().enumerate() {
        let addr = net.addr(2 + i as u8);
        let wm = format!("{addr}:{METRICS_PORT}");
        let args = strings(&[
            "worker",
            "--coordinator",
            &url,
            "--listen",
            &format!("{addr}:{GRPC_PORT}"),
            "--advertise",
            &format!("http://{addr}:{GRPC_PORT}"),
            "--metrics-listen",
            &wm,
            "--max-jobs",
            "1",
            "--log-format",
            "json",
            "--no-auth",
        ]);
        let log = dir.path().join(format!("w{}.log", i + 1));
        workers.push(spawn_in(ns, "worker", &args, &log));
        worker_metrics.push(wm);
    }
    wait_workers(&metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&url, None);
    let text = config("swimmer-slow.toml")
        .replace("iterations = 3", &format!("iterations = {ITERATIONS}"));
    assert!(text.contains(&format!("iterations = {ITERATIONS}")));

    submit(&mut c, "reference", &text).await;
    watch_all(&mut c, "reference", 0, Duration::from_secs(300)).await;
    assert_eq!(get_run(&mut c, "reference").await.state(), pb::RunState::Succeeded);
    let reference = policy_bits(&mut c, "reference").await;

    submit(&mut c, "partitioned", &text).await;
    // Worker 1's link is cut while it computes a job, for longer than the heartbeat timeout:
    // the coordinator drops it and gives the job to worker 2. Healed, worker 1 joins again.
    wait_running(&worker_metrics[0]);
    net.link(0, false);
    std::thread::sleep(Duration::from_secs(4));
    assert_eq!(workers_alive(&metrics), Some(1.0), "the cut worker was dropped");
    net.link(0, true);
    wait_workers(&metrics, 2.0, Duration::from_secs(60));
    // The coordinator cut from every worker, with a job running, for longer than the timeout.
    let running = worker_metrics.iter().position(|m| {
        prometheus::scrape(m)
            .ok()
            .and_then(|t| prometheus::parse(&t).ok())
            .and_then(|p| p.value("cgps_worker_jobs_running", &[]))
            .is_some_and(|r| r >= 1.0)
    });
    if running.is_none() {
        assert_eq!(get_run(&mut c, "partitioned").await.state(), pb::RunState::Running);
        wait_running(&worker_metrics[1]);
    }
    net.link(0, false);
    net.link(1, false);
    std::thread::sleep(Duration::from_secs(4));
    assert_eq!(workers_alive(&metrics), Some(0.0), "every worker was dropped");
    assert_eq!(get_run(&mut c, "partitioned").await.state(), pb::RunState::Running);
    net.link(0, true);
    net.link(1, true);

    let events = watch_all(&mut c, "partitioned", 0, Duration::from_secs(300)).await;
    let run = get_run(&mut c, "partitioned").await;
    assert_eq!(run.state(), pb::RunState::Succeeded, "events: {events:?}");
    assert_eq!(run.completed_iterations, ITERATIONS);
    let iterations = clients::iterations(&events);
    let numbers: Vec<u64> = iterations.iter().map(|r| r.iteration).collect();
    assert_eq!(numbers, (0..ITERATIONS).collect::<Vec<_>>(), "each iteration applied once");
    assert_eq!(policy_bits(&mut c, "partitioned").await, reference, "bitwise the no-fault policy");

    let m = prometheus::parse(&prometheus::scrape(&metrics).expect("scrape")).expect("text");
    let retried = m.value("cgps_jobs_retried_total", &[]).expect("retry counter");
    assert!(retried >= 2.0, "both cuts lost a running job ({retried} retried)");
    assert_eq!(m.value("cgps_jobs_failed_total", &[]), Some(0.0));
    let dispatched = m.value("cgps_jobs_dispatched_total", &[]).expect("dispatch counter");
    let jobs = (2 * 2 * ITERATIONS) as f64;
    assert_eq!(dispatched, jobs + retried, "2 runs × the iterations × 2 conditions, plus retries");
    drop(workers);
}
