//! `cgps render`: SVG renders of a policy's rollouts.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::sampling::rollout;
use cgps_core::{PolicyLinearization, Problem, Split};
use cgps_sim::Task;
use cgps_sim::render::{RenderOptions, svg_animated, svg_still};

/// Roll out a policy's mean (noise removed) on every condition of a run config's task and
/// write, per split, an SVG still and an animated SVG of all its rollouts overlaid.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The policy file.
    #[arg(long)]
    pub policy: PathBuf,
    /// The run config whose task to render on.
    #[arg(long)]
    pub config: PathBuf,
    /// The output directory.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// A tag in the file names.
    #[arg(long, default_value = "final")]
    pub tag: String,
}

/// Writes `<out>/renders/<tag>-<split>.svg` and `<tag>-<split>-animated.svg` for the training
/// and (if any) held-out conditions. Conditions whose rollout fails are left out of the
/// drawing. Blocking (simulates every rollout).
pub fn render_all(
    task: &Task,
    policy: &GaussianMlpPolicy,
    out: &Path,
    tag: &str,
) -> anyhow::Result<Vec<PathBuf>> {
    let dir = out.join("renders");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let options = RenderOptions { seconds_per_state: task.dt(), ..RenderOptions::default() };
    let mut written = Vec::new();
    for (split, name) in [(Split::Train, "train"), (Split::Test, "test")] {
        let n = task.num_conditions(split);
        if n == 0 {
            continue;
        }
        let rollouts: Vec<Vec<nalgebra::DVector<f64>>> = (0..n)
            .filter_map(|i| {
                let c = task.condition(split, i);
                rollout(c.dynamics, c.initial.mean(), task.horizon(), &mut |_, x| policy.mean(x))
                    .ok()
                    .map(|(xs, _)| xs)
            })
            .collect();
        if rollouts.is_empty() {
            continue;
        }
        let views: Vec<&[nalgebra::DVector<f64>]> = rollouts.iter().map(|r| r.as_slice()).collect();
        let terrain = task.dynamics(split, 0).map_err(|e| anyhow::anyhow!("{e}"))?.terrain();
        let still = svg_still(task.model(), terrain, &views, &options)
            .map_err(|e| anyhow::anyhow!("render: {e}"))?;
        let animated = svg_animated(task.model(), terrain, &views, &options)
            .map_err(|e| anyhow::anyhow!("render: {e}"))?;
        for (suffix, svg) in [("", still), ("-animated", animated)] {
            let path = dir.join(format!("{tag}-{name}{suffix}.svg"));
            std::fs::write(&path, svg).with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}

/// Renders and prints the files written.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config =
        RunConfig::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let policy = GaussianMlpPolicy::load(&args.policy)?;
    let written = tokio::task::spawn_blocking(move || {
        let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
        render_all(&task, &policy, &args.out, &args.tag)
    })
    .await??;
    for p in written {
        println!("{}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
