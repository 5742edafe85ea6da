//! `IterationRecord`, the λ summary and iteration timings: produced by the coordinator,
//! read back by clients.

use cgps_core::cgps::{IterationRecord, IterationTimings};
use cgps_core::duals::LambdaStats;

use crate::pb;

impl From<&LambdaStats> for pb::LambdaSummary {
    fn from(s: &LambdaStats) -> Self {
        Self { min: s.min, mean: s.mean, max: s.max }
    }
}

impl From<&IterationTimings> for pb::IterationTimings {
    fn from(t: &IterationTimings) -> Self {
        Self {
            traj_opt: t.traj_opt,
            linearize: t.linearize,
            sampling: t.sampling,
            jobs_wall: t.jobs_wall,
            fit: t.fit,
            duals: t.duals,
            evaluate: t.evaluate,
            total: t.total,
        }
    }
}

impl From<&IterationRecord> for pb::IterationRecord {
    fn from(r: &IterationRecord) -> Self {
        Self {
            iteration: r.iteration,
            cost_q: r.cost_q.clone(),
            cost_policy: r.cost_policy.clone(),
            cost_policy_test: r.cost_policy_test.clone(),
            kl: r.kl.clone(),
            lambda: Some((&r.lambda).into()),
            cost_scale: r.cost_scale,
            fit_loss: r.fit_loss,
            timings: Some((&r.timings).into()),
            effective_sample_size: r
                .effective_sample_size
                .iter()
                .map(|e| pb::EffectiveSampleSize { per_step: e.clone() })
                .collect(),
        }
    }
}

impl From<pb::LambdaSummary> for LambdaStats {
    fn from(s: pb::LambdaSummary) -> Self {
        Self { min: s.min, mean: s.mean, max: s.max }
    }
}

impl From<pb::IterationTimings> for IterationTimings {
    fn from(t: pb::IterationTimings) -> Self {
        Self {
            traj_opt: t.traj_opt,
            linearize: t.linearize,
            sampling: t.sampling,
            jobs_wall: t.jobs_wall,
            fit: t.fit,
            duals: t.duals,
            evaluate: t.evaluate,
            total: t.total,
        }
    }
}

/// Clients read records back into the core type (to write `progress.csv` and
/// `events.jsonl`); every field is plain data, so nothing can be invalid.
impl From<pb::IterationRecord> for IterationRecord {
    fn from(r: pb::IterationRecord) -> Self {
        Self {
            iteration: r.iteration,
            cost_q: r.cost_q,
            cost_policy: r.cost_policy,
            cost_policy_test: r.cost_policy_test,
            kl: r.kl,
            lambda: r.lambda.unwrap_or_default().into(),
            cost_scale: r.cost_scale,
            fit_loss: r.fit_loss,
            timings: r.timings.unwrap_or_default().into(),
            effective_sample_size: r
                .effective_sample_size
                .into_iter()
                .map(|e| e.per_step)
                .collect(),
        }
    }
}
