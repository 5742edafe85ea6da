//! The closed-form Eq. 8 against its residual, an independent Newton solve of the matrix
//! equation, and its limits λ = 0 and λ → ∞.

use cgps_core::CoreError;
use cgps_core::trajopt::eq8;
use cgps_testkit::assert_err;
use cgps_testkit::random::{random_matrix, random_spd};
use nalgebra::{DMatrix, DVector};

const LAMBDAS: [f64; 5] = [0.0, 0.3, 1.0, 10.0, 1e4];

fn residual(q: &DMatrix<f64>, m: &DMatrix<f64>, a: &DMatrix<f64>, lambda: f64) -> f64 {
    let aqa = a * q * a;
    let r = &aqa + a * (lambda - 1.0) - m * lambda;
    let scale = aqa.norm().max((a * (lambda - 1.0)).norm()).max((m * lambda).norm());
    r.norm() / scale
}

/// Newton's method on F(A) = A Q A + (λ − 1) A − λ M: the step X solves the Sylvester
/// equation X (Q A) + (A Q) X + (λ − 1) X = −F(A), written with Kronecker products. Started
/// above the solution (a large multiple of I), it converges to the maximal (SPD) root.
fn newton_solve(q: &DMatrix<f64>, m: &DMatrix<f64>, lambda: f64) -> DMatrix<f64> {
    let dim = q.nrows();
    let q_min = q.clone().symmetric_eigenvalues().min();
    let start = 10.0 * ((lambda - 1.0).abs().max(1.0) / q_min + (lambda * m.norm() / q_min).sqrt());
    let mut a = DMatrix::identity(dim, dim) * start;
    let eye = DMatrix::<f64>::identity(dim, dim);
    for _ in 0..200 {
        let f = &a * q * &a + &a * (lambda - 1.0) - m * lambda;
        if f.norm() < 1e-14 * (&a * q * &a).norm() {
            break;
        }
        let jac = (q * &a).transpose().kronecker(&eye)
            + eye.kronecker(&(&a * q))
            + DMatrix::identity(dim * dim, dim * dim) * (lambda - 1.0);
        let rhs = DVector::from_column_slice((-f).as_slice());
        let step = jac.lu().solve(&rhs).expect("Newton Jacobian is nonsingular");
        a += DMatrix::from_column_slice(dim, dim, step.as_slice());
        a = (&a + a.transpose()) * 0.5;
    }
    a
}

fn problem(seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
    let q = random_spd(6, seed, 0.05);
    let b = random_matrix(6, 6, seed + 100);
    let m = &b * b.transpose() * 0.5 + DMatrix::identity(6, 6) * 1e-3;
    (q, m)
}

#[test]
fn closed_form_residual_is_below_1e_9() {
    for seed in 0..20 {
        let (q, m) = problem(seed);
        for lambda in LAMBDAS {
            let a = eq8::solve(&q, &m, lambda).expect("solves");
            let r = residual(&q, &m, &a, lambda);
            assert!(r < 1e-9, "seed {seed} lambda {lambda}: residual {r:e}");
            assert!(a.clone().cholesky().is_some(), "A must be SPD");
            assert!((&a - a.transpose()).amax() < 1e-14 * a.amax());
        }
    }
}

#[test]
fn closed_form_agrees_with_an_independent_newton_solve() {
    for seed in 0..6 {
        let (q, m) = problem(seed);
        for lambda in LAMBDAS {
            let closed = eq8::solve(&q, &m, lambda).expect("solves");
            let newton = newton_solve(&q, &m, lambda);
            assert!(residual(&q, &m, &newton, lambda) < 1e-10, "Newton did not converge");
            let err = (&closed - &newton).amax() / newton.amax();
            assert!(err < 1e-9, "seed {seed} lambda {lambda}: {err:e}");
        }
    }
}

#[test]
fn limits_lambda_zero_is_q_inverse_and_lambda_large_is_m() {
    let (q, m) = problem(42);
    let a0 = eq8::solve(&q, &m, 0.0).expect("solves");
    let q_inv = q.clone().try_inverse().expect("invertible");
    assert!((&a0 - &q_inv).amax() < 1e-11 * q_inv.amax());
    let mut previous = f64::INFINITY;
    for lambda in [1e2, 1e4, 1e6, 1e8] {
        let a = eq8::solve(&q, &m, lambda).expect("solves");
        let err = (&a - &m).amax() / m.amax();
        assert!(err < previous, "A must approach M as lambda grows");
        previous = err;
    }
    assert!(previous < 1e-6, "A - M at lambda 1e8: {previous:e}");
}

#[test]
fn positive_root_has_no_cancellation() {
    // b² + (λ − 1) b − λ c = 0: check the root's residual relative to its terms.
    for lambda in [0.0, 0.5, 1.0, 3.0, 1e6, 1e12] {
        for c in [0.0, 1e-10, 1e-3, 1.0, 1e4] {
            let b = eq8::positive_root(lambda, c);
            let terms = (b * b).abs().max(((lambda - 1.0) * b).abs()).max(lambda * c).max(1e-300);
            let r = (b * b + (lambda - 1.0) * b - lambda * c).abs() / terms;
            assert!(r < 1e-13, "lambda {lambda} c {c}: b {b} residual {r:e}");
            assert!(b >= 0.0);
        }
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let (q, m) = problem(1);
    let mut indefinite = q.clone();
    indefinite[(2, 2)] = -5.0;
    assert_err!(eq8::solve(&indefinite, &m, 1.0), CoreError::NotPositiveDefinite { .. });
    assert_err!(eq8::solve(&q, &DMatrix::zeros(5, 5), 1.0), CoreError::DimensionMismatch { .. });
    assert_err!(eq8::solve(&DMatrix::zeros(6, 5), &m, 1.0), CoreError::DimensionMismatch { .. });
    for lambda in [-1.0, f64::NAN, f64::INFINITY] {
        assert_err!(eq8::solve(&q, &m, lambda), CoreError::InvalidParameter { .. });
    }
    let mut nan = m.clone();
    nan[(0, 1)] = f64::NAN;
    assert_err!(eq8::solve(&q, &nan, 1.0), CoreError::NonFinite { .. });
    // λ > 1 with a singular M has a singular A: reported, not returned.
    let singular = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 1.0, 1.0, 1.0, 0.0]));
    assert_err!(eq8::solve(&q, &singular, 5.0), CoreError::NotPositiveDefinite { .. });
    let not_psd = -DMatrix::<f64>::identity(6, 6);
    assert_err!(eq8::solve(&q, &not_psd, 0.5), CoreError::NotPositiveDefinite { .. });
}

/// Eq. 8 with Q = s·I and M = [[2, 1], [1, 2]] has the closed form A = V diag(a) Vᵀ, where V
/// holds M's eigenvectors (1, 1)/√2 and (1, −1)/√2 and a_i is the positive root of
/// s a² + (λ − 1) a − λ m_i = 0 for M's eigenvalues m = (3, 1). The solver must reach it to
/// round-off at every scale from 1e-300 to 1e300 of Q, and of M, where the Jacobi sweep's
/// sums of squares overflow or underflow (a regression: at s = 1e154 it returned √(2/s)·I).
#[test]
fn eq8_matches_its_closed_form_at_every_scale_from_1e_minus_300_to_1e300() {
    let root = |s: f64, lambda: f64, m: f64| {
        // The root without cancellation: for λ ≥ 1 from the product of the roots.
        let d = ((lambda - 1.0) * (lambda - 1.0) + 4.0 * s * lambda * m).sqrt();
        if lambda <= 1.0 {
            ((1.0 - lambda) + d) / (2.0 * s)
        } else {
            2.0 * lambda * m / ((lambda - 1.0) + d)
        }
    };
    let m = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
    let v = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]) / 2f64.sqrt();
    let mut checked = 0;
    for exponent in (-300..=300).step_by(25).chain([-154, 154, -155, 155]) {
        let scale = 10f64.powi(exponent);
        for lambda in [0.0, 0.5, 1.0, 10.0] {
            // Q = s·I with M fixed, and Q = I with M = s·M₀ (for λ > 0 M matters).
            for (q_scale, m_scale) in [(scale, 1.0), (1.0, scale)] {
                let q = DMatrix::identity(2, 2) * q_scale;
                let mm = &m * m_scale;
                let a = eq8::solve(&q, &mm, lambda).unwrap_or_else(|e| {
                    panic!("Q = {q_scale:e} I, M scaled by {m_scale:e}, λ = {lambda}: {e}")
                });
                let values = [root(q_scale, lambda, 3.0 * m_scale), root(q_scale, lambda, m_scale)];
                let expected =
                    &v * DMatrix::from_diagonal(&DVector::from_row_slice(&values)) * v.transpose();
                // Entrywise, since a Frobenius norm's squares would under- or overflow here.
                let error = (&a - &expected).amax() / expected.amax();
                assert!(
                    error < 1e-13,
                    "Q = {q_scale:e} I, M scaled by {m_scale:e}, λ = {lambda}: relative error \
                     {error:e}\nA = {a}expected {expected}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, (25 + 4) * 4 * 2);
}
