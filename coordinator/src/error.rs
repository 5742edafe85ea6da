//! The one error type of `cgps-coordinator`.

use cgps_core::CoreError;

/// What can stop a run or the coordinator.
#[derive(Debug, thiserror::Error)]
pub enum CoordinatorError {
    /// The algorithm failed (on the coordinator: policy fit, duals, evaluation).
    #[error("{0}")]
    Core(#[from] CoreError),
    /// The task could not be built or initialized.
    #[error("task: {0}")]
    Task(String),
    /// A job failed for a reason that a retry cannot fix (an invalid task, a numeric failure),
    /// or ran out of attempts.
    #[error("job for condition {condition} of iteration {iteration} failed: {message}")]
    JobFailed {
        /// The iteration.
        iteration: u64,
        /// The condition.
        condition: usize,
        /// The worker's or scheduler's message.
        message: String,
    },
    /// The run was cancelled.
    #[error("cancelled")]
    Cancelled,
    /// The coordinator is shutting down; the run resumes from its checkpoint on restart.
    #[error("coordinator shutting down")]
    ShuttingDown,
    /// Reading or writing a checkpoint failed.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// The gRPC server failed.
    #[error("coordinator server: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// An I/O failure (binding a port, reading a file).
    #[error("coordinator I/O: {0}")]
    Io(#[from] std::io::Error),
    /// A blocking task panicked.
    #[error("internal: {0}")]
    Internal(String),
}
