//! One subcommand per file.

pub mod cancel;
pub mod config;
pub mod coordinator;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod health;
pub mod render;
pub mod runs;
pub mod submit;
pub mod train;
pub mod watch;
pub mod worker;
