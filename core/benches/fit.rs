//! Policy-fit benchmark: 100,000 weighted samples, an 18 → 50 softplus → 6 network,
//! 100 L-BFGS iterations in f64, timed on 1 and on 2 rayon threads in the same process.
//!
//! Run: `cargo bench -p cgps-core --bench fit`. Prints wall times, the speed-up, and whether
//! both thread counts gave the same θ bit for bit.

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

    let mut results = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let mut policy = initial.clone();
        let (start, cpu_start) = (Instant::now(), process_cpu_seconds());
        let report = pool.install(|| fit_policy(&mut policy, &data, &params))?;
        let seconds = start.elapsed().as_secs_f64();
        let cpu = process_cpu_seconds().zip(cpu_start).map(|(b, a)| b - a);
        println!(
            "fit {SAMPLES} samples, {STATE_DIM}->{HIDDEN}->{ACTION_DIM}, threads {threads}: {seconds:.3} s \
             (cpu {}, {} iterations, {} evaluations, {:.2} ms/evaluation, loss {:.6} -> {:.6}, {})",
            cpu.map(|c| format!("{c:.2} s")).unwrap_or_else(|| "n/a".into()),
            report.iterations,
            report.evaluations,
            1e3 * seconds / report.evaluations as f64,
            report.loss_before,
            report.loss_after,
            report.termination,
        );
        results.push((seconds, policy.params()));
    }
    let identical =
        results[0].1.iter().zip(results[1].1.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
    println!(
        "speed-up on 2 threads: {:.2}x; θ bitwise identical: {identical}",
        results[0].0 / results[1].0
    );
    Ok(())
}

/// User + system CPU time of this process (Linux `/proc/self/stat`, clock ticks of 10 ms), so
/// that a wall time inflated by other load on the machine can be recognized as such.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesized command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}
