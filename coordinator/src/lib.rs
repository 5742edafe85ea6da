//! # cgps-coordinator
//!
//! The coordinator owns every run's state (θ, Σπ, λ, every q_i) and drives core's
//! [`Cgps`](cgps_core::cgps::Cgps) state machine: it dispatches each iteration's trajectory
//! jobs to workers over gRPC, fits the policy on a blocking pool, updates the duals, evaluates,
//! checkpoints atomically and publishes an event.
//!
//! | module | what it holds |
//! |---|---|
//! | [`run_config`] | [`RunConfig`]: the TOML run config, parsed with field paths in its errors |
//! | [`settings`] | [`CoordinatorSettings`]: timeouts, retries, data dir, token, TLS |
//! | [`workers`] | [`WorkerPool`]: registered workers, their job slots and liveness |
//! | [`scheduler`] | one iteration's jobs → workers, with deadlines, retries and duplicate dropping |
//! | [`events`] | [`RunState`], [`RunEvent`] |
//! | [`checkpoint`] | the atomic checkpoint file of a run |
//! | [`run`] | [`RunHandle`]: one run's shared status, events and cancel signal |
//! | [`driver`] | the loop that drives one run through its iterations |
//! | [`registry`] | [`RunRegistry`]: all runs, submission, resumption after a restart |
//! | [`jobs`] | [`JobBoard`](jobs::JobBoard): the current iteration's jobs, for the dashboard |
//! | [`api`] | the `Coordinator` and `WorkerRegistry` gRPC services |
//! | [`dashboard`] | the web dashboard and `/metrics` on the HTTP port |
//! | [`metrics`] | the coordinator's Prometheus metrics |
//! | [`server`] | [`run_coordinator`]: the whole coordinator process |
//! | [`error`] | [`CoordinatorError`] |

pub mod api;
pub mod checkpoint;
pub mod dashboard;
pub mod driver;
pub mod error;
pub mod events;
pub mod jobs;
pub mod metrics;
pub mod registry;
pub mod run;
pub mod run_config;
pub mod scheduler;
pub mod server;
pub mod settings;
pub mod workers;

pub use error::CoordinatorError;
pub use events::{EventKind, RunEvent, RunState};
pub use registry::RunRegistry;
pub use run::RunHandle;
pub use run_config::{ConfigError, RunConfig};
pub use server::run_coordinator;
pub use settings::CoordinatorSettings;
pub use workers::WorkerPool;
