//! # cgps-worker
//!
//! The worker: a thin gRPC adapter that runs one trajectory job (Algorithm 2 on one condition,
//! then its samples) per `OptimizeTrajectory` call, on a blocking pool, at most `max_jobs` at
//! a time. Workers are stateless between jobs: every job carries its task spec and all the
//! numbers it needs, so any worker can take any job and a lost worker costs a re-dispatch.
//!
//! | module | what it holds |
//! |---|---|
//! | [`runner`] | [`JobRunner`]: the compute behind a job, and [`SimRunner`], which rebuilds sim tasks (cached by spec hash) and calls `core::cgps::run_job` |
//! | [`service`] | the `cgps.v1.Worker` gRPC service |
//! | [`membership`] | registration, heartbeats and re-registration after a coordinator restart |
//! | [`metrics`] | the worker's Prometheus metrics |
//! | [`server`] | [`WorkerSettings`] and [`run_worker`]: the whole worker process, with draining on shutdown |
//! | [`error`] | [`WorkerError`] |

pub mod error;
pub mod membership;
pub mod metrics;
pub mod runner;
pub mod server;
pub mod service;

pub use error::WorkerError;
pub use runner::{JobError, JobRunner, SimRunner};
pub use server::{WorkerSettings, run_worker};
