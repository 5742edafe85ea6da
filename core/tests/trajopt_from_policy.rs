//! `policy_distribution`: the q(τ) of a policy's own linearization along its rollout. On a
//! linear system with a linear-Gaussian policy it is exact, so it is checked against the
//! closed form (the rollout, K_t = G, A_t = Σπ, S_{t+1} = (A + BG) S_t (A + BG)ᵀ + B Σπ Bᵀ + N)
//! and its KL from the policy is zero; on a nonlinear policy K_t is the policy's Jacobian at
//! x̂_t, checked by finite differences.

use cgps_core::kl::policy_kl;
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::trajopt::{TrajOptParams, policy_distribution};
use cgps_core::{InitialState, LinearGaussianPolicy, PolicyLinearization};
use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
use cgps_testkit::reference::closed_loop_covariances;
use nalgebra::{DMatrix, DVector};

const HORIZON: usize = 12;

#[test]
fn a_linear_policy_on_a_linear_system_matches_the_closed_form() {
    let (n, m) = (4, 2);
    let sys = random_linear_system(n, m, 11, 0.05);
    let gain = random_matrix(m, n, 5) * 0.3;
    let offset = DVector::from_vec(vec![0.2, -0.1]);
    let sigma = random_spd(m, 6, 0.5);
    let policy =
        LinearGaussianPolicy::new(gain.clone(), offset.clone(), sigma.clone()).expect("new");
    let initial = InitialState::new(
        DVector::from_vec(vec![0.5, -0.3, 0.1, 0.0]),
        random_spd(n, 7, 0.1) * 0.01,
    )
    .expect("new");
    let params = TrajOptParams { noise_variance: 1e-4, ..TrajOptParams::default() };
    let q = policy_distribution(&sys, &policy, &initial, HORIZON, &params)
        .expect("policy distribution");

    let noise = DMatrix::identity(n, n) * 1e-4;
    let (gains, sigmas) = (vec![gain.clone(); HORIZON], vec![sigma.clone(); HORIZON]);
    let s_cov = closed_loop_covariances(&sys, &gains, &sigmas, initial.cov(), &noise);
    let mut x = initial.mean().clone();
    for (t, s) in s_cov.iter().enumerate() {
        let u = &gain * &x + &offset;
        assert!((&q.x_hat()[t] - &x).norm() < 1e-12, "x̂ at t = {t}");
        assert!((&q.u_hat()[t] - &u).norm() < 1e-12, "û at t = {t}");
        assert!((&q.big_k()[t] - &gain).norm() < 1e-12, "K at t = {t}");
        assert_eq!(q.a_cov()[t], sigma, "A at t = {t}");
        assert!((&q.s_cov()[t] - s).norm() < 1e-9 * (1.0 + s.norm()), "S at t = {t}");
        // The policy and q agree at every state: the KL is zero at any samples.
        let samples =
            DMatrix::from_fn(n, 3, |r, c| x[r] + 0.1 * (c as f64 - 1.0) * (r as f64 + 1.0));
        let kl = policy_kl(&policy, &q, t, &samples).expect("policy kl");
        assert!(kl.abs() < 1e-10, "KL at t = {t}: {kl}");
        x = &sys.a * &x + &sys.b * &u + &sys.c;
    }
}

#[test]
fn a_network_policy_gives_its_jacobian_as_the_gains() {
    let (n, m) = (4, 2);
    let sys = random_linear_system(n, m, 21, 0.0);
    let config = PolicyConfig { hidden: vec![6], init_std: 0.3, ..PolicyConfig::default() };
    let mut rng = stream(2, 0, 0, StreamPurpose::PolicyInit);
    let policy = GaussianMlpPolicy::new(&config, n, m, (0..n).collect(), &mut rng).expect("new");
    let initial =
        InitialState::new(DVector::from_element(n, 0.2), DMatrix::zeros(n, n)).expect("new");
    let q = policy_distribution(&sys, &policy, &initial, HORIZON, &TrajOptParams::default())
        .expect("policy distribution");
    for t in [0, 5, HORIZON - 1] {
        let x = &q.x_hat()[t];
        assert_eq!(q.u_hat()[t], policy.mean(x));
        let h = 1e-6;
        let fd = DMatrix::from_fn(m, n, |r, c| {
            let mut e = DVector::zeros(n);
            e[c] = h;
            (policy.mean(&(x + &e))[r] - policy.mean(&(x - &e))[r]) / (2.0 * h)
        });
        assert!((&q.big_k()[t] - &fd).norm() < 1e-6, "K at t = {t}");
        assert_eq!(q.a_cov()[t], policy.covariance());
    }
    // A policy of the wrong width is refused.
    let narrow = GaussianMlpPolicy::new(&config, n, 1, (0..n).collect(), &mut rng).expect("new");
    assert!(
        policy_distribution(&sys, &narrow, &initial, HORIZON, &TrajOptParams::default()).is_err()
    );
}
