//! The first (mean) backward pass of Algorithm 2, Eq. 3–5, in perturbation coordinates.
//!
//! With δx = x − x̂_t and δu = u − û_t, the pass minimizes the quadratic model
//! Q(δx, δu) + (λ_t/2)(δu − δμ_t − μπ_x,t δx)ᵀ A_t⁻¹ (δu − δμ_t − μπ_x,t δx), where
//! δμ_t = μπ(x̂_t) − û_t is the policy's mean relative to the nominal action (the paper writes
//! μπ(x̂_t) because it takes û = 0). The minimizer is δu = k_t + K_t δx with
//!
//! - H = Q_uu + λ A⁻¹ (+ ν I, Levenberg–Marquardt)
//! - k_t = −H⁻¹ (Q_u − λ A⁻¹ δμ_t)                                            (Eq. 3)
//! - K_t = −H⁻¹ (Q_ux − λ A⁻¹ μπ_x,t)                                          (Eq. 4)
//! - L_x = Q_x + Kᵀ Q_u + Kᵀ Q_uu k + Q_xu k + λ (K − μπ_x)ᵀ A⁻¹ (k − δμ)      (Eq. 5)
//! - L_xx = Q_xx + Kᵀ Q_ux + Q_xu K + Kᵀ Q_uu K + λ (K − μπ_x)ᵀ A⁻¹ (K − μπ_x)  (Eq. 5)
//!
//! Q is built from the expansion at the nominal and L_x,t+1, L_xx,t+1. The nominal need not
//! be dynamics-consistent: the defect d_t = f(x̂_t, û_t) − x̂_{t+1} enters Q_x and Q_u through
//! L_x,t+1 + L_xx,t+1 d_t. With λ = 0 this is the iLQG/DDP backward pass.
//!
//! Every buffer is allocated once per pass ([`MeanPassWorkspace`]), never per time step.

use nalgebra::{DMatrix, DVector};

use crate::linalg;
use crate::linear_dynamics::LinearDynamics;
use crate::quadratic_cost::QuadraticCost;

use super::q_expansion::QExpansion;

/// The policy terms of the mean pass at every time step: λ_t, A_t⁻¹, μπ_t (the policy mean to
/// compare with û_t, absolute) and μπ_x,t.
#[derive(Debug, Clone, Copy)]
pub struct PolicyPull<'a> {
    /// λ_t ≥ 0, T entries.
    pub lambda: &'a [f64],
    /// A_t⁻¹, T of m×m.
    pub a_inv: &'a [DMatrix<f64>],
    /// μπ at x̂_t (or its Monte-Carlo counterpart), T of length m.
    pub mu: &'a [DVector<f64>],
    /// μπ_x at x̂_t (or its Monte-Carlo average), T of m×n.
    pub mu_x: &'a [DMatrix<f64>],
}

/// The result of a mean pass: the step δu_t = k_t + K_t δx_t and the predicted change of the
/// objective for a step α: `alpha * dv[0] + alpha² * dv[1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanPass {
    /// Feedforward k_t, T of length m (Eq. 3).
    pub k: Vec<DVector<f64>>,
    /// Feedback K_t, T of m×n (Eq. 4).
    pub big_k: Vec<DMatrix<f64>>,
    /// Σ_t k_tᵀ g_t and Σ_t ½ k_tᵀ (Q_uu + λA⁻¹) k_t, with g_t = Q_u − λ A⁻¹ δμ.
    pub dv: [f64; 2],
}

/// The pass failed because H was not positive definite at time step `t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotPositiveDefiniteAt {
    /// The time step.
    pub t: usize,
}

/// Work buffers of one mean pass, sized for n states and m actions.
#[derive(Debug, Clone)]
pub struct MeanPassWorkspace {
    q: QExpansion,
    q_ux_t: DMatrix<f64>,
    p: DMatrix<f64>,
    h: DMatrix<f64>,
    chol: DMatrix<f64>,
    g: DMatrix<f64>,
    g_u: DVector<f64>,
    k_t: DMatrix<f64>,
    w: DMatrix<f64>,
    w_u: DVector<f64>,
    diff: DMatrix<f64>,
    diff_t: DMatrix<f64>,
    a_inv_diff: DMatrix<f64>,
    mu_gap: DVector<f64>,
    a_inv_gap: DVector<f64>,
}

impl MeanPassWorkspace {
    /// Buffers for n states and m actions.
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            q: QExpansion::new(n, m),
            q_ux_t: DMatrix::zeros(n, m),
            p: DMatrix::zeros(n, n),
            h: DMatrix::zeros(m, m),
            chol: DMatrix::zeros(m, m),
            g: DMatrix::zeros(m, n),
            g_u: DVector::zeros(m),
            k_t: DMatrix::zeros(n, m),
            w: DMatrix::zeros(m, n),
            w_u: DVector::zeros(m),
            diff: DMatrix::zeros(m, n),
            diff_t: DMatrix::zeros(n, m),
            a_inv_diff: DMatrix::zeros(m, n),
            mu_gap: DVector::zeros(m),
            a_inv_gap: DVector::zeros(m),
        }
    }
}

/// Runs the mean backward pass with the Levenberg–Marquardt damping ν = `damping` (added to the
/// diagonal of H). Shapes must already be consistent (checked by the callers); `x_hat`, `u_hat`
/// are the nominal the expansions were taken at.
pub fn mean_pass(
    lin: &LinearDynamics,
    quad: &QuadraticCost,
    x_hat: &[DVector<f64>],
    u_hat: &[DVector<f64>],
    pull: Option<&PolicyPull<'_>>,
    damping: f64,
    ws: &mut MeanPassWorkspace,
) -> Result<MeanPass, NotPositiveDefiniteAt> {
    let horizon = quad.len();
    let (n, m) = (x_hat[0].len(), u_hat[0].len());
    let mut out = MeanPass {
        k: vec![DVector::zeros(m); horizon],
        big_k: vec![DMatrix::zeros(m, n); horizon],
        dv: [0.0, 0.0],
    };
    ws.q.reset();
    for t in (0..horizon).rev() {
        let l = &quad.terms()[t];
        ws.q.build(lin, l, x_hat, u_hat, t);
        // H and the gradients g = Q_ux − λA⁻¹μπ_x, g_u = Q_u − λA⁻¹δμ.
        ws.h.copy_from(&ws.q.q_uu);
        linalg::add_diagonal(&mut ws.h, damping);
        ws.g.copy_from(&ws.q.q_ux);
        ws.g_u.copy_from(&ws.q.q_u);
        let lambda = pull.map_or(0.0, |p| p.lambda[t]);
        if let Some(p) = pull.filter(|_| lambda > 0.0) {
            ws.h.zip_apply(&p.a_inv[t], |h, a| *h += lambda * a);
            linalg::gemm_small(-lambda, &p.a_inv[t], &p.mu_x[t], 1.0, &mut ws.g);
            ws.mu_gap.copy_from(&p.mu[t]);
            ws.mu_gap -= &u_hat[t];
            ws.g_u.gemv(-lambda, &p.a_inv[t], &ws.mu_gap, 1.0);
        }
        if !linalg::cholesky_into(&ws.h, &mut ws.chol) {
            return Err(NotPositiveDefiniteAt { t });
        }
        let big_k = &mut out.big_k[t];
        big_k.copy_from(&ws.g);
        linalg::cholesky_solve_in_place(&ws.chol, big_k);
        big_k.neg_mut();
        let k = &mut out.k[t];
        k.copy_from(&ws.g_u);
        linalg::cholesky_solve_vec_in_place(&ws.chol, k);
        k.neg_mut();
        out.dv[0] += k.dot(&ws.g_u);
        ws.w_u.gemv(1.0, &ws.h, k, 0.0);
        out.dv[1] += 0.5 * k.dot(&ws.w_u);
        value_update(ws, big_k, k, pull.filter(|_| lambda > 0.0), lambda, u_hat, t);
    }
    Ok(out)
}

/// L_x and L_xx of Eq. 5 for the gains (k, K), written into (v_x, v_xx).
fn value_update(
    ws: &mut MeanPassWorkspace,
    big_k: &DMatrix<f64>,
    k: &DVector<f64>,
    pull: Option<&PolicyPull<'_>>,
    lambda: f64,
    u_hat: &[DVector<f64>],
    t: usize,
) {
    // With W = ½ Q_uu K + Q_ux and P = Kᵀ W: Kᵀ Q_uu K + Kᵀ Q_ux + Q_xu K = P + Pᵀ, one
    // n×m×n product instead of two.
    ws.w.copy_from(&ws.q.q_ux);
    linalg::gemm_small(0.5, &ws.q.q_uu, big_k, 1.0, &mut ws.w);
    ws.w_u.copy_from(&ws.q.q_u);
    ws.w_u.gemv(1.0, &ws.q.q_uu, k, 1.0);
    big_k.transpose_to(&mut ws.k_t);
    ws.q.q_ux.transpose_to(&mut ws.q_ux_t);
    ws.q.v_x.copy_from(&ws.q.q_x);
    ws.q.v_x.gemv(1.0, &ws.k_t, &ws.w_u, 1.0);
    ws.q.v_x.gemv(1.0, &ws.q_ux_t, k, 1.0);
    linalg::gemm_into(1.0, &ws.k_t, &ws.w, 0.0, &mut ws.p);
    ws.q.v_xx.copy_from(&ws.q.q_xx);
    linalg::add_with_transpose(&mut ws.q.v_xx, &ws.p);
    if let Some(p) = pull {
        // λ Dᵀ A⁻¹ D and λ Dᵀ A⁻¹ (k − δμ), D = K − μπ_x.
        ws.diff.copy_from(big_k);
        ws.diff -= &p.mu_x[t];
        ws.diff.transpose_to(&mut ws.diff_t);
        linalg::gemm_small(1.0, &p.a_inv[t], &ws.diff, 0.0, &mut ws.a_inv_diff);
        linalg::gemm_into(lambda, &ws.diff_t, &ws.a_inv_diff, 1.0, &mut ws.q.v_xx);
        // k − δμ = k − (μπ − û).
        ws.mu_gap.copy_from(k);
        ws.mu_gap -= &p.mu[t];
        ws.mu_gap += &u_hat[t];
        ws.a_inv_gap.gemv(1.0, &p.a_inv[t], &ws.mu_gap, 0.0);
        ws.q.v_x.gemv(lambda, &ws.diff_t, &ws.a_inv_gap, 1.0);
    }
    linalg::symmetrize(&mut ws.q.v_xx);
}
