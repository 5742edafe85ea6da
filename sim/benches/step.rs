//! One physics step of each robot: the Markov step (`Dynamics::step`: template copy, state
//! write, step, read) and a plain rapier step in a continuously stepped world.
//!
//! `cargo bench -p cgps-sim --bench step`

use std::hint::black_box;
use std::time::Instant;

use cgps_core::{Dynamics, Split};
use cgps_sim::demo::demo_rollout;
use cgps_sim::{RobotDynamics, TaskSpec};
use nalgebra::DVector;

/// Median over `reps` repetitions of the mean time per call of `f` over `n` calls, in µs.
fn time_us(reps: usize, n: usize, mut f: impl FnMut(usize)) -> f64 {
    let mut samples: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            for i in 0..n {
                f(i);
            }
            start.elapsed().as_secs_f64() / n as f64 * 1e6
        })
        .collect();
    samples.sort_by(f64::total_cmp);
    samples[reps / 2]
}

fn report(name: &str, d: &RobotDynamics, xs: &[DVector<f64>], us: &[DVector<f64>]) {
    let t = xs.len() - 1;
    let markov = time_us(9, t, |i| {
        black_box(d.step(i, &xs[i], &us[i]).expect("step"));
    });
    let raw = time_us(9, 1, |_| {
        black_box(d.rollout_persistent(&xs[0], &us[..t]).expect("rollout"));
    }) / t as f64;
    println!(
        "{name:<8} Markov step {markov:7.2} µs | plain rapier step {raw:7.2} µs | ratio {:.2}",
        markov / raw
    );
}

fn main() {
    let walker = TaskSpec::walker_default().build().expect("walker");
    let demo = demo_rollout(&walker, Split::Train, 0, 500).expect("demo");
    report("walker", walker.dynamics(Split::Train, 0).expect("dynamics"), &demo.x, &demo.u);

    let swimmer = TaskSpec::swimmer_default().build().expect("swimmer");
    let d = swimmer.dynamics(Split::Train, 0).expect("dynamics");
    let us: Vec<DVector<f64>> = (0..500)
        .map(|t| DVector::from_fn(2, |k, _| 3.0 * ((t as f64) * 0.3 - k as f64).sin()))
        .collect();
    let xs = d.rollout(&DVector::zeros(10), &us).expect("rollout");
    report("swimmer", d, &xs, &us);
}
