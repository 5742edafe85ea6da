//! `TrajectoryJob` (its work, and the parameters' JSON envelope), `TrajectoryResult` and
//! `JobTimings`.
//!
//! The tensors of a job (q_i, the policy, λ) travel as typed messages; the parameter structs
//! that core defines as serde types (`SampleSource`, `TrajOptParams`) travel in one versioned
//! JSON envelope, `OptimizeWork.params_json` (docs/service.md, "The wire boundary").

use cgps_core::cgps::{
    JobTimings, JobWork, Objective, OptimizeWork, PolicyConstraint, Rollout, RolloutWork,
    TrajectoryJob, TrajectoryResult, ValidJob,
};
use cgps_core::sampling::SampleSource;
use cgps_core::trajopt::{
    LagrangianParts, TrajOptCounts, TrajOptParams, TrajOptReport, TrajOptTimings,
};
use serde::{Deserialize, Serialize};

use super::packing::{dim, pack_vectors, unpack_vectors, wire};
use super::trajectory::{MAX_DIM, pack_owned_samples, pack_samples, unpack_samples};
use crate::limits::MAX_JOB_ITERATIONS;
use crate::pb;
use crate::status::FieldError;

/// The version of the `params_json` envelope this build writes and reads.
pub const PARAMS_VERSION: u32 = 1;

/// `OptimizeWork.params_json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OptimizeParams {
    version: u32,
    sample_source: SampleSource,
    traj_opt: TrajOptParams,
}

/// The envelope's version alone, read before the rest so that an envelope of another version
/// is refused for its version rather than for its fields.
#[derive(Deserialize)]
struct EnvelopeVersion {
    version: u32,
}

/// A required sub-message, or a violation naming it.
fn required<T>(field: &str, v: Option<T>) -> Result<T, FieldError> {
    v.ok_or_else(|| FieldError::new(field, "is required"))
}

/// Decodes an envelope of [`PARAMS_VERSION`], naming the field of any error by its path
/// inside the envelope (`params_json.traj_opt.damping_factor`).
fn decode_params(field: &str, text: &str) -> Result<OptimizeParams, FieldError> {
    let version: EnvelopeVersion = serde_json::from_str(text)
        .map_err(|e| FieldError::new(format!("{field}.version"), e.to_string()))?;
    if version.version != PARAMS_VERSION {
        return Err(FieldError::new(
            format!("{field}.version"),
            format!(
                "version {} is not readable here (this build reads {PARAMS_VERSION})",
                version.version
            ),
        ));
    }
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let at = if path == "." { field.to_string() } else { format!("{field}.{path}") };
        FieldError::new(at, e.into_inner().to_string())
    })
}

/// Encodes a job. Fails only if a parameter struct cannot be written as JSON, which names
/// the field rather than sending a job the worker would misread.
impl TryFrom<&TrajectoryJob> for pb::TrajectoryJob {
    type Error = FieldError;
    fn try_from(j: &TrajectoryJob) -> Result<Self, FieldError> {
        let work = match &j.work {
            JobWork::Optimize(w) => {
                let params = OptimizeParams {
                    version: PARAMS_VERSION,
                    sample_source: w.sample_source,
                    traj_opt: w.traj_opt.clone(),
                };
                let params_json = serde_json::to_string(&params)
                    .map_err(|e| FieldError::new("optimize.params_json", e.to_string()))?;
                let objective = match &w.objective {
                    Objective::Cost => None,
                    Objective::Constrained(c) => {
                        Some(pb::optimize_work::Objective::Constraint(pb::PolicyConstraint {
                            policy: Some((&c.policy).into()),
                            lambda: c.lambda.clone(),
                        }))
                    }
                    Objective::PolicyLikelihood(policy) => {
                        Some(pb::optimize_work::Objective::Likelihood(policy.as_ref().into()))
                    }
                };
                pb::trajectory_job::Work::Optimize(pb::OptimizeWork {
                    objective,
                    cost_scale: w.cost_scale,
                    iterations: wire(w.iterations),
                    samples: wire(w.samples),
                    params_json,
                    rollouts: w.rollouts.iter().map(Into::into).collect(),
                })
            }
            JobWork::Rollouts(w) => pb::trajectory_job::Work::Rollouts(w.into()),
        };
        Ok(Self {
            iteration: j.iteration,
            condition: wire(j.condition),
            seed: j.seed,
            q: Some((&j.q).into()),
            work: Some(work),
        })
    }
}

impl TryFrom<pb::OptimizeWork> for OptimizeWork {
    type Error = FieldError;
    fn try_from(p: pb::OptimizeWork) -> Result<Self, FieldError> {
        let objective = match p.objective {
            Some(pb::optimize_work::Objective::Constraint(c)) => {
                Objective::Constrained(Box::new(PolicyConstraint {
                    policy: required("constraint.policy", c.policy)?
                        .try_into()
                        .map_err(|e: FieldError| e.within("constraint.policy"))?,
                    lambda: c.lambda,
                }))
            }
            Some(pb::optimize_work::Objective::Likelihood(policy)) => Objective::PolicyLikelihood(
                Box::new(policy.try_into().map_err(|e: FieldError| e.within("likelihood"))?),
            ),
            None => Objective::Cost,
        };
        let params = decode_params("params_json", &p.params_json)?;
        let rollouts = p
            .rollouts
            .into_iter()
            .enumerate()
            .map(|(k, r)| RolloutWork::try_from(r).map_err(|e| e.within(&format!("rollouts[{k}]"))))
            .collect::<Result<_, _>>()?;
        Ok(OptimizeWork {
            objective,
            rollouts,
            cost_scale: p.cost_scale,
            iterations: dim("iterations", p.iterations, MAX_JOB_ITERATIONS)?,
            samples: dim("samples", p.samples, MAX_DIM)?,
            sample_source: params.sample_source,
            traj_opt: params.traj_opt,
        })
    }
}

impl From<&RolloutWork> for pb::RolloutWork {
    fn from(w: &RolloutWork) -> Self {
        Self { policy: w.policy.as_ref().map(Into::into), count: wire(w.count) }
    }
}

impl TryFrom<pb::RolloutWork> for RolloutWork {
    type Error = FieldError;
    fn try_from(p: pb::RolloutWork) -> Result<Self, FieldError> {
        let policy = match p.policy {
            Some(policy) => Some(policy.try_into().map_err(|e: FieldError| e.within("policy"))?),
            None => None,
        };
        Ok(RolloutWork { policy, count: dim("count", p.count, MAX_DIM)? })
    }
}

/// Decodes a job and checks it ([`TrajectoryJob::validate`]): a job that converts is one a
/// worker can run. A decoding error names the wire field; a check's error names the job's
/// field as core defines it (`work.constraint.lambda`).
impl TryFrom<pb::TrajectoryJob> for ValidJob {
    type Error = FieldError;
    fn try_from(p: pb::TrajectoryJob) -> Result<Self, FieldError> {
        let q = required("q", p.q)?.try_into().map_err(|e: FieldError| e.within("q"))?;
        let work = match required("work", p.work)? {
            pb::trajectory_job::Work::Optimize(w) => {
                JobWork::Optimize(w.try_into().map_err(|e: FieldError| e.within("optimize"))?)
            }
            pb::trajectory_job::Work::Rollouts(w) => {
                JobWork::Rollouts(w.try_into().map_err(|e: FieldError| e.within("rollouts"))?)
            }
        };
        let job = TrajectoryJob {
            iteration: p.iteration,
            condition: p.condition as usize,
            seed: p.seed,
            q,
            work,
        };
        ValidJob::try_from(job).map_err(|e| FieldError::from_core("", &e).trimmed())
    }
}

impl From<JobTimings> for pb::JobTimings {
    fn from(t: JobTimings) -> Self {
        Self { traj_opt: t.traj_opt, linearize: t.linearize, sampling: t.sampling, total: t.total }
    }
}

impl From<pb::JobTimings> for JobTimings {
    fn from(t: pb::JobTimings) -> Self {
        Self { traj_opt: t.traj_opt, linearize: t.linearize, sampling: t.sampling, total: t.total }
    }
}

/// `r` with `samples` in place of its own.
fn result_with(r: &TrajectoryResult, samples: pb::StateSamples) -> pb::TrajectoryResult {
    pb::TrajectoryResult {
        iteration: r.iteration,
        condition: wire(r.condition),
        q: Some((&r.q).into()),
        samples: Some(samples),
        nominal_cost: r.nominal_cost,
        report: r.report.as_ref().map(Into::into),
        timings: Some(r.timings.into()),
        rollouts: r.rollouts.iter().map(Into::into).collect(),
        rollout_draws: r.rollout_draws.iter().map(|&c| wire(c)).collect(),
    }
}

/// Copies the samples into the message.
impl From<&TrajectoryResult> for pb::TrajectoryResult {
    fn from(r: &TrajectoryResult) -> Self {
        result_with(r, pack_samples(&r.samples))
    }
}

/// Moves the samples into the message, where they are written when it is encoded (a walker
/// result's are 0.7 MB): what a worker sends.
impl From<TrajectoryResult> for pb::TrajectoryResult {
    fn from(mut r: TrajectoryResult) -> Self {
        let samples = pack_owned_samples(std::mem::take(&mut r.samples));
        result_with(&r, samples)
    }
}

impl TryFrom<pb::TrajectoryResult> for TrajectoryResult {
    type Error = FieldError;
    fn try_from(p: pb::TrajectoryResult) -> Result<Self, FieldError> {
        if !p.nominal_cost.is_finite() {
            return Err(FieldError::new("nominal_cost", "is not finite"));
        }
        Ok(TrajectoryResult {
            iteration: p.iteration,
            condition: p.condition as usize,
            q: required("q", p.q)?.try_into().map_err(|e: FieldError| e.within("q"))?,
            samples: unpack_samples(required("samples", p.samples)?)
                .map_err(|e| e.within("samples"))?,
            nominal_cost: p.nominal_cost,
            report: p.report.map(Into::into),
            timings: p.timings.unwrap_or_default().into(),
            rollouts: p
                .rollouts
                .into_iter()
                .enumerate()
                .map(|(i, r)| Rollout::try_from(r).map_err(|e| e.within(&format!("rollouts[{i}]"))))
                .collect::<Result<_, _>>()?,
            rollout_draws: p.rollout_draws.into_iter().map(|c| c as usize).collect(),
        })
    }
}

impl From<&Rollout> for pb::Rollout {
    fn from(r: &Rollout) -> Self {
        Self {
            horizon: wire(r.states.len()),
            state_dim: wire(r.states.first().map_or(0, |x| x.len())),
            action_dim: wire(r.actions.first().map_or(0, |u| u.len())),
            states: pack_vectors(&r.states),
            actions: pack_vectors(&r.actions),
            cost: r.cost,
            costs: r.costs.clone(),
        }
    }
}

impl TryFrom<pb::Rollout> for Rollout {
    type Error = FieldError;
    fn try_from(p: pb::Rollout) -> Result<Self, FieldError> {
        let t = dim("horizon", p.horizon, MAX_DIM)?;
        let n = dim("state_dim", p.state_dim, MAX_DIM)?;
        let m = dim("action_dim", p.action_dim, MAX_DIM)?;
        if !p.cost.is_finite() {
            return Err(FieldError::new("cost", "is not finite"));
        }
        if p.costs.len() != t {
            return Err(FieldError::new(
                "costs",
                format!("{} entries for a horizon of {t}", p.costs.len()),
            ));
        }
        if let Some(k) = p.costs.iter().position(|c| !c.is_finite()) {
            return Err(FieldError::new(format!("costs[{k}]"), "is not finite"));
        }
        Ok(Rollout {
            states: unpack_vectors("states", &p.states, t, n)?,
            actions: unpack_vectors("actions", &p.actions, t, m)?,
            costs: p.costs,
            cost: p.cost,
        })
    }
}

impl From<&LagrangianParts> for pb::LagrangianParts {
    fn from(l: &LagrangianParts) -> Self {
        Self {
            expected_cost: l.expected_cost,
            entropy_term: l.entropy_term,
            kl: l.kl.clone(),
            policy_term: l.policy_term,
            total: l.total,
        }
    }
}

impl From<pb::LagrangianParts> for LagrangianParts {
    fn from(l: pb::LagrangianParts) -> Self {
        Self {
            expected_cost: l.expected_cost,
            entropy_term: l.entropy_term,
            kl: l.kl,
            policy_term: l.policy_term,
            total: l.total,
        }
    }
}

impl From<&TrajOptReport> for pb::TrajOptReport {
    fn from(r: &TrajOptReport) -> Self {
        Self {
            lagrangian_before: Some((&r.lagrangian_before).into()),
            lagrangian_after: Some((&r.lagrangian_after).into()),
            alpha: r.alpha,
            line_search_trials: wire(r.line_search_trials),
            merit_before: r.merit_before,
            merit_after: r.merit_after,
            mean_pass_damping: r.mean_pass_damping,
            covariance_outer_iterations: wire(r.covariance_outer_iterations),
            covariance_max_inner_iterations: wire(r.covariance_max_inner_iterations),
            covariance_last_change: r.covariance_last_change,
            timings: Some(pb::TrajOptTimings {
                linearization: r.timings.linearization,
                mean_pass: r.timings.mean_pass,
                line_search: r.timings.line_search,
                covariance_pass: r.timings.covariance_pass,
                dynamics_linearization: r.timings.dynamics_linearization,
                policy_terms: r.timings.policy_terms,
                line_search_merit: r.timings.line_search_merit,
            }),
            counts: Some(pb::TrajOptCounts {
                linearizations: wire(r.counts.linearizations),
                mean_passes: wire(r.counts.mean_passes),
                line_search_rollout_steps: r.counts.line_search_rollout_steps as u64,
                policy_evaluations: wire(r.counts.policy_evaluations),
                line_search_rejected_early: wire(r.counts.line_search_rejected_early),
            }),
        }
    }
}

/// The report is informational (nothing downstream computes with it), so missing parts
/// decode as zeros rather than failing a result.
impl From<pb::TrajOptReport> for TrajOptReport {
    fn from(r: pb::TrajOptReport) -> Self {
        let t = r.timings.unwrap_or_default();
        let c = r.counts.unwrap_or_default();
        Self {
            lagrangian_before: r.lagrangian_before.unwrap_or_default().into(),
            lagrangian_after: r.lagrangian_after.unwrap_or_default().into(),
            alpha: r.alpha,
            line_search_trials: r.line_search_trials as usize,
            merit_before: r.merit_before,
            merit_after: r.merit_after,
            mean_pass_damping: r.mean_pass_damping,
            covariance_outer_iterations: r.covariance_outer_iterations as usize,
            covariance_max_inner_iterations: r.covariance_max_inner_iterations as usize,
            covariance_last_change: r.covariance_last_change,
            timings: TrajOptTimings {
                linearization: t.linearization,
                mean_pass: t.mean_pass,
                line_search: t.line_search,
                covariance_pass: t.covariance_pass,
                dynamics_linearization: t.dynamics_linearization,
                policy_terms: t.policy_terms,
                line_search_merit: t.line_search_merit,
            },
            counts: TrajOptCounts {
                linearizations: c.linearizations as usize,
                mean_passes: c.mean_passes as usize,
                line_search_rollout_steps: c.line_search_rollout_steps as usize,
                policy_evaluations: c.policy_evaluations as usize,
                line_search_rejected_early: c.line_search_rejected_early as usize,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use cgps_core::policy::{GaussianMlpPolicy, PolicyConfig};
    use cgps_core::rng::{self, StreamPurpose};

    use super::*;
    use crate::convert::trajectory::tests::q;

    fn policy(n: usize, m: usize) -> GaussianMlpPolicy {
        let config = PolicyConfig { hidden: vec![3], ..PolicyConfig::default() };
        let mut rng = rng::stream(5, 0, 0, StreamPurpose::PolicyInit);
        GaussianMlpPolicy::new(&config, n, m, (0..n).collect(), &mut rng).expect("valid policy")
    }

    fn optimize_job() -> TrajectoryJob {
        let (t, n, m) = (4, 3, 2);
        TrajectoryJob {
            iteration: 7,
            condition: 2,
            seed: 11,
            q: q(t, n, m),
            work: JobWork::Optimize(OptimizeWork {
                objective: Objective::Constrained(Box::new(PolicyConstraint {
                    policy: policy(n, m),
                    lambda: vec![0.5, 1.0, 2.0, 1e-3],
                })),
                cost_scale: 20.0,
                iterations: 2,
                samples: 5,
                sample_source: SampleSource::Marginals,
                traj_opt: TrajOptParams { damping_factor: 3.0, ..TrajOptParams::default() },
                rollouts: Vec::new(),
            }),
        }
    }

    fn wire(job: &TrajectoryJob) -> pb::TrajectoryJob {
        pb::TrajectoryJob::try_from(job).expect("encodes")
    }

    /// The wire job with its params envelope replaced by `edit` of its JSON value.
    fn with_params(edit: impl FnOnce(&mut serde_json::Value)) -> pb::TrajectoryJob {
        let mut w = wire(&optimize_job());
        if let Some(pb::trajectory_job::Work::Optimize(o)) = w.work.as_mut() {
            let mut v: serde_json::Value = serde_json::from_str(&o.params_json).expect("json");
            edit(&mut v);
            o.params_json = v.to_string();
        }
        w
    }

    fn field_of(w: pb::TrajectoryJob) -> String {
        ValidJob::try_from(w).expect_err("refused").field
    }

    #[test]
    fn both_kinds_of_work_round_trip_exactly() {
        let job = optimize_job();
        let back = ValidJob::try_from(wire(&job)).expect("decodes").into_inner();
        assert_eq!(back, job);
        let rollouts = TrajectoryJob {
            work: JobWork::Rollouts(RolloutWork { policy: Some(policy(3, 2)), count: 9 }),
            ..optimize_job()
        };
        let back = ValidJob::try_from(wire(&rollouts)).expect("decodes").into_inner();
        assert_eq!(back, rollouts);
        let own_controller = TrajectoryJob {
            work: JobWork::Rollouts(RolloutWork { policy: None, count: 1 }),
            ..job
        };
        let back = ValidJob::try_from(wire(&own_controller)).expect("decodes").into_inner();
        assert_eq!(back, own_controller);
        // The E-step of variational GPS, and an adapted guiding distribution that draws
        // rollouts of its own controller and of the policy instead of samples.
        let JobWork::Optimize(base) = optimize_job().work else { unreachable!() };
        for (objective, samples, rollouts) in [
            (Objective::PolicyLikelihood(Box::new(policy(3, 2))), 5, Vec::new()),
            (
                Objective::PolicyLikelihood(Box::new(policy(3, 2))),
                0,
                vec![
                    RolloutWork { policy: None, count: 4 },
                    RolloutWork { policy: Some(policy(3, 2)), count: 2 },
                ],
            ),
            (Objective::Cost, 3, Vec::new()),
        ] {
            let job = TrajectoryJob {
                work: JobWork::Optimize(OptimizeWork {
                    objective,
                    samples,
                    rollouts,
                    ..base.clone()
                }),
                ..optimize_job()
            };
            let back = ValidJob::try_from(wire(&job)).expect("decodes").into_inner();
            assert_eq!(back, job);
        }
    }

    #[test]
    fn work_without_samples_must_draw_rollouts() {
        let JobWork::Optimize(base) = optimize_job().work else { unreachable!() };
        let job = TrajectoryJob {
            work: JobWork::Optimize(OptimizeWork { samples: 0, ..base }),
            ..optimize_job()
        };
        assert_eq!(field_of(wire(&job)), "work.samples");
    }

    #[test]
    fn the_envelope_is_versioned_closed_and_names_its_bad_field() {
        let w = with_params(|v| v["version"] = 2.into());
        let err = ValidJob::try_from(w).expect_err("another version");
        assert_eq!(err.field, "optimize.params_json.version");
        assert!(err.reason.contains("version 2"), "{err}");
        let unversioned = with_params(|v| {
            if let Some(o) = v.as_object_mut() {
                o.remove("version");
            }
        });
        assert_eq!(field_of(unversioned), "optimize.params_json.version");
        let unknown = with_params(|v| v["traj_opt"]["dampng_factor"] = 1.into());
        let err = ValidJob::try_from(unknown).expect_err("unknown field");
        assert!(err.field.starts_with("optimize.params_json.traj_opt"), "{err}");
        assert!(err.reason.contains("dampng_factor"), "{err}");
        let typed = with_params(|v| v["traj_opt"]["damping_factor"] = "ten".into());
        assert_eq!(field_of(typed), "optimize.params_json.traj_opt.damping_factor");
        let source = with_params(|v| v["sample_source"] = "guesses".into());
        assert_eq!(field_of(source), "optimize.params_json.sample_source");
        let mut garbage = wire(&optimize_job());
        if let Some(pb::trajectory_job::Work::Optimize(o)) = garbage.work.as_mut() {
            o.params_json = "{not json".into();
        }
        assert_eq!(field_of(garbage), "optimize.params_json.version");
    }

    #[test]
    fn missing_parts_bad_policies_and_failed_checks_name_their_field() {
        let mut w = wire(&optimize_job());
        w.work = None;
        assert_eq!(field_of(w), "work");
        let mut w = wire(&optimize_job());
        if let Some(pb::trajectory_job::Work::Optimize(o)) = w.work.as_mut()
            && let Some(pb::optimize_work::Objective::Constraint(c)) = o.objective.as_mut()
            && let Some(p) = c.policy.as_mut()
        {
            p.sigma[1] = -1.0;
        }
        assert_eq!(field_of(w), "optimize.constraint.policy.sigma[1]");
        // Decoded, then checked by core: λ needs one entry per time step.
        let mut w = wire(&optimize_job());
        if let Some(pb::trajectory_job::Work::Optimize(o)) = w.work.as_mut()
            && let Some(pb::optimize_work::Objective::Constraint(c)) = o.objective.as_mut()
        {
            c.lambda.pop();
        }
        assert_eq!(field_of(w), "work.constraint.lambda");
        let mut w = wire(&optimize_job());
        if let Some(pb::trajectory_job::Work::Optimize(o)) = w.work.as_mut() {
            o.iterations = 1_000_000;
        }
        assert_eq!(field_of(w), "optimize.iterations");
    }
}
