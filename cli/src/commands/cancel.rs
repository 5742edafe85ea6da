//! `cgps cancel`: cancel a run.

use std::process::ExitCode;

use cgps_proto::pb;

use crate::commands::runs::state_name;
use crate::connect::{CoordinatorArgs, status_error};

/// Cancel a run; a finished run is left as it is.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run's id.
    pub run_id: String,
    #[command(flatten)]
    pub coordinator: CoordinatorArgs,
}

/// Cancels and prints the run's state.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut client = args.coordinator.client()?;
    let run = client
        .cancel_run(pb::CancelRunRequest { run_id: args.run_id })
        .await
        .map_err(|s| status_error("cancel", s))?
        .into_inner();
    println!("{} {}", run.run_id, state_name(&run));
    Ok(ExitCode::SUCCESS)
}
