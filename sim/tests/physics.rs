//! Physics sanity: a coasting swimmer loses kinetic energy monotonically, an unactuated walker
//! falls, and a 500 N, 100 ms push changes the walker's momentum by 50 N·s.

mod common;

use cgps_core::{Dynamics, Split};
use cgps_sim::robots::Robot;
use cgps_sim::{PushSpec, RobotDynamics, SwimmerParams, TaskSpec, Terrain, WalkerParams};
use nalgebra::DVector;

#[test]
fn coasting_swimmer_loses_kinetic_energy_monotonically() {
    let p = SwimmerParams::default();
    let d = RobotDynamics::new(p.model(), Terrain::flat(), None, 0.05).expect("swimmer");
    let model = d.model().clone();
    // Start moving (root velocity, spin, joint velocities), then coast with zero torque.
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.1, 0.3, -0.2, 0.8, -0.5, 0.4, 1.0, -1.5]);
    let zero = DVector::zeros(2);
    let mut energy = model.kinetic_energy(x.as_slice());
    let start = energy;
    for t in 0..200 {
        x = d.step(t, &x, &zero).expect("step");
        let e = model.kinetic_energy(x.as_slice());
        assert!(e < energy, "kinetic energy rose at t = {t}: {energy} -> {e}");
        energy = e;
    }
    assert!(
        energy < 0.01 * start,
        "drag should dissipate most energy in 10 s: {start} -> {energy}"
    );
}

#[test]
fn unactuated_walker_falls() {
    let task = TaskSpec::walker_default().build().expect("walker");
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let mut x = task.initial(Split::Train, 0).expect("initial").mean().clone();
    let start_height = x[1];
    let zero = DVector::zeros(6);
    for t in 0..300 {
        x = d.step(t, &x, &zero).expect("step");
    }
    assert!(
        x[1] < 0.5,
        "torso height after 3 s without torques: {} (started at {start_height})",
        x[1]
    );
    assert!(x[1] > 0.0, "the walker must not sink through the ground: {}", x[1]);
}

#[test]
fn push_changes_momentum_by_its_impulse() {
    // In the air, gravity only changes vertical momentum, so the horizontal momentum change
    // is the push's impulse: 500 N × 0.1 s = 50 N·s.
    let p = WalkerParams::default();
    let push = PushSpec { force: 500.0, duration: 0.1, at_step: 5 };
    let d = RobotDynamics::new(p.model(), Terrain::flat(), Some(push), 0.01).expect("walker");
    let model = d.model().clone();
    let mut x = DVector::zeros(18);
    x[1] = 50.0;
    x[3] = 0.3;
    x[4] = -0.4;
    let before = model.linear_momentum(x.as_slice()).x;
    let zero = DVector::zeros(6);
    for t in 0..20 {
        x = d.step(t, &x, &zero).expect("step");
    }
    let change = model.linear_momentum(x.as_slice()).x - before;
    assert!((change - 50.0).abs() < 0.02 * 50.0, "momentum change {change} N·s, expected 50");
    assert_eq!(push.steps(0.01), 10);
}

#[test]
fn pushed_walker_moves_faster_than_unpushed() {
    let push = PushSpec { force: 500.0, duration: 0.1, at_step: 30 };
    let pushed = common::pushed_walker(push, 80);
    let plain = common::walker_task(&[], 80);
    let (a, _) = common::pushed_demo(&pushed, 0, 80);
    let b = common::demo(&plain, 0, 80);
    assert_eq!(a[30], b.x[30], "identical before the push");
    assert!(
        a[45][9] > b.x[45][9] + 0.5,
        "torso velocity after the push: {} vs {}",
        a[45][9],
        b.x[45][9]
    );
}
