//! One CGPS iteration of the analytic point-mass task (4 conditions, T = 40, 12 hidden
//! units), with its time broken down into trajectory optimization, policy fit and duals.
//!
//! Run: `cargo bench -p cgps-core --bench cgps_iteration`

use std::time::Instant;

use cgps_core::cgps::{Algorithm, Cgps, CgpsConfig, IterationTimings, run_iteration};
use cgps_testkit::point_mass::{PointMassTask, initial_trajectories};

fn main() {
    let threads = [1usize, 2];
    let iterations = 5u64;
    println!(
        "CGPS iteration, point mass (4 conditions, T = 40, 12 hidden units), {iterations} iterations"
    );
    println!(
        "threads  total/iter  traj_opt(sum)  linearize(sum)  jobs_wall  fit      duals    evaluate"
    );
    for &n in &threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool");
        let (wall, mean) = pool.install(|| run(iterations));
        println!(
            "{n:>7}  {:>8.2}ms  {:>11.2}ms  {:>12.2}ms  {:>7.2}ms  {:>6.2}ms  {:>6.2}ms  {:>6.2}ms",
            wall * 1e3,
            mean.traj_opt * 1e3,
            mean.linearize * 1e3,
            mean.jobs_wall * 1e3,
            mean.fit * 1e3,
            mean.duals * 1e3,
            mean.evaluate * 1e3
        );
    }
}

/// Mean wall time per iteration and the mean of each timing.
fn run(iterations: u64) -> (f64, IterationTimings) {
    let task = PointMassTask::new();
    let mut config = CgpsConfig {
        algorithm: Algorithm::Cgps,
        seed: 7,
        iterations,
        samples_per_condition: 8,
        ..CgpsConfig::default()
    };
    config.policy.hidden = vec![12];
    let q0 = initial_trajectories(&task, &config);
    let mut cgps = Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("valid run");
    let start = Instant::now();
    let mut sum = IterationTimings::default();
    while !cgps.is_finished() {
        let t = run_iteration(&mut cgps, &task).expect("iteration").timings;
        sum.traj_opt += t.traj_opt;
        sum.linearize += t.linearize;
        sum.jobs_wall += t.jobs_wall;
        sum.fit += t.fit;
        sum.duals += t.duals;
        sum.evaluate += t.evaluate;
    }
    let k = iterations as f64;
    let mean = IterationTimings {
        traj_opt: sum.traj_opt / k,
        linearize: sum.linearize / k,
        jobs_wall: sum.jobs_wall / k,
        fit: sum.fit / k,
        duals: sum.duals / k,
        evaluate: sum.evaluate / k,
        ..IterationTimings::default()
    };
    (start.elapsed().as_secs_f64() / k, mean)
}
