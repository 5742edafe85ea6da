//! The 5-unit walker's two options (configs/walker-5.toml): the demonstration whose ankle
//! torques always sum to `ankle_torque_sum`, and the stance frame (`Task::policy_mirror`).
//!
//! - The demonstration keeps the sum at every step and still walks on the four starts.
//! - The mirror is the robot's own symmetry: the demonstration's torques at a state are the
//!   mirrored torques at the mirrored state, and the stance-leg feature is not an input.
//! - A 5-unit policy in the stance frame, fitted to that demonstration as
//!   `[task.init.demo_policy]` does, walks on all four starts; without the stance frame it
//!   does not.
//! - Bad settings are refused by name.

mod common;

use cgps_core::fit::{FitParams, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::{Problem, Split};
use cgps_sim::TaskSpec;
use cgps_sim::demo::{Simbicon, demo_policy_data, demo_rollout};
use nalgebra::DVector;

/// The `[task]` of configs/walker-5.toml.
fn spec() -> TaskSpec {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/walker-5.toml");
    let text = std::fs::read_to_string(path).expect("configs/walker-5.toml");
    let table: toml::Table = toml::from_str(&text).expect("TOML");
    table["task"].clone().try_into().expect("task spec")
}

#[test]
fn the_demonstration_keeps_its_ankle_torque_sum_and_walks() {
    let spec = spec();
    let sum = spec.demo.ankle_torque_sum.expect("walker-5 sets ankle_torque_sum");
    let task = spec.build().expect("task");
    for i in 0..task.spec().train.len() {
        let r = demo_rollout(&task, Split::Train, i, task.spec().horizon()).expect("rollout");
        for (t, u) in r.u.iter().enumerate() {
            assert!((u[2] + u[5] - sum).abs() < 1e-9, "condition {i}, step {t}: {u}");
        }
        let verdict = task.success(Split::Train, i, &r.x, &r.u).expect("verdict");
        eprintln!("condition {i}: {verdict:?}");
        assert!(verdict.success, "condition {i}: {verdict:?}");
    }
}

#[test]
fn the_mirror_is_the_robots_symmetry_and_the_stance_leg_is_not_an_input() {
    let task = spec().build().expect("task");
    let (n, m) = (Problem::state_dim(&task), task.model().action_dim());
    let mirror = task.policy_mirror().expect("stance_frame gives a mirror");
    mirror.validate(n, m).expect("valid mirror");
    let physical = task.model().state_dim();
    assert_eq!(mirror.switch, physical, "the stance-leg feature selects the frame");
    let inputs = task.policy_inputs();
    assert!(!inputs.contains(&0) && !inputs.contains(&mirror.switch));
    assert_eq!(inputs.len(), n - 2);

    // Along the demonstration, on both stance legs: the controller's torques at the mirrored
    // physical state are its torques mirrored.
    let dynamics = task.dynamics(Split::Train, 0).expect("dynamics");
    let controller = Simbicon::new(task.spec().demo.clone(), task.model().clone(), {
        dynamics.terrain().clone()
    })
    .expect("controller");
    let r = demo_rollout(&task, Split::Train, 0, task.spec().horizon()).expect("rollout");
    let mut sides = [0, 0];
    for x in &r.x {
        let stance = usize::from(x[mirror.switch] > 0.0);
        sides[stance] += 1;
        assert_eq!(mirror.applies(x.as_slice()), stance == 1);
        let mut swapped = DVector::from_fn(n, |i, _| x[mirror.state[i]]);
        swapped[mirror.switch] = -x[mirror.switch];
        let u = controller.clone().action(x);
        let v = controller.clone().action(&swapped);
        let v_back = DVector::from_fn(m, |j, _| v[mirror.action[j]]);
        assert!((&u - &v_back).norm() < 1e-9 * (1.0 + u.norm()), "{u} vs {v_back}");
    }
    assert!(sides[0] > 20 && sides[1] > 20, "both legs stand: {sides:?}");
}

/// Fits 5 hidden units (with the stance frame's mirror if `stance_frame`) to the walker-5
/// config's demonstration set and returns how many of the four starts it walks from.
fn walks_with_five_units(stance_frame: bool) -> usize {
    let mut spec = spec();
    spec.stance_frame = stance_frame;
    let task = spec.build().expect("task");
    let params = task.spec().init.demo_policy.clone().expect("demo_policy");
    let data = demo_policy_data(&task, &params).expect("demo policy data");
    let config =
        PolicyConfig { hidden: vec![5], mirror: task.policy_mirror(), ..PolicyConfig::default() };
    let (n, m) = (Problem::state_dim(&task), task.model().action_dim());
    let mut rng = stream(1, 0, 0, StreamPurpose::PolicyInit);
    let mut policy =
        GaussianMlpPolicy::new(&config, n, m, task.policy_inputs(), &mut rng).expect("new");
    let fit = FitParams { max_iterations: params.fit_iterations, ..FitParams::default() };
    fit_policy(&mut policy, &data, &fit).expect("fit policy");
    (0..4)
        .filter(|&i| {
            let report = common::policy_verdict(&task, &policy, i);
            eprintln!("stance frame {stance_frame}: condition {i}: {report:?}");
            report.success
        })
        .count()
}

#[test]
fn five_units_fitted_in_the_stance_frame_walk_and_without_it_do_not() {
    assert_eq!(walks_with_five_units(true), 4);
    assert!(walks_with_five_units(false) < 4);
}

#[test]
fn bad_settings_are_refused_by_name() {
    let mut no_gait = spec();
    no_gait.gait_features = false;
    let err = no_gait.build().err().expect("refused").to_string();
    assert!(err.contains("stance_frame"), "{err}");
    let mut swimmer = TaskSpec::swimmer_default();
    swimmer.stance_frame = true;
    let err = swimmer.build().err().expect("refused").to_string();
    assert!(err.contains("stance_frame"), "{err}");
    let mut bad_sum = spec();
    bad_sum.demo.ankle_torque_sum = Some(f64::NAN);
    let err = bad_sum.build().err().expect("refused").to_string();
    assert!(err.contains("ankle_torque_sum"), "{err}");
    // Without the stance frame there is no mirror and the stance leg is an input.
    let mut plain = spec();
    plain.stance_frame = false;
    let task = plain.build().expect("task");
    assert!(task.policy_mirror().is_none());
    assert!(task.policy_inputs().contains(&task.model().state_dim()));
}
