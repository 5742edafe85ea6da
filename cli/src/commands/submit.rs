//! `cgps submit`: submit a run config.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_proto::pb;

use crate::commands::watch::{describe, follow};
use crate::connect::{CoordinatorArgs, status_error};

/// Submit a run config (TOML) to a coordinator and print the run's id. Submitting the same
/// --run-id with the same config again is a no-op that prints the same id.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run config (see configs/).
    pub config: PathBuf,
    /// The run's id (default: chosen by the coordinator).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Stream the run's events until it ends; exit non-zero unless it succeeded.
    #[arg(long)]
    pub wait: bool,
    #[command(flatten)]
    pub coordinator: CoordinatorArgs,
}

/// Submits, and follows with --wait.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config_toml = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let mut client = args.coordinator.client()?;
    let resp = client
        .submit_run(pb::SubmitRunRequest { run_id: args.run_id.unwrap_or_default(), config_toml })
        .await
        .map_err(|s| status_error("submit", s))?
        .into_inner();
    let run = resp.run.context("the coordinator answered without a run")?;
    println!("{}", run.run_id);
    if !args.wait {
        return Ok(ExitCode::SUCCESS);
    }
    let state = follow(&mut client, &run.run_id, |e| eprintln!("{}", describe(e))).await?;
    Ok(if state == pb::RunState::Succeeded { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
