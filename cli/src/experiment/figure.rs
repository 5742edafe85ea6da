//! Plotting: one Figure-1-style plot per task, and the CGPS run's last rollout renders copied
//! beside it, both into the results page's `results/` directory.

use std::path::Path;

use cgps_core::cgps::IterationRecord;

use super::run::Run;
use crate::plot::{Series, Stroke, cost_plot};
use crate::run_dir::mean;

/// One colour per method, in the spec's order.
const COLORS: [&str; 7] =
    ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"];

/// The renders `cgps train` writes per render iteration, by their names' endings: the
/// training conditions, and the held-out ones where the task has them.
const RENDER_KINDS: [&str; 4] =
    ["train.svg", "train-animated.svg", "test.svg", "test-animated.svg"];

/// Figure 1's style: the deterministic policy's mean cost per iteration for each method on
/// the training conditions (solid) and, where the task has them, the held-out ones (dotted),
/// with failures clamped to `max_cost` and marked, and the initial example's cost as a flat
/// dashed reference line.
pub fn figure(task: &str, runs: &[&Run], max_cost: f64) -> String {
    let column = |run: &Run, cost: fn(&IterationRecord) -> &Vec<f64>| -> Vec<Option<f64>> {
        run.records.iter().map(|r| (!cost(r).is_empty()).then(|| mean(cost(r)))).collect()
    };
    let mut series = Vec::new();
    for (run, color) in runs.iter().zip(COLORS.iter().cycle()) {
        let held_out = column(run, |r| &r.cost_policy_test);
        let split = if held_out.iter().any(Option::is_some) { ", train" } else { "" };
        series.push(Series {
            name: format!("{}{split}", run.method.name()),
            color: color.to_string(),
            stroke: Stroke::Solid,
            values: column(run, |r| &r.cost_policy),
        });
        if held_out.iter().any(Option::is_some) {
            series.push(Series {
                name: format!("{}, held out", run.method.name()),
                color: color.to_string(),
                stroke: Stroke::Dotted,
                values: held_out,
            });
        }
    }
    let length = runs.iter().map(|run| run.records.len()).max().unwrap_or(0);
    if let Some(reference) = initial_example_cost(runs) {
        series.push(Series {
            name: "initial example".into(),
            color: "#7f7f7f".into(),
            stroke: Stroke::Dashed,
            values: vec![Some(reference); length],
        });
    }
    cost_plot(&format!("{task}: policy cost per iteration"), &series, Some(max_cost))
}

/// The cost of the initial trajectory distributions: the baselines never change q, so their
/// trajectory cost is it; otherwise CGPS's first trajectory cost stands in.
fn initial_example_cost(runs: &[&Run]) -> Option<f64> {
    let unchanged =
        runs.iter().find(|run| !run.method.optimizes_trajectories() && !run.records.is_empty());
    let any = runs.iter().find(|run| !run.records.is_empty());
    unchanged.or(any).and_then(|run| run.records.first()).map(|r| mean(&r.cost_q))
}

/// Copies the last renders of the CGPS run directory `run_dir` (the latest of each kind in its
/// `renders/`) to `results/TASK-cgps-train.svg`, `results/TASK-cgps-train-animated.svg` and,
/// where the task has held-out conditions, `results/TASK-cgps-test.svg` and its animation.
/// Whether `results/TASK-cgps-train.svg` exists afterwards, copied now or earlier.
pub fn copy_renders(run_dir: &Path, results: &Path, task: &str) -> anyhow::Result<bool> {
    let renders = run_dir.join("renders");
    if let Ok(entries) = std::fs::read_dir(&renders) {
        let mut names: Vec<String> =
            entries.filter_map(|e| e.ok()?.file_name().into_string().ok()).collect();
        names.sort();
        for kind in RENDER_KINDS {
            if let Some(name) = names.iter().rev().find(|n| n.ends_with(&format!("-{kind}"))) {
                std::fs::copy(renders.join(name), results.join(render_name(task, kind)))?;
            }
        }
    }
    Ok(results.join(render_name(task, RENDER_KINDS[0])).exists())
}

/// The name of a task's CGPS render in `results/`.
pub fn render_name(task: &str, kind: &str) -> String {
    format!("{task}-cgps-{kind}")
}

/// The name of a task's plot in `results/`.
pub fn plot_name(task: &str) -> String {
    format!("{task}.svg")
}
