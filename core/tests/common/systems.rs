//! Analytic test systems and costs for the trajectory-optimization tests: a pendulum, a small
//! coupled nonlinear system, time-invariant linear systems and quadratic costs.
//!
//! Included with `#[path = "common/systems.rs"] mod systems;`; not every test uses every item.
#![allow(dead_code)]

use cgps_core::{Cost, CostDerivatives, Dynamics, Result};
use nalgebra::{DMatrix, DVector};

/// A damped pendulum, semi-implicit Euler: ω' = ω + dt(−(g/l) sin θ − bω + τ/(ml²)),
/// θ' = θ + dt ω'. State (θ, ω), action τ.
#[derive(Debug, Clone)]
pub struct Pendulum {
    pub dt: f64,
    pub g: f64,
    pub length: f64,
    pub mass: f64,
    pub damping: f64,
    /// Whether `jacobians` returns the analytic Jacobians (otherwise linearization uses FD).
    pub analytic: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self { dt: 0.05, g: 9.81, length: 1.0, mass: 1.0, damping: 0.1, analytic: false }
    }
}

impl Pendulum {
    pub fn analytic_jacobians(&self, x: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let (dt, g, l, b) = (self.dt, self.g, self.length, self.damping);
        let inertia = self.mass * l * l;
        let dw_dth = -dt * g / l * x[0].cos();
        let dw_dw = 1.0 - dt * b;
        let dw_du = dt / inertia;
        let f_x = DMatrix::from_row_slice(2, 2, &[1.0 + dt * dw_dth, dt * dw_dw, dw_dth, dw_dw]);
        let f_u = DMatrix::from_row_slice(2, 1, &[dt * dw_du, dw_du]);
        (f_x, f_u)
    }
}

impl Dynamics for Pendulum {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn step(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        let (dt, g, l, b) = (self.dt, self.g, self.length, self.damping);
        let w = x[1] + dt * (-g / l * x[0].sin() - b * x[1] + u[0] / (self.mass * l * l));
        Ok(DVector::from_vec(vec![x[0] + dt * w, w]))
    }
    fn jacobians(
        &self,
        _t: usize,
        x: &DVector<f64>,
        _u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        self.analytic.then(|| self.analytic_jacobians(x))
    }
}

/// A 3-state, 2-action nonlinear system with cross terms between states and actions:
/// x0' = x0 + dt x1, x1' = x1 + dt (sin(x0) x2 + u0 u1), x2' = x2 + dt (cos(x1) + u1²).
#[derive(Debug, Clone)]
pub struct Coupled {
    pub dt: f64,
}

impl Coupled {
    pub fn analytic_jacobians(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let dt = self.dt;
        let f_x = DMatrix::from_row_slice(
            3,
            3,
            &[
                1.0,
                dt,
                0.0,
                dt * x[0].cos() * x[2],
                1.0,
                dt * x[0].sin(),
                0.0,
                -dt * x[1].sin(),
                1.0,
            ],
        );
        let f_u =
            DMatrix::from_row_slice(3, 2, &[0.0, 0.0, dt * u[1], dt * u[0], 0.0, 2.0 * dt * u[1]]);
        (f_x, f_u)
    }
}

impl Dynamics for Coupled {
    fn state_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn step(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        let dt = self.dt;
        Ok(DVector::from_vec(vec![
            x[0] + dt * x[1],
            x[1] + dt * (x[0].sin() * x[2] + u[0] * u[1]),
            x[2] + dt * (x[1].cos() + u[1] * u[1]),
        ]))
    }
}

/// x' = A x + B u + c, with analytic Jacobians.
#[derive(Debug, Clone)]
pub struct LinearSystem {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DVector<f64>,
}

impl Dynamics for LinearSystem {
    fn state_dim(&self) -> usize {
        self.a.nrows()
    }
    fn action_dim(&self) -> usize {
        self.b.ncols()
    }
    fn step(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        Ok(&self.a * x + &self.b * u + &self.c)
    }
    fn jacobians(
        &self,
        _t: usize,
        _x: &DVector<f64>,
        _u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        Some((self.a.clone(), self.b.clone()))
    }
}

/// A system whose step fails (returns NaN) from time step `bad_t` on.
#[derive(Debug, Clone)]
pub struct Exploding {
    pub bad_t: usize,
}

impl Dynamics for Exploding {
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn step(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        if t >= self.bad_t {
            return Ok(DVector::from_element(2, f64::NAN));
        }
        Ok(DVector::from_vec(vec![x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]]))
    }
}

/// ℓ_t = ½(x − x*)ᵀ Q (x − x*) + ½(u − u*)ᵀ R (u − u*) + (u − u*)ᵀ N (x − x*), with the
/// terminal weight `q_final` replacing Q at t = T − 1 and `r_override` replacing R at one step.
#[derive(Debug, Clone)]
pub struct QuadCost {
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    /// The cross weight N (m×n): adds (u − u*)ᵀ N (x − x*).
    pub n_cross: DMatrix<f64>,
    pub q_final: DMatrix<f64>,
    pub x_target: DVector<f64>,
    pub u_target: DVector<f64>,
    pub horizon: usize,
    /// `Some((t, R_t))` uses R_t instead of R at time step t (to make Q_uu indefinite).
    pub r_override: Option<(usize, DMatrix<f64>)>,
}

impl QuadCost {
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
    pub horizon: usize,
    pub r: f64,
    pub w: f64,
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

/// A deterministic pseudo-random matrix with entries in [−0.5, 0.5).
pub fn random_matrix(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15).wrapping_add(1);
    DMatrix::from_fn(rows, cols, |_, _| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    })
}

/// A random SPD matrix B Bᵀ + shift I.
pub fn random_spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
    let b = random_matrix(n, n, seed);
    &b * b.transpose() + DMatrix::identity(n, n) * shift
}

/// Asserts that `result` is an error matching `pattern`, printing it otherwise.
#[macro_export]
macro_rules! assert_err {
    ($result:expr, $pattern:pat) => {
        match $result {
            Err($pattern) => {}
            Err(other) => panic!("unexpected error: {other:?}"),
            Ok(_) => panic!("expected an error, got Ok"),
        }
    };
}

/// A q around the open-loop rollout of `u` from `x0` on `dynamics`: K_t = 0, A_t = `a0` I,
/// S_t = `cov0` (not propagated: only K, A and the nominal matter as inputs).
pub fn open_loop_q(
    dynamics: &dyn Dynamics,
    x0: &DVector<f64>,
    u: &[DVector<f64>],
    cov0: &DMatrix<f64>,
    a0: f64,
) -> cgps_core::TrajectoryDistribution {
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    let (x_hat, u_hat) =
        cgps_core::sampling::rollout(dynamics, x0, u.len(), &mut |t, _| u[t].clone())
            .expect("rollout");
    let horizon = u.len();
    cgps_core::TrajectoryDistribution::new(cgps_core::TrajectoryParts {
        x_hat,
        u_hat,
        big_k: vec![DMatrix::zeros(m, n); horizon],
        a_cov: vec![DMatrix::identity(m, m) * a0; horizon],
        s_cov: vec![cov0.clone(); horizon],
        initial: cgps_core::InitialState::new(x0.clone(), cov0.clone()).expect("initial state"),
    })
    .expect("valid q")
}

/// A stable-ish random linear system x' = (I + 0.2 R) x + B u + c.
pub fn random_linear_system(n: usize, m: usize, seed: u64, offset: f64) -> LinearSystem {
    LinearSystem {
        a: DMatrix::identity(n, n) + random_matrix(n, n, seed) * 0.2,
        b: random_matrix(n, m, seed + 1),
        c: DVector::from_element(n, offset),
    }
}
