//! Writing: the Markdown of the results page's generated part (the criteria, the command that
//! regenerates it, the table of outcomes, and per task its plot, render and notes). Where it
//! goes in the page is `generated.rs`'s job.

use std::path::PathBuf;

use super::figure::{plot_name, render_name};
use super::judge::Outcome;
use crate::run_dir::mean;

/// One task's row group and section.
pub struct TaskResults {
    /// The task's name.
    pub name: String,
    /// Its run config, as the spec names it (relative to where the command ran).
    pub config: PathBuf,
    /// One per method, in the spec's order.
    pub outcomes: Vec<Outcome>,
    /// Whether `results/` holds a CGPS rollout render of it.
    pub rendered: bool,
}

const CRITERIA: &str = "\
Each policy is judged deterministically (noise removed) on every training condition: the
task's success test (mean forward velocity at least 80% of the target; the walker must
not fall: torso height and angle within the bounds in docs/sim.md) and the policy's cost
within 10% of the final trajectory distributions' cost. \"Iterations to success\" is the
first iteration from which the cost criterion held on every condition to the end of the
run. Costs are the mean over training conditions of the unscaled task cost.
";

const TABLE_HEADER: &str = "\
| task | method | success | final policy cost | trajectory cost | iterations to success | iterations | wall time |
|---|---|---|---|---|---|---|---|
";

/// The generated part: `command` is the command line that regenerates it.
pub fn generated(command: &str, tasks: &[TaskResults]) -> String {
    let mut md =
        format!("{CRITERIA}\nRegenerate this part with:\n\n    {command}\n\n{TABLE_HEADER}");
    for task in tasks {
        for o in &task.outcomes {
            md.push_str(&table_row(&task.name, o));
        }
    }
    md.push_str("\n## Plots and rollouts\n\n");
    for task in tasks {
        md.push_str(&task_section(task));
    }
    md
}

/// One line of the table.
fn table_row(task: &str, o: &Outcome) -> String {
    let (success, cost, its) = match &o.judgement {
        Some(j) => (
            if j.success { "yes" } else { "no" },
            format!("{:.4}", j.final_cost),
            j.iterations_to_success.map_or("—".into(), |k| k.to_string()),
        ),
        None => ("no (no policy)", "—".into(), "—".into()),
    };
    let run = &o.run;
    format!(
        "| {task} | {} | {success} | {cost} | {} | {its} | {} | {:.0} s{} |\n",
        run.method.name(),
        run.records.last().map_or("—".into(), |r| format!("{:.4}", mean(&r.cost_q))),
        run.records.len(),
        run.seconds,
        if run.trained { "" } else { " (earlier run)" }
    )
}

/// A task's section: its config, plot and render, then per method the failed criteria and
/// where the time went.
fn task_section(task: &TaskResults) -> String {
    let name = &task.name;
    let mut md = format!(
        "### {name}\n\nConfig: `{}`.\n\n![{name}](results/{})\n\n",
        task.config.display(),
        plot_name(name)
    );
    if task.rendered {
        let still = render_name(name, "train.svg");
        let animated = render_name(name, "train-animated.svg");
        md.push_str(&format!("Last rendered CGPS policy on the training conditions: ![{name} rollout](results/{still}) (animated: [results/{animated}](results/{animated}))\n\n"));
    } else {
        md.push_str("No CGPS policy was rendered for this task (the run ended before its first render).\n\n");
    }
    for o in &task.outcomes {
        let method = o.run.method.name();
        if let Some(j) = &o.judgement {
            for note in &j.notes {
                md.push_str(&format!("- {method}: {note}\n"));
            }
        }
        if let Some(r) = o.run.records.last() {
            let t = &r.timings;
            md.push_str(&format!(
                "- {method}: last iteration {:.2} s = jobs {:.2} s (trajectory optimization {:.2} s of job time, of which linearization {:.2} s) + fit {:.2} s + duals {:.2} s + evaluation and overhead {:.2} s\n",
                t.total, t.jobs_wall, t.traj_opt, t.linearize, t.fit, t.duals, t.evaluate
            ));
            let iterations: f64 = o.run.records.iter().map(|r| r.timings.total).sum();
            md.push_str(&format!(
                "- {method}: wall time {:.1} s = {} iterations {:.1} s + outside them {:.1} s (the start: initial trajectories or the demonstration fit, and the workers; the final outputs)\n",
                o.run.seconds,
                o.run.records.len(),
                iterations,
                (o.run.seconds - iterations).max(0.0)
            ));
        }
    }
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use cgps_coordinator::RunConfig;
    use cgps_core::cgps::Algorithm;

    use super::*;
    use crate::experiment::judge::Judgement;
    use crate::experiment::run::Run;

    fn outcome(method: Algorithm, judgement: Option<Judgement>, trained: bool) -> Outcome {
        let config = RunConfig::parse(
            "[task.robot]\nkind = \"swimmer\"\n[[task.train]]\ninitial = { seed = 1 }\n\
             [cgps.policy]\nhidden = [5]\n",
        )
        .expect("a minimal config");
        let run = Run {
            method,
            config,
            run_dir: "run".into(),
            records: Vec::new(),
            seconds: 12.4,
            trained,
        };
        Outcome { run, judgement }
    }

    #[test]
    fn the_table_has_a_row_per_run_and_each_task_its_section() {
        let judged = Judgement {
            success: false,
            final_cost: 48.94204,
            iterations_to_success: None,
            notes: vec!["condition 0: task test failed".into()],
        };
        let tasks = [TaskResults {
            name: "swim".into(),
            config: "configs/swim.toml".into(),
            outcomes: vec![
                outcome(Algorithm::Cgps, None, true),
                outcome(Algorithm::Dagger, Some(judged), false),
            ],
            rendered: false,
        }];
        let md = generated("cgps experiment spec.toml", &tasks);
        assert!(md.starts_with(CRITERIA), "{md}");
        assert!(md.contains("Regenerate this part with:\n\n    cgps experiment spec.toml\n\n"));
        assert!(md.contains(&format!("{TABLE_HEADER}| swim | cgps | no (no policy) |")), "{md}");
        assert!(md.contains("| swim | cgps | no (no policy) | — | — | — | 0 | 12 s |\n"), "{md}");
        assert!(md.contains("| swim | dagger | no | 48.9420 | — | — | 0 | 12 s (earlier run) |\n"));
        assert!(
            md.contains("### swim\n\nConfig: `configs/swim.toml`.\n\n![swim](results/swim.svg)")
        );
        assert!(md.contains("No CGPS policy was rendered for this task"), "{md}");
        assert!(md.contains("- dagger: condition 0: task test failed\n"), "{md}");
    }
}
