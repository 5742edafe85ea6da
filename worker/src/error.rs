//! The one error type of `cgps-worker`.

/// What can stop a worker process.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// A setting is unusable (a bad URL, an unreadable TLS file).
    #[error("invalid worker setting {name}: {reason}")]
    Setting {
        /// The setting, as its command-line flag.
        name: String,
        /// Why.
        reason: String,
    },
    /// The gRPC server failed.
    #[error("worker server: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// An I/O failure (binding a port, reading a file).
    #[error("worker I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The coordinator refused the registration for good (a protocol version mismatch).
    #[error("registration refused: {0}")]
    Refused(String),
}
