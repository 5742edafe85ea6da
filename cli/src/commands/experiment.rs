//! `cgps experiment`: the paper's method × task grid (Figure 1), wired from `crate::experiment`:
//! each run trained or resumed, judged, plotted per task, and written into the results page.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use cgps_core::cgps::Algorithm;

use crate::experiment::figure::{copy_renders, figure, plot_name, render_name};
use crate::experiment::generated;
use crate::experiment::judge::{self, Outcome};
use crate::experiment::page::{self, TaskResults};
use crate::experiment::run::{self, Run};
use crate::experiment::spec::{Spec, parse_method};

/// Run a method × task grid and write Figure-1-style plots and a results page.
///
/// For every task of the spec and every method, writes the task's config with
/// `cgps.algorithm` set to the method and runs `cgps train` on it (a separate process: the
/// embedded coordinator and workers over loopback gRPC). Then judges each final policy
/// deterministically (noise removed) on every training condition, draws one plot per task
/// (the policy's cost per iteration for each method, failures clamped to the spec's
/// `max_cost`, the initial example's cost as a reference line), and writes the results page.
/// Runs whose directory already holds a finished run are not trained again.
///
/// Only the page's generated part is written (see `--results` and
/// `crate::experiment::generated`).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The experiment spec (see configs/figure1.toml).
    pub spec: PathBuf,
    /// Where the runs go, one directory per task and method.
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// The results page whose generated part to write; plots and renders go to a `results/`
    /// directory beside it.
    ///
    /// The generated part is the lines between `<!-- generated: begin -->` and
    /// `<!-- generated: end -->` (for a spec that names a `section`, between
    /// `<!-- generated: SECTION begin -->` and `<!-- generated: SECTION end -->`); the rest of
    /// the page is hand-written and kept byte for byte.
    /// A missing page is created with the markers; a page without them is an error, reported
    /// before anything is trained.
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
    /// Train nothing: write the page from the finished runs already in --out, listing every
    /// task × method without one as not run.
    #[arg(long)]
    pub no_train: bool,
}

/// Runs the grid and writes the results.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec = Spec::load(&args.spec)?;
    // Before any training, which can take hours: a page whose generated part cannot be
    // found would otherwise fail only at the end.
    let markers = generated::Markers::for_section(spec.section.as_deref());
    generated::check(&args.results, &markers)?;
    let results_dir = args.results.parent().unwrap_or(Path::new(".")).join("results");
    std::fs::create_dir_all(&results_dir)?;

    let mut tasks = Vec::new();
    let mut cgps_ok = true;
    for task in spec.tasks.iter().filter(|t| args.tasks.is_empty() || args.tasks.contains(&t.name))
    {
        let config_text = std::fs::read_to_string(&task.config)
            .with_context(|| format!("reading {}", task.config.display()))?;
        let mut outcomes: Vec<Outcome> = Vec::new();
        for &method in
            spec.methods.iter().filter(|m| args.methods.is_empty() || args.methods.contains(m))
        {
            let dir = run::method_dir(&args.out, &task.name, method);
            let run = run::train_or_resume(
                &config_text,
                method,
                &dir,
                &task.name,
                args.workers,
                !args.no_train,
            )?;
            let outcome = judge::outcome(run)?;
            if method == Algorithm::Cgps {
                cgps_ok &= outcome.succeeded();
            }
            outcomes.push(outcome);
        }
        let runs: Vec<&Run> = outcomes.iter().map(|o| &o.run).filter(|r| !r.not_run).collect();
        std::fs::write(
            results_dir.join(plot_name(&task.name)),
            figure(&task.name, &runs, spec.max_cost),
        )?;
        let cgps_run = run::run_dir(&run::method_dir(&args.out, &task.name, Algorithm::Cgps));
        let rendered = copy_renders(&cgps_run, &results_dir, &task.name)?;
        let rendered_test =
            results_dir.join(render_name(&task.name, "test.svg")).exists() && rendered;
        tasks.push(TaskResults {
            name: task.name.clone(),
            config: task.config.clone(),
            outcomes,
            rendered,
            rendered_test,
        });
    }
    let command = command_line(&args);
    let text = match spec.section {
        Some(_) => page::generalization(&command, &tasks),
        None => page::generated(&command, &tasks),
    };
    generated::write(&args.results, &markers, &text)?;
    println!("wrote {}", args.results.display());
    if args.check && !cgps_ok {
        eprintln!("CGPS did not succeed on every task");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// The command line that regenerates the page's generated part as this one did: training what
/// is not finished (a page written with `--no-train` names the command that trains).
fn command_line(args: &Args) -> String {
    let mut line = format!(
        "cargo run --release -p cgps -- experiment {} --out {} --results {} --workers {}",
        args.spec.display(),
        args.out.display(),
        args.results.display(),
        args.workers
    );
    for t in &args.tasks {
        line.push_str(&format!(" --task {t}"));
    }
    for m in &args.methods {
        line.push_str(&format!(" --method {}", m.name()));
    }
    line
}
