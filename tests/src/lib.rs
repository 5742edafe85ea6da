//! The harness of the cross-crate tests in `tests/tests/`: real `cgps` processes on
//! 127.0.0.1, clients, a Prometheus text parser and an OTLP trace receiver.
//!
//! | module | what it holds |
//! |---|---|
//! | [`procs`] | starting, signalling and killing `cgps coordinator` / `cgps worker` processes |
//! | [`deploy`] | the harness of the deploy entrypoint tests: deploy files' command lines run on loopback |
//! | [`clients`] | gRPC clients and event streams |
//! | [`prometheus`] | a strict parser of the Prometheus text format and a `/metrics` scraper |
//! | [`otlp`] | a small OTLP/gRPC trace collector |
//! | [`yaml`] | a reader for the YAML subset of the deploy files |

pub mod clients;
pub mod deploy;
pub mod otlp;
pub mod procs;
pub mod prometheus;
pub mod yaml;

/// A run config from `configs/test/` (path relative to the workspace root).
pub fn config(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}
