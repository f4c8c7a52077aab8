//! Server-Sent Events of a job: `progress`, `chunk`, `done`, `error`, each with an `id` for resumption.
//!
//! Ids count chunks: chunk `index` has id `index + 1`; `progress` carries the id of the last chunk
//! sent and `done`/`error` the chunk count + 1. Reconnecting with `Last-Event-ID: n` resumes after
//! chunk n - 1, so no chunk event is lost or repeated. An id the stream cannot have sent yet (beyond the
//! chunks stored now, or beyond `done`) is refused up front, so `done` never reports chunks that do not exist.
//! `progress` also carries the job's `attempt`: a job rescued mid-stream starts again from its first chunk
//! (the same chunks), and the stream goes on with the chunk after the last one it sent once it exists.

use crate::problem::Problem;
use crate::store::{ChunkRead, JobId, JobStatus, SeriesEnd, Store, StoreError};
use axum::response::sse::Event;
use serde::Serialize;
use std::convert::Infallible;
use std::sync::Arc;
use tokio::sync::mpsc;

type Sender = mpsc::Sender<Result<Event, Infallible>>;

/// The data of a `chunk` event: a chunk of the signal is stored (fetch it from `/series`).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ChunkEvent {
    /// The chunk's index, from 0 (its event id is index + 1).
    pub index: u64,
    /// Its first sample (from the start of the output).
    pub start_sample: u64,
    /// Samples per channel in it.
    pub samples: usize,
}

/// The data of a `progress` event: the job's status and progress changed.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ProgressEvent {
    /// The job's status.
    pub status: JobStatus,
    /// Fraction done, 0 to 1.
    pub progress: f64,
    /// Estimated seconds to completion, once running.
    pub eta_s: Option<f64>,
    /// The attempt running (from 1; a job rescued from a lost instance starts again).
    pub attempt: u32,
}

/// The data of a `done` event: the stream's end for a job that succeeded or was cancelled.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct DoneEvent {
    /// The job's final status.
    pub status: JobStatus,
    /// Samples per channel the signal holds.
    pub samples: u64,
    /// Chunks the signal holds.
    pub chunks: u64,
}

/// The data of an `error` event: the job failed (or vanished), as a problem document.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ErrorEvent {
    /// What went wrong.
    #[serde(flatten)]
    pub problem: Problem,
    /// Samples per channel stored before the failure, when the job failed while running.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples: Option<u64>,
}

/// An event named `name` with `id` and `data` as JSON.
fn event(name: &str, id: u64, data: &impl Serialize) -> Event {
    Event::default().event(name).id(id.to_string()).data(serde_json::to_string(data).unwrap_or_default())
}

/// The largest event id the events stream of job `id` can have sent by now: the last chunk's, or `done`'s
/// (chunk count + 1) once the job ended.
pub async fn last_possible_event_id(store: &dyn Store, id: JobId) -> Result<u64, StoreError> {
    let chunks = store.chunk_count(id).await?;
    let ended =
        matches!(store.read_chunk(id, chunks).await?, ChunkRead::Ended(_)) && store.get(id).await?.status.is_terminal();
    Ok(if ended { chunks + 1 } else { chunks })
}

/// Streams the events of job `id` into `tx`, starting after event id `last_event_id`.
///
/// Once this instance has drained (`closing` turns true) the stream of an unfinished job just closes: an
/// `EventSource` reconnects with `Last-Event-ID`, to another instance behind the same address.
pub async fn follow_events(
    store: Arc<dyn Store>,
    id: JobId,
    last_event_id: u64,
    tx: Sender,
    mut closing: tokio::sync::watch::Receiver<bool>,
) {
    let mut changes = store.hub().watch(id);
    let mut next_chunk = last_event_id;
    let mut last_progress: Option<(JobStatus, u64, u32)> = None;
    loop {
        changes.mark_seen();
        let record = match store.get(id).await {
            Ok(r) => r,
            Err(e) => {
                let problem = super::error::ApiError::from(e).problem();
                let _ = tx.send(Ok(error_event(&problem, next_chunk + 1))).await;
                return;
            }
        };
        // Every chunk available now, then the job's progress, then (if it ended) the last event.
        let end = loop {
            match store.read_chunk(id, next_chunk).await {
                Ok(ChunkRead::Chunk(chunk)) => {
                    let data =
                        ChunkEvent { index: chunk.index, start_sample: chunk.start_sample, samples: chunk.len() };
                    drop(chunk);
                    if tx.send(Ok(event("chunk", data.index + 1, &data))).await.is_err() {
                        return;
                    }
                    next_chunk += 1;
                }
                Ok(ChunkRead::Pending) => break None,
                Ok(ChunkRead::Ended(end)) => break Some(end),
                Err(_) => break None,
            }
        };
        let progress_key = (record.status, (record.progress * 1e4).round() as u64, record.attempt);
        if last_progress != Some(progress_key) {
            last_progress = Some(progress_key);
            let data = ProgressEvent {
                status: record.status,
                progress: record.progress,
                eta_s: record.eta_s,
                attempt: record.attempt,
            };
            if tx.send(Ok(event("progress", next_chunk, &data))).await.is_err() {
                return;
            }
        }
        if let Some(end) = end {
            // The record turns terminal with the signal's end in one commit; a record read just before it
            // is not terminal yet: read again.
            if !record.status.is_terminal() {
                tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                continue;
            }
            // `next_chunk` overshoots the count when the client resumed after `done`; count what is stored.
            let chunks = match store.chunk_count(id).await {
                Ok(n) => n,
                Err(e) => {
                    let _ = tx.send(Ok(error_event(&super::error::ApiError::from(e).problem(), next_chunk))).await;
                    return;
                }
            };
            let last = match end {
                SeriesEnd::Failed { failure, samples } => {
                    let problem =
                        Problem { instance: Some(format!("/v1/simulations/{id}")), ..Problem::from_failure(&failure) };
                    event("error", chunks + 1, &ErrorEvent { problem, samples: Some(samples) })
                }
                SeriesEnd::Complete { samples } | SeriesEnd::Cancelled { samples } => {
                    event("done", chunks + 1, &DoneEvent { status: record.status, samples, chunks })
                }
            };
            let _ = tx.send(Ok(last)).await;
            return;
        }
        if *closing.borrow_and_update() {
            return;
        }
        tokio::select! {
            () = changes.changed() => {}
            _ = closing.changed() => return,
        }
    }
}

fn error_event(problem: &Problem, id: u64) -> Event {
    event("error", id, &ErrorEvent { problem: problem.clone(), samples: None })
}

/// Documents the event stream of `GET /v1/simulations/{id}/events` in `doc`: each event is an object
/// of `event`, `id` and `data` (the way OpenAPI 3.1 tools read `text/event-stream`), whose `data` is a
/// JSON document of the event's own schema (`contentMediaType` + `contentSchema`).
pub fn document_stream(doc: &mut utoipa::openapi::OpenApi) {
    let frame = |name: &str, data: &str, what: &str| {
        serde_json::json!({
            "type": "object",
            "description": what,
            "required": ["event", "id", "data"],
            "properties": {
                "event": {"type": "string", "enum": [name]},
                "id": {"type": "string", "pattern": "^[0-9]+$"},
                "data": {
                    "type": "string",
                    "contentMediaType": "application/json",
                    "contentSchema": {"$ref": format!("#/components/schemas/{data}")},
                },
            },
        })
    };
    let stream = serde_json::json!({"oneOf": [
        frame("chunk", "ChunkEvent", "A chunk is stored; id = index + 1"),
        frame("progress", "ProgressEvent", "The status or progress changed; id = the last chunk's id"),
        frame("done", "DoneEvent", "The job succeeded or was cancelled; id = chunks + 1; the stream ends"),
        frame("error", "ErrorEvent", "The job failed or vanished; id = chunks + 1; the stream ends"),
    ]});
    super::set_get_response_schema(doc, "/v1/simulations/{id}/events", "text/event-stream", stream);
}
