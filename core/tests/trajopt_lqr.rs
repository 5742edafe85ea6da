//! λ = 0 on a linear-quadratic problem: the optimized q has the finite-horizon LQR gains of an
//! independent Riccati recursion, A_t = Q_uu,t⁻¹, the optimal mean, and S_t propagated by the
//! closed-loop model.

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, TrajOptParams};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
use cgps_testkit::reference::{closed_loop_covariances, lqr};
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

#[test]
fn lambda_zero_gives_lqr_gains_and_a_equal_q_uu_inverse() {
    let (n, m, horizon) = (3, 2, 20);
    let sys = random_linear_system(n, m, 3, 0.0);
    let mut cost =
        QuadCost::new(random_spd(n, 5, 0.1), random_spd(m, 6, 0.5), random_spd(n, 7, 1.0), horizon);
    cost.n_cross = random_matrix(m, n, 8) * 0.1;
    let x0 = DVector::from_vec(vec![1.0, -0.5, 2.0]);
    let cov0 = DMatrix::identity(n, n) * 0.01;
    let u_nominal: Vec<_> =
        (0..horizon).map(|t| DVector::from_element(m, 0.3 * (t as f64).cos())).collect();
    let q = open_loop_q(&sys, &x0, &u_nominal, &cov0, 1.0);
    let params = TrajOptParams { noise_variance: 1e-4, ..TrajOptParams::default() };
    let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
    let (q1, report) = trajopt::optimize_iteration(&q, &sys, &cost, None, &[], &params, &mut rng)
        .expect("iteration");
    let reference = lqr(&sys, &cost, horizon);
    for t in 0..horizon {
        let k_err = (&q1.big_k()[t] - &reference.gains[t]).amax();
        assert!(k_err < 1e-9, "K_{t} differs from LQR by {k_err:e}");
        let a_err = (&q1.a_cov()[t] - &reference.q_uu_inv[t]).amax();
        assert!(a_err < 1e-9, "A_{t} differs from Q_uu^-1 by {a_err:e}");
    }
    // One Newton step solves a linear-quadratic problem: α = 1 and û_t = K_t x̂_t.
    assert_eq!(report.alpha, 1.0);
    for t in 0..horizon {
        let expected = &reference.gains[t] * &q1.x_hat()[t];
        assert!((&q1.u_hat()[t] - expected).amax() < 1e-9, "mean action at t = {t}");
    }
    assert!(report.lagrangian_after.total < report.lagrangian_before.total);
    assert!(report.lagrangian_after.kl.iter().all(|kl| *kl == 0.0));
    // S_t is the closed-loop propagation S' = (A + BK) S (A + BK)ᵀ + B A_t Bᵀ + F.
    let noise = DMatrix::identity(n, n) * 1e-4;
    let s_cov = closed_loop_covariances(&sys, q1.big_k(), q1.a_cov(), &cov0, &noise);
    for (t, s) in s_cov.iter().enumerate() {
        assert!((&q1.s_cov()[t] - s).amax() < 1e-12, "S_{t}");
    }
    // The λ = 0 distribution around the optimum is the same q.
    let q2 = trajopt::max_entropy_distribution(
        &sys,
        &cost,
        q.initial(),
        q1.x_hat(),
        q1.u_hat(),
        &params,
    )
    .expect("max-entropy distribution");
    for t in 0..horizon {
        assert!((&q2.big_k()[t] - &q1.big_k()[t]).amax() < 1e-12);
        assert!((&q2.a_cov()[t] - &q1.a_cov()[t]).amax() < 1e-12);
        assert!((&q2.s_cov()[t] - &q1.s_cov()[t]).amax() < 1e-12);
    }
}

#[test]
fn affine_dynamics_and_targets_are_handled_in_perturbation_coordinates() {
    // An offset c and nonzero targets: the optimum of the shifted problem is found in one step,
    // and a second iteration does not move it.
    let (n, m, horizon) = (3, 2, 15);
    let sys = random_linear_system(n, m, 11, 0.7);
    let mut cost = QuadCost::new(
        random_spd(n, 12, 0.2),
        random_spd(m, 13, 0.5),
        random_spd(n, 14, 1.0),
        horizon,
    );
    cost.x_target = DVector::from_vec(vec![2.0, -1.0, 0.5]);
    cost.u_target = DVector::from_vec(vec![0.3, -0.2]);
    let x0 = DVector::from_vec(vec![-1.0, 0.5, 1.0]);
    let q = open_loop_q(
        &sys,
        &x0,
        &vec![DVector::from_element(m, 1.0); horizon],
        &DMatrix::zeros(n, n),
        1.0,
    );
    let params = TrajOptParams::default();
    let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
    let (q1, r1) = trajopt::optimize_iteration(&q, &sys, &cost, None, &[], &params, &mut rng)
        .expect("iteration");
    let (q2, r2) = trajopt::optimize_iteration(&q1, &sys, &cost, None, &[], &params, &mut rng)
        .expect("iteration");
    assert_eq!(r1.alpha, 1.0);
    assert!(r2.merit_before - r2.merit_after <= 1e-9 * r2.merit_before.abs().max(1.0));
    for t in 0..horizon {
        assert!((&q2.u_hat()[t] - &q1.u_hat()[t]).amax() < 1e-7, "the optimum moved at t = {t}");
    }
}
