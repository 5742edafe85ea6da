//! The E-step of variational GPS on a linear-quadratic system with a linear-Gaussian policy:
//! maximum-entropy iLQG on ℓ − log π is then exactly LQR on the quadratic cost
//!
//!   ℓ + ½ (u − G x)ᵀ P (u − G x) = ½ xᵀ (Q + GᵀPG) x + ½ uᵀ (R + P) u + uᵀ (N − PG) x,
//!
//! with P = Σπ⁻¹, so q's gains are the Riccati gains of that cost and A_t its Q_uu,t⁻¹.

use cgps_core::likelihood_cost::LikelihoodCost;
use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, TrajOptParams};
use cgps_core::{Cost, LinearGaussianPolicy};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
use cgps_testkit::reference::lqr;
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

#[test]
fn the_e_step_is_lqr_on_the_cost_minus_the_policy_log_likelihood() {
    let (n, m, horizon) = (3, 2, 20);
    let sys = random_linear_system(n, m, 21, 0.0);
    let mut cost = QuadCost::new(
        random_spd(n, 22, 0.1),
        random_spd(m, 23, 0.5),
        random_spd(n, 24, 1.0),
        horizon,
    );
    cost.n_cross = random_matrix(m, n, 25) * 0.1;
    let gain = random_matrix(m, n, 26) * 0.5;
    let sigma = random_spd(m, 27, 0.3);
    let policy = LinearGaussianPolicy::new(gain.clone(), DVector::zeros(m), sigma.clone())
        .expect("a valid policy");

    let precision = sigma.clone().try_inverse().expect("Σπ invertible");
    let mut closed_form = cost.clone();
    closed_form.q = &cost.q + gain.transpose() * &precision * &gain;
    closed_form.q_final = &cost.q_final + gain.transpose() * &precision * &gain;
    closed_form.r = &cost.r + &precision;
    closed_form.n_cross = &cost.n_cross - &precision * &gain;
    let reference = lqr(&sys, &closed_form, horizon);

    let x0 = DVector::from_vec(vec![0.8, -0.4, 1.5]);
    let cov0 = DMatrix::identity(n, n) * 0.01;
    let u_nominal: Vec<_> =
        (0..horizon).map(|t| DVector::from_element(m, 0.2 * (t as f64).sin())).collect();
    let q = open_loop_q(&sys, &x0, &u_nominal, &cov0, 1.0);
    let e_step_cost = LikelihoodCost::new(&cost, &policy).expect("likelihood cost");
    let params = TrajOptParams { noise_variance: 1e-4, ..TrajOptParams::default() };
    let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
    let (q1, report) =
        trajopt::optimize_iteration(&q, &sys, &e_step_cost, None, &[], &params, &mut rng)
            .expect("E-step");
    assert_eq!(report.alpha, 1.0, "one Newton step solves the linear-quadratic E-step");
    for t in 0..horizon {
        let k_err = (&q1.big_k()[t] - &reference.gains[t]).amax();
        assert!(k_err < 1e-9, "K_{t} differs from the closed form by {k_err:e}");
        let a_err = (&q1.a_cov()[t] - &reference.q_uu_inv[t]).amax();
        assert!(a_err < 1e-9, "A_{t} differs from Q_uu^-1 by {a_err:e}");
        let u_err = (&q1.u_hat()[t] - &reference.gains[t] * &q1.x_hat()[t]).amax();
        assert!(u_err < 1e-9, "the mean action at t = {t} is off by {u_err:e}");
    }
    // The policy pulls q toward itself: q's feedback is closer to G than the cost alone makes it.
    let alone = lqr(&sys, &cost, horizon);
    let pull = |gains: &[DMatrix<f64>]| gains.iter().map(|k| (k - &gain).norm()).sum::<f64>();
    assert!(pull(q1.big_k()) < pull(&alone.gains));
    assert_eq!(e_step_cost.state_dim(), n);
}
