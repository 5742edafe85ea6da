//! `Verdict`: the final policy's task test, produced by the coordinator, read back by clients.

use cgps_core::Split;
use cgps_core::verdict::{ConditionVerdict, Verdict};

use crate::FieldError;
use crate::pb;

impl From<Split> for pb::Split {
    fn from(s: Split) -> Self {
        match s {
            Split::Train => pb::Split::Train,
            Split::Test => pb::Split::Test,
        }
    }
}

impl From<&ConditionVerdict> for pb::ConditionVerdict {
    fn from(c: &ConditionVerdict) -> Self {
        Self {
            split: pb::Split::from(c.split) as i32,
            condition: c.condition as u32,
            policy_cost: c.policy_cost,
            q_cost: c.q_cost,
            mean_forward_velocity: c.mean_forward_velocity,
            fell: c.fell,
            fell_at: c.fell_at,
            passed: c.passed,
            failure: c.failure.clone().unwrap_or_default(),
        }
    }
}

impl From<&Verdict> for pb::Verdict {
    fn from(v: &Verdict) -> Self {
        Self {
            iteration: v.iteration,
            criterion: v.criterion.clone(),
            conditions: v.conditions.iter().map(Into::into).collect(),
            solved: v.solved(),
        }
    }
}

impl TryFrom<pb::ConditionVerdict> for ConditionVerdict {
    type Error = FieldError;

    fn try_from(c: pb::ConditionVerdict) -> Result<Self, FieldError> {
        let split = match pb::Split::try_from(c.split) {
            Ok(pb::Split::Train) => Split::Train,
            Ok(pb::Split::Test) => Split::Test,
            _ => return Err(FieldError::new("split", format!("{} is not a split", c.split))),
        };
        Ok(Self {
            split,
            condition: c.condition as usize,
            policy_cost: c.policy_cost,
            q_cost: c.q_cost,
            mean_forward_velocity: c.mean_forward_velocity,
            fell: c.fell,
            fell_at: c.fell_at,
            passed: c.passed,
            failure: (!c.failure.is_empty()).then_some(c.failure),
        })
    }
}

impl TryFrom<pb::Verdict> for Verdict {
    type Error = FieldError;

    /// Checks that `solved` agrees with the conditions, so a client never shows a summary
    /// that its own table contradicts.
    fn try_from(v: pb::Verdict) -> Result<Self, FieldError> {
        let conditions = v
            .conditions
            .into_iter()
            .enumerate()
            .map(|(k, c)| {
                ConditionVerdict::try_from(c).map_err(|e| e.within(&format!("conditions[{k}]")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let verdict = Self { iteration: v.iteration, criterion: v.criterion, conditions };
        if verdict.solved() != v.solved {
            return Err(FieldError::new(
                "solved",
                format!("is {} but the conditions say {}", v.solved, verdict.solved()),
            ));
        }
        Ok(verdict)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_a_contradicting_summary_is_refused() {
        let v = Verdict {
            iteration: 7,
            criterion: "mean forward velocity ≥ 0.32 m/s".into(),
            conditions: vec![
                ConditionVerdict {
                    split: Split::Train,
                    condition: 0,
                    policy_cost: 5.0,
                    q_cost: Some(4.5),
                    mean_forward_velocity: 0.33,
                    fell: false,
                    fell_at: None,
                    passed: true,
                    failure: None,
                },
                ConditionVerdict {
                    split: Split::Test,
                    condition: 1,
                    policy_cost: 1e6,
                    q_cost: None,
                    mean_forward_velocity: 0.1,
                    fell: true,
                    fell_at: Some(2.37),
                    passed: false,
                    failure: None,
                },
                ConditionVerdict {
                    split: Split::Test,
                    condition: 2,
                    policy_cost: 1e6,
                    q_cost: None,
                    mean_forward_velocity: 0.0,
                    fell: false,
                    fell_at: None,
                    passed: false,
                    failure: Some("diverged at t = 3".into()),
                },
            ],
        };
        let wire = pb::Verdict::from(&v);
        assert!(!wire.solved);
        assert_eq!(Verdict::try_from(wire.clone()).expect("decodes"), v);
        let mut lying = wire.clone();
        lying.solved = true;
        assert_eq!(Verdict::try_from(lying).expect_err("refused").field, "solved");
        let mut bad = wire;
        bad.conditions[1].split = 0;
        assert_eq!(Verdict::try_from(bad).expect_err("refused").field, "conditions[1].split");
    }
}
