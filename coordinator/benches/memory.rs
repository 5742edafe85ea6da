//! The coordinator's peak memory for a walker run with 16 conditions: the run state (16
//! walker q_i with T = 500, the policy, λ), one iteration's 16 results with their samples,
//! the policy fit over all samples, and the checkpoint as the driver writes it
//! (`checkpoint::write`). It prints the peak after each phase, so the phase that sets it shows.
//! The jobs run on two
//! in-process echo workers (so their buffers count too: the figure is an upper bound for the
//! coordinator alone). The evaluation rollouts need the simulator and are left out.
//!
//! `cargo bench -p cgps-coordinator --bench memory`

mod common;

use std::sync::Arc;
use std::time::Duration;

use cgps_coordinator::checkpoint;
use cgps_coordinator::jobs::JobBoard;
use cgps_core::cgps::{Cgps, CgpsConfig, Evaluation};
use cgps_core::policy::PolicyConfig;
use common::{WALKER, bench_checkpoint, peak_rss_mib, scheduler_with_workers, walker_q};

const CONDITIONS: usize = 16;

fn main() {
    let before = peak_rss_mib();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let (scheduler, stop) = scheduler_with_workers(2, Duration::ZERO).await;
        let (_, n, m) = WALKER;
        let config = CgpsConfig {
            iterations: 2,
            policy: PolicyConfig { hidden: vec![50], ..PolicyConfig::default() },
            ..CgpsConfig::default()
        };
        let samples = config.samples_per_condition;
        let qs: Vec<_> = (0..CONDITIONS).map(walker_q).collect();
        let mut cgps = Cgps::new(config, qs, n, m, (1..n).collect()).expect("run state");
        let spec = Arc::new(String::from("{}"));
        let (_keep, mut cancel) = tokio::sync::watch::channel(false);
        let dir = tempfile::tempdir().expect("temp dir");
        let mut checkpoint_bytes = 0;
        let mut phases = Vec::new();
        for k in 0..2 {
            let jobs = cgps.jobs().expect("jobs");
            let results = scheduler.run_jobs("bench", &spec, jobs, &mut cancel, &JobBoard::default()).await.expect("jobs ran");
            phases.push((format!("iteration {k}: jobs and results"), peak_rss_mib()));
            cgps = tokio::task::spawn_blocking(move || {
                cgps.apply_results(results).expect("results");
                cgps.update_policy().expect("fit");
                cgps.update_duals().expect("duals");
                let evaluation = Evaluation { train_cost: vec![0.0; CONDITIONS], test_cost: vec![] };
                cgps.finish_iteration(evaluation).expect("finish");
                cgps
            })
            .await
            .expect("blocking step");
            phases.push((format!("iteration {k}: policy fit and duals"), peak_rss_mib()));
            let ck = bench_checkpoint(cgps);
            let data_dir = dir.path().to_path_buf();
            let (ck, written) = tokio::task::spawn_blocking(move || {
                let r = checkpoint::write(&data_dir, &ck);
                (ck, r)
            })
            .await
            .expect("blocking checkpoint");
            written.expect("checkpoint written");
            cgps = ck.cgps.expect("state back");
            checkpoint_bytes = std::fs::metadata(checkpoint::run_dir(dir.path(), "bench").join("checkpoint.json"))
                .map_or(0, |m| m.len());
            phases.push((format!("iteration {k}: checkpoint"), peak_rss_mib()));
        }
        println!(
            "walker run, {CONDITIONS} conditions, T = {}, {samples} samples/step: peak RSS {:.0} MiB (process start {:.0} MiB), \
             checkpoint {:.1} MB",
            WALKER.0,
            peak_rss_mib(),
            before,
            checkpoint_bytes as f64 / 1e6
        );
        for (phase, peak) in phases {
            println!("  peak after {phase:<40} {peak:5.0} MiB");
        }
        let _ = stop.send(true);
    });
}
