//! Initialization: iLQG from rest makes the swimmer swim forward at 80% of its target or
//! more, and DDP tracking of the demonstration gives a walking q(τ).

use cgps_core::{Dynamics, Problem, Split};
use cgps_sim::spec::InitialPerturbation;
use cgps_sim::{ConditionSpec, TaskSpec};

#[test]
fn ilqg_makes_the_swimmer_swim_forward() {
    let task = TaskSpec::swimmer_default().build().expect("swimmer");
    let init = task.initial_trajectory(0).expect("iLQG");
    let sol = &init.solution;
    let first = sol.cost_history[0];
    eprintln!(
        "iLQG: {} iterations, converged {}, cost {first} -> {}",
        sol.iterations, sol.converged, sol.cost
    );
    assert!(sol.cost < 0.8 * first, "iLQG barely improved the cost: {first} -> {}", sol.cost);
    let target = task.cost(Split::Train, 0).expect("cost").params().target_velocity;
    let report = task.success(Split::Train, 0, &sol.x, &sol.u).expect("report");
    eprintln!("mean forward velocity {} of target {target}", report.mean_forward_velocity);
    assert!(
        report.mean_forward_velocity >= 0.8 * target,
        "mean forward velocity {} is below 80% of the target {target}",
        report.mean_forward_velocity
    );
    assert!(report.success, "the iLQG gait fails the task's own success test: {report:?}");
    // The second half swims at the target too (a gait, not a single lunge).
    let half = sol.x.len() / 2;
    let late = (sol.x[sol.x.len() - 1][0] - sol.x[half][0])
        / ((sol.x.len() - 1 - half) as f64 * task.dt());
    assert!(late >= 0.8 * target, "late forward velocity {late} of target {target}");
    // The gait stays off the torque clamp and the joint limits, where iLQG has no gradient.
    let p = cgps_sim::SwimmerParams::default();
    let max_u = sol.u.iter().map(|u| u.amax()).fold(0.0, f64::max);
    assert!(max_u < p.torque_limit, "torque {max_u} reaches the limit {}", p.torque_limit);
    let max_q = sol.x.iter().map(|x| x.rows(3, 2).amax()).fold(0.0, f64::max);
    assert!(max_q < p.joint_limit, "joint angle {max_q} reaches the limit {}", p.joint_limit);
    let q = &init.q;
    assert_eq!(q.horizon(), task.horizon());
    assert_eq!(q.x_hat(), &sol.x[..]);
}

#[test]
fn ilqg_swims_from_a_perturbed_start() {
    // Joint angles, root height and angle perturbed by 0.05 rad (as in the experiment
    // configs): iLQG must not stall with joints on their limits or torques on the clamp.
    let mut spec = TaskSpec::swimmer_default();
    spec.train = vec![ConditionSpec {
        initial: InitialPerturbation { seed: 3, position_std: 0.05, ..Default::default() },
        ..ConditionSpec::default()
    }];
    let task = spec.build().expect("swimmer");
    let init = task.initial_trajectory(0).expect("iLQG");
    let sol = &init.solution;
    let target = task.cost(Split::Train, 0).expect("cost").params().target_velocity;
    let report = task.success(Split::Train, 0, &sol.x, &sol.u).expect("report");
    eprintln!("perturbed start: mean forward velocity {}", report.mean_forward_velocity);
    assert!(
        report.success && report.mean_forward_velocity >= 0.8 * target,
        "perturbed start swims at {} of target {target}",
        report.mean_forward_velocity
    );
}

#[test]
fn tracking_the_demonstration_gives_a_walking_distribution() {
    let mut spec = TaskSpec::walker_default();
    spec.horizon = Some(120);
    spec.init.ilqg.max_iterations = 8;
    let task = spec.build().expect("walker");
    let init = task.initial_trajectory(0).expect("DDP tracking");
    let sol = &init.solution;
    assert_eq!(init.demo_x.len(), 120);
    assert!(sol.cost <= sol.cost_history[0]);
    let report = task.success(Split::Train, 0, &sol.x, &sol.u).expect("report");
    assert!(!report.fell, "tracked trajectory fell: {report:?}");
    // q's nominal is the real rollout of its actions.
    let d = task.dynamics(Split::Train, 0).expect("dynamics");
    let q = &init.q;
    for t in 0..task.horizon() - 1 {
        let next = d.step(t, &q.x_hat()[t], &q.u_hat()[t]).expect("step");
        assert!((next - &q.x_hat()[t + 1]).amax() < 1e-9, "x_hat is not a rollout at t = {t}");
    }
    assert_eq!(task.num_conditions(Split::Train), 1);
}
