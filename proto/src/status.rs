//! Bad input as gRPC statuses: `INVALID_ARGUMENT` with a `google.rpc.BadRequest` detail whose
//! field violation names the offending field by its path in the request.

use cgps_core::CoreError;
use tonic::{Code, Status};
use tonic_types::{ErrorDetails, StatusExt};

/// A wire value that cannot become a core value, naming the field by its path in the message
/// (e.g. `job.q.a_cov`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// The field's path, dot-separated.
    pub field: String,
    /// Why it was rejected.
    pub reason: String,
}

impl FieldError {
    /// A violation of `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }

    /// The same violation with `prefix.` in front of the field path.
    pub fn within(self, prefix: &str) -> Self {
        Self { field: format!("{prefix}.{}", self.field), reason: self.reason }
    }

    /// The same violation without a leading `.` and without a trailing index (`a_cov[3]` →
    /// `a_cov`), for core errors that name a quantity with its time step.
    pub fn trimmed(self) -> Self {
        let field = self.field.trim_start_matches('.');
        let field = field.split('[').next().unwrap_or(field).to_string();
        Self { field, reason: self.reason }
    }

    /// A core error raised while building the value of `field`; core's own field name, if it
    /// has one, is appended to the path.
    pub fn from_core(field: &str, e: &CoreError) -> Self {
        match core_field(e) {
            Some(inner) if !inner.is_empty() => {
                Self::new(format!("{field}.{inner}"), e.to_string())
            }
            _ => Self::new(field, e.to_string()),
        }
    }
}

impl From<FieldError> for Status {
    fn from(e: FieldError) -> Self {
        invalid_argument(&e.field, &e.reason)
    }
}

/// `INVALID_ARGUMENT` naming `field`, with a `BadRequest` field violation.
pub fn invalid_argument(field: &str, reason: &str) -> Status {
    let details = ErrorDetails::with_bad_request_violation(field, reason);
    Status::with_error_details(Code::InvalidArgument, format!("invalid {field}: {reason}"), details)
}

/// Maps a core error about request data under `field` to a status: every core error raised by
/// checking input is `INVALID_ARGUMENT` naming the field; numeric failures of the algorithm on
/// valid input (no convergence, an indefinite Hessian, a diverging simulator) are
/// `FAILED_PRECONDITION`, so that callers can tell a bad request from a job that cannot run.
pub fn core_error_status(field: &str, e: &CoreError) -> Status {
    match e {
        CoreError::DimensionMismatch { .. }
        | CoreError::NonFinite { .. }
        | CoreError::InvalidParameter { .. }
        | CoreError::Empty { .. }
        | CoreError::Format { .. } => Status::from(FieldError::from_core(field, e)),
        _ => Status::failed_precondition(format!("{field}: {e}")),
    }
}

/// The field name a core error carries, if any, with indices like `[3]` kept.
fn core_field(e: &CoreError) -> Option<&str> {
    match e {
        CoreError::DimensionMismatch { what, .. } | CoreError::NonFinite { what } => Some(what),
        CoreError::InvalidParameter { name, .. } => Some(name),
        CoreError::NotPositiveDefinite { what, .. } => Some(what),
        _ => None,
    }
}

/// The field violations of a status, as `(field, description)` pairs (empty when it has none).
pub fn field_violations(status: &Status) -> Vec<(String, String)> {
    status
        .get_details_bad_request()
        .map(|b| b.field_violations.into_iter().map(|v| (v.field, v.description)).collect())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_parameter_becomes_a_field_violation_with_its_path() {
        let e =
            CoreError::InvalidParameter { name: "duals.eta".into(), reason: "must be > 0".into() };
        let status = core_error_status("config.cgps", &e);
        assert_eq!(status.code(), Code::InvalidArgument);
        let v = field_violations(&status);
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].0, "config.cgps.duals.eta");
        assert!(status.message().contains("config.cgps.duals.eta"), "{}", status.message());
    }

    #[test]
    fn numeric_failures_are_not_invalid_argument() {
        let e = CoreError::IndefiniteQuu { t: 4, mu_max: 1e10 };
        assert_eq!(core_error_status("job", &e).code(), Code::FailedPrecondition);
    }
}
