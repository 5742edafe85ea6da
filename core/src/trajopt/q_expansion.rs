//! Q_t, the second-order model of the value of taking u at x in time step t, built from the
//! cost's expansion ℓ_t and the value V of t + 1 through the linearized dynamics
//! x_{t+1} = f_x x + f_u u + f_c:
//!
//! - Q_xx = ℓ_xx + f_xᵀ V_xx f_x,  Q_ux = ℓ_ux + f_uᵀ V_xx f_x,  Q_uu = ℓ_uu + f_uᵀ V_xx f_u
//! - Q_x = ℓ_x + f_xᵀ (V_x + V_xx d_t),  Q_u = ℓ_u + f_uᵀ (V_x + V_xx d_t)
//!
//! with the defect d_t = f(x̂_t, û_t) − x̂_{t+1} of a nominal that need not be
//! dynamics-consistent. At the last step there is no successor and Q is ℓ_T−1. The mean pass
//! needs all of Q ([`QExpansion::build`]); the covariance pass only its Hessian
//! ([`QExpansion::build_hessian`]), since K_t, A_t and L_S do not depend on the gradient.

use nalgebra::{DMatrix, DVector};

use crate::cost::CostDerivatives;
use crate::linalg;
use crate::linear_dynamics::LinearDynamics;

/// V of t + 1 going in, Q of t coming out, and the products in between; allocated once per
/// pass, never per time step.
#[derive(Debug, Clone)]
pub struct QExpansion {
    /// V_x of t + 1 (length n); read by [`Self::build`] only.
    pub(super) v_x: DVector<f64>,
    /// V_xx of t + 1, n×n.
    pub(super) v_xx: DMatrix<f64>,
    /// Q_x, length n ([`Self::build`] only).
    pub(super) q_x: DVector<f64>,
    /// Q_u, length m ([`Self::build`] only).
    pub(super) q_u: DVector<f64>,
    /// Q_xx, n×n, symmetric.
    pub(super) q_xx: DMatrix<f64>,
    /// Q_ux, m×n.
    pub(super) q_ux: DMatrix<f64>,
    /// Q_uu, m×m, symmetric.
    pub(super) q_uu: DMatrix<f64>,
    f_x_t: DMatrix<f64>,
    f_u_t: DMatrix<f64>,
    v_f_x: DMatrix<f64>,
    v_f_u: DMatrix<f64>,
    vd: DVector<f64>,
    defect: DVector<f64>,
}

impl QExpansion {
    /// Buffers for n states and m actions, with V of the step after the horizon zero.
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            v_x: DVector::zeros(n),
            v_xx: DMatrix::zeros(n, n),
            q_x: DVector::zeros(n),
            q_u: DVector::zeros(m),
            q_xx: DMatrix::zeros(n, n),
            q_ux: DMatrix::zeros(m, n),
            q_uu: DMatrix::zeros(m, m),
            f_x_t: DMatrix::zeros(n, n),
            f_u_t: DMatrix::zeros(m, n),
            v_f_x: DMatrix::zeros(n, n),
            v_f_u: DMatrix::zeros(n, m),
            vd: DVector::zeros(n),
            defect: DVector::zeros(n),
        }
    }

    /// Sets V of the step after the horizon to zero, before a backward pass starts.
    pub(super) fn reset(&mut self) {
        self.v_x.fill(0.0);
        self.v_xx.fill(0.0);
    }

    /// Q_xx, Q_ux, Q_uu at t from ℓ_t (`l`) and V_xx of t + 1, over a horizon of `horizon`
    /// steps.
    pub(super) fn build_hessian(
        &mut self,
        lin: &LinearDynamics,
        l: &CostDerivatives,
        t: usize,
        horizon: usize,
    ) {
        self.q_xx.copy_from(&l.l_xx);
        self.q_ux.copy_from(&l.l_ux);
        self.q_uu.copy_from(&l.l_uu);
        if t + 1 >= horizon {
            return;
        }
        let (f_x, f_u) = (&lin.f_x()[t], &lin.f_u()[t]);
        f_x.transpose_to(&mut self.f_x_t);
        f_u.transpose_to(&mut self.f_u_t);
        linalg::gemm_into(1.0, &self.v_xx, f_x, 0.0, &mut self.v_f_x);
        linalg::gemm_into(1.0, &self.f_x_t, &self.v_f_x, 1.0, &mut self.q_xx);
        linalg::gemm_into(1.0, &self.f_u_t, &self.v_f_x, 1.0, &mut self.q_ux);
        linalg::gemm_into(1.0, &self.v_xx, f_u, 0.0, &mut self.v_f_u);
        linalg::gemm_into(1.0, &self.f_u_t, &self.v_f_u, 1.0, &mut self.q_uu);
        linalg::symmetrize(&mut self.q_xx);
        linalg::symmetrize(&mut self.q_uu);
    }

    /// All of Q at t: [`Self::build_hessian`], then Q_x and Q_u from ℓ_t, V_x and V_xx of
    /// t + 1 and the defect of the nominal (`x_hat`, `u_hat`, T entries each).
    pub(super) fn build(
        &mut self,
        lin: &LinearDynamics,
        l: &CostDerivatives,
        x_hat: &[DVector<f64>],
        u_hat: &[DVector<f64>],
        t: usize,
    ) {
        self.build_hessian(lin, l, t, x_hat.len());
        self.q_x.copy_from(&l.l_x);
        self.q_u.copy_from(&l.l_u);
        if t + 1 >= x_hat.len() {
            return;
        }
        let (f_x, f_u) = (&lin.f_x()[t], &lin.f_u()[t]);
        // d_t = f_x x̂ + f_u û + f_c − x̂_{t+1}.
        self.defect.copy_from(&lin.f_c()[t]);
        self.defect.gemv(1.0, f_x, &x_hat[t], 1.0);
        self.defect.gemv(1.0, f_u, &u_hat[t], 1.0);
        self.defect -= &x_hat[t + 1];
        self.vd.copy_from(&self.v_x);
        self.vd.gemv(1.0, &self.v_xx, &self.defect, 1.0);
        self.q_x.gemv(1.0, &self.f_x_t, &self.vd, 1.0);
        self.q_u.gemv(1.0, &self.f_u_t, &self.vd, 1.0);
    }
}
