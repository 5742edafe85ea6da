//! Writing: the Markdown of the results page's generated part (the criteria, the command that
//! regenerates it, the table of outcomes, and per task its plot, render and notes). Where it
//! goes in the page is `generated.rs`'s job.
//!
//! Two forms: [`generated`], Figure 1's (judged on the training conditions, with the cost
//! criterion), and [`generalization`], Figures 3 and 4's (every method's task test on every
//! training and held-out condition, condition by condition).

use std::path::PathBuf;

use cgps_core::Split;
use cgps_core::verdict::ConditionVerdict;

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
    /// Whether `results/` holds a CGPS render of its held-out conditions.
    pub rendered_test: bool,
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
        None if o.run.not_run => ("not run", "—".into(), "—".into()),
        None if o.run.failure.is_some() => ("no (the run failed)", "—".into(), "—".into()),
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

const GENERALIZATION: &str = "\
Each method's final policy is judged deterministically (noise removed) by the task's own test
on every training condition and on every held-out one, which no method trained on. \"Walked\"
means the whole horizon without a fall; a fall gives the time of the first state that failed
the fall test. Costs are the unscaled task cost of that rollout. In the plots, the training
conditions' mean cost is solid and the held-out conditions' dotted.
";

const GENERALIZATION_HEADER: &str = "\
| task | method | training conditions passed | held-out conditions passed | training cost (mean) | held-out cost (mean) | iterations | wall time |
|---|---|---|---|---|---|---|---|
";

/// The generated part of a generalization experiment: `command` regenerates it.
pub fn generalization(command: &str, tasks: &[TaskResults]) -> String {
    let criterion = tasks
        .iter()
        .flat_map(|t| &t.outcomes)
        .find_map(|o| o.judgement.as_ref())
        .map(|j| format!("The task test: {}.\n", j.verdict.criterion))
        .unwrap_or_default();
    let mut md = format!(
        "{GENERALIZATION}{criterion}\nRegenerate this part with:\n\n    {command}\n\n{GENERALIZATION_HEADER}"
    );
    for task in tasks {
        for o in &task.outcomes {
            md.push_str(&generalization_row(&task.name, o));
        }
    }
    md.push('\n');
    for task in tasks {
        md.push_str(&generalization_section(task));
    }
    md
}

/// One line of the summary table.
fn generalization_row(task: &str, o: &Outcome) -> String {
    let run = &o.run;
    let (train, test, train_cost, test_cost) = match &o.judgement {
        Some(j) => {
            let count = |split| {
                let (ok, of) = j.verdict.passed(split);
                format!("{ok} of {of}")
            };
            let cost = |split| {
                let costs: Vec<f64> = j
                    .verdict
                    .conditions
                    .iter()
                    .filter(|c| c.split == split)
                    .map(|c| c.policy_cost)
                    .collect();
                if costs.is_empty() { "—".into() } else { format!("{:.1}", mean(&costs)) }
            };
            (count(Split::Train), count(Split::Test), cost(Split::Train), cost(Split::Test))
        }
        None if o.run.not_run => ("not run".into(), "not run".into(), "—".into(), "—".into()),
        None if o.run.failure.is_some() => {
            ("run failed".into(), "run failed".into(), "—".into(), "—".into())
        }
        None => ("no policy".into(), "no policy".into(), "—".into(), "—".into()),
    };
    if run.not_run {
        return format!("| {task} | {} | {train} | {test} | — | — | — | — |\n", run.method.name());
    }
    format!(
        "| {task} | {} | {train} | {test} | {train_cost} | {test_cost} | {} | {:.0} s{} |\n",
        run.method.name(),
        run.records.len(),
        run.seconds,
        if run.trained { "" } else { " (earlier run)" }
    )
}

/// What a condition's rollout came to, in words.
fn walked(c: &ConditionVerdict) -> String {
    match (&c.failure, c.fell, c.fell_at) {
        (Some(reason), _, _) => format!("no rollout ({reason})"),
        (None, true, Some(t)) => format!("fell at {t:.2} s"),
        (None, true, None) => "fell".into(),
        (None, false, _) => "walked".into(),
    }
}

/// A generalization task's section: config, plot, the table per condition, the CGPS
/// filmstrips, and where the time went.
fn generalization_section(task: &TaskResults) -> String {
    let name = &task.name;
    let mut md = format!(
        "### {name}\n\nConfig: `{}`.\n\n![{name}](results/{})\n\n\
         | method | condition | outcome | mean forward velocity, m/s | policy cost | passed |\n\
         |---|---|---|---|---|---|\n",
        task.config.display(),
        plot_name(name)
    );
    for o in &task.outcomes {
        let method = o.run.method.name();
        let Some(j) = &o.judgement else {
            let why = match &o.run.failure {
                _ if o.run.not_run => "not run".to_string(),
                Some(reason) => format!("the run failed: {reason}"),
                None => "the run left no policy".to_string(),
            };
            md.push_str(&format!("| {method} | — | {why} | — | — | no |\n"));
            continue;
        };
        for c in &j.verdict.conditions {
            let split = match c.split {
                Split::Train => "training",
                Split::Test => "held-out",
            };
            md.push_str(&format!(
                "| {method} | {split} {} | {} | {:.3} | {:.1} | {} |\n",
                c.condition,
                walked(c),
                c.mean_forward_velocity,
                c.policy_cost,
                if c.passed { "yes" } else { "no" }
            ));
        }
    }
    md.push('\n');
    for (shown, split, what) in
        [(task.rendered, "train", "training"), (task.rendered_test, "test", "held-out")]
    {
        if shown {
            let still = render_name(name, &format!("{split}.svg"));
            let animated = render_name(name, &format!("{split}-animated.svg"));
            md.push_str(&format!("The final CGPS policy on the {what} conditions: ![{name} {what}](results/{still}) (animated: [results/{animated}](results/{animated}))\n\n"));
        }
    }
    if !task.rendered {
        md.push_str("No CGPS policy was rendered for this task (the run ended before its first render).\n\n");
    }
    md.push_str(&timings(task));
    md.push('\n');
    md
}

/// Per method, where the last iteration's time and the whole run's went.
fn timings(task: &TaskResults) -> String {
    let mut md = String::new();
    for o in &task.outcomes {
        let method = o.run.method.name();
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
    md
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
    }
    md.push_str(&timings(task));
    md.push('\n');
    md
}

#[cfg(test)]
mod tests {
    use cgps_coordinator::RunConfig;
    use cgps_core::cgps::Algorithm;

    use cgps_core::verdict::Verdict;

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
            not_run: false,
            failure: None,
        };
        Outcome { run, judgement }
    }

    fn condition(split: Split, i: usize, fell_at: Option<f64>) -> ConditionVerdict {
        ConditionVerdict {
            split,
            condition: i,
            policy_cost: 180.0 + i as f64,
            q_cost: None,
            mean_forward_velocity: 0.9,
            fell: fell_at.is_some(),
            fell_at,
            passed: fell_at.is_none(),
            failure: None,
        }
    }

    fn verdict(conditions: Vec<ConditionVerdict>) -> Verdict {
        Verdict { iteration: 50, criterion: "no fall".into(), conditions }
    }

    #[test]
    fn the_table_has_a_row_per_run_and_each_task_its_section() {
        let judged = Judgement {
            success: false,
            final_cost: 48.94204,
            iterations_to_success: None,
            notes: vec!["condition 0: task test failed".into()],
            verdict: verdict(vec![]),
        };
        let tasks = [TaskResults {
            name: "swim".into(),
            config: "configs/swim.toml".into(),
            outcomes: vec![
                outcome(Algorithm::Cgps, None, true),
                outcome(Algorithm::Dagger, Some(judged), false),
            ],
            rendered: false,
            rendered_test: false,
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

    #[test]
    fn a_generalization_page_gives_every_condition_of_every_method() {
        let judged = Judgement {
            success: false,
            final_cost: 181.0,
            iterations_to_success: None,
            notes: vec![],
            verdict: verdict(vec![
                condition(Split::Train, 0, None),
                condition(Split::Test, 0, None),
                condition(Split::Test, 1, Some(2.345)),
            ]),
        };
        let tasks = [TaskResults {
            name: "terrain-3".into(),
            config: "configs/terrain-3.toml".into(),
            outcomes: vec![
                outcome(Algorithm::Cgps, Some(judged), true),
                outcome(Algorithm::Dagger, None, true),
            ],
            rendered: true,
            rendered_test: true,
        }];
        let md = generalization("cgps experiment configs/figure3.toml", &tasks);
        assert!(md.starts_with(GENERALIZATION), "{md}");
        assert!(md.contains("The task test: no fall.\n"), "{md}");
        assert!(md.contains("| terrain-3 | cgps | 1 of 1 | 1 of 2 | 180.0 | 180.5 | 0 | 12 s |"));
        assert!(md.contains("| terrain-3 | dagger | no policy | no policy | — | — |"), "{md}");
        assert!(md.contains("| cgps | training 0 | walked | 0.900 | 180.0 | yes |\n"), "{md}");
        assert!(md.contains("| cgps | held-out 1 | fell at 2.35 s | 0.900 | 181.0 | no |\n"));
        assert!(md.contains("| dagger | — | the run left no policy | — | — | no |\n"), "{md}");
        assert!(md.contains("![terrain-3 held-out](results/terrain-3-cgps-test.svg)"), "{md}");
    }
}
