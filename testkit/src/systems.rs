//! Analytic dynamics for the trajectory-optimization tests: a pendulum, a small coupled
//! nonlinear system, time-invariant linear systems and one that fails on purpose.

use cgps_core::{Dynamics, Result};
use nalgebra::{DMatrix, DVector};

/// A damped pendulum, semi-implicit Euler: ω' = ω + dt(−(g/l) sin θ − bω + τ/(ml²)),
/// θ' = θ + dt ω'. State (θ, ω), action τ.
#[derive(Debug, Clone)]
pub struct Pendulum {
    /// The time step (s).
    pub dt: f64,
    /// Gravity (m/s²).
    pub g: f64,
    /// The rod's length l (m).
    pub length: f64,
    /// The bob's mass m (kg).
    pub mass: f64,
    /// The viscous damping b (1/s).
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
    /// (f_x, f_u) at state `x`, written out by hand.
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
    /// The time step.
    pub dt: f64,
}

impl Coupled {
    /// (f_x, f_u) at (`x`, `u`), written out by hand.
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
    /// The state matrix A (n×n).
    pub a: DMatrix<f64>,
    /// The action matrix B (n×m).
    pub b: DMatrix<f64>,
    /// The offset c (n).
    pub c: DVector<f64>,
}

impl LinearSystem {
    /// x' = A x + B u, without an offset.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>) -> Self {
        let c = DVector::zeros(a.nrows());
        Self { a, b, c }
    }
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
    /// The first time step whose step returns NaN.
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

/// x' = x + u − c u³ (1 state, 1 action): f_u = 1 at u = 0, but the cubic term takes over
/// beyond |u| ≈ 1/√c, so the local model holds only very close to the nominal and a line
/// search rejects most steps.
pub struct Stiff {
    /// The cubic coefficient c.
    pub c: f64,
}

impl Dynamics for Stiff {
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn step(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        Ok(DVector::from_element(1, x[0] + u[0] - self.c * u[0].powi(3)))
    }
    fn jacobians(
        &self,
        _t: usize,
        _x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        Some((
            DMatrix::identity(1, 1),
            DMatrix::from_element(1, 1, 1.0 - 3.0 * self.c * u[0] * u[0]),
        ))
    }
}
