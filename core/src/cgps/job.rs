//! One trajectory job: the self-contained unit of work that a worker runs for one condition.
//!
//! A job says what to compute ([`JobWork`]), not which algorithm asked for it: a worker runs
//! Algorithm 2 or draws rollouts, and every method of [`super::methods`] is expressed as one of
//! the two.

use std::ops::Deref;
use std::time::Instant;

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::rollout::{self, Rollout};
use crate::check;
use crate::cost::{Cost, ScaledCost};
use crate::error::{CoreError, Result};
use crate::likelihood_cost::LikelihoodCost;
use crate::policy::GaussianMlpPolicy;
use crate::policy_linearization::PolicyLinearization;
use crate::problem::Condition;
use crate::rng::{self, StreamPurpose};
use crate::sampling::{self, SampleSource};
use crate::trajectory::TrajectoryDistribution;
use crate::trajopt::{self, TrajOptParams, TrajOptReport};

/// Everything a worker needs, besides the task itself, for one condition's work in one
/// iteration.
///
/// A job is keyed by `(iteration, condition)`; running the same job twice gives bitwise the
/// same result, because its random streams derive from `(seed, iteration, condition)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryJob {
    /// The outer iteration k of Algorithm 1 (0-based).
    pub iteration: u64,
    /// The training condition i.
    pub condition: usize,
    /// The run's seed.
    pub seed: u64,
    /// q_i before this iteration.
    pub q: TrajectoryDistribution,
    /// What to compute.
    pub work: JobWork,
}

/// The two kinds of work a job can ask for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobWork {
    /// Optimize q_i by Algorithm 2, then draw samples of q_i(x_t).
    Optimize(OptimizeWork),
    /// Draw rollouts of a policy (or of q_i's controller), leaving q_i unchanged.
    Rollouts(RolloutWork),
}

/// Algorithm 2 on q_i, then samples of the optimized q_i.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimizeWork {
    /// What q_i is optimized against.
    pub objective: Objective,
    /// The cost multiplier of this iteration (the cost schedule).
    pub cost_scale: f64,
    /// Iterations of Algorithm 2 to run.
    pub iterations: usize,
    /// Samples x_ti to draw per time step once q_i is optimized (0 only when the work draws
    /// rollouts instead).
    pub samples: usize,
    /// Where the samples come from.
    pub sample_source: SampleSource,
    /// Parameters of Algorithm 2.
    pub traj_opt: TrajOptParams,
    /// Rollouts drawn after the optimization, in order: a draw without a policy rolls out the
    /// optimized q_i's controller. Empty for the methods that learn from q_i's samples.
    pub rollouts: Vec<RolloutWork>,
}

/// What Algorithm 2 optimizes q_i against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The cost alone (λ = 0): maximum-entropy iLQG.
    Cost,
    /// CGPS's Lagrangian: the cost with the policy terms λ_t of Eq. 3.
    Constrained(Box<PolicyConstraint>),
    /// E_q[ℓ − log π_θ(u|x)] − H(q): maximum-entropy iLQG on the cost minus the policy's log
    /// likelihood at weight one ([`crate::likelihood_cost`]), the E-step of variational GPS.
    PolicyLikelihood(Box<GaussianMlpPolicy>),
}

/// The policy and the condition's duals that Algorithm 2 optimizes q_i against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyConstraint {
    /// The current policy π_θ.
    pub policy: GaussianMlpPolicy,
    /// λ_t of this condition, one per time step.
    pub lambda: Vec<f64>,
}

/// Rollouts on the real dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutWork {
    /// The stochastic policy to roll out; `None` rolls out q_i's own stochastic controller.
    pub policy: Option<GaussianMlpPolicy>,
    /// How many rollouts to draw.
    pub count: usize,
}

/// A [`TrajectoryJob`] that passed [`TrajectoryJob::validate`]: what [`run_job`] takes, so a
/// job is checked once on its way in, wherever it comes from.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidJob(TrajectoryJob);

impl Deref for ValidJob {
    type Target = TrajectoryJob;
    fn deref(&self) -> &TrajectoryJob {
        &self.0
    }
}

impl ValidJob {
    /// A job built by the run state from its validated config and checked q_i and policy.
    pub(crate) fn from_run(job: TrajectoryJob) -> Self {
        Self(job)
    }

    /// The job itself.
    pub fn into_inner(self) -> TrajectoryJob {
        self.0
    }
}

impl TryFrom<TrajectoryJob> for ValidJob {
    type Error = CoreError;
    fn try_from(job: TrajectoryJob) -> Result<Self> {
        job.validate()?;
        Ok(Self(job))
    }
}

/// The result of a [`TrajectoryJob`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryResult {
    /// The job's iteration.
    pub iteration: u64,
    /// The job's condition.
    pub condition: usize,
    /// The optimized q_i (q_i unchanged for rollout work).
    pub q: TrajectoryDistribution,
    /// Samples x_ti ~ q_i(x_t): `samples[t]` is n × N, and its column j is sample j at time
    /// step t (empty for rollout work). The policy targets K_t x_ti + k_t and weights A_t⁻¹
    /// follow from `q`, so they are not sent.
    pub samples: Vec<DMatrix<f64>>,
    /// Rollouts: those of every draw of the work, in order.
    pub rollouts: Vec<Rollout>,
    /// How many of `rollouts` each draw of the work produced, in order (a draw can lose the
    /// rollouts whose simulation failed); empty for work without rollouts.
    pub rollout_draws: Vec<usize>,
    /// Σ_t ℓ_t of q_i's mean controller (noise removed), unscaled by the cost schedule.
    pub nominal_cost: f64,
    /// The report of the last Algorithm 2 iteration (`None` for rollout work).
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
    /// Drawing the samples or rollouts.
    pub sampling: f64,
    /// The whole job.
    pub total: f64,
}

impl TrajectoryJob {
    /// The policy the job carries: the one q is held to, or the one rolled out; `None` before
    /// the first fit.
    pub fn policy(&self) -> Option<&GaussianMlpPolicy> {
        match &self.work {
            JobWork::Optimize(work) => match &work.objective {
                Objective::Cost => None,
                Objective::Constrained(c) => Some(&c.policy),
                Objective::PolicyLikelihood(policy) => Some(policy),
            },
            JobWork::Rollouts(work) => work.policy.as_ref(),
        }
    }

    /// Checks the job against itself, naming a bad field by its path in the job
    /// (`work.constraint.lambda`, `work.traj_opt.…`): λ has one entry per time step, all
    /// finite and ≥ 0, the cost scale is positive, the counts are non-zero, and a policy has
    /// q's shape.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(CoreError::InvalidParameter { name: name.into(), reason })
        };
        match &self.work {
            JobWork::Optimize(w) => {
                match &w.objective {
                    Objective::Cost => {}
                    Objective::Constrained(c) => {
                        check::count("work.constraint.lambda", &c.lambda, self.q.horizon())?;
                        if let Some(t) = c.lambda.iter().position(|l| !l.is_finite() || *l < 0.0) {
                            return bad(
                                "work.constraint.lambda",
                                format!("lambda[{t}] = {} is not a finite value >= 0", c.lambda[t]),
                            );
                        }
                        self.check_policy("work.constraint.policy", &c.policy)?;
                    }
                    Objective::PolicyLikelihood(policy) => {
                        self.check_policy("work.likelihood", policy)?;
                    }
                }
                if !(w.cost_scale.is_finite() && w.cost_scale > 0.0) {
                    return bad(
                        "work.cost_scale",
                        format!("{} is not a finite value > 0", w.cost_scale),
                    );
                }
                if w.iterations == 0 {
                    return bad("work.iterations", "must be at least 1".into());
                }
                if w.samples == 0 && w.rollouts.is_empty() {
                    return bad(
                        "work.samples",
                        "must be at least 1 for work without rollouts".into(),
                    );
                }
                for (k, draw) in w.rollouts.iter().enumerate() {
                    self.check_draw(&format!("work.rollouts[{k}]"), draw)?;
                }
                super::config::prefixed("work.traj_opt", w.traj_opt.validate())
            }
            JobWork::Rollouts(w) => self.check_draw("work", w),
        }
    }

    fn check_draw(&self, what: &str, w: &RolloutWork) -> Result<()> {
        if w.count == 0 {
            return Err(CoreError::InvalidParameter {
                name: format!("{what}.count"),
                reason: "must be at least 1".into(),
            });
        }
        match &w.policy {
            Some(p) => self.check_policy(&format!("{what}.policy"), p),
            None => Ok(()),
        }
    }

    fn check_policy(&self, what: &str, p: &GaussianMlpPolicy) -> Result<()> {
        if p.state_dim() != self.q.state_dim() || p.action_dim() != self.q.action_dim() {
            return Err(CoreError::DimensionMismatch {
                what: what.into(),
                expected: format!("{} -> {}", self.q.state_dim(), self.q.action_dim()),
                got: format!("{} -> {}", p.state_dim(), p.action_dim()),
            });
        }
        Ok(())
    }
}

/// Runs one job on its condition: the whole compute of a worker.
pub fn run_job(job: &ValidJob, condition: Condition<'_>) -> Result<TrajectoryResult> {
    let start = Instant::now();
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
    match &job.work {
        JobWork::Optimize(w) => optimize(job, w, condition, start),
        JobWork::Rollouts(w) => rollouts(job, w, condition, start),
    }
}

/// `iterations` of Algorithm 2 on q_i (against the policy when the work has a constraint),
/// then the samples of q_i(x_t).
fn optimize(
    job: &TrajectoryJob,
    work: &OptimizeWork,
    condition: Condition<'_>,
    start: Instant,
) -> Result<TrajectoryResult> {
    let scaled = ScaledCost { inner: condition.cost, scale: work.cost_scale };
    let zeros = vec![0.0; job.q.horizon()];
    let (cost, policy, lambda): (Box<dyn Cost + '_>, Option<&dyn PolicyLinearization>, &[f64]) =
        match &work.objective {
            Objective::Cost => (Box::new(scaled), None, &zeros),
            Objective::Constrained(c) => (Box::new(scaled), Some(&c.policy), &c.lambda),
            // The policy term enters the cost, at weight one and unscaled by the schedule; the
            // optimization is then the unconstrained (λ = 0) one on that cost.
            Objective::PolicyLikelihood(p) => {
                (Box::new(LikelihoodCost::new(scaled, p.as_ref())?), None, &zeros)
            }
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
    for _ in 0..work.iterations {
        let (next, r) = trajopt::optimize_iteration(
            &q,
            condition.dynamics,
            cost.as_ref(),
            policy,
            lambda,
            &work.traj_opt,
            &mut rng,
        )?;
        timings.linearize += r.timings.linearization;
        q = next;
        report = Some(r);
    }
    timings.traj_opt = traj_start.elapsed().as_secs_f64();
    let report = report.ok_or_else(|| CoreError::Empty { what: "work.iterations".into() })?;

    let sample_start = Instant::now();
    let samples = if work.samples > 0 {
        let mut sample_rng =
            rng::stream(job.seed, job.iteration, job.condition as u64, StreamPurpose::Rollouts);
        sampling::sample_states(
            &q,
            condition.dynamics,
            work.sample_source,
            work.samples,
            &mut sample_rng,
        )?
    } else {
        Vec::new()
    };
    let (rollouts, rollout_draws) = if work.rollouts.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        draw_rollouts(job, &q, &work.rollouts, condition)?
    };
    timings.sampling = sample_start.elapsed().as_secs_f64();

    let nominal_cost = nominal_cost(&q, condition.cost);
    timings.total = start.elapsed().as_secs_f64();
    Ok(TrajectoryResult {
        iteration: job.iteration,
        condition: job.condition,
        q,
        samples,
        rollouts,
        rollout_draws,
        nominal_cost,
        report: Some(report),
        timings,
    })
}

/// Rollouts of the policy, or of q_i's controller when the work names none, with q_i passed
/// through unchanged.
fn rollouts(
    job: &TrajectoryJob,
    work: &RolloutWork,
    condition: Condition<'_>,
    start: Instant,
) -> Result<TrajectoryResult> {
    let (rollouts, rollout_draws) =
        draw_rollouts(job, &job.q, std::slice::from_ref(work), condition)?;
    let total = start.elapsed().as_secs_f64();
    Ok(TrajectoryResult {
        iteration: job.iteration,
        condition: job.condition,
        q: job.q.clone(),
        samples: Vec::new(),
        rollouts,
        rollout_draws,
        nominal_cost: nominal_cost(&job.q, condition.cost),
        report: None,
        timings: JobTimings { sampling: total, total, ..JobTimings::default() },
    })
}

/// The rollouts of every draw in order, from one stream, with the count each kept: a draw
/// of a policy rolls it out, a draw without one rolls out `q`'s controller. A draw whose every
/// rollout failed fails the job.
fn draw_rollouts(
    job: &TrajectoryJob,
    q: &TrajectoryDistribution,
    draws: &[RolloutWork],
    condition: Condition<'_>,
) -> Result<(Vec<Rollout>, Vec<usize>)> {
    let mut rng =
        rng::stream(job.seed, job.iteration, job.condition as u64, StreamPurpose::Baseline);
    let mut all = Vec::new();
    let mut counts = Vec::with_capacity(draws.len());
    for draw in draws {
        let rollouts = match &draw.policy {
            Some(policy) => {
                rollout::policy_rollouts(policy, condition, q.horizon(), draw.count, &mut rng)
            }
            None => rollout::controller_rollouts(q, condition, draw.count, &mut rng),
        };
        if rollouts.is_empty() {
            return Err(CoreError::Dynamics {
                t: 0,
                message: "every rollout of the job failed".into(),
            });
        }
        counts.push(rollouts.len());
        all.extend(rollouts);
    }
    Ok((all, counts))
}

/// Σ_t ℓ_t(x̂_t, û_t): the cost of q's nominal trajectory, which is the rollout of its mean
/// controller after the line search.
pub fn nominal_cost(q: &TrajectoryDistribution, cost: &dyn Cost) -> f64 {
    crate::cost::trajectory_cost(cost, q.x_hat(), q.u_hat())
}
