//! Iteration overhead: 64 walker-sized jobs on 8 one-slot workers whose compute is a fixed
//! sleep (in this benchmark only). The ideal wall time is 64 / 8 × sleep; everything beyond
//! it is the scheduler's and the transport's overhead.
//!
//! `cargo bench -p cgps-coordinator --bench iteration_overhead` (`CGPS_BENCH_SLEEP_MS=2000` for
//! a longer stand-in compute)

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{scheduler_with_workers, walker_job, walker_policy, walker_q};

const CONDITIONS: usize = 64;
const WORKERS: usize = 8;
/// The stand-in compute per job, ms (`CGPS_BENCH_SLEEP_MS`, default 250).
fn sleep() -> Duration {
    let ms = std::env::var("CGPS_BENCH_SLEEP_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(250);
    Duration::from_millis(ms)
}

fn main() {
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (scheduler, stop) = scheduler_with_workers(WORKERS, sleep()).await;
        let policy = walker_policy();
        let qs: Vec<_> = (0..CONDITIONS).map(walker_q).collect();
        let spec = Arc::new(String::from("{}"));
        let (_keep, mut cancel) = tokio::sync::watch::channel(false);
        let ideal = sleep().as_secs_f64() * (CONDITIONS / WORKERS) as f64;
        for k in 0..3u64 {
            let jobs: Vec<_> = qs.iter().enumerate().map(|(i, q)| walker_job(k, i, q, &policy)).collect();
            let start = Instant::now();
            let results = scheduler.run_jobs("bench", &spec, jobs, &mut cancel).await.expect("jobs ran");
            let wall = start.elapsed().as_secs_f64();
            assert_eq!(results.len(), CONDITIONS);
            println!(
                "iteration {k}: {CONDITIONS} walker jobs on {WORKERS} workers, compute {:.0} ms each: wall {:.1} ms, \
                 ideal {:.1} ms, overhead {:.1} ms = {:.2}% of the iteration",
                sleep().as_secs_f64() * 1e3,
                wall * 1e3,
                ideal * 1e3,
                (wall - ideal) * 1e3,
                100.0 * (wall - ideal) / wall
            );
        }
        let _ = stop.send(true);
    });
}
