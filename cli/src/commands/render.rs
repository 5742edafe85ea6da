//! `cgps render`: SVG renders of a policy's rollouts.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use cgps_coordinator::RunConfig;
use cgps_core::Split;
use cgps_core::policy::GaussianMlpPolicy;
use cgps_sim::Task;
use cgps_sim::render::render_policy;

/// Roll out a policy's mean (noise removed) on every condition of a run config's task and
/// write, per split, a filmstrip still and an animated SVG, one row per condition with its
/// name, cost, speed and push.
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

/// Writes `<out>/renders/<tag>-<split>.svg` (the filmstrip) and `<tag>-<split>-animated.svg`
/// for the training and (if any) held-out conditions, `<split>` being `train` or `test`
/// ([`render_policy`]). Blocking (simulates every rollout).
pub fn render_all(
    task: &Task,
    policy: &GaussianMlpPolicy,
    out: &Path,
    tag: &str,
) -> anyhow::Result<Vec<PathBuf>> {
    let dir = out.join("renders");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    for r in render_policy(task, policy).map_err(|e| anyhow::anyhow!("render: {e}"))? {
        let file_name = match r.split {
            Split::Train => "train",
            Split::Test => "test",
        };
        for (suffix, svg) in [("", r.still), ("-animated", r.animated)] {
            let path = dir.join(format!("{tag}-{file_name}{suffix}.svg"));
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

#[cfg(test)]
mod tests {
    use cgps_core::Problem;
    use cgps_core::policy::PolicyConfig;
    use cgps_core::rng::{StreamPurpose, stream};
    use cgps_sim::{ConditionSpec, TaskSpec};

    use super::*;

    #[test]
    fn render_all_writes_a_still_and_an_animation_per_split_with_a_row_per_condition() {
        let mut spec = TaskSpec::swimmer_default();
        spec.train = vec![ConditionSpec::default(); 2];
        spec.test = vec![ConditionSpec::default()];
        spec.horizon = Some(30);
        let task = spec.build().expect("task");
        let mut rng = stream(1, 0, 0, StreamPurpose::PolicyInit);
        let (n, m) = (Problem::state_dim(&task), task.model().action_dim());
        let policy =
            GaussianMlpPolicy::new(&PolicyConfig::default(), n, m, task.policy_inputs(), &mut rng)
                .expect("policy");
        let out = std::env::temp_dir().join(format!("cgps-render-all-{}", std::process::id()));
        let written = render_all(&task, &policy, &out, "iter003").expect("render");
        let names: Vec<String> = written
            .iter()
            .map(|p| {
                p.strip_prefix(out.join("renders")).expect("in renders/").display().to_string()
            })
            .collect();
        assert_eq!(
            names,
            [
                "iter003-train.svg",
                "iter003-train-animated.svg",
                "iter003-test.svg",
                "iter003-test-animated.svg"
            ]
        );
        let train = std::fs::read_to_string(&written[0]).expect("read");
        let test = std::fs::read_to_string(&written[2]).expect("read");
        std::fs::remove_dir_all(&out).expect("clean up");
        for (svg, rows) in [(&train, &["train 0", "train 1"][..]), (&test, &["held-out 0"][..])] {
            assert_eq!(svg.matches(r#"<tspan font-weight="bold">"#).count(), rows.len());
            for row in rows {
                assert!(svg.contains(&format!(r#"<tspan font-weight="bold">{row}</tspan>"#)));
            }
            assert_eq!(svg.matches(" · cost ").count(), rows.len(), "every row has its cost");
        }
    }
}
