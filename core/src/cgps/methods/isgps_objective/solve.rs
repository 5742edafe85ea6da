//! The minimization of Φ over θ by L-BFGS.

use super::*;

/// Φ as a function of θ alone, with s held at `s`: what L-BFGS minimizes. argmin takes its
/// problem by value; this lends it the objective, which the caller keeps.
///
/// A non-finite value or gradient is an error rather than a number: argmin's Moré–Thuente line
/// search never terminates on NaN (every comparison is false), while an error ends the L-BFGS
/// run with its best point so far.
struct Borrowed<'a> {
    objective: &'a PhiObjective,
    s: &'a [f64],
}

impl Borrowed<'_> {
    fn at(&self, theta: &[f64]) -> (f64, Vec<f64>) {
        let mut params = theta.to_vec();
        params.extend_from_slice(self.s);
        let (phi, mut grad) = self.objective.evaluate(&params);
        grad.truncate(theta.len());
        (phi, grad)
    }
}

impl CostFunction for Borrowed<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Vec<f64>) -> Result<f64, ArgminError> {
        let (phi, _) = self.at(theta);
        if !phi.is_finite() {
            return Err(argmin::core::ArgminError::InvalidParameter {
                text: "Φ is not finite at this step".into(),
            }
            .into());
        }
        Ok(phi)
    }
}

impl Gradient for Borrowed<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, theta: &Vec<f64>) -> Result<Vec<f64>, ArgminError> {
        let (_, grad) = self.at(theta);
        if grad.iter().any(|g| !g.is_finite()) {
            return Err(argmin::core::ArgminError::InvalidParameter {
                text: "∇Φ is not finite at this step".into(),
            }
            .into());
        }
        Ok(grad)
    }
}

/// Parameters of the Φ minimization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct PhiSolve {
    /// The most L-BFGS iterations. Default 100.
    pub(crate) max_iterations: u64,
    /// The number of (s, y) pairs L-BFGS keeps. Default 10.
    pub(crate) lbfgs_memory: usize,
    /// Stop when the Euclidean norm of ∇Φ falls below this; 0 disables the test. Default 1e-6.
    pub(crate) tolerance: f64,
    /// L2 regularization ½·l2·‖W‖² on every weight matrix (biases and s are not penalized).
    /// Default 1e-6.
    pub(crate) l2: f64,
}

impl Default for PhiSolve {
    fn default() -> Self {
        Self { max_iterations: 100, lbfgs_memory: 10, tolerance: 1e-6, l2: 1e-6 }
    }
}

impl PhiSolve {
    /// Checks: `tolerance` and `l2` finite and ≥ 0, `lbfgs_memory` ≥ 1.
    pub(crate) fn validate(&self) -> Result<()> {
        check::non_negative(|| "isgps phi tolerance".into(), self.tolerance)?;
        check::non_negative(|| "isgps phi l2".into(), self.l2)?;
        if self.lbfgs_memory == 0 {
            return Err(CoreError::InvalidParameter {
                name: "isgps phi lbfgs_memory".into(),
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// What a minimization of Φ did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PhiReport {
    /// Φ at the starting policy.
    pub(crate) phi_before: f64,
    /// Φ at the returned policy.
    pub(crate) phi_after: f64,
    /// L-BFGS iterations run.
    pub(crate) iterations: u64,
    /// The effective sample size per condition and time step at the returned policy.
    pub(crate) ess: Vec<Vec<f64>>,
}

/// Minimizes Φ over θ, with Σπ held at `policy`'s, from `policy`'s θ with argmin's L-BFGS
/// (Moré–Thuente line search), keeping the best point it saw. Returns the policy with the new
/// θ, and what happened.
///
/// Σπ is not a variable of the minimization: Φ is unbounded below as σ → 0 on a pool that the
/// mean can follow (log Z_t grows without bound), so a free σ runs to its floor or out of the
/// finite numbers rather than to an optimum. A non-finite Φ at the start or at the result is a
/// [`CoreError::NonFinite`].
pub(crate) fn minimize_phi(
    policy: &GaussianMlpPolicy,
    pools: Vec<PathPool>,
    w_r: f64,
    solve: &PhiSolve,
) -> Result<(GaussianMlpPolicy, PhiReport)> {
    solve.validate()?;
    let objective = PhiObjective::new(policy, pools, w_r, solve.l2)?;
    let start = phi_params(policy);
    let (phi_before, _) = objective.evaluate(&start);
    if !phi_before.is_finite() {
        return Err(CoreError::NonFinite { what: "ISGPS Φ at the starting policy".into() });
    }
    let (theta0, s) = start.split_at(objective.num_theta);
    let (best, iterations) = if solve.max_iterations == 0 {
        (theta0.to_vec(), 0)
    } else {
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), solve.lbfgs_memory)
            .with_tolerance_grad(solve.tolerance)
            .map_err(solver_error)?;
        let result = Executor::new(Borrowed { objective: &objective, s }, solver)
            .configure(|c| c.param(theta0.to_vec()).max_iters(solve.max_iterations))
            .timer(false)
            .run()
            .map_err(solver_error)?;
        let state = result.state();
        (state.get_best_param().cloned().unwrap_or_else(|| theta0.to_vec()), state.get_iter())
    };
    if best.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite { what: "ISGPS Φ minimization result θ".into() });
    }
    let mut out = policy.clone();
    out.set_params_slice(&best);
    let result = phi_params(&out);
    let (phi_after, _) = objective.evaluate(&result);
    if !phi_after.is_finite() {
        return Err(CoreError::NonFinite { what: "ISGPS Φ at the minimization result".into() });
    }
    let ess = objective.effective_sample_sizes(&result);
    Ok((out, PhiReport { phi_before, phi_after, iterations, ess }))
}

/// An argmin failure as the crate's error.
fn solver_error(e: ArgminError) -> CoreError {
    CoreError::NoConvergence { solver: "ISGPS Φ L-BFGS".into(), reason: e.to_string() }
}
