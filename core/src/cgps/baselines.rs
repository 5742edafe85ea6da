//! The paper's baselines that share the CGPS state machine: cost-weighted regression and
//! DAGGER (Section 4.1). Both replace trajectory optimization with rollouts.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::check;
use crate::cost::Cost;
use crate::error::{CoreError, Result};
use crate::fit::{FitData, FitGroup};
use crate::policy::GaussianMlpPolicy;
use crate::policy_linearization::PolicyLinearization;
use crate::problem::Condition;
use crate::rng::Rng;
use crate::sampling;
use crate::trajectory::TrajectoryDistribution;

/// Parameters of the baselines; unused by CGPS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineParams {
    /// Cost-weighted regression: on-policy rollouts per iteration, over all conditions
    /// (default 1000, as the paper gave it).
    pub cwr_rollouts: usize,
    /// Cost-weighted regression: the temperature τ as a fraction of each condition's spread
    /// of rollout costs, mean − min (dimensionless, default 0.1). Weights are
    /// exp(−(c − c_min)/τ).
    pub cwr_temperature: f64,
    /// DAGGER: on-policy rollouts per condition and iteration added to the dataset
    /// (default 10).
    pub dagger_rollouts: usize,
    /// DAGGER: the ridge ε·I added to S_t when weighting a state by its probability under
    /// q(x_t), so that a deterministic initial state has a usable density (default 1e-6).
    pub dagger_state_ridge: f64,
}

impl Default for BaselineParams {
    fn default() -> Self {
        Self {
            cwr_rollouts: 1000,
            cwr_temperature: 0.1,
            dagger_rollouts: 10,
            dagger_state_ridge: 1e-6,
        }
    }
}

impl BaselineParams {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: &str| {
            Err(CoreError::InvalidParameter { name: name.into(), reason: reason.into() })
        };
        if self.cwr_rollouts == 0 {
            return bad("cwr_rollouts", "must be at least 1");
        }
        if !(self.cwr_temperature.is_finite() && self.cwr_temperature > 0.0) {
            return bad("cwr_temperature", "must be a finite value > 0");
        }
        if self.dagger_rollouts == 0 {
            return bad("dagger_rollouts", "must be at least 1");
        }
        if !(self.dagger_state_ridge.is_finite() && self.dagger_state_ridge > 0.0) {
            return bad("dagger_state_ridge", "must be a finite value > 0");
        }
        Ok(())
    }
}

/// One rollout: T states, the T actions taken, and its total (unscaled) cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// x_0..x_{T−1}.
    pub states: Vec<DVector<f64>>,
    /// u_0..u_{T−1}, noise included.
    pub actions: Vec<DVector<f64>>,
    /// Σ_t ℓ_t(x_t, u_t).
    pub cost: f64,
}

/// `count` rollouts of the stochastic policy u = μπ(x) + N(0, Σπ) on the real dynamics,
/// from x_0 ~ p(x_0). Rollouts whose simulation fails are dropped.
pub fn policy_rollouts(
    policy: &GaussianMlpPolicy,
    condition: Condition<'_>,
    horizon: usize,
    count: usize,
    rng: &mut Rng,
) -> Vec<Rollout> {
    let sigma = policy.sigma_diag().clone();
    let x0_factor = sampling::gaussian_factor(condition.initial.cov());
    (0..count)
        .filter_map(|_| {
            let x0 = condition.initial.mean()
                + &x0_factor * sampling::standard_normal(x0_factor.ncols(), rng);
            let mut controller = |_: usize, x: &DVector<f64>| {
                policy.mean(x) + sigma.component_mul(&sampling::standard_normal(sigma.len(), rng))
            };
            let (states, actions) =
                sampling::rollout(condition.dynamics, &x0, horizon, &mut controller).ok()?;
            let cost = total_cost(condition.cost, &states, &actions);
            cost.is_finite().then_some(Rollout { states, actions, cost })
        })
        .collect()
}

/// `count` rollouts of q's stochastic controller u = û + K(x − x̂) + N(0, A_t): DAGGER's
/// first dataset, before any policy exists.
pub fn oracle_rollouts(
    q: &TrajectoryDistribution,
    condition: Condition<'_>,
    count: usize,
    rng: &mut Rng,
) -> Vec<Rollout> {
    let x0_factor = sampling::gaussian_factor(condition.initial.cov());
    let a_factors: Vec<DMatrix<f64>> = q.a_cov().iter().map(sampling::gaussian_factor).collect();
    (0..count)
        .filter_map(|_| {
            let x0 = condition.initial.mean()
                + &x0_factor * sampling::standard_normal(x0_factor.ncols(), rng);
            let mut controller = |t: usize, x: &DVector<f64>| {
                q.action_mean(t, x)
                    + &a_factors[t] * sampling::standard_normal(a_factors[t].ncols(), rng)
            };
            let (states, actions) =
                sampling::rollout(condition.dynamics, &x0, q.horizon(), &mut controller).ok()?;
            let cost = total_cost(condition.cost, &states, &actions);
            cost.is_finite().then_some(Rollout { states, actions, cost })
        })
        .collect()
}

/// The cost-weighted regression weights exp(−(c_r − c_min)/τ) with τ = temperature ·
/// (mean(c) − c_min); all 1 when the costs do not spread.
pub fn cwr_weights(costs: &[f64], temperature: f64) -> Vec<f64> {
    let min = costs.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = costs.iter().sum::<f64>() / costs.len().max(1) as f64;
    let tau = temperature * (mean - min);
    if !(tau > 0.0 && tau.is_finite()) {
        return vec![1.0; costs.len()];
    }
    costs.iter().map(|c| (-(c - min) / tau).exp()).collect()
}

/// Cost-weighted regression's training set: every (x_t, u_t) of every rollout, the target
/// being the action taken, weighted by its rollout's [`cwr_weights`] (per condition) and an
/// identity metric.
pub fn cwr_training_set(
    rollouts_per_condition: &[Vec<Rollout>],
    temperature: f64,
) -> Result<FitData> {
    let mut rows: Vec<(&DVector<f64>, &DVector<f64>, usize)> = Vec::new();
    let mut groups = Vec::new();
    for rollouts in rollouts_per_condition {
        let costs: Vec<f64> = rollouts.iter().map(|r| r.cost).collect();
        for (r, w) in rollouts.iter().zip(cwr_weights(&costs, temperature)) {
            let m = r.actions.first().map(|u| u.len()).unwrap_or(0);
            groups.push(FitGroup { lambda: w, a_inv: DMatrix::identity(m, m) });
            rows.extend(r.states.iter().zip(&r.actions).map(|(x, u)| (x, u, groups.len() - 1)));
        }
    }
    build(rows, groups)
}

/// After the mean is fitted, Σπ for cost-weighted regression: the weighted mean squared
/// residual of the actions per dimension (the maximum-likelihood diagonal Gaussian), floored
/// by the policy's minimum σ.
pub fn cwr_sigma(policy: &GaussianMlpPolicy, data: &FitData) -> DVector<f64> {
    let means = policy.mean_batch(data.states());
    let m = data.action_dim();
    let mut num: DVector<f64> = DVector::zeros(m);
    let mut den = 0.0;
    for (i, &g) in data.group_of_sample().iter().enumerate() {
        let w = data.groups()[g].lambda;
        for j in 0..m {
            let r = data.targets()[(i, j)] - means[(i, j)];
            num[j] += w * r * r;
        }
        den += w;
    }
    let floor = policy.min_std();
    num.map(|v| if den > 0.0 { (v / den).sqrt().max(floor) } else { floor })
}

/// DAGGER's weight of a state: its probability density under q(x_t) relative to the density
/// at the mean, exp(−½ (x − x̂_t)ᵀ (S_t + εI)⁻¹ (x − x̂_t)).
pub fn dagger_weight(
    q: &TrajectoryDistribution,
    t: usize,
    x: &DVector<f64>,
    ridge: f64,
) -> Result<f64> {
    let n = q.state_dim();
    check::vector(|| format!("dagger state at t = {t}"), x, n)?;
    let s = &q.s_cov()[t] + DMatrix::identity(n, n) * ridge;
    let chol =
        s.cholesky().ok_or(CoreError::NotPositiveDefinite { what: "s_cov + ridge".into(), t })?;
    let d = x - &q.x_hat()[t];
    let z = chol.solve(&d);
    Ok((-0.5 * d.dot(&z)).exp())
}

/// One labelled DAGGER sample: a visited state, the oracle's action there, its weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerSample {
    /// The condition whose oracle labelled it.
    pub condition: usize,
    /// The time step.
    pub t: usize,
    /// The visited state.
    pub state: DVector<f64>,
    /// The oracle's mean action û_t + K_t (x − x̂_t).
    pub target: DVector<f64>,
    /// [`dagger_weight`].
    pub weight: f64,
}

/// Labels the states of `rollouts` with the oracle `q` of their condition.
pub fn dagger_label(
    q: &TrajectoryDistribution,
    condition: usize,
    rollouts: &[Rollout],
    ridge: f64,
) -> Result<Vec<DaggerSample>> {
    let mut out = Vec::new();
    for r in rollouts {
        for (t, x) in r.states.iter().enumerate() {
            out.push(DaggerSample {
                condition,
                t,
                state: x.clone(),
                target: q.action_mean(t, x),
                weight: dagger_weight(q, t, x, ridge)?,
            });
        }
    }
    Ok(out)
}

/// DAGGER's training set: the aggregated samples, each weighted by its probability under its
/// condition's trajectory distribution, with the oracle's metric A_t⁻¹.
pub fn dagger_training_set(
    samples: &[DaggerSample],
    oracles: &[TrajectoryDistribution],
) -> Result<FitData> {
    let mut a_inv: Vec<Vec<Option<DMatrix<f64>>>> =
        oracles.iter().map(|q| vec![None; q.horizon()]).collect();
    let mut rows = Vec::with_capacity(samples.len());
    let mut groups = Vec::with_capacity(samples.len());
    for s in samples {
        let q = oracles.get(s.condition).ok_or_else(|| CoreError::InvalidParameter {
            name: "dagger sample condition".into(),
            reason: format!("{} has no oracle", s.condition),
        })?;
        let slot = &mut a_inv[s.condition][s.t];
        if slot.is_none() {
            let inv = q.a_cov()[s.t].clone().cholesky().map(|c| c.inverse());
            *slot =
                Some(inv.ok_or(CoreError::NotPositiveDefinite {
                    what: "oracle a_cov".into(),
                    t: s.t,
                })?);
        }
        let metric = slot.clone().expect("filled just above");
        groups.push(FitGroup { lambda: s.weight, a_inv: metric });
        rows.push((&s.state, &s.target, groups.len() - 1));
    }
    build(rows, groups)
}

fn build(
    rows: Vec<(&DVector<f64>, &DVector<f64>, usize)>,
    groups: Vec<FitGroup>,
) -> Result<FitData> {
    let (n, m) = rows.first().map(|(x, u, _)| (x.len(), u.len())).unwrap_or((0, 0));
    let mut states = DMatrix::zeros(rows.len(), n);
    let mut targets = DMatrix::zeros(rows.len(), m);
    let mut group_of_sample = Vec::with_capacity(rows.len());
    for (i, (x, u, g)) in rows.into_iter().enumerate() {
        check::vector(|| format!("training state {i}"), x, n)?;
        check::vector(|| format!("training target {i}"), u, m)?;
        states.row_mut(i).tr_copy_from(x);
        targets.row_mut(i).tr_copy_from(u);
        group_of_sample.push(g);
    }
    FitData::new(states, targets, group_of_sample, groups)
}

fn total_cost(cost: &dyn Cost, states: &[DVector<f64>], actions: &[DVector<f64>]) -> f64 {
    states.iter().zip(actions).enumerate().map(|(t, (x, u))| cost.value(t, x, u)).sum()
}
