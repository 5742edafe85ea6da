//! The JSON endpoints, cancel and the policy download. Each reads one run handle or the
//! worker pool, as the gRPC handlers do.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use cgps_core::policy::GaussianMlpPolicy;
use serde::Serialize;

use super::Dashboard;
use crate::api::client::{CANCEL_REPLY_WAIT, check_run_id};
use crate::events::RunState;
use crate::jobs::JobsSnapshot;
use crate::run::RunHandle;
use crate::workers::WorkerView;

/// An error answer: a status and one line of text.
pub struct ApiError(pub StatusCode, pub String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, format!("{}\n", self.1)).into_response()
    }
}

/// The run `id` names: 400 for an id no run can have, 404 for a valid id of no run.
pub fn find(dashboard: &Dashboard, id: &str) -> Result<Arc<RunHandle>, ApiError> {
    check_run_id(id).map_err(|s| ApiError(StatusCode::BAD_REQUEST, s.message().to_string()))?;
    dashboard
        .runs
        .get(id)
        .ok_or_else(|| ApiError(StatusCode::NOT_FOUND, format!("no run with id {id:?}")))
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// One run as the runs page lists it.
#[derive(Serialize)]
pub struct RunSummary {
    run_id: String,
    state: RunState,
    error: String,
    completed_iterations: u64,
    total_iterations: u64,
    created_unix_ms: u64,
    /// Sequence number of the next event (the history's length).
    next_sequence: u64,
    train_conditions: usize,
    test_conditions: usize,
    /// Means over conditions of the latest iteration's costs.
    cost_q: Option<f64>,
    cost_policy: Option<f64>,
    cost_policy_test: Option<f64>,
    /// The verdict's one line and whether the policy solves the task, once published.
    verdict: Option<String>,
    solved: Option<bool>,
}

impl RunSummary {
    fn of(run: &RunHandle) -> Self {
        let g = run.glance();
        let last = g.last_iteration.as_ref();
        Self {
            run_id: run.id.clone(),
            state: g.state,
            error: g.error,
            completed_iterations: g.completed_iterations,
            total_iterations: run.config.cgps.iterations,
            created_unix_ms: run.created_unix_ms,
            next_sequence: g.next_sequence,
            train_conditions: run.config.task.train.len(),
            test_conditions: run.config.task.test.len(),
            cost_q: last.and_then(|r| mean(&r.cost_q)),
            cost_policy: last.and_then(|r| mean(&r.cost_policy)),
            cost_policy_test: last.and_then(|r| mean(&r.cost_policy_test)),
            verdict: g.verdict.as_ref().map(|v| v.summary()),
            solved: g.verdict.as_ref().map(|v| v.solved()),
        }
    }
}

/// `GET /api/runs`: every run, newest first.
#[tracing::instrument(skip_all)]
pub async fn runs(State(dashboard): State<Dashboard>) -> Json<Vec<RunSummary>> {
    Json(dashboard.runs.list().iter().map(|r| RunSummary::of(r)).collect())
}

/// One run with its resolved config.
#[derive(Serialize)]
pub struct RunDetail {
    #[serde(flatten)]
    summary: RunSummary,
    config_toml: String,
}

/// `GET /api/runs/{id}`.
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn run(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
) -> Result<Json<RunDetail>, ApiError> {
    let run = find(&dashboard, &id)?;
    Ok(Json(RunDetail { summary: RunSummary::of(&run), config_toml: run.config_toml.clone() }))
}

/// `GET /api/runs/{id}/jobs`: the current iteration's jobs.
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn jobs(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
) -> Result<Json<JobsSnapshot>, ApiError> {
    Ok(Json(find(&dashboard, &id)?.jobs.snapshot()))
}

/// `POST /api/runs/{id}/cancel`: as `CancelRun`, answers with the run once it has stopped
/// (or after the same wait).
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn cancel(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
) -> Result<Json<RunSummary>, ApiError> {
    let run = find(&dashboard, &id)?;
    tracing::info!(run = %run.id, "cancel requested from the dashboard");
    run.cancel_and_wait(CANCEL_REPLY_WAIT).await;
    Ok(Json(RunSummary::of(&run)))
}

/// The run's latest policy and the completed iterations it comes from; 409 before the first
/// iteration has finished.
pub fn latest_policy(run: &RunHandle) -> Result<(u64, GaussianMlpPolicy), ApiError> {
    run.policy().ok_or_else(|| {
        ApiError(
            StatusCode::CONFLICT,
            format!("run {} has no policy yet (no iteration finished)", run.id),
        )
    })
}

/// `GET /api/runs/{id}/policy`: the latest policy file (the versioned format of
/// docs/policy-format.md), as a download.
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn policy(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let run = find(&dashboard, &id)?;
    let (iteration, policy) = latest_policy(&run)?;
    let name = format!("attachment; filename=\"{}-iter{iteration:03}-policy.json\"", run.id);
    Ok((
        [
            (header::CONTENT_TYPE, "application/json".to_string()),
            (header::CONTENT_DISPOSITION, name),
        ],
        policy.to_bytes(),
    )
        .into_response())
}

/// What the page needs to know of the session.
#[derive(Serialize)]
pub struct Session {
    /// Whether this coordinator asks for a token (the page then offers to sign out).
    token_required: bool,
}

/// `GET /api/session` (reached only with the token, when one is set).
#[tracing::instrument(skip_all)]
pub async fn session(State(dashboard): State<Dashboard>) -> Json<Session> {
    Json(Session { token_required: dashboard.auth.required() })
}

/// `GET /api/workers`: the registered workers.
#[tracing::instrument(skip_all)]
pub async fn workers(State(dashboard): State<Dashboard>) -> Json<Vec<WorkerView>> {
    Json(dashboard.pool.views())
}

/// `GET /metrics`: Prometheus text, open like a scrape endpoint (docs/service.md, Security).
#[tracing::instrument(skip_all)]
pub async fn metrics(State(dashboard): State<Dashboard>) -> Response {
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")],
        dashboard.metrics.render(),
    )
        .into_response()
}
