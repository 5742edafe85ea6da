//! The harness of `deploy_entrypoint.rs` (a module of that test, not a test of its own).

pub mod harness;
pub mod yaml;
