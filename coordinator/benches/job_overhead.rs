//! Coordinator overhead per job with walker-sized payloads on loopback: encode the job, send
//! it, decode it on the worker, encode the result, send it back, decode and check it, and the
//! scheduler's bookkeeping — with no compute (the worker echoes a real-sized result).
//!
//! It also prints, single-threaded, the CPU time of every conversion on the job's path, so the
//! round trip can be compared with the work it contains.
//!
//! `cargo bench -p cgps-coordinator --bench job_overhead`

mod common;

use std::sync::Arc;
use std::time::Instant;

use cgps_core::cgps::{TrajectoryJob, TrajectoryResult};
use cgps_proto::pb;
use cgps_worker::JobRunner;
use common::{
    EchoRunner, SAMPLES, WALKER, scheduler_with_workers, walker_job, walker_policy, walker_q,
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
    let job_bytes = wire_job.encode_to_vec();
    let echo = EchoRunner { sleep: std::time::Duration::ZERO };
    let result = echo.run("{}", job).expect("echo");
    let wire_result = pb::TrajectoryResult::from(&result);
    let result_bytes = wire_result.encode_to_vec();
    vec![
        ("job: core -> pb", median_of(reps, || pb::TrajectoryJob::from(job))),
        ("job: pb encode", median_of(reps, || wire_job.encode_to_vec())),
        ("job: pb decode", median_of(reps, || pb::TrajectoryJob::decode(job_bytes.as_slice()))),
        (
            "job: pb -> core, checked",
            median_of(reps, || TrajectoryJob::try_from(wire_job.clone()))
                - median_of(reps, || wire_job.clone()),
        ),
        ("echo (bench stand-in)", median_of(reps, || echo.run("{}", job))),
        ("result: core -> pb", median_of(reps, || pb::TrajectoryResult::from(&result))),
        ("result: pb encode", median_of(reps, || wire_result.encode_to_vec())),
        (
            "result: pb decode",
            median_of(reps, || pb::TrajectoryResult::decode(result_bytes.as_slice())),
        ),
        (
            "result: pb -> core, checked",
            median_of(reps, || TrajectoryResult::try_from(wire_result.clone()))
                - median_of(reps, || wire_result.clone()),
        ),
    ]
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
        for k in 0..rounds as u64 {
            let job = walker_job(k, 0, &q, &policy);
            let start = Instant::now();
            let results = scheduler.run_jobs("bench", &spec, vec![job], &mut cancel).await.expect("job ran");
            times.push(start.elapsed().as_secs_f64());
            assert_eq!(results.len(), 1);
        }
        // The first rounds include connection set-up and allocator warm-up.
        let steady = &mut times[10..];
        steady.sort_by(f64::total_cmp);
        let median = steady[steady.len() / 2];
        let best = steady[0];
        let (t, n, m) = WALKER;
        println!("walker job: T = {t}, n = {n}, m = {m}, {SAMPLES} samples/step; job message {:.2} MB, result ~{:.2} MB",
            job_bytes as f64 / 1e6, (job_bytes as f64 + (t * SAMPLES * n * 8) as f64) / 1e6);
        println!("coordinator overhead per job (round trip, no compute): median {:.2} ms, best {:.2} ms over {} jobs",
            median * 1e3, best * 1e3, steady.len());
        let _ = stop.send(true);
        let steps = steps(&walker_job(0, 0, &q, &policy));
        let total: f64 = steps.iter().map(|s| s.1).sum();
        println!("CPU of the conversions on the path, one thread (median of 15 each): {:.2} ms in all", total * 1e3);
        for (name, secs) in steps {
            println!("  {name:<28} {:6.2} ms", secs * 1e3);
        }
    });
}
