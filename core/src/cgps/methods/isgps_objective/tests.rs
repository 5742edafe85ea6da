//! The tests of Φ, its gradient, the effective sample sizes and the minimization.

use super::*;
use crate::policy::{Mirror, PolicyConfig};
use crate::rng::{Rng, StreamPurpose, stream};
use rand::Rng as _;

/// n: entries 0..3 are the network's inputs, entry 3 the mirror's switch.
const N: usize = 4;
/// m.
const M: usize = 2;

/// Swaps state entries 0 ↔ 1 and the two actions; the switch is entry 3.
fn mirror() -> Mirror {
    Mirror { switch: 3, state: vec![1, 0, 2, 3], action: vec![1, 0] }
}

/// A policy with one hidden layer of 4, non-zero biases, unequal σ (so that the mirror's
/// permuted precisions matter) and a normalization that is not the identity.
fn policy_with(config: PolicyConfig, seed: u64) -> GaussianMlpPolicy {
    let config = PolicyConfig { hidden: vec![4], ..config };
    let mut rng = stream(seed, 0, 0, StreamPurpose::PolicyInit);
    let mut p =
        GaussianMlpPolicy::new(&config, N, M, vec![0, 1, 2], &mut rng).expect("valid policy");
    let theta = p.params().map(|v| v + 0.3 * rng.random_range(-1.0..1.0));
    p.set_params(&theta).expect("finite params");
    p.set_sigma_diag(nalgebra::DVector::from_vec(vec![0.8, 1.3])).expect("positive σ");
    let states = DMatrix::from_fn(50, N, |_, _| rng.random_range(-2.0..1.0));
    p.refit_normalization(&states).expect("normalization");
    p
}

/// [`policy_with`] the default config and `mirror`.
fn policy(seed: u64, mirror: Option<Mirror>) -> GaussianMlpPolicy {
    policy_with(PolicyConfig { mirror, ..PolicyConfig::default() }, seed)
}

/// Random paths, costs and log q; the switch entry takes both signs.
fn pool(rng: &mut Rng, paths: usize, horizon: usize) -> PathPool {
    let rows = paths * horizon;
    let states = DMatrix::from_fn(rows, N, |_, _| rng.random_range(-1.5..1.5));
    let actions = DMatrix::from_fn(rows, M, |_, _| rng.random_range(-1.5..1.5));
    let costs = (0..rows).map(|_| rng.random_range(0.0..3.0)).collect();
    // About the size of the policy's own log density of a prefix, so that the weights
    // spread without one path taking all of them.
    let log_q =
        (0..rows).map(|r| -2.5 * (r % horizon + 1) as f64 + rng.random_range(-1.0..1.0)).collect();
    PathPool::new(horizon, states, actions, costs, log_q).expect("valid pool")
}

/// Σ_{t'≤t} log π along every path (row j·T + t).
fn cumulative(log_pi: &[f64], horizon: usize) -> Vec<f64> {
    let mut cum = log_pi.to_vec();
    for path in cum.chunks_exact_mut(horizon) {
        for t in 1..horizon {
            path[t] += path[t - 1];
        }
    }
    cum
}

/// A copy of `base` whose log q makes log w_t^j = −a_t for every path j, with a_t = t/2.
fn equal_weights(p: &GaussianMlpPolicy, base: &PathPool) -> PathPool {
    let cum = cumulative(&log_likelihood(p, &base.states, &base.actions), base.horizon);
    let log_q = cum.iter().enumerate().map(|(r, c)| c + 0.5 * (r % base.horizon) as f64);
    PathPool { log_q: log_q.collect(), ..base.clone() }
}

/// ∇Φ against central differences at a random point of two random pools.
fn gradient_matches_central_differences(mirror: Option<Mirror>) {
    let mirrored = mirror.is_some();
    let p = policy(1, mirror);
    let mut rng = stream(2, 0, 0, StreamPurpose::Baseline);
    let pools = vec![pool(&mut rng, 5, 4), pool(&mut rng, 3, 6)];
    if mirrored {
        let sides: Vec<bool> = pools
            .iter()
            .flat_map(|p| p.states.column(3).iter().map(|&v| v > 0.0).collect::<Vec<_>>())
            .collect();
        assert!(sides.contains(&true) && sides.contains(&false), "both frames are tested");
    }
    let objective = PhiObjective::new(&p, pools, 0.3, 0.05).expect("objective");
    let mut x = phi_params(&p);
    assert_eq!(x.len(), objective.num_variables());
    for v in &mut x {
        *v += 0.1 * rng.random_range(-1.0..1.0);
    }
    let (phi, grad) = objective.evaluate(&x);
    assert!(phi.is_finite());
    let h = 1e-5;
    let at = |i: usize, step: f64| {
        let mut y = x.clone();
        y[i] += step;
        objective.evaluate(&y).0
    };
    let fd: Vec<f64> = (0..x.len()).map(|i| (at(i, h) - at(i, -h)) / (2.0 * h)).collect();
    let err = grad.iter().zip(&fd).map(|(g, f)| (g - f).abs()).fold(0.0, f64::max);
    let scale = grad.iter().map(|g| g.abs()).fold(0.0, f64::max);
    assert!(scale > 1e-3, "a gradient that is not trivially zero: {scale}");
    assert!(err < 1e-6 * scale, "max error {err} against max |∇Φ| {scale}");
    // The cached evaluation answers for the same point.
    assert_eq!(objective.evaluate(&x).1, grad);
}

#[test]
fn phi_gradient_matches_central_differences() {
    gradient_matches_central_differences(None);
}

#[test]
fn phi_gradient_matches_central_differences_with_a_mirror() {
    gradient_matches_central_differences(Some(mirror()));
}

#[test]
fn log_likelihood_matches_the_per_state_mean() {
    let mut rng = stream(3, 0, 0, StreamPurpose::Baseline);
    for mirror in [None, Some(mirror())] {
        let p = policy(3, mirror);
        let states = DMatrix::from_fn(40, N, |_, _| rng.random_range(-1.5..1.5));
        let actions = DMatrix::from_fn(40, M, |_, _| rng.random_range(-1.5..1.5));
        let log_pi = log_likelihood(&p, &states, &actions);
        assert_eq!(log_pi.len(), 40);
        for (r, lp) in log_pi.iter().enumerate() {
            let mu = p.mean(&states.row(r).transpose());
            let expected: f64 = (0..M)
                .map(|k| {
                    let (z, sigma) = (actions[(r, k)] - mu[k], p.sigma_diag()[k]);
                    -0.5 * z * z / (sigma * sigma) - sigma.ln() - HALF_LN_2PI
                })
                .sum();
            assert!((lp - expected).abs() < 1e-12, "row {r}: {lp} vs {expected}");
        }
    }
}

#[test]
fn effective_sample_size_is_n_for_equal_weights_and_one_for_a_dominant_weight() {
    let p = policy(4, None);
    let mut rng = stream(4, 0, 0, StreamPurpose::Baseline);
    let equal = equal_weights(&p, &pool(&mut rng, 6, 5));
    // Path 0's weight is e^800 times the others' at every step: beyond the range of f64
    // unless computed in log space.
    let mut dominant = equal.clone();
    for v in &mut dominant.log_q[..5] {
        *v -= 800.0;
    }
    let objective = PhiObjective::new(&p, vec![equal, dominant], 0.2, 0.0).expect("objective");
    let params = phi_params(&p);
    let ess = objective.effective_sample_sizes(&params);
    assert_eq!(ess.len(), 2);
    assert_eq!(ess[0].len(), 5);
    assert!(ess[0].iter().all(|e| (e - 6.0).abs() < 1e-9), "{:?}", ess[0]);
    assert!(ess[1].iter().all(|e| (e - 1.0).abs() < 1e-9), "{:?}", ess[1]);
    let (phi, grad) = objective.evaluate(&params);
    assert!(phi.is_finite() && grad.iter().all(|g| g.is_finite()));
}

#[test]
fn phi_of_equal_weights_is_the_mean_cost_less_w_r_log_z() {
    let p = policy(5, None);
    let mut rng = stream(5, 0, 0, StreamPurpose::Baseline);
    let first = equal_weights(&p, &pool(&mut rng, 6, 5));
    let pools = vec![first, equal_weights(&p, &pool(&mut rng, 3, 4))];
    let (w_r, l2) = (0.2, 0.1);
    // log w_t = −t/2 for every path: Z_t = N e^{−t/2}, ŵ = 1/N.
    let mut expected = 0.0;
    for pool in &pools {
        let (n, big_t) = (pool.paths(), pool.horizon);
        for t in 0..big_t {
            let mean = (0..n).map(|j| pool.costs[j * big_t + t]).sum::<f64>() / n as f64;
            expected += mean - w_r * ((n as f64).ln() - 0.5 * t as f64);
        }
    }
    expected += 0.5 * l2 * p.layers.iter().map(|l| l.weight.norm_squared()).sum::<f64>();
    let objective = PhiObjective::new(&p, pools, w_r, l2).expect("objective");
    let (phi, _) = objective.evaluate(&phi_params(&p));
    assert!((phi - expected).abs() < 1e-10, "Φ = {phi}, expected {expected}");
}

#[test]
fn minimize_phi_lowers_phi_and_keeps_sigma() {
    let p = policy_with(PolicyConfig::default(), 6);
    let mut rng = stream(6, 0, 0, StreamPurpose::Baseline);
    let pools = vec![pool(&mut rng, 8, 5), pool(&mut rng, 6, 5)];
    let solve = PhiSolve { max_iterations: 40, ..PhiSolve::default() };
    let (out, report) = minimize_phi(&p, pools.clone(), 0.1, &solve).expect("minimizes");
    assert!(report.iterations > 0);
    assert!(report.phi_after < report.phi_before, "{report:?}");
    assert_eq!(out.sigma_diag(), p.sigma_diag());
    assert_ne!(out.params(), p.params());
    assert_eq!(report.ess.len(), 2);
    for (ess, n) in report.ess.iter().zip([8.0, 6.0]) {
        assert_eq!(ess.len(), 5);
        assert!(ess.iter().all(|&e| (1.0 - 1e-12..=n + 1e-12).contains(&e)), "{ess:?}");
    }
    // The reported Φ is that of the returned policy.
    let objective = PhiObjective::new(&out, pools, 0.1, solve.l2).expect("objective");
    assert_eq!(objective.evaluate(&phi_params(&out)).0.to_bits(), report.phi_after.to_bits());
}

#[test]
fn phi_is_bitwise_identical_on_one_and_three_threads() {
    let p = policy(7, Some(mirror()));
    let mut rng = stream(7, 0, 0, StreamPurpose::Baseline);
    // 2400 rows: several chunks in the first pool, so the order of the sums matters.
    let pools = vec![pool(&mut rng, 40, 60), pool(&mut rng, 7, 9)];
    let mut x = phi_params(&p);
    for v in &mut x {
        *v += 0.1 * rng.random_range(-1.0..1.0);
    }
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let objective = PhiObjective::new(&p, pools.clone(), 0.3, 0.01).expect("objective");
            let (phi, grad) = objective.evaluate(&x);
            (phi, grad, objective.effective_sample_sizes(&x))
        })
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (phi_1, grad_1, ess_1) = run(1);
    let (phi_3, grad_3, ess_3) = run(3);
    assert!(phi_1.is_finite());
    assert_eq!(phi_1.to_bits(), phi_3.to_bits());
    assert_eq!(bits(&grad_1), bits(&grad_3));
    assert_eq!(ess_1.len(), ess_3.len());
    for (a, b) in ess_1.iter().zip(&ess_3) {
        assert_eq!(bits(a), bits(b));
    }
}

#[test]
fn path_pools_with_bad_shapes_or_values_are_refused() {
    let rows = |r: usize, c: usize| DMatrix::from_element(r, c, 0.5);
    let ok = PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]);
    assert_eq!(ok.expect("valid").paths(), 2);
    let bad = [
        PathPool::new(0, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]),
        PathPool::new(3, rows(0, N), rows(0, M), vec![], vec![]),
        PathPool::new(4, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 6]),
        PathPool::new(3, rows(6, N), rows(5, M), vec![1.0; 6], vec![0.0; 6]),
        PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 5], vec![0.0; 6]),
        PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![0.0; 7]),
        PathPool::new(3, rows(6, N), rows(6, M), vec![f64::NAN; 6], vec![0.0; 6]),
        PathPool::new(3, rows(6, N), rows(6, M), vec![1.0; 6], vec![f64::INFINITY; 6]),
    ];
    for (i, b) in bad.into_iter().enumerate() {
        assert!(b.is_err(), "case {i} is refused");
    }
    // A pool of the wrong width for the policy.
    let p = policy(8, None);
    let wide = PathPool::new(3, rows(6, N + 1), rows(6, M), vec![1.0; 6], vec![0.0; 6]);
    let err = PhiObjective::new(&p, vec![wide.expect("valid pool")], 0.1, 0.0);
    assert!(matches!(err, Err(CoreError::DimensionMismatch { .. })));
    assert!(matches!(PhiObjective::new(&p, vec![], 0.1, 0.0), Err(CoreError::Empty { .. })));
}
