//! KL divergences between the policy and a trajectory distribution (the constraint of Eq. 1).
//!
//! The dual step (Eq. 2) needs, per time step, D_KL,t = E_{q(x_t)}[KL(π(u|x) ‖ q(u|x))] with
//! π(u|x) = N(μπ(x), Σπ) and q(u|x) = N(û_t + K_t (x − x̂_t), A_t). Both covariances are constant
//! in x, so per sample only the mean term changes:
//!
//!   KL = ½ [tr(A_t⁻¹ Σπ) − m + log|A_t| − log|Σπ|] + ½ (μπ(x) − μq(x))ᵀ A_t⁻¹ (μπ(x) − μq(x)).
//!
//! The expectation is the average over samples x ~ q(x_t).

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use rayon::prelude::*;

use crate::check;
use crate::error::{CoreError, Result};
use crate::policy_linearization::PolicyLinearization;
use crate::trajectory::TrajectoryDistribution;

/// The analytic KL(p ‖ q) between N(mean_p, cov_p) and N(mean_q, cov_q), in nats:
/// ½ [tr(Σq⁻¹ Σp) + (μq − μp)ᵀ Σq⁻¹ (μq − μp) − k + log|Σq| − log|Σp|].
///
/// Both covariances must be symmetric positive definite (errors report `t = 0`).
pub fn gaussian_kl(
    mean_p: &DVector<f64>,
    cov_p: &DMatrix<f64>,
    mean_q: &DVector<f64>,
    cov_q: &DMatrix<f64>,
) -> Result<f64> {
    let k = mean_p.len();
    check::vector(|| "kl mean_p".into(), mean_p, k)?;
    check::vector(|| "kl mean_q".into(), mean_q, k)?;
    let parts = CovTerms::new(cov_p, cov_q, "kl cov_p", "kl cov_q", 0)?;
    Ok(parts.constant + 0.5 * parts.mahalanobis(&(mean_q - mean_p)))
}

/// The sample estimate of E_{q(x_t)}[KL(π(u|x) ‖ q(u|x))] at time step `t`, averaging the
/// exact conditional KL over `states`: n × N, whose column i is sample i of q(x_t) (a full
/// state), the layout of a job's samples.
pub fn policy_kl(
    policy: &dyn PolicyLinearization,
    q: &TrajectoryDistribution,
    t: usize,
    states: &DMatrix<f64>,
) -> Result<f64> {
    let (n, m) = (q.state_dim(), q.action_dim());
    if policy.state_dim() != n || policy.action_dim() != m {
        return Err(CoreError::DimensionMismatch {
            what: "policy for the KL estimate".into(),
            expected: format!("{n} states, {m} actions"),
            got: format!("{} states, {} actions", policy.state_dim(), policy.action_dim()),
        });
    }
    if t >= q.horizon() {
        return Err(CoreError::InvalidParameter {
            name: "kl time step".into(),
            reason: format!("t = {t} is beyond the horizon {}", q.horizon()),
        });
    }
    if states.ncols() == 0 {
        return Err(CoreError::Empty { what: format!("KL samples at t = {t}") });
    }
    if states.nrows() != n {
        return Err(CoreError::DimensionMismatch {
            what: format!("KL samples at t = {t}"),
            expected: format!("{n} states per sample"),
            got: format!("{} states per sample", states.nrows()),
        });
    }
    let sigma_pi = policy.covariance();
    check::matrix(|| "policy covariance".into(), &sigma_pi, m, m)?;
    let parts = CovTerms::new(&sigma_pi, &q.a_cov()[t], "policy covariance", "a_cov", t)?;
    let mut total = 0.0;
    let mut x = DVector::zeros(n);
    for (i, column) in states.column_iter().enumerate() {
        x.copy_from(&column);
        check::finite(|| format!("KL sample {i} at t = {t}"), x.as_slice())?;
        let diff = policy.mean(&x) - q.action_mean(t, &x);
        total += parts.constant + 0.5 * parts.mahalanobis(&diff);
    }
    let kl = total / states.ncols() as f64;
    if !kl.is_finite() {
        return Err(CoreError::NonFinite { what: format!("KL estimate at t = {t}") });
    }
    Ok(kl)
}

/// [`policy_kl`] at every time step: `states[t]` are the samples of q(x_t), T sets in all.
/// Time steps run in parallel; each is computed alone, so the result is thread-count free.
pub fn policy_kl_all(
    policy: &dyn PolicyLinearization,
    q: &TrajectoryDistribution,
    states: &[DMatrix<f64>],
) -> Result<Vec<f64>> {
    check::count("KL sample sets", states, q.horizon())?;
    states.par_iter().enumerate().map(|(t, s)| policy_kl(policy, q, t, s)).collect()
}

/// The parts of KL(p ‖ q) that depend only on the two covariances.
struct CovTerms {
    /// ½ [tr(Σq⁻¹ Σp) − k + log|Σq| − log|Σp|].
    constant: f64,
    chol_q: Cholesky<f64, Dyn>,
}

impl CovTerms {
    fn new(
        cov_p: &DMatrix<f64>,
        cov_q: &DMatrix<f64>,
        what_p: &str,
        what_q: &str,
        t: usize,
    ) -> Result<Self> {
        let k = cov_q.nrows();
        check::matrix(|| what_p.into(), cov_p, k, k)?;
        check::matrix(|| what_q.into(), cov_q, k, k)?;
        check::spd(what_p, t, cov_p)?;
        check::spd(what_q, t, cov_q)?;
        let not_pd = |what: &str| CoreError::NotPositiveDefinite { what: what.into(), t };
        let chol_p = cov_p.clone().cholesky().ok_or_else(|| not_pd(what_p))?;
        let chol_q = cov_q.clone().cholesky().ok_or_else(|| not_pd(what_q))?;
        let log_det = |c: &Cholesky<f64, Dyn>| 2.0 * c.l_dirty().diagonal().map(f64::ln).sum();
        // tr(Σq⁻¹ Σp) = ‖L_q⁻¹ L_p‖_F².
        let lq_inv_lp =
            chol_q.l().solve_lower_triangular(&chol_p.l()).ok_or_else(|| not_pd(what_q))?;
        let trace = lq_inv_lp.norm_squared();
        let constant = 0.5 * (trace - k as f64 + log_det(&chol_q) - log_det(&chol_p));
        Ok(Self { constant, chol_q })
    }

    /// dᵀ Σq⁻¹ d.
    fn mahalanobis(&self, d: &DVector<f64>) -> f64 {
        let l = self.chol_q.l_dirty();
        let mut y = d.clone();
        // Forward substitution on the lower factor only (l_dirty's upper part is garbage).
        let k = y.len();
        for i in 0..k {
            let mut s = y[i];
            for j in 0..i {
                s -= l[(i, j)] * y[j];
            }
            y[i] = s / l[(i, i)];
        }
        y.norm_squared()
    }
}
