//! The policy terms of Algorithm 2: a large λ pulls q's action conditional onto a given
//! linear-Gaussian policy; the pull is relative to the nominal (perturbation coordinates); and
//! Monte-Carlo terms agree with Laplace for a linear policy and differ for a nonlinear one.

use cgps_core::rng::{self, StreamPurpose};
use cgps_core::trajopt::{self, MonteCarloDraws, PolicyTerms, PolicyTermsMode, TrajOptParams};
use cgps_core::{LinearGaussianPolicy, PolicyLinearization, TrajectoryDistribution};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
use cgps_testkit::systems::LinearSystem;
use cgps_testkit::trajectories::open_loop_q;
use nalgebra::{DMatrix, DVector};

fn policy(n: usize, m: usize) -> LinearGaussianPolicy {
    let sigma = DMatrix::from_row_slice(m, m, &[0.05, 0.01, 0.01, 0.1]);
    LinearGaussianPolicy::new(
        random_matrix(m, n, 21) * 0.4,
        DVector::from_vec(vec![0.8, -1.2]),
        sigma,
    )
    .expect("valid policy")
}

fn problem() -> (LinearSystem, QuadCost, TrajectoryDistribution) {
    let (n, m, horizon) = (3, 2, 15);
    let sys = random_linear_system(n, m, 31, 0.1);
    let cost = QuadCost::new(
        random_spd(n, 32, 0.2),
        random_spd(m, 33, 0.5),
        random_spd(n, 34, 1.0),
        horizon,
    );
    let x0 = DVector::from_vec(vec![1.0, -2.0, 0.5]);
    let u: Vec<_> =
        (0..horizon).map(|t| DVector::from_vec(vec![3.0, -2.0 + 0.1 * t as f64])).collect();
    let q = open_loop_q(&sys, &x0, &u, &(DMatrix::identity(n, n) * 0.01), 1.0);
    (sys, cost, q)
}

#[test]
fn large_lambda_makes_q_match_the_policy() {
    let (sys, cost, mut q) = problem();
    let pi = policy(3, 2);
    let lambda = vec![1e4; q.horizon()];
    let params = TrajOptParams::default();
    let mut rng = rng::stream(2, 0, 0, StreamPurpose::TrajectorySamples);
    for _ in 0..6 {
        let (next, report) =
            trajopt::optimize_iteration(&q, &sys, &cost, Some(&pi), &lambda, &params, &mut rng)
                .expect("iteration");
        assert!(report.lagrangian_after.total.is_finite());
        q = next;
    }
    let sigma = pi.covariance();
    for t in 0..q.horizon() {
        let k_err = (&q.big_k()[t] - pi.gain()).amax() / pi.gain().amax();
        assert!(k_err < 1e-3, "K_{t}: relative error {k_err:e}");
        let mean_err = (&q.u_hat()[t] - pi.mean(&q.x_hat()[t])).amax();
        assert!(mean_err < 1e-3, "mean action at t = {t}: {mean_err:e}");
        let a_err = (&q.a_cov()[t] - &sigma).amax() / sigma.amax();
        assert!(a_err < 1e-3, "A_{t}: relative error {a_err:e}");
    }
}

#[test]
fn policy_pull_is_relative_to_the_nominal_action() {
    // With a nonzero nominal (û = 3, x̂ ≠ 0) and a huge λ, one mean step must land on
    // μπ(x̂'), not on û + μπ(x̂) (what forgetting the nominal in δμ = μπ(x̂) − û would give).
    let (sys, cost, q) = problem();
    let pi = policy(3, 2);
    let lambda = vec![1e6; q.horizon()];
    let mut rng = rng::stream(3, 0, 0, StreamPurpose::TrajectorySamples);
    let (q1, report) = trajopt::optimize_iteration(
        &q,
        &sys,
        &cost,
        Some(&pi),
        &lambda,
        &TrajOptParams::default(),
        &mut rng,
    )
    .expect("iteration");
    assert_eq!(report.alpha, 1.0);
    for t in 0..q.horizon() {
        let target = pi.mean(&q1.x_hat()[t]);
        let err = (&q1.u_hat()[t] - &target).amax();
        assert!(err < 1e-3, "t = {t}: û' − μπ(x̂') = {err:e}");
        // The two readings really differ on this problem.
        let forgot = &q.u_hat()[t] + pi.mean(&q.x_hat()[t]);
        assert!((&forgot - &target).amax() > 1.0);
    }
    assert!(report.lagrangian_after.policy_term < 1e-3 * report.lagrangian_before.policy_term);
}

/// μπ(x) = tanh(W x + b) elementwise, Σπ constant.
struct TanhPolicy {
    w: DMatrix<f64>,
    b: DVector<f64>,
    sigma: DMatrix<f64>,
}

impl PolicyLinearization for TanhPolicy {
    fn state_dim(&self) -> usize {
        self.w.ncols()
    }
    fn action_dim(&self) -> usize {
        self.w.nrows()
    }
    fn mean(&self, x: &DVector<f64>) -> DVector<f64> {
        (&self.w * x + &self.b).map(f64::tanh)
    }
    fn mean_jacobian(&self, x: &DVector<f64>) -> DMatrix<f64> {
        let z = &self.w * x + &self.b;
        let mut j = self.w.clone();
        for i in 0..j.nrows() {
            let d = 1.0 - z[i].tanh().powi(2);
            j.row_mut(i).scale_mut(d);
        }
        j
    }
    fn covariance(&self) -> DMatrix<f64> {
        self.sigma.clone()
    }
}

/// E[g(z)] for z ~ N(mean, var) by the trapezoid rule on ±10σ.
fn gaussian_expectation(mean: f64, var: f64, g: impl Fn(f64) -> f64) -> f64 {
    let sd = var.sqrt();
    let steps = 20_000;
    let h = 20.0 * sd / steps as f64;
    (0..=steps)
        .map(|i| {
            let z = mean - 10.0 * sd + i as f64 * h;
            let w = if i == 0 || i == steps { 0.5 } else { 1.0 };
            w * g(z) * (-(z - mean).powi(2) / (2.0 * var)).exp()
        })
        .sum::<f64>()
        * h
        / (2.0 * std::f64::consts::PI * var).sqrt()
}

#[test]
fn monte_carlo_equals_laplace_for_a_linear_policy() {
    let (sys, cost, q) = problem();
    let pi = policy(3, 2);
    let mut rng = rng::stream(4, 0, 0, StreamPurpose::TrajectorySamples);
    let s_cov: Vec<_> = (0..q.horizon()).map(|t| random_spd(3, 50 + t as u64, 0.1)).collect();
    let draws = MonteCarloDraws::new(3, q.horizon(), 7, &mut rng);
    let laplace = PolicyTerms::laplace(&pi, q.x_hat(), 1e-6).expect("laplace");
    let mc = PolicyTerms::monte_carlo(&pi, q.x_hat(), &s_cov, &draws, 1e-6).expect("monte carlo");
    for t in 0..q.horizon() {
        assert!((&laplace.mu[t] - &mc.mu[t]).amax() < 1e-12);
        assert!((&laplace.mu_x[t] - &mc.mu_x[t]).amax() < 1e-12);
    }
    // The whole iteration agrees too.
    let lambda = vec![5.0; q.horizon()];
    let run = |mode| {
        let params = TrajOptParams { policy_terms: mode, ..TrajOptParams::default() };
        let mut rng = rng::stream(5, 0, 0, StreamPurpose::TrajectorySamples);
        trajopt::optimize_iteration(&q, &sys, &cost, Some(&pi), &lambda, &params, &mut rng)
            .expect("iteration")
            .0
    };
    let a = run(PolicyTermsMode::Laplace);
    let b = run(PolicyTermsMode::MonteCarlo { samples: 9 });
    for t in 0..q.horizon() {
        assert!((&a.u_hat()[t] - &b.u_hat()[t]).amax() < 1e-9);
        assert!((&a.big_k()[t] - &b.big_k()[t]).amax() < 1e-9);
        assert!((&a.a_cov()[t] - &b.a_cov()[t]).amax() < 1e-9);
    }
}

#[test]
fn monte_carlo_differs_from_laplace_for_a_nonlinear_policy_as_expected() {
    let n = 3;
    let pi = TanhPolicy {
        w: DMatrix::from_row_slice(2, n, &[1.0, 0.5, 0.0, 0.0, -0.7, 1.2]),
        b: DVector::from_vec(vec![0.3, -0.2]),
        sigma: DMatrix::identity(2, 2) * 0.1,
    };
    let x_hat = vec![DVector::from_vec(vec![0.5, 0.0, 0.4])];
    let s = vec![random_spd(n, 77, 0.5)];
    let mut rng = rng::stream(6, 0, 0, StreamPurpose::TrajectorySamples);
    let draws = MonteCarloDraws::new(n, 1, 20_000, &mut rng);
    let laplace = PolicyTerms::laplace(&pi, &x_hat, 1e-6).expect("laplace");
    let mc = PolicyTerms::monte_carlo(&pi, &x_hat, &s, &draws, 1e-6).expect("monte carlo");
    for j in 0..2 {
        // z_j = w_jᵀx + b_j is Gaussian under x ~ N(x̂, S): the exact averages are 1-D integrals.
        let w = pi.w.row(j).transpose();
        let mean = w.dot(&x_hat[0]) + pi.b[j];
        let var = w.dot(&(&s[0] * &w));
        let e_tanh = gaussian_expectation(mean, var, f64::tanh);
        let e_slope = gaussian_expectation(mean, var, |z| 1.0 - z.tanh().powi(2));
        assert!((mc.mu[0][j] - e_tanh).abs() < 0.02, "E[tanh]: MC {} exact {e_tanh}", mc.mu[0][j]);
        assert!((laplace.mu[0][j] - e_tanh).abs() > 0.05, "Laplace should miss the curvature");
        for i in 0..n {
            let exact = e_slope * w[i];
            assert!(
                (mc.mu_x[0][(j, i)] - exact).abs() < 0.02,
                "E[slope]: MC {} exact {exact}",
                mc.mu_x[0][(j, i)]
            );
        }
        let row_gap = (laplace.mu_x[0].row(j) - mc.mu_x[0].row(j)).amax();
        assert!(row_gap > 0.05 * w.amax(), "Laplace slope should differ, gap {row_gap}");
    }
}

#[test]
fn monte_carlo_and_laplace_iterations_differ_for_a_nonlinear_policy() {
    let (sys, cost, q) = problem();
    let pi = TanhPolicy {
        w: random_matrix(2, 3, 60),
        b: DVector::from_vec(vec![0.5, -0.5]),
        sigma: DMatrix::identity(2, 2) * 0.1,
    };
    // Wide state marginals so the policy's curvature matters.
    let wide = TrajectoryDistribution::new(cgps_core::TrajectoryParts {
        s_cov: vec![DMatrix::identity(3, 3); q.horizon()],
        ..q.clone().into_parts()
    })
    .expect("valid q");
    let lambda = vec![10.0; q.horizon()];
    let run = |mode| {
        let params = TrajOptParams { policy_terms: mode, ..TrajOptParams::default() };
        let mut rng = rng::stream(7, 0, 0, StreamPurpose::TrajectorySamples);
        trajopt::optimize_iteration(&wide, &sys, &cost, Some(&pi), &lambda, &params, &mut rng)
            .expect("iteration")
            .0
    };
    let laplace = run(PolicyTermsMode::Laplace);
    let mc = run(PolicyTermsMode::MonteCarlo { samples: 200 });
    let gap =
        (0..q.horizon()).map(|t| (&laplace.u_hat()[t] - &mc.u_hat()[t]).amax()).fold(0.0, f64::max);
    assert!(gap > 1e-2, "Monte Carlo should change the mean for a nonlinear policy, gap {gap:e}");
    // Same seed, same result: the Monte-Carlo iteration is deterministic.
    let again = run(PolicyTermsMode::MonteCarlo { samples: 200 });
    assert_eq!(again, mc);
}
