//! Coordinator overhead per job with walker-sized payloads on loopback: encode the job, send
//! it, decode it on the worker, encode the result, send it back, decode and check it, and the
//! scheduler's bookkeeping — with no compute (the worker echoes a real-sized result).
//!
//! It measures twice:
//! - with the worker in this process, as `cgps train` runs it: the round trip and the
//!   process's on-CPU time per job;
//! - with the worker in a process of its own (this binary again, serving the echo worker), as
//!   in a deployment: the round trip, and each process's on-CPU time per job. The
//!   coordinator's is its overhead per job: encode and send the job, receive, decode and check
//!   the result, and the scheduler's bookkeeping. The worker's is its own decode, check and
//!   encode.
//!
//! It also prints the same bytes sent back and forth over a plain TCP connection on loopback
//! (the transport's floor on this machine, measured in the same run) and, single-threaded, the
//! CPU time of every conversion on the job's path, so the round trip can be compared with the
//! work it contains.
//!
//! `cargo bench -p cgps-coordinator --bench job_overhead`

mod common;

use std::io::{BufRead, Write};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};

use cgps_coordinator::jobs::JobBoard;
use cgps_coordinator::scheduler::Scheduler;
use cgps_core::cgps::{TrajectoryResult, ValidJob};
use cgps_proto::pb;
use cgps_worker::JobRunner;
use common::{
    EchoRunner, SAMPLES, WALKER, cpu_seconds_of, load_average, minor_faults, scheduler_over,
    scheduler_with_workers, start_echo_worker, walker_job, walker_policy, walker_q,
};
use prost::Message;

/// The median time of `f` over `reps` calls, seconds.
fn median_of<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[reps / 2]
}

/// Each step of one job's path through the conversions, timed on this thread.
fn steps(job: &ValidJob) -> Vec<(&'static str, f64)> {
    let reps = 15;
    let wire_job = pb::TrajectoryJob::try_from(&**job).expect("encodes");
    // Decoded from a shared buffer, as tonic hands the decoder a received message.
    let job_bytes = prost::bytes::Bytes::from(wire_job.encode_to_vec());
    let echo = EchoRunner { sleep: std::time::Duration::ZERO };
    let result = echo.run("{}", job).expect("echo");
    let wire_result = pb::TrajectoryResult::from(result.clone());
    let result_bytes = prost::bytes::Bytes::from(wire_result.encode_to_vec());
    // What the receivers convert: the messages as decoded.
    let received_job = pb::TrajectoryJob::decode(job_bytes.clone()).expect("decodes");
    let received_result = pb::TrajectoryResult::decode(result_bytes.clone()).expect("decodes");
    vec![
        ("job: core -> pb", median_of(reps, || pb::TrajectoryJob::try_from(&**job))),
        ("job: pb encode", median_of(reps, || wire_job.encode_to_vec())),
        ("job: pb decode", median_of(reps, || pb::TrajectoryJob::decode(job_bytes.clone()))),
        (
            "job: pb -> core, checked",
            median_of(reps, || ValidJob::try_from(received_job.clone()))
                - median_of(reps, || received_job.clone()),
        ),
        ("echo (bench stand-in)", median_of(reps, || echo.run("{}", job))),
        (
            // By value, as the worker converts it (the samples move into the message).
            "result: core -> pb",
            median_of(reps, || pb::TrajectoryResult::from(result.clone()))
                - median_of(reps, || result.clone()),
        ),
        ("result: pb encode", median_of(reps, || wire_result.encode_to_vec())),
        (
            "result: pb decode",
            median_of(reps, || pb::TrajectoryResult::decode(result_bytes.clone())),
        ),
        (
            "result: pb -> core, checked",
            median_of(reps, || TrajectoryResult::try_from(received_result.clone()))
                - median_of(reps, || received_result.clone()),
        ),
    ]
}

/// Best and median of `times` after the first `warm_up` (connection set-up, allocator warm-up).
fn best_and_median(times: &[f64], warm_up: usize) -> (f64, f64) {
    let mut steady = times[warm_up..].to_vec();
    steady.sort_by(f64::total_cmp);
    (steady[0], steady[steady.len() / 2])
}

/// `request` bytes one way and `response` bytes back over one loopback TCP connection (with
/// `TCP_NODELAY`), `rounds` times: the time of each exchange, seconds.
async fn plain_tcp_exchanges(request: usize, response: usize, rounds: usize) -> Vec<f64> {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let server = tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.expect("accept");
        s.set_nodelay(true).expect("nodelay");
        let (mut inbox, outbox) = (vec![0u8; request], vec![1u8; response]);
        while s.read_exact(&mut inbox).await.is_ok() {
            if s.write_all(&outbox).await.is_err() {
                break;
            }
        }
    });
    let mut c = tokio::net::TcpStream::connect(addr).await.expect("connect");
    c.set_nodelay(true).expect("nodelay");
    let (outbox, mut inbox) = (vec![2u8; request], vec![0u8; response]);
    let mut times = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let start = Instant::now();
        c.write_all(&outbox).await.expect("send");
        c.read_exact(&mut inbox).await.expect("receive");
        times.push(start.elapsed().as_secs_f64());
    }
    drop(c);
    let _ = server.await;
    times
}

/// Set in the child process that serves the echo worker of the two-process measurement.
const WORKER_ROLE: &str = "CGPS_BENCH_ECHO_WORKER";

/// Jobs per measurement, and how many of the first are left out (connection set-up,
/// allocator warm-up).
const ROUNDS: usize = 60;
const WARM_UP: usize = 10;

/// The child's side: serve an echo worker on loopback, print its URL, and serve until the
/// parent closes stdin.
fn serve_worker_process() {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (_stop, stop_rx) = tokio::sync::watch::channel(false);
        let url = start_echo_worker("bench-process", Duration::ZERO, stop_rx).await;
        let mut out = std::io::stdout();
        writeln!(out, "{url}").and_then(|()| out.flush()).expect("report the URL");
        let mut byte = [0u8; 1];
        let _ = tokio::io::stdin().read(&mut byte).await;
    });
}

/// An echo worker in a process of its own, killed when dropped.
struct WorkerProcess {
    child: Child,
    url: String,
}

impl WorkerProcess {
    fn spawn() -> Self {
        let exe = std::env::current_exe().expect("this benchmark's path");
        let mut child = Command::new(exe)
            .env(WORKER_ROLE, "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the worker process");
        let stdout = child.stdout.take().expect("piped stdout");
        let mut url = String::new();
        std::io::BufReader::new(stdout).read_line(&mut url).expect("the worker's URL");
        Self { child, url: url.trim().to_string() }
    }

    fn pid(&self) -> String {
        self.child.id().to_string()
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Round trips of walker jobs, one at a time.
struct Measured {
    /// Wall time of each job, seconds.
    times: Vec<f64>,
    /// On-CPU seconds per job after the warm-up, for each process asked for.
    cpu_per_job: Vec<f64>,
    /// This process's minor page faults per job after the warm-up.
    faults_per_job: f64,
    /// The last result.
    result: TrajectoryResult,
}

/// Runs [`ROUNDS`] walker jobs through `scheduler`, one at a time, and measures the on-CPU
/// time of the processes `pids` (`"self"` for this one).
async fn measure(scheduler: &Scheduler, pids: &[String]) -> Measured {
    let (q, policy) = (walker_q(0), walker_policy());
    let spec = Arc::new(String::from("{}"));
    let (_keep, mut cancel) = tokio::sync::watch::channel(false);
    let mut times = Vec::with_capacity(ROUNDS);
    let mut cpu = vec![0.0; pids.len()];
    let mut faults = 0.0;
    let mut last = Vec::new();
    for k in 0..ROUNDS as u64 {
        let job = walker_job(k, 0, &q, &policy);
        let cpu_start: Vec<f64> = pids.iter().map(|p| cpu_seconds_of(p)).collect();
        let faults_start = minor_faults();
        let start = Instant::now();
        let results = scheduler
            .run_jobs("bench", &spec, vec![job], &mut cancel, &JobBoard::default())
            .await
            .expect("job ran");
        times.push(start.elapsed().as_secs_f64());
        if k as usize >= WARM_UP {
            for ((sum, p), start) in cpu.iter_mut().zip(pids).zip(&cpu_start) {
                *sum += cpu_seconds_of(p) - start;
            }
            faults += minor_faults() - faults_start;
        }
        assert_eq!(results.len(), 1);
        last = results;
    }
    let steady = (ROUNDS - WARM_UP) as f64;
    Measured {
        times,
        cpu_per_job: cpu.iter().map(|c| c / steady).collect(),
        faults_per_job: faults / steady,
        result: last.pop().expect("one result"),
    }
}

fn main() {
    if std::env::var_os(WORKER_ROLE).is_some() {
        return serve_worker_process();
    }
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (q, policy) = (walker_q(0), walker_policy());
        let job_bytes = pb::TrajectoryJob::try_from(&*walker_job(0, 0, &q, &policy))
            .expect("encodes")
            .encoded_len();
        let (scheduler, stop) = scheduler_with_workers(1, Duration::ZERO).await;
        let local = measure(&scheduler, &["self".into()]).await;
        let _ = stop.send(true);
        let result_bytes = pb::TrajectoryResult::from(&local.result).encoded_len();
        let (t, n, m) = WALKER;
        println!("walker job: T = {t}, n = {n}, m = {m}, {SAMPLES} samples/step; job message {:.2} MB, result {:.2} MB; load average {}",
            job_bytes as f64 / 1e6, result_bytes as f64 / 1e6, load_average());
        let (best, median) = best_and_median(&local.times, WARM_UP);
        println!("worker in this process: round trip (no compute) median {:.2} ms, best {:.2} ms over {} jobs; on-CPU {:.2} ms per job (both sides)",
            median * 1e3, best * 1e3, ROUNDS - WARM_UP, local.cpu_per_job[0] * 1e3);
        println!("  minor page faults per job: {:.0}", local.faults_per_job);

        let worker = WorkerProcess::spawn();
        let remote = measure(&scheduler_over(std::slice::from_ref(&worker.url)), &["self".into(), worker.pid()]).await;
        drop(worker);
        let (best, median) = best_and_median(&remote.times, WARM_UP);
        println!("worker in its own process: round trip (no compute) median {:.2} ms, best {:.2} ms; load average {}",
            median * 1e3, best * 1e3, load_average());
        println!("coordinator overhead per job (the coordinator process's on-CPU time): {:.2} ms; the worker process's: {:.2} ms",
            remote.cpu_per_job[0] * 1e3, remote.cpu_per_job[1] * 1e3);

        let (tcp_best, tcp_median) =
            best_and_median(&plain_tcp_exchanges(job_bytes, result_bytes, ROUNDS).await, WARM_UP);
        println!("the same bytes over plain TCP on loopback (the transport's floor): median {:.2} ms, best {:.2} ms",
            tcp_median * 1e3, tcp_best * 1e3);
        let steps = steps(&walker_job(0, 0, &q, &policy));
        let total: f64 = steps.iter().map(|s| s.1).sum();
        println!("CPU of the conversions on the path, one thread (median of 15 each): {:.2} ms in all", total * 1e3);
        for (name, secs) in steps {
            println!("  {name:<28} {:6.2} ms", secs * 1e3);
        }
    });
}
