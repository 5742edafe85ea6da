//! The compute behind a job.

use std::collections::HashMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::sync::{Arc, Mutex};

use cgps_core::cgps::{TrajectoryResult, ValidJob, run_job};
use cgps_core::{CoreError, Problem, Split};
use cgps_sim::{Task, TaskSpec};

/// Why a job could not produce a result. None of these is worth retrying on another worker:
/// the same job fails the same way everywhere.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The task spec does not describe a buildable task.
    #[error("invalid task: {0}")]
    InvalidTask(String),
    /// The job does not fit the task (e.g. a condition index out of range).
    #[error("job does not fit the task: {field}: {reason}")]
    Mismatch {
        /// The job field, e.g. `job.condition`.
        field: String,
        /// Why.
        reason: String,
    },
    /// The algorithm failed on this job (a numeric failure, a diverging simulator).
    #[error("trajectory optimization failed: {0}")]
    Compute(#[from] CoreError),
}

/// Runs one job given its task spec; implementations must be deterministic in the job.
pub trait JobRunner: Send + Sync + 'static {
    /// Runs `job` on the training condition `job.condition` of the task `task_spec_json`.
    fn run(&self, task_spec_json: &str, job: &ValidJob) -> Result<TrajectoryResult, JobError>;
}

/// How many built tasks a worker keeps; a worker usually serves one or two runs at a time.
const TASK_CACHE_ENTRIES: usize = 8;

/// The real runner: builds the sim task from its spec (cached by a hash of the spec text) and
/// calls [`run_job`] on the job's condition.
#[derive(Default)]
pub struct SimRunner {
    // A std mutex: it is held only to look up or insert an `Arc`, never across a build or a job.
    cache: Mutex<HashMap<u64, (String, Arc<Task>)>>,
}

impl SimRunner {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The task of `spec_json`, built once per distinct spec.
    pub fn task(&self, spec_json: &str) -> Result<Arc<Task>, JobError> {
        let mut hasher = DefaultHasher::new();
        spec_json.hash(&mut hasher);
        let key = hasher.finish();
        if let Ok(cache) = self.cache.lock()
            && let Some((spec, task)) = cache.get(&key)
            && spec == spec_json
        {
            return Ok(task.clone());
        }
        let spec: TaskSpec =
            serde_json::from_str(spec_json).map_err(|e| JobError::InvalidTask(e.to_string()))?;
        spec.validate().map_err(|e| JobError::InvalidTask(e.to_string()))?;
        let task = Arc::new(spec.build().map_err(|e| JobError::InvalidTask(e.to_string()))?);
        if let Ok(mut cache) = self.cache.lock() {
            if cache.len() >= TASK_CACHE_ENTRIES {
                cache.clear();
            }
            cache.insert(key, (spec_json.to_string(), task.clone()));
        }
        Ok(task)
    }
}

impl JobRunner for SimRunner {
    fn run(&self, task_spec_json: &str, job: &ValidJob) -> Result<TrajectoryResult, JobError> {
        let task = self.task(task_spec_json)?;
        let conditions = task.num_conditions(Split::Train);
        if job.condition >= conditions {
            return Err(JobError::Mismatch {
                field: "job.condition".into(),
                reason: format!(
                    "condition {} of a task with {conditions} training conditions",
                    job.condition
                ),
            });
        }
        if job.q.horizon() != task.horizon() || job.q.state_dim() != task.state_dim() {
            return Err(JobError::Mismatch {
                field: "job.q".into(),
                reason: format!(
                    "T = {}, n = {} for a task with T = {}, n = {}",
                    job.q.horizon(),
                    job.q.state_dim(),
                    task.horizon(),
                    task.state_dim()
                ),
            });
        }
        Ok(run_job(job, task.condition(Split::Train, job.condition))?)
    }
}
