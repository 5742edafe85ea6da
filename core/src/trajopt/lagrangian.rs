//! The approximate Lagrangian L(q) of Section 3.1, its parts, and its derivatives with respect
//! to A_t, K_t and S_t (Eq. 6).
//!
//! With the nominal (x̂_t, û_t) as the expansion point (so the mean perturbation is zero),
//!
//! L(q) = Σ_t [ℓ_t + ½ tr(Σ_t ℓ_xu,xu,t)] − ½ Σ_t log|A_t| + Σ_t λ_t KL_t, where
//! KL_t = E_q(x_t)[D_KL(π(u|x) ‖ q(u|x))]
//!      = ½ [tr(A_t⁻¹ M_t) − m + log|A_t| − log|Σπ|],
//! M_t = Σπ + (û_t − μπ_t)(û_t − μπ_t)ᵀ + (K_t − μπ_x,t) S_t (K_t − μπ_x,t)ᵀ.
//!
//! Up to constants this is the paper's expression; the constants −m and −log|Σπ| are kept so
//! that KL_t is the real divergence (≥ 0), usable for the dual update of Eq. 2.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::linalg;
use crate::linear_dynamics::LinearDynamics;
use crate::quadratic_cost::QuadraticCost;
use crate::trajectory::TrajectoryDistribution;

use super::policy_terms::PolicyTerms;

/// L(q) and its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LagrangianParts {
    /// Σ_t E_q[ℓ_t] = Σ_t ℓ_t(x̂_t, û_t) + ½ tr(Σ_t ℓ_xu,xu,t) (cost units).
    pub expected_cost: f64,
    /// −½ Σ_t log|A_t|: the negative entropy of q's action noise, up to a constant.
    pub entropy_term: f64,
    /// KL_t per time step (T entries; zeros when there is no policy).
    pub kl: Vec<f64>,
    /// Σ_t λ_t KL_t.
    pub policy_term: f64,
    /// expected_cost + entropy_term + policy_term.
    pub total: f64,
}

/// A_t⁻¹ and log|A_t| for every t, computed once per iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct CovarianceFactors {
    /// A_t⁻¹.
    pub a_inv: Vec<DMatrix<f64>>,
    /// log|A_t|.
    pub log_det_a: Vec<f64>,
}

impl CovarianceFactors {
    /// Factors every A_t; a non-SPD A_t is an error naming t.
    pub fn new(a_cov: &[DMatrix<f64>]) -> Result<Self> {
        let m = a_cov.first().map_or(0, |a| a.nrows());
        let mut l = DMatrix::zeros(m, m);
        let mut a_inv = Vec::with_capacity(a_cov.len());
        let mut log_det_a = Vec::with_capacity(a_cov.len());
        for (t, a) in a_cov.iter().enumerate() {
            if !linalg::cholesky_into(a, &mut l) {
                return Err(CoreError::NotPositiveDefinite { what: "a_cov".into(), t });
            }
            let mut inv = DMatrix::zeros(m, m);
            linalg::cholesky_inverse_into(&l, &mut inv);
            a_inv.push(inv);
            log_det_a.push(linalg::cholesky_log_det(&l));
        }
        Ok(Self { a_inv, log_det_a })
    }
}

/// KL_t = ½ [tr(A⁻¹ M) − m + log|A| − log|Σπ|] for one time step.
pub fn kl_step(
    u_hat: &DVector<f64>,
    big_k: &DMatrix<f64>,
    s: &DMatrix<f64>,
    a_inv: &DMatrix<f64>,
    log_det_a: f64,
    terms: &PolicyTerms,
    t: usize,
) -> f64 {
    let m = u_hat.len();
    let delta = u_hat - &terms.mu[t];
    let diff = big_k - &terms.mu_x[t];
    let big_m = &terms.sigma + &delta * delta.transpose() + &diff * s * diff.transpose();
    0.5 * (linalg::trace_of_product(a_inv, &big_m) - m as f64 + log_det_a - terms.log_det_sigma)
}

/// Computes L(q) with the cost expanded at q's nominal (`quad`) and the policy terms at q's
/// nominal; without a policy the KL parts are zero and `lambda` is ignored.
pub fn lagrangian(
    q: &TrajectoryDistribution,
    quad: &QuadraticCost,
    terms: Option<&PolicyTerms>,
    lambda: &[f64],
) -> Result<LagrangianParts> {
    let factors = CovarianceFactors::new(q.a_cov())?;
    Ok(lagrangian_with(q, quad, terms, lambda, &factors))
}

/// [`lagrangian`] with precomputed A_t factors.
pub fn lagrangian_with(
    q: &TrajectoryDistribution,
    quad: &QuadraticCost,
    terms: Option<&PolicyTerms>,
    lambda: &[f64],
    factors: &CovarianceFactors,
) -> LagrangianParts {
    let horizon = q.horizon();
    let mut expected_cost = 0.0;
    let mut entropy_term = 0.0;
    let mut kl = vec![0.0; horizon];
    let mut policy_term = 0.0;
    for t in 0..horizon {
        let l = &quad.terms()[t];
        let (big_k, s, a) = (&q.big_k()[t], &q.s_cov()[t], &q.a_cov()[t]);
        // tr(Σ ℓ'') = tr(S l_xx) + 2 tr(l_ux S Kᵀ) + tr((K S Kᵀ + A) l_uu).
        let ks = big_k * s;
        let kskt = &ks * big_k.transpose();
        let trace = linalg::trace_of_product(s, &l.l_xx)
            + 2.0 * l.l_ux.dot(&ks)
            + kskt.dot(&l.l_uu)
            + a.dot(&l.l_uu);
        expected_cost += l.l + 0.5 * trace;
        entropy_term -= 0.5 * factors.log_det_a[t];
        if let Some(terms) = terms {
            kl[t] =
                kl_step(&q.u_hat()[t], big_k, s, &factors.a_inv[t], factors.log_det_a[t], terms, t);
            policy_term += lambda[t] * kl[t];
        }
    }
    LagrangianParts {
        expected_cost,
        entropy_term,
        kl,
        policy_term,
        total: expected_cost + entropy_term + policy_term,
    }
}

/// ∂L/∂A_t, ∂L/∂K_t and ∂L/∂S_t of Eq. 6 at one time step.
#[derive(Debug, Clone, PartialEq)]
pub struct CovarianceGradients {
    /// L_A = ½ Q_uu + (λ − 1)/2 A⁻¹ − λ/2 A⁻¹ M A⁻¹ (m×m, symmetric).
    pub l_a: DMatrix<f64>,
    /// L_K = Q_uu K S + Q_ux S + λ A⁻¹ (K − μπ_x) S (m×n).
    pub l_k: DMatrix<f64>,
    /// L_S = ½ [Q_xx + Kᵀ Q_ux + Q_xu K + Kᵀ Q_uu K + λ (K − μπ_x)ᵀ A⁻¹ (K − μπ_x)] (n×n).
    pub l_s: DMatrix<f64>,
}

/// The Eq. 6 derivatives of L(q) at every t, holding the other time steps' K and A fixed, for
/// the linear-Gaussian model `lin` (Q_xu,xu = ℓ_xu,xu + 2 f_xuᵀ L_S,t+1 f_xu carries the effect
/// of A_t, K_t and S_t on later steps).
pub fn gradients(
    q: &TrajectoryDistribution,
    lin: &LinearDynamics,
    quad: &QuadraticCost,
    terms: Option<&PolicyTerms>,
    lambda: &[f64],
) -> Result<Vec<CovarianceGradients>> {
    let factors = CovarianceFactors::new(q.a_cov())?;
    let (n, m, horizon) = (q.state_dim(), q.action_dim(), q.horizon());
    let mut out = Vec::with_capacity(horizon);
    let mut l_s_next = DMatrix::zeros(n, n);
    for t in (0..horizon).rev() {
        let l = &quad.terms()[t];
        let (mut q_xx, mut q_ux, mut q_uu) = (l.l_xx.clone(), l.l_ux.clone(), l.l_uu.clone());
        if t + 1 < horizon {
            let (f_x, f_u) = (&lin.f_x()[t], &lin.f_u()[t]);
            let v = &l_s_next * 2.0;
            q_xx += f_x.transpose() * &v * f_x;
            q_ux += f_u.transpose() * &v * f_x;
            q_uu += f_u.transpose() * &v * f_u;
        }
        let (big_k, s, a_inv) = (&q.big_k()[t], &q.s_cov()[t], &factors.a_inv[t]);
        let lam = if terms.is_some() { lambda[t] } else { 0.0 };
        let (mu_x, big_m) = match terms {
            Some(terms) => {
                let delta = &q.u_hat()[t] - &terms.mu[t];
                let diff = big_k - &terms.mu_x[t];
                (
                    terms.mu_x[t].clone(),
                    &terms.sigma + &delta * delta.transpose() + &diff * s * diff.transpose(),
                )
            }
            None => (DMatrix::zeros(m, n), DMatrix::zeros(m, m)),
        };
        let diff = big_k - &mu_x;
        let l_a = &q_uu * 0.5 + a_inv * (0.5 * (lam - 1.0)) - a_inv * &big_m * a_inv * (0.5 * lam);
        let l_k = &q_uu * big_k * s + &q_ux * s + a_inv * &diff * s * lam;
        let mut l_s = (&q_xx
            + big_k.transpose() * &q_ux
            + q_ux.transpose() * big_k
            + big_k.transpose() * &q_uu * big_k
            + diff.transpose() * a_inv * &diff * lam)
            * 0.5;
        linalg::symmetrize(&mut l_s);
        l_s_next.copy_from(&l_s);
        out.push(CovarianceGradients { l_a, l_k, l_s });
    }
    out.reverse();
    Ok(out)
}
