//! `RunHandle`: one run's shared status, event history and cancel signal.
//!
//! The run's driver is the only writer of events; API handlers read. Events are numbered
//! from 0 without gaps, and an event is published only after the checkpoint that contains
//! it is on disk, so a client that saw iteration k's event knows a restart resumes after k.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use cgps_core::cgps::{Cgps, IterationRecord};
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::verdict::Verdict;
use cgps_proto::pb;
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;

use crate::checkpoint::{CHECKPOINT_VERSION, Checkpoint};
use crate::events::{EventKind, RunEvent, RunState, now_ms};
use crate::jobs::JobBoard;
use crate::run_config::RunConfig;

/// The mutable part of a run.
#[derive(Debug, Clone)]
pub struct RunStatus {
    /// The state.
    pub state: RunState,
    /// Why it failed (empty otherwise).
    pub error: String,
    /// Completed iterations.
    pub completed_iterations: u64,
    /// Every event so far.
    pub events: Vec<RunEvent>,
    /// The latest policy and the number of completed iterations it comes from.
    pub policy: Option<(u64, GaussianMlpPolicy)>,
}

impl RunStatus {
    /// The final policy's task test, once the run has published it.
    pub fn verdict(&self) -> Option<&Verdict> {
        self.events.iter().rev().find_map(|e| match &e.kind {
            EventKind::Verdict(v) => Some(v),
            _ => None,
        })
    }
}

/// What a list of runs shows of one, read without copying its history.
#[derive(Debug, Clone)]
pub struct RunGlance {
    /// The state.
    pub state: RunState,
    /// Why it failed (empty otherwise).
    pub error: String,
    /// Completed iterations.
    pub completed_iterations: u64,
    /// The number of events so far (the next one's sequence).
    pub next_sequence: u64,
    /// The latest iteration's record.
    pub last_iteration: Option<IterationRecord>,
    /// The verdict, once published.
    pub verdict: Option<Verdict>,
}

/// One run.
pub struct RunHandle {
    /// The run's id.
    pub id: String,
    /// The parsed config.
    pub config: RunConfig,
    /// The resolved config, TOML (compared on idempotent resubmission).
    pub config_toml: String,
    /// Submission time, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// The current iteration's jobs.
    pub jobs: JobBoard,
    // A std mutex: held only to copy or append, never across an await.
    status: Mutex<RunStatus>,
    events_len: watch::Sender<u64>,
    cancel: watch::Sender<bool>,
}

impl RunHandle {
    /// A new run in `state` with the given history.
    pub fn new(id: String, config: RunConfig, created_unix_ms: u64, status: RunStatus) -> Self {
        let config_toml = config.to_toml();
        let (events_len, _) = watch::channel(status.events.len() as u64);
        let (cancel, _) = watch::channel(false);
        Self {
            id,
            config,
            config_toml,
            created_unix_ms,
            jobs: JobBoard::default(),
            status: Mutex::new(status),
            events_len,
            cancel,
        }
    }

    /// A run restored from its checkpoint.
    pub fn from_checkpoint(c: &Checkpoint, config: RunConfig) -> Self {
        let policy = c.cgps.as_ref().and_then(|g| g.policy().map(|p| (g.iteration(), p.clone())));
        let status = RunStatus {
            state: c.state,
            error: c.error.clone(),
            completed_iterations: c.cgps.as_ref().map_or(0, Cgps::iteration),
            events: c.events.clone(),
            policy,
        };
        Self::new(c.run_id.clone(), config, c.created_unix_ms, status)
    }

    fn lock(&self) -> MutexGuard<'_, RunStatus> {
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A copy of the status.
    pub fn status(&self) -> RunStatus {
        self.lock().clone()
    }

    /// The state, progress, latest record and verdict.
    pub fn glance(&self) -> RunGlance {
        let s = self.lock();
        RunGlance {
            state: s.state,
            error: s.error.clone(),
            completed_iterations: s.completed_iterations,
            next_sequence: s.events.len() as u64,
            last_iteration: s.events.iter().rev().find_map(|e| match &e.kind {
                EventKind::Iteration(r) => Some(r.clone()),
                _ => None,
            }),
            verdict: s.verdict().cloned(),
        }
    }

    /// The latest policy and the number of completed iterations it comes from.
    pub fn policy(&self) -> Option<(u64, GaussianMlpPolicy)> {
        self.lock().policy.clone()
    }

    /// The state.
    pub fn state(&self) -> RunState {
        self.lock().state
    }

    /// The iteration of the published verdict's policy, if the run has one.
    pub fn verdict_iteration(&self) -> Option<u64> {
        self.lock().verdict().map(|v| v.iteration)
    }

    /// The event that would be published next with `kind` (not yet published).
    pub fn next_event(&self, kind: EventKind) -> RunEvent {
        RunEvent { sequence: self.lock().events.len() as u64, unix_ms: now_ms(), kind }
    }

    /// The checkpoint of the run as it will be once `event` (from [`Self::next_event`]) is
    /// published with `state`; `cgps` is filled by the caller.
    pub fn checkpoint_with(&self, state: RunState, error: &str, event: &RunEvent) -> Checkpoint {
        let s = self.lock();
        let mut events = s.events.clone();
        events.push(event.clone());
        Checkpoint {
            version: CHECKPOINT_VERSION,
            run_id: self.id.clone(),
            config_toml: self.config_toml.clone(),
            created_unix_ms: self.created_unix_ms,
            state,
            error: error.to_string(),
            events,
            cgps: None,
        }
    }

    /// Publishes `event` (whose checkpoint is on disk) and updates the status from it.
    pub fn publish(&self, event: RunEvent, cgps: Option<&Cgps>) {
        let len = {
            let mut s = self.lock();
            match &event.kind {
                EventKind::State { state, message } => {
                    s.state = *state;
                    if *state == RunState::Failed {
                        s.error = message.clone();
                    }
                }
                EventKind::Iteration(_) | EventKind::Verdict(_) => {}
            }
            if let Some(g) = cgps {
                s.completed_iterations = g.iteration();
                if let Some(p) = g.policy() {
                    s.policy = Some((g.iteration(), p.clone()));
                }
            }
            s.events.push(event);
            s.events.len() as u64
        };
        self.events_len.send_replace(len);
    }

    /// Events from `from` on, and whether the run has ended (so no more will come).
    pub fn events_from(&self, from: u64) -> (Vec<RunEvent>, bool) {
        let s = self.lock();
        let start = (from as usize).min(s.events.len());
        (s.events[start..].to_vec(), s.state.is_terminal())
    }

    /// Changes whenever an event is published.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.events_len.subscribe()
    }

    /// Asks the driver to stop the run.
    pub fn cancel(&self) {
        self.cancel.send_replace(true);
    }

    /// Cancels the run unless it has ended, and waits up to `wait` for it to stop, so that
    /// the caller can answer with the state the cancel leads to rather than the one it
    /// interrupts: a run between or inside job rounds stops within moments; one busy with
    /// work that does not look at the signal (its start-up) stops when that work ends.
    pub async fn cancel_and_wait(&self, wait: Duration) {
        if self.state().is_terminal() {
            return;
        }
        self.cancel();
        let mut changed = self.subscribe();
        let stopped = async {
            while !self.state().is_terminal() {
                if changed.changed().await.is_err() {
                    break;
                }
            }
        };
        let _ = tokio::time::timeout(wait, stopped).await;
    }

    /// The run's events from sequence `from` on: the stored history, then each new event
    /// as it is published, ending after the last event of a run that has ended (or when the
    /// receiver is dropped). `WatchRun` and the dashboard's event stream both read this.
    pub fn follow(self: Arc<Self>, from: u64) -> ReceiverStream<RunEvent> {
        let (tx, rx) = mpsc::channel(64);
        tokio::spawn(async move {
            let mut changed = self.subscribe();
            let mut next = from;
            loop {
                changed.borrow_and_update();
                let (events, ended) = self.events_from(next);
                for e in events {
                    next = e.sequence + 1;
                    if tx.send(e).await.is_err() {
                        return; // the reader went away
                    }
                }
                if ended && self.events_from(next).0.is_empty() {
                    return;
                }
                if changed.changed().await.is_err() {
                    return;
                }
            }
        });
        ReceiverStream::new(rx)
    }

    /// Turns true when the run is cancelled.
    pub fn cancel_signal(&self) -> watch::Receiver<bool> {
        self.cancel.subscribe()
    }

    /// The wire summary.
    pub fn to_pb(&self) -> pb::Run {
        let s = self.lock();
        pb::Run {
            run_id: self.id.clone(),
            state: pb::RunState::from(s.state) as i32,
            completed_iterations: s.completed_iterations,
            total_iterations: self.config.cgps.iterations,
            error: s.error.clone(),
            config_toml: self.config_toml.clone(),
            created_unix_ms: self.created_unix_ms,
            next_sequence: s.events.len() as u64,
            verdict: s.verdict().map(Into::into),
        }
    }
}
