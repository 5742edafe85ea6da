//! Regressions from the walker, where q's own cost blew up once the policy constraint bound:
//!
//! - the line search accepted a step into a fall because the policy's Jacobian at the fallen
//!   states lowered the KL's feedback term, although the cost and the mean mismatch rose;
//! - the covariance pass propagated S_t with gains chosen for the previous linearization,
//!   unstable in the new one, and two passes did not recover from the exploded S_t.

use cgps_core::linearize::{FdParams, expand_cost, linearize};
use cgps_core::trajopt::TrajOptParams;
use cgps_core::trajopt::backward::MeanPass;
use cgps_core::trajopt::covariance::{CovarianceInput, covariance_pass};
use cgps_core::trajopt::lagrangian::CovarianceFactors;
use cgps_core::trajopt::line_search::{Merit, line_search};
use cgps_core::trajopt::policy_terms::{PolicySource, PolicyTerms};
use cgps_core::{LinearGaussianPolicy, PolicyLinearization};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::systems::LinearSystem;
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

/// μπ(x) = a tanh(b x₀) in every action entry, Σπ = I: a steep gain a·b at x = 0 that
/// vanishes a few 1/b away, like a saturating network.
struct Saturating {
    a: f64,
    b: f64,
}

impl PolicyLinearization for Saturating {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn mean(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_element(1, self.a * (self.b * x[0]).tanh())
    }
    fn mean_jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let c = (self.b * x[0]).cosh();
        DMatrix::from_element(1, 1, self.a * self.b / (c * c))
    }
    fn covariance(&self) -> DMatrix<f64> {
        DMatrix::identity(1, 1)
    }
}

fn integrator() -> LinearSystem {
    LinearSystem::new(DMatrix::identity(1, 1), DMatrix::identity(1, 1))
}

fn unit_cost(horizon: usize) -> QuadCost {
    let one = DMatrix::identity(1, 1);
    QuadCost::new(one.clone(), one.clone(), one, horizon)
}

/// The line-search outcome for the hand-made step δu_0 = `k0` from a q at rest at `x0`.
fn search_from(x0: f64, k0: f64) -> f64 {
    let horizon = 3;
    let sys = integrator();
    let cost = unit_cost(horizon);
    let u = vec![DVector::zeros(1); horizon];
    let q = open_loop_q(&sys, &DVector::from_element(1, x0), &u, &DMatrix::identity(1, 1), 1.0);
    let policy = Saturating { a: 0.1, b: 100.0 };
    let source = PolicySource { policy: &policy, draws: None, sigma_floor: 1e-6 };
    let terms = source.evaluate(q.x_hat(), q.s_cov()).expect("terms");
    let factors = CovarianceFactors::new(q.a_cov()).expect("factors");
    let lambda = vec![1.0; horizon];
    let merit = Merit { cost: &cost, q: &q, factors: &factors, policy: Some((source, &lambda)) };
    let mut k = vec![DVector::zeros(1); horizon];
    k[0][0] = k0;
    let pass = MeanPass { k, big_k: vec![DMatrix::zeros(1, 1); horizon], dv: [0.0, 0.0] };
    let alphas = TrajOptParams::default().alphas;
    line_search(&sys, &merit, &pass, &alphas, Some(&terms)).expect("line search").alpha
}

#[test]
fn line_search_does_not_reward_a_step_for_the_policy_gain_at_the_new_states() {
    // From rest at the origin, a step to x = 1 raises the cost (by 1.5) and the mean mismatch
    // (the policy gives 0.1 there); only the feedback term ½ tr(A⁻¹ (K − μπ_x) S (...)ᵀ)
    // falls, from 50 per step at μπ_x = 10 to nothing where the policy has saturated. That
    // term belongs to the covariance pass, so the step must be rejected at every α.
    assert_eq!(search_from(0.0, 1.0), 0.0);
}

#[test]
fn line_search_still_takes_a_step_that_lowers_the_cost() {
    // From x = 1 (where the policy is saturated) a step back towards the origin lowers the
    // cost by more than it raises the mean mismatch.
    assert!(search_from(1.0, -0.5) > 0.0);
}

fn unstable_problem() -> (LinearSystem, QuadCost, Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let horizon = 40;
    let sys = LinearSystem::new(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.05]),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.1]),
    );
    let cost = QuadCost::new(
        DMatrix::identity(2, 2),
        DMatrix::identity(1, 1) * 0.1,
        DMatrix::identity(2, 2) * 10.0,
        horizon,
    );
    let x0 = DVector::from_vec(vec![0.5, -0.2]);
    let u: Vec<_> =
        (0..horizon).map(|t| DVector::from_element(1, 0.1 * (t as f64).sin())).collect();
    let (x, u) = cgps_core::sampling::rollout(&sys, &x0, horizon, &mut |t, _| u[t].clone())
        .expect("rollout");
    (sys, cost, x, u)
}

#[test]
fn covariance_pass_does_not_depend_on_gains_chosen_for_another_model() {
    let (sys, cost, x, u) = unstable_problem();
    let horizon = x.len();
    let lin = linearize(&sys, &x, &u, &FdParams::default(), &(DMatrix::identity(2, 2) * 1e-4))
        .expect("lin");
    let quad = expand_cost(&cost, &x, &u).expect("quad");
    let policy = LinearGaussianPolicy::new(
        DMatrix::from_row_slice(1, 2, &[-2.0, -3.0]),
        DVector::zeros(1),
        DMatrix::identity(1, 1) * 0.05,
    )
    .expect("policy");
    let terms = PolicyTerms::laplace(&policy, &x, 1e-6).expect("terms");
    let lambda = vec![5.0; horizon];
    let input = CovarianceInput {
        lin: &lin,
        quad: &quad,
        u_hat: &u,
        initial_cov: &(DMatrix::identity(2, 2) * 1e-2),
        policy: Some((&terms, &lambda)),
    };
    let params = TrajOptParams::default();
    let a0 = vec![DMatrix::identity(1, 1) * 0.2; horizon];
    let run = |k: DMatrix<f64>| {
        covariance_pass(&input, vec![k; horizon], a0.clone(), &params).expect("covariance pass")
    };
    // The policy's own gain, and a gain that drives the closed loop 1 + 0.1·40 = 5 per step
    // (the walker's stale gains made S_t grow like that in the new model).
    let stable = run(policy.gain().clone());
    let stale = run(DMatrix::from_row_slice(1, 2, &[0.0, 40.0]));
    for t in 0..horizon {
        let scale = stable.a_cov[t].amax().max(1e-12);
        let a_err = (&stable.a_cov[t] - &stale.a_cov[t]).amax() / scale;
        assert!(a_err < 1e-9, "A_{t}: relative difference {a_err:e}");
        let k_err = (&stable.big_k[t] - &stale.big_k[t]).amax() / stable.big_k[t].amax().max(1.0);
        assert!(k_err < 1e-9, "K_{t}: relative difference {k_err:e}");
        let s_err = (&stable.s_cov[t] - &stale.s_cov[t]).amax() / stable.s_cov[t].amax();
        assert!(s_err < 1e-9, "S_{t}: relative difference {s_err:e}");
    }
}
