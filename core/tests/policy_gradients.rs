//! The MLP's derivatives against central finite differences: the parameter gradient of the
//! fit objective and the analytic Jacobian ∂μπ/∂x, at several widths and depths, with input
//! selection and a non-trivial input normalization.

use cgps_core::PolicyLinearization;
use cgps_core::fit::{FitData, FitGroup, fit_gradient, fit_loss};
use cgps_core::policy::softplus::{
    exp_nonpositive, ln_1p_unit, sigmoid, softplus, softplus_and_slope,
};
use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
use cgps_core::rng::{StreamPurpose, stream};
use nalgebra::{DMatrix, DVector};
use rand::Rng as _;

const STATE_DIM: usize = 5;
const INPUTS: [usize; 3] = [4, 0, 2];

/// A policy with the given hidden widths whose normalization was refitted to shifted, scaled
/// states, so that mean and std both enter the derivatives.
fn policy(hidden: &[usize], action_dim: usize, seed: u64) -> (GaussianMlpPolicy, DMatrix<f64>) {
    let mut rng = stream(seed, 0, 0, StreamPurpose::PolicyInit);
    let config = PolicyConfig { hidden: hidden.to_vec(), ..PolicyConfig::default() };
    let mut p = GaussianMlpPolicy::new(&config, STATE_DIM, action_dim, INPUTS.to_vec(), &mut rng)
        .expect("valid policy");
    // Non-zero biases, so that the pre-activations are not centred at 0.
    let theta = p.params().map(|v| v + 0.3 * rng.random_range(-1.0..1.0));
    p.set_params(&theta).expect("finite params");
    let states = DMatrix::from_fn(1500, STATE_DIM, |_, j| {
        (j as f64 - 2.0) + (1.0 + j as f64) * rng.random_range(-1.0..1.0)
    });
    p.refit_normalization(&states).expect("normalization");
    (p, states)
}

fn data(p: &GaussianMlpPolicy, states: DMatrix<f64>, seed: u64) -> FitData {
    let m = p.action_dim();
    let mut rng = stream(seed, 1, 0, StreamPurpose::Baseline);
    let targets = DMatrix::from_fn(states.nrows(), m, |_, _| rng.random_range(-2.0..2.0));
    let groups = (0..3)
        .map(|g| {
            let b = DMatrix::from_fn(m, m, |_, _| rng.random_range(-1.0..1.0));
            let a_inv = &b * b.transpose() + DMatrix::identity(m, m) * 0.5;
            FitGroup { lambda: 0.5 + g as f64, a_inv }
        })
        .collect();
    let group_of_sample = (0..states.nrows()).map(|i| (i * 7) % 3).collect();
    FitData::new(states, targets, group_of_sample, groups).expect("valid data")
}

#[test]
fn parameter_gradient_matches_finite_differences_at_several_architectures() {
    for (k, (hidden, m)) in
        [(vec![3], 2), (vec![10], 6), (vec![7, 5], 2), (vec![4, 6, 3], 6), (vec![9], 11)]
            .into_iter()
            .enumerate()
    {
        let (p, states) = policy(&hidden, m, k as u64);
        let d = data(&p, states, k as u64);
        let l2 = 1e-2;
        let grad = fit_gradient(&p, &d, l2).expect("gradient");
        let theta = p.params();
        let h = 1e-6;
        let mut worst = 0.0f64;
        for i in 0..theta.len() {
            let mut q = p.clone();
            let mut plus = theta.clone();
            plus[i] += h;
            q.set_params(&plus).expect("params");
            let f_plus = fit_loss(&q, &d, l2).expect("loss");
            let mut minus = theta.clone();
            minus[i] -= h;
            q.set_params(&minus).expect("params");
            let f_minus = fit_loss(&q, &d, l2).expect("loss");
            let fd = (f_plus - f_minus) / (2.0 * h);
            worst = worst.max((fd - grad[i]).abs() / (1e-3 + fd.abs()));
        }
        assert!(worst < 1e-5, "hidden {hidden:?}, m {m}: worst relative gradient error {worst}");
    }
}

#[test]
fn mean_jacobian_matches_finite_differences_over_the_full_state() {
    for (k, (hidden, m)) in
        [(vec![3], 2), (vec![10], 6), (vec![50], 6), (vec![7, 5], 2), (vec![4, 6, 3], 6)]
            .into_iter()
            .enumerate()
    {
        let (p, states) = policy(&hidden, m, 10 + k as u64);
        for s in [0, 17, 600] {
            let x: DVector<f64> = states.row(s).transpose();
            let (mean, jac) = p.linearize(&x);
            assert_eq!(mean, p.mean(&x));
            assert_eq!(jac, p.mean_jacobian(&x));
            assert_eq!(jac.shape(), (m, STATE_DIM));
            let h = 1e-6;
            for j in 0..STATE_DIM {
                let mut xp = x.clone();
                xp[j] += h;
                let mut xm = x.clone();
                xm[j] -= h;
                let fd = (p.mean(&xp) - p.mean(&xm)) / (2.0 * h);
                if INPUTS.contains(&j) {
                    let err = (&fd - jac.column(j)).amax() / (1e-3 + fd.amax());
                    assert!(err < 1e-6, "hidden {hidden:?}: column {j} relative error {err}");
                } else {
                    // Unused state entries: exactly no influence, exactly zero columns.
                    assert_eq!(fd.amax(), 0.0);
                    assert!(jac.column(j).iter().all(|&v| v == 0.0));
                }
            }
        }
    }
}

#[test]
fn batched_mean_equals_the_single_state_mean() {
    let (p, states) = policy(&[50], 6, 3);
    let batch = p.mean_batch(&states);
    assert_eq!(batch.shape(), (states.nrows(), 6));
    for s in [0, 1, 999, 1499] {
        let single = p.mean(&states.row(s).transpose());
        let err = (batch.row(s).transpose() - single).amax();
        assert!(err < 1e-12, "sample {s}: {err}");
    }
}

#[test]
fn refitting_the_normalization_keeps_the_mean_function() {
    let (mut p, states) = policy(&[10], 2, 4);
    let before = p.mean_batch(&states);
    let shifted = states.map(|v| 3.0 * v + 5.0);
    p.refit_normalization(&shifted).expect("normalization");
    let (mean, std) = p.normalization();
    assert!(mean.iter().all(|m| m.abs() > 1.0), "normalization moved: {mean}");
    assert!(std.iter().all(|s| *s > 1.0));
    let after = p.mean_batch(&states);
    assert!((before - after).amax() < 1e-10);
}

#[test]
fn softplus_is_stable_at_large_arguments() {
    assert_eq!(softplus(1000.0), 1000.0);
    assert_eq!(softplus(-1000.0), 0.0);
    assert_eq!(sigmoid(1000.0), 1.0);
    assert_eq!(sigmoid(-1000.0), 0.0);
    assert!((softplus(0.0) / 2f64.ln() - 1.0).abs() < 3e-16);
    // Small negative side: log(1 + e^z) ≈ e^z keeps full relative precision.
    let z = -40.0;
    assert!((softplus(z) / z.exp() - 1.0).abs() < 1e-15);
    // softplus and its slope against the libm formulas, across the range.
    for i in -4000..=4000 {
        let z = i as f64 / 100.0;
        let (a, s) = softplus_and_slope(z);
        let e = (-z.abs()).exp();
        let libm_a = z.max(0.0) + e.ln_1p();
        let libm_s = if z >= 0.0 { 1.0 / (1.0 + e) } else { e / (1.0 + e) };
        assert!((a / libm_a - 1.0).abs() < 1e-15, "softplus({z}): {a} vs {libm_a}");
        assert!((s / libm_s - 1.0).abs() < 1e-15, "sigmoid({z}): {s} vs {libm_s}");
    }
    for z in [-30.0, -3.0, -0.1, 0.2, 4.0, 35.0] {
        let h = 1e-6;
        let fd = (softplus(z + h) - softplus(z - h)) / (2.0 * h);
        // Rounding of the difference is about eps·|z| / h.
        assert!((fd - sigmoid(z)).abs() < 1e-9 * (1.0 + z.abs()), "z = {z}");
        let naive = (1.0 + z.exp()).ln();
        assert!((softplus(z) - naive).abs() <= 1e-12 * (1.0 + naive.abs()) || z < -30.0);
    }
}

#[test]
fn series_log1p_matches_libm_to_a_few_ulps_on_the_unit_interval() {
    let mut worst = 0.0f64;
    for i in 0..=100_000 {
        // Dense near 0 (where log1p's relative precision matters) and across [0, 1].
        let e = if i % 2 == 0 { i as f64 / 100_000.0 } else { (-(i as f64) / 2000.0).exp() };
        let exact = e.ln_1p();
        if exact > 0.0 {
            worst = worst.max((ln_1p_unit(e) / exact - 1.0).abs());
        } else {
            assert_eq!(ln_1p_unit(e), 0.0);
        }
    }
    assert!(worst < 4.5e-16, "worst relative error {worst:e}");
}

#[test]
fn series_exp_matches_libm_to_a_few_ulps_for_nonpositive_arguments() {
    let mut worst = 0.0f64;
    for i in 0..=200_000 {
        let x = -(i as f64) * 708.0 / 200_000.0;
        worst = worst.max((exp_nonpositive(x) / x.exp() - 1.0).abs());
    }
    for x in [-1e-300, -1e-12, -0.5 * std::f64::consts::LN_2, -std::f64::consts::LN_2] {
        worst = worst.max((exp_nonpositive(x) / x.exp() - 1.0).abs());
    }
    assert!(worst < 4.5e-16, "worst relative error {worst:e}");
    assert_eq!(exp_nonpositive(0.0), 1.0);
    assert_eq!(exp_nonpositive(-709.0), 0.0);
    assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    assert!(exp_nonpositive(f64::NAN).is_nan());
}
