//! `Cgps`: Algorithm 1 as a state machine that an in-process driver or a coordinator drives.

mod pretrain;

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::Algorithm;
use super::baselines::{self, DaggerSample};
use super::config::CgpsConfig;
use super::job::{TrajectoryJob, TrajectoryResult};
use super::record::{Evaluation, IterationRecord, IterationTimings};
use super::rollout::policy_cost;
use super::tube;
use crate::duals::{Duals, LambdaStats};
use crate::error::{CoreError, Result};
use crate::fit::{self, FitData, FitGroup, FitReport};
use crate::kl;
use crate::policy::GaussianMlpPolicy;
use crate::problem::{Problem, Split};
use crate::rng::{self, StreamPurpose};
use crate::trajectory::TrajectoryDistribution;

/// Where the current iteration stands. An iteration goes
/// `jobs → apply_results → update_policy → update_duals → evaluate → finish_iteration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    AwaitingResults,
    ResultsApplied,
    PolicyUpdated,
    DualsUpdated,
}

/// Work in progress within one iteration; never checkpointed, because a checkpoint is taken
/// between iterations and a restarted iteration recomputes the same values bitwise.
#[derive(Debug, Clone)]
struct Pending {
    phase: Phase,
    started: Instant,
    results: Vec<TrajectoryResult>,
    timings: IterationTimings,
    fit_loss: f64,
    kl: Vec<f64>,
    lambda: LambdaStats,
}

impl Pending {
    fn new() -> Self {
        Self {
            phase: Phase::AwaitingResults,
            started: Instant::now(),
            results: Vec::new(),
            timings: IterationTimings::default(),
            fit_loss: 0.0,
            kl: Vec::new(),
            lambda: LambdaStats { min: 0.0, mean: 0.0, max: 0.0 },
        }
    }
}

/// The state of a run of Algorithm 1: θ and Σπ, λ, every q_i, the iteration counter and the
/// history of records.
///
/// Serializing a `Cgps` between iterations gives a complete checkpoint: random streams derive
/// from `(seed, iteration, condition)`, so there is no generator state to save.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Cgps {
    config: CgpsConfig,
    state_dim: usize,
    action_dim: usize,
    horizon: usize,
    iteration: u64,
    q: Vec<TrajectoryDistribution>,
    policy: GaussianMlpPolicy,
    policy_fitted: bool,
    duals: Duals,
    history: Vec<IterationRecord>,
    /// DAGGER's aggregated dataset (empty for the other algorithms).
    #[serde(default)]
    dagger_data: Vec<DaggerSample>,
    #[serde(skip)]
    pending: Option<Pending>,
}

impl Cgps {
    /// Starts a run from the initial trajectory distributions (line 1 of Algorithm 1).
    ///
    /// `policy_inputs` are the state entries the policy sees.
    pub fn new(
        config: CgpsConfig,
        initial_q: Vec<TrajectoryDistribution>,
        state_dim: usize,
        action_dim: usize,
        policy_inputs: Vec<usize>,
    ) -> Result<Self> {
        config.validate()?;
        let horizon = check_initial(&initial_q, state_dim, action_dim)?;
        let policy = fresh_policy(&config, state_dim, action_dim, policy_inputs)?;
        Self::assemble(config, initial_q, state_dim, action_dim, horizon, policy)
    }

    /// A run at iteration 0 with checked q_i of horizon `horizon` and this policy (not yet
    /// fitted).
    fn assemble(
        config: CgpsConfig,
        q: Vec<TrajectoryDistribution>,
        state_dim: usize,
        action_dim: usize,
        horizon: usize,
        policy: GaussianMlpPolicy,
    ) -> Result<Self> {
        let duals = Duals::new(q.len(), horizon, &config.duals)?;
        Ok(Self {
            config,
            state_dim,
            action_dim,
            horizon,
            iteration: 0,
            q,
            policy,
            policy_fitted: false,
            duals,
            history: Vec::new(),
            dagger_data: Vec::new(),
            pending: None,
        })
    }

    /// The run's configuration.
    pub fn config(&self) -> &CgpsConfig {
        &self.config
    }

    /// The number of completed iterations (also the index of the next one).
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// Whether all configured iterations are done.
    pub fn is_finished(&self) -> bool {
        self.iteration >= self.config.iterations
    }

    /// The number of training conditions M.
    pub fn num_conditions(&self) -> usize {
        self.q.len()
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The current trajectory distributions q_i.
    pub fn trajectories(&self) -> &[TrajectoryDistribution] {
        &self.q
    }

    /// The current policy, once it has been fitted at least once.
    pub fn policy(&self) -> Option<&GaussianMlpPolicy> {
        self.policy_fitted.then_some(&self.policy)
    }

    /// The dual variables.
    pub fn duals(&self) -> &Duals {
        &self.duals
    }

    /// One record per completed iteration.
    pub fn history(&self) -> &[IterationRecord] {
        &self.history
    }

    /// The cost multiplier of the current iteration.
    pub fn cost_scale(&self) -> f64 {
        self.config.cost_schedule.scale(self.iteration)
    }

    /// The jobs of the current iteration, one per training condition (line 3 of Algorithm 1).
    ///
    /// Calling it starts the iteration; calling it again restarts it (e.g. after a coordinator
    /// restart) and gives the same jobs.
    pub fn jobs(&mut self) -> Result<Vec<TrajectoryJob>> {
        if self.is_finished() {
            return Err(CoreError::OutOfOrder {
                step: "jobs".into(),
                needs: "an unfinished run".into(),
            });
        }
        self.pending = Some(Pending::new());
        let algorithm = self.config.algorithm;
        // Cost-weighted regression starts from the random initial policy's own rollouts.
        let policy = match algorithm {
            Algorithm::CostWeightedRegression => Some(self.policy.clone()),
            _ => self.policy().cloned(),
        };
        let rollouts = match algorithm {
            Algorithm::CostWeightedRegression => {
                self.config.baselines.cwr_rollouts.div_ceil(self.q.len())
            }
            Algorithm::Dagger => self.config.baselines.dagger_rollouts,
            Algorithm::Cgps | Algorithm::NoConstraint => 0,
        };
        let cost_scale = self.cost_scale();
        Ok((0..self.q.len())
            .map(|i| TrajectoryJob {
                iteration: self.iteration,
                condition: i,
                seed: self.config.seed,
                algorithm: self.config.algorithm,
                q: self.q[i].clone(),
                policy: policy.clone(),
                lambda: self.duals.lambda(i).to_vec(),
                cost_scale,
                inner_iterations: self.config.inner_iterations,
                samples: self.config.samples_per_condition,
                sample_source: self.config.sample_source,
                traj_opt: self.config.traj_opt.clone(),
                rollouts,
                baselines: self.config.baselines.clone(),
            })
            .collect())
    }

    /// Takes the results of this iteration's jobs, exactly one per condition, in any order.
    pub fn apply_results(&mut self, mut results: Vec<TrajectoryResult>) -> Result<()> {
        self.take_pending(Phase::AwaitingResults, "apply_results", "jobs()")
            .map(|p| self.pending = Some(p))?;
        results.sort_by_key(|r| r.condition);
        let conditions: Vec<usize> = results.iter().map(|r| r.condition).collect();
        if conditions != (0..self.q.len()).collect::<Vec<_>>() {
            return Err(CoreError::DimensionMismatch {
                what: "results".into(),
                expected: format!("one result for each of conditions 0..{}", self.q.len()),
                got: format!("conditions {conditions:?}"),
            });
        }
        for r in &results {
            if r.iteration != self.iteration {
                return Err(CoreError::InvalidParameter {
                    name: "results.iteration".into(),
                    reason: format!(
                        "result of iteration {} in iteration {}",
                        r.iteration, self.iteration
                    ),
                });
            }
            let q = &r.q;
            if q.horizon() != self.horizon
                || q.state_dim() != self.state_dim
                || q.action_dim() != self.action_dim
            {
                return Err(CoreError::DimensionMismatch {
                    what: format!("results[{}].q", r.condition),
                    expected: format!(
                        "T = {}, n = {}, m = {}",
                        self.horizon, self.state_dim, self.action_dim
                    ),
                    got: format!(
                        "T = {}, n = {}, m = {}",
                        q.horizon(),
                        q.state_dim(),
                        q.action_dim()
                    ),
                });
            }
            self.check_samples(r)?;
        }
        let mut pending = self.take_pending(Phase::AwaitingResults, "apply_results", "jobs()")?;
        for r in &results {
            pending.timings.traj_opt += r.timings.traj_opt;
            pending.timings.linearize += r.timings.linearize;
            pending.timings.sampling += r.timings.sampling;
        }
        pending.timings.jobs_wall = pending.started.elapsed().as_secs_f64();
        for r in &results {
            self.q[r.condition] = r.q.clone();
        }
        if let Some(tube) = &self.config.tube {
            tube::keep_in_tube(
                &mut results,
                self.config.algorithm,
                self.config.sample_source,
                tube,
            )?;
        }
        pending.results = results;
        pending.phase = Phase::ResultsApplied;
        self.pending = Some(pending);
        Ok(())
    }

    /// Fits θ to the samples of every q_i (line 4 of Algorithm 1, Section 3.2), or, for the
    /// baselines, to their rollouts.
    pub fn update_policy(&mut self) -> Result<FitReport> {
        let start = Instant::now();
        let mut pending =
            self.take_pending(Phase::ResultsApplied, "update_policy", "apply_results()")?;
        let data = match self.config.algorithm {
            Algorithm::Cgps | Algorithm::NoConstraint => {
                self.trajectory_training_set(&pending.results)?
            }
            Algorithm::CostWeightedRegression => {
                let rollouts: Vec<_> = pending.results.iter().map(|r| r.rollouts.clone()).collect();
                baselines::cwr_training_set(&rollouts, self.config.baselines.cwr_temperature)?
            }
            Algorithm::Dagger => {
                for r in &pending.results {
                    let ridge = self.config.baselines.dagger_state_ridge;
                    let labelled = baselines::dagger_label(
                        &self.q[r.condition],
                        r.condition,
                        &r.rollouts,
                        ridge,
                    )?;
                    self.dagger_data.extend(labelled);
                }
                baselines::dagger_training_set(&self.dagger_data, &self.q)?
            }
        };
        let report = fit::fit_policy(&mut self.policy, &data, &self.config.fit)?;
        if self.config.algorithm == Algorithm::CostWeightedRegression {
            let sigma = baselines::cwr_sigma(&self.policy, &data);
            self.policy.set_sigma_diag(sigma)?;
        }
        self.policy_fitted = true;
        pending.fit_loss = report.loss_after;
        pending.timings.fit = start.elapsed().as_secs_f64();
        pending.phase = Phase::PolicyUpdated;
        self.pending = Some(pending);
        Ok(report)
    }

    /// The CGPS training set: each (condition, t) is one group of samples x_ti with targets
    /// K_t x_ti + k_t and weight λ_t A_t⁻¹ (CGPS) or A_t⁻¹ (no constraint). The λ are divided
    /// by their mean: the minimizer is unchanged, and the fit's tolerances then do not depend
    /// on the duals' magnitude.
    fn trajectory_training_set(&self, results: &[TrajectoryResult]) -> Result<FitData> {
        let constrained = self.config.algorithm.constrained();
        let mean_lambda = self.duals.stats().mean;
        let (n, m) = (self.state_dim, self.action_dim);
        let total: usize =
            results.iter().map(|r| r.samples.iter().map(DMatrix::ncols).sum::<usize>()).sum();
        let mut states = DMatrix::zeros(total, n);
        let mut targets = DMatrix::zeros(total, m);
        let mut group_of_sample = Vec::with_capacity(total);
        let mut groups = Vec::with_capacity(results.len() * self.horizon);
        let mut row = 0;
        // One sample at a time through `action_mean`, as a vector: the targets are then the
        // same bits as for samples held one vector each.
        let mut x = DVector::zeros(n);
        for r in results {
            let lambda = self.duals.lambda(r.condition);
            for (t, xs) in r.samples.iter().enumerate() {
                let a_inv =
                    r.q.a_cov()[t].clone().cholesky().map(|c| c.inverse()).ok_or_else(|| {
                        CoreError::NotPositiveDefinite {
                            what: format!("q[{}].a_cov", r.condition),
                            t,
                        }
                    })?;
                let weight =
                    if constrained && mean_lambda > 0.0 { lambda[t] / mean_lambda } else { 1.0 };
                groups.push(FitGroup { lambda: weight, a_inv });
                for x_j in xs.column_iter() {
                    x.copy_from(&x_j);
                    states.row_mut(row).tr_copy_from(&x);
                    targets.row_mut(row).tr_copy_from(&r.q.action_mean(t, &x));
                    group_of_sample.push(groups.len() - 1);
                    row += 1;
                }
            }
        }
        FitData::new(states, targets, group_of_sample, groups)
    }

    /// Checks a result's samples (CGPS) or rollouts (baselines): shapes and finiteness.
    fn check_samples(&self, r: &TrajectoryResult) -> Result<()> {
        let c = r.condition;
        if self.config.algorithm.optimizes_trajectories() {
            crate::check::count(&format!("results[{c}].samples"), &r.samples, self.horizon)?;
            for (t, xs) in r.samples.iter().enumerate() {
                if xs.ncols() == 0 {
                    return Err(CoreError::Empty { what: format!("results[{c}].samples[{t}]") });
                }
                if xs.nrows() != self.state_dim {
                    return Err(CoreError::DimensionMismatch {
                        what: format!("results[{c}].samples[{t}]"),
                        expected: format!("{} states per sample", self.state_dim),
                        got: format!("{} states per sample", xs.nrows()),
                    });
                }
                // Column j is sample j (column-major storage, so each is a contiguous slice).
                for (j, x) in xs.as_slice().chunks_exact(self.state_dim.max(1)).enumerate() {
                    crate::check::finite(|| format!("results[{c}].samples[{t}][{j}]"), x)?;
                }
            }
            return Ok(());
        }
        if r.rollouts.is_empty() {
            return Err(CoreError::Empty { what: format!("results[{c}].rollouts") });
        }
        for (k, ro) in r.rollouts.iter().enumerate() {
            crate::check::count(
                &format!("results[{c}].rollouts[{k}].states"),
                &ro.states,
                self.horizon,
            )?;
            crate::check::count(
                &format!("results[{c}].rollouts[{k}].actions"),
                &ro.actions,
                self.horizon,
            )?;
            for (t, (x, u)) in ro.states.iter().zip(&ro.actions).enumerate() {
                crate::check::vector(
                    || format!("results[{c}].rollouts[{k}].states[{t}]"),
                    x,
                    self.state_dim,
                )?;
                crate::check::vector(
                    || format!("results[{c}].rollouts[{k}].actions[{t}]"),
                    u,
                    self.action_dim,
                )?;
            }
            crate::check::finite(|| format!("results[{c}].rollouts[{k}].cost"), &[ro.cost])?;
        }
        Ok(())
    }

    /// Estimates D_KL(q(x_t)π(u_t|x_t) ‖ q(x_t,u_t)) from the samples with the new policy and
    /// raises λ by Eq. 2 (held at its initial value for the unconstrained ablation).
    pub fn update_duals(&mut self) -> Result<LambdaStats> {
        let start = Instant::now();
        let constrained = self.config.algorithm.constrained();
        let mut pending =
            self.take_pending(Phase::PolicyUpdated, "update_duals", "update_policy()")?;
        let policy = &self.policy;
        let kls: Vec<Vec<f64>> = pending
            .results
            .par_iter()
            .map(|r| kl::policy_kl_all(policy, &r.q, &states_per_step(r)))
            .collect::<Result<_>>()?;
        if constrained {
            for (i, kl_t) in kls.iter().enumerate() {
                self.duals.update(i, kl_t, &self.config.duals)?;
            }
        }
        pending.kl = kls.iter().map(|k| k.iter().sum::<f64>() / k.len().max(1) as f64).collect();
        pending.lambda = self.duals.stats();
        pending.timings.duals = start.elapsed().as_secs_f64();
        pending.phase = Phase::DualsUpdated;
        let stats = pending.lambda;
        self.pending = Some(pending);
        Ok(stats)
    }

    /// Rolls out the deterministic policy (noise removed) on every training and held-out
    /// condition of `problem`, in parallel.
    pub fn evaluate(&self, problem: &dyn Problem) -> Result<Evaluation> {
        let Some(policy) = self.policy() else {
            return Err(CoreError::OutOfOrder {
                step: "evaluate".into(),
                needs: "a fitted policy".into(),
            });
        };
        let cost_on = |split| -> Vec<f64> {
            (0..problem.num_conditions(split))
                .into_par_iter()
                .map(|i| policy_cost(problem, split, i, policy))
                .collect()
        };
        Ok(Evaluation { train_cost: cost_on(Split::Train), test_cost: cost_on(Split::Test) })
    }

    /// Closes the iteration with the policy's evaluation: records it, and advances the
    /// iteration counter. Returns the new record.
    pub fn finish_iteration(&mut self, evaluation: Evaluation) -> Result<&IterationRecord> {
        let cost_scale = self.cost_scale();
        let mut pending =
            self.take_pending(Phase::DualsUpdated, "finish_iteration", "update_duals()")?;
        let mut timings = pending.timings;
        timings.total = pending.started.elapsed().as_secs_f64();
        timings.evaluate =
            (timings.total - timings.jobs_wall - timings.fit - timings.duals).max(0.0);
        let record = IterationRecord {
            iteration: self.iteration,
            cost_q: pending.results.iter().map(|r| r.nominal_cost).collect(),
            cost_policy: evaluation.train_cost,
            cost_policy_test: evaluation.test_cost,
            kl: std::mem::take(&mut pending.kl),
            lambda: pending.lambda,
            cost_scale,
            fit_loss: pending.fit_loss,
            timings,
        };
        self.iteration += 1;
        self.history.push(record);
        Ok(self.history.last().expect("a record was just pushed"))
    }

    /// Takes the pending iteration out if it is in `phase`. The step puts it back when it
    /// succeeds; a failed step leaves none, so the iteration restarts from [`Self::jobs`].
    fn take_pending(&mut self, phase: Phase, step: &str, needs: &str) -> Result<Pending> {
        match self.pending.take() {
            Some(p) if p.phase == phase => Ok(p),
            other => {
                self.pending = other;
                Err(CoreError::OutOfOrder { step: step.into(), needs: needs.into() })
            }
        }
    }
}

/// The states of a result grouped by time step, n × N each with one sample per column: its
/// samples, or its rollouts' states.
fn states_per_step(r: &TrajectoryResult) -> std::borrow::Cow<'_, [DMatrix<f64>]> {
    if r.rollouts.is_empty() {
        return std::borrow::Cow::Borrowed(&r.samples);
    }
    let (n, horizon) = (r.q.state_dim(), r.q.horizon());
    std::borrow::Cow::Owned(
        (0..horizon)
            .map(|t| DMatrix::from_fn(n, r.rollouts.len(), |i, j| r.rollouts[j].states[t][i]))
            .collect(),
    )
}

/// The horizon of the initial q_i, once every one has it and the given dimensions.
fn check_initial(
    q: &[TrajectoryDistribution],
    state_dim: usize,
    action_dim: usize,
) -> Result<usize> {
    let Some(first) = q.first() else {
        return Err(CoreError::Empty { what: "initial trajectory distributions".into() });
    };
    let horizon = first.horizon();
    for (i, q) in q.iter().enumerate() {
        if q.state_dim() != state_dim || q.action_dim() != action_dim || q.horizon() != horizon {
            return Err(CoreError::DimensionMismatch {
                what: format!("initial_q[{i}]"),
                expected: format!("T = {horizon}, n = {state_dim}, m = {action_dim}"),
                got: format!("T = {}, n = {}, m = {}", q.horizon(), q.state_dim(), q.action_dim()),
            });
        }
    }
    Ok(horizon)
}

/// The run's initial policy: fresh weights from the seed's policy stream.
fn fresh_policy(
    config: &CgpsConfig,
    state_dim: usize,
    action_dim: usize,
    policy_inputs: Vec<usize>,
) -> Result<GaussianMlpPolicy> {
    let mut init_rng = rng::stream(config.seed, 0, 0, StreamPurpose::PolicyInit);
    GaussianMlpPolicy::new(&config.policy, state_dim, action_dim, policy_inputs, &mut init_rng)
}
