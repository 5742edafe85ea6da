//! What one iteration reports: the evaluation of the policy and the per-iteration record.

use serde::{Deserialize, Serialize};

use crate::duals::LambdaStats;

/// The deterministic policy (noise removed) evaluated on every condition.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Σ_t ℓ_t of the policy's rollout, per training condition (unscaled cost).
    pub train_cost: Vec<f64>,
    /// The same on the held-out conditions.
    pub test_cost: Vec<f64>,
}

/// Wall-clock seconds of the parts of one iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IterationTimings {
    /// Sum over jobs of their Algorithm 2 time (linearization included).
    pub traj_opt: f64,
    /// Sum over jobs of their linearization time.
    pub linearize: f64,
    /// Sum over jobs of their sampling time.
    pub sampling: f64,
    /// The wall time from dispatching the jobs to the last result (the parallel phase).
    pub jobs_wall: f64,
    /// The policy fit.
    pub fit: f64,
    /// The KL estimates and the dual update.
    pub duals: f64,
    /// The policy evaluation.
    pub evaluate: f64,
    /// The whole iteration.
    pub total: f64,
}

/// One record per iteration: the event payload of a run, and a row of `progress.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// The iteration (0-based) this record closes.
    pub iteration: u64,
    /// Cost of each q_i's mean controller (unscaled), per training condition.
    pub cost_q: Vec<f64>,
    /// Cost of the deterministic policy, per training condition.
    pub cost_policy: Vec<f64>,
    /// Cost of the deterministic policy, per held-out condition.
    pub cost_policy_test: Vec<f64>,
    /// Mean over t of the KL estimate D_KL(q(x_t)π(u_t|x_t) ‖ q(x_t,u_t)), per condition,
    /// after the policy fit.
    pub kl: Vec<f64>,
    /// λ after the dual update, over all conditions and time steps.
    pub lambda: LambdaStats,
    /// The cost multiplier used in this iteration.
    pub cost_scale: f64,
    /// The policy fit's final loss (for ISGPS, Φ at the new policy).
    pub fit_loss: f64,
    /// The effective sample size (Σ_j w_j)² / Σ_j w_j² of the importance weights at the new
    /// policy, per condition and time step (ISGPS, whose known failure is weight degeneracy);
    /// empty for the methods without importance weights.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub effective_sample_size: Vec<Vec<f64>>,
    /// Where the time went.
    pub timings: IterationTimings,
}

impl IterationRecord {
    /// The smallest and the mean effective sample size over every condition and time step,
    /// for the methods with importance weights.
    pub fn effective_sample_size_summary(&self) -> Option<(f64, f64)> {
        let all = self.effective_sample_size.iter().flatten();
        let count = all.clone().count();
        if count == 0 {
            return None;
        }
        let min = all.clone().copied().fold(f64::INFINITY, f64::min);
        Some((min, all.sum::<f64>() / count as f64))
    }
}
