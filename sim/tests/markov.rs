//! The step is an exact function of (t, x, u): writing x_t into a brand-new world (new
//! template copy, new pipeline, no per-thread cache) and stepping with u_t reproduces x_{t+1}
//! bitwise, for each robot, on flat ground and on terrain, with and without a push.

mod common;

use cgps_core::{Dynamics, Split};
use cgps_sim::robots::Robot;
use cgps_sim::{PushSpec, RobotDynamics, SwimmerParams, TaskSpec, Terrain};
use nalgebra::DVector;
use rayon::prelude::*;

fn assert_markov(dynamics: &RobotDynamics, xs: &[DVector<f64>], us: &[DVector<f64>], what: &str) {
    let mut checked = 0;
    for t in 0..xs.len() - 1 {
        let fresh = dynamics.step_in_new_world(t, &xs[t], &us[t]).expect("step");
        assert!(
            fresh.iter().zip(xs[t + 1].iter()).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{what}: x_{} differs from a fresh-world step by {:e}",
            t + 1,
            (&fresh - &xs[t + 1]).amax()
        );
        checked += 1;
    }
    assert!(checked > 0);
}

/// Steps the same (x_t, u_t) pairs on rayon's threads in a scrambled order: the per-thread
/// scratch worlds must not leak anything between steps.
fn assert_thread_independent(dynamics: &RobotDynamics, xs: &[DVector<f64>], us: &[DVector<f64>]) {
    let order: Vec<usize> = (0..xs.len() - 1).rev().collect();
    let next: Vec<(usize, DVector<f64>)> =
        order.par_iter().map(|&t| (t, dynamics.step(t, &xs[t], &us[t]).expect("step"))).collect();
    for (t, x) in next {
        assert_eq!(x, xs[t + 1], "parallel step at t = {t}");
    }
}

#[test]
fn swimmer_step_is_markov() {
    let d = RobotDynamics::new(SwimmerParams::default().model(), Terrain::flat(), None, 0.05)
        .expect("swimmer");
    let us = common::actions(1, 200, 2, 5.0);
    let xs = d.rollout(&DVector::zeros(10), &us).expect("rollout");
    assert_markov(&d, &xs, &us, "swimmer");
    assert_thread_independent(&d, &xs, &us);
}

#[test]
fn walker_step_is_markov_on_flat_ground_and_terrain() {
    let task = common::walker_task(&[0, 1], 400);
    for i in 0..3 {
        let demo = common::demo(&task, i, 400);
        let d = task.dynamics(Split::Train, i).expect("dynamics");
        assert_markov(d, &demo.x, &demo.u, &format!("walker condition {i}"));
        assert_thread_independent(d, &demo.x, &demo.u);
    }
}

#[test]
fn walker_falling_with_random_torques_is_markov() {
    // Random torques make the walker fall and kick on the ground: many contact changes.
    let task = common::walker_task(&[2], 300);
    for i in 0..2 {
        let d = task.dynamics(Split::Train, i).expect("dynamics");
        let us = common::actions(7 + i as u64, 300, 6, 60.0);
        let x0 = task.initial(Split::Train, i).expect("initial").mean().clone();
        let xs = d.rollout(&x0, &us).expect("rollout");
        assert_markov(d, &xs, &us, "falling walker");
    }
}

#[test]
fn pushed_walker_is_markov_and_time_varying() {
    let task = common::pushed_walker(PushSpec { force: 400.0, duration: 0.1, at_step: 50 }, 150);
    let (xs, us) = common::pushed_demo(&task, 0, 150);
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    assert_markov(d, &xs, &us, "pushed walker");
    // The push makes the dynamics depend on t: the same (x, u) steps differently inside it.
    let (x, u) = (&xs[55], &us[55]);
    assert_ne!(d.step(55, x, u).expect("in push"), d.step(10, x, u).expect("outside push"));
}

#[test]
fn writing_a_state_reads_back_exactly() {
    let task = TaskSpec::walker_default().build().expect("walker");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let demo = common::demo(&task, 0, 120);
    for x in demo.x.iter().step_by(7) {
        assert_eq!(&d.write_read(x).expect("write/read"), x);
    }
}
