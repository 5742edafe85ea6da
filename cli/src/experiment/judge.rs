//! Judging: a run's final policy against the success criteria, from the policy file and the
//! run's iteration records.

use cgps_coordinator::RunConfig;
use cgps_core::cgps::{IterationRecord, policy_rollout};
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::problem::{Problem, Split};
use cgps_core::verdict::Verdict;

use super::run::Run;

/// What one run came to: the run and, if it left a policy, its judgement.
pub struct Outcome {
    /// The run, with its records.
    pub run: Run,
    /// `None` when the run wrote no policy (it failed before the end).
    pub judgement: Option<Judgement>,
}

/// The final policy judged on every training condition.
pub struct Judgement {
    /// Both criteria held on every condition.
    pub success: bool,
    /// The policy's unscaled task cost, mean over the training conditions.
    pub final_cost: f64,
    /// The first iteration (1-based) from which the cost criterion held to the end; only
    /// when `success`.
    pub iterations_to_success: Option<u64>,
    /// One line per condition and criterion that failed.
    pub notes: Vec<String>,
    /// The task's own test on every training and held-out condition (`cgps eval`'s table).
    pub verdict: Verdict,
}

impl Outcome {
    /// Whether the run succeeded (a run without a policy did not).
    pub fn succeeded(&self) -> bool {
        self.judgement.as_ref().is_some_and(|j| j.success)
    }
}

/// Judges a run's `policy.json`, if it wrote one.
/// A run that failed is not judged: the policy it left is whatever it had when it stopped.
pub fn outcome(run: Run) -> anyhow::Result<Outcome> {
    let judgement = match GaussianMlpPolicy::load(run.run_dir.join("policy.json")) {
        Ok(_) if run.failure.is_some() => None,
        Ok(policy) => Some(judge(&run.config, &policy, &run.records)?),
        Err(_) => None,
    };
    Ok(Outcome { run, judgement })
}

/// The success criteria of the issue, on every training condition, with the noise removed:
/// the task's own success test (forward velocity ≥ 80% of the target; for the walker, no fall)
/// and the policy's cost within 10% of the final trajectory distribution's cost.
///
/// "Iterations to success" is the first iteration from which the cost criterion held on every
/// condition through the end of the run, given only when the final policy succeeds.
pub fn judge(
    config: &RunConfig,
    policy: &GaussianMlpPolicy,
    records: &[IterationRecord],
) -> anyhow::Result<Judgement> {
    let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
    let last = records.last();
    let mut success = last.is_some();
    let mut notes = Vec::new();
    let mut total = 0.0;
    for i in 0..task.num_conditions(Split::Train) {
        let c = task.condition(Split::Train, i);
        let (xs, us) = match policy_rollout(&task, Split::Train, i, policy) {
            Ok(r) => r,
            Err(e) => {
                success = false;
                notes.push(format!("condition {i}: rollout failed: {e}"));
                continue;
            }
        };
        let cost: f64 =
            xs.iter().zip(&us).enumerate().map(|(t, (x, u))| c.cost.value(t, x, u)).sum();
        total += cost;
        let report = task.success(Split::Train, i, &xs, &us).map_err(|e| anyhow::anyhow!("{e}"))?;
        if !report.success {
            success = false;
            notes.push(format!(
                "condition {i}: task test failed (mean forward velocity {:.3} m/s{})",
                report.mean_forward_velocity,
                if report.fell { ", fell" } else { "" }
            ));
        }
        if let Some(r) = last {
            let q_cost = r.cost_q.get(i).copied().unwrap_or(f64::NAN);
            // A NaN on either side is a failure too.
            if cost.partial_cmp(&(1.10 * q_cost)).is_none_or(|o| o.is_gt()) {
                success = false;
                notes.push(format!(
                    "condition {i}: policy cost {cost:.4} vs trajectory cost {q_cost:.4}"
                ));
            }
        }
    }
    let q_costs = last.map(|r| r.cost_q.clone()).unwrap_or_default();
    let verdict = task.verdict(policy, records.len() as u64, &q_costs);
    let n = task.num_conditions(Split::Train).max(1) as f64;
    let within =
        |r: &IterationRecord| r.cost_policy.iter().zip(&r.cost_q).all(|(p, q)| *p <= 1.10 * q);
    let iterations_to_success = success
        .then(|| records.iter().rposition(|r| !within(r)).map_or(0, |k| k + 1))
        .filter(|&k| k < records.len())
        .map(|k| records[k].iteration + 1);
    Ok(Judgement { success, final_cost: total / n, iterations_to_success, notes, verdict })
}
