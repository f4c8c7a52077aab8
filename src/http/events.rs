//! Server-Sent Events of a job: `progress`, `chunk`, `done`, `error`, each with an `id` for resumption.
//!
//! Ids count chunks: chunk `index` has id `index + 1`; `progress` carries the id of the last chunk
//! sent and `done`/`error` the chunk count + 1. Reconnecting with `Last-Event-ID: n` resumes after
//! chunk n - 1, so no chunk event is lost or repeated. An id the stream cannot have sent yet (beyond the
//! chunks stored now, or beyond `done`) is refused up front, so `done` never reports chunks that do not exist.

use super::problem::Problem;
use crate::store::{ChunkRead, JobId, JobStatus, SeriesEnd, Store, StoreError};
use axum::response::sse::Event;
use serde_json::json;
use std::convert::Infallible;
use std::sync::Arc;
use tokio::sync::mpsc;

type Sender = mpsc::Sender<Result<Event, Infallible>>;

/// Chunks the store holds for job `id` now, found by galloping and bisection so no chunk is copied.
pub fn chunk_count(store: &dyn Store, id: JobId) -> Result<u64, StoreError> {
    let exists = |index: u64| -> Result<bool, StoreError> { Ok(matches!(store.read(id, index)?, ChunkRead::Chunk(_))) };
    if !exists(0)? {
        return Ok(0);
    }
    // Invariant: chunk `low` exists and chunk `high` does not (no store holds u64::MAX chunks).
    let (mut low, mut high) = (0u64, 1u64);
    while exists(high)? {
        low = high;
        high = high.saturating_mul(2);
    }
    while high - low > 1 {
        let mid = low + (high - low) / 2;
        if exists(mid)? {
            low = mid;
        } else {
            high = mid;
        }
    }
    Ok(high)
}

/// The largest event id the events stream of job `id` can have sent by now: the last chunk's, or `done`'s
/// (chunk count + 1) once the job ended.
pub fn last_possible_event_id(store: &dyn Store, id: JobId) -> Result<u64, StoreError> {
    let chunks = chunk_count(store, id)?;
    let ended = matches!(store.read(id, chunks)?, ChunkRead::Ended(_)) && store.get(id)?.status.is_terminal();
    Ok(if ended { chunks + 1 } else { chunks })
}

/// Streams the events of job `id` into `tx`, starting after event id `last_event_id`.
pub async fn follow_events(store: Arc<dyn Store>, id: JobId, last_event_id: u64, tx: Sender) {
    let mut changes = match store.watch(id) {
        Ok(rx) => rx,
        Err(e) => {
            let problem = super::error::ApiError::from(e).problem();
            let _ = tx.send(Ok(error_event(&problem, last_event_id + 1))).await;
            return;
        }
    };
    let mut next_chunk = last_event_id;
    let mut last_progress: Option<(JobStatus, u64)> = None;
    loop {
        changes.borrow_and_update();
        let record = match store.get(id) {
            Ok(r) => r,
            Err(e) => {
                let problem = super::error::ApiError::from(e).problem();
                let _ = tx.send(Ok(error_event(&problem, next_chunk + 1))).await;
                return;
            }
        };
        // Every chunk available now, then the job's progress, then (if it ended) the last event.
        let end = loop {
            match store.read(id, next_chunk) {
                Ok(ChunkRead::Chunk(chunk)) => {
                    let data =
                        json!({"index": chunk.index, "start_sample": chunk.start_sample, "samples": chunk.len()});
                    let event =
                        Event::default().event("chunk").id((chunk.index + 1).to_string()).data(data.to_string());
                    drop(chunk);
                    if tx.send(Ok(event)).await.is_err() {
                        return;
                    }
                    next_chunk += 1;
                }
                Ok(ChunkRead::Pending) => break None,
                Ok(ChunkRead::Ended(end)) => break Some(end),
                Err(_) => break None,
            }
        };
        let progress_key = (record.status, (record.progress * 1e4).round() as u64);
        if last_progress != Some(progress_key) {
            last_progress = Some(progress_key);
            let data = json!({"status": record.status, "progress": record.progress, "eta_s": record.eta_s});
            let event = Event::default().event("progress").id(next_chunk.to_string()).data(data.to_string());
            if tx.send(Ok(event)).await.is_err() {
                return;
            }
        }
        if let Some(end) = end {
            // The record turns terminal just after the signal closes: wait for it so `done` says how it ended.
            if !record.status.is_terminal() {
                if changes.changed().await.is_err() {
                    return;
                }
                continue;
            }
            // `next_chunk` overshoots the count when the client resumed after `done`; count what is stored.
            let chunks = match chunk_count(store.as_ref(), id) {
                Ok(n) => n,
                Err(e) => {
                    let _ = tx.send(Ok(error_event(&super::error::ApiError::from(e).problem(), next_chunk))).await;
                    return;
                }
            };
            let id_text = (chunks + 1).to_string();
            let event = match end {
                SeriesEnd::Failed { failure, samples } => {
                    let problem =
                        Problem { instance: Some(format!("/v1/simulations/{id}")), ..Problem::from_failure(&failure) };
                    let mut data = serde_json::to_value(&problem).unwrap_or_default();
                    if let Some(map) = data.as_object_mut() {
                        map.insert("samples".into(), samples.into());
                    }
                    Event::default().event("error").id(id_text).data(data.to_string())
                }
                SeriesEnd::Complete { samples } | SeriesEnd::Cancelled { samples } => Event::default()
                    .event("done")
                    .id(id_text)
                    .data(json!({"status": record.status, "samples": samples, "chunks": chunks}).to_string()),
            };
            let _ = tx.send(Ok(event)).await;
            return;
        }
        if changes.changed().await.is_err() {
            let problem = match store.get(id) {
                Err(e) => super::error::ApiError::from(e).problem(),
                Ok(_) => continue,
            };
            let _ = tx.send(Ok(error_event(&problem, next_chunk + 1))).await;
            return;
        }
    }
}

fn error_event(problem: &Problem, id: u64) -> Event {
    Event::default().event("error").id(id.to_string()).data(serde_json::to_string(problem).unwrap_or_default())
}
