//! The baselines' sample weights on hand-computed cases.

use cgps_core::cgps::Rollout;
use cgps_core::cgps::methods::cost_weighted_regression::{cwr_training_set, cwr_weights};
use cgps_core::cgps::methods::dagger::{dagger_label, dagger_weight};
use cgps_core::{InitialState, TrajectoryDistribution, TrajectoryParts};
use nalgebra::{DMatrix, DVector, dmatrix, dvector};

#[test]
fn cwr_weights_match_hand_computation() {
    // min = 1, mean = 7/3, τ = 0.5 · (7/3 − 1) = 2/3.
    let w = cwr_weights(&[1.0, 2.0, 4.0], 0.5);
    let expected = [1.0, (-1.5f64).exp(), (-4.5f64).exp()];
    for (a, b) in w.iter().zip(expected) {
        assert!((a - b).abs() < 1e-14, "{a} vs {b}");
    }
    // No spread: every rollout counts the same.
    assert_eq!(cwr_weights(&[3.0, 3.0], 0.1), vec![1.0, 1.0]);
}

#[test]
fn cwr_weights_are_per_condition() {
    let rollout = |cost: f64| Rollout {
        states: vec![dvector![cost]],
        actions: vec![dvector![1.0]],
        costs: vec![cost],
        cost,
    };
    // Condition 0's costs are far above condition 1's, yet each condition's best rollout
    // gets weight 1.
    let data = cwr_training_set(
        &[vec![rollout(100.0), rollout(101.0)], vec![rollout(1.0), rollout(2.0)]],
        0.5,
    )
    .expect("training set");
    let lambdas: Vec<f64> = data.groups().iter().map(|g| g.lambda).collect();
    let tau: f64 = 0.5 * 0.5;
    let expected = [1.0, (-1.0 / tau).exp(), 1.0, (-1.0 / tau).exp()];
    for (a, b) in lambdas.iter().zip(expected) {
        assert!((a - b).abs() < 1e-14, "{a} vs {b}");
    }
}

fn one_step_q() -> TrajectoryDistribution {
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat: vec![dvector![1.0, 0.0]],
        u_hat: vec![dvector![0.5]],
        big_k: vec![dmatrix![2.0, -1.0]],
        a_cov: vec![dmatrix![0.25]],
        s_cov: vec![dmatrix![4.0, 0.0; 0.0, 1.0]],
        initial: InitialState::new(dvector![1.0, 0.0], DMatrix::identity(2, 2)).expect("initial"),
    })
    .expect("q")
}

#[test]
fn dagger_weight_is_the_relative_density_under_q() {
    let q = one_step_q();
    // d = (2, 1), dᵀ S⁻¹ d = 4/4 + 1 = 2, so the weight is e^−1.
    let w = dagger_weight(&q, 0, &dvector![3.0, 1.0], 1e-12).expect("weight");
    assert!((w - (-1.0f64).exp()).abs() < 1e-9, "{w}");
    assert!(
        (dagger_weight(&q, 0, &dvector![1.0, 0.0], 1e-12).expect("weight") - 1.0).abs() < 1e-15
    );
    assert!(dagger_weight(&q, 0, &dvector![1.0], 1e-12).is_err(), "wrong state length");
}

/// A state covariance so large that the ridge is lost to round-off (Cholesky of S + εI fails)
/// still gives the relative density, through S's eigenvalues floored at the ridge.
#[test]
fn dagger_weight_survives_a_covariance_too_large_for_its_ridge() {
    let big = 1e14;
    let parts = one_step_q().into_parts();
    let q = TrajectoryDistribution::new(TrajectoryParts {
        s_cov: vec![dmatrix![big, big; big, big]],
        ..parts
    })
    .expect("q");
    let ridge = 1e-12;
    let s = &q.s_cov()[0] + DMatrix::identity(2, 2) * ridge;
    assert!(s.cholesky().is_none(), "the ridge is lost to round-off here");
    // Along S's large direction (1, 1)/√2 (eigenvalue 2e14) the weight is 1 to round-off;
    // across it the eigenvalue is 0, floored at the ridge: dᵀ d / ε = 2 for d = (1e-6, −1e-6).
    let along = dagger_weight(&q, 0, &dvector![2.0, 1.0], ridge).expect("weight");
    assert!((along - 1.0).abs() < 1e-12, "{along}");
    let across = dagger_weight(&q, 0, &dvector![1.0 + 1e-6, -1e-6], ridge).expect("weight");
    assert!((across - (-1.0f64).exp()).abs() < 1e-6, "{across}");
}

#[test]
fn dagger_labels_are_the_oracle_mean_action() {
    let q = one_step_q();
    let rollout = Rollout {
        states: vec![dvector![3.0, 1.0]],
        actions: vec![DVector::zeros(1)],
        costs: vec![0.0],
        cost: 0.0,
    };
    let labelled = dagger_label(&q, 0, &[rollout], 1e-12).expect("labels");
    // û + K (x − x̂) = 0.5 + 2·2 − 1·1 = 3.5.
    assert_eq!(labelled.len(), 1);
    assert!((labelled[0].target[0] - 3.5).abs() < 1e-15);
    assert!((labelled[0].weight - (-1.0f64).exp()).abs() < 1e-9);
}
