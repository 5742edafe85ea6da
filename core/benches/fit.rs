//! Policy-fit benchmark: 100,000 weighted samples, an 18 → 50 softplus → 6 network,
//! 100 L-BFGS iterations in f64, timed on 1 and on 2 rayon threads in the same process.
//!
//! Run: `cargo bench -p cgps-core --bench fit` (`FIT_BENCH_REPS`, default 3, repetitions per
//! thread count). Prints, per run, the wall time and the on-CPU time of every pool thread (the
//! machine is shared, so wall time also counts the time other jobs held the cores), the
//! minimum and median of the repetitions, the speed-up, and whether all runs gave the same θ
//! bit for bit.

use std::time::Instant;

use cgps_core::fit::{FitData, FitGroup, FitParams, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use nalgebra::DMatrix;
use rand::Rng as _;

const SAMPLES: usize = 100_000;
const STATE_DIM: usize = 18;
const ACTION_DIM: usize = 6;
const HIDDEN: usize = 50;
/// 4 conditions × 100 time steps, 250 samples each.
const GROUPS: usize = 400;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = stream(7, 0, 0, StreamPurpose::Baseline);
    // Per group a linear-Gaussian controller: targets K_g x + k_g and weights λ_g A_g⁻¹.
    let gains: Vec<(DMatrix<f64>, DMatrix<f64>)> = (0..GROUPS)
        .map(|_| {
            let big_k = DMatrix::from_fn(ACTION_DIM, STATE_DIM, |_, _| rng.random_range(-0.5..0.5));
            let k = DMatrix::from_fn(ACTION_DIM, 1, |_, _| rng.random_range(-1.0..1.0));
            (big_k, k)
        })
        .collect();
    let groups: Vec<FitGroup> = (0..GROUPS)
        .map(|_| {
            let b = DMatrix::from_fn(ACTION_DIM, ACTION_DIM, |_, _| rng.random_range(-0.5..0.5));
            let a_inv = &b * b.transpose() + DMatrix::identity(ACTION_DIM, ACTION_DIM);
            FitGroup { lambda: rng.random_range(0.1..2.0), a_inv }
        })
        .collect();
    let group_of_sample: Vec<usize> = (0..SAMPLES).map(|i| i / (SAMPLES / GROUPS)).collect();
    let states =
        DMatrix::from_fn(SAMPLES, STATE_DIM, |_, j| (j as f64 * 0.1) + rng.random_range(-2.0..2.0));
    let mut targets = DMatrix::zeros(SAMPLES, ACTION_DIM);
    for i in 0..SAMPLES {
        let (big_k, k) = &gains[group_of_sample[i]];
        let u = big_k * states.row(i).transpose() + k;
        targets.row_mut(i).copy_from(&u.transpose());
    }
    let data = FitData::new(states, targets, group_of_sample, groups)?;
    let config = PolicyConfig { hidden: vec![HIDDEN], ..PolicyConfig::default() };
    let inputs: Vec<usize> = (0..STATE_DIM).collect();
    let initial = GaussianMlpPolicy::new(
        &config,
        STATE_DIM,
        ACTION_DIM,
        inputs,
        &mut stream(7, 0, 0, StreamPurpose::PolicyInit),
    )?;
    let params = FitParams { max_iterations: 100, tolerance: 0.0, ..FitParams::default() };

    let reps: usize =
        std::env::var("FIT_BENCH_REPS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    let mut results = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let mut runs: Vec<Run> = Vec::new();
        for _ in 0..reps {
            let mut policy = initial.clone();
            let cpu_before = pool_cpu_seconds(&pool);
            let start = Instant::now();
            let report = pool.install(|| fit_policy(&mut policy, &data, &params))?;
            let wall = start.elapsed().as_secs_f64();
            let cpu: Vec<f64> =
                pool_cpu_seconds(&pool).iter().zip(&cpu_before).map(|(b, a)| b - a).collect();
            println!(
                "fit {SAMPLES} samples, {STATE_DIM}->{HIDDEN}->{ACTION_DIM}, threads {threads}: \
                 wall {wall:.3} s, on-CPU per thread [{}] s ({} iterations, {} evaluations, \
                 {:.2} ms/evaluation wall, loss {:.6} -> {:.6}, {})",
                cpu.iter().map(|c| format!("{c:.3}")).collect::<Vec<_>>().join(", "),
                report.iterations,
                report.evaluations,
                1e3 * wall / report.evaluations as f64,
                report.loss_before,
                report.loss_after,
                report.termination,
            );
            let run = Run { wall, cpu_total: cpu.iter().sum(), theta: policy.params() };
            if let Some(first) = runs.first()
                && first.theta.iter().zip(run.theta.iter()).any(|(x, y)| x.to_bits() != y.to_bits())
            {
                return Err("repetitions gave different θ".into());
            }
            runs.push(run);
        }
        let summary = Summary::of(runs).ok_or("FIT_BENCH_REPS must be at least 1")?;
        println!(
            "threads {threads}, {reps} runs: wall min {:.3} s, median {:.3} s; on-CPU (sum over \
             threads) min {:.3} s, median {:.3} s; fastest run had {:.0}% of {threads} core(s)",
            summary.wall.0,
            summary.wall.1,
            summary.cpu.0,
            summary.cpu.1,
            100.0 * summary.fastest.cpu_total / (threads as f64 * summary.fastest.wall),
        );
        results.push(summary);
    }
    let identical = results[0]
        .fastest
        .theta
        .iter()
        .zip(results[1].fastest.theta.iter())
        .all(|(a, b)| a.to_bits() == b.to_bits());
    // The summed on-CPU time of the 2-thread runs against the 1-thread runs': equal means the
    // two threads do exactly the one thread's work, so two free cores would halve the wall
    // time up to the balance of the 98 chunks.
    let cpu_ratio = results[1].cpu.0 / results[0].cpu.0;
    println!(
        "speed-up on 2 threads: {:.2}x wall (min 1-thread wall / min 2-thread wall); \
         on-CPU 2 threads / 1 thread: {cpu_ratio:.3}, so on two free cores 2 / {cpu_ratio:.3} = \
         {:.2}x; θ bitwise identical: {identical}",
        results[0].wall.0 / results[1].wall.0,
        2.0 / cpu_ratio,
    );
    Ok(())
}

/// The runs of one thread count: (min, median) wall and summed on-CPU time, s, and the run
/// with the smallest wall time.
struct Summary {
    wall: (f64, f64),
    cpu: (f64, f64),
    fastest: Run,
}

impl Summary {
    fn of(mut runs: Vec<Run>) -> Option<Summary> {
        let min_median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (v[0], v[v.len() / 2])
        };
        let wall = min_median(runs.iter().map(|r| r.wall).collect());
        let cpu = min_median(runs.iter().map(|r| r.cpu_total).collect());
        runs.sort_by(|a, b| a.wall.total_cmp(&b.wall));
        let fastest = runs.into_iter().next()?;
        Some(Summary { wall, cpu, fastest })
    }
}

/// One timed fit: wall time, on-CPU time summed over the pool's threads, and the result.
struct Run {
    wall: f64,
    cpu_total: f64,
    theta: nalgebra::DVector<f64>,
}

/// The on-CPU time of every worker thread of `pool` so far, s: the run time the kernel
/// accounts to the thread (`/proc/thread-self/schedstat`, ns), read by the thread itself.
/// Time the thread waited while other jobs held the core is not in it, unlike wall time.
fn pool_cpu_seconds(pool: &rayon::ThreadPool) -> Vec<f64> {
    pool.broadcast(|_| {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
            .map_or(f64::NAN, |ns| ns as f64 * 1e-9)
    })
}
