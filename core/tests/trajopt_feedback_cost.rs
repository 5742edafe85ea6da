//! `TrajOptParams::feedback_cost`: a cost ½ρ‖u_t − û_t‖² on the action's deviation from the
//! nominal. On a linear-quadratic problem at λ = 0 the feedback and covariance must then be the
//! finite-horizon LQR answer with R + ρI: K_t the LQR gains and A_t = (Q_uu,t + ρI)⁻¹.

#[path = "common/systems.rs"]
mod systems;

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, TrajOptParams};
use nalgebra::{DMatrix, DVector};
use systems::{QuadCost, random_linear_system, random_matrix, random_spd};

/// Riccati recursion for ℓ_t = ½xᵀQx + ½uᵀRu + uᵀNx (Q_f at t = T − 1), x' = A x + B u:
/// the gains K_t and H_t⁻¹ = Q_uu,t⁻¹, with R given explicitly.
fn lqr(
    sys: &systems::LinearSystem,
    cost: &QuadCost,
    r: &DMatrix<f64>,
    horizon: usize,
) -> (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>) {
    let n_cross = &cost.n_cross;
    let r_inv = r.clone().try_inverse().expect("R invertible");
    let mut gains = vec![-&r_inv * n_cross];
    let mut h_inv_all = vec![r_inv.clone()];
    let mut p = &cost.q_final - n_cross.transpose() * &r_inv * n_cross;
    for _ in 0..horizon - 1 {
        let h = r + sys.b.transpose() * &p * &sys.b;
        let g = n_cross + sys.b.transpose() * &p * &sys.a;
        let h_inv = h.try_inverse().expect("H invertible");
        let k = -&h_inv * &g;
        p = &cost.q + sys.a.transpose() * &p * &sys.a + g.transpose() * &k;
        p = (&p + p.transpose()) * 0.5;
        gains.push(k);
        h_inv_all.push(h_inv);
    }
    gains.reverse();
    h_inv_all.reverse();
    (gains, h_inv_all)
}

fn problem() -> (systems::LinearSystem, QuadCost, usize) {
    let (n, m, horizon) = (3, 2, 20);
    let sys = random_linear_system(n, m, 3, 0.0);
    let mut cost =
        QuadCost::new(random_spd(n, 5, 0.1), random_spd(m, 6, 0.5), random_spd(n, 7, 1.0), horizon);
    cost.n_cross = random_matrix(m, n, 8) * 0.1;
    (sys, cost, horizon)
}

#[test]
fn feedback_cost_gives_the_lqr_answer_with_r_plus_rho() {
    let (sys, cost, horizon) = problem();
    let (n, m) = (3, 2);
    let rho = 2.5;
    let params =
        TrajOptParams { noise_variance: 1e-4, feedback_cost: rho, ..TrajOptParams::default() };
    let r_rho = &cost.r + DMatrix::identity(m, m) * rho;
    let (gains, h_inv) = lqr(&sys, &cost, &r_rho, horizon);
    let (plain_gains, _) = lqr(&sys, &cost, &cost.r, horizon);

    // From a given nominal: the λ = 0 distribution.
    let x0 = DVector::from_vec(vec![1.0, -0.5, 2.0]);
    let cov0 = DMatrix::identity(n, n) * 0.01;
    let u_nominal: Vec<_> =
        (0..horizon).map(|t| DVector::from_element(m, 0.3 * (t as f64).cos())).collect();
    let q = systems::open_loop_q(&sys, &x0, &u_nominal, &cov0, 1.0);
    let q_me =
        trajopt::max_entropy_distribution(&sys, &cost, q.initial(), q.x_hat(), q.u_hat(), &params)
            .expect("max-entropy distribution");
    // One iteration of Algorithm 2 without a policy: same K_t and A_t.
    let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
    let (q1, _) = trajopt::optimize_iteration(&q, &sys, &cost, None, &[], &params, &mut rng)
        .expect("iteration");
    let mut shrank = false;
    for t in 0..horizon {
        for (name, d) in [("max-entropy", &q_me), ("iteration", &q1)] {
            let k_err = (&d.big_k()[t] - &gains[t]).amax();
            assert!(k_err < 1e-9, "{name}: K_{t} differs from LQR with R + rho I by {k_err:e}");
            let a_err = (&d.a_cov()[t] - &h_inv[t]).amax();
            assert!(a_err < 1e-9, "{name}: A_{t} differs from (Q_uu + rho I)^-1 by {a_err:e}");
            // A_t ≤ ρ⁻¹ I: its largest eigenvalue is below 1/ρ.
            let top = d.a_cov()[t].clone().symmetric_eigen().eigenvalues.max();
            assert!(top < 1.0 / rho, "{name}: A_{t} has eigenvalue {top} above 1/rho");
        }
        shrank |= gains[t].norm() < plain_gains[t].norm();
    }
    assert!(shrank, "the feedback cost did not shrink any gain: the test does not test it");
}

#[test]
fn feedback_cost_must_be_finite_and_non_negative() {
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let params = TrajOptParams { feedback_cost: bad, ..TrajOptParams::default() };
        let err = params.validate().expect_err("a bad feedback_cost must be rejected");
        assert!(err.to_string().contains("traj_opt.feedback_cost"), "{err}");
    }
    assert_eq!(TrajOptParams::default().feedback_cost, 0.0);
    let parsed: TrajOptParams =
        serde_json::from_str(r#"{"feedback_cost": 3.0}"#).expect("the field parses");
    assert_eq!(parsed.feedback_cost, 3.0);
    assert!(serde_json::from_str::<TrajOptParams>(r#"{"feedback_costs": 3.0}"#).is_err());
}
