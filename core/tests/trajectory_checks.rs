//! `TrajectoryDistribution::new` refuses every bad field with a typed error that names the
//! field and its time step: wrong counts and shapes, non-finite values, A_t that is not
//! symmetric positive definite and S_t that is not symmetric positive semidefinite. Each bad
//! value is put at an interior time step of an otherwise valid walker-sized q (n = 18, m = 6),
//! so the checks of the steps before it have passed and reused their buffers.

use cgps_core::{CoreError, InitialState, TrajectoryDistribution, TrajectoryParts};
use cgps_testkit::trajectories::{smooth_parts, spd};
use nalgebra::{DMatrix, DVector};

const T: usize = 40;
const N: usize = 18;
const M: usize = 6;
/// The time step that gets the bad value.
const BAD_T: usize = 23;

fn parts() -> TrajectoryParts {
    smooth_parts(T, N, M, 0.1)
}

fn refused(p: TrajectoryParts) -> CoreError {
    TrajectoryDistribution::new(p).expect_err("a bad field must be refused")
}

fn non_finite(e: CoreError) -> String {
    match e {
        CoreError::NonFinite { what } => what,
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

fn mismatch(e: CoreError) -> String {
    match e {
        CoreError::DimensionMismatch { what, .. } => what,
        other => panic!("expected DimensionMismatch, got {other:?}"),
    }
}

fn not_pd(e: CoreError) -> (String, usize) {
    match e {
        CoreError::NotPositiveDefinite { what, t } => (what, t),
        other => panic!("expected NotPositiveDefinite, got {other:?}"),
    }
}

#[test]
fn the_valid_q_is_accepted_and_kept_bitwise() {
    let p = parts();
    let q = TrajectoryDistribution::new(p.clone()).expect("valid");
    assert_eq!(q.into_parts(), p);
}

#[test]
fn non_finite_values_name_the_field_and_time_step() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut p = parts();
        p.x_hat[BAD_T][17] = bad;
        assert_eq!(non_finite(refused(p)), format!("x_hat[{BAD_T}]"));
        let mut p = parts();
        p.u_hat[BAD_T][0] = bad;
        assert_eq!(non_finite(refused(p)), format!("u_hat[{BAD_T}]"));
        let mut p = parts();
        p.big_k[BAD_T][(5, 17)] = bad;
        assert_eq!(non_finite(refused(p)), format!("big_k[{BAD_T}]"));
        // Off the diagonal (and so also asymmetric): finiteness is checked first.
        let mut p = parts();
        p.a_cov[BAD_T][(4, 1)] = bad;
        assert_eq!(non_finite(refused(p)), format!("a_cov[{BAD_T}]"));
        let mut p = parts();
        p.s_cov[BAD_T][(9, 9)] = bad;
        assert_eq!(non_finite(refused(p)), format!("s_cov[{BAD_T}]"));
        let mut p = parts();
        p.s_cov[BAD_T][(0, 17)] = bad;
        assert_eq!(non_finite(refused(p)), format!("s_cov[{BAD_T}]"));
    }
}

#[test]
fn wrong_shapes_and_counts_name_the_field() {
    let mut p = parts();
    p.x_hat[BAD_T] = DVector::zeros(N - 1);
    assert_eq!(mismatch(refused(p)), format!("x_hat[{BAD_T}]"));
    let mut p = parts();
    p.u_hat[BAD_T] = DVector::zeros(M + 1);
    assert_eq!(mismatch(refused(p)), format!("u_hat[{BAD_T}]"));
    let mut p = parts();
    p.big_k[BAD_T] = DMatrix::zeros(N, M);
    assert_eq!(mismatch(refused(p)), format!("big_k[{BAD_T}]"));
    let mut p = parts();
    p.a_cov[BAD_T] = DMatrix::identity(M, M - 1);
    assert_eq!(mismatch(refused(p)), format!("a_cov[{BAD_T}]"));
    let mut p = parts();
    p.s_cov[BAD_T] = DMatrix::identity(N - 1, N - 1);
    assert_eq!(mismatch(refused(p)), format!("s_cov[{BAD_T}]"));
    for field in ["u_hat", "big_k", "a_cov", "s_cov"] {
        let mut p = parts();
        match field {
            "u_hat" => drop(p.u_hat.pop()),
            "big_k" => drop(p.big_k.pop()),
            "a_cov" => drop(p.a_cov.pop()),
            _ => drop(p.s_cov.pop()),
        }
        assert_eq!(mismatch(refused(p)), field);
    }
    let mut p = parts();
    p.x_hat.clear();
    assert!(matches!(refused(p), CoreError::Empty { .. }));
}

#[test]
fn a_cov_must_be_symmetric_positive_definite() {
    // Indefinite.
    let mut p = parts();
    p.a_cov[BAD_T][(2, 2)] = -0.1;
    assert_eq!(not_pd(refused(p)), ("a_cov".to_string(), BAD_T));
    // Singular: positive semidefinite is not enough for A_t.
    let mut p = parts();
    let v = DVector::from_fn(M, |a, _| 1.0 + a as f64);
    p.a_cov[BAD_T] = &v * v.transpose();
    assert_eq!(not_pd(refused(p)), ("a_cov".to_string(), BAD_T));
    let mut p = parts();
    p.a_cov[BAD_T] = DMatrix::zeros(M, M);
    assert_eq!(not_pd(refused(p)), ("a_cov".to_string(), BAD_T));
    // Asymmetric beyond the tolerance (1e-8 relative).
    let mut p = parts();
    p.a_cov[BAD_T][(5, 0)] += 1e-6;
    assert_eq!(not_pd(refused(p)), ("a_cov (asymmetric)".to_string(), BAD_T));
    // Asymmetric within it: accepted.
    let mut p = parts();
    p.a_cov[BAD_T][(5, 0)] += 1e-10;
    assert!(TrajectoryDistribution::new(p).is_ok());
    // The last time step is checked too.
    let mut p = parts();
    p.a_cov[T - 1][(0, 0)] = -1.0;
    assert_eq!(not_pd(refused(p)), ("a_cov".to_string(), T - 1));
}

#[test]
fn s_cov_must_be_symmetric_positive_semidefinite() {
    // Indefinite, beyond the 1e-9 relative shift.
    let mut p = parts();
    let mut s = DMatrix::identity(N, N) * 0.1;
    s[(N - 1, N - 1)] = -1e-6;
    p.s_cov[BAD_T] = s;
    assert_eq!(not_pd(refused(p)), ("s_cov".to_string(), BAD_T));
    // Indefinite off the diagonal: [[1, 2], [2, 1]] in the first block.
    let mut p = parts();
    p.s_cov[BAD_T][(1, 0)] = 2.0 * p.s_cov[BAD_T][(0, 0)];
    p.s_cov[BAD_T][(0, 1)] = p.s_cov[BAD_T][(1, 0)];
    assert_eq!(not_pd(refused(p)), ("s_cov".to_string(), BAD_T));
    // Asymmetric.
    let mut p = parts();
    p.s_cov[BAD_T][(0, 17)] += 1e-6;
    assert_eq!(not_pd(refused(p)), ("s_cov (asymmetric)".to_string(), BAD_T));
    // Semidefinite is accepted: zero, rank one, and an eigenvalue of −1e-12 (within the shift).
    let mut p = parts();
    p.s_cov[BAD_T] = DMatrix::zeros(N, N);
    let v = DVector::from_fn(N, |a, _| 0.1 * a as f64 - 0.5);
    p.s_cov[BAD_T + 1] = &v * v.transpose();
    let mut s = DMatrix::identity(N, N) * 0.1;
    s[(3, 3)] = -1e-12;
    p.s_cov[BAD_T + 2] = s;
    assert!(TrajectoryDistribution::new(p).is_ok());
}

#[test]
fn a_cov_is_checked_before_s_cov_at_the_same_step_and_earlier_steps_first() {
    // Both bad at BAD_T: A_t is reported. S_t bad earlier: S_t is reported.
    let mut p = parts();
    p.a_cov[BAD_T][(0, 0)] = -1.0;
    p.s_cov[BAD_T][(0, 0)] = -1.0;
    assert_eq!(not_pd(refused(p)), ("a_cov".to_string(), BAD_T));
    let mut p = parts();
    p.a_cov[BAD_T][(0, 0)] = -1.0;
    p.s_cov[BAD_T - 1][(0, 0)] = -1.0;
    assert_eq!(not_pd(refused(p)), ("s_cov".to_string(), BAD_T - 1));
    // A shape error at a step comes before a definiteness error at the same step.
    let mut p = parts();
    p.a_cov[BAD_T][(0, 0)] = -1.0;
    p.s_cov[BAD_T] = DMatrix::identity(N, N + 1);
    assert_eq!(mismatch(refused(p)), format!("s_cov[{BAD_T}]"));
}

#[test]
fn the_initial_covariance_must_be_symmetric_positive_semidefinite() {
    let mut cov = spd(N, 1e-3);
    cov[(7, 7)] = -1.0;
    let e = InitialState::new(DVector::zeros(N), cov).expect_err("indefinite");
    assert_eq!(not_pd(e), ("initial.cov".to_string(), 0));
    let mut cov = spd(N, 1e-3);
    cov[(7, 2)] += 1e-3;
    let e = InitialState::new(DVector::zeros(N), cov).expect_err("asymmetric");
    assert_eq!(not_pd(e), ("initial.cov (asymmetric)".to_string(), 0));
    let mut mean = DVector::zeros(N);
    mean[4] = f64::NAN;
    let e = InitialState::new(mean, spd(N, 1e-3)).expect_err("NaN mean");
    assert_eq!(non_finite(e), "initial.mean");
    assert!(InitialState::new(DVector::zeros(N), DMatrix::zeros(N, N)).is_ok(), "zero is PSD");
}

/// The time steps are checked in parallel chunks; with several bad steps the error is still
/// the first in time order (and, within a step, in field order), whichever chunk finds its
/// error first.
#[test]
fn of_several_bad_steps_the_earliest_is_reported() {
    let mut p = parts();
    p.x_hat = (0..200).map(|k| DVector::from_element(N, k as f64 * 1e-3)).collect();
    p.u_hat = (0..200).map(|_| DVector::from_element(M, 0.0)).collect();
    p.big_k = (0..200).map(|_| DMatrix::zeros(M, N)).collect();
    p.a_cov = (0..200).map(|_| spd(M, 0.5)).collect();
    p.s_cov = (0..200).map(|_| spd(N, 0.1)).collect();
    for _ in 0..20 {
        let mut q = p.clone();
        q.x_hat[190][0] = f64::NAN;
        q.a_cov[150] = -spd(M, 0.5);
        q.s_cov[70] = -spd(N, 0.1);
        q.s_cov[40] = -spd(N, 0.1);
        q.a_cov[40][(0, 0)] = -1.0;
        // Step 40 holds two bad fields: a_cov is checked before s_cov.
        assert_eq!(not_pd(refused(q.clone())), ("a_cov".to_string(), 40));
        q.a_cov[40] = spd(M, 0.5);
        assert_eq!(not_pd(refused(q.clone())), ("s_cov".to_string(), 40));
        q.s_cov[40] = spd(N, 0.1);
        q.s_cov[70] = spd(N, 0.1);
        q.a_cov[150] = spd(M, 0.5);
        assert_eq!(non_finite(refused(q)), "x_hat[190]");
    }
}

/// The checks report whether each covariance field is symmetric bit for bit: a difference of
/// one part in 10¹² (within the tolerance), or −0.0 mirrored by 0.0, at one step of one field
/// clears that field's flag only.
#[test]
fn exact_symmetry_is_reported_per_field() {
    let exact =
        |p: TrajectoryParts| TrajectoryDistribution::new(p).expect("valid").exact_symmetry();
    let both = exact(parts());
    assert!(both.a_cov && both.s_cov);
    let mut p = parts();
    p.s_cov[BAD_T][(3, 1)] *= 1.0 + 1e-12;
    let s_off = exact(p);
    assert!(s_off.a_cov && !s_off.s_cov);
    let mut p = parts();
    p.a_cov[T - 1][(0, 4)] = 0.0;
    p.a_cov[T - 1][(4, 0)] = -0.0;
    let a_off = exact(p);
    assert!(!a_off.a_cov && a_off.s_cov);
}
