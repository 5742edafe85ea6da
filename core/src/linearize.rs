//! Linearization of any [`Dynamics`] along a trajectory (analytic Jacobians when the system
//! has them, finite differences otherwise), and the second-order expansion of a [`Cost`].
//!
//! Both run in parallel over time steps with rayon. Every time step is computed on its own and
//! the results are gathered in time order, so the output is bitwise the same for any number of
//! threads.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::check;
use crate::cost::Cost;
use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::linear_dynamics::{LinearDynamics, LinearDynamicsParts};
use crate::quadratic_cost::QuadraticCost;

/// Which finite-difference formula to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FdMethod {
    /// (f(z + h e_i) − f(z)) / h: n + m + 1 steps per time step, error O(h).
    Forward,
    /// (f(z + h e_i) − f(z − h e_i)) / 2h: 2(n + m) + 1 steps per time step, error O(h²).
    /// The default, because simulators with contacts and drag are only piecewise smooth and the
    /// forward formula's O(h) bias shows up in the covariance pass.
    ///
    /// Where z sits on a jump of f (a simulator switching branch inside a step, e.g. a contact
    /// starting, or a physics engine's energy guard choosing another solve), one of
    /// f(z ± h e_i) lies across it and the central quotient is the jump divided by 2h, an
    /// arbitrarily large slope that is no derivative at all. The two one-sided quotients
    /// (f(z + h) − f(z)) / h and (f(z) − f(z − h)) / h are available for free and then
    /// disagree by more than [`JUMP_RATIO`] of their size (on smooth f they differ by O(h));
    /// the column is then the one-sided quotient of smaller max-norm, the derivative on the
    /// side of z that holds no jump.
    #[default]
    Central,
}

/// The relative disagreement ‖d₊ − d₋‖∞ > `JUMP_RATIO` · max(‖d₊‖∞, ‖d₋‖∞) of the one-sided
/// quotients at which [`FdMethod::Central`] treats a column as straddling a jump. On a smooth
/// f the two differ by about h·|f''|, many orders of magnitude below this.
pub const JUMP_RATIO: f64 = 0.5;

/// Finite-difference settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FdParams {
    /// The formula. Default [`FdMethod::Central`].
    pub method: FdMethod,
    /// The relative step: coordinate z_i is perturbed by h_i = epsilon · max(1, |z_i|), in the
    /// units of z_i. Default 1e-5, near the optimum (cube root of machine precision) for
    /// central differences of smooth f64 simulators; use about 1e-7 with `Forward`.
    pub epsilon: f64,
}

impl Default for FdParams {
    fn default() -> Self {
        Self { method: FdMethod::Central, epsilon: 1e-5 }
    }
}

impl FdParams {
    /// Checks that `epsilon` is finite and in (0, 1).
    pub fn validate(&self) -> Result<()> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0 && self.epsilon < 1.0) {
            return Err(CoreError::InvalidParameter {
                name: "fd.epsilon".into(),
                reason: format!("must be in (0, 1), got {}", self.epsilon),
            });
        }
        Ok(())
    }
}

/// Linearizes `dynamics` along the trajectory `(x_t, u_t)`, t = 0..T, giving the T − 1
/// transitions x_{t+1} ≈ f_x,t x + f_u,t u + f_c,t with noise `noise` (F_t, n×n PSD, the same
/// for every transition).
///
/// Uses [`Dynamics::jacobians`] when it returns `Some`, finite differences (`params`) otherwise.
/// The offset f_c,t = f(x_t, u_t) − f_x,t x_t − f_u,t u_t is absolute.
pub fn linearize(
    dynamics: &dyn Dynamics,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    params: &FdParams,
    noise: &DMatrix<f64>,
) -> Result<LinearDynamics> {
    params.validate()?;
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    check_trajectory(x, u, n, m)?;
    check::matrix(|| "noise".into(), noise, n, n)?;
    check::psd("noise", 0, noise)?;
    let steps: Vec<Result<StepModel>> = (0..x.len() - 1)
        .into_par_iter()
        // A long horizon's linearization takes seconds: a cancel stops it between steps.
        .map(|t| {
            crate::cancel::check().and_then(|()| linearize_step(dynamics, t, &x[t], &u[t], params))
        })
        .collect();
    let mut parts = LinearDynamicsParts {
        f_x: Vec::with_capacity(steps.len()),
        f_u: Vec::with_capacity(steps.len()),
        f_c: Vec::with_capacity(steps.len()),
        noise: vec![noise.clone(); steps.len()],
    };
    // The first failure in time order is reported, whichever thread hit it first.
    for step in steps {
        let (f_x, f_u, f_c) = step?;
        parts.f_x.push(f_x);
        parts.f_u.push(f_u);
        parts.f_c.push(f_c);
    }
    LinearDynamics::new(parts)
}

/// Checks that `x` and `u` are T ≥ 1 finite vectors of lengths n and m.
pub(crate) fn check_trajectory(
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    n: usize,
    m: usize,
) -> Result<()> {
    if x.is_empty() {
        return Err(CoreError::Empty { what: "trajectory (T = 0)".into() });
    }
    check::count("u", u, x.len())?;
    for t in 0..x.len() {
        check::vector(|| format!("x[{t}]"), &x[t], n)?;
        check::vector(|| format!("u[{t}]"), &u[t], m)?;
    }
    Ok(())
}

/// (f_x, f_u, f_c) of one transition.
type StepModel = (DMatrix<f64>, DMatrix<f64>, DVector<f64>);

fn linearize_step(
    dynamics: &dyn Dynamics,
    t: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
    params: &FdParams,
) -> Result<StepModel> {
    let (n, m) = (x.len(), u.len());
    let f0 = step_checked(dynamics, t, x, u)?;
    let (f_x, f_u) = match dynamics.jacobians(t, x, u) {
        Some((f_x, f_u)) => {
            check::matrix(|| format!("analytic f_x[{t}]"), &f_x, n, n)?;
            check::matrix(|| format!("analytic f_u[{t}]"), &f_u, n, m)?;
            (f_x, f_u)
        }
        None => finite_differences(dynamics, t, x, u, &f0, params)?,
    };
    let f_c = &f0 - &f_x * x - &f_u * u;
    Ok((f_x, f_u, f_c))
}

/// One step with the output shape and finiteness checked, so that a simulator blow-up is a
/// typed error at its time step.
pub(crate) fn step_checked(
    dynamics: &dyn Dynamics,
    t: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
) -> Result<DVector<f64>> {
    let next = dynamics.step(t, x, u)?;
    if next.len() != x.len() {
        return Err(CoreError::DimensionMismatch {
            what: format!("dynamics step output at t = {t}"),
            expected: x.len().to_string(),
            got: next.len().to_string(),
        });
    }
    if !next.iter().all(|v| v.is_finite()) {
        return Err(CoreError::Dynamics { t, message: "step returned a non-finite state".into() });
    }
    Ok(next)
}

/// The columns of [f_x f_u] by finite differences on z = (x, u).
fn finite_differences(
    dynamics: &dyn Dynamics,
    t: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
    f0: &DVector<f64>,
    params: &FdParams,
) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let (n, m) = (x.len(), u.len());
    let mut f_x = DMatrix::zeros(n, n);
    let mut f_u = DMatrix::zeros(n, m);
    let mut xp = x.clone();
    let mut up = u.clone();
    for i in 0..n + m {
        let z = if i < n { x[i] } else { u[i - n] };
        // Rounding h through z + h makes the step exactly representable, so the divisor is
        // the step really taken.
        let h = (z + params.epsilon * z.abs().max(1.0)) - z;
        let set = |xp: &mut DVector<f64>, up: &mut DVector<f64>, value: f64| {
            if i < n { xp[i] = value } else { up[i - n] = value }
        };
        set(&mut xp, &mut up, z + h);
        let plus = step_checked(dynamics, t, &xp, &up)?;
        let column = match params.method {
            FdMethod::Forward => (plus - f0) / h,
            FdMethod::Central => {
                let below = z - h;
                set(&mut xp, &mut up, below);
                let minus = step_checked(dynamics, t, &xp, &up)?;
                central_or_one_sided(f0, &plus, &minus, h, z - below)
            }
        };
        set(&mut xp, &mut up, z);
        if i < n {
            f_x.set_column(i, &column);
        } else {
            f_u.set_column(i - n, &column);
        }
    }
    Ok((f_x, f_u))
}

/// The second-order expansion ℓ_xu,t, ℓ_xu,xu,t of `cost` at every (x_t, u_t), t = 0..T.
pub fn expand_cost(
    cost: &dyn Cost,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
) -> Result<QuadraticCost> {
    check_trajectory(x, u, cost.state_dim(), cost.action_dim())?;
    let terms: Vec<_> =
        (0..x.len()).into_par_iter().map(|t| cost.derivatives(t, &x[t], &u[t])).collect();
    QuadraticCost::new(terms)
}

/// The central quotient (plus − minus) / 2h, or the smaller one-sided quotient when the two
/// disagree as at a jump of f (see [`FdMethod::Central`]). `h_plus` and `h_minus` are the
/// steps really taken above and below z.
fn central_or_one_sided(
    f0: &DVector<f64>,
    plus: &DVector<f64>,
    minus: &DVector<f64>,
    h_plus: f64,
    h_minus: f64,
) -> DVector<f64> {
    let forward = (plus - f0) / h_plus;
    let backward = (f0 - minus) / h_minus;
    let size = forward.amax().max(backward.amax());
    if (&forward - &backward).amax() > JUMP_RATIO * size {
        if forward.amax() <= backward.amax() { forward } else { backward }
    } else {
        (plus - minus) / (2.0 * h_plus)
    }
}
