//! `GET /api/runs/{id}/events?from=N`: a run's events as Server-Sent Events, from sequence N
//! (or from one past the `Last-Event-ID` a reconnecting browser sends), history first, then
//! each event as it is published; an `end` event closes a run that has ended. Each message's
//! id is the event's sequence and its data the event as JSON (the checkpoint's form).

use std::convert::Infallible;

use axum::extract::{Path, Query, State};
use axum::http::HeaderMap;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::stream::{self, Stream, StreamExt};
use serde::Deserialize;

use super::Dashboard;
use super::api::{ApiError, find};

/// The query: where the history starts.
#[derive(Deserialize)]
pub struct From {
    #[serde(default)]
    from: u64,
}

/// The stream.
#[tracing::instrument(skip_all, fields(run = %id))]
pub async fn events(
    State(dashboard): State<Dashboard>,
    Path(id): Path<String>,
    Query(query): Query<From>,
    headers: HeaderMap,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let run = find(&dashboard, &id)?;
    let resumed = headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        .map(|last| last + 1);
    let from = resumed.unwrap_or(query.from);
    let events = run.follow(from).map(|e| {
        // An event is plain numbers and text, so this cannot fail today; if a future field
        // could not be written, the page is told which event and why rather than given a gap.
        let data = serde_json::to_string(&e).unwrap_or_else(|err| {
            serde_json::json!({"sequence": e.sequence, "error": err.to_string()}).to_string()
        });
        Ok(Event::default().id(e.sequence.to_string()).event("run").data(data))
    });
    let end = stream::once(async { Ok(Event::default().event("end").data("")) });
    Ok(Sse::new(events.chain(end)).keep_alive(KeepAlive::default()))
}
