//! Server-Sent Events of a job: `progress`, `chunk`, `done`, `error`, each with an `id` for resumption.
//!
//! Ids count chunks: chunk `index` has id `index + 1`; `progress` carries the id of the last chunk
//! sent and `done`/`error` the chunk count + 1. Reconnecting with `Last-Event-ID: n` resumes after
//! chunk n - 1, so no chunk event is lost or repeated. An id the stream cannot have sent yet (beyond the
//! chunks stored now, or beyond `done`) is refused up front, so `done` never reports chunks that do not exist.
//! `progress` also carries the job's `attempt`: a job rescued mid-stream starts again from its first chunk
//! (the same chunks), and the stream goes on with the chunk after the last one it sent once it exists.

use super::problem::Problem;
use crate::store::{ChunkRead, JobId, JobStatus, SeriesEnd, Store, StoreError};
use axum::response::sse::Event;
use serde_json::json;
use std::convert::Infallible;
use std::sync::Arc;
use tokio::sync::mpsc;

type Sender = mpsc::Sender<Result<Event, Infallible>>;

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
        let progress_key = (record.status, (record.progress * 1e4).round() as u64, record.attempt);
        if last_progress != Some(progress_key) {
            last_progress = Some(progress_key);
            let data = json!({"status": record.status, "progress": record.progress, "eta_s": record.eta_s,
                "attempt": record.attempt});
            let event = Event::default().event("progress").id(next_chunk.to_string()).data(data.to_string());
            if tx.send(Ok(event)).await.is_err() {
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
    Event::default().event("error").id(id.to_string()).data(serde_json::to_string(problem).unwrap_or_default())
}
