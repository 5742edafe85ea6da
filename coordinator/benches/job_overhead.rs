//! Coordinator overhead per job with walker-sized payloads on loopback: encode the job, send
//! it, decode it on the worker, encode the result, send it back, decode and check it, and the
//! scheduler's bookkeeping — with no compute (the worker echoes a real-sized result).
//!
//! `cargo bench -p cgps-coordinator --bench job_overhead`

mod common;

use std::sync::Arc;
use std::time::Instant;

use common::{SAMPLES, WALKER, scheduler_with_workers, walker_job, walker_policy, walker_q};

fn main() {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (scheduler, stop) = scheduler_with_workers(1, std::time::Duration::ZERO).await;
        let (q, policy) = (walker_q(0), walker_policy());
        let spec = Arc::new(String::from("{}"));
        let (_keep, mut cancel) = tokio::sync::watch::channel(false);
        let job_bytes = prost::Message::encoded_len(&cgps_proto::pb::TrajectoryJob::from(&walker_job(0, 0, &q, &policy)));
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
        let mean = steady.iter().sum::<f64>() / steady.len() as f64;
        let (t, n, m) = WALKER;
        println!("walker job: T = {t}, n = {n}, m = {m}, {SAMPLES} samples/step; job message {:.2} MB, result ~{:.2} MB",
            job_bytes as f64 / 1e6, (job_bytes as f64 + (t * SAMPLES * n * 8) as f64) / 1e6);
        println!("coordinator overhead per job (round trip, no compute): median {:.2} ms, mean {:.2} ms over {} jobs",
            median * 1e3, mean * 1e3, steady.len());
        // Where the time goes: the checked construction of q_i (every A_t SPD by Cholesky,
        // every S_t PSD by an eigenvalue decomposition) on each end, versus plain encoding.
        let wire_q = cgps_proto::pb::TrajectoryDistribution::from(&q);
        let start = Instant::now();
        for _ in 0..10 {
            let _ = cgps_core::TrajectoryDistribution::try_from(wire_q.clone()).expect("decodes");
        }
        let decode_q = start.elapsed().as_secs_f64() / 10.0;
        let start = Instant::now();
        for _ in 0..10 {
            let _ = prost::Message::encode_to_vec(&cgps_proto::pb::TrajectoryJob::from(&walker_job(0, 0, &q, &policy)));
        }
        let encode_job = start.elapsed().as_secs_f64() / 10.0;
        println!(
            "of which: checked decode of one walker q_i {:.2} ms (twice per job: the job on the worker, the result \
             on the coordinator); convert + encode of the job {:.2} ms",
            decode_q * 1e3,
            encode_job * 1e3
        );
        let _ = stop.send(true);
    });
}
