//! Coordinator overhead per job with walker-sized payloads on loopback: encode the job, send
//! it, decode it on the worker, encode the result, send it back, decode and check it, and the
//! scheduler's bookkeeping — with no compute (the worker echoes a real-sized result).
//!
//! It also prints the process's on-CPU time per job, the same bytes sent back and forth over a
//! plain TCP connection on loopback (the transport's floor on this machine, measured in the
//! same run) and, single-threaded, the CPU time of every conversion on the job's path, so the
//! round trip can be compared with the work it contains.
//!
//! `cargo bench -p cgps-coordinator --bench job_overhead`

mod common;

use std::sync::Arc;
use std::time::Instant;

use tokio::io::{AsyncReadExt, AsyncWriteExt};

use cgps_core::cgps::{TrajectoryJob, TrajectoryResult};
use cgps_proto::pb;
use cgps_worker::JobRunner;
use common::{
    EchoRunner, SAMPLES, WALKER, load_average, minor_faults, process_cpu_seconds,
    scheduler_with_workers, walker_job, walker_policy, walker_q,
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
fn steps(job: &TrajectoryJob) -> Vec<(&'static str, f64)> {
    let reps = 15;
    let wire_job = pb::TrajectoryJob::from(job);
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
        ("job: core -> pb", median_of(reps, || pb::TrajectoryJob::from(job))),
        ("job: pb encode", median_of(reps, || wire_job.encode_to_vec())),
        ("job: pb decode", median_of(reps, || pb::TrajectoryJob::decode(job_bytes.clone()))),
        (
            "job: pb -> core, checked",
            median_of(reps, || TrajectoryJob::try_from(received_job.clone()))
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

fn main() {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (scheduler, stop) = scheduler_with_workers(1, std::time::Duration::ZERO).await;
        let (q, policy) = (walker_q(0), walker_policy());
        let spec = Arc::new(String::from("{}"));
        let (_keep, mut cancel) = tokio::sync::watch::channel(false);
        let job_bytes = pb::TrajectoryJob::from(&walker_job(0, 0, &q, &policy)).encoded_len();
        let rounds = 60;
        let mut times = Vec::with_capacity(rounds);
        let (mut cpu, mut faults) = (0.0, 0.0);
        let mut last = Vec::new();
        for k in 0..rounds as u64 {
            let job = walker_job(k, 0, &q, &policy);
            let (cpu_start, faults_start) = (process_cpu_seconds(), minor_faults());
            let start = Instant::now();
            let results = scheduler.run_jobs("bench", &spec, vec![job], &mut cancel).await.expect("job ran");
            times.push(start.elapsed().as_secs_f64());
            if k >= 10 {
                cpu += process_cpu_seconds() - cpu_start;
                faults += minor_faults() - faults_start;
            }
            assert_eq!(results.len(), 1);
            last = results;
        }
        let result_bytes = pb::TrajectoryResult::from(&last[0]).encoded_len();
        // The first rounds include connection set-up and allocator warm-up.
        let (best, median) = best_and_median(&times, 10);
        let (t, n, m) = WALKER;
        println!("walker job: T = {t}, n = {n}, m = {m}, {SAMPLES} samples/step; job message {:.2} MB, result {:.2} MB; load average {}",
            job_bytes as f64 / 1e6, result_bytes as f64 / 1e6, load_average());
        println!("coordinator overhead per job (round trip, no compute): median {:.2} ms, best {:.2} ms over {} jobs; on-CPU {:.2} ms per job (all threads)",
            median * 1e3, best * 1e3, rounds - 10, cpu / (rounds - 10) as f64 * 1e3);
        println!("minor page faults per job: {:.0}", faults / (rounds - 10) as f64);
        let (tcp_best, tcp_median) = best_and_median(&plain_tcp_exchanges(job_bytes, result_bytes, rounds).await, 10);
        println!("the same bytes over plain TCP on loopback (the transport's floor): median {:.2} ms, best {:.2} ms",
            tcp_median * 1e3, tcp_best * 1e3);
        let _ = stop.send(true);
        let steps = steps(&walker_job(0, 0, &q, &policy));
        let total: f64 = steps.iter().map(|s| s.1).sum();
        println!("CPU of the conversions on the path, one thread (median of 15 each): {:.2} ms in all", total * 1e3);
        for (name, secs) in steps {
            println!("  {name:<28} {:6.2} ms", secs * 1e3);
        }
    });
}
