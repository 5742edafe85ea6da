//! `cgps train`: the embedded default — a coordinator and N workers in this process, talking
//! real gRPC over loopback.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use cgps_coordinator::{CoordinatorSettings, RunConfig, run_coordinator};
use cgps_proto::client::{self, ClientOptions};
use cgps_proto::pb::{self, run_event::Kind};
use cgps_worker::{SimRunner, WorkerSettings, run_worker};
use indicatif::{ProgressBar, ProgressStyle};
use tokio::net::TcpListener;
use tokio::sync::watch;

use crate::commands::export::fetch;
use crate::commands::watch::{describe, follow};
use crate::connect::status_error;
use crate::outcome::RequireSuccess;
use crate::run_dir::RunDir;
use crate::telemetry::{self, LogFormat};

/// Train a policy on a run config. Starts a coordinator and --workers workers inside this
/// process (real gRPC on 127.0.0.1), submits the run, shows a progress bar and one line per
/// iteration, and writes the run directory: config.toml (resolved), progress.csv,
/// events.jsonl, policy.json, verdict.json, cost.svg and rollout renders. It ends with the
/// final policy's task test on every training and held-out condition: a run that finished
/// has done its iterations, the verdict says whether its policy works. Exit status: 0 when
/// the run finished, 1 when it failed, 3 with --require-success when the policy fails.
/// Running the same command again with the same --out resumes an interrupted run from its
/// last checkpoint.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run config (see configs/).
    pub config: PathBuf,
    /// Workers to start; each runs one job at a time (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
    /// The run directory (default: runs/<config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Log line format (logs go to stderr; RUST_LOG filters, default warn).
    #[arg(long, env = "CGPS_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// HTTP address of the live web dashboard (and /metrics); port 0 picks a free port. The
    /// address is printed at start.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub dashboard_listen: std::net::SocketAddr,
    /// No progress bar (one line per iteration only).
    #[arg(long)]
    pub no_progress: bool,
    #[command(flatten)]
    pub require: RequireSuccess,
}

/// Trains and writes the run directory.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    let telemetry = telemetry::init(args.log_format, "cgps-train", "warn")?;
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let config =
        RunConfig::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let name = args.config.file_stem().and_then(|s| s.to_str()).unwrap_or("run").to_string();
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&name));
    let mut run_dir = RunDir::create(&out, &config.to_toml())?;

    let (stop_tx, stop_rx) = watch::channel(false);
    let stopped = |mut rx: watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let listener = TcpListener::bind("127.0.0.1:0").await?;
    let coordinator_url = format!("http://{}", listener.local_addr()?);
    let settings =
        CoordinatorSettings { data_dir: out.join("checkpoints"), ..CoordinatorSettings::default() };
    let http = cgps_proto::serving::bind(args.dashboard_listen).await?;
    let dashboard = format!("http://{}/", http.local_addr()?);
    let coordinator =
        tokio::spawn(run_coordinator(settings, listener, Some(http), stopped(stop_rx.clone())));

    let runner = Arc::new(SimRunner::new());
    let n_workers = args.workers.unwrap_or_else(crate::commands::worker::cores).max(1);
    let mut workers = Vec::new();
    for i in 0..n_workers {
        let listener = TcpListener::bind("127.0.0.1:0").await?;
        let settings = WorkerSettings {
            worker_id: format!("train-worker-{i}"),
            coordinator_url: coordinator_url.clone(),
            advertise_url: format!("http://{}", listener.local_addr()?),
            max_jobs: 1,
            token: None,
            tls_ca: None,
            tls: None,
            drain_timeout: Duration::from_secs(5),
        };
        workers.push(tokio::spawn(run_worker(
            settings,
            listener,
            None,
            runner.clone(),
            stopped(stop_rx.clone()),
        )));
    }

    let mut client = client::coordinator(
        client::lazy_channel(&coordinator_url, &ClientOptions::default())
            .map_err(anyhow::Error::msg)?,
    );
    let submitted = submit_when_up(&mut client, &name, &text).await?;
    let total = config.cgps.iterations;
    let bar = if args.no_progress { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} iterations  eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // A hidden bar prints nothing, so without the bar the lines go straight to stdout.
    let say = |line: String| if bar.is_hidden() { println!("{line}") } else { bar.println(line) };
    say(format!("run {submitted}: {} -> {}", args.config.display(), out.display()));
    say(format!("dashboard: {dashboard}#/run/{submitted}"));
    let render_every = config.output.render_every;
    let mut write_error = None;
    // Renders every few iterations happen beside the event stream, so a slow render never
    // holds up the progress lines.
    let (render_tx, mut render_rx) = tokio::sync::mpsc::unbounded_channel::<()>();
    let renderer = {
        let mut client = client.clone();
        let (run_id, out, spec) = (submitted.clone(), out.clone(), config.task.clone());
        tokio::spawn(async move {
            let task = match tokio::task::spawn_blocking(move || spec.build()).await {
                Ok(Ok(task)) => Arc::new(task),
                _ => return,
            };
            while render_rx.recv().await.is_some() {
                let Ok((iteration, policy)) = fetch(&mut client, &run_id).await else { continue };
                let (task, out) = (task.clone(), out.clone());
                let rendered = tokio::task::spawn_blocking(move || {
                    crate::commands::render::render_all(
                        &task,
                        &policy,
                        &out,
                        &format!("iter{iteration:03}"),
                    )
                })
                .await;
                if let Ok(Err(e)) = rendered {
                    tracing::warn!(error = %e, "rendering failed");
                }
            }
        })
    };
    let ended = follow(&mut client, &submitted, |e| {
        if let Err(err) = run_dir.record(e) {
            write_error.get_or_insert(err);
        }
        say(describe(e));
        if let Some(Kind::Iteration(r)) = &e.kind {
            bar.set_position(r.iteration + 1);
            if render_every > 0 && (r.iteration + 1) % render_every == 0 && r.iteration + 1 < total
            {
                let _ = render_tx.send(());
            }
        }
    })
    .await?;
    bar.finish_and_clear();
    drop(render_tx);
    let _ = renderer.await;
    if let Some(e) = write_error {
        return Err(e.context("writing the run directory"));
    }
    run_dir.write_cost_plot()?;
    let ok = ended.state == pb::RunState::Succeeded;
    match fetch(&mut client, &submitted).await {
        Ok((iteration, policy)) => {
            policy.save(out.join("policy.json"))?;
            let task =
                config.task.build().map_err(|e| anyhow::anyhow!("building the task: {e}"))?;
            crate::commands::render::render_all(
                &task,
                &policy,
                &out,
                &format!("iter{iteration:03}"),
            )?;
            println!("policy after {iteration} iterations: {}", out.join("policy.json").display());
        }
        Err(e) if ok => return Err(e),
        Err(_) => {}
    }
    println!("files in {}", out.display());
    println!("{}", ended.closing_line(&submitted));

    let _ = stop_tx.send(true);
    for w in workers {
        let _ = w.await;
    }
    let _ = coordinator.await;
    telemetry.shutdown().await;
    Ok(ended.exit_code(args.require))
}

/// Submits once the embedded coordinator answers (it binds before it serves).
async fn submit_when_up(
    client: &mut pb::coordinator_client::CoordinatorClient<cgps_proto::client::AuthChannel>,
    run_id: &str,
    config_toml: &str,
) -> anyhow::Result<String> {
    let mut last = None;
    for _ in 0..100 {
        let req = pb::SubmitRunRequest {
            run_id: run_id.to_string(),
            config_toml: config_toml.to_string(),
        };
        match client.submit_run(req).await {
            Ok(resp) => {
                return resp.into_inner().run.map(|r| r.run_id).context("no run in the answer");
            }
            Err(s) if s.code() == tonic::Code::Unavailable => last = Some(s),
            Err(s) if s.code() == tonic::Code::AlreadyExists => {
                anyhow::bail!(
                    "{}: the run directory holds a run with another config; use a fresh --out",
                    s.message()
                )
            }
            Err(s) => return Err(status_error("submit", s)),
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Err(status_error(
        "submit",
        last.unwrap_or_else(|| tonic::Status::unavailable("coordinator did not start")),
    ))
}
