//! Late CGPS iterations of walker-10, split per job, beside the floor that the same run's
//! measured physics sets.
//!
//! On first use it trains `configs/walker-10.toml` with `cgps train --workers 2` (its wall
//! time is printed: the end-to-end figure) and caches the final checkpoint under
//! `target/bench-cache/walker-10/`. Every run then resumes that checkpoint for
//! `WALKER_BENCH_ITERATIONS` (default 3) more iterations in this process, on a pool of
//! `WALKER_BENCH_THREADS` (default 2) threads. The jobs run one after another (each one's
//! linearization in parallel over time steps), so that each job's on-CPU time can be read
//! off the process: the machine is shared, and on-CPU time leaves out the time other work
//! held the cores. It prints per job:
//!
//! - the dynamics linearizations and their count, the mean passes and their count, the
//!   line-search rollouts and their count, the policy-term evaluations and their count, the
//!   covariance pass, the sampling;
//! - the job's floor: the physics steps it needs (every linearization's finite-difference
//!   steps, every line-search rollout, every sample rollout) at the per-step cost measured in
//!   this run, plus its passes at the per-knot cost measured in this run;
//! - the ratio of the job's on-CPU time to its floor.
//!
//! The iteration's floor is the jobs' floors, the evaluation's rollouts at the measured
//! per-step cost, and the fit and the duals as they took (they are not physics;
//! `cargo bench -p cgps-core --bench fit` compares the fit with a peer); its ratio is the
//! iteration's on-CPU time over that floor.
//!
//! `cargo bench -p cgps --bench walker_iteration` (`WALKER_BENCH_REFRESH=1` retrains).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use cgps_coordinator::checkpoint;
use cgps_coordinator::run_config::RunConfig;
use cgps_core::cgps::{Cgps, run_job};
use cgps_core::linearize::FdMethod;
use cgps_core::{Problem, Split};
use cgps_sim::Task;

const CONFIG: &str = "configs/walker-10.toml";

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_owned();
    let iterations: u64 = env_or("WALKER_BENCH_ITERATIONS", 3);
    let threads: usize = env_or("WALKER_BENCH_THREADS", 2);
    let cached = late_checkpoint(&root)?;
    let checkpoint = checkpoint::read(&cached)?;
    let config = RunConfig::parse(&checkpoint.config_toml).map_err(anyhow::Error::msg)?;
    let task = config.task.build()?;
    let cgps =
        checkpoint.cgps.ok_or_else(|| anyhow::anyhow!("{}: no run state", cached.display()))?;
    let mut cgps = extended(cgps, iterations)?;
    println!(
        "walker-10 from the checkpoint after iteration {} ({}), {iterations} iterations on {threads} threads",
        cgps.iteration(),
        cached.display()
    );
    println!("load average: {}", load_average());

    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    pool.install(|| -> anyhow::Result<()> {
        let step = step_seconds(&task, &cgps);
        println!(
            "physics: {:.1} us per step (minimum over repetitions of every training condition's nominal)",
            step * 1e6
        );
        for _ in 0..iterations {
            iteration(&mut cgps, &task, step)?;
        }
        Ok(())
    })
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn load_average() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
}

/// The cached checkpoint at the end of a walker-10 run, trained first if missing.
fn late_checkpoint(root: &Path) -> anyhow::Result<PathBuf> {
    let dir = root.join("target/bench-cache/walker-10");
    let cached = dir.join("late-checkpoint.json");
    if cached.exists() && std::env::var_os("WALKER_BENCH_REFRESH").is_none() {
        return Ok(cached);
    }
    let out = dir.join("run");
    let _ = std::fs::remove_dir_all(&out);
    println!("training {CONFIG} with --workers 2 into {} (once; cached after)", out.display());
    let start = Instant::now();
    let status = Command::new(env!("CARGO_BIN_EXE_cgps"))
        .current_dir(root)
        .args(["train", CONFIG, "--workers", "2", "--no-progress", "--out"])
        .arg(&out)
        .status()?;
    anyhow::ensure!(status.success(), "cgps train failed: {status}");
    println!("cgps train {CONFIG} --workers 2: {:.1} s wall", start.elapsed().as_secs_f64());
    let runs = out.join("checkpoints/runs");
    let run = std::fs::read_dir(&runs)?
        .flatten()
        .next()
        .ok_or_else(|| anyhow::anyhow!("no checkpoint under {}", runs.display()))?;
    std::fs::copy(run.path().join("checkpoint.json"), &cached)?;
    Ok(cached)
}

/// The finished run with `more` iterations added to its budget, so that it can go on.
fn extended(cgps: Cgps, more: u64) -> anyhow::Result<Cgps> {
    let mut value = serde_json::to_value(&cgps)?;
    let budget = &mut value["run"]["config"]["iterations"];
    *budget = (cgps.iteration() + more).into();
    Ok(serde_json::from_value(value)?)
}

/// The on-CPU cost of one physics step: the minimum over repetitions of a pass over every
/// training condition's nominal, per step.
fn step_seconds(task: &Task, cgps: &Cgps) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let mut steps = 0usize;
        let start = thread_cpu_seconds();
        for (i, q) in cgps.trajectories().iter().enumerate() {
            let dynamics = task.condition(Split::Train, i).dynamics;
            for t in 0..q.horizon() - 1 {
                std::hint::black_box(dynamics.step(t, &q.x_hat()[t], &q.u_hat()[t]).ok());
                steps += 1;
            }
        }
        best = best.min((thread_cpu_seconds() - start) / steps as f64);
    }
    best
}

/// This thread's on-CPU time so far, s.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// On-CPU time of all of this process's threads so far, s. The kernel brings a thread's
/// figure up to date when it stops running, so the caller lets the pool go idle first.
fn process_cpu_seconds() -> f64 {
    std::thread::sleep(std::time::Duration::from_millis(3));
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return f64::NAN };
    let ns: u64 = dir
        .filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum();
    ns as f64 * 1e-9
}

/// One iteration, split per job and against its floor.
fn iteration(cgps: &mut Cgps, task: &Task, step: f64) -> anyhow::Result<()> {
    let start = Instant::now();
    let cpu_start = process_cpu_seconds();
    let k = cgps.iteration();
    let jobs = cgps.jobs()?;
    let fd = match jobs.first().map(|j| &j.work) {
        Some(cgps_core::cgps::JobWork::Optimize(w)) => w.traj_opt.fd.method,
        _ => FdMethod::Central,
    };
    let (n, m) = (cgps.trajectories()[0].state_dim(), cgps.trajectories()[0].action_dim());
    let horizon = cgps.horizon();
    let fd_steps = match fd {
        FdMethod::Forward => n + m + 1,
        FdMethod::Central => 2 * (n + m) + 1,
    } * (horizon - 1);
    let samples = cgps.config().samples_per_condition;
    println!("\niteration {k}: {fd:?} differences, T = {horizon}, {samples} samples per condition");
    println!(
        "{:>4} {:>7} {:>7} {:>13} {:>13} {:>28} {:>12} {:>6} {:>7} {:>7} {:>6}",
        "job",
        "wall s",
        "CPU s",
        "linearize s/#",
        "mean pass s/#",
        "line search s/#/early/steps",
        "policy s/#",
        "cov s",
        "sample s",
        "floor s",
        "ratio"
    );
    let (mut floors, mut results) = (0.0, Vec::new());
    for job in &jobs {
        let cpu0 = process_cpu_seconds();
        let r = run_job(job, task.condition(Split::Train, job.condition))?;
        let cpu = process_cpu_seconds() - cpu0;
        let report = r.report.as_ref().ok_or_else(|| anyhow::anyhow!("no report"))?;
        let (t, c) = (&report.timings, &report.counts);
        let physics_steps =
            c.linearizations * fd_steps + c.line_search_rollout_steps + samples * (horizon - 1);
        // The passes are not physics: each counts once, at the time this job's took.
        let passes = t.mean_pass / c.mean_passes.max(1) as f64 + t.covariance_pass;
        let floor = physics_steps as f64 * step + passes;
        floors += floor;
        println!(
            "{:>4} {:>7.3} {:>7.3} {:>7.3}/{:<5} {:>7.3}/{:<5} {:>7.3}/{:<3}/{:<3}/{:<6} {:>6.3}/{:<5} {:>6.3} {:>7.3} {:>7.3} {:>5.2}x",
            r.condition,
            r.timings.total,
            cpu,
            t.dynamics_linearization,
            c.linearizations,
            t.mean_pass,
            c.mean_passes,
            t.line_search,
            report.line_search_trials,
            c.line_search_rejected_early,
            c.line_search_rollout_steps,
            t.policy_terms,
            c.policy_evaluations,
            t.covariance_pass,
            r.timings.sampling,
            floor,
            cpu / floor,
        );
        results.push(r);
    }
    let clock = Instant::now();
    let fit_cpu0 = process_cpu_seconds();
    cgps.apply_results(results)?;
    let fit = cgps.update_policy()?;
    cgps.update_duals()?;
    let fit_cpu = process_cpu_seconds() - fit_cpu0;
    let fit_s = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let evaluation = cgps.evaluate(task)?;
    let evaluate_s = clock.elapsed().as_secs_f64();
    let conditions = task.num_conditions(Split::Train) + task.num_conditions(Split::Test);
    cgps.finish_iteration(evaluation)?;
    let total = start.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds() - cpu_start;
    let floor = floors + fit_cpu + (conditions * (horizon - 1)) as f64 * step;
    println!(
        "iteration {k}: {total:.3} s wall, {cpu:.3} s on-CPU (fit and duals {fit_s:.3} s wall, {fit_cpu:.3} s on-CPU, {} L-BFGS iterations; evaluation {evaluate_s:.3} s wall); floor {floor:.3} s; ratio {:.2}x",
        fit.iterations,
        cpu / floor
    );
    Ok(())
}
