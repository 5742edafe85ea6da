//! The task test of a trained policy on every condition: [`Task::verdict`].

use cgps_core::cgps::{policy_rollout, rollout_cost};
use cgps_core::verdict::{ConditionVerdict, Verdict};
use cgps_core::{PolicyLinearization, Problem, Split};
use rayon::prelude::*;

use crate::task::Task;

impl Task {
    /// What [`Task::success`] asks, in words, with this task's thresholds.
    pub fn criterion(&self) -> String {
        let s = &self.spec().success;
        let target = self.cost(Split::Train, 0).map_or(0.0, |c| c.params().target_velocity);
        let velocity = format!("mean forward velocity ≥ {:.3} m/s", s.velocity_fraction * target);
        match self.robot().fall_criterion(s) {
            Some(fall) => format!("{fall} and {velocity}"),
            None => velocity,
        }
    }

    /// The task test of `policy` (the one after `iteration` completed iterations) on every
    /// training and held-out condition: the deterministic policy's rollout from each mean
    /// initial state, judged by [`Task::success`]. `q_costs[i]` is training condition i's
    /// trajectory cost in the last iteration (the iteration record's `cost_q`); it is missing
    /// when no iteration has run. Rollouts run in parallel; the result does not depend on it.
    pub fn verdict(
        &self,
        policy: &(dyn PolicyLinearization + Sync),
        iteration: u64,
        q_costs: &[f64],
    ) -> Verdict {
        let keys: Vec<(Split, usize)> = [Split::Train, Split::Test]
            .into_iter()
            .flat_map(|split| (0..self.num_conditions(split)).map(move |i| (split, i)))
            .collect();
        let conditions = keys
            .into_par_iter()
            .map(|(split, i)| {
                let rollout = policy_rollout(self, split, i, policy);
                let policy_cost = rollout_cost(self, split, i, &rollout);
                let q_cost = match split {
                    Split::Train => q_costs.get(i).copied(),
                    Split::Test => None,
                };
                let judged = rollout.map_err(|e| e.to_string()).and_then(|(xs, us)| {
                    self.success(split, i, &xs, &us).map_err(|e| e.to_string())
                });
                match judged {
                    Ok(r) => ConditionVerdict {
                        split,
                        condition: i,
                        policy_cost,
                        q_cost,
                        mean_forward_velocity: r.mean_forward_velocity,
                        fell: r.fell,
                        fell_at: r.fell_at_step.map(|t| t as f64 * self.dt()),
                        passed: r.success,
                        failure: None,
                    },
                    Err(reason) => ConditionVerdict {
                        split,
                        condition: i,
                        policy_cost,
                        q_cost,
                        mean_forward_velocity: 0.0,
                        fell: false,
                        fell_at: None,
                        passed: false,
                        failure: Some(reason),
                    },
                }
            })
            .collect();
        Verdict { iteration, criterion: self.criterion(), conditions }
    }
}
