//! The loop that drives one run through Algorithm 1:
//! `jobs → workers → apply_results → update_policy → update_duals → evaluate →
//! finish_iteration → checkpoint → event`, the CPU-heavy steps on the blocking pool; the
//! checkpoint of one iteration is written while the next iteration's jobs run.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use cgps_core::cgps::{Cgps, IterationRecord, TrajectoryResult};
use cgps_core::{Problem, Split};
use cgps_sim::Task;
use cgps_sim::start::{StartEvent, start_run};
use tracing::Instrument;

use crate::checkpoint;
use crate::error::CoordinatorError;
use crate::events::{EventKind, RunState};
use crate::metrics::{Metrics, RunLabel};
use crate::run::RunHandle;
use crate::scheduler::Scheduler;

/// What every run's driver shares.
pub struct DriverContext {
    /// Dispatches jobs.
    pub scheduler: Scheduler,
    /// Where checkpoints live.
    pub data_dir: PathBuf,
    /// The metrics.
    pub metrics: Arc<Metrics>,
    /// Runs that may be pending or running at once.
    pub max_active_runs: usize,
    /// The memory all pending and running runs may hold together, by their estimates.
    pub memory_budget_bytes: usize,
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, CoordinatorError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| CoordinatorError::Internal(e.to_string()))
}

/// Drives `handle` to its end, starting from `cgps` (a resumed run) or from scratch.
///
/// A run that ends (succeeded, failed, cancelled) gets a final event and checkpoint. When
/// the coordinator shuts down, the task is simply dropped: the last checkpoint stays, and the
/// run resumes from it on the next start.
pub async fn drive(handle: Arc<RunHandle>, ctx: Arc<DriverContext>, cgps: Option<Cgps>) {
    let span = tracing::info_span!("run", run = %handle.id);
    async move {
        let (cgps, outcome) = iterate(&handle, &ctx, cgps).await;
        let (state, message) = match outcome {
            Ok(()) => (RunState::Succeeded, "all iterations done".to_string()),
            Err(CoordinatorError::Cancelled) => {
                (RunState::Cancelled, "cancelled by a client".to_string())
            }
            Err(CoordinatorError::ShuttingDown) => return,
            Err(e) => (RunState::Failed, e.to_string()),
        };
        if state == RunState::Failed {
            tracing::error!(error = %message, "run failed");
        } else {
            tracing::info!(state = state.name(), "run ended");
        }
        if let Err(e) = transition(&handle, &ctx, cgps, state, &message).await {
            tracing::error!(error = %e, "cannot write the final checkpoint");
        }
    }
    .instrument(span)
    .await
}

/// Publishes a state change after checkpointing it; returns the run state back.
async fn transition(
    handle: &Arc<RunHandle>,
    ctx: &Arc<DriverContext>,
    cgps: Option<Cgps>,
    state: RunState,
    message: &str,
) -> Result<Option<Cgps>, CoordinatorError> {
    let event = handle.next_event(EventKind::State { state, message: message.to_string() });
    let error = if state == RunState::Failed { message } else { "" };
    let mut ck = handle.checkpoint_with(state, error, &event);
    ck.cgps = cgps;
    let data_dir = ctx.data_dir.clone();
    let (ck, written) = blocking(move || {
        let r = checkpoint::write(&data_dir, &ck);
        (ck, r)
    })
    .await?;
    written?;
    handle.publish(event, ck.cgps.as_ref());
    Ok(ck.cgps)
}

/// Builds the task (on the blocking pool).
async fn build_task(handle: &RunHandle) -> Result<Arc<Task>, CoordinatorError> {
    let spec = handle.config.task.clone();
    blocking(move || spec.build().map(Arc::new).map_err(|e| CoordinatorError::Task(e.to_string())))
        .await?
}

/// Line 1 of Algorithm 1, as the task starts its runs ([`cgps_sim::start::start_run`]).
///
/// Each start has its own threads (as many as the machine's cores) rather than the
/// process-wide pool, so that the operating system shares the cores between runs starting at
/// once: a small run does not wait behind a large one's start. The result does not depend on
/// the thread count.
///
/// A cancel ends the run at once. The start's threads carry the run's cancel flag
/// ([`cgps_core::cancel`]): its trajectory optimizations and fit stop at their next
/// iteration, and the threads end with them.
async fn initialize(handle: &RunHandle, task: &Arc<Task>) -> Result<Cgps, CoordinatorError> {
    let task = task.clone();
    let config = handle.config.cgps.clone();
    let mut cancelled = handle.cancel_signal();
    let stop = Arc::new(AtomicBool::new(false));
    let span = tracing::Span::current();
    let start = {
        let stop = stop.clone();
        blocking(move || {
            let _s = span.enter();
            let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|i| format!("cgps-start-{i}"))
                .start_handler({
                    let stop = stop.clone();
                    move |_| cgps_core::cancel::install(stop.clone())
                })
                .build()
                .map_err(|e| CoordinatorError::Internal(format!("start-up threads: {e}")))?;
            let started = pool.install(|| start_with_progress(&task, config));
            if stop.load(Ordering::Relaxed) {
                tracing::info!("start-up work stopped after the run was cancelled");
            }
            started
        })
    };
    tokio::select! {
        started = start => started?,
        _ = cancelled.wait_for(|c| *c) => {
            stop.store(true, Ordering::Relaxed);
            Err(CoordinatorError::Cancelled)
        }
    }
}

/// [`start_run`], logging each initial trajectory and the demonstration fit as they finish.
fn start_with_progress(
    task: &Task,
    config: cgps_core::cgps::CgpsConfig,
) -> Result<Cgps, CoordinatorError> {
    start_run(task, config, &|event| match event {
        StartEvent::InitialTrajectory { condition, of, init, seconds } => tracing::info!(
            condition,
            of,
            ddp_cost = init.solution.cost,
            ddp_iterations = init.solution.iterations,
            seconds,
            "initial trajectory optimized"
        ),
        StartEvent::DemoFit { samples, report, train_cost, follow_policy, seconds } => {
            tracing::info!(
                samples,
                loss = report.loss_after,
                seconds,
                cost_train = ?train_cost,
                follow_policy,
                "policy fitted to the demonstration"
            )
        }
    })
    .map_err(|e| CoordinatorError::Task(e.to_string()))
}

/// One iteration's coordinator-side compute, after the jobs: lines 4–6 of Algorithm 1.
fn step(
    cgps: &mut Cgps,
    task: &dyn Problem,
    results: Vec<TrajectoryResult>,
) -> Result<IterationRecord, CoordinatorError> {
    let record = cgps.complete_iteration(results, task)?;
    match record.effective_sample_size_summary() {
        Some((min, mean)) => {
            tracing::info!(loss = record.fit_loss, ess_min = min, ess_mean = mean, "policy fitted")
        }
        None => tracing::info!(loss = record.fit_loss, "policy fitted"),
    }
    Ok(record)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

fn update_metrics(metrics: &Metrics, run: &str, record: &IterationRecord) {
    let label = RunLabel { run: run.to_string() };
    metrics.iteration.get_or_create(&label).set(record.iteration as i64 + 1);
    metrics.cost_q.get_or_create(&label).set(mean(&record.cost_q));
    metrics.cost_policy.get_or_create(&label).set(mean(&record.cost_policy));
    metrics.kl.get_or_create(&label).set(mean(&record.kl));
    metrics.lambda_mean.get_or_create(&label).set(record.lambda.mean);
    if let Some((min, _)) = record.effective_sample_size_summary() {
        metrics.ess_min.get_or_create(&label).set(min);
    }
    metrics.policy_fit.observe(record.timings.fit);
}

/// Writes iteration k's checkpoint (`event` included) on the blocking pool, then publishes
/// the event; gives the state back, or the error with whatever state survived.
async fn checkpoint_and_publish(
    handle: &Arc<RunHandle>,
    ctx: &Arc<DriverContext>,
    event: crate::events::RunEvent,
    cgps: Cgps,
    span: tracing::Span,
) -> Result<Cgps, (Option<Cgps>, CoordinatorError)> {
    let mut ck = handle.checkpoint_with(RunState::Running, "", &event);
    ck.cgps = Some(cgps);
    let data_dir = ctx.data_dir.clone();
    let written = blocking(move || {
        let _s = span.enter();
        let r = checkpoint::write(&data_dir, &ck);
        (ck.cgps, r)
    })
    .await;
    match written {
        Ok((Some(c), Ok(()))) => {
            handle.publish(event, Some(&c));
            Ok(c)
        }
        Ok((c, Err(e))) => Err((c, e)),
        Ok((None, Ok(()))) | Err(_) => {
            Err((None, CoordinatorError::Internal("checkpoint lost the run state".into())))
        }
    }
}

/// Runs iterations until the run is finished or something stops it; gives the state back.
///
/// Iteration k + 1's jobs depend only on the state in memory, so they go out while iteration
/// k's checkpoint is still being written (serializing and fsyncing every q_i takes long for a
/// walker run). Its event is still published only once the checkpoint is on disk; a crash
/// before that resumes from iteration k - 1 and redoes k, which gives bitwise the same result.
async fn iterate(
    handle: &Arc<RunHandle>,
    ctx: &Arc<DriverContext>,
    cgps: Option<Cgps>,
) -> (Option<Cgps>, Result<(), CoordinatorError>) {
    let task = match build_task(handle).await {
        Ok(t) => t,
        Err(e) => return (cgps, Err(e)),
    };
    let resumed = cgps.is_some();
    let cgps = match cgps {
        Some(c) => c,
        None => match initialize(handle, &task).await {
            Ok(c) => c,
            Err(e) => return (None, Err(e)),
        },
    };
    let message = if resumed {
        format!("resumed from the checkpoint after iteration {}", cgps.iteration())
    } else {
        format!(
            "{} training conditions, {} held out",
            task.num_conditions(Split::Train),
            task.num_conditions(Split::Test)
        )
    };
    let mut cgps = match transition(handle, ctx, Some(cgps), RunState::Running, &message).await {
        Ok(Some(c)) => c,
        Ok(None) => {
            return (None, Err(CoordinatorError::Internal("checkpoint lost the run state".into())));
        }
        Err(e) => return (None, Err(e)),
    };
    let spec = Arc::new(handle.config.task_spec_json());
    let mut cancel = handle.cancel_signal();
    let iteration_span = |k: u64| tracing::info_span!("iteration", run = %handle.id, iteration = k);
    // The results of the iteration whose jobs ran alongside the previous checkpoint, with
    // that iteration's span (one span per iteration, whichever loop pass started it).
    let mut gathered: Option<(Vec<TrajectoryResult>, tracing::Span)> = None;
    loop {
        let k = cgps.iteration();
        let (results, span) = match gathered.take() {
            Some(r) => r,
            None => {
                if cgps.is_finished() {
                    break;
                }
                if *cancel.borrow() {
                    return (Some(cgps), Err(CoordinatorError::Cancelled));
                }
                let span = iteration_span(k);
                let jobs = match cgps.jobs() {
                    Ok(j) => j,
                    Err(e) => return (Some(cgps), Err(e.into())),
                };
                match ctx
                    .scheduler
                    .run_jobs(&handle.id, &spec, jobs, &mut cancel, &handle.jobs)
                    .instrument(span.clone())
                    .await
                {
                    Ok(r) => (r, span),
                    Err(e) => return (Some(cgps), Err(e)),
                }
            }
        };
        let (task2, span2) = (task.clone(), span.clone());
        let stepped = blocking(move || {
            let r = span2.in_scope(|| step(&mut cgps, task2.as_ref(), results));
            (cgps, r)
        })
        .await;
        let record = match stepped {
            Ok((c, Ok(record))) => {
                cgps = c;
                record
            }
            Ok((c, Err(e))) => return (Some(c), Err(e)),
            Err(e) => return (None, Err(e)),
        };
        update_metrics(&ctx.metrics, &handle.id, &record);
        let event = handle.next_event(EventKind::Iteration(record));
        let next_jobs =
            if cgps.is_finished() || *cancel.borrow() { Ok(None) } else { cgps.jobs().map(Some) };
        let checkpointed = checkpoint_and_publish(handle, ctx, event, cgps, span);
        cgps = match next_jobs {
            Ok(Some(jobs)) => {
                let next_span = iteration_span(k + 1);
                let (written, ran) = tokio::join!(
                    checkpointed,
                    ctx.scheduler
                        .run_jobs(&handle.id, &spec, jobs, &mut cancel, &handle.jobs)
                        .instrument(next_span.clone())
                );
                let c = match written {
                    Ok(c) => c,
                    Err((c, e)) => return (c, Err(e)),
                };
                match ran {
                    Ok(r) => gathered = Some((r, next_span)),
                    Err(e) => return (Some(c), Err(e)),
                }
                c
            }
            Ok(None) => match checkpointed.await {
                Ok(c) => c,
                Err((c, e)) => return (c, Err(e)),
            },
            Err(e) => match checkpointed.await {
                Ok(c) => return (Some(c), Err(e.into())),
                Err((c, e)) => return (c, Err(e)),
            },
        };
        tracing::info!(iteration = k, "iteration done");
    }
    match publish_verdict(handle, ctx, &task, cgps).await {
        Ok(c) => (Some(c), Ok(())),
        Err((c, e)) => (c, Err(e)),
    }
}

/// Judges the final policy by the task test on every condition and publishes the verdict
/// (checkpointed first, like every event). A run resumed after its verdict was published
/// keeps that one: the policy has not changed since.
async fn publish_verdict(
    handle: &Arc<RunHandle>,
    ctx: &Arc<DriverContext>,
    task: &Arc<Task>,
    cgps: Cgps,
) -> Result<Cgps, (Option<Cgps>, CoordinatorError)> {
    let iteration = cgps.iteration();
    if handle.verdict_iteration() == Some(iteration) {
        return Ok(cgps);
    }
    let task = task.clone();
    let judged = blocking(move || {
        let verdict = cgps.policy().map(|policy| {
            let q_costs = cgps.history().last().map(|r| r.cost_q.clone()).unwrap_or_default();
            task.verdict(policy, iteration, &q_costs)
        });
        (cgps, verdict)
    })
    .await;
    let (cgps, verdict) = match judged {
        Ok((c, Some(v))) => (c, v),
        Ok((c, None)) => return Ok(c),
        Err(e) => return Err((None, e)),
    };
    tracing::info!(solved = verdict.solved(), summary = %verdict.summary(), "verdict");
    let event = handle.next_event(EventKind::Verdict(verdict));
    checkpoint_and_publish(handle, ctx, event, cgps, tracing::Span::current()).await
}
