//! One trajectory job: the self-contained unit of work that a worker runs for one condition.

use std::time::Instant;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::Algorithm;
use super::baselines::{self, BaselineParams, Rollout};
use crate::check;
use crate::cost::{Cost, ScaledCost};
use crate::error::{CoreError, Result};
use crate::policy::GaussianMlpPolicy;
use crate::policy_linearization::PolicyLinearization;
use crate::problem::Condition;
use crate::rng::{self, StreamPurpose};
use crate::sampling::{self, SampleSource};
use crate::trajectory::TrajectoryDistribution;
use crate::trajopt::{self, TrajOptParams, TrajOptReport};

/// Everything a worker needs, besides the task itself, to optimize q_i for one iteration.
///
/// A job is keyed by `(iteration, condition)`; running the same job twice gives bitwise the
/// same result, because its random stream derives from `(seed, iteration, condition)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryJob {
    /// The outer iteration k of Algorithm 1 (0-based).
    pub iteration: u64,
    /// The training condition i.
    pub condition: usize,
    /// The run's seed.
    pub seed: u64,
    /// The algorithm, which decides whether the policy terms are used.
    pub algorithm: Algorithm,
    /// q_i before this iteration.
    pub q: TrajectoryDistribution,
    /// The current policy; `None` before the first policy fit (the job is then unconstrained).
    pub policy: Option<GaussianMlpPolicy>,
    /// λ_t of this condition, one per time step.
    pub lambda: Vec<f64>,
    /// The cost multiplier of this iteration (the cost schedule).
    pub cost_scale: f64,
    /// Iterations of Algorithm 2 to run.
    pub inner_iterations: usize,
    /// Samples x_ti to draw per time step once q_i is optimized.
    pub samples: usize,
    /// Where the samples come from.
    pub sample_source: SampleSource,
    /// Parameters of Algorithm 2.
    pub traj_opt: TrajOptParams,
    /// Rollouts to draw (the baselines only).
    pub rollouts: usize,
    /// Parameters of the baselines.
    pub baselines: BaselineParams,
}

/// The result of a [`TrajectoryJob`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryResult {
    /// The job's iteration.
    pub iteration: u64,
    /// The job's condition.
    pub condition: usize,
    /// The optimized q_i.
    pub q: TrajectoryDistribution,
    /// Samples x_ti ~ q_i(x_t): `samples[t]` is n × N, and its column j is sample j at time
    /// step t (empty for the baselines). The policy targets K_t x_ti + k_t and weights A_t⁻¹
    /// follow from `q`, so they are not sent.
    pub samples: Vec<DMatrix<f64>>,
    /// Rollouts (the baselines only; empty for CGPS).
    pub rollouts: Vec<Rollout>,
    /// Σ_t ℓ_t of q_i's mean controller (noise removed), unscaled by the cost schedule.
    pub nominal_cost: f64,
    /// The report of the last Algorithm 2 iteration (`None` for the baselines).
    pub report: Option<TrajOptReport>,
    /// Where the job's time went.
    pub timings: JobTimings,
}

/// Wall-clock seconds spent in the parts of a job.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct JobTimings {
    /// Whole Algorithm 2 iterations, linearization included.
    pub traj_opt: f64,
    /// The linearization part of `traj_opt`.
    pub linearize: f64,
    /// Drawing the samples.
    pub sampling: f64,
    /// The whole job.
    pub total: f64,
}

impl TrajectoryJob {
    /// Checks the job against itself: λ has one entry per time step, all finite and ≥ 0, the
    /// cost scale is positive, the counts are non-zero, and the policy (if any) has q's shape.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(CoreError::InvalidParameter { name: name.into(), reason })
        };
        check::count("lambda", &self.lambda, self.q.horizon())?;
        if let Some(t) = self.lambda.iter().position(|l| !l.is_finite() || *l < 0.0) {
            return bad(
                "lambda",
                format!("lambda[{t}] = {} is not a finite value >= 0", self.lambda[t]),
            );
        }
        if !(self.cost_scale.is_finite() && self.cost_scale > 0.0) {
            return bad("cost_scale", format!("{} is not a finite value > 0", self.cost_scale));
        }
        if self.inner_iterations == 0 {
            return bad("inner_iterations", "must be at least 1".into());
        }
        if self.algorithm.optimizes_trajectories() && self.samples == 0 {
            return bad("samples", "must be at least 1".into());
        }
        if !self.algorithm.optimizes_trajectories() && self.rollouts == 0 {
            return bad("rollouts", "must be at least 1".into());
        }
        if let Some(p) = &self.policy
            && (p.state_dim() != self.q.state_dim() || p.action_dim() != self.q.action_dim())
        {
            return Err(CoreError::DimensionMismatch {
                what: "policy".into(),
                expected: format!("{} -> {}", self.q.state_dim(), self.q.action_dim()),
                got: format!("{} -> {}", p.state_dim(), p.action_dim()),
            });
        }
        self.baselines.validate()?;
        self.traj_opt.validate()
    }
}

/// Runs one job on its condition: the whole compute of a worker.
///
/// Runs `inner_iterations` of Algorithm 2 on q_i (against the policy when the algorithm is
/// constrained and a policy exists), then draws the samples of q_i(x_t).
pub fn run_job(job: &TrajectoryJob, condition: Condition<'_>) -> Result<TrajectoryResult> {
    let start = Instant::now();
    job.validate()?;
    let (n, m) = (job.q.state_dim(), job.q.action_dim());
    if condition.dynamics.state_dim() != n || condition.dynamics.action_dim() != m {
        return Err(CoreError::DimensionMismatch {
            what: "condition dynamics".into(),
            expected: format!("{n} states, {m} actions"),
            got: format!(
                "{} states, {} actions",
                condition.dynamics.state_dim(),
                condition.dynamics.action_dim()
            ),
        });
    }
    if !job.algorithm.optimizes_trajectories() {
        return run_rollout_job(job, condition, start);
    }
    let cost = ScaledCost { inner: condition.cost, scale: job.cost_scale };
    let policy: Option<&dyn PolicyLinearization> = match (job.algorithm.constrained(), &job.policy)
    {
        (true, Some(p)) => Some(p),
        _ => None,
    };
    let zeros;
    let lambda: &[f64] = if policy.is_some() {
        &job.lambda
    } else {
        zeros = vec![0.0; job.lambda.len()];
        &zeros
    };

    let mut rng = rng::stream(
        job.seed,
        job.iteration,
        job.condition as u64,
        StreamPurpose::TrajectorySamples,
    );
    let mut q = job.q.clone();
    let mut report = None;
    let mut timings = JobTimings::default();
    let traj_start = Instant::now();
    for _ in 0..job.inner_iterations {
        let (next, r) = trajopt::optimize_iteration(
            &q,
            condition.dynamics,
            &cost,
            policy,
            lambda,
            &job.traj_opt,
            &mut rng,
        )?;
        timings.linearize += r.timings.linearization;
        q = next;
        report = Some(r);
    }
    timings.traj_opt = traj_start.elapsed().as_secs_f64();
    let report = report.ok_or_else(|| CoreError::Empty { what: "inner iterations".into() })?;

    let sample_start = Instant::now();
    let mut sample_rng =
        rng::stream(job.seed, job.iteration, job.condition as u64, StreamPurpose::Rollouts);
    let samples = sampling::sample_states(
        &q,
        condition.dynamics,
        job.sample_source,
        job.samples,
        &mut sample_rng,
    )?;
    timings.sampling = sample_start.elapsed().as_secs_f64();

    let nominal_cost = nominal_cost(&q, condition.cost);
    timings.total = start.elapsed().as_secs_f64();
    Ok(TrajectoryResult {
        iteration: job.iteration,
        condition: job.condition,
        q,
        samples,
        rollouts: Vec::new(),
        nominal_cost,
        report: Some(report),
        timings,
    })
}

/// The job of a baseline: rollouts of the policy (or, for DAGGER before any policy exists,
/// of the oracle q), with q passed through unchanged.
fn run_rollout_job(
    job: &TrajectoryJob,
    condition: Condition<'_>,
    start: Instant,
) -> Result<TrajectoryResult> {
    let mut rng =
        rng::stream(job.seed, job.iteration, job.condition as u64, StreamPurpose::Baseline);
    let rollouts = match &job.policy {
        Some(policy) => {
            baselines::policy_rollouts(policy, condition, job.q.horizon(), job.rollouts, &mut rng)
        }
        None => baselines::oracle_rollouts(&job.q, condition, job.rollouts, &mut rng),
    };
    if rollouts.is_empty() {
        return Err(CoreError::Dynamics {
            t: 0,
            message: "every rollout of the job failed".into(),
        });
    }
    let total = start.elapsed().as_secs_f64();
    Ok(TrajectoryResult {
        iteration: job.iteration,
        condition: job.condition,
        q: job.q.clone(),
        samples: Vec::new(),
        rollouts,
        nominal_cost: nominal_cost(&job.q, condition.cost),
        report: None,
        timings: JobTimings { sampling: total, total, ..JobTimings::default() },
    })
}

/// Σ_t ℓ_t(x̂_t, û_t): the cost of q's nominal trajectory, which is the rollout of its mean
/// controller after the line search.
pub fn nominal_cost(q: &TrajectoryDistribution, cost: &dyn Cost) -> f64 {
    q.x_hat().iter().zip(q.u_hat()).enumerate().map(|(t, (x, u))| cost.value(t, x, u)).sum()
}
