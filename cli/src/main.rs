//! The `cgps` command line.
//!
//! | file | what it holds |
//! |---|---|
//! | `commands/*.rs` | one file per subcommand, each with its `Args` and `run` |
//! | `experiment/` | `cgps experiment`'s parts: running, judging, plotting, writing the page |
//! | `telemetry.rs` | logs (`RUST_LOG`, text or JSON) and OTLP trace export |
//! | `connect.rs` | clients to a coordinator: URL, token, TLS |
//! | `shutdown.rs` | SIGTERM / Ctrl-C as a future |
//! | `run_dir.rs` | the files `cgps train` and `cgps submit --out` write |
//! | `outcome.rs` | how a followed run ended: state, verdict, exit status |
//! | `plot.rs` | the cost-per-iteration line charts (run and experiment) |

mod commands;
mod connect;
mod experiment;
mod outcome;
mod plot;
mod run_dir;
mod shutdown;
mod telemetry;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Constrained guided policy search (Levine & Koltun, ICML 2014) as a distributed service.
///
/// `cgps train CONFIG` runs everything in one process. For a deployment, start one
/// `cgps coordinator` and any number of `cgps worker`s, then `cgps submit` runs to it.
#[derive(Parser)]
#[command(name = "cgps", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train a policy: an embedded coordinator and N workers on loopback gRPC.
    Train(commands::train::Args),
    /// Run the coordinator service (runs, scheduling, checkpoints, client API).
    Coordinator(commands::coordinator::Args),
    /// Run a worker service (trajectory jobs), registered with a coordinator.
    Worker(commands::worker::Args),
    /// Check a server's grpc.health.v1 status: exit 0 when SERVING, 1 otherwise.
    Health(commands::health::Args),
    /// Submit a run config to a coordinator.
    Submit(commands::submit::Args),
    /// Stream a run's events until it ends.
    Watch(commands::watch::Args),
    /// List a coordinator's runs.
    Runs(commands::runs::Args),
    /// Cancel a run.
    Cancel(commands::cancel::Args),
    /// Download a run's policy as a policy file.
    Export(commands::export::Args),
    /// Evaluate a policy file on a task's training and held-out conditions.
    Eval(commands::eval::Args),
    /// Render a policy's rollouts on a task as SVG.
    Render(commands::render::Args),
    /// Run a method × task grid (the paper's Figure 1) and write plots and a results page.
    Experiment(commands::experiment::Args),
    /// Print a run config with every default filled in, and its fingerprint.
    Config(commands::config::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("cgps: cannot start the async runtime: {e}");
            return ExitCode::from(2);
        }
    };
    let result = runtime.block_on(async move {
        match cli.command {
            Command::Train(a) => commands::train::run(a).await,
            Command::Coordinator(a) => commands::coordinator::run(a).await,
            Command::Worker(a) => commands::worker::run(a).await,
            Command::Health(a) => commands::health::run(a).await,
            Command::Submit(a) => commands::submit::run(a).await,
            Command::Watch(a) => commands::watch::run(a).await,
            Command::Runs(a) => commands::runs::run(a).await,
            Command::Cancel(a) => commands::cancel::run(a).await,
            Command::Export(a) => commands::export::run(a).await,
            Command::Eval(a) => commands::eval::run(a).await,
            Command::Render(a) => commands::render::run(a).await,
            Command::Config(a) => commands::config::run(a).await,
            Command::Experiment(a) => commands::experiment::run(a).await,
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("cgps: {e:#}");
            ExitCode::from(2)
        }
    }
}
