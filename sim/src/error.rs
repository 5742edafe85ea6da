//! The one error type of `cgps-sim`.

use cgps_core::CoreError;
use thiserror::Error;

/// Every failure the simulator crate can report.
///
/// Inside the `cgps_core` trait implementations (`Dynamics::step`) these are mapped to
/// [`CoreError`] by the `From` impl below, so the algorithm sees one error type.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// A task, robot, terrain, push or controller parameter is out of range or inconsistent.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The field path, e.g. `"robot.links"` or `"train[2].push.force"`.
        name: String,
        /// Why it was rejected.
        reason: String,
    },
    /// A state or action had the wrong length.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which quantity, e.g. `"x"` or `"u"`.
        what: String,
        /// The expected length.
        expected: usize,
        /// The given length.
        got: usize,
    },
    /// A NaN or infinite value in an input, at time step `t`.
    #[error("non-finite value in {what} at t = {t}")]
    NonFinite {
        /// Which quantity held the value.
        what: String,
        /// The time step.
        t: usize,
    },
    /// The physics step produced an unusable state (NaN, or a broken multibody).
    #[error("physics failed at t = {t}: {message}")]
    Physics {
        /// The time step.
        t: usize,
        /// What went wrong.
        message: String,
    },
    /// A TOML or JSON task description could not be parsed.
    #[error("cannot parse task spec: {0}")]
    Parse(String),
    /// A core routine (iLQG, trajectory optimization, a checked constructor) failed.
    #[error(transparent)]
    Core(#[from] CoreError),
}

impl From<SimError> for CoreError {
    fn from(e: SimError) -> Self {
        match e {
            SimError::Core(c) => c,
            SimError::DimensionMismatch { what, expected, got } => CoreError::DimensionMismatch {
                what,
                expected: expected.to_string(),
                got: got.to_string(),
            },
            SimError::NonFinite { what, t } => {
                CoreError::NonFinite { what: format!("{what} at t = {t}") }
            }
            SimError::InvalidParameter { name, reason } => {
                CoreError::InvalidParameter { name, reason }
            }
            SimError::Physics { t, message } => CoreError::Dynamics { t, message },
            SimError::Parse(message) => {
                CoreError::Format { what: "task spec".into(), reason: message }
            }
        }
    }
}

/// Shorthand for results in this crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// Builds an [`SimError::InvalidParameter`].
pub(crate) fn invalid(name: impl Into<String>, reason: impl Into<String>) -> SimError {
    SimError::InvalidParameter { name: name.into(), reason: reason.into() }
}
