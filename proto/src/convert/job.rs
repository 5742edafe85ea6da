//! `TrajectoryJob`, `TrajectoryResult`, `JobTimings` and `Algorithm`.

use cgps_core::cgps::baselines::Rollout;
use cgps_core::cgps::{Algorithm, JobTimings, TrajectoryJob, TrajectoryResult};
use cgps_core::trajopt::{LagrangianParts, TrajOptReport, TrajOptTimings};

use super::packing::{dim, pack_vectors, unpack_vectors, wire};
use super::trajectory::{MAX_DIM, pack_owned_samples, pack_samples, unpack_samples};
use crate::pb;
use crate::status::FieldError;

/// A required sub-message, or a violation naming it.
fn required<T>(field: &str, v: Option<T>) -> Result<T, FieldError> {
    v.ok_or_else(|| FieldError::new(field, "is required"))
}

/// A JSON document field decoded into a core parameter type (whose serde impl denies unknown
/// fields), or a violation naming the field.
fn json_field<T: serde::de::DeserializeOwned>(field: &str, text: &str) -> Result<T, FieldError> {
    serde_json::from_str(text).map_err(|e| FieldError::new(field, e.to_string()))
}

/// A core parameter value as a JSON document field.
fn to_json<T: serde::Serialize>(value: &T) -> String {
    // The parameter types are plain structs and enums of numbers and strings; serializing them
    // into memory cannot fail.
    serde_json::to_string(value).unwrap_or_default()
}

impl From<Algorithm> for pb::Algorithm {
    fn from(a: Algorithm) -> Self {
        match a {
            Algorithm::Cgps => pb::Algorithm::Cgps,
            Algorithm::NoConstraint => pb::Algorithm::NoConstraint,
            Algorithm::CostWeightedRegression => pb::Algorithm::CostWeightedRegression,
            Algorithm::Dagger => pb::Algorithm::Dagger,
        }
    }
}

/// The algorithm of a wire enum value (proto3 enums arrive as `i32`).
pub fn algorithm_from_wire(v: i32) -> Result<Algorithm, FieldError> {
    match pb::Algorithm::try_from(v) {
        Ok(pb::Algorithm::Cgps) => Ok(Algorithm::Cgps),
        Ok(pb::Algorithm::NoConstraint) => Ok(Algorithm::NoConstraint),
        Ok(pb::Algorithm::CostWeightedRegression) => Ok(Algorithm::CostWeightedRegression),
        Ok(pb::Algorithm::Dagger) => Ok(Algorithm::Dagger),
        _ => Err(FieldError::new("algorithm", format!("unknown algorithm {v}"))),
    }
}

impl From<&TrajectoryJob> for pb::TrajectoryJob {
    fn from(j: &TrajectoryJob) -> Self {
        Self {
            iteration: j.iteration,
            condition: wire(j.condition),
            seed: j.seed,
            algorithm: pb::Algorithm::from(j.algorithm) as i32,
            q: Some((&j.q).into()),
            policy: j.policy.as_ref().map(Into::into),
            lambda: j.lambda.clone(),
            cost_scale: j.cost_scale,
            inner_iterations: wire(j.inner_iterations),
            samples: wire(j.samples),
            sample_source_json: to_json(&j.sample_source),
            traj_opt_json: to_json(&j.traj_opt),
            rollouts: wire(j.rollouts),
            baselines_json: to_json(&j.baselines),
        }
    }
}

impl TryFrom<pb::TrajectoryJob> for TrajectoryJob {
    type Error = FieldError;
    /// Decodes and then runs [`TrajectoryJob::validate`], so a job that converts is one a worker
    /// can run.
    fn try_from(p: pb::TrajectoryJob) -> Result<Self, FieldError> {
        let q = required("q", p.q)?.try_into().map_err(|e: FieldError| e.within("q"))?;
        let policy = match p.policy {
            Some(policy) => Some(policy.try_into().map_err(|e: FieldError| e.within("policy"))?),
            None => None,
        };
        let job = TrajectoryJob {
            iteration: p.iteration,
            condition: p.condition as usize,
            seed: p.seed,
            algorithm: algorithm_from_wire(p.algorithm)?,
            q,
            policy,
            lambda: p.lambda,
            cost_scale: p.cost_scale,
            inner_iterations: dim("inner_iterations", p.inner_iterations, 10_000)?,
            samples: dim("samples", p.samples, MAX_DIM)?,
            sample_source: json_field("sample_source_json", &p.sample_source_json)?,
            traj_opt: json_field("traj_opt_json", &p.traj_opt_json)?,
            rollouts: dim("rollouts", p.rollouts, MAX_DIM)?,
            baselines: json_field("baselines_json", &p.baselines_json)?,
        };
        job.validate().map_err(|e| match &e {
            cgps_core::CoreError::InvalidParameter { name, .. }
                if !name.contains('.') && name != "lambda" =>
            {
                FieldError::new(format!("traj_opt_json.{name}"), e.to_string())
            }
            _ => FieldError::from_core("", &e).trimmed(),
        })?;
        Ok(job)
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
        Ok(Rollout {
            states: unpack_vectors("states", &p.states, t, n)?,
            actions: unpack_vectors("actions", &p.actions, t, m)?,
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
            mean_pass_mu: r.mean_pass_damping,
            covariance_outer_iterations: wire(r.covariance_outer_iterations),
            covariance_max_inner_iterations: wire(r.covariance_max_inner_iterations),
            covariance_last_change: r.covariance_last_change,
            timings: Some(pb::TrajOptTimings {
                linearization: r.timings.linearization,
                mean_pass: r.timings.mean_pass,
                line_search: r.timings.line_search,
                covariance_pass: r.timings.covariance_pass,
            }),
        }
    }
}

/// The report is informational (nothing downstream computes with it), so missing parts
/// decode as zeros rather than failing a result.
impl From<pb::TrajOptReport> for TrajOptReport {
    fn from(r: pb::TrajOptReport) -> Self {
        let t = r.timings.unwrap_or_default();
        Self {
            lagrangian_before: r.lagrangian_before.unwrap_or_default().into(),
            lagrangian_after: r.lagrangian_after.unwrap_or_default().into(),
            alpha: r.alpha,
            line_search_trials: r.line_search_trials as usize,
            merit_before: r.merit_before,
            merit_after: r.merit_after,
            mean_pass_damping: r.mean_pass_mu,
            covariance_outer_iterations: r.covariance_outer_iterations as usize,
            covariance_max_inner_iterations: r.covariance_max_inner_iterations as usize,
            covariance_last_change: r.covariance_last_change,
            timings: TrajOptTimings {
                linearization: t.linearization,
                mean_pass: t.mean_pass,
                line_search: t.line_search,
                covariance_pass: t.covariance_pass,
            },
        }
    }
}
