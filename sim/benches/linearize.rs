//! Finite-difference linearization per time step (core's `linearize`, parallel over t):
//! walker forward and central differences on one thread, the overhead beyond the raw
//! (n + m + 1) steps, the speed-up on two threads, and the swimmer.
//!
//! `cargo bench -p cgps-sim --bench linearize`

use std::time::Instant;

use cgps_core::linearize::{FdMethod, FdParams, linearize};
use cgps_core::{Dynamics, Split};
use cgps_sim::TaskSpec;
use cgps_sim::demo::demo_rollout;
use nalgebra::{DMatrix, DVector};

/// Repetitions of every measurement.
const REPS: usize = 15;

/// The minimum over repetitions: the machine is shared, and other jobs only ever add time.
fn minimum(v: Vec<f64>) -> f64 {
    v.into_iter().fold(f64::INFINITY, f64::min)
}

/// Minimum time per time step (µs) of linearizing (xs, us) on a pool of `threads`.
fn lin_us(
    d: &dyn Dynamics,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    method: FdMethod,
    threads: usize,
) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    let n = d.state_dim();
    let fd = FdParams { method, epsilon: if method == FdMethod::Forward { 1e-7 } else { 1e-5 } };
    let noise = DMatrix::zeros(n, n);
    let samples = (0..REPS)
        .map(|_| {
            pool.install(|| {
                let start = Instant::now();
                std::hint::black_box(linearize(d, xs, us, &fd, &noise).expect("linearize"));
                start.elapsed().as_secs_f64() / (xs.len() - 1) as f64 * 1e6
            })
        })
        .collect();
    minimum(samples)
}

/// Minimum time (µs) of one Markov step over the trajectory, on one thread.
fn step_us(d: &dyn Dynamics, xs: &[DVector<f64>], us: &[DVector<f64>]) -> f64 {
    let samples = (0..REPS)
        .map(|_| {
            let start = Instant::now();
            for t in 0..xs.len() - 1 {
                std::hint::black_box(d.step(t, &xs[t], &us[t]).expect("step"));
            }
            start.elapsed().as_secs_f64() / (xs.len() - 1) as f64 * 1e6
        })
        .collect();
    minimum(samples)
}

fn main() {
    let walker = TaskSpec::walker_default().build().expect("walker");
    let demo = demo_rollout(&walker, Split::Train, 0, 201).expect("demo");
    let d = walker.dynamics(Split::Train, 0).expect("dynamics");
    let (n, m) = (18, 6);
    let step = step_us(d, &demo.x, &demo.u);
    let raw = {
        let samples = (0..REPS)
            .map(|_| {
                let start = Instant::now();
                std::hint::black_box(
                    d.rollout_persistent(&demo.x[0], &demo.u[..200]).expect("rollout"),
                );
                start.elapsed().as_secs_f64() / 200.0 * 1e6
            })
            .collect();
        minimum(samples)
    };
    let fwd1 = lin_us(d, &demo.x, &demo.u, FdMethod::Forward, 1);
    let fwd2 = lin_us(d, &demo.x, &demo.u, FdMethod::Forward, 2);
    let cen1 = lin_us(d, &demo.x, &demo.u, FdMethod::Central, 1);
    let k = (n + m + 1) as f64;
    println!("walker: Markov step {step:.2} µs, plain rapier step {raw:.2} µs");
    println!("walker forward FD, 1 thread: {fwd1:.1} µs per time step (target <= 600)");
    println!(
        "  overhead beyond {k} Markov steps: {:+.1}% (target <= 15%)",
        (fwd1 / (k * step) - 1.0) * 100.0
    );
    println!("  overhead beyond {k} plain rapier steps: {:+.1}%", (fwd1 / (k * raw) - 1.0) * 100.0);
    println!("walker central FD, 1 thread: {cen1:.1} µs per time step");
    println!(
        "walker forward FD, 2 threads: {fwd2:.1} µs per time step, speed-up {:.2}x (target >= 1.8)",
        fwd1 / fwd2
    );

    let swimmer = TaskSpec::swimmer_default().build().expect("swimmer");
    let s = swimmer.dynamics(Split::Train, 0).expect("dynamics");
    let us: Vec<DVector<f64>> = (0..201)
        .map(|t| DVector::from_fn(2, |k, _| 3.0 * ((t as f64) * 0.3 - k as f64).sin()))
        .collect();
    let xs = s.rollout(&DVector::zeros(10), &us[..200]).expect("rollout");
    let sw = lin_us(s, &xs, &us[..201], FdMethod::Forward, 1);
    let swc = lin_us(s, &xs, &us[..201], FdMethod::Central, 1);
    println!(
        "swimmer forward FD, 1 thread: {sw:.1} µs per time step (target <= 150); central {swc:.1} µs"
    );
}
