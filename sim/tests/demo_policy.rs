//! The demonstration fit of `[task.init.demo_policy]`: the controller's noise-free actions
//! on its own noisy rollouts. The labels must be the controller's actions at the recorded
//! states, the set must be reproducible from its seed, and a 10-unit policy fitted to it (with
//! the gait features) must walk in closed loop, which a fit to noise-free rollouts does not.

mod common;

use cgps_core::fit::{FitParams, fit_policy};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::{PolicyLinearization, Problem, Split};
use cgps_sim::demo::{DemoPolicyParams, Simbicon, demo_policy_data};
use cgps_sim::spec::InitialPerturbation;
use cgps_sim::{ConditionSpec, Task, TaskSpec};
use nalgebra::DVector;

const HORIZON: usize = 300;

/// The Figure 1 walker's four training starts, with gait features.
fn walker() -> Task {
    let mut spec = TaskSpec::walker_default();
    spec.horizon = Some(HORIZON);
    spec.gait_features = true;
    spec.train = (1..=4)
        .map(|seed| ConditionSpec {
            initial: InitialPerturbation {
                seed,
                position_std: 0.01,
                velocity_std: 0.05,
                ..InitialPerturbation::default()
            },
            ..ConditionSpec::default()
        })
        .collect();
    spec.build().expect("walker builds")
}

#[test]
fn labels_are_the_controllers_actions_and_the_set_follows_its_seed() {
    let task = walker();
    let params = DemoPolicyParams { rollouts: 2, ..DemoPolicyParams::default() };
    let data = demo_policy_data(&task, &params).expect("demo policy data");
    assert_eq!(data.state_dim(), Problem::state_dim(&task));
    assert!(data.len() > 4 * 2 * HORIZON / 2, "{} samples", data.len());
    assert!(data.len() <= 4 * 2 * HORIZON);
    let dynamics = task.dynamics(Split::Train, 0).expect("dynamics");
    let g =
        Simbicon::new(task.spec().demo.clone(), task.model().clone(), dynamics.terrain().clone())
            .expect("new");
    for r in (0..data.len()).step_by(97) {
        let x = DVector::from_iterator(data.state_dim(), data.states().row(r).iter().copied());
        let u = g.clone().action(&x);
        let label = data.targets().row(r).transpose();
        assert_eq!(u, label, "sample {r}");
    }
    // The noise spreads the rollouts: the same time step differs between rollouts.
    let (first, second) = (data.states().row(0), data.states().row(HORIZON / 2));
    assert_ne!(first, second);
    assert_eq!(demo_policy_data(&task, &params).expect("demo policy data"), data);
    let other = DemoPolicyParams { seed: 1, ..params.clone() };
    assert_ne!(demo_policy_data(&task, &other).expect("demo policy data"), data);
}

#[test]
fn bad_settings_are_refused_by_name() {
    let task = walker();
    for (p, name) in [
        (DemoPolicyParams { noise_std: -1.0, ..Default::default() }, "noise_std"),
        (DemoPolicyParams { noise_std: f64::NAN, ..Default::default() }, "noise_std"),
        (DemoPolicyParams { policy_std: 0.0, ..Default::default() }, "policy_std"),
        (DemoPolicyParams { rollouts: 0, ..Default::default() }, "rollouts"),
        (DemoPolicyParams { fit_iterations: 0, ..Default::default() }, "fit_iterations"),
    ] {
        let err = demo_policy_data(&task, &p).expect_err("demo policy data is refused").to_string();
        assert!(err.contains(name), "{err}");
    }
    let mut spec = TaskSpec::swimmer_default();
    spec.init.demo_policy = Some(DemoPolicyParams::default());
    let err = spec.build().err().expect("refused").to_string();
    assert!(err.contains("init.demo_policy"), "{err}");
}

/// Fits 10 hidden units to the set built with `noise_std` and rolls the deterministic policy
/// out on every training condition; returns how many walked the horizon without falling.
fn conditions_walked(task: &Task, noise_std: f64) -> usize {
    let params = DemoPolicyParams { noise_std, ..DemoPolicyParams::default() };
    let data = demo_policy_data(task, &params).expect("demo policy data");
    let config = PolicyConfig { hidden: vec![10], ..PolicyConfig::default() };
    let (n, m) = (Problem::state_dim(task), task.model().action_dim());
    let mut rng = stream(1, 0, 0, StreamPurpose::PolicyInit);
    let mut policy =
        GaussianMlpPolicy::new(&config, n, m, task.policy_inputs(), &mut rng).expect("new");
    let fit = FitParams { max_iterations: params.fit_iterations, ..FitParams::default() };
    fit_policy(&mut policy, &data, &fit).expect("fit policy");
    // Σπ is the group's A = policy_std²·I.
    let expected = params.policy_std * params.policy_std;
    assert!(
        (policy.covariance() - nalgebra::DMatrix::identity(m, m) * expected).norm()
            < 1e-9 * expected
    );
    (0..4)
        .filter(|&i| {
            let report = common::policy_verdict(task, &policy, i);
            eprintln!("noise {noise_std}: condition {i}: {report:?}");
            !report.fell
        })
        .count()
}

#[test]
fn a_small_policy_fitted_to_the_noisy_demonstration_walks() {
    let task = walker();
    assert_eq!(conditions_walked(&task, 30.0), 4);
    assert!(conditions_walked(&task, 0.0) < 4);
}
