//! Rollouts on the real dynamics, and samples of the state marginals q(x_t).
//!
//! The training states x_ti of the policy fit and the KL estimates come from q(x_t) in one of
//! two ways ([`SampleSource`]): rollouts of q's stochastic controller on the real dynamics, or
//! draws from the Gaussian marginals N(x̂_t, S_t) of the linearized model.

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::check;
use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::linearize::step_checked;
use crate::rng::Rng;
use crate::trajectory::TrajectoryDistribution;

/// The T states x_0..x_{T−1} and T actions of a rollout.
pub type StatesAndActions = (Vec<DVector<f64>>, Vec<DVector<f64>>);

/// Runs `controller` on `dynamics` from `x0` for `horizon` steps: u_t = controller(t, x_t),
/// x_{t+1} = f_t(x_t, u_t). Returns the T states x_0..x_{T−1} and the T actions.
///
/// A controller output of the wrong length or with non-finite entries, and a non-finite next
/// state, are typed errors naming the time step.
pub fn rollout(
    dynamics: &dyn Dynamics,
    x0: &DVector<f64>,
    horizon: usize,
    controller: &mut dyn FnMut(usize, &DVector<f64>) -> DVector<f64>,
) -> Result<StatesAndActions> {
    match rollout_until(dynamics, x0, horizon, controller, &mut |_, _, _| false)? {
        RolloutEnd::Finished(xs, us) => Ok((xs, us)),
        RolloutEnd::Stopped { t } => unreachable!("a rollout that never stops stopped at {t}"),
    }
}

/// How a [`rollout_until`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RolloutEnd {
    /// Every time step ran: the T states and the T actions.
    Finished(Vec<DVector<f64>>, Vec<DVector<f64>>),
    /// `stop` asked to end at time step `t`, before its step: t physics steps ran.
    Stopped {
        /// The time step whose (x_t, u_t) `stop` saw last.
        t: usize,
    },
}

/// [`rollout`], asking `stop(t, x_t, u_t)` at every time step before stepping; the rollout
/// ends there when it returns true.
pub fn rollout_until(
    dynamics: &dyn Dynamics,
    x0: &DVector<f64>,
    horizon: usize,
    controller: &mut dyn FnMut(usize, &DVector<f64>) -> DVector<f64>,
    stop: &mut dyn FnMut(usize, &DVector<f64>, &DVector<f64>) -> bool,
) -> Result<RolloutEnd> {
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    check::vector(|| "x0".into(), x0, n)?;
    if horizon == 0 {
        return Err(CoreError::Empty { what: "rollout horizon (T = 0)".into() });
    }
    let mut xs = Vec::with_capacity(horizon);
    let mut us = Vec::with_capacity(horizon);
    let mut x = x0.clone();
    for t in 0..horizon {
        // A long horizon's rollout takes seconds: a cancel stops it between steps.
        crate::cancel::check()?;
        let u = controller(t, &x);
        check::vector(|| format!("controller output u[{t}]"), &u, m)?;
        if stop(t, &x, &u) {
            return Ok(RolloutEnd::Stopped { t });
        }
        if t + 1 < horizon {
            let next = step_checked(dynamics, t, &x, &u)?;
            xs.push(std::mem::replace(&mut x, next));
        } else {
            xs.push(x.clone());
        }
        us.push(u);
    }
    Ok(RolloutEnd::Finished(xs, us))
}

/// Where the states x_ti ~ q(x_t) come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SampleSource {
    /// Rollouts of q's stochastic controller u = û + K(x − x̂) + N(0, A) on the real dynamics,
    /// from x_0 ~ p(x_0): states the robot really visits. The default.
    #[default]
    Rollouts,
    /// Independent draws from the Gaussian marginals N(x̂_t, S_t) of the linearized model.
    Marginals,
}

/// Draws `n` states x_ti ~ q(x_t) for every time step: one matrix per time step, of the state
/// dimension × `n`, whose column i is sample i.
///
/// The draws are taken from `rng` in a fixed order (sample by sample, time step by time step),
/// so the same generator state gives bitwise the same samples.
pub fn sample_states(
    q: &TrajectoryDistribution,
    dynamics: &dyn Dynamics,
    source: SampleSource,
    n: usize,
    rng: &mut Rng,
) -> Result<Vec<DMatrix<f64>>> {
    let horizon = q.horizon();
    if dynamics.state_dim() != q.state_dim() || dynamics.action_dim() != q.action_dim() {
        return Err(CoreError::DimensionMismatch {
            what: "dynamics vs trajectory distribution".into(),
            expected: format!("n = {}, m = {}", q.state_dim(), q.action_dim()),
            got: format!("n = {}, m = {}", dynamics.state_dim(), dynamics.action_dim()),
        });
    }
    // One matrix per step rather than one vector per sample: a walker result has 5,000
    // samples, and the wire carries them packed step by step in this same layout.
    let mut out: Vec<DMatrix<f64>> =
        (0..horizon).map(|_| DMatrix::zeros(q.state_dim(), n)).collect();
    match source {
        SampleSource::Marginals => {
            for (t, samples) in out.iter_mut().enumerate() {
                let root = gaussian_factor(&q.s_cov()[t]);
                for i in 0..n {
                    let x = &q.x_hat()[t] + &root * standard_normal(q.state_dim(), rng);
                    samples.set_column(i, &x);
                }
            }
        }
        SampleSource::Rollouts => {
            let initial_root = gaussian_factor(q.initial().cov());
            let action_roots: Vec<DMatrix<f64>> = q.a_cov().iter().map(gaussian_factor).collect();
            for i in 0..n {
                let x0 = q.initial().mean() + &initial_root * standard_normal(q.state_dim(), rng);
                let mut controller = |t: usize, x: &DVector<f64>| {
                    q.action_mean(t, x) + &action_roots[t] * standard_normal(q.action_dim(), rng)
                };
                let (xs, _) = rollout(dynamics, &x0, horizon, &mut controller)?;
                for (samples, x) in out.iter_mut().zip(&xs) {
                    samples.set_column(i, x);
                }
            }
        }
    }
    Ok(out)
}

/// A matrix R with R Rᵀ = `cov` for a symmetric PSD `cov` (from its eigendecomposition, with
/// negative roundoff eigenvalues clamped to zero), so singular covariances (a deterministic
/// initial state) are handled.
pub fn gaussian_factor(cov: &DMatrix<f64>) -> DMatrix<f64> {
    let eigen = cov.clone().symmetric_eigen();
    let mut root = eigen.eigenvectors;
    for (j, value) in eigen.eigenvalues.iter().enumerate() {
        let s = value.max(0.0).sqrt();
        root.column_mut(j).scale_mut(s);
    }
    root
}

/// A vector of `len` independent standard normal draws.
pub fn standard_normal(len: usize, rng: &mut Rng) -> DVector<f64> {
    DVector::from_fn(len, |_, _| StandardNormal.sample(rng))
}
