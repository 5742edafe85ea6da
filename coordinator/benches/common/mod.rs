//! Shared set-up of the service benchmarks: walker-sized jobs, in-process worker servers on
//! loopback whose compute is replaced by an echo (and an optional fixed sleep), and a
//! scheduler over them. The echo exists in the benchmarks only: it returns a result of the
//! real size (q_i and N samples per step) without running Algorithm 2.

#![allow(dead_code)]

use std::sync::Arc;
use std::time::Duration;

use cgps_coordinator::metrics::Metrics;
use cgps_coordinator::scheduler::Scheduler;
use cgps_coordinator::workers::WorkerPool;
use cgps_core::cgps::{
    JobTimings, JobWork, Objective, OptimizeWork, PolicyConstraint, TrajectoryJob,
    TrajectoryResult, ValidJob,
};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{self, StreamPurpose};
use cgps_core::{InitialState, TrajectoryDistribution, TrajectoryParts};
use cgps_proto::client::ClientOptions;
use cgps_worker::{JobError, JobRunner, WorkerSettings, run_worker};
use nalgebra::{DMatrix, DVector};

/// The walker: n = 18 states, m = 6 actions, T = 500 steps.
pub const WALKER: (usize, usize, usize) = (500, 18, 6);
/// Samples per step of a walker job.
pub const SAMPLES: usize = 10;

/// A valid walker-sized q_i (identity-scaled covariances, smooth nominal).
pub fn walker_q(i: usize) -> TrajectoryDistribution {
    let (t, n, m) = WALKER;
    let spd = |k: usize, s: f64| {
        DMatrix::from_fn(k, k, |a, b| if a == b { s } else { s * 0.01 / (1 + a + b) as f64 })
    };
    let initial =
        InitialState::new(DVector::from_element(n, i as f64 * 0.01), spd(n, 1e-3)).expect("valid");
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat: (0..t).map(|k| DVector::from_fn(n, |a, _| (k + a) as f64 * 1e-3)).collect(),
        u_hat: (0..t).map(|k| DVector::from_fn(m, |a, _| (k * a) as f64 * 1e-4)).collect(),
        big_k: (0..t).map(|_| DMatrix::from_fn(m, n, |a, b| ((a + b) % 5) as f64 * 0.1)).collect(),
        a_cov: (0..t).map(|_| spd(m, 0.5)).collect(),
        s_cov: (0..t).map(|_| spd(n, 0.1)).collect(),
        initial,
    })
    .expect("valid q")
}

/// A walker-sized policy (one hidden layer of 50, 17 inputs).
pub fn walker_policy() -> GaussianMlpPolicy {
    let (_, n, m) = WALKER;
    let config = PolicyConfig { hidden: vec![50], ..PolicyConfig::default() };
    GaussianMlpPolicy::new(
        &config,
        n,
        m,
        (1..n).collect(),
        &mut rng::stream(0, 0, 0, StreamPurpose::PolicyInit),
    )
    .expect("valid policy")
}

/// The CGPS job of condition `i` of iteration `k`.
pub fn walker_job(
    k: u64,
    i: usize,
    q: &TrajectoryDistribution,
    policy: &GaussianMlpPolicy,
) -> ValidJob {
    ValidJob::try_from(TrajectoryJob {
        iteration: k,
        condition: i,
        seed: 1,
        q: q.clone(),
        work: JobWork::Optimize(OptimizeWork {
            objective: Objective::Constrained(Box::new(PolicyConstraint {
                policy: policy.clone(),
                lambda: vec![1.0; q.horizon()],
            })),
            cost_scale: 1.0,
            iterations: 1,
            samples: SAMPLES,
            sample_source: Default::default(),
            traj_opt: Default::default(),
            rollouts: Vec::new(),
        }),
    })
    .expect("a valid walker job")
}

/// Benchmark-only compute: sleeps `sleep`, then returns a real-sized result.
pub struct EchoRunner {
    /// The stand-in for the compute time.
    pub sleep: Duration,
}

impl JobRunner for EchoRunner {
    fn run(&self, _task_spec_json: &str, job: &ValidJob) -> Result<TrajectoryResult, JobError> {
        if !self.sleep.is_zero() {
            std::thread::sleep(self.sleep);
        }
        let count = match &job.work {
            JobWork::Optimize(work) => work.samples,
            JobWork::Rollouts(_) => 0,
        };
        let samples =
            job.q.x_hat().iter().map(|x| DMatrix::from_fn(x.len(), count, |i, _| x[i])).collect();
        Ok(TrajectoryResult {
            iteration: job.iteration,
            condition: job.condition,
            q: job.q.clone(),
            samples,
            rollouts: Vec::new(),
            rollout_draws: Vec::new(),
            nominal_cost: 1.0,
            report: None,
            timings: JobTimings::default(),
        })
    }
}

/// Starts an echo worker of one slot on loopback in this process, serving until `stop` turns
/// true: its URL.
pub async fn start_echo_worker(
    worker_id: &str,
    sleep: Duration,
    mut stop: tokio::sync::watch::Receiver<bool>,
) -> String {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let settings = WorkerSettings {
        worker_id: worker_id.into(),
        // No coordinator: the worker's membership loop retries in the background and the
        // benchmark's pool registers it directly.
        coordinator_url: "http://127.0.0.1:9".into(),
        advertise_url: url.clone(),
        max_jobs: 1,
        token: None,
        tls_ca: None,
        tls: None,
        drain_timeout: Duration::from_secs(1),
    };
    let runner: Arc<dyn JobRunner> = Arc::new(EchoRunner { sleep });
    tokio::spawn(run_worker(settings, listener, None, runner, async move {
        let _ = stop.wait_for(|s| *s).await;
    }));
    url
}

/// A scheduler over workers of one slot each at `urls`, registered directly.
pub fn scheduler_over(urls: &[String]) -> Scheduler {
    let metrics = Arc::new(Metrics::new());
    let pool = WorkerPool::new(ClientOptions::default(), metrics.clone());
    for (w, url) in urls.iter().enumerate() {
        pool.register(&format!("bench-{w}"), url, 1).expect("register");
    }
    Scheduler { pool, metrics, job_timeout: Duration::from_secs(60), max_attempts: 3 }
}

/// Starts `count` in-process workers of one slot each on loopback and a scheduler over them.
pub async fn scheduler_with_workers(
    count: usize,
    sleep: Duration,
) -> (Scheduler, tokio::sync::watch::Sender<bool>) {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut urls = Vec::with_capacity(count);
    for w in 0..count {
        urls.push(start_echo_worker(&format!("bench-{w}"), sleep, stop_rx.clone()).await);
    }
    (scheduler_over(&urls), stop_tx)
}

/// The peak resident set of this process (VmHWM), in MiB.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).map(str::to_string))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|kb| kb.parse::<f64>().ok()))
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The on-CPU time of every live thread of this process (`/proc/self/task/*/schedstat`),
/// seconds; NaN where that file does not exist.
pub fn process_cpu_seconds() -> f64 {
    cpu_seconds_of("self")
}

/// [`process_cpu_seconds`] of process `pid` (`"self"` for this one).
pub fn cpu_seconds_of(pid: &str) -> f64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return f64::NAN };
    let ns: u64 = tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()))
        .sum();
    ns as f64 * 1e-9
}

/// The minor page faults of this process so far (`/proc/self/stat`, field 10); NaN where that
/// file does not exist. Each is a fresh page of a new allocation being touched.
pub fn minor_faults() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        // The command name (field 2) is in parentheses and may hold spaces: count after it.
        .and_then(|s| s.rsplit_once(')').map(|(_, rest)| rest.to_string()))
        .and_then(|rest| rest.split_whitespace().nth(7).and_then(|v| v.parse::<f64>().ok()))
        .unwrap_or(f64::NAN)
}

/// The load average over the last minute (`/proc/loadavg`), as text.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into())
}

/// A checkpoint of `cgps` as the driver writes it, for the benchmarks that time or measure it.
pub fn bench_checkpoint(cgps: cgps_core::cgps::Cgps) -> cgps_coordinator::checkpoint::Checkpoint {
    cgps_coordinator::checkpoint::Checkpoint {
        version: cgps_coordinator::checkpoint::CHECKPOINT_VERSION,
        run_id: "bench".into(),
        config_toml: String::new(),
        created_unix_ms: 0,
        state: cgps_coordinator::events::RunState::Running,
        error: String::new(),
        events: Vec::new(),
        cgps: Some(cgps),
    }
}
