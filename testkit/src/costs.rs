//! Analytic costs: a quadratic cost with a cross term, targets and a terminal weight, and the
//! pendulum's swing-up cost.

use cgps_core::{Cost, CostDerivatives};
use nalgebra::{DMatrix, DVector};

/// ℓ_t = ½(x − x*)ᵀ Q (x − x*) + ½(u − u*)ᵀ R (u − u*) + (u − u*)ᵀ N (x − x*), with the
/// terminal weight `q_final` replacing Q at t = T − 1 and `r_override` replacing R at one step.
#[derive(Debug, Clone)]
pub struct QuadCost {
    /// The running state weight Q (n×n).
    pub q: DMatrix<f64>,
    /// The action weight R (m×m).
    pub r: DMatrix<f64>,
    /// The cross weight N (m×n): adds (u − u*)ᵀ N (x − x*).
    pub n_cross: DMatrix<f64>,
    /// The terminal state weight Q_f, used at t = T − 1 instead of Q.
    pub q_final: DMatrix<f64>,
    /// The state target x*.
    pub x_target: DVector<f64>,
    /// The action target u*.
    pub u_target: DVector<f64>,
    /// T: the number of time steps.
    pub horizon: usize,
    /// `Some((t, R_t))` uses R_t instead of R at time step t (to make Q_uu indefinite).
    pub r_override: Option<(usize, DMatrix<f64>)>,
}

impl QuadCost {
    /// Q, R and Q_f over `horizon` steps; no cross term, zero targets, no override.
    pub fn new(q: DMatrix<f64>, r: DMatrix<f64>, q_final: DMatrix<f64>, horizon: usize) -> Self {
        let (n, m) = (q.nrows(), r.nrows());
        Self {
            q,
            r,
            n_cross: DMatrix::zeros(m, n),
            q_final,
            x_target: DVector::zeros(n),
            u_target: DVector::zeros(m),
            horizon,
            r_override: None,
        }
    }

    fn weights(&self, t: usize) -> (&DMatrix<f64>, &DMatrix<f64>) {
        let q = if t + 1 == self.horizon { &self.q_final } else { &self.q };
        let r = match &self.r_override {
            Some((bad_t, r)) if *bad_t == t => r,
            _ => &self.r,
        };
        (q, r)
    }
}

impl Cost for QuadCost {
    fn state_dim(&self) -> usize {
        self.q.nrows()
    }
    fn action_dim(&self) -> usize {
        self.r.nrows()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let (q, r) = self.weights(t);
        let dx = x - &self.x_target;
        let du = u - &self.u_target;
        0.5 * dx.dot(&(q * &dx)) + 0.5 * du.dot(&(r * &du)) + du.dot(&(&self.n_cross * &dx))
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let (q, r) = self.weights(t);
        let dx = x - &self.x_target;
        let du = u - &self.u_target;
        CostDerivatives {
            l: self.value(t, x, u),
            l_x: q * &dx + self.n_cross.transpose() * &du,
            l_u: r * &du + &self.n_cross * &dx,
            l_xx: q.clone(),
            l_uu: r.clone(),
            l_ux: self.n_cross.clone(),
        }
    }
}

/// Pendulum swing-up: running ½ r τ² + ½ w (θ − π)², terminal ½ w_f ((θ − π)² + ω²).
#[derive(Debug, Clone)]
pub struct SwingUpCost {
    /// T: the number of time steps.
    pub horizon: usize,
    /// The torque weight r.
    pub r: f64,
    /// The running angle weight w.
    pub w: f64,
    /// The terminal weight w_f on angle and velocity.
    pub w_final: f64,
}

impl Cost for SwingUpCost {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let e = x[0] - std::f64::consts::PI;
        if t + 1 == self.horizon {
            0.5 * self.w_final * (e * e + x[1] * x[1]) + 0.5 * self.r * u[0] * u[0]
        } else {
            0.5 * self.w * e * e + 0.5 * self.r * u[0] * u[0]
        }
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let e = x[0] - std::f64::consts::PI;
        let mut d = CostDerivatives::zeros(2, 1);
        d.l = self.value(t, x, u);
        d.l_u[0] = self.r * u[0];
        d.l_uu[(0, 0)] = self.r;
        if t + 1 == self.horizon {
            d.l_x[0] = self.w_final * e;
            d.l_x[1] = self.w_final * x[1];
            d.l_xx[(0, 0)] = self.w_final;
            d.l_xx[(1, 1)] = self.w_final;
        } else {
            d.l_x[0] = self.w * e;
            d.l_xx[(0, 0)] = self.w;
        }
        d
    }
}
