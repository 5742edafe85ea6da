//! `RunRegistry`: every run of this coordinator, submission and resumption.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::task::JoinHandle;

use crate::checkpoint::{self, CHECKPOINT_VERSION, Checkpoint};
use crate::driver::{self, DriverContext};
use crate::error::CoordinatorError;
use crate::events::{EventKind, RunEvent, RunState, now_ms};
use crate::run::{RunHandle, RunStatus};
use crate::run_config::RunConfig;

/// Why a submission was refused.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    /// The id is taken by a run with another config.
    #[error("run {0} already exists with a different config")]
    Conflict(String),
    /// The first checkpoint could not be written.
    #[error("{0}")]
    Storage(#[from] CoordinatorError),
    /// As many runs as the coordinator allows are pending or running.
    #[error("{0} runs are pending or running, the most this coordinator takes at once")]
    Full(usize),
    /// The run alone needs more memory than the coordinator's budget for all runs.
    #[error(
        "the run would hold about {} MiB at its peak (RunConfig::memory_bytes), more than \
         this coordinator's budget of {} MiB for all runs; lower the horizon, the conditions \
         or the samples",
        .0 >> 20,
        .1 >> 20
    )]
    TooLarge(usize, usize),
    /// The run would fit the budget, but not beside the runs already pending or running.
    #[error(
        "the run would hold about {} MiB at its peak; the runs pending or running hold about \
         {} MiB of this coordinator's {} MiB budget",
        .0 >> 20,
        .1 >> 20,
        .2 >> 20
    )]
    OverBudget(usize, usize, usize),
}

/// All runs.
pub struct RunRegistry {
    // A std mutex: held only to look up or insert.
    runs: Mutex<HashMap<String, Arc<RunHandle>>>,
    drivers: Mutex<Vec<JoinHandle<()>>>,
    ctx: Arc<DriverContext>,
}

impl RunRegistry {
    /// An empty registry.
    pub fn new(ctx: Arc<DriverContext>) -> Arc<Self> {
        Arc::new(Self { runs: Mutex::new(HashMap::new()), drivers: Mutex::new(Vec::new()), ctx })
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<String, Arc<RunHandle>>> {
        self.runs.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn spawn(&self, handle: Arc<RunHandle>, cgps: Option<cgps_core::cgps::Cgps>) {
        let task = tokio::spawn(driver::drive(handle, self.ctx.clone(), cgps));
        self.drivers.lock().unwrap_or_else(|p| p.into_inner()).push(task);
    }

    /// Loads every checkpoint under the data dir and resumes the unfinished runs; finished
    /// runs are loaded as they are, so GetRun and WatchRun answer for them. Returns how many
    /// runs were resumed.
    pub fn resume_all(&self) -> usize {
        let (checkpoints, errors) = checkpoint::read_all(&self.ctx.data_dir);
        for e in errors {
            tracing::error!(error = %e, "skipping an unreadable checkpoint");
        }
        let mut resumed = 0;
        for mut c in checkpoints {
            let config = match RunConfig::parse(&c.config_toml) {
                Ok(config) => config,
                Err(e) => {
                    tracing::error!(run = %c.run_id, error = %e, "skipping a checkpoint whose config no longer parses");
                    continue;
                }
            };
            let handle = Arc::new(RunHandle::from_checkpoint(&c, config));
            let cgps = c.cgps.take();
            self.lock().insert(c.run_id.clone(), handle.clone());
            if !c.state.is_terminal() {
                tracing::info!(run = %c.run_id, iteration = cgps.as_ref().map_or(0, |g| g.iteration()), "resuming run");
                self.spawn(handle, cgps);
                resumed += 1;
            }
        }
        resumed
    }

    /// Submits a run; idempotent by id (see `SubmitRun`). Returns the run and whether it was
    /// created now.
    pub async fn submit(
        &self,
        run_id: String,
        config: RunConfig,
    ) -> Result<(Arc<RunHandle>, bool), SubmitError> {
        let created_unix_ms = now_ms();
        let event = RunEvent {
            sequence: 0,
            unix_ms: created_unix_ms,
            kind: EventKind::State { state: RunState::Pending, message: "submitted".into() },
        };
        let status = RunStatus {
            state: RunState::Pending,
            error: String::new(),
            completed_iterations: 0,
            events: vec![event],
            policy: None,
        };
        let handle =
            Arc::new(RunHandle::new(run_id.clone(), config, created_unix_ms, status.clone()));
        {
            let mut runs = self.lock();
            if let Some(existing) = runs.get(&run_id) {
                return if existing.config_toml == handle.config_toml {
                    Ok((existing.clone(), false))
                } else {
                    Err(SubmitError::Conflict(run_id))
                };
            }
            // A run that can never fit is a bad request, whatever else is running.
            let (need, budget) = (handle.config.memory_bytes(), self.ctx.memory_budget_bytes);
            if need > budget {
                return Err(SubmitError::TooLarge(need, budget));
            }
            let active: Vec<_> = runs.values().filter(|r| !r.state().is_terminal()).collect();
            if active.len() >= self.ctx.max_active_runs {
                return Err(SubmitError::Full(active.len()));
            }
            let held: usize = active.iter().map(|r| r.config.memory_bytes()).sum();
            if held + need > budget {
                return Err(SubmitError::OverBudget(need, held, budget));
            }
            runs.insert(run_id.clone(), handle.clone());
        }
        let ck = Checkpoint {
            version: CHECKPOINT_VERSION,
            run_id: run_id.clone(),
            config_toml: handle.config_toml.clone(),
            created_unix_ms,
            state: RunState::Pending,
            error: String::new(),
            events: status.events,
            cgps: None,
        };
        let data_dir = self.ctx.data_dir.clone();
        let written = tokio::task::spawn_blocking(move || checkpoint::write(&data_dir, &ck))
            .await
            .map_err(|e| CoordinatorError::Internal(e.to_string()))
            .and_then(|r| r);
        if let Err(e) = written {
            self.lock().remove(&run_id);
            return Err(e.into());
        }
        tracing::info!(run = %run_id, "run submitted");
        self.spawn(handle.clone(), None);
        Ok((handle, true))
    }

    /// One run.
    pub fn get(&self, run_id: &str) -> Option<Arc<RunHandle>> {
        self.lock().get(run_id).cloned()
    }

    /// Every run, newest first.
    pub fn list(&self) -> Vec<Arc<RunHandle>> {
        let mut v: Vec<_> = self.lock().values().cloned().collect();
        v.sort_by(|a, b| b.created_unix_ms.cmp(&a.created_unix_ms).then_with(|| a.id.cmp(&b.id)));
        v
    }

    /// Stops every driver (on shutdown); their runs resume from their checkpoints.
    pub fn stop_all(&self) {
        for d in self.drivers.lock().unwrap_or_else(|p| p.into_inner()).drain(..) {
            d.abort();
        }
    }
}
