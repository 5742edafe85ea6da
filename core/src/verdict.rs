//! [`Verdict`]: whether a trained policy solves its task, condition by condition.
//!
//! A run that did all its iterations has *finished*; whether its policy *works* is a second,
//! separate statement, made by the task's own test on every training and held-out condition.
//! The test itself belongs to the task (the simulator's `Task::verdict`); this module holds
//! the result, so that the state machine's records, the wire and the command line share it.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::problem::Split;

/// One condition's result of the task test, from the deterministic policy's rollout (μπ, no
/// noise) from the condition's mean initial state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionVerdict {
    /// Training or held-out.
    pub split: Split,
    /// The condition's index within its split.
    pub condition: usize,
    /// The rollout's cost, Σ_t ℓ(x_t, u_t) unscaled (the iteration records' `cost_policy`).
    pub policy_cost: f64,
    /// q_i's nominal cost in the last iteration; `None` for held-out conditions, which have no
    /// trajectory distribution.
    pub q_cost: Option<f64>,
    /// (x_root(end) − x_root(start)) / duration, m/s.
    pub mean_forward_velocity: f64,
    /// Whether the robot fell (the walker's torso too low or tilted; never for the swimmer).
    pub fell: bool,
    /// When it fell: the time of the first state that failed the fall test, s from the start.
    /// Absent when it did not fall, or when the verdict does not say (it is optional on the
    /// wire and in `verdict.json`).
    #[serde(default)]
    pub fell_at: Option<f64>,
    /// Whether the rollout passed the task test.
    pub passed: bool,
    /// Why the rollout could not be judged (it diverged or left the simulator's range); such a
    /// condition has not passed.
    pub failure: Option<String>,
}

impl ConditionVerdict {
    /// π's cost over q's, where q exists.
    pub fn cost_ratio(&self) -> Option<f64> {
        self.q_cost.map(|q| self.policy_cost / q)
    }

    /// One word for the outcome: `passed`, `fell`, `slow`, or `failed` (no rollout).
    pub fn outcome(&self) -> &'static str {
        match (self.passed, self.fell, &self.failure) {
            (_, _, Some(_)) => "failed",
            (true, _, None) => "passed",
            (false, true, None) => "fell",
            (false, false, None) => "slow",
        }
    }
}

/// The task test of a policy on every condition of its task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// The policy judged is the one after this many completed iterations.
    pub iteration: u64,
    /// What the task test asks, in words (e.g. "mean forward velocity ≥ 0.32 m/s").
    pub criterion: String,
    /// Training conditions first, then held-out ones, each in index order.
    pub conditions: Vec<ConditionVerdict>,
}

impl Verdict {
    /// Whether the policy solves the task: it passed the test on every training and every
    /// held-out condition (and there was at least one).
    pub fn solved(&self) -> bool {
        !self.conditions.is_empty() && self.conditions.iter().all(|c| c.passed)
    }

    /// (passed, total) on `split`.
    pub fn passed(&self, split: Split) -> (usize, usize) {
        let of: Vec<_> = self.conditions.iter().filter(|c| c.split == split).collect();
        (of.iter().filter(|c| c.passed).count(), of.len())
    }

    /// The one line that says whether the policy solves the task.
    pub fn summary(&self) -> String {
        let (train_ok, train) = self.passed(Split::Train);
        let (test_ok, test) = self.passed(Split::Test);
        let counts = format!(
            "{train_ok} of {train} training and {test_ok} of {test} held-out conditions passed"
        );
        if self.solved() {
            format!("verdict: the policy SOLVES the task ({counts}; test: {})", self.criterion)
        } else {
            format!(
                "verdict: the policy does NOT solve the task ({counts}; test: {})",
                self.criterion
            )
        }
    }
}

/// The table of [`Verdict`]: one row per condition, then the summary line.
impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<9} {:>9} {:>12} {:>12} {:>7} {:>13} {:>9} {:>7}",
            "split", "condition", "policy cost", "q cost", "pi/q", "velocity m/s", "fell", "task"
        )?;
        for c in &self.conditions {
            let split = match c.split {
                Split::Train => "train",
                Split::Test => "held-out",
            };
            let q = c.q_cost.map_or("-".to_string(), |q| format!("{q:.4}"));
            let ratio = c.cost_ratio().map_or("-".to_string(), |r| format!("{r:.3}"));
            let velocity = if c.failure.is_some() {
                "-".to_string()
            } else {
                format!("{:.3}", c.mean_forward_velocity)
            };
            let fell = match (c.fell, c.fell_at) {
                (true, Some(t)) => format!("at {t:.2} s"),
                (true, None) => "yes".to_string(),
                (false, _) => "no".to_string(),
            };
            writeln!(
                f,
                "{split:<9} {:>9} {:>12.4} {q:>12} {ratio:>7} {velocity:>13} {fell:>9} {:>7}",
                c.condition,
                c.policy_cost,
                c.outcome()
            )?;
        }
        write!(f, "{}", self.summary())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(split: Split, condition: usize, passed: bool, fell: bool) -> ConditionVerdict {
        ConditionVerdict {
            split,
            condition,
            policy_cost: 10.0,
            q_cost: (split == Split::Train).then_some(8.0),
            mean_forward_velocity: 0.3,
            fell,
            fell_at: fell.then_some(1.5),
            passed,
            failure: None,
        }
    }

    #[test]
    fn solved_needs_every_training_and_held_out_condition() {
        let mut v = Verdict {
            iteration: 3,
            criterion: "mean forward velocity ≥ 0.32 m/s".into(),
            conditions: vec![row(Split::Train, 0, true, false), row(Split::Test, 0, true, false)],
        };
        assert!(v.solved());
        assert!(v.summary().contains("SOLVES"));
        v.conditions[1].passed = false;
        assert!(!v.solved());
        assert_eq!(v.passed(Split::Train), (1, 1));
        assert_eq!(v.passed(Split::Test), (0, 1));
        assert!(v.summary().contains("does NOT solve"));
        assert!(v.summary().contains("0 of 1 held-out"));
        v.conditions.clear();
        assert!(!v.solved(), "an empty verdict solves nothing");
    }

    #[test]
    fn table_has_a_row_per_condition_and_the_ratio_only_where_q_exists() {
        let v = Verdict {
            iteration: 1,
            criterion: "c".into(),
            conditions: vec![row(Split::Train, 0, false, true), row(Split::Test, 1, false, false)],
        };
        let text = v.to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(lines[1].starts_with("train") && lines[1].contains("1.250"), "{}", lines[1]);
        assert!(lines[1].ends_with("fell"), "{}", lines[1]);
        assert!(lines[2].starts_with("held-out") && lines[2].ends_with("slow"), "{}", lines[2]);
        assert!(lines[3].starts_with("verdict:"));
    }
}
