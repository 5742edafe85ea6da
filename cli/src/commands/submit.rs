//! `cgps submit`: submit a run config.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_proto::pb;

use crate::commands::watch::{describe, follow};
use crate::connect::{CoordinatorArgs, status_error};
use crate::outcome::RequireSuccess;

/// Submit a run config (TOML) to a coordinator and print the run's id. Submitting the same
/// --run-id with the same config again is a no-op that prints the same id.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run config (see configs/).
    pub config: PathBuf,
    /// The run's id (default: chosen by the coordinator).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Stream the run's events until it ends, then the final policy's task test; exit 1 when
    /// the run fails or is cancelled.
    #[arg(long)]
    pub wait: bool,
    /// With --wait: also exit 3 when the run finishes but its policy fails the task test.
    #[command(flatten)]
    pub require: RequireSuccess,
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
    let ended = follow(&mut client, &run.run_id, |e| eprintln!("{}", describe(e))).await?;
    eprintln!("{}", ended.closing_line(&run.run_id));
    Ok(ended.exit_code(args.require))
}
