//! `cgps experiment`: the paper's method × task grid (Figure 1), run through `cgps train`,
//! then judged, plotted and written up in a results page.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::Instant;

use anyhow::{Context, bail};
use cgps_coordinator::RunConfig;
use cgps_core::cgps::{Algorithm, IterationRecord, policy_rollout};
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::problem::{Problem, Split};
use serde::Deserialize;

use crate::plot::{Series, Stroke, cost_plot};
use crate::run_dir::mean;

/// Run a method × task grid and write Figure-1-style plots and a results page.
///
/// For every task of the spec and every method, writes the task's config with
/// `cgps.algorithm` set to the method and runs `cgps train` on it (a separate process: the
/// embedded coordinator and workers over loopback gRPC). Then judges each final policy
/// deterministically (noise removed) on every training condition, draws one plot per task
/// (the policy's cost per iteration for each method, failures clamped to the spec's
/// `max_cost`, the initial example's cost as a reference line), and writes the results page.
/// Runs whose directory already holds a finished run are not trained again.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The experiment spec (see configs/figure1.toml).
    pub spec: PathBuf,
    /// Where the runs go, one directory per task and method.
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// The results page to write; plots and renders go to a `results/` directory beside it.
    #[arg(long, default_value = "docs/RESULTS.md")]
    pub results: PathBuf,
    /// Workers per run.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Run only these tasks (by name; repeatable).
    #[arg(long = "task")]
    pub tasks: Vec<String>,
    /// Run only these methods (repeatable), e.g. --method cgps.
    #[arg(long = "method", value_parser = parse_method)]
    pub methods: Vec<Algorithm>,
    /// Exit non-zero unless CGPS succeeds on every task (the experiment's own check).
    #[arg(long)]
    pub check: bool,
}

fn parse_method(s: &str) -> Result<Algorithm, String> {
    ALL_METHODS.iter().copied().find(|a| a.name() == s).ok_or_else(|| {
        let names: Vec<_> = ALL_METHODS.iter().map(|a| a.name()).collect();
        format!("unknown method {s:?}; one of {}", names.join(", "))
    })
}

const ALL_METHODS: [Algorithm; 4] = [
    Algorithm::Cgps,
    Algorithm::NoConstraint,
    Algorithm::CostWeightedRegression,
    Algorithm::Dagger,
];

/// The experiment spec file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    /// Plots clamp costs above this (a policy that fell or diverged).
    max_cost: f64,
    /// The methods to compare, by name.
    methods: Vec<String>,
    /// The tasks.
    task: Vec<TaskEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskEntry {
    /// A short name, used for directories and the table.
    name: String,
    /// The run config, relative to the spec's directory.
    config: PathBuf,
}

/// What one run came to.
struct Outcome {
    method: Algorithm,
    records: Vec<IterationRecord>,
    judgement: Option<Judgement>,
    seconds: f64,
    trained: bool,
}

/// The final policy judged on every training condition.
struct Judgement {
    success: bool,
    final_cost: f64,
    iterations_to_success: Option<u64>,
    notes: Vec<String>,
}

/// Runs the grid and writes the results.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.spec)
        .with_context(|| format!("reading {}", args.spec.display()))?;
    let spec: Spec =
        toml::from_str(&text).with_context(|| format!("parsing {}", args.spec.display()))?;
    if !(spec.max_cost.is_finite() && spec.max_cost > 0.0) {
        bail!("{}: max_cost must be a finite value > 0", args.spec.display());
    }
    let methods: Vec<Algorithm> = spec
        .methods
        .iter()
        .map(|m| parse_method(m).map_err(anyhow::Error::msg))
        .collect::<anyhow::Result<_>>()?;
    let base = args.spec.parent().unwrap_or(Path::new("."));
    let results_dir = args.results.parent().unwrap_or(Path::new(".")).join("results");
    std::fs::create_dir_all(&results_dir)?;

    let mut table = Vec::new();
    let mut cgps_ok = true;
    for entry in &spec.task {
        if !args.tasks.is_empty() && !args.tasks.contains(&entry.name) {
            continue;
        }
        let config_path = base.join(&entry.config);
        let config_text = std::fs::read_to_string(&config_path)
            .with_context(|| format!("reading {}", config_path.display()))?;
        let mut outcomes = Vec::new();
        for &method in &methods {
            if !args.methods.is_empty() && !args.methods.contains(&method) {
                continue;
            }
            let dir = args.out.join(&entry.name).join(method.name());
            let outcome = run_one(&args, &config_text, method, &dir, &entry.name)?;
            if method == Algorithm::Cgps {
                cgps_ok &= outcome.judgement.as_ref().is_some_and(|j| j.success);
            }
            outcomes.push(outcome);
        }
        let plot = figure(&entry.name, &outcomes, spec.max_cost);
        std::fs::write(results_dir.join(format!("{}.svg", entry.name)), plot)?;
        copy_render(&args.out.join(&entry.name).join("cgps"), &results_dir, &entry.name)?;
        table.push((entry.name.clone(), config_path.clone(), outcomes));
    }
    let mut page = results_page(&args, &table);
    page.push_str(&hand_written(&args.results));
    std::fs::write(&args.results, page)
        .with_context(|| format!("writing {}", args.results.display()))?;
    println!("wrote {}", args.results.display());
    if args.check && !cgps_ok {
        eprintln!("CGPS did not succeed on every task");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Trains one (task, method) unless its directory already holds a finished run, then judges it.
fn run_one(
    args: &Args,
    config_text: &str,
    method: Algorithm,
    dir: &Path,
    task: &str,
) -> anyhow::Result<Outcome> {
    let mut value: toml::Table = toml::from_str(config_text)?;
    let cgps = value.entry("cgps").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(cgps) = cgps.as_table_mut() else { bail!("{task}: [cgps] is not a table") };
    cgps.insert("algorithm".into(), toml::Value::String(method.name().into()));
    let config_toml = toml::to_string(&value)?;
    let config = RunConfig::parse(&config_toml).map_err(|e| anyhow::anyhow!("{task}: {e}"))?;
    std::fs::create_dir_all(dir)?;
    let input = dir.join("input.toml");
    let run_dir = dir.join("run");
    let finished = run_dir.join("policy.json").exists()
        && std::fs::read_to_string(&input).is_ok_and(|t| t == config_toml);
    let mut seconds = std::fs::read_to_string(dir.join("seconds"))
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0.0);
    if !finished {
        std::fs::write(&input, &config_toml)?;
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)?;
        }
        println!("== {task} / {}: training", method.name());
        let start = Instant::now();
        let status = train(&input, &run_dir, args.workers, &format!("{task}/{}", method.name()))?;
        seconds = start.elapsed().as_secs_f64();
        std::fs::write(dir.join("seconds"), format!("{seconds}\n"))?;
        if !status {
            println!("== {task} / {}: the run failed (reported as a failure)", method.name());
        }
    } else {
        println!("== {task} / {}: finished run found, not retrained", method.name());
    }
    let records = read_records(&run_dir.join("events.jsonl"))?;
    let judgement = match GaussianMlpPolicy::load(run_dir.join("policy.json")) {
        Ok(policy) => Some(judge(&config, &policy, &records)?),
        Err(_) => None,
    };
    Ok(Outcome { method, records, judgement, seconds, trained: !finished })
}

/// Runs `cgps train` as a child process, forwarding its lines with a prefix.
fn train(config: &Path, out: &Path, workers: usize, label: &str) -> anyhow::Result<bool> {
    let exe = std::env::current_exe().context("locating the cgps binary")?;
    let mut child = Command::new(exe)
        .arg("train")
        .arg(config)
        .args(["--workers", &workers.to_string(), "--no-progress", "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .spawn()
        .context("starting cgps train")?;
    if let Some(stdout) = child.stdout.take() {
        for line in BufReader::new(stdout).lines() {
            println!("[{label}] {}", line?);
        }
    }
    Ok(child.wait()?.success())
}

fn read_records(path: &Path) -> anyhow::Result<Vec<IterationRecord>> {
    #[derive(Deserialize)]
    struct Line {
        iteration: Option<IterationRecord>,
    }
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut records = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let parsed: Line =
            serde_json::from_str(line).with_context(|| format!("{}:{}", path.display(), i + 1))?;
        records.extend(parsed.iteration);
    }
    Ok(records)
}

/// The success criteria of the issue, on every training condition, with the noise removed:
/// the task's own success test (forward velocity ≥ 80% of the target; for the walker, no fall)
/// and the policy's cost within 10% of the final trajectory distribution's cost.
///
/// "Iterations to success" is the first iteration from which the cost criterion held on every
/// condition through the end of the run, given only when the final policy succeeds.
fn judge(
    config: &RunConfig,
    policy: &GaussianMlpPolicy,
    records: &[IterationRecord],
) -> anyhow::Result<Judgement> {
    let task = config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
    let last = records.last();
    let mut success = last.is_some();
    let mut notes = Vec::new();
    let mut total = 0.0;
    for i in 0..task.num_conditions(Split::Train) {
        let c = task.condition(Split::Train, i);
        let (xs, us) = match policy_rollout(&task, Split::Train, i, policy) {
            Ok(r) => r,
            Err(e) => {
                success = false;
                notes.push(format!("condition {i}: rollout failed: {e}"));
                continue;
            }
        };
        let cost: f64 =
            xs.iter().zip(&us).enumerate().map(|(t, (x, u))| c.cost.value(t, x, u)).sum();
        total += cost;
        let report = task.success(Split::Train, i, &xs, &us).map_err(|e| anyhow::anyhow!("{e}"))?;
        if !report.success {
            success = false;
            notes.push(format!(
                "condition {i}: task test failed (mean forward velocity {:.3} m/s{})",
                report.mean_forward_velocity,
                if report.fell { ", fell" } else { "" }
            ));
        }
        if let Some(r) = last {
            let q_cost = r.cost_q.get(i).copied().unwrap_or(f64::NAN);
            // A NaN on either side is a failure too.
            if cost.partial_cmp(&(1.10 * q_cost)).is_none_or(|o| o.is_gt()) {
                success = false;
                notes.push(format!(
                    "condition {i}: policy cost {cost:.4} vs trajectory cost {q_cost:.4}"
                ));
            }
        }
    }
    let n = task.num_conditions(Split::Train).max(1) as f64;
    let within =
        |r: &IterationRecord| r.cost_policy.iter().zip(&r.cost_q).all(|(p, q)| *p <= 1.10 * q);
    let iterations_to_success = success
        .then(|| records.iter().rposition(|r| !within(r)).map_or(0, |k| k + 1))
        .filter(|&k| k < records.len())
        .map(|k| records[k].iteration + 1);
    Ok(Judgement { success, final_cost: total / n, iterations_to_success, notes })
}

const COLORS: [&str; 4] = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"];

/// Figure 1's style: the deterministic policy's mean cost per iteration for each method on
/// the training conditions (solid) and, where the task has them, the held-out ones (dotted),
/// with failures clamped to `max_cost` and marked, and the initial example's cost as a flat
/// dashed reference line.
fn figure(task: &str, outcomes: &[Outcome], max_cost: f64) -> String {
    let column = |o: &Outcome, cost: fn(&IterationRecord) -> &Vec<f64>| -> Vec<Option<f64>> {
        o.records.iter().map(|r| (!cost(r).is_empty()).then(|| mean(cost(r)))).collect()
    };
    let mut series = Vec::new();
    for (o, color) in outcomes.iter().zip(COLORS.iter().cycle()) {
        let held_out = column(o, |r| &r.cost_policy_test);
        let split = if held_out.iter().any(Option::is_some) { ", train" } else { "" };
        series.push(Series {
            name: format!("{}{split}", o.method.name()),
            color: color.to_string(),
            stroke: Stroke::Solid,
            values: column(o, |r| &r.cost_policy),
        });
        if held_out.iter().any(Option::is_some) {
            series.push(Series {
                name: format!("{}, held out", o.method.name()),
                color: color.to_string(),
                stroke: Stroke::Dotted,
                values: held_out,
            });
        }
    }
    let length = outcomes.iter().map(|o| o.records.len()).max().unwrap_or(0);
    if let Some(reference) = initial_example_cost(outcomes) {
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
fn initial_example_cost(outcomes: &[Outcome]) -> Option<f64> {
    let unchanged =
        outcomes.iter().find(|o| !o.method.optimizes_trajectories() && !o.records.is_empty());
    let any = outcomes.iter().find(|o| !o.records.is_empty());
    unchanged.or(any).and_then(|o| o.records.first()).map(|r| mean(&r.cost_q))
}

fn copy_render(run: &Path, results: &Path, task: &str) -> anyhow::Result<()> {
    let renders = run.join("run").join("renders");
    let Ok(entries) = std::fs::read_dir(&renders) else { return Ok(()) };
    let mut names: Vec<String> =
        entries.filter_map(|e| e.ok()?.file_name().into_string().ok()).collect();
    names.sort();
    for kind in ["train.svg", "train-animated.svg"] {
        if let Some(name) = names.iter().rev().find(|n| n.ends_with(&format!("-{kind}"))) {
            std::fs::copy(renders.join(name), results.join(format!("{task}-cgps-{kind}")))?;
        }
    }
    Ok(())
}

/// The hand-written part of an existing results page, which regeneration keeps: everything
/// from its first hand-written heading on (empty when the page is new).
fn hand_written(results: &Path) -> String {
    let Ok(text) = std::fs::read_to_string(results) else { return String::new() };
    HAND_WRITTEN_HEADINGS
        .iter()
        .filter_map(|h| text.find(&format!("\n{h}")))
        .min()
        .map_or(String::new(), |at| text[at..].to_string())
}

/// The headings of the results page's hand-written sections.
const HAND_WRITTEN_HEADINGS: [&str; 2] = ["## Shipped configs", "## Discussion"];

fn results_page(args: &Args, table: &[(String, PathBuf, Vec<Outcome>)]) -> String {
    let mut md = String::from(
        "# Results: Figure 1 of the paper (swimmer and walker, 5 and 10 hidden units)\n\n\
         Each policy is judged deterministically (noise removed) on every training condition: the\n\
         task's success test (mean forward velocity at least 80% of the target; the walker must\n\
         not fall: torso height and angle within the bounds in docs/sim.md) and the policy's cost\n\
         within 10% of the final trajectory distributions' cost. \"Iterations to success\" is the\n\
         first iteration from which the cost criterion held on every condition to the end of the\n\
         run. Costs are the mean over training conditions of the unscaled task cost.\n\n\
         Regenerate everything on this page with:\n\n",
    );
    let mut filters = String::new();
    for t in &args.tasks {
        filters.push_str(&format!(" --task {t}"));
    }
    for m in &args.methods {
        filters.push_str(&format!(" --method {}", m.name()));
    }
    md.push_str(&format!(
        "    cargo run --release -p cgps -- experiment {} --out {} --results {} --workers {}{filters}\n\n",
        args.spec.display(),
        args.out.display(),
        args.results.display(),
        args.workers
    ));
    md.push_str("| task | method | success | final policy cost | trajectory cost | iterations to success | iterations | wall time |\n|---|---|---|---|---|---|---|---|\n");
    for (task, _, outcomes) in table {
        for o in outcomes {
            let last = o.records.last();
            let (success, cost, its) = match &o.judgement {
                Some(j) => (
                    if j.success { "yes" } else { "no" },
                    format!("{:.4}", j.final_cost),
                    j.iterations_to_success.map_or("—".into(), |k| k.to_string()),
                ),
                None => ("no (no policy)", "—".into(), "—".into()),
            };
            md.push_str(&format!(
                "| {task} | {} | {success} | {cost} | {} | {its} | {} | {:.0} s{} |\n",
                o.method.name(),
                last.map_or("—".into(), |r| format!("{:.4}", mean(&r.cost_q))),
                o.records.len(),
                o.seconds,
                if o.trained { "" } else { " (earlier run)" }
            ));
        }
    }
    md.push_str("\n## Plots and rollouts\n\n");
    for (task, config, outcomes) in table {
        md.push_str(&format!(
            "### {task}\n\nConfig: `{}`.\n\n![{task}](results/{task}.svg)\n\n",
            config.display()
        ));
        let results_dir = args.results.parent().unwrap_or(Path::new(".")).join("results");
        if results_dir.join(format!("{task}-cgps-train.svg")).exists() {
            md.push_str(&format!("Last rendered CGPS policy on the training conditions: ![{task} rollout](results/{task}-cgps-train.svg) (animated: [results/{task}-cgps-train-animated.svg](results/{task}-cgps-train-animated.svg))\n\n"));
        } else {
            md.push_str("No CGPS policy was rendered for this task (the run ended before its first render).\n\n");
        }
        for o in outcomes {
            if let Some(j) = &o.judgement {
                for note in &j.notes {
                    md.push_str(&format!("- {}: {note}\n", o.method.name()));
                }
            }
            if let Some(r) = o.records.last() {
                let t = &r.timings;
                md.push_str(&format!(
                    "- {}: last iteration {:.2} s = jobs {:.2} s (trajectory optimization {:.2} s of job time, of which linearization {:.2} s) + fit {:.2} s + duals {:.2} s + evaluation and overhead {:.2} s\n",
                    o.method.name(), t.total, t.jobs_wall, t.traj_opt, t.linearize, t.fit, t.duals, t.evaluate
                ));
                let iterations: f64 = o.records.iter().map(|r| r.timings.total).sum();
                md.push_str(&format!(
                    "- {}: wall time {:.1} s = {} iterations {:.1} s + outside them {:.1} s (the start: initial trajectories or the demonstration fit, and the workers; the final outputs)\n",
                    o.method.name(), o.seconds, o.records.len(), iterations, (o.seconds - iterations).max(0.0)
                ));
            }
        }
        md.push('\n');
    }
    md
}
