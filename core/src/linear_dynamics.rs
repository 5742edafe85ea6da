//! Time-varying linear-Gaussian dynamics, the local model of Section 3.1.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::check;
use crate::error::{CoreError, Result};

/// x_{t+1} ~ N(f_x,t x_t + f_u,t u_t + f_c,t, F_t) for the transitions t = 0..T−1 of a
/// T-step trajectory (so `T − 1` entries).
///
/// The offset is in absolute coordinates: with a linearization at (x̂_t, û_t),
/// f_c,t = f(x̂_t, û_t) − f_x,t x̂_t − f_u,t û_t.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LinearDynamicsParts", into = "LinearDynamicsParts")]
pub struct LinearDynamics {
    f_x: Vec<DMatrix<f64>>,
    f_u: Vec<DMatrix<f64>>,
    f_c: Vec<DVector<f64>>,
    noise: Vec<DMatrix<f64>>,
}

/// The unchecked fields of [`LinearDynamics`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearDynamicsParts {
    /// ∂f/∂x, n×n per transition.
    pub f_x: Vec<DMatrix<f64>>,
    /// ∂f/∂u, n×m per transition.
    pub f_u: Vec<DMatrix<f64>>,
    /// The offset f_c, length n per transition.
    pub f_c: Vec<DVector<f64>>,
    /// The noise covariance F_t, n×n PSD per transition.
    pub noise: Vec<DMatrix<f64>>,
}

impl TryFrom<LinearDynamicsParts> for LinearDynamics {
    type Error = CoreError;
    fn try_from(p: LinearDynamicsParts) -> Result<Self> {
        Self::new(p)
    }
}

impl From<LinearDynamics> for LinearDynamicsParts {
    fn from(d: LinearDynamics) -> Self {
        LinearDynamicsParts { f_x: d.f_x, f_u: d.f_u, f_c: d.f_c, noise: d.noise }
    }
}

impl LinearDynamics {
    /// Checks shapes, finiteness and that every F_t is PSD. Zero transitions are allowed
    /// (a horizon of one step has no transition).
    pub fn new(p: LinearDynamicsParts) -> Result<Self> {
        let len = p.f_x.len();
        let (n, m) = match (p.f_x.first(), p.f_u.first()) {
            (Some(fx), Some(fu)) => (fx.nrows(), fu.ncols()),
            _ => (0, 0),
        };
        check::count("f_u", &p.f_u, len)?;
        check::count("f_c", &p.f_c, len)?;
        check::count("noise", &p.noise, len)?;
        for t in 0..len {
            check::matrix(|| format!("f_x[{t}]"), &p.f_x[t], n, n)?;
            check::matrix(|| format!("f_u[{t}]"), &p.f_u[t], n, m)?;
            check::vector(|| format!("f_c[{t}]"), &p.f_c[t], n)?;
            check::matrix(|| format!("noise[{t}]"), &p.noise[t], n, n)?;
            check::psd("noise", t, &p.noise[t])?;
        }
        Ok(Self { f_x: p.f_x, f_u: p.f_u, f_c: p.f_c, noise: p.noise })
    }

    /// The number of transitions (T − 1).
    pub fn len(&self) -> usize {
        self.f_x.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.f_x.is_empty()
    }

    /// f_x,t.
    pub fn f_x(&self) -> &[DMatrix<f64>] {
        &self.f_x
    }

    /// f_u,t.
    pub fn f_u(&self) -> &[DMatrix<f64>] {
        &self.f_u
    }

    /// f_c,t.
    pub fn f_c(&self) -> &[DVector<f64>] {
        &self.f_c
    }

    /// F_t.
    pub fn noise(&self) -> &[DMatrix<f64>] {
        &self.noise
    }

    /// The mean of x_{t+1} given (x, u) under the model.
    pub fn predict(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        &self.f_x[t] * x + &self.f_u[t] * u + &self.f_c[t]
    }
}
