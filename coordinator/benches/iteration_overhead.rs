//! Iteration overhead: 64 walker-sized jobs on 8 one-slot workers whose compute is a fixed
//! sleep (in this benchmark only). The ideal wall time is 64 / 8 × sleep; everything beyond
//! it — making the jobs from the run state (`Cgps::jobs`), the scheduler, the conversions and
//! the transport — is overhead.
//!
//! It also times the checkpoint of the same 64-condition run state (serialize, write, fsync),
//! which the driver writes while the next iteration's jobs run, and says whether it fits in
//! that window. The policy fit, the dual update and the evaluation are the algorithm's own
//! compute on the coordinator and are not part of this figure.
//!
//! `cargo bench -p cgps-coordinator --bench iteration_overhead` (`CGPS_BENCH_SLEEP_MS=2000` for
//! a longer stand-in compute)

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use cgps_coordinator::checkpoint;
use cgps_coordinator::jobs::JobBoard;
use cgps_core::cgps::{Cgps, CgpsConfig};
use cgps_core::policy::PolicyConfig;
use common::{SAMPLES, WALKER, bench_checkpoint, scheduler_with_workers, walker_q};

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
        let (_, n, m) = WALKER;
        let config = CgpsConfig {
            iterations: 3,
            samples_per_condition: SAMPLES,
            policy: PolicyConfig { hidden: vec![50], ..PolicyConfig::default() },
            ..CgpsConfig::default()
        };
        let qs: Vec<_> = (0..CONDITIONS).map(walker_q).collect();
        let mut cgps = Cgps::new(config, qs, n, m, (1..n).collect()).expect("run state");
        let spec = Arc::new(String::from("{}"));
        let (_keep, mut cancel) = tokio::sync::watch::channel(false);
        let ideal = sleep().as_secs_f64() * (CONDITIONS / WORKERS) as f64;
        let mut jobs_phase = f64::INFINITY;
        for k in 0..3u64 {
            let start = Instant::now();
            let jobs = cgps.jobs().expect("jobs");
            let made = start.elapsed().as_secs_f64();
            let results = scheduler.run_jobs("bench", &spec, jobs, &mut cancel, &JobBoard::default()).await.expect("jobs ran");
            let wall = start.elapsed().as_secs_f64();
            jobs_phase = jobs_phase.min(wall);
            assert_eq!(results.len(), CONDITIONS);
            println!(
                "iteration {k}: {CONDITIONS} walker jobs on {WORKERS} workers, compute {:.0} ms each: wall {:.1} ms \
                 (of which Cgps::jobs {:.1} ms), ideal {:.1} ms, overhead {:.1} ms = {:.2}% of the iteration",
                sleep().as_secs_f64() * 1e3,
                wall * 1e3,
                made * 1e3,
                ideal * 1e3,
                (wall - ideal) * 1e3,
                100.0 * (wall - ideal) / wall
            );
        }
        let _ = stop.send(true);
        let dir = tempfile::tempdir().expect("temp dir");
        let ck = bench_checkpoint(cgps);
        let start = Instant::now();
        checkpoint::write(dir.path(), &ck).expect("checkpoint written");
        let written = start.elapsed().as_secs_f64();
        let bytes = std::fs::metadata(checkpoint::run_dir(dir.path(), "bench").join("checkpoint.json"))
            .map_or(0, |m| m.len());
        println!(
            "checkpoint of the {CONDITIONS}-condition run state: {:.1} MB in {:.0} ms; written while the next \
             iteration's jobs run ({:.0} ms), so {}on the iteration's critical path",
            bytes as f64 / 1e6,
            written * 1e3,
            jobs_phase * 1e3,
            if written < jobs_phase { "not " } else { "partly " }
        );
    });
}
