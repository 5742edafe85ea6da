//! The one error type of `cgps-core`.

use thiserror::Error;

/// Every failure the algorithm core can report.
///
/// Numeric failures carry the time step `t` at which they happened, so that a caller can tell
/// which part of a trajectory went wrong.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreError {
    /// A vector or matrix had the wrong shape.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which quantity had the wrong shape, e.g. `"big_k[3]"`.
        what: String,
        /// The expected shape, e.g. `"6x18"`.
        expected: String,
        /// The shape that was given.
        got: String,
    },
    /// A NaN or infinite value where a finite one is required.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which quantity held the value, e.g. `"x_hat[12]"`.
        what: String,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error("{what} is not symmetric positive definite at t = {t}")]
    NotPositiveDefinite {
        /// Which matrix, e.g. `"a_cov"`.
        what: String,
        /// The time step.
        t: usize,
    },
    /// The control Hessian stayed indefinite after the maximum regularization.
    #[error("Q_uu + lambda A^-1 stays indefinite at t = {t} after regularization up to {mu_max}")]
    IndefiniteQuu {
        /// The time step.
        t: usize,
        /// The largest Levenberg–Marquardt regularization that was tried.
        mu_max: f64,
    },
    /// A parameter was out of its allowed range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter's field name, e.g. `"traj_opt.max_mean_iterations"`.
        name: String,
        /// Why it was rejected.
        reason: String,
    },
    /// An input set that must be non-empty was empty.
    #[error("empty input: {what}")]
    Empty {
        /// What was empty, e.g. `"policy fit samples"`.
        what: String,
    },
    /// A simulator (or other `Dynamics` implementation) failed to step.
    #[error("dynamics failed at t = {t}: {message}")]
    Dynamics {
        /// The time step.
        t: usize,
        /// The implementation's description of the failure.
        message: String,
    },
    /// A solver did not converge within its iteration budget.
    #[error("{solver} did not converge: {reason}")]
    NoConvergence {
        /// Which solver.
        solver: String,
        /// Why, with the last residual if known.
        reason: String,
    },
    /// A state machine step was called out of order (e.g. a policy update before results).
    #[error("out of order: {step} needs {needs}")]
    OutOfOrder {
        /// The step that was called.
        step: String,
        /// What must happen first.
        needs: String,
    },
    /// A stored policy or checkpoint could not be decoded.
    #[error("cannot load {what}: {reason}")]
    Format {
        /// What was being loaded.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The computation's owner raised its cancel flag (see [`crate::cancel`]).
    #[error("cancelled")]
    Cancelled,
    /// Reading or writing a file failed.
    #[error("i/o error on {path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's description.
        message: String,
    },
}

/// Shorthand for results in this crate.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;
