//! The line search's Levenberg–Marquardt retries: on dynamics whose local model is valid only
//! very close to the nominal, the plain Newton step is rejected at every α, and a retry with a
//! larger μ finds a shorter step that lowers the cost on the real dynamics.

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajectory_cost;
use cgps_core::trajopt::{self, TrajOptParams};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::systems::Stiff;
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

#[test]
fn a_rejected_newton_step_is_retried_with_a_larger_mu_and_then_improves_the_cost() {
    let dynamics = Stiff { c: 1e8 };
    // ℓ_0 = ½u², ℓ_1 = ½x² + ½u²: the Newton step from u_0 = 0, x_1 = 1 is δu_0 = −½, and even
    // α = 1/1024 of it (|δu| ≈ 5e-4 > 1e-4) moves x_1 up through the cubic term.
    let cost =
        QuadCost::new(DMatrix::zeros(1, 1), DMatrix::identity(1, 1), DMatrix::identity(1, 1), 2);
    let x0 = DVector::from_element(1, 1.0);
    let cov0 = DMatrix::identity(1, 1) * 1e-6;
    let u = vec![DVector::zeros(1); 2];
    let q = open_loop_q(&dynamics, &x0, &u, &cov0, 1.0);
    let before = trajectory_cost(&cost, q.x_hat(), q.u_hat());

    let run = |retries: usize| {
        let params = TrajOptParams { line_search_retries: retries, ..TrajOptParams::default() };
        let mut rng = rng::stream(1, 0, 0, StreamPurpose::TrajectorySamples);
        trajopt::optimize_iteration(&q, &dynamics, &cost, None, &[], &params, &mut rng)
            .expect("iteration")
    };

    let (plain, report) = run(0);
    assert_eq!(report.alpha, 0.0, "every α of the plain step must be rejected");
    assert_eq!(report.line_search_trials, TrajOptParams::default().alphas.len());
    assert_eq!(plain.u_hat(), q.u_hat(), "a rejected step keeps the nominal");

    let (retried, report) = run(TrajOptParams::default().line_search_retries);
    assert!(report.alpha > 0.0, "a regularized step must be accepted");
    assert!(report.mean_pass_damping > 0.0, "the accepted step comes from a retry (μ > 0)");
    assert!(report.line_search_trials > TrajOptParams::default().alphas.len());
    assert!(report.merit_after < report.merit_before);
    let after = trajectory_cost(&cost, retried.x_hat(), retried.u_hat());
    assert!(after < before, "real cost {after} not below {before}");
    // The accepted control stays where the local model holds.
    assert!(retried.u_hat()[0][0].abs() < 1e-4, "u_0 = {}", retried.u_hat()[0][0]);
}
