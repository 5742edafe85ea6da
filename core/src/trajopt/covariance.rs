//! The second (covariance) pass of Algorithm 2, lines 12–21.
//!
//! Forward: S_0 = Cov(x_0) and S_{t+1} = f_xu Σ_t f_xuᵀ + F_t with
//! Σ_t = [[S, S Kᵀ], [K S, K S Kᵀ + A]], i.e. S_{t+1} = (f_x + f_u K) S (f_x + f_u K)ᵀ +
//! f_u A f_uᵀ + F_t. Backward, t = T−1 … 0, with Q_xu,xu = ℓ_xu,xu + 2 f_xuᵀ L_S,t+1 f_xu:
//! repeat K_t by Eq. 7 and A_t by Eq. 8 (with M = Σπ + (û − μπ)(û − μπ)ᵀ +
//! (K − μπ_x) S (K − μπ_x)ᵀ) until they stop changing, then L_S,t by Eq. 6. The whole pass
//! repeats until S_t and A_t stop changing.
//!
//! The recursion keeps V_xx = 2 L_S (the Hessian of the value, as in the mean pass). Q_uu is
//! regularized (a damping νI, growing from 0) only where it is not positive definite; V_xx uses the
//! unregularized Q_uu so that it stays the exact derivative of the Lagrangian for the K_t, A_t
//! chosen.

use nalgebra::{DMatrix, DVector};

use crate::error::{CoreError, Result};
use crate::linalg;
use crate::linear_dynamics::LinearDynamics;
use crate::quadratic_cost::QuadraticCost;

use super::eq8::Eq8Solver;
use super::params::TrajOptParams;
use super::policy_terms::PolicyTerms;
use super::q_expansion::QExpansion;

/// What the covariance pass reads: the model at the (new) nominal and the policy terms there.
#[derive(Debug, Clone, Copy)]
pub struct CovarianceInput<'a> {
    /// Dynamics linearized at the nominal (T − 1 transitions, with F_t).
    pub lin: &'a LinearDynamics,
    /// The cost expanded at the nominal.
    pub quad: &'a QuadraticCost,
    /// The nominal actions û_t (for δ = û − μπ in M).
    pub u_hat: &'a [DVector<f64>],
    /// S_0, the covariance of x_0.
    pub initial_cov: &'a DMatrix<f64>,
    /// The policy terms and λ_t; `None` means λ = 0 (maximum entropy: K from LQR,
    /// A_t = Q_uu,t⁻¹).
    pub policy: Option<(&'a PolicyTerms, &'a [f64])>,
}

/// The covariance pass's output: the new K_t, A_t, the S_t they induce, and convergence data.
#[derive(Debug, Clone, PartialEq)]
pub struct CovarianceResult {
    /// K_t (Eq. 7), T of m×n.
    pub big_k: Vec<DMatrix<f64>>,
    /// A_t (Eq. 8), T of m×m SPD.
    pub a_cov: Vec<DMatrix<f64>>,
    /// S_t propagated with the returned K_t and A_t, T of n×n.
    pub s_cov: Vec<DMatrix<f64>>,
    /// Whole passes run.
    pub outer_iterations: usize,
    /// The most K/A iterations any time step used in the last pass.
    pub max_inner_iterations: usize,
    /// The max-abs change of S_t and A_t in the last pass.
    pub last_change: f64,
}

/// Work buffers of the covariance pass, allocated once per pass.
#[derive(Debug, Clone)]
pub struct CovarianceWorkspace {
    q: QExpansion,
    q_reg: DMatrix<f64>,
    p: DMatrix<f64>,
    f_u_t: DMatrix<f64>,
    h: DMatrix<f64>,
    chol: DMatrix<f64>,
    a_inv: DMatrix<f64>,
    r_s_r: DMatrix<f64>,
    stacked_left: DMatrix<f64>,
    stacked_right: DMatrix<f64>,
    m_half: DMatrix<f64>,
    a_new: DMatrix<f64>,
    a_start: DMatrix<f64>,
    a_inv_new: DMatrix<f64>,
    diff: DMatrix<f64>,
    diff_t: DMatrix<f64>,
    diff_s: DMatrix<f64>,
    a_inv_diff: DMatrix<f64>,
    m_mat: DMatrix<f64>,
    k_t: DMatrix<f64>,
    w: DMatrix<f64>,
    delta: DVector<f64>,
    closed: DMatrix<f64>,
    closed_s: DMatrix<f64>,
    closed_t: DMatrix<f64>,
    f_u_a: DMatrix<f64>,
    s_prev: Vec<DMatrix<f64>>,
    eq8: Eq8Solver,
}

impl CovarianceWorkspace {
    /// Buffers for n states, m actions and horizon T.
    pub fn new(n: usize, m: usize, horizon: usize) -> Self {
        let z = DMatrix::zeros;
        Self {
            q: QExpansion::new(n, m),
            q_reg: z(m, m),
            p: z(n, n),
            f_u_t: z(m, n),
            h: z(m, m),
            chol: z(m, m),
            a_inv: z(m, m),
            r_s_r: z(m, m),
            stacked_left: z(n, 2 * m),
            stacked_right: z(2 * m, n),
            m_half: z(m, m),
            a_new: z(m, m),
            a_start: z(m, m),
            a_inv_new: z(m, m),
            diff: z(m, n),
            diff_t: z(n, m),
            diff_s: z(m, n),
            a_inv_diff: z(m, n),
            m_mat: z(m, m),
            k_t: z(n, m),
            w: z(m, n),
            delta: DVector::zeros(m),
            closed: z(n, n),
            closed_s: z(n, n),
            closed_t: z(n, n),
            f_u_a: z(n, m),
            s_prev: vec![z(n, n); horizon],
            eq8: Eq8Solver::for_positive_definite_m(m),
        }
    }
}

/// Runs the whole covariance pass from the starting gains `big_k` and covariances `a_cov`.
/// Shapes must be consistent (checked by the callers).
pub fn covariance_pass(
    input: &CovarianceInput<'_>,
    mut big_k: Vec<DMatrix<f64>>,
    mut a_cov: Vec<DMatrix<f64>>,
    params: &TrajOptParams,
) -> Result<CovarianceResult> {
    let horizon = input.quad.len();
    let (m, n) = big_k[0].shape();
    let mut ws = CovarianceWorkspace::new(n, m, horizon);
    let mut s_cov = vec![DMatrix::zeros(n, n); horizon];
    // Without a policy K_t and A_t do not depend on S_t, so one pass is exact.
    let outer_max = if input.policy.is_some() { params.outer_iterations } else { 1 };
    let mut outer = 0;
    let mut max_inner = 0;
    let mut last_change = f64::INFINITY;
    if input.policy.is_some() {
        // The starting K_t were chosen for the linearization at the old nominal. Where the
        // dynamics change quickly along the trajectory (contacts), the same gains can be
        // unstable in the new model, and S_t propagated with them grows without bound; A_t
        // from Eq. 8 then follows M ⊇ (K − μπ_x) S (K − μπ_x)ᵀ, and a few passes do not
        // recover. Eq. 7 does not depend on S_t, so K_t is first recomputed in the new model with the
        // current A_t, and S_t is propagated from those gains.
        feedback_sweep(input, &mut big_k, &a_cov, params, &mut ws)?;
    }
    while outer < outer_max {
        outer += 1;
        forward_s(input.lin, input.initial_cov, &big_k, &a_cov, &mut s_cov, &mut ws);
        let s_change = if outer == 1 {
            f64::INFINITY
        } else {
            s_cov
                .iter()
                .zip(&ws.s_prev)
                .map(|(a, b)| linalg::max_abs_diff(a, b))
                .fold(0.0, f64::max)
        };
        for (prev, s) in ws.s_prev.iter_mut().zip(&s_cov) {
            prev.copy_from(s);
        }
        let sweep = backward_sweep(input, &s_cov, &mut big_k, &mut a_cov, params, &mut ws)?;
        max_inner = sweep.max_inner;
        last_change = s_change.max(sweep.a_change);
        if last_change <= params.outer_tolerance {
            break;
        }
    }
    forward_s(input.lin, input.initial_cov, &big_k, &a_cov, &mut s_cov, &mut ws);
    Ok(CovarianceResult {
        big_k,
        a_cov,
        s_cov,
        outer_iterations: outer,
        max_inner_iterations: max_inner,
        last_change,
    })
}

/// S_t forward from S_0 with the gains K_t and covariances A_t, into `s_cov`.
pub fn forward_s(
    lin: &LinearDynamics,
    initial_cov: &DMatrix<f64>,
    big_k: &[DMatrix<f64>],
    a_cov: &[DMatrix<f64>],
    s_cov: &mut [DMatrix<f64>],
    ws: &mut CovarianceWorkspace,
) {
    s_cov[0].copy_from(initial_cov);
    for t in 0..s_cov.len() - 1 {
        let (f_x, f_u) = (&lin.f_x()[t], &lin.f_u()[t]);
        ws.closed.copy_from(f_x);
        linalg::gemm_into(1.0, f_u, &big_k[t], 1.0, &mut ws.closed);
        let (done, rest) = s_cov.split_at_mut(t + 1);
        linalg::gemm_into(1.0, &ws.closed, &done[t], 0.0, &mut ws.closed_s);
        ws.closed.transpose_to(&mut ws.closed_t);
        f_u.transpose_to(&mut ws.f_u_t);
        linalg::gemm_into(1.0, f_u, &a_cov[t], 0.0, &mut ws.f_u_a);
        let next = &mut rest[0];
        next.copy_from(&lin.noise()[t]);
        linalg::gemm_into(1.0, &ws.closed_s, &ws.closed_t, 1.0, next);
        linalg::gemm_into(1.0, &ws.f_u_a, &ws.f_u_t, 1.0, next);
        linalg::symmetrize(next);
    }
}

/// Statistics of one backward sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepStats {
    /// The most K/A iterations any time step used.
    pub max_inner: usize,
    /// The max-abs change of any A_t.
    pub a_change: f64,
}

/// One backward sweep: K_t (Eq. 7) and A_t (Eq. 8) iterated at each t, given S_t.
pub fn backward_sweep(
    input: &CovarianceInput<'_>,
    s_cov: &[DMatrix<f64>],
    big_k: &mut [DMatrix<f64>],
    a_cov: &mut [DMatrix<f64>],
    params: &TrajOptParams,
    ws: &mut CovarianceWorkspace,
) -> Result<SweepStats> {
    let horizon = input.quad.len();
    let mut stats = SweepStats { max_inner: 0, a_change: 0.0 };
    ws.q.reset();
    for t in (0..horizon).rev() {
        let (terms, lambda) = prepare_step(ws, input, t, params)?;
        let a_before_change;
        match terms {
            None => {
                // λ = 0: K = −Q_uu⁻¹ Q_ux and A = Q_uu⁻¹ (maximum-entropy LQG).
                big_k[t].copy_from(&ws.q.q_ux);
                linalg::cholesky_solve_in_place(&ws.chol, &mut big_k[t]);
                big_k[t].neg_mut();
                linalg::cholesky_inverse_into(&ws.chol, &mut ws.a_new);
                a_before_change = linalg::max_abs_diff(&ws.a_new, &a_cov[t]);
                a_cov[t].copy_from(&ws.a_new);
                stats.max_inner = stats.max_inner.max(1);
            }
            Some(terms) => {
                ws.a_start.copy_from(&a_cov[t]);
                let used = iterate_k_a(
                    ws,
                    terms,
                    input.u_hat,
                    &s_cov[t],
                    &mut big_k[t],
                    &mut a_cov[t],
                    lambda,
                    t,
                    params,
                )?;
                stats.max_inner = stats.max_inner.max(used);
                a_before_change = linalg::max_abs_diff(&ws.a_start, &a_cov[t]);
            }
        }
        stats.a_change = stats.a_change.max(a_before_change);
        value_update(ws, &big_k[t], terms.map(|p| (p, lambda)), t);
    }
    Ok(stats)
}

/// One backward sweep of Eq. 7 alone: K_t = μπ_x − (Q_uu + λA⁻¹)⁻¹ (Q_ux + Q_uu μπ_x) with
/// the given A_t held fixed (K_t = −Q_uu⁻¹ Q_ux where λ_t = 0). Neither K_t nor V_xx depends on
/// S_t, so this sweep needs no state covariance.
pub fn feedback_sweep(
    input: &CovarianceInput<'_>,
    big_k: &mut [DMatrix<f64>],
    a_cov: &[DMatrix<f64>],
    params: &TrajOptParams,
    ws: &mut CovarianceWorkspace,
) -> Result<()> {
    let horizon = input.quad.len();
    ws.q.reset();
    for t in (0..horizon).rev() {
        let (terms, lambda) = prepare_step(ws, input, t, params)?;
        match terms {
            None => {
                big_k[t].copy_from(&ws.q.q_ux);
                linalg::cholesky_solve_in_place(&ws.chol, &mut big_k[t]);
                big_k[t].neg_mut();
            }
            Some(terms) => {
                invert_a(ws, &a_cov[t], t)?;
                factor_h(ws, lambda, t)?;
                let mu_x = &terms.mu_x[t];
                r_into_diff(ws, mu_x);
                gain_into(ws, mu_x, &mut big_k[t]);
            }
        }
        value_update(ws, &big_k[t], terms.map(|p| (p, lambda)), t);
    }
    Ok(())
}

/// The start of step t of a backward sweep: Q at t from V_xx of t + 1, regularized, and the
/// policy terms with λ_t (`None` where λ_t = 0, which is then plain LQG).
fn prepare_step<'a>(
    ws: &mut CovarianceWorkspace,
    input: &CovarianceInput<'a>,
    t: usize,
    params: &TrajOptParams,
) -> Result<(Option<&'a PolicyTerms>, f64)> {
    ws.q.build_hessian(input.lin, &input.quad.terms()[t], t, input.quad.len());
    regularize(ws, t, params)?;
    let lambda = input.policy.map_or(0.0, |(_, lambda)| lambda[t]);
    Ok((input.policy.map(|(terms, _)| terms).filter(|_| lambda > 0.0), lambda))
}

/// Factors Q_uu + νI with the smallest damping ν of [`TrajOptParams::next_damping`]'s
/// schedule from 0 that makes it SPD.
fn regularize(ws: &mut CovarianceWorkspace, t: usize, params: &TrajOptParams) -> Result<()> {
    let mut damping = 0.0;
    loop {
        ws.q_reg.copy_from(&ws.q.q_uu);
        linalg::add_diagonal(&mut ws.q_reg, damping);
        if linalg::cholesky_into(&ws.q_reg, &mut ws.chol) {
            return ws.eq8.factor(&ws.q_reg, t);
        }
        damping = params
            .next_damping(damping)
            .ok_or(CoreError::IndefiniteQuu { t, mu_max: params.damping_max })?;
    }
}

/// The inner loop of lines 15–18: K by Eq. 7, then A by Eq. 8, until A stops changing.
/// Returns the number of iterations used.
///
/// The loop never forms K: with H = Q_uu + λA⁻¹, Eq. 7 gives
/// D = K − μπ_x = −H⁻¹ (Q_ux − λA⁻¹μπ_x + H μπ_x) = −H⁻¹ R with R = Q_ux + Q_uu μπ_x, which
/// does not depend on A. So D S Dᵀ = H⁻¹ (R S Rᵀ) H⁻¹ with the m×m matrix P = R S Rᵀ formed
/// once per time step, and each iteration works on m×m matrices only. K = μπ_x − H⁻¹R is
/// formed once at the end (from the last H, as in the paper's order K then A), and since K
/// depends on A only through H, A converging means K has converged too.
#[allow(clippy::too_many_arguments)]
fn iterate_k_a(
    ws: &mut CovarianceWorkspace,
    terms: &PolicyTerms,
    u_hat: &[DVector<f64>],
    s: &DMatrix<f64>,
    big_k: &mut DMatrix<f64>,
    a: &mut DMatrix<f64>,
    lambda: f64,
    t: usize,
    params: &TrajOptParams,
) -> Result<usize> {
    invert_a(ws, a, t)?;
    ws.delta.copy_from(&u_hat[t]);
    ws.delta -= &terms.mu[t];
    let mu_x = &terms.mu_x[t];
    // R = Q_ux + Q_uu μπ_x (m×n) and P = R S Rᵀ (m×m).
    r_into_diff(ws, mu_x);
    linalg::gemm_small(1.0, &ws.diff, s, 0.0, &mut ws.diff_s);
    ws.diff.transpose_to(&mut ws.diff_t);
    linalg::gemm_small(1.0, &ws.diff_s, &ws.diff_t, 0.0, &mut ws.r_s_r);
    let mut used = 0;
    for _ in 0..params.k_a_iterations {
        used += 1;
        // Eq. 7 through H = Q_uu + λA⁻¹.
        factor_h(ws, lambda, t)?;
        // M = Σπ + δδᵀ + H⁻¹ P H⁻¹.
        ws.m_half.copy_from(&ws.r_s_r);
        linalg::cholesky_solve_in_place(&ws.chol, &mut ws.m_half);
        ws.m_half.transpose_to(&mut ws.m_mat);
        linalg::cholesky_solve_in_place(&ws.chol, &mut ws.m_mat);
        ws.m_mat += &terms.sigma;
        ws.m_mat.ger(1.0, &ws.delta, &ws.delta, 1.0);
        linalg::symmetrize(&mut ws.m_mat);
        ws.eq8.solve_into(&ws.m_mat, lambda, t, &mut ws.a_new, &mut ws.a_inv_new)?;
        let change = linalg::max_abs_diff(&ws.a_new, a);
        a.copy_from(&ws.a_new);
        ws.a_inv.copy_from(&ws.a_inv_new);
        if change <= params.k_a_tolerance {
            break;
        }
    }
    // K with the last H.
    gain_into(ws, mu_x, big_k);
    Ok(used)
}

/// A⁻¹ into `ws.a_inv` (through its Cholesky factor, in `ws.h`).
fn invert_a(ws: &mut CovarianceWorkspace, a: &DMatrix<f64>, t: usize) -> Result<()> {
    if !linalg::cholesky_into(a, &mut ws.h) {
        return Err(CoreError::NotPositiveDefinite { what: "a_cov".into(), t });
    }
    linalg::cholesky_inverse_into(&ws.h, &mut ws.a_inv);
    Ok(())
}

/// The Cholesky factor of Eq. 7's H = Q_uu + λA⁻¹ into `ws.chol`, from `ws.q_reg` and
/// `ws.a_inv`.
fn factor_h(ws: &mut CovarianceWorkspace, lambda: f64, t: usize) -> Result<()> {
    ws.h.copy_from(&ws.q_reg);
    ws.h.zip_apply(&ws.a_inv, |h, a| *h += lambda * a);
    if !linalg::cholesky_into(&ws.h, &mut ws.chol) {
        return Err(CoreError::NotPositiveDefinite { what: "q_uu + lambda a_inv".into(), t });
    }
    Ok(())
}

/// R = Q_ux + Q_uu μπ_x into `ws.diff`.
fn r_into_diff(ws: &mut CovarianceWorkspace, mu_x: &DMatrix<f64>) {
    ws.diff.copy_from(&ws.q.q_ux);
    linalg::gemm_small(1.0, &ws.q_reg, mu_x, 1.0, &mut ws.diff);
}

/// Eq. 7's gain K = μπ_x − H⁻¹ R, from `ws.chol` (H) and `ws.diff` (R).
fn gain_into(ws: &CovarianceWorkspace, mu_x: &DMatrix<f64>, big_k: &mut DMatrix<f64>) {
    big_k.copy_from(&ws.diff);
    linalg::cholesky_solve_in_place(&ws.chol, big_k);
    big_k.neg_mut();
    *big_k += mu_x;
}

/// V_xx = Q_xx + Kᵀ Q_ux + Q_xu K + Kᵀ Q_uu K + λ Dᵀ A⁻¹ D (= 2 L_S, Eq. 6).
///
/// Written as Q_xx + P + Pᵀ with P = [Kᵀ Dᵀ] [½ Q_uu K + Q_ux; ½ λ A⁻¹ D], a single
/// n×2m×n product.
fn value_update(
    ws: &mut CovarianceWorkspace,
    big_k: &DMatrix<f64>,
    policy: Option<(&PolicyTerms, f64)>,
    t: usize,
) {
    let m = big_k.nrows();
    ws.stacked_left.fill(0.0);
    ws.stacked_right.fill(0.0);
    ws.w.copy_from(&ws.q.q_ux);
    linalg::gemm_small(0.5, &ws.q.q_uu, big_k, 1.0, &mut ws.w);
    big_k.transpose_to(&mut ws.k_t);
    ws.stacked_left.columns_mut(0, m).copy_from(&ws.k_t);
    ws.stacked_right.rows_mut(0, m).copy_from(&ws.w);
    if let Some((terms, lambda)) = policy {
        ws.diff.copy_from(big_k);
        ws.diff -= &terms.mu_x[t];
        ws.diff.transpose_to(&mut ws.diff_t);
        linalg::gemm_small(0.5 * lambda, &ws.a_inv, &ws.diff, 0.0, &mut ws.a_inv_diff);
        ws.stacked_left.columns_mut(m, m).copy_from(&ws.diff_t);
        ws.stacked_right.rows_mut(m, m).copy_from(&ws.a_inv_diff);
    }
    linalg::gemm_into(1.0, &ws.stacked_left, &ws.stacked_right, 0.0, &mut ws.p);
    ws.q.v_xx.copy_from(&ws.q.q_xx);
    linalg::add_with_transpose(&mut ws.q.v_xx, &ws.p);
}
