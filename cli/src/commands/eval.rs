//! `cgps eval`: evaluate a policy file on a task.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;
use cgps_core::cgps::{policy_rollout, rollout_cost};
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::{Problem, Split};
use cgps_sim::task::SuccessReport;

/// Roll out a policy's mean (noise removed) on every training and held-out condition of a
/// run config's task and print, per condition, its cost (unscaled, as the coordinator's
/// evaluation computes it), its mean forward velocity, and the task's own success test
/// (forward velocity at least `task.success.velocity_fraction` of the target; for the walker
/// also no fall: torso height and angle within `task.success`).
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
    type Row = (Split, usize, f64, Option<SuccessReport>);
    let rows = tokio::task::spawn_blocking(move || -> anyhow::Result<Vec<Row>> {
        let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
        let mut rows = Vec::new();
        for split in [Split::Train, Split::Test] {
            for i in 0..task.num_conditions(split) {
                let rollout = policy_rollout(&task, split, i, &policy);
                let report =
                    rollout.as_ref().ok().and_then(|(xs, us)| task.success(split, i, xs, us).ok());
                let cost = rollout_cost(&task, split, i, &rollout);
                rows.push((split, i, cost, report));
            }
        }
        Ok(rows)
    })
    .await??;
    println!(
        "{:<6} {:>9} {:>16} {:>14} {:>8}",
        "split", "condition", "cost", "velocity m/s", "task"
    );
    for (split, i, cost, report) in &rows {
        let name = if *split == Split::Train { "train" } else { "test" };
        let (velocity, verdict) = match report {
            Some(r) => (
                format!("{:.3}", r.mean_forward_velocity),
                if r.success {
                    "ok"
                } else if r.fell {
                    "fell"
                } else {
                    "slow"
                },
            ),
            None => ("-".into(), "failed"),
        };
        println!("{name:<6} {i:>9} {cost:>16.6} {velocity:>14} {verdict:>8}");
    }
    Ok(ExitCode::SUCCESS)
}
