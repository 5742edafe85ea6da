//! The SIMBICON-style controller walks for 10 s without falling on flat ground and on four
//! seeded 10° terrains, with torques that do not chatter from one control step to the next,
//! and its torques are a function of the state alone; configs written for the timed state
//! machine it replaced still load.

mod common;

use cgps_core::Split;
use cgps_sim::demo::Simbicon;

#[test]
fn demo_walks_ten_seconds_on_flat_ground_and_four_terrains() {
    let seeds = [0, 1, 2, 3];
    let task = common::walker_task(&seeds, 1000);
    for i in 0..=seeds.len() {
        let demo = common::demo(&task, i, 1000);
        let report = task.success(Split::Train, i, &demo.x, &demo.u).expect("report");
        let distance = demo.x[999][0] - demo.x[0][0];
        assert!(!report.fell, "condition {i} fell: {report:?}");
        assert!(distance > 3.0, "condition {i} walked only {distance:.2} m in 10 s");
        assert!(demo.steps >= 10, "condition {i} took only {} steps", demo.steps);
        // A period-two oscillation of the PD loop makes |u_t+1 − u_t| about twice |u_t|; a
        // smooth gait changes its torques by much less than their size, except where the
        // stance leg changes.
        let rms = |v: Vec<f64>| (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt();
        let size = rms(demo.u.iter().map(|u| u.norm()).collect());
        let change = rms(demo.u.windows(2).map(|w| (&w[1] - &w[0]).norm()).collect());
        assert!(
            change < 0.8 * size,
            "condition {i}: rms |u_t+1 - u_t| = {change:.1} against rms |u| = {size:.1} N·m"
        );
    }
}

/// A policy π(u|x) can only reproduce a demonstration u_t = g(x_t). A controller with a
/// hidden phase (a timer, a remembered stance leg) gives different torques at the same state;
/// here a fresh controller, with no history, recomputes every action of a 10 s rollout from
/// its state alone, on flat ground and on a terrain.
#[test]
fn demo_action_is_a_function_of_the_state() {
    let task = common::walker_task(&[0], 1000);
    for i in 0..2 {
        let demo = common::demo(&task, i, 1000);
        let terrain = task.dynamics(Split::Train, i).expect("dynamics").terrain().clone();
        let fresh = || {
            Simbicon::new(task.spec().demo.clone(), task.model().clone(), terrain.clone())
                .expect("controller")
        };
        let mut stances = [0usize; 2];
        let (mut lift, mut strike) = (0, 0);
        for (t, (x, u)) in demo.x.iter().zip(&demo.u).enumerate() {
            let again = fresh().action(x);
            assert_eq!(&again, u, "condition {i}, t = {t}: the action depends on history");
            let gait = fresh().gait(x);
            stances[gait.stance] += 1;
            lift += usize::from(gait.strike == 0.0);
            strike += usize::from(gait.strike > 0.5);
        }
        // The rollout goes through every part of the gait, so the check above covers both
        // stance legs, the pure `Lift` targets and a blend weighted towards `Strike`.
        assert!(stances.iter().all(|&n| n > 100), "condition {i}: stance counts {stances:?}");
        assert!(lift > 100 && strike > 50, "condition {i}: {lift} Lift and {strike} α > 0.5 steps");
    }
}

/// The timed state machine's fields are gone: like any unknown field, each is a parse error
/// that names it, even at its old default.
#[test]
fn the_timed_machines_fields_are_unknown() {
    use cgps_sim::demo::SimbiconParams;
    for text in ["lift_duration = 0.253", "max_step_duration = 0.8"] {
        let err = toml::from_str::<SimbiconParams>(text).expect_err("a removed field");
        let field = text.split(' ').next().expect("a field name");
        assert!(err.to_string().contains(field), "{text}: {err}");
    }
    assert!(toml::from_str::<SimbiconParams>("kp_hip = 90.0").is_ok());
}

/// A walker given no torques falls, and the report's fall step is the first state that
/// fails the fall test (torso too low or tilted too far), with none before it.
#[test]
fn the_fall_step_is_the_first_state_that_fails_the_fall_test() {
    let task = common::walker_task(&[], 200);
    let dynamics = task.dynamics(Split::Train, 0).expect("dynamics");
    let mut xs = vec![task.initial(Split::Train, 0).expect("initial").mean().clone()];
    let us = vec![nalgebra::DVector::zeros(6); 200];
    for t in 0..199 {
        xs.push(dynamics.try_step(t, &xs[t], &us[t]).expect("step"));
    }
    let report = task.success(Split::Train, 0, &xs, &us).expect("report");
    let step = report.fell_at_step.expect("a limp walker falls");
    assert!(report.fell && step > 0, "{report:?}");
    let cost = task.cost(Split::Train, 0).expect("cost");
    let bounds = &task.spec().success;
    let fails = |x: &nalgebra::DVector<f64>| {
        cost.height_above_ground(x) < bounds.min_height || x[2].abs() > bounds.max_torso_angle
    };
    assert!(fails(&xs[step]), "state {step} fails the test");
    assert!(!xs[..step].iter().any(fails), "no state before {step} does");
    let demo = common::demo(&task, 0, 200);
    let walked = task.success(Split::Train, 0, &demo.x, &demo.u).expect("report");
    assert_eq!((walked.fell, walked.fell_at_step), (false, None));
}

/// The demonstration of a pushed condition is the walk the push interrupts: the same rollout
/// as on the condition without the push (the initialization tracks that walk through the push).
#[test]
fn a_pushed_conditions_demonstration_is_the_unpushed_walk() {
    let push = cgps_sim::PushSpec { force: 500.0, duration: 0.1, at_step: 40 };
    let pushed = common::pushed_walker(push, 150);
    let walking = common::walker_task(&[], 150);
    assert_eq!(common::demo(&pushed, 0, 150).x, common::demo(&walking, 0, 150).x);
    // The push itself is in the condition's dynamics.
    let dynamics = pushed.dynamics(Split::Train, 0).expect("dynamics");
    assert_eq!(dynamics.push_force(40), 500.0);
    assert_eq!(dynamics.without_push().push_force(40), 0.0);
}
