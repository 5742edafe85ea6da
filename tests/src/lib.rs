//! The harness of the cross-crate tests in `tests/tests/`: clients, a Prometheus text parser
//! and an OTLP trace receiver. The `cgps` processes they talk to are started with the test
//! kit's `procs` and `services` (`cgps-testkit`, a dev-dependency).
//!
//! | module | what it holds |
//! |---|---|
//! | [`certs`] | a test certificate authority and the certificates it signs |
//! | [`clients`] | gRPC clients and event streams |
//! | [`prometheus`] | a strict parser of the Prometheus text format and a `/metrics` scraper |
//! | [`otlp`] | a small OTLP/gRPC trace collector |

pub mod certs;
pub mod clients;
pub mod otlp;
pub mod prometheus;

/// A run config from `configs/test/` (path relative to the workspace root).
pub fn config(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/test").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}
