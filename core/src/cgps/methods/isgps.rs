//! Importance-sampled guided policy search (ISGPS, Levine & Koltun, ICML 2013) and its adapted
//! variant, the paper's baselines for a policy search guided by samples rather than by a
//! constraint.
//!
//! Each condition keeps a pool of sample paths: guiding samples from its guiding distribution
//! (the initial trajectory distribution q_i, a maximum-entropy iLQG solution or the tracked
//! demonstration) and on-policy samples of every policy tried. The policy minimizes the
//! regularized importance-sampled cost (`isgps_objective`)
//!
//!   Φ(θ) = Σ_t [ (1/Z_t) Σ_j w_t^j ℓ_t^j − w_r log Z_t ],  w_t^j = π_θ(ζ^j_{0:t}) / q(ζ^j_{0:t}),
//!
//! with q the mixture of the distributions that produced the pool's samples, and ℓ in units of
//! the condition's mean per-step guiding cost (so that w_r is dimensionless). An iteration:
//!
//! 1. the jobs draw on-policy samples of the candidate policy (at iteration 0, the guiding
//!    samples; the candidate is then the maximum-likelihood fit to them). The adapted variant's
//!    jobs first re-optimize q_i toward the candidate, by maximum-entropy iLQG on ℓ − log π_θ,
//!    and draw new guiding samples from it;
//! 2. the candidate is accepted as the best policy θ* if its sampled cost (the mean cost of
//!    its new samples) is below θ*'s, and w_r is lowered; otherwise θ* stays and w_r rises;
//! 3. the pool keeps every guiding sample of the initial and the latest guiding distribution
//!    and the lowest-cost on-policy samples, and Φ is minimized from θ* by L-BFGS: the result
//!    is the next candidate. The last iteration returns θ* instead.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::Method;
use super::PolicyUpdate;
use super::cost_weighted_regression::{build, cwr_sigma};
use super::isgps_objective::{
    PathPool, PhiObjective, PhiSolve, log_likelihood, minimize_phi, phi_params,
};
use crate::cgps::CgpsConfig;
use crate::cgps::job::{JobWork, Objective, OptimizeWork, RolloutWork, TrajectoryResult};
use crate::cgps::rollout::Rollout;
use crate::cgps::state::RunState;
use crate::error::{CoreError, Result};
use crate::fit::{self, FitGroup, FitReport};
use crate::policy::GaussianMlpPolicy;
use crate::trajectory::TrajectoryDistribution;

/// ISGPS or adapted ISGPS, with its sample pools, w_r and the best policy so far.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Isgps {
    /// Whether the guiding distributions are re-optimized toward the policy (adapted ISGPS).
    adapted: bool,
    /// The regularizer's weight w_r now.
    w_r: f64,
    /// One pool per condition (empty before the first iteration's results).
    pools: Vec<Pool>,
    /// θ* and its sampled cost, once a candidate has been sampled.
    best: Option<Box<Accepted>>,
}

/// The best policy so far and the mean cost of its samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Accepted {
    policy: GaussianMlpPolicy,
    cost: f64,
}

/// A distribution that produced samples of a pool.
#[derive(Debug, Clone, Serialize, Deserialize)]
enum Source {
    /// A guiding distribution: q_i's controller u ~ N(û_t + K_t (x − x̂_t), A_t).
    Guiding(TrajectoryDistribution),
    /// A sampled policy.
    Policy(GaussianMlpPolicy),
}

/// One condition's samples and the distributions that produced them.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Pool {
    sources: Vec<Source>,
    paths: Vec<Path>,
    /// The mean per-step cost of the condition's first guiding samples: Φ sees the costs in
    /// this unit, so that w_r is dimensionless and one setting means the same on every task.
    cost_unit: f64,
}

/// One sample path with its log density under every source of its pool.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Path {
    /// The index of the source that drew it.
    source: usize,
    rollout: Rollout,
    /// log q_s(ζ_{0:t}) = Σ_{t' ≤ t} log q_s(u_t' | x_t'), per source s of the pool (same order),
    /// length T each.
    log_density: Vec<Vec<f64>>,
}

impl Isgps {
    /// A fresh run of ISGPS (`adapted = false`) or adapted ISGPS.
    pub fn new(adapted: bool, config: &CgpsConfig) -> Self {
        Self { adapted, w_r: config.isgps.w_r, pools: Vec::new(), best: None }
    }
}

impl Method for Isgps {
    /// The first iteration: guiding samples of q_i. Later: samples of the candidate policy,
    /// after (for the adapted variant) re-optimizing q_i toward it and drawing new guiding
    /// samples.
    fn work(&self, run: &RunState, _i: usize) -> JobWork {
        let params = &run.config.isgps;
        let guiding = RolloutWork { policy: None, count: params.guiding_samples };
        // The pools are empty until the guiding samples are in, whatever policy the run
        // started with (a task may start from a policy fitted to a demonstration).
        if self.pools.is_empty() {
            return JobWork::Rollouts(guiding);
        }
        let policy = &run.policy;
        let on_policy = RolloutWork { policy: Some(policy.clone()), count: params.policy_samples };
        if !self.adapted {
            return JobWork::Rollouts(on_policy);
        }
        let config = &run.config;
        JobWork::Optimize(OptimizeWork {
            objective: Objective::PolicyLikelihood(Box::new(policy.clone())),
            cost_scale: run.cost_scale(),
            iterations: config.inner_iterations,
            samples: 0,
            sample_source: config.sample_source,
            traj_opt: config.traj_opt.clone(),
            rollouts: vec![guiding, on_policy],
        })
    }

    /// Unused: ISGPS does not fit a weighted training set but minimizes Φ
    /// ([`Method::update_policy`] below).
    fn training_set(
        &mut self,
        _run: &RunState,
        _results: &[TrajectoryResult],
    ) -> Result<fit::FitData> {
        Err(CoreError::OutOfOrder {
            step: "ISGPS training set".into(),
            needs: "the importance-sampled objective instead".into(),
        })
    }

    fn update_policy(
        &mut self,
        run: &RunState,
        results: &[TrajectoryResult],
        policy: &mut GaussianMlpPolicy,
    ) -> Result<PolicyUpdate> {
        let start = std::time::Instant::now();
        let params = &run.config.isgps;
        let last = run.iteration + 1 >= run.config.iterations;
        if self.pools.is_empty() {
            self.pools = vec![Pool::default(); results.len()];
            return self.initialize(run, results, policy, start);
        }
        let candidate = run.policy.clone();

        // Step 1: the new samples into the pools.
        let mut sampled_cost = 0.0;
        for r in results {
            let draws = split_draws(r)?;
            let pool = &mut self.pools[r.condition];
            let on_policy = if self.adapted {
                let [guiding, on_policy] = draws.as_slice() else {
                    return Err(draw_count_error(r.condition, 2, draws.len()));
                };
                pool.add(Source::Guiding(r.q.clone()), guiding)?;
                on_policy
            } else {
                let [on_policy] = draws.as_slice() else {
                    return Err(draw_count_error(r.condition, 1, draws.len()));
                };
                on_policy
            };
            sampled_cost +=
                on_policy.iter().map(|ro| ro.cost).sum::<f64>() / on_policy.len() as f64;
            pool.add(Source::Policy(candidate.clone()), on_policy)?;
        }
        sampled_cost /= results.len() as f64;

        // Step 2: accept or reject the candidate.
        let improved = self.best.as_ref().is_none_or(|b| sampled_cost < b.cost);
        if improved {
            self.best = Some(Box::new(Accepted { policy: candidate, cost: sampled_cost }));
            self.w_r = (self.w_r / params.w_r_factor).max(params.w_r_min);
        } else {
            self.w_r = (self.w_r * params.w_r_factor).min(params.w_r_max);
        }
        for pool in &mut self.pools {
            pool.trim(params.active_policy_samples);
        }
        let best = self.best.as_ref().map(|b| b.policy.clone()).unwrap_or_else(|| policy.clone());

        // Step 3: the next candidate minimizes Φ from θ*; the last iteration returns θ*.
        let pools = self.path_pools(run.horizon)?;
        let rows = pools.iter().map(|p| p.costs.len()).sum();
        let solve = PhiSolve {
            max_iterations: params.max_iterations,
            lbfgs_memory: run.config.fit.lbfgs_memory,
            tolerance: run.config.fit.tolerance,
            l2: run.config.fit.l2,
        };
        if last {
            let objective = PhiObjective::new(&best, pools, self.w_r, solve.l2)?;
            let theta = phi_params(&best);
            let (phi, _) = objective.evaluate(&theta);
            let ess = objective.effective_sample_sizes(&theta);
            *policy = best;
            let termination = "the last iteration returns the best policy".to_string();
            let report = phi_report(phi, phi, 0, termination, rows, start);
            return Ok(PolicyUpdate { report, effective_sample_size: ess });
        }
        let (next, phi) = minimize_phi(&best, pools, self.w_r, &solve)?;
        *policy = next;
        let termination = format!("L-BFGS on Φ with w_r = {:e}", self.w_r);
        let report =
            phi_report(phi.phi_before, phi.phi_after, phi.iterations, termination, rows, start);
        Ok(PolicyUpdate { report, effective_sample_size: phi.ess })
    }
}

impl Isgps {
    /// Iteration 0: the guiding samples into the pools, and the first candidate fitted to them
    /// by maximum likelihood (mean by least squares on the actions taken, Σπ the residual).
    fn initialize(
        &mut self,
        run: &RunState,
        results: &[TrajectoryResult],
        policy: &mut GaussianMlpPolicy,
        start: std::time::Instant,
    ) -> Result<PolicyUpdate> {
        let m = run.action_dim;
        let mut rows = Vec::new();
        for r in results {
            let draws = split_draws(r)?;
            let [guiding] = draws.as_slice() else {
                return Err(draw_count_error(r.condition, 1, draws.len()));
            };
            let pool = &mut self.pools[r.condition];
            pool.add(Source::Guiding(r.q.clone()), guiding)?;
            let steps = (guiding.len() * run.horizon) as f64;
            let unit = guiding.iter().map(|ro| ro.cost).sum::<f64>() / steps;
            pool.cost_unit = if unit.is_finite() && unit > 0.0 { unit } else { 1.0 };
            for ro in *guiding {
                rows.extend(ro.states.iter().zip(&ro.actions).map(|(x, u)| (x, u, 0)));
            }
        }
        let data = build(rows, vec![FitGroup { lambda: 1.0, a_inv: DMatrix::identity(m, m) }])?;
        let mut report = fit::fit_policy(policy, &data, &run.config.fit)?;
        policy.set_sigma_diag(cwr_sigma(policy, &data))?;
        let pools = self.path_pools(run.horizon)?;
        let objective = PhiObjective::new(policy, pools, self.w_r, run.config.fit.l2)?;
        let ess = objective.effective_sample_sizes(&phi_params(policy));
        report.seconds = start.elapsed().as_secs_f64();
        Ok(PolicyUpdate { report, effective_sample_size: ess })
    }

    /// Every pool as the objective takes it, with the mixture density of its paths.
    fn path_pools(&self, horizon: usize) -> Result<Vec<PathPool>> {
        self.pools.iter().map(|p| p.path_pool(horizon)).collect()
    }
}

impl Pool {
    /// Adds a source and the paths it drew, with their densities under every source and the
    /// existing paths' densities under the new one.
    fn add(&mut self, source: Source, rollouts: &[Rollout]) -> Result<()> {
        for path in &mut self.paths {
            path.log_density.push(source.log_density(&path.rollout)?);
        }
        self.sources.push(source);
        let index = self.sources.len() - 1;
        for rollout in rollouts {
            let log_density =
                self.sources.iter().map(|s| s.log_density(rollout)).collect::<Result<_>>()?;
            self.paths.push(Path { source: index, rollout: rollout.clone(), log_density });
        }
        Ok(())
    }

    /// Keeps the guiding samples of the first and of the latest guiding distribution and the
    /// `keep` lowest-cost on-policy samples (ties by age), then drops the sources left with no
    /// sample, which weigh nothing in the mixture.
    fn trim(&mut self, keep: usize) {
        let guiding: Vec<usize> = (0..self.sources.len())
            .filter(|&s| matches!(self.sources[s], Source::Guiding(_)))
            .collect();
        let kept_guiding = [guiding.first().copied(), guiding.last().copied()];
        let mut on_policy: Vec<usize> = (0..self.paths.len())
            .filter(|&j| matches!(self.sources[self.paths[j].source], Source::Policy(_)))
            .collect();
        on_policy
            .sort_by(|&a, &b| self.paths[a].rollout.cost.total_cmp(&self.paths[b].rollout.cost));
        on_policy.truncate(keep);
        let mut keep_path = vec![false; self.paths.len()];
        for j in on_policy {
            keep_path[j] = true;
        }
        for (j, path) in self.paths.iter().enumerate() {
            if kept_guiding.contains(&Some(path.source)) {
                keep_path[j] = true;
            }
        }
        let paths = std::mem::take(&mut self.paths);
        let mut paths: Vec<Path> =
            paths.into_iter().zip(keep_path).filter_map(|(p, k)| k.then_some(p)).collect();
        let mut used = vec![false; self.sources.len()];
        for p in &paths {
            used[p.source] = true;
        }
        let mut new_index = vec![usize::MAX; self.sources.len()];
        let sources = std::mem::take(&mut self.sources);
        for (s, source) in sources.into_iter().enumerate() {
            if used[s] {
                new_index[s] = self.sources.len();
                self.sources.push(source);
            }
        }
        for p in &mut paths {
            p.source = new_index[p.source];
            let densities = std::mem::take(&mut p.log_density);
            p.log_density =
                densities.into_iter().zip(&used).filter_map(|(d, &u)| u.then_some(d)).collect();
        }
        self.paths = paths;
    }

    /// The pool with log q(ζ_{0:t}) of the mixture Σ_s (n_s / N) q_s, n_s the paths drawn by
    /// source s (the balance heuristic of multiple importance sampling; the uniform mixture
    /// when every source drew as many).
    fn path_pool(&self, horizon: usize) -> Result<PathPool> {
        let count = self.paths.len();
        let (n, m) = match self.paths.first() {
            Some(p) => (p.rollout.states[0].len(), p.rollout.actions[0].len()),
            None => return Err(CoreError::Empty { what: "ISGPS sample pool".into() }),
        };
        let mut drawn = vec![0usize; self.sources.len()];
        for p in &self.paths {
            drawn[p.source] += 1;
        }
        let log_share: Vec<f64> = drawn.iter().map(|&c| (c as f64 / count as f64).ln()).collect();
        let rows = count * horizon;
        let mut states = DMatrix::zeros(rows, n);
        let mut actions = DMatrix::zeros(rows, m);
        let mut costs = Vec::with_capacity(rows);
        let mut log_q = Vec::with_capacity(rows);
        for (j, p) in self.paths.iter().enumerate() {
            for t in 0..horizon {
                let row = j * horizon + t;
                states.row_mut(row).tr_copy_from(&p.rollout.states[t]);
                actions.row_mut(row).tr_copy_from(&p.rollout.actions[t]);
                costs.push(p.rollout.costs[t] / self.cost_unit);
                log_q.push(log_sum_exp(
                    p.log_density.iter().zip(&log_share).map(|(d, &share)| share + d[t]),
                ));
            }
        }
        PathPool::new(horizon, states, actions, costs, log_q)
    }
}

impl Source {
    /// log q_s(ζ_{0:t}) of a path for every t: the cumulative sum of log q_s(u_t | x_t).
    fn log_density(&self, path: &Rollout) -> Result<Vec<f64>> {
        let per_step = match self {
            Source::Policy(policy) => {
                let horizon = path.states.len();
                let (n, m) = (path.states[0].len(), path.actions[0].len());
                let states = DMatrix::from_fn(horizon, n, |t, i| path.states[t][i]);
                let actions = DMatrix::from_fn(horizon, m, |t, k| path.actions[t][k]);
                log_likelihood(policy, &states, &actions)
            }
            Source::Guiding(q) => guiding_log_density(q, path)?,
        };
        let mut total = 0.0;
        Ok(per_step
            .into_iter()
            .map(|l| {
                total += l;
                total
            })
            .collect())
    }
}

/// log N(u_t; û_t + K_t (x_t − x̂_t), A_t) of every step of a path.
fn guiding_log_density(q: &TrajectoryDistribution, path: &Rollout) -> Result<Vec<f64>> {
    let m = q.action_dim();
    let log_2pi = (2.0 * std::f64::consts::PI).ln();
    (0..q.horizon())
        .map(|t| {
            let chol = q.a_cov()[t]
                .clone()
                .cholesky()
                .ok_or(CoreError::NotPositiveDefinite { what: "guiding a_cov".into(), t })?;
            let r: DVector<f64> = &path.actions[t] - q.action_mean(t, &path.states[t]);
            let z = chol
                .l()
                .solve_lower_triangular(&r)
                .ok_or(CoreError::NotPositiveDefinite { what: "guiding a_cov".into(), t })?;
            let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
            Ok(-0.5 * (z.norm_squared() + log_det + m as f64 * log_2pi))
        })
        .collect()
}

/// log Σ exp(v), stable for values of any magnitude.
fn log_sum_exp(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let max = values.clone().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + values.map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// A result's rollouts cut into its draws.
fn split_draws(r: &TrajectoryResult) -> Result<Vec<&[Rollout]>> {
    let mut draws = Vec::with_capacity(r.rollout_draws.len());
    let mut start = 0;
    for &count in &r.rollout_draws {
        let end = start + count;
        let Some(draw) = r.rollouts.get(start..end) else {
            return Err(CoreError::DimensionMismatch {
                what: format!("results[{}].rollout_draws", r.condition),
                expected: format!("at most {} rollouts", r.rollouts.len()),
                got: format!("{:?}", r.rollout_draws),
            });
        };
        draws.push(draw);
        start = end;
    }
    Ok(draws)
}

fn draw_count_error(condition: usize, expected: usize, got: usize) -> CoreError {
    CoreError::DimensionMismatch {
        what: format!("results[{condition}].rollout_draws"),
        expected: format!("{expected} draws"),
        got: got.to_string(),
    }
}

/// A minimization of Φ reported in the fit's terms.
fn phi_report(
    before: f64,
    after: f64,
    iterations: u64,
    termination: String,
    rows: usize,
    start: std::time::Instant,
) -> FitReport {
    FitReport {
        loss_before: before,
        loss_after: after,
        iterations,
        converged: false,
        termination,
        evaluations: 0,
        samples: rows,
        unweighted_fallback: false,
        seconds: start.elapsed().as_secs_f64(),
    }
}
