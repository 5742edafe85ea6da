//! Closed-form answers the solvers are checked against, written independently of the library:
//! the finite-horizon LQR Riccati recursion, the covariance a linear-Gaussian controller
//! propagates through linear dynamics, and a trajectory's total cost.

use nalgebra::{DMatrix, DVector};

use crate::costs::QuadCost;
use crate::systems::LinearSystem;

/// The finite-horizon LQR solution of a linear-quadratic problem.
pub struct Lqr {
    /// The optimal gains K_t (m×n), u_t = K_t x_t.
    pub gains: Vec<DMatrix<f64>>,
    /// Q_uu,t⁻¹ = (R + Bᵀ P_{t+1} B)⁻¹ (m×m): the λ = 0 action covariance A_t.
    pub q_uu_inv: Vec<DMatrix<f64>>,
    /// The value Hessian P_0 (n×n): the optimal cost from x_0 is ½ x_0ᵀ P_0 x_0.
    pub p0: DMatrix<f64>,
}

impl Lqr {
    /// The optimal total cost from `x0`.
    pub fn cost(&self, x0: &DVector<f64>) -> f64 {
        0.5 * x0.dot(&(&self.p0 * x0))
    }
}

/// The Riccati recursion for ℓ_t = ½xᵀQx + ½uᵀRu + uᵀNx (Q_f instead of Q at t = T − 1) and
/// x' = A x + B u. The offset c, the targets and a one-step R override are not part of this
/// problem: the cost must have none of them.
pub fn lqr(sys: &LinearSystem, cost: &QuadCost, horizon: usize) -> Lqr {
    assert!(cost.r_override.is_none(), "the LQR reference has one R for every step");
    assert!(
        cost.x_target.iter().chain(cost.u_target.iter()).all(|v| *v == 0.0),
        "the LQR reference is for zero targets"
    );
    let (a, b, r, n_cross) = (&sys.a, &sys.b, &cost.r, &cost.n_cross);
    let r_inv = r.clone().try_inverse().expect("R invertible");
    // Last step: only the cost, so K = −R⁻¹N and P = Q_f − NᵀR⁻¹N.
    let mut gains = vec![-&r_inv * n_cross];
    let mut q_uu_inv = vec![r_inv.clone()];
    let mut p = &cost.q_final - n_cross.transpose() * &r_inv * n_cross;
    for _ in 0..horizon - 1 {
        let h = r + b.transpose() * &p * b;
        let g = n_cross + b.transpose() * &p * a;
        let h_inv = h.try_inverse().expect("H invertible");
        let k = -&h_inv * &g;
        p = &cost.q + a.transpose() * &p * a + g.transpose() * &k;
        p = (&p + p.transpose()) * 0.5;
        gains.push(k);
        q_uu_inv.push(h_inv);
    }
    gains.reverse();
    q_uu_inv.reverse();
    Lqr { gains, q_uu_inv, p0: p }
}

/// S_0 = `s0` and S_{t+1} = (A + B K_t) S_t (A + B K_t)ᵀ + B A_t Bᵀ + F: the state covariance
/// of u_t ~ N(K_t x_t + k_t, A_t) on x' = A x + B u + c + N(0, F), one entry per gain.
pub fn closed_loop_covariances(
    sys: &LinearSystem,
    big_k: &[DMatrix<f64>],
    a_cov: &[DMatrix<f64>],
    s0: &DMatrix<f64>,
    noise: &DMatrix<f64>,
) -> Vec<DMatrix<f64>> {
    assert_eq!(big_k.len(), a_cov.len(), "one A_t per K_t");
    let mut out = vec![s0.clone()];
    for (k, a) in big_k.iter().zip(a_cov).take(big_k.len().saturating_sub(1)) {
        let closed = &sys.a + &sys.b * k;
        let s = out.last().expect("S_0 is there");
        let next = &closed * s * closed.transpose() + &sys.b * a * sys.b.transpose() + noise;
        out.push(next);
    }
    out
}
