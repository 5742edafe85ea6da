//! `Cgps::pretrain_policy`: fitting the policy before the first iteration (the walker's
//! demonstration fit). The fitted policy is what iteration 0's jobs carry, and the fit is
//! refused once the run has started, leaving it unchanged.

use cgps_core::PolicyLinearization;
use cgps_core::cgps::{Cgps, CgpsConfig, run_iteration};
use cgps_core::error::CoreError;
use cgps_core::fit::{FitData, FitGroup, FitParams};
use cgps_testkit::point_mass::{PointMassTask, initial_trajectories};
use nalgebra::{DMatrix, DVector};

/// A known linear controller u = −K x on a grid of states: the data to pretrain on.
fn controller_data() -> (FitData, DMatrix<f64>) {
    let gain = DMatrix::from_row_slice(2, 4, &[1.5, 0.0, 0.8, 0.0, 0.0, 1.5, 0.0, 0.8]);
    let mut states = Vec::new();
    for a in [-1.0, -0.5, 0.0, 0.5, 1.0] {
        for b in [-1.0, 0.0, 1.0] {
            for c in [-0.5, 0.5] {
                states.push(DVector::from_vec(vec![a, b, c, -c * b]));
            }
        }
    }
    let xs = DMatrix::from_fn(states.len(), 4, |r, c| states[r][c]);
    let ys = DMatrix::from_fn(states.len(), 2, |r, c| -(&gain * &states[r])[c]);
    let groups = vec![FitGroup { lambda: 1.0, a_inv: DMatrix::identity(2, 2) }];
    (FitData::new(xs, ys, vec![0; states.len()], groups).expect("fit data"), gain)
}

fn fresh() -> Cgps {
    let task = PointMassTask::new();
    let mut config =
        CgpsConfig { seed: 3, iterations: 3, samples_per_condition: 4, ..CgpsConfig::default() };
    config.policy.hidden = vec![12];
    let q0 = initial_trajectories(&task, &config);
    Cgps::new(config, q0, 4, 2, vec![0, 1, 2, 3]).expect("valid run")
}

fn params() -> FitParams {
    FitParams { max_iterations: 500, ..FitParams::default() }
}

#[test]
fn the_pretrained_policy_fits_the_data_and_goes_into_iteration_zero() {
    let mut cgps = fresh();
    assert!(cgps.policy().is_none());
    assert!(cgps.jobs().expect("jobs").iter().all(|j| j.policy().is_none()));

    let mut cgps = fresh();
    let (data, gain) = controller_data();
    let report = cgps.pretrain_policy(&data, &params()).expect("pretrain");
    assert!(report.loss_after < 0.01 * report.loss_before, "{report:?}");
    let policy = cgps.policy().expect("fitted").clone();
    for x in [
        DVector::from_vec(vec![0.3, -0.2, 0.1, 0.05]),
        DVector::from_vec(vec![-0.6, 0.4, -0.2, 0.0]),
    ] {
        let want = -(&gain * &x);
        let got = policy.mean(&x);
        assert!((&got - &want).norm() < 0.05 * want.norm().max(0.1), "{got} vs {want}");
    }
    let jobs = cgps.jobs().expect("jobs");
    for job in &jobs {
        assert_eq!(job.policy().map(|p| p.params()), Some(policy.params()));
    }

    // The same data and seed give the same weights, bit for bit.
    let mut again = fresh();
    again.pretrain_policy(&data, &params()).expect("pretrain");
    assert_eq!(again.policy().expect("policy").params(), policy.params());
}

#[test]
fn pretraining_is_refused_once_the_run_has_started() {
    let (data, _) = controller_data();
    let mut cgps = fresh();
    cgps.jobs().expect("jobs");
    let err = cgps.pretrain_policy(&data, &params()).expect_err("refused once started");
    assert!(matches!(err, CoreError::OutOfOrder { .. }), "{err}");
    assert!(cgps.policy().is_none());

    let task = PointMassTask::new();
    let mut cgps = fresh();
    run_iteration(&mut cgps, &task).expect("iteration");
    let before = cgps.policy().expect("policy").params();
    assert!(cgps.pretrain_policy(&data, &params()).is_err());
    assert_eq!(cgps.policy().expect("policy").params(), before);
    assert_eq!(cgps.iteration(), 1);

    // Twice before the start is refused too: the second fit would silently replace the first.
    let mut cgps = fresh();
    cgps.pretrain_policy(&data, &params()).expect("pretrain");
    assert!(cgps.pretrain_policy(&data, &params()).is_err());
}

#[test]
fn the_trajectories_can_start_from_the_pretrained_policy() {
    let task = PointMassTask::new();
    let (data, _) = controller_data();
    let mut cgps = fresh();
    // Not before a policy has been fitted.
    assert!(matches!(cgps.follow_policy(&task), Err(CoreError::OutOfOrder { .. })));
    cgps.pretrain_policy(&data, &params()).expect("pretrain");
    let tracked = cgps.trajectories().to_vec();
    cgps.follow_policy(&task).expect("follow");
    let policy = cgps.policy().expect("policy").clone();
    for (i, (q, old)) in cgps.trajectories().iter().zip(&tracked).enumerate() {
        assert_eq!(q.x_hat()[0], old.x_hat()[0], "condition {i} starts where it did");
        assert_ne!(q.u_hat(), old.u_hat(), "condition {i} still follows the old controller");
        for t in [0, 10, q.horizon() - 1] {
            assert_eq!(q.u_hat()[t], policy.mean(&q.x_hat()[t]), "condition {i}, t = {t}");
            assert_eq!(q.big_k()[t], policy.mean_jacobian(&q.x_hat()[t]));
        }
    }
    // The first iteration runs from there.
    run_iteration(&mut cgps, &task).expect("iteration");
    assert!(cgps.follow_policy(&task).is_err());
}

#[test]
fn a_run_started_from_the_fitted_policy_is_the_same_as_fitting_and_following() {
    let task = PointMassTask::new();
    let (data, _) = controller_data();
    let mut stepwise = fresh();
    stepwise.pretrain_policy(&data, &params()).expect("pretrain");
    stepwise.follow_policy(&task).expect("follow");

    let config = stepwise.config().clone();
    let (mut direct, report) =
        Cgps::from_fitted_policy(config, &task, vec![0, 1, 2, 3], &data, &params())
            .expect("start from the fitted policy");
    assert!(report.loss_after < 0.01 * report.loss_before, "{report:?}");
    let json = |c: &Cgps| serde_json::to_string(c).expect("serialize");
    assert_eq!(json(&direct), json(&stepwise), "the same run state, bit for bit");

    // And the same first iteration (its wall-clock timings aside).
    run_iteration(&mut stepwise, &task).expect("iteration");
    run_iteration(&mut direct, &task).expect("iteration");
    assert_eq!(direct.policy().map(|p| p.params()), stepwise.policy().map(|p| p.params()));
    let q = |c: &Cgps| serde_json::to_string(c.trajectories()).expect("serialize");
    assert_eq!(q(&direct), q(&stepwise));
    let (a, b) = (&direct.history()[0], &stepwise.history()[0]);
    assert_eq!((&a.cost_q, &a.cost_policy, &a.kl), (&b.cost_q, &b.cost_policy, &b.kl));

    // Bad data leaves nothing half-built: an error, not a run.
    let (xs, ys) = (DMatrix::zeros(3, 5), DMatrix::zeros(3, 2));
    let groups = vec![FitGroup { lambda: 1.0, a_inv: DMatrix::identity(2, 2) }];
    let bad = FitData::new(xs, ys, vec![0; 3], groups).expect("fit data");
    let config = stepwise.config().clone();
    assert!(Cgps::from_fitted_policy(config, &task, vec![0, 1, 2, 3], &bad, &params()).is_err());
}
