//! How a followed run ended: its final state, its verdict, and the exit status that reports
//! both. "The run finished" and "the policy works" are two statements, with two statuses.

use std::process::ExitCode;

use cgps_core::verdict::Verdict;
use cgps_proto::pb;

/// Exit status of a run that failed or was cancelled.
pub const EXIT_RUN_FAILED: u8 = 1;
/// Exit status, with `--require-success`, of a run that finished with a policy that fails its
/// task test on some condition (2 is clap's status for a bad command line).
pub const EXIT_TASK_FAILED: u8 = 3;

/// What `--require-success` means, shared by every command that follows a run.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct RequireSuccess {
    /// Exit with status 3 when the run finishes but its policy fails the task test on a
    /// training or held-out condition (status 1 means the run itself failed or was
    /// cancelled; 0, that it finished and, with this flag, that the policy solves the task).
    #[arg(long)]
    pub require_success: bool,
}

/// A run's end as seen by a client.
#[derive(Debug, Clone)]
pub struct Ended {
    /// The final state.
    pub state: pb::RunState,
    /// The final policy's task test (a run that finished has one).
    pub verdict: Option<Verdict>,
}

impl Ended {
    /// The exit status for this end.
    pub fn exit_code(&self, require: RequireSuccess) -> ExitCode {
        match (self.state, &self.verdict) {
            (pb::RunState::Succeeded, Some(v)) if require.require_success && !v.solved() => {
                ExitCode::from(EXIT_TASK_FAILED)
            }
            (pb::RunState::Succeeded, None) if require.require_success => {
                ExitCode::from(EXIT_TASK_FAILED)
            }
            (pb::RunState::Succeeded, _) => ExitCode::SUCCESS,
            _ => ExitCode::from(EXIT_RUN_FAILED),
        }
    }

    /// The closing line: how the run ended, and whether its policy works.
    pub fn closing_line(&self, run_id: &str) -> String {
        match (self.state, &self.verdict) {
            (pb::RunState::Succeeded, Some(v)) => {
                format!("run {run_id} finished all its iterations; {}", v.summary())
            }
            (pb::RunState::Succeeded, None) => {
                format!("run {run_id} finished all its iterations, but it has no verdict")
            }
            (state, _) => format!("run {run_id} {}: no verdict", state_word(state)),
        }
    }
}

/// A state as the word a person reads: a SUCCEEDED run has *finished*, which says nothing of
/// whether its policy works.
pub fn state_word(state: pb::RunState) -> &'static str {
    match state {
        pb::RunState::Unspecified => "unknown",
        pb::RunState::Pending => "pending",
        pb::RunState::Running => "running",
        pb::RunState::Succeeded => "finished",
        pb::RunState::Failed => "failed",
        pb::RunState::Cancelled => "cancelled",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cgps_core::Split;
    use cgps_core::verdict::ConditionVerdict;

    fn verdict(passed: bool) -> Verdict {
        Verdict {
            iteration: 1,
            criterion: "c".into(),
            conditions: vec![ConditionVerdict {
                split: Split::Train,
                condition: 0,
                policy_cost: 1.0,
                q_cost: Some(1.0),
                mean_forward_velocity: 0.0,
                fell: false,
                fell_at: None,
                passed,
                failure: None,
            }],
        }
    }

    #[test]
    fn exit_status_tells_a_failed_run_from_a_failed_policy() {
        let on = RequireSuccess { require_success: true };
        let off = RequireSuccess::default();
        let end = |state, v| Ended { state, verdict: v };
        let code = |e: Ended, r| format!("{:?}", e.exit_code(r));
        let ok = format!("{:?}", ExitCode::SUCCESS);
        let task = format!("{:?}", ExitCode::from(EXIT_TASK_FAILED));
        let run = format!("{:?}", ExitCode::from(EXIT_RUN_FAILED));
        assert_eq!(code(end(pb::RunState::Succeeded, Some(verdict(true))), on), ok);
        assert_eq!(code(end(pb::RunState::Succeeded, Some(verdict(false))), on), task);
        assert_eq!(code(end(pb::RunState::Succeeded, Some(verdict(false))), off), ok);
        assert_eq!(code(end(pb::RunState::Failed, None), on), run);
        assert_eq!(code(end(pb::RunState::Cancelled, None), off), run);
        let line = end(pb::RunState::Succeeded, Some(verdict(false))).closing_line("r");
        assert!(line.contains("finished") && line.contains("does NOT solve"), "{line}");
    }
}
