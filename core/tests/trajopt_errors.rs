//! Bad inputs to the trajectory optimizer are typed errors, never panics: wrong shapes, NaN
//! and infinity, a non-SPD A_t, Q_uu indefinite after the maximum regularization (naming the
//! time step), failing dynamics, and invalid parameters.

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, PolicyTermsMode, TrajOptParams, lagrangian::CovarianceFactors};
use cgps_core::{
    CoreError, LinearGaussianPolicy, PolicyLinearization, TrajectoryDistribution, TrajectoryParts,
};
use cgps_testkit::assert_err;
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_linear_system, random_spd};
use cgps_testkit::systems::{Exploding, LinearSystem};
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

const T: usize = 8;

fn problem() -> (LinearSystem, QuadCost, TrajectoryDistribution, LinearGaussianPolicy) {
    let sys = random_linear_system(3, 2, 5, 0.0);
    let cost =
        QuadCost::new(random_spd(3, 6, 0.2), random_spd(2, 7, 0.5), random_spd(3, 8, 1.0), T);
    let x0 = DVector::from_vec(vec![1.0, 0.0, -1.0]);
    let q = open_loop_q(&sys, &x0, &vec![DVector::zeros(2); T], &DMatrix::zeros(3, 3), 1.0);
    let pi =
        LinearGaussianPolicy::new(DMatrix::zeros(2, 3), DVector::zeros(2), DMatrix::identity(2, 2))
            .expect("policy");
    (sys, cost, q, pi)
}

fn rng() -> cgps_core::rng::Rng {
    rng::stream(9, 0, 0, StreamPurpose::TrajectorySamples)
}

#[test]
fn wrong_shapes_and_bad_lambda_are_typed_errors() {
    let (sys, cost, q, pi) = problem();
    let p = TrajOptParams::default();
    let lambda = vec![1.0; T];
    let run = |sys: &dyn cgps_core::Dynamics,
               cost: &dyn cgps_core::Cost,
               pi: Option<&dyn PolicyLinearization>,
               lambda: &[f64]| {
        trajopt::optimize_iteration(&q, sys, cost, pi, lambda, &p, &mut rng())
    };
    let wrong_sys = random_linear_system(4, 2, 5, 0.0);
    assert_err!(run(&wrong_sys, &cost, Some(&pi), &lambda), CoreError::DimensionMismatch { .. });
    let wrong_cost =
        QuadCost::new(random_spd(3, 6, 0.2), random_spd(1, 7, 0.5), random_spd(3, 8, 1.0), T);
    assert_err!(run(&sys, &wrong_cost, Some(&pi), &lambda), CoreError::DimensionMismatch { .. });
    let wrong_pi =
        LinearGaussianPolicy::new(DMatrix::zeros(2, 4), DVector::zeros(2), DMatrix::identity(2, 2))
            .expect("policy");
    assert_err!(run(&sys, &cost, Some(&wrong_pi), &lambda), CoreError::DimensionMismatch { .. });
    assert_err!(run(&sys, &cost, Some(&pi), &lambda[..T - 1]), CoreError::DimensionMismatch { .. });
    for bad in [f64::NAN, -1.0, f64::INFINITY] {
        let mut l = lambda.clone();
        l[3] = bad;
        assert_err!(run(&sys, &cost, Some(&pi), &l), CoreError::InvalidParameter { .. });
    }
    // Without a policy λ is ignored.
    assert!(run(&sys, &cost, None, &[]).is_ok());
    // max_entropy_distribution checks its nominal.
    let mut x = q.x_hat().to_vec();
    x[2] = DVector::zeros(5);
    assert_err!(
        trajopt::max_entropy_distribution(&sys, &cost, q.initial(), &x, q.u_hat(), &p),
        CoreError::DimensionMismatch { .. }
    );
    x[2] = DVector::from_element(3, f64::NAN);
    assert_err!(
        trajopt::max_entropy_distribution(&sys, &cost, q.initial(), &x, q.u_hat(), &p),
        CoreError::NonFinite { .. }
    );
}

/// A policy whose mean turns NaN at some states.
struct NanPolicy;

impl PolicyLinearization for NanPolicy {
    fn state_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn mean(&self, _x: &DVector<f64>) -> DVector<f64> {
        DVector::from_element(2, f64::NAN)
    }
    fn mean_jacobian(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        DMatrix::zeros(2, 3)
    }
    fn covariance(&self) -> DMatrix<f64> {
        DMatrix::identity(2, 2)
    }
}

#[test]
fn non_finite_values_are_typed_errors() {
    let (sys, cost, q, _) = problem();
    let lambda = vec![1.0; T];
    for mode in [PolicyTermsMode::Laplace, PolicyTermsMode::MonteCarlo { samples: 3 }] {
        let p = TrajOptParams { policy_terms: mode, ..TrajOptParams::default() };
        assert_err!(
            trajopt::optimize_iteration(&q, &sys, &cost, Some(&NanPolicy), &lambda, &p, &mut rng()),
            CoreError::NonFinite { .. }
        );
    }
    // A NaN in q itself cannot even be constructed.
    let mut parts = q.clone().into_parts();
    parts.u_hat[4][1] = f64::NAN;
    assert_err!(TrajectoryDistribution::new(parts), CoreError::NonFinite { .. });
    // Dynamics that blow up during linearization name the time step.
    let exploding = Exploding { bad_t: 3 };
    let cost2 =
        QuadCost::new(DMatrix::identity(2, 2), DMatrix::identity(1, 1), DMatrix::identity(2, 2), T);
    let q2 = TrajectoryDistribution::new(TrajectoryParts {
        x_hat: vec![DVector::zeros(2); T],
        u_hat: vec![DVector::zeros(1); T],
        big_k: vec![DMatrix::zeros(1, 2); T],
        a_cov: vec![DMatrix::identity(1, 1); T],
        s_cov: vec![DMatrix::zeros(2, 2); T],
        initial: cgps_core::InitialState::deterministic(DVector::zeros(2)).expect("initial"),
    })
    .expect("valid q");
    assert_err!(
        trajopt::optimize_iteration(
            &q2,
            &exploding,
            &cost2,
            None,
            &[],
            &TrajOptParams::default(),
            &mut rng()
        ),
        CoreError::Dynamics { t: 3, .. }
    );
}

#[test]
fn non_spd_a_cov_is_a_typed_error_with_the_time_step() {
    let (_, _, q, _) = problem();
    let mut parts = q.into_parts();
    parts.a_cov[5] = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -0.1]);
    assert_err!(CovarianceFactors::new(&parts.a_cov), CoreError::NotPositiveDefinite { t: 5, .. });
    assert_err!(TrajectoryDistribution::new(parts), CoreError::NotPositiveDefinite { t: 5, .. });
}

#[test]
fn indefinite_quu_after_max_regularization_names_the_time_step() {
    let (sys, mut cost, q, pi) = problem();
    cost.r_override = Some((3, DMatrix::identity(2, 2) * -1e8));
    let p = TrajOptParams { damping_max: 1e4, ..TrajOptParams::default() };
    let lambda = vec![1.0; T];
    assert_err!(
        trajopt::optimize_iteration(&q, &sys, &cost, Some(&pi), &lambda, &p, &mut rng()),
        CoreError::IndefiniteQuu { t: 3, .. }
    );
    assert_err!(
        trajopt::optimize_iteration(&q, &sys, &cost, None, &[], &p, &mut rng()),
        CoreError::IndefiniteQuu { t: 3, .. }
    );
    assert_err!(
        trajopt::max_entropy_distribution(&sys, &cost, q.initial(), q.x_hat(), q.u_hat(), &p),
        CoreError::IndefiniteQuu { t: 3, .. }
    );
    // A mildly indefinite Q_uu is repaired by regularization instead.
    cost.r_override = Some((3, DMatrix::identity(2, 2) * -0.5));
    let lqr_like = trajopt::optimize_iteration(&q, &sys, &cost, None, &[], &p, &mut rng());
    assert!(lqr_like.is_ok(), "{lqr_like:?}");
}

#[test]
fn invalid_parameters_are_rejected() {
    let d = TrajOptParams::default();
    for bad in [
        TrajOptParams { policy_terms: PolicyTermsMode::MonteCarlo { samples: 0 }, ..d.clone() },
        TrajOptParams { noise_variance: -1.0, ..d.clone() },
        TrajOptParams { damping_factor: 0.5, ..d.clone() },
        TrajOptParams { damping_init: 0.0, ..d.clone() },
        TrajOptParams { damping_max: 1e-9, ..d.clone() },
        TrajOptParams { alphas: vec![], ..d.clone() },
        TrajOptParams { alphas: vec![0.0], ..d.clone() },
        TrajOptParams { k_a_iterations: 0, ..d.clone() },
        TrajOptParams { outer_iterations: 0, ..d.clone() },
        TrajOptParams { k_a_tolerance: f64::NAN, ..d.clone() },
        TrajOptParams { sigma_floor: 0.0, ..d.clone() },
        TrajOptParams { fd: cgps_core::linearize::FdParams { epsilon: 0.0, ..d.fd }, ..d.clone() },
    ] {
        assert_err!(bad.validate(), CoreError::InvalidParameter { .. });
    }
    assert!(d.validate().is_ok());
}

#[test]
fn params_serde_defaults_round_trip_and_reject_unknown_fields() {
    let d = TrajOptParams::default();
    let back: TrajOptParams =
        serde_json::from_str(&serde_json::to_string(&d).expect("json")).expect("parses");
    assert_eq!(back, d);
    let partial: TrajOptParams = serde_json::from_str(
        r#"{"policy_terms":{"monte_carlo":{"samples":12}},"outer_iterations":3}"#,
    )
    .expect("parses");
    assert_eq!(partial.policy_terms, PolicyTermsMode::MonteCarlo { samples: 12 });
    assert_eq!(partial.outer_iterations, 3);
    assert_eq!(partial.k_a_iterations, d.k_a_iterations);
    assert!(serde_json::from_str::<TrajOptParams>(r#"{"inner_iteration":3}"#).is_err());
    assert!(serde_json::from_str::<TrajOptParams>(r#"{"policy_terms":"laplace"}"#).is_ok());
}
