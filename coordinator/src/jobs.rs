//! `JobBoard`: the jobs of a run's current iteration, by condition, with the worker and
//! attempt of each and where it stands. The scheduler writes it; the dashboard reads it.

use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use serde::Serialize;

/// Where one job stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Waiting for a free worker slot (first attempt or a retry).
    Queued,
    /// Sent to a worker; no answer yet.
    Running,
    /// Its result is in.
    Done,
    /// It failed the run (an application error, or out of attempts).
    Failed,
    /// The run stopped (cancelled, failed elsewhere, shut down) before its result came.
    Stopped,
}

/// One job of the current iteration.
#[derive(Debug, Clone, Serialize)]
pub struct JobView {
    /// The training condition i.
    pub condition: usize,
    /// The attempt (0 first).
    pub attempt: u32,
    /// The worker of the latest attempt; empty while the first is queued.
    pub worker: String,
    /// Where it stands.
    pub state: JobState,
    /// For a running job, the seconds since its latest attempt went out; for a done one, how
    /// long that attempt took.
    pub seconds: f64,
    /// Why the previous attempt failed, if one did.
    pub last_error: String,
}

struct Slot {
    view: JobView,
    since: Instant,
}

#[derive(Default)]
struct Board {
    iteration: u64,
    jobs: Vec<Slot>,
}

/// The current iteration's jobs of one run.
#[derive(Default)]
pub struct JobBoard {
    // A std mutex: held only to update or copy a handful of entries.
    board: Mutex<Board>,
}

/// A copy of the board.
#[derive(Debug, Clone, Serialize)]
pub struct JobsSnapshot {
    /// The iteration the jobs belong to.
    pub iteration: u64,
    /// One entry per job, in condition order.
    pub jobs: Vec<JobView>,
}

impl JobBoard {
    fn lock(&self) -> MutexGuard<'_, Board> {
        self.board.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A new iteration's jobs, all queued, one per entry of `conditions`.
    pub fn start(&self, iteration: u64, conditions: impl IntoIterator<Item = usize>) {
        let now = Instant::now();
        let jobs = conditions
            .into_iter()
            .map(|condition| Slot {
                view: JobView {
                    condition,
                    attempt: 0,
                    worker: String::new(),
                    state: JobState::Queued,
                    seconds: 0.0,
                    last_error: String::new(),
                },
                since: now,
            })
            .collect();
        *self.lock() = Board { iteration, jobs };
    }

    /// Job `idx` (its index in [`Self::start`]'s order) moved to `state`.
    pub fn set(&self, idx: usize, attempt: u32, worker: Option<&str>, state: JobState) {
        let mut b = self.lock();
        let Some(slot) = b.jobs.get_mut(idx) else { return };
        let now = Instant::now();
        if state != JobState::Done {
            slot.since = now;
        } else {
            slot.view.seconds = now.duration_since(slot.since).as_secs_f64();
        }
        slot.view.attempt = attempt;
        slot.view.state = state;
        if let Some(w) = worker {
            slot.view.worker = w.to_string();
        }
    }

    /// Job `idx` is queued again for `attempt` after `error`.
    pub fn retry(&self, idx: usize, attempt: u32, error: &str) {
        self.set(idx, attempt, None, JobState::Queued);
        if let Some(slot) = self.lock().jobs.get_mut(idx) {
            slot.view.last_error = error.to_string();
        }
    }

    /// Marks every job still queued or running as stopped: the run gave up on them.
    pub fn stop_unfinished(&self) {
        let mut b = self.lock();
        let now = Instant::now();
        for slot in &mut b.jobs {
            if matches!(slot.view.state, JobState::Queued | JobState::Running) {
                slot.view.seconds = now.duration_since(slot.since).as_secs_f64();
                slot.view.state = JobState::Stopped;
            }
        }
    }

    /// A copy, with running jobs' seconds counted up to now.
    pub fn snapshot(&self) -> JobsSnapshot {
        let b = self.lock();
        let now = Instant::now();
        let jobs = b
            .jobs
            .iter()
            .map(|s| {
                let mut v = s.view.clone();
                if v.state == JobState::Running {
                    v.seconds = now.duration_since(s.since).as_secs_f64();
                }
                v
            })
            .collect();
        JobsSnapshot { iteration: b.iteration, jobs }
    }
}

/// Marks its board's unfinished jobs as stopped when dropped.
pub struct StopUnfinished<'a>(pub &'a JobBoard);

impl Drop for StopUnfinished<'_> {
    fn drop(&mut self) {
        self.0.stop_unfinished();
    }
}
