//! `cgps eval`: evaluate a policy file on a task.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::{PolicyLinearization as _, Problem};

use crate::outcome::{EXIT_TASK_FAILED, RequireSuccess};

/// Roll out a policy's mean (noise removed) on every training and held-out condition of a
/// run config's task and print, per condition, its cost (unscaled, as the coordinator's
/// evaluation computes it), its mean forward velocity, whether it fell, and the task's own
/// success test (forward velocity at least `task.success.velocity_fraction` of the target;
/// for the walker also no fall: torso height and angle within `task.success`), then one line
/// that says whether the policy solves the task. The config may be any run config, e.g. one
/// whose held-out conditions name initial states, terrains or pushes of your own choosing.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The policy file (`cgps export` or a run directory's policy.json).
    #[arg(long)]
    pub policy: PathBuf,
    /// The run config whose task to evaluate on.
    #[arg(long)]
    pub config: PathBuf,
    #[command(flatten)]
    pub require: RequireSuccess,
}

/// Evaluates and prints a table.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config =
        RunConfig::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let policy = GaussianMlpPolicy::load(&args.policy)?;
    let verdict = tokio::task::spawn_blocking(move || -> anyhow::Result<_> {
        let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
        let (n, m) = (Problem::state_dim(&task), Problem::action_dim(&task));
        if (policy.state_dim(), policy.action_dim()) != (n, m) {
            anyhow::bail!(
                "the policy maps {} state entries to {} actions; the task has {n} and {m}",
                policy.state_dim(),
                policy.action_dim()
            );
        }
        // A policy file carries no trajectory distributions, so q's cost is not shown.
        Ok(task.verdict(&policy, 0, &[]))
    })
    .await??;
    println!("{verdict}");
    Ok(if args.require.require_success && !verdict.solved() {
        ExitCode::from(EXIT_TASK_FAILED)
    } else {
        ExitCode::SUCCESS
    })
}
