//! A run's states and events, as stored in its checkpoint and streamed by WatchRun.

use cgps_core::cgps::IterationRecord;
use cgps_core::verdict::Verdict;
use cgps_proto::pb;
use serde::{Deserialize, Serialize};

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    /// Accepted; the task and initial trajectories are being prepared.
    Pending,
    /// Iterating.
    Running,
    /// Every iteration done.
    Succeeded,
    /// Stopped by an error.
    Failed,
    /// Stopped by a client.
    Cancelled,
}

impl RunState {
    /// Whether the run will never change again.
    pub fn is_terminal(self) -> bool {
        matches!(self, RunState::Succeeded | RunState::Failed | RunState::Cancelled)
    }

    /// The stable lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            RunState::Pending => "pending",
            RunState::Running => "running",
            RunState::Succeeded => "succeeded",
            RunState::Failed => "failed",
            RunState::Cancelled => "cancelled",
        }
    }
}

impl From<RunState> for pb::RunState {
    fn from(s: RunState) -> Self {
        match s {
            RunState::Pending => pb::RunState::Pending,
            RunState::Running => pb::RunState::Running,
            RunState::Succeeded => pb::RunState::Succeeded,
            RunState::Failed => pb::RunState::Failed,
            RunState::Cancelled => pb::RunState::Cancelled,
        }
    }
}

/// What happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// An iteration finished.
    Iteration(IterationRecord),
    /// The run changed state.
    State {
        /// The new state.
        state: RunState,
        /// Why.
        message: String,
    },
    /// The final policy's task test, just before the run's last state change.
    Verdict(Verdict),
}

/// One event of a run, numbered from 0 without gaps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunEvent {
    /// The event's number.
    pub sequence: u64,
    /// Milliseconds since the Unix epoch.
    pub unix_ms: u64,
    /// What happened.
    pub kind: EventKind,
}

impl RunEvent {
    /// The wire form, for `run_id`.
    pub fn to_pb(&self, run_id: &str) -> pb::RunEvent {
        let kind = match &self.kind {
            EventKind::Iteration(r) => pb::run_event::Kind::Iteration(r.into()),
            EventKind::State { state, message } => pb::run_event::Kind::State(pb::StateChange {
                state: pb::RunState::from(*state) as i32,
                message: message.clone(),
            }),
            EventKind::Verdict(v) => pb::run_event::Kind::Verdict(v.into()),
        };
        pb::RunEvent {
            sequence: self.sequence,
            run_id: run_id.to_string(),
            unix_ms: self.unix_ms,
            kind: Some(kind),
        }
    }
}

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(0)
}
