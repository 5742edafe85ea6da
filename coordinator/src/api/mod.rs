//! The gRPC services of the coordinator. Handlers are short: validate, convert, call one
//! registry or pool function, map the error to a `Status`.
//!
//! | file | service |
//! |---|---|
//! | [`client`] | `cgps.v1.Coordinator`: SubmitRun, GetRun, ListRuns, WatchRun, CancelRun, GetPolicy |
//! | [`membership`] | `cgps.v1.WorkerRegistry`: Register, Heartbeat |

pub mod client;
pub mod membership;

pub use client::CoordinatorApi;
pub use membership::RegistryApi;
