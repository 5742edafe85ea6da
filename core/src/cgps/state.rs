//! `Cgps`: Algorithm 1 as a state machine that an in-process driver or a coordinator drives.

mod pretrain;

use std::time::Instant;

use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::CgpsConfig;
use super::job::{JobWork, TrajectoryJob, TrajectoryResult, ValidJob};
use super::methods::MethodState;
use super::record::{Evaluation, IterationRecord, IterationTimings};
use super::rollout::policy_cost;
use crate::duals::{Duals, LambdaStats};
use crate::error::{CoreError, Result};
use crate::fit::FitReport;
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
    /// What each condition's result must carry.
    payloads: Vec<Payload>,
    results: Vec<TrajectoryResult>,
    timings: IterationTimings,
    fit_loss: f64,
    effective_sample_size: Vec<Vec<f64>>,
    kl: Vec<f64>,
    lambda: LambdaStats,
}

impl Pending {
    fn new() -> Self {
        Self {
            phase: Phase::AwaitingResults,
            started: Instant::now(),
            payloads: Vec::new(),
            results: Vec::new(),
            timings: IterationTimings::default(),
            fit_loss: 0.0,
            effective_sample_size: Vec::new(),
            kl: Vec::new(),
            lambda: LambdaStats { min: 0.0, mean: 0.0, max: 0.0 },
        }
    }
}

/// The state of a run of Algorithm 1, whichever method drives it: the run's shared state and
/// the method's own.
///
/// Serializing a `Cgps` between iterations gives a complete checkpoint: random streams derive
/// from `(seed, iteration, condition)`, so there is no generator state to save.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Cgps {
    run: RunState,
    method: MethodState,
    #[serde(skip)]
    pending: Option<Pending>,
}

/// What every method shares and sees: θ and Σπ, λ, every q_i, the iteration counter and the
/// history of records.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct RunState {
    pub(crate) config: CgpsConfig,
    pub(crate) state_dim: usize,
    pub(crate) action_dim: usize,
    pub(crate) horizon: usize,
    pub(crate) iteration: u64,
    pub(crate) q: Vec<TrajectoryDistribution>,
    /// The policy, fitted or (before the first fit) as initialized.
    pub(crate) policy: GaussianMlpPolicy,
    pub(crate) policy_fitted: bool,
    pub(crate) duals: Duals,
    pub(crate) history: Vec<IterationRecord>,
}

impl RunState {
    /// The policy once it has been fitted at least once.
    pub(crate) fn fitted_policy(&self) -> Option<&GaussianMlpPolicy> {
        self.policy_fitted.then_some(&self.policy)
    }

    /// The cost multiplier of the current iteration.
    pub(crate) fn cost_scale(&self) -> f64 {
        self.config.cost_schedule.scale(self.iteration)
    }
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
        let method = MethodState::new(&config);
        let run = RunState {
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
        };
        Ok(Self { run, method, pending: None })
    }

    /// The run's configuration.
    pub fn config(&self) -> &CgpsConfig {
        &self.run.config
    }

    /// The number of completed iterations (also the index of the next one).
    pub fn iteration(&self) -> u64 {
        self.run.iteration
    }

    /// Whether all configured iterations are done.
    pub fn is_finished(&self) -> bool {
        self.run.iteration >= self.run.config.iterations
    }

    /// The number of training conditions M.
    pub fn num_conditions(&self) -> usize {
        self.run.q.len()
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.run.horizon
    }

    /// The current trajectory distributions q_i.
    pub fn trajectories(&self) -> &[TrajectoryDistribution] {
        &self.run.q
    }

    /// The current policy, once it has been fitted at least once.
    pub fn policy(&self) -> Option<&GaussianMlpPolicy> {
        self.run.fitted_policy()
    }

    /// The dual variables.
    pub fn duals(&self) -> &Duals {
        &self.run.duals
    }

    /// One record per completed iteration.
    pub fn history(&self) -> &[IterationRecord] {
        &self.run.history
    }

    /// The cost multiplier of the current iteration.
    pub fn cost_scale(&self) -> f64 {
        self.run.cost_scale()
    }

    /// The jobs of the current iteration, one per training condition (line 3 of Algorithm 1).
    ///
    /// Calling it starts the iteration; calling it again restarts it (e.g. after a coordinator
    /// restart) and gives the same jobs.
    pub fn jobs(&mut self) -> Result<Vec<ValidJob>> {
        if self.is_finished() {
            return Err(CoreError::OutOfOrder {
                step: "jobs".into(),
                needs: "an unfinished run".into(),
            });
        }
        let method = self.method.get();
        let jobs: Vec<ValidJob> = (0..self.run.q.len())
            .map(|i| {
                ValidJob::from_run(TrajectoryJob {
                    iteration: self.run.iteration,
                    condition: i,
                    seed: self.run.config.seed,
                    q: self.run.q[i].clone(),
                    work: method.work(&self.run, i),
                })
            })
            .collect();
        let mut pending = Pending::new();
        pending.payloads = jobs.iter().map(|j| Payload::of(&j.work)).collect();
        self.pending = Some(pending);
        Ok(jobs)
    }

    /// Takes the results of this iteration's jobs, exactly one per condition, in any order.
    pub fn apply_results(&mut self, mut results: Vec<TrajectoryResult>) -> Result<()> {
        let pending = self.take_pending(Phase::AwaitingResults, "apply_results", "jobs()")?;
        let payloads = pending.payloads.clone();
        self.pending = Some(pending);
        results.sort_by_key(|r| r.condition);
        let conditions: Vec<usize> = results.iter().map(|r| r.condition).collect();
        if conditions != (0..self.run.q.len()).collect::<Vec<_>>() {
            return Err(CoreError::DimensionMismatch {
                what: "results".into(),
                expected: format!("one result for each of conditions 0..{}", self.run.q.len()),
                got: format!("conditions {conditions:?}"),
            });
        }
        for r in &results {
            if r.iteration != self.run.iteration {
                return Err(CoreError::InvalidParameter {
                    name: "results.iteration".into(),
                    reason: format!(
                        "result of iteration {} in iteration {}",
                        r.iteration, self.run.iteration
                    ),
                });
            }
            let q = &r.q;
            if q.horizon() != self.run.horizon
                || q.state_dim() != self.run.state_dim
                || q.action_dim() != self.run.action_dim
            {
                return Err(CoreError::DimensionMismatch {
                    what: format!("results[{}].q", r.condition),
                    expected: format!(
                        "T = {}, n = {}, m = {}",
                        self.run.horizon, self.run.state_dim, self.run.action_dim
                    ),
                    got: format!(
                        "T = {}, n = {}, m = {}",
                        q.horizon(),
                        q.state_dim(),
                        q.action_dim()
                    ),
                });
            }
            self.check_payload(r, payloads[r.condition])?;
        }
        let mut pending = self.take_pending(Phase::AwaitingResults, "apply_results", "jobs()")?;
        for r in &results {
            pending.timings.traj_opt += r.timings.traj_opt;
            pending.timings.linearize += r.timings.linearize;
            pending.timings.sampling += r.timings.sampling;
        }
        pending.timings.jobs_wall = pending.started.elapsed().as_secs_f64();
        for r in &results {
            self.run.q[r.condition] = r.q.clone();
        }
        self.method.get().prepare(&self.run, &mut results)?;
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
        // The method updates a copy, so that a failed update leaves the policy unchanged.
        let mut policy = self.run.policy.clone();
        let update =
            self.method.get_mut().update_policy(&self.run, &pending.results, &mut policy)?;
        self.run.policy = policy;
        self.run.policy_fitted = true;
        let report = update.report;
        pending.fit_loss = report.loss_after;
        pending.effective_sample_size = update.effective_sample_size;
        pending.timings.fit = start.elapsed().as_secs_f64();
        pending.phase = Phase::PolicyUpdated;
        self.pending = Some(pending);
        Ok(report)
    }

    /// Checks a result's samples and rollouts against what its job asked for: shapes and
    /// finiteness.
    fn check_payload(&self, r: &TrajectoryResult, payload: Payload) -> Result<()> {
        let c = r.condition;
        if payload.samples {
            crate::check::count(&format!("results[{c}].samples"), &r.samples, self.run.horizon)?;
            for (t, xs) in r.samples.iter().enumerate() {
                if xs.ncols() == 0 {
                    return Err(CoreError::Empty { what: format!("results[{c}].samples[{t}]") });
                }
                if xs.nrows() != self.run.state_dim {
                    return Err(CoreError::DimensionMismatch {
                        what: format!("results[{c}].samples[{t}]"),
                        expected: format!("{} states per sample", self.run.state_dim),
                        got: format!("{} states per sample", xs.nrows()),
                    });
                }
                // Column j is sample j (column-major storage, so each is a contiguous slice).
                for (j, x) in xs.as_slice().chunks_exact(self.run.state_dim.max(1)).enumerate() {
                    crate::check::finite(|| format!("results[{c}].samples[{t}][{j}]"), x)?;
                }
            }
        }
        if payload.draws == 0 {
            return Ok(());
        }
        if r.rollouts.is_empty() {
            return Err(CoreError::Empty { what: format!("results[{c}].rollouts") });
        }
        crate::check::count(
            &format!("results[{c}].rollout_draws"),
            &r.rollout_draws,
            payload.draws,
        )?;
        let drawn: usize = r.rollout_draws.iter().sum();
        if drawn != r.rollouts.len() || r.rollout_draws.contains(&0) {
            return Err(CoreError::DimensionMismatch {
                what: format!("results[{c}].rollout_draws"),
                expected: format!("non-zero counts summing to {} rollouts", r.rollouts.len()),
                got: format!("{:?}", r.rollout_draws),
            });
        }
        for (k, ro) in r.rollouts.iter().enumerate() {
            let at = |what: &str| format!("results[{c}].rollouts[{k}].{what}");
            crate::check::count(&at("states"), &ro.states, self.run.horizon)?;
            crate::check::count(&at("actions"), &ro.actions, self.run.horizon)?;
            crate::check::count(&at("costs"), &ro.costs, self.run.horizon)?;
            for (t, (x, u)) in ro.states.iter().zip(&ro.actions).enumerate() {
                crate::check::vector(|| format!("{}[{t}]", at("states")), x, self.run.state_dim)?;
                crate::check::vector(|| format!("{}[{t}]", at("actions")), u, self.run.action_dim)?;
            }
            crate::check::finite(|| at("costs"), &ro.costs)?;
            crate::check::finite(|| at("cost"), &[ro.cost])?;
        }
        Ok(())
    }

    /// Estimates D_KL(q(x_t)π(u_t|x_t) ‖ q(x_t,u_t)) from the samples with the new policy and
    /// raises λ by Eq. 2 when the method does (otherwise λ stays at its initial value).
    pub fn update_duals(&mut self) -> Result<LambdaStats> {
        let start = Instant::now();
        let raises = self.method.get().raises_duals();
        let mut pending =
            self.take_pending(Phase::PolicyUpdated, "update_duals", "update_policy()")?;
        let policy = &self.run.policy;
        let kls: Vec<Vec<f64>> = pending
            .results
            .par_iter()
            .map(|r| kl::policy_kl_all(policy, &r.q, &states_per_step(r)))
            .collect::<Result<_>>()?;
        if raises {
            for (i, kl_t) in kls.iter().enumerate() {
                self.run.duals.update(i, kl_t, &self.run.config.duals)?;
            }
        }
        pending.kl = kls.iter().map(|k| k.iter().sum::<f64>() / k.len().max(1) as f64).collect();
        pending.lambda = self.run.duals.stats();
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
            iteration: self.run.iteration,
            cost_q: pending.results.iter().map(|r| r.nominal_cost).collect(),
            cost_policy: evaluation.train_cost,
            cost_policy_test: evaluation.test_cost,
            kl: std::mem::take(&mut pending.kl),
            lambda: pending.lambda,
            cost_scale,
            fit_loss: pending.fit_loss,
            effective_sample_size: std::mem::take(&mut pending.effective_sample_size),
            timings,
        };
        self.run.iteration += 1;
        self.run.history.push(record);
        Ok(self.run.history.last().expect("a record was just pushed"))
    }

    /// Lines 4–6 of Algorithm 1 once the iteration's jobs are done: applies their results,
    /// fits the policy, updates the duals, evaluates the policy on `problem` and closes the
    /// iteration. Every driver finishes an iteration with this call.
    pub fn complete_iteration(
        &mut self,
        results: Vec<TrajectoryResult>,
        problem: &dyn Problem,
    ) -> Result<IterationRecord> {
        self.apply_results(results)?;
        self.update_policy()?;
        self.update_duals()?;
        let evaluation = self.evaluate(problem)?;
        self.finish_iteration(evaluation).cloned()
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

/// What a job's result must carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Payload {
    /// Samples x_ti of q_i(x_t), one matrix per time step.
    samples: bool,
    /// The number of rollout draws.
    draws: usize,
}

impl Payload {
    fn of(work: &JobWork) -> Self {
        match work {
            JobWork::Optimize(w) => Self { samples: w.samples > 0, draws: w.rollouts.len() },
            JobWork::Rollouts(_) => Self { samples: false, draws: 1 },
        }
    }
}

/// The states of a result grouped by time step, n × N each with one sample per column: its
/// samples, or its rollouts' states.
fn states_per_step(r: &TrajectoryResult) -> std::borrow::Cow<'_, [DMatrix<f64>]> {
    if !r.samples.is_empty() || r.rollouts.is_empty() {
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
