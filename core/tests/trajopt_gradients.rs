//! The Eq. 6 derivatives L_A, L_K and L_S against central finite differences of the
//! closed-form Lagrangian of a linear-Gaussian system, written here independently: S_t is
//! propagated forward from the perturbed quantity and every term of L(q) is summed directly.

use cgps_core::linearize::{self, FdParams};
use cgps_core::trajopt::{self, PolicyTerms};
use cgps_core::{
    LinearGaussianPolicy, PolicyLinearization, TrajectoryDistribution, TrajectoryParts,
};
use cgps_testkit::costs::QuadCost;
use cgps_testkit::random::{random_linear_system, random_matrix, random_spd};
use cgps_testkit::reference::closed_loop_covariances;
use cgps_testkit::systems::LinearSystem;
use nalgebra::{DMatrix, DVector};

const N: usize = 3;
const M: usize = 2;
const T: usize = 5;

struct Setup {
    sys: LinearSystem,
    cost: QuadCost,
    policy: LinearGaussianPolicy,
    lambda: Vec<f64>,
    noise: DMatrix<f64>,
    s0: DMatrix<f64>,
    x_hat: Vec<DVector<f64>>,
    u_hat: Vec<DVector<f64>>,
}

fn setup() -> Setup {
    let sys = random_linear_system(N, M, 91, 0.2);
    let mut cost =
        QuadCost::new(random_spd(N, 92, 0.2), random_spd(M, 93, 0.5), random_spd(N, 94, 1.0), T);
    cost.n_cross = random_matrix(M, N, 95) * 0.3;
    cost.x_target = DVector::from_vec(vec![0.5, 0.1, -0.3]);
    let policy = LinearGaussianPolicy::new(
        random_matrix(M, N, 96),
        DVector::from_vec(vec![0.2, -0.4]),
        random_spd(M, 97, 0.2),
    )
    .expect("valid policy");
    let x0 = DVector::from_vec(vec![1.0, -1.0, 0.5]);
    let u: Vec<_> = (0..T).map(|t| DVector::from_vec(vec![0.1 * t as f64, -0.3])).collect();
    let (x_hat, u_hat) =
        cgps_core::sampling::rollout(&sys, &x0, T, &mut |t, _| u[t].clone()).expect("rollout");
    Setup {
        sys,
        cost,
        policy,
        lambda: vec![0.5, 2.0, 1.0, 3.0, 0.7],
        noise: random_spd(N, 98, 0.05) * 0.1,
        s0: random_spd(N, 99, 0.1),
        x_hat,
        u_hat,
    }
}

/// The free variables of L: K_t, A_t, and optionally an override of one S_t.
#[derive(Clone)]
struct Vars {
    big_k: Vec<DMatrix<f64>>,
    a_cov: Vec<DMatrix<f64>>,
    s_override: Option<(usize, DMatrix<f64>)>,
}

/// S_t forward by the closed-loop propagation, restarting from the override at its step.
fn propagate(s: &Setup, v: &Vars) -> Vec<DMatrix<f64>> {
    let from = |t: usize, s_t: &DMatrix<f64>| {
        closed_loop_covariances(&s.sys, &v.big_k[t..], &v.a_cov[t..], s_t, &s.noise)
    };
    let mut out = from(0, &s.s0);
    if let Some((t, s_t)) = &v.s_override {
        out.truncate(*t);
        out.extend(from(*t, s_t));
    }
    out
}

#[allow(clippy::needless_range_loop)]
/// L(q) = Σ_t ℓ + ½tr(Σℓ'') − ½log|A| + λ_t KL_t for a quadratic cost and linear policy.
fn closed_form_lagrangian(s: &Setup, v: &Vars) -> f64 {
    let s_cov = propagate(s, v);
    let sigma = s.policy.covariance();
    let mut total = 0.0;
    for t in 0..T {
        let d = cgps_core::Cost::derivatives(&s.cost, t, &s.x_hat[t], &s.u_hat[t]);
        let (k, a, st) = (&v.big_k[t], &v.a_cov[t], &s_cov[t]);
        let mut joint = DMatrix::zeros(N + M, N + M);
        joint.view_mut((0, 0), (N, N)).copy_from(st);
        joint.view_mut((0, N), (N, M)).copy_from(&(st * k.transpose()));
        joint.view_mut((N, 0), (M, N)).copy_from(&(k * st));
        joint.view_mut((N, N), (M, M)).copy_from(&(k * st * k.transpose() + a));
        let mut hess = DMatrix::zeros(N + M, N + M);
        hess.view_mut((0, 0), (N, N)).copy_from(&d.l_xx);
        hess.view_mut((0, N), (N, M)).copy_from(&d.l_ux.transpose());
        hess.view_mut((N, 0), (M, N)).copy_from(&d.l_ux);
        hess.view_mut((N, N), (M, M)).copy_from(&d.l_uu);
        let a_inv = a.clone().try_inverse().expect("A invertible");
        let log_det_a = a.determinant().ln();
        let delta = &s.u_hat[t] - s.policy.mean(&s.x_hat[t]);
        let diff = k - s.policy.gain();
        let kl = 0.5
            * ((&a_inv * &sigma).trace() - M as f64 + log_det_a - sigma.determinant().ln()
                + delta.dot(&(&a_inv * &delta))
                + (st * diff.transpose() * &a_inv * &diff).trace());
        total += d.l + 0.5 * (&joint * &hess).trace() - 0.5 * log_det_a + s.lambda[t] * kl;
    }
    total
}

fn base_vars() -> Vars {
    Vars {
        big_k: (0..T).map(|t| random_matrix(M, N, 200 + t as u64)).collect(),
        a_cov: (0..T).map(|t| random_spd(M, 300 + t as u64, 0.3)).collect(),
        s_override: None,
    }
}

/// Symmetric perturbation E_ij + E_ji (E_ii on the diagonal) of size h.
fn bump(m: &DMatrix<f64>, i: usize, j: usize, h: f64) -> DMatrix<f64> {
    let mut out = m.clone();
    out[(i, j)] += h;
    if i != j {
        out[(j, i)] += h;
    }
    out
}

#[test]
fn eq6_derivatives_match_finite_differences() {
    let s = setup();
    let v = base_vars();
    let s_cov = propagate(&s, &v);
    let q = TrajectoryDistribution::new(TrajectoryParts {
        x_hat: s.x_hat.clone(),
        u_hat: s.u_hat.clone(),
        big_k: v.big_k.clone(),
        a_cov: v.a_cov.clone(),
        s_cov: s_cov.clone(),
        initial: cgps_core::InitialState::new(s.x_hat[0].clone(), s.s0.clone()).expect("initial"),
    })
    .expect("valid q");
    let lin = linearize::linearize(&s.sys, &s.x_hat, &s.u_hat, &FdParams::default(), &s.noise)
        .expect("lin");
    let quad = linearize::expand_cost(&s.cost, &s.x_hat, &s.u_hat).expect("quad");
    let terms = PolicyTerms::laplace(&s.policy, &s.x_hat, 1e-9).expect("terms");
    let grads = trajopt::gradients(&q, &lin, &quad, Some(&terms), &s.lambda).expect("gradients");
    // The implementation's L(q) is the same function as the closed form here.
    let l_impl = trajopt::lagrangian(&q, &quad, Some(&terms), &s.lambda).expect("lagrangian");
    let l_test = closed_form_lagrangian(&s, &v);
    assert!(
        (l_impl.total - l_test).abs() < 1e-10 * l_test.abs().max(1.0),
        "{} vs {l_test}",
        l_impl.total
    );

    let h = 1e-5;
    let check = |what: &str, analytic: f64, plus: Vars, minus: Vars| {
        let fd =
            (closed_form_lagrangian(&s, &plus) - closed_form_lagrangian(&s, &minus)) / (2.0 * h);
        let err = (analytic - fd).abs() / fd.abs().max(1e-2);
        assert!(err < 1e-6, "{what}: analytic {analytic} vs fd {fd} (rel {err:e})");
    };
    for t in 0..T {
        for i in 0..M {
            for j in 0..=i {
                let (mut plus, mut minus) = (v.clone(), v.clone());
                plus.a_cov[t] = bump(&v.a_cov[t], i, j, h);
                minus.a_cov[t] = bump(&v.a_cov[t], i, j, -h);
                let factor = if i == j { 1.0 } else { 2.0 };
                check(&format!("L_A[{t}]({i},{j})"), factor * grads[t].l_a[(i, j)], plus, minus);
            }
            for j in 0..N {
                let (mut plus, mut minus) = (v.clone(), v.clone());
                plus.big_k[t][(i, j)] += h;
                minus.big_k[t][(i, j)] -= h;
                check(&format!("L_K[{t}]({i},{j})"), grads[t].l_k[(i, j)], plus, minus);
            }
        }
        for i in 0..N {
            for j in 0..=i {
                let (mut plus, mut minus) = (v.clone(), v.clone());
                plus.s_override = Some((t, bump(&s_cov[t], i, j, h)));
                minus.s_override = Some((t, bump(&s_cov[t], i, j, -h)));
                let factor = if i == j { 1.0 } else { 2.0 };
                check(&format!("L_S[{t}]({i},{j})"), factor * grads[t].l_s[(i, j)], plus, minus);
            }
        }
    }
}

#[test]
fn covariance_pass_lowers_the_lagrangian_and_zeroes_l_a_and_l_k() {
    // After the covariance pass on a linear system the K_t, A_t are stationary points of L for
    // the S_t they induce: L_A ≈ 0 and L_K ≈ 0 (up to the inner-iteration tolerance).
    let s = setup();
    let v = base_vars();
    let s_cov = propagate(&s, &v);
    let q = TrajectoryDistribution::new(TrajectoryParts {
        x_hat: s.x_hat.clone(),
        u_hat: s.u_hat.clone(),
        big_k: v.big_k.clone(),
        a_cov: v.a_cov.clone(),
        s_cov,
        initial: cgps_core::InitialState::new(s.x_hat[0].clone(), s.s0.clone()).expect("initial"),
    })
    .expect("valid q");
    let params = trajopt::TrajOptParams {
        noise_variance: 0.0,
        k_a_iterations: 200,
        k_a_tolerance: 1e-13,
        outer_iterations: 50,
        outer_tolerance: 1e-13,
        alphas: vec![1e-12],
        ..trajopt::TrajOptParams::default()
    };
    let mut rng = cgps_core::rng::stream(1, 0, 0, cgps_core::rng::StreamPurpose::TrajectorySamples);
    let (q1, report) = trajopt::optimize_iteration(
        &q,
        &s.sys,
        &s.cost,
        Some(&s.policy),
        &s.lambda,
        &params,
        &mut rng,
    )
    .expect("iteration");
    assert!(report.lagrangian_after.total < report.lagrangian_before.total);
    let lin = linearize::linearize(
        &s.sys,
        q1.x_hat(),
        q1.u_hat(),
        &FdParams::default(),
        &DMatrix::zeros(N, N),
    )
    .expect("lin");
    let quad = linearize::expand_cost(&s.cost, q1.x_hat(), q1.u_hat()).expect("quad");
    let terms = PolicyTerms::laplace(&s.policy, q1.x_hat(), 1e-9).expect("terms");
    let grads = trajopt::gradients(&q1, &lin, &quad, Some(&terms), &s.lambda).expect("gradients");
    for (t, g) in grads.iter().enumerate() {
        assert!(g.l_a.amax() < 1e-8, "L_A[{t}] = {:e}", g.l_a.amax());
        assert!(g.l_k.amax() < 1e-8, "L_K[{t}] = {:e}", g.l_k.amax());
    }
}
