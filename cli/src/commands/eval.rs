//! `cgps eval`: evaluate a policy file on a task.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;
use cgps_core::cgps::policy_cost;
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::{Problem, Split};

/// Roll out a policy's mean (noise removed) on every training and held-out condition of a
/// run config's task and print each condition's cost (unscaled), as the coordinator's
/// evaluation does.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The policy file (`cgps export` or a run directory's policy.json).
    #[arg(long)]
    pub policy: PathBuf,
    /// The run config whose task to evaluate on.
    #[arg(long)]
    pub config: PathBuf,
}

/// Evaluates and prints a table.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config =
        RunConfig::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let policy = GaussianMlpPolicy::load(&args.policy)?;
    let rows = tokio::task::spawn_blocking(move || -> anyhow::Result<Vec<(Split, usize, f64)>> {
        let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
        let mut rows = Vec::new();
        for split in [Split::Train, Split::Test] {
            for i in 0..task.num_conditions(split) {
                rows.push((split, i, policy_cost(&task, split, i, &policy)));
            }
        }
        Ok(rows)
    })
    .await??;
    println!("{:<6} {:>9} {:>16}", "split", "condition", "cost");
    for (split, i, cost) in &rows {
        let name = if *split == Split::Train { "train" } else { "test" };
        println!("{name:<6} {i:>9} {cost:>16.6}");
    }
    Ok(ExitCode::SUCCESS)
}
