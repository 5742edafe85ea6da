//! `GET /api/runs/{id}/robot`: the latest policy's mean rollout from every condition, as the
//! filmstrip still and the animation `cgps render` writes (`cgps_sim::render::render_policy`).
//! A render simulates every condition, so it is made on the blocking pool once per policy
//! and kept until the run has a newer one.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use bytes::Bytes;
use cgps_core::{Problem, Split};
use cgps_sim::Task;
use cgps_sim::render::render_policy;
use serde::Serialize;
use tokio::sync::Mutex;

use super::Dashboard;
use super::api::{ApiError, find, latest_policy};

/// One split's renders.
#[derive(Serialize)]
pub struct SplitSvg {
    /// "train" or "test".
    split: &'static str,
    /// The filmstrip still.
    still: String,
    /// The animation (SMIL; the page drives its clock with a slider).
    animated: String,
}

/// The renders of the policy after `iteration` completed iterations.
#[derive(Serialize)]
pub struct Renders {
    iteration: u64,
    /// The task's time step, s (state t shows at t × dt in the animation).
    dt: f64,
    /// States per rollout.
    horizon: usize,
    splits: Vec<SplitSvg>,
}

struct Entry {
    task: Arc<Task>,
    /// The iteration of the kept renders and their JSON.
    latest: Option<(u64, Bytes)>,
}

/// Each run's built task and latest renders.
#[derive(Default)]
pub struct RobotCache {
    // A tokio mutex, held while a render is made, so that two page loads render a policy
    // once between them.
    runs: Mutex<HashMap<String, Entry>>,
}

fn internal(e: impl std::fmt::Display) -> ApiError {
    ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
}

/// The renders (made now if the run's policy is newer than the kept ones).
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn robot(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let run = find(&dashboard, &id)?;
    let (iteration, policy) = latest_policy(&run)?;
    let mut runs = dashboard.robot.runs.lock().await;
    if let Some((kept, body)) = runs.get(&run.id).and_then(|e| e.latest.clone())
        && kept == iteration
    {
        return Ok(json(body));
    }
    let task = match runs.get(&run.id) {
        Some(e) => e.task.clone(),
        None => {
            let spec = run.config.task.clone();
            let task = tokio::task::spawn_blocking(move || spec.build())
                .await
                .map_err(internal)?
                .map_err(|e| internal(format!("building the task: {e}")))?;
            Arc::new(task)
        }
    };
    let t = task.clone();
    let splits = tokio::task::spawn_blocking(move || render_policy(&t, &policy))
        .await
        .map_err(internal)?
        .map_err(|e| internal(format!("render: {e}")))?;
    let renders = Renders {
        iteration,
        dt: task.dt(),
        horizon: Problem::horizon(task.as_ref()),
        splits: splits
            .into_iter()
            .map(|r| SplitSvg {
                split: match r.split {
                    Split::Train => "train",
                    Split::Test => "test",
                },
                still: r.still,
                animated: r.animated,
            })
            .collect(),
    };
    let body = Bytes::from(serde_json::to_vec(&renders).map_err(internal)?);
    runs.insert(run.id.clone(), Entry { task, latest: Some((iteration, body.clone())) });
    Ok(json(body))
}

fn json(body: Bytes) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}
