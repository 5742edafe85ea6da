//! KL divergences: the analytic Gaussian formula on hand-computed cases, and the sample
//! estimate E_{q(x_t)} KL(π(u|x) ‖ q(u|x)) converging to the analytic value.

use cgps_core::kl::{gaussian_kl, policy_kl, policy_kl_all};
use cgps_core::rng::{StreamPurpose, stream};
use cgps_core::{
    CoreError, InitialState, LinearGaussianPolicy, PolicyLinearization, TrajectoryDistribution,
    TrajectoryParts,
};
use nalgebra::{DMatrix, DVector, dvector};
use rand_distr::{Distribution, StandardNormal};

#[test]
fn gaussian_kl_matches_hand_computed_values() {
    // KL(N(1, 4) ‖ N(0, 1)) = ½ (4 + 1 − 1 + ln(1/4)) = 2 − ln 2.
    let kl = gaussian_kl(
        &dvector![1.0],
        &DMatrix::from_element(1, 1, 4.0),
        &dvector![0.0],
        &DMatrix::identity(1, 1),
    )
    .expect("kl");
    assert!((kl - (2.0 - 2f64.ln())).abs() < 1e-15, "{kl}");
    // The reverse direction differs: ½ (1/4 + 1/4 − 1 + ln 4).
    let rev = gaussian_kl(
        &dvector![0.0],
        &DMatrix::identity(1, 1),
        &dvector![1.0],
        &DMatrix::from_element(1, 1, 4.0),
    )
    .expect("kl");
    assert!((rev - 0.5 * (0.5 - 1.0 + 4f64.ln())).abs() < 1e-15, "{rev}");
    // Independent dimensions add.
    let cov_p = DMatrix::from_diagonal(&dvector![4.0, 0.5]);
    let cov_q = DMatrix::from_diagonal(&dvector![1.0, 2.0]);
    let two = gaussian_kl(&dvector![1.0, 3.0], &cov_p, &dvector![0.0, 2.0], &cov_q).expect("kl");
    let second = 0.5 * (0.25 + 0.5 - 1.0 + 4f64.ln());
    assert!((two - (2.0 - 2f64.ln()) - second).abs() < 1e-14);
    // Zero for identical distributions (correlated covariance).
    let cov = DMatrix::from_row_slice(2, 2, &[2.0, 0.7, 0.7, 1.0]);
    let same = gaussian_kl(&dvector![0.3, -1.0], &cov, &dvector![0.3, -1.0], &cov).expect("kl");
    assert!(same.abs() < 1e-15);
    let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert!(matches!(
        gaussian_kl(&dvector![0.0, 0.0], &not_pd, &dvector![0.0, 0.0], &cov),
        Err(CoreError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        gaussian_kl(&dvector![0.0], &cov, &dvector![0.0, 0.0], &cov),
        Err(CoreError::DimensionMismatch { .. })
    ));
}

const N: usize = 3;
const M: usize = 2;

fn trajectory() -> TrajectoryDistribution {
    let x_hat = vec![dvector![0.5, -1.0, 2.0], dvector![1.0, 0.0, -0.5]];
    let s = DMatrix::from_row_slice(N, N, &[0.8, 0.2, -0.1, 0.2, 0.5, 0.05, -0.1, 0.05, 0.3]);
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat: x_hat.clone(),
        u_hat: vec![dvector![0.3, -0.2], dvector![1.0, 0.5]],
        big_k: vec![
            DMatrix::from_row_slice(M, N, &[0.5, -0.2, 0.1, 0.0, 0.3, -0.4]),
            DMatrix::from_row_slice(M, N, &[-0.1, 0.2, 0.6, 0.4, 0.0, 0.2]),
        ],
        a_cov: vec![
            DMatrix::from_row_slice(M, M, &[0.4, 0.1, 0.1, 0.3]),
            DMatrix::from_row_slice(M, M, &[0.2, -0.05, -0.05, 0.6]),
        ],
        s_cov: vec![s.clone(), s.clone() * 1.5],
        initial: InitialState::new(x_hat[0].clone(), s).expect("initial"),
    })
    .expect("q")
}

fn policy() -> LinearGaussianPolicy {
    LinearGaussianPolicy::new(
        DMatrix::from_row_slice(M, N, &[0.2, 0.1, 0.3, -0.3, 0.5, 0.0]),
        dvector![0.1, 0.4],
        DMatrix::from_row_slice(M, M, &[0.3, 0.05, 0.05, 0.2]),
    )
    .expect("policy")
}

/// E_{q(x_t)} KL(π(u|x) ‖ q(u|x)) exactly: the KL of the joints q(x_t)π(u|x) and q(x_t, u),
/// which have the same x marginal (chain rule of the KL).
fn analytic(pi: &LinearGaussianPolicy, q: &TrajectoryDistribution, t: usize) -> f64 {
    let (x_hat, s) = (&q.x_hat()[t], &q.s_cov()[t]);
    let joint = |gain: &DMatrix<f64>, mean_u: DVector<f64>, cov_u: &DMatrix<f64>| {
        let mut mean = DVector::zeros(N + M);
        mean.rows_mut(0, N).copy_from(x_hat);
        mean.rows_mut(N, M).copy_from(&mean_u);
        let mut cov = DMatrix::zeros(N + M, N + M);
        cov.view_mut((0, 0), (N, N)).copy_from(s);
        cov.view_mut((N, 0), (M, N)).copy_from(&(gain * s));
        cov.view_mut((0, N), (N, M)).copy_from(&(s * gain.transpose()));
        cov.view_mut((N, N), (M, M)).copy_from(&(gain * s * gain.transpose() + cov_u));
        (mean, cov)
    };
    let (mp, cp) = joint(pi.gain(), pi.gain() * x_hat + pi.offset(), &pi.covariance());
    let (mq, cq) = joint(&q.big_k()[t], q.u_hat()[t].clone(), &q.a_cov()[t]);
    gaussian_kl(&mp, &cp, &mq, &cq).expect("joint kl")
}

/// `count` samples of q(x_t), one per column.
fn samples(q: &TrajectoryDistribution, t: usize, count: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = stream(seed, 0, t as u64, StreamPurpose::TrajectorySamples);
    let l = q.s_cov()[t].clone().cholesky().expect("S spd").l();
    let columns: Vec<DVector<f64>> = (0..count)
        .map(|_| {
            let z = DVector::from_fn(N, |_, _| StandardNormal.sample(&mut rng));
            &q.x_hat()[t] + &l * z
        })
        .collect();
    DMatrix::from_columns(&columns)
}

#[test]
fn sample_estimate_converges_to_the_analytic_kl() {
    let (q, pi) = (trajectory(), policy());
    for t in 0..2 {
        let exact = analytic(&pi, &q, t);
        assert!(exact > 0.1, "a case with a real mismatch: {exact}");
        let err = |count| {
            (policy_kl(&pi, &q, t, &samples(&q, t, count, 1)).expect("kl") - exact).abs() / exact
        };
        let (coarse, fine) = (err(100), err(200_000));
        assert!(fine < 5e-3, "t = {t}: relative error {fine} with 200k samples");
        assert!(fine < coarse, "t = {t}: {fine} vs {coarse}");
    }
    // All time steps at once give the same numbers.
    let sets: Vec<_> = (0..2).map(|t| samples(&q, t, 1000, 2)).collect();
    let all = policy_kl_all(&pi, &q, &sets).expect("kl");
    for t in 0..2 {
        assert_eq!(all[t], policy_kl(&pi, &q, t, &sets[t]).expect("kl"));
    }
}

#[test]
fn kl_of_a_policy_equal_to_q_is_zero_at_every_state() {
    let q = trajectory();
    let t = 1;
    // π(u|x) = q(u|x): gain K_t, offset û_t − K_t x̂_t, covariance A_t.
    let pi = LinearGaussianPolicy::new(
        q.big_k()[t].clone(),
        &q.u_hat()[t] - &q.big_k()[t] * &q.x_hat()[t],
        q.a_cov()[t].clone(),
    )
    .expect("policy");
    let kl = policy_kl(&pi, &q, t, &samples(&q, t, 50, 3)).expect("kl");
    assert!(kl.abs() < 1e-13, "{kl}");
}

#[test]
fn kl_estimates_reject_bad_input() {
    let (q, pi) = (trajectory(), policy());
    assert!(matches!(policy_kl(&pi, &q, 0, &DMatrix::zeros(N, 0)), Err(CoreError::Empty { .. })));
    assert!(matches!(
        policy_kl(&pi, &q, 2, &samples(&q, 0, 3, 4)),
        Err(CoreError::InvalidParameter { .. })
    ));
    let short = DMatrix::from_columns(&[dvector![1.0, 2.0]]);
    assert!(matches!(policy_kl(&pi, &q, 0, &short), Err(CoreError::DimensionMismatch { .. })));
    let nan = DMatrix::from_columns(&[dvector![1.0, f64::NAN, 0.0]]);
    assert!(matches!(policy_kl(&pi, &q, 0, &nan), Err(CoreError::NonFinite { .. })));
    let wide =
        LinearGaussianPolicy::new(DMatrix::zeros(M, 4), DVector::zeros(M), DMatrix::identity(M, M))
            .expect("policy");
    assert!(matches!(
        policy_kl(&wide, &q, 0, &samples(&q, 0, 3, 5)),
        Err(CoreError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        policy_kl_all(&pi, &q, &[samples(&q, 0, 3, 6)]),
        Err(CoreError::DimensionMismatch { .. })
    ));
}
