//! Unconstrained iLQG/DDP (Todorov & Li 2005; Tassa et al. 2012), used to initialize
//! trajectories: the λ = 0 case of the mean pass of Algorithm 2 ([`crate::trajopt::backward`]),
//! with Levenberg–Marquardt regularization, a backtracking line search on the real dynamics
//! and a relative-cost-change convergence test.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::cost::{Cost, trajectory_cost};
use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::linearize::{self, FdParams};
use crate::sampling::rollout;
use crate::trajopt::backward::{self, MeanPass, MeanPassWorkspace};
use crate::trajopt::params::check_damping_growth;
use crate::{check, linearize::check_trajectory};

/// iLQG settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IlqgParams {
    /// The most backward/forward iterations. Default 200.
    pub max_iterations: usize,
    /// The Levenberg–Marquardt regularization ν (added to the diagonal of Q_uu, in cost units
    /// per action unit²) at the first iteration. Default 1e-6.
    pub damping_init: f64,
    /// The smallest ν: after a successful step ν shrinks by `damping_factor` but not below this.
    /// Default 1e-9.
    pub damping_min: f64,
    /// The largest ν: if Q_uu + νI is still indefinite at ν_max, the solver fails with
    /// [`CoreError::IndefiniteQuu`] naming the time step; if a line search still fails there,
    /// the solver stops unconverged. Default 1e10.
    pub damping_max: f64,
    /// ν grows (after a failure) and shrinks (after a success) by this factor (> 1). Default 10.
    pub damping_factor: f64,
    /// The step sizes α tried by the backtracking line search, in order, each in (0, 1].
    /// Default 1, 1/2, …, 1/1024.
    pub alphas: Vec<f64>,
    /// Converged when an accepted step lowers the cost by less than `tolerance` times |cost|,
    /// or the predicted decrease is below that. Default 1e-7.
    pub tolerance: f64,
    /// Finite differences for dynamics without analytic Jacobians.
    pub fd: FdParams,
}

impl Default for IlqgParams {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            damping_init: 1e-6,
            damping_min: 1e-9,
            damping_max: 1e10,
            damping_factor: 10.0,
            alphas: (0..=10).map(|i| 0.5f64.powi(i)).collect(),
            tolerance: 1e-7,
            fd: FdParams::default(),
        }
    }
}

impl IlqgParams {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(CoreError::InvalidParameter { name: format!("ilqg.{name}"), reason })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1".into());
        }
        if !(self.damping_min.is_finite() && self.damping_min >= 0.0) {
            return bad(
                "damping_min",
                format!("must be finite and >= 0, got {}", self.damping_min),
            );
        }
        if !(self.damping_init.is_finite() && self.damping_init >= self.damping_min) {
            return bad(
                "damping_init",
                format!("must be finite and >= damping_min, got {}", self.damping_init),
            );
        }
        check_damping_growth("ilqg", self.damping_init, self.damping_max, self.damping_factor)?;
        if self.alphas.is_empty() || self.alphas.iter().any(|a| !(*a > 0.0 && *a <= 1.0)) {
            return bad("alphas", "must be a non-empty list of values in (0, 1]".into());
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", format!("must be finite and >= 0, got {}", self.tolerance));
        }
        self.fd.validate()
    }
}

/// The result of [`optimize`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IlqgSolution {
    /// The states x_0..x_{T−1} of the final rollout.
    pub x: Vec<DVector<f64>>,
    /// The actions u_0..u_{T−1} of the final rollout.
    pub u: Vec<DVector<f64>>,
    /// The feedback gains K_t (m×n) of the last backward pass, for tracking around (x, u).
    pub big_k: Vec<DMatrix<f64>>,
    /// The feedforward steps k_t of the last backward pass (relative to the nominal it was
    /// computed at; near zero at convergence).
    pub k: Vec<DVector<f64>>,
    /// The total cost Σ_t ℓ_t(x_t, u_t) of (x, u).
    pub cost: f64,
    /// The cost after every accepted step, starting with the initial rollout's; non-increasing.
    pub cost_history: Vec<f64>,
    /// How many backward passes ran.
    pub iterations: usize,
    /// Whether the convergence test passed (rather than running out of iterations or ν).
    pub converged: bool,
}

/// Optimizes the actions from the open-loop rollout of `u_init` from `x0` (T = `u_init.len()`).
///
/// Each iteration linearizes at the current trajectory, runs the backward pass (growing μ
/// until Q_uu + νI is positive definite), then tries the step sizes of `params.alphas` with
/// rollouts u_t = û_t + α k_t + K_t (x_t − x̂_t) on the real dynamics, accepting the first that
/// lowers the cost. A rollout whose dynamics fail or diverge counts as a rejected step.
pub fn optimize(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    x0: &DVector<f64>,
    u_init: &[DVector<f64>],
    params: &IlqgParams,
) -> Result<IlqgSolution> {
    params.validate()?;
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    if cost.state_dim() != n || cost.action_dim() != m {
        return Err(CoreError::DimensionMismatch {
            what: "cost vs dynamics".into(),
            expected: format!("n = {n}, m = {m}"),
            got: format!("n = {}, m = {}", cost.state_dim(), cost.action_dim()),
        });
    }
    check::vector(|| "x0".into(), x0, n)?;
    if u_init.is_empty() {
        return Err(CoreError::Empty { what: "u_init (T = 0)".into() });
    }
    for (t, u) in u_init.iter().enumerate() {
        check::vector(|| format!("u_init[{t}]"), u, m)?;
    }
    let horizon = u_init.len();
    let (mut x, mut u) = rollout(dynamics, x0, horizon, &mut |t, _| u_init[t].clone())?;
    check_trajectory(&x, &u, n, m)?;
    let mut total = total_cost(cost, &x, &u)?;
    let mut history = vec![total];
    let noise = DMatrix::zeros(n, n);
    let mut ws = MeanPassWorkspace::new(n, m);
    let mut damping = params.damping_init;
    let mut last = MeanPass {
        k: vec![DVector::zeros(m); horizon],
        big_k: vec![DMatrix::zeros(m, n); horizon],
        dv: [0.0; 2],
    };
    let mut converged = false;
    let mut iterations = 0;
    while iterations < params.max_iterations {
        crate::cancel::check()?;
        iterations += 1;
        let lin = linearize::linearize(dynamics, &x, &u, &params.fd, &noise)?;
        let quad = linearize::expand_cost(cost, &x, &u)?;
        let pass = loop {
            match backward::mean_pass(&lin, &quad, &x, &u, None, damping, &mut ws) {
                Ok(pass) => break pass,
                Err(failure) => {
                    if damping >= params.damping_max {
                        return Err(CoreError::IndefiniteQuu {
                            t: failure.t,
                            mu_max: params.damping_max,
                        });
                    }
                    damping = grow_damping(damping, params.damping_factor, params.damping_max);
                }
            }
        };
        let predicted = -(pass.dv[0] + pass.dv[1]);
        if predicted <= params.tolerance * total.abs() {
            last = pass;
            converged = true;
            break;
        }
        let accepted = line_search(dynamics, cost, &x, &u, &pass, &params.alphas, total)?;
        last = pass;
        match accepted {
            Some((x_new, u_new, cost_new)) => {
                let decrease = total - cost_new;
                x = x_new;
                u = u_new;
                total = cost_new;
                history.push(total);
                damping = (damping / params.damping_factor).max(params.damping_min);
                if decrease <= params.tolerance * total.abs() {
                    converged = true;
                    break;
                }
            }
            None => {
                if damping >= params.damping_max {
                    break;
                }
                damping = grow_damping(damping, params.damping_factor, params.damping_max);
            }
        }
    }
    Ok(IlqgSolution {
        x,
        u,
        big_k: last.big_k,
        k: last.k,
        cost: total,
        cost_history: history,
        iterations,
        converged,
    })
}

/// The next Levenberg–Marquardt ν after a failure: ×factor, starting from 1e-12 when ν = 0.
pub(crate) fn grow_damping(damping: f64, factor: f64, damping_max: f64) -> f64 {
    (damping * factor).max(1e-12).min(damping_max)
}

type Rollout = (Vec<DVector<f64>>, Vec<DVector<f64>>, f64);

/// Tries each α in turn; returns the first rollout whose cost is strictly below `current`.
fn line_search(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    pass: &MeanPass,
    alphas: &[f64],
    current: f64,
) -> Result<Option<Rollout>> {
    for &alpha in alphas {
        let mut controller = |t: usize, xt: &DVector<f64>| {
            &u[t] + &pass.k[t] * alpha + &pass.big_k[t] * (xt - &x[t])
        };
        let (x_new, u_new) = match rollout(dynamics, &x[0], x.len(), &mut controller) {
            Ok(r) => r,
            Err(CoreError::Dynamics { .. } | CoreError::NonFinite { .. }) => continue,
            Err(e) => return Err(e),
        };
        let Ok(c) = total_cost(cost, &x_new, &u_new) else { continue };
        if c < current {
            return Ok(Some((x_new, u_new, c)));
        }
    }
    Ok(None)
}

/// Σ_t ℓ_t(x_t, u_t), an error if it is not finite.
pub(crate) fn total_cost(cost: &dyn Cost, x: &[DVector<f64>], u: &[DVector<f64>]) -> Result<f64> {
    let total = trajectory_cost(cost, x, u);
    if !total.is_finite() {
        return Err(CoreError::NonFinite { what: "total cost".into() });
    }
    Ok(total)
}
