//! `cgps runs`: list runs.

use std::process::ExitCode;

use cgps_proto::pb;

use crate::connect::{CoordinatorArgs, status_error};

/// List the coordinator's runs, newest first: id, state, iterations, and for a finished run
/// whether its policy solves the task (the verdict).
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub coordinator: CoordinatorArgs,
}

/// A run's state as a lower-case word.
pub fn state_name(run: &pb::Run) -> String {
    run.state().as_str_name().trim_start_matches("RUN_STATE_").to_lowercase()
}

/// Prints the table.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut client = args.coordinator.client()?;
    let runs = client
        .list_runs(pb::ListRunsRequest {})
        .await
        .map_err(|s| status_error("list runs", s))?
        .into_inner();
    println!("{:<40} {:<10} {:>11}  {:<10}  error", "run", "state", "iteration", "verdict");
    for r in runs.runs {
        let verdict = match &r.verdict {
            Some(v) if v.solved => "solved",
            Some(_) => "not solved",
            None => "-",
        };
        println!(
            "{:<40} {:<10} {:>4} / {:<4}  {verdict:<10}  {}",
            r.run_id,
            state_name(&r),
            r.completed_iterations,
            r.total_iterations,
            r.error
        );
    }
    Ok(ExitCode::SUCCESS)
}
