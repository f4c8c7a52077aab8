//! The signal as an HTTP body: the follower that feeds a `series` encoder from the store chunk by
//! chunk, and the writer of the one-document JSON form.
//!
//! A stream holds one chunk at a time (plus a bounded channel of encoded bytes), whatever the signal's length.

use super::error::ApiError;
use crate::problem::Problem;
use crate::series::{Encoder, Selection, StreamEnd, json_document_channel, json_document_head, json_document_tail};
use crate::store::{ChunkRead, JobId, SeriesEnd, Store, StoreError};
use axum::body::{Body, Bytes};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;

/// Encoded pieces in flight per stream: bounds a slow client's memory to a few chunks.
const IN_FLIGHT: usize = 4;

type Sender = mpsc::Sender<Result<Bytes, std::io::Error>>;

/// A streaming body fed by a task: the task stops when the client goes away.
pub fn channel_body() -> (Sender, Body) {
    let (tx, rx) = mpsc::channel(IN_FLIGHT);
    (tx, Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx)))
}

async fn send(tx: &Sender, bytes: impl Into<Bytes>) -> bool {
    let bytes = bytes.into();
    bytes.is_empty() || tx.send(Ok(bytes)).await.is_ok()
}

fn gone_problem(id: JobId, e: &StoreError) -> Problem {
    ApiError::from(e.clone()).problem_for(id)
}

impl ApiError {
    fn problem_for(&self, id: JobId) -> Problem {
        Problem { instance: Some(format!("/v1/simulations/{id}")), ..self.problem() }
    }
}

/// Follows a job's signal from its first chunk, through every chunk as it is produced, to its end.
///
/// Chunks are read from the job's current attempt. A job rescued mid-stream runs again from its start
/// and produces the same chunks (same request, seed and chunk size), so the stream waits for the new
/// attempt to reach the next chunk it has not sent and goes on from there: nothing is repeated or lost.
///
/// While it waits, the stream is never silent for longer than `keepalive`: the encoder's
/// keep-alive line (NDJSON's `progress`) goes out once that long has passed since the last bytes.
pub async fn follow(
    store: Arc<dyn Store>,
    id: JobId,
    selection: Selection,
    mut encoder: Box<dyn Encoder>,
    tx: Sender,
    mut closing: tokio::sync::watch::Receiver<bool>,
    keepalive: Duration,
) {
    if !send(&tx, encoder.header()).await {
        return;
    }
    // Measured from the last bytes sent, not from the last wake-up: progress notifications can
    // wake the loop often without a chunk to send.
    let mut last_sent = Instant::now();
    let mut changes = store.hub().watch(id);
    let mut index = 0u64;
    let mut sent = 0u64;
    loop {
        changes.mark_seen();
        let how = match store.read_chunk(id, index).await {
            Ok(ChunkRead::Chunk(chunk)) => {
                index += 1;
                if chunk.start_sample >= selection.end && selection.end < selection.total {
                    StreamEnd::Complete { status: status_word(&*store, id).await }
                } else {
                    if let Some((first, columns)) = selection.cut(&chunk) {
                        sent += columns.first().map_or(0, |c| c.len() as u64);
                        let bytes = encoder.chunk(first, &columns);
                        drop(columns);
                        drop(chunk);
                        if !send(&tx, bytes).await {
                            return;
                        }
                        last_sent = Instant::now();
                    }
                    // A window that ends before the signal does is complete now; otherwise the job's end says how it ended.
                    if sent >= selection.end - selection.first && selection.end < selection.total {
                        StreamEnd::Complete { status: status_word(&*store, id).await }
                    } else {
                        continue;
                    }
                }
            }
            Ok(ChunkRead::Pending) => {
                // A notification, or the poll interval: either way read again (a deleted job then says so).
                // Once this instance has drained, the job finishes elsewhere: say so rather than wait.
                if !*closing.borrow_and_update() {
                    tokio::select! {
                        () = changes.changed() => continue,
                        _ = closing.changed() => {}
                        () = tokio::time::sleep_until(last_sent + keepalive) => {
                            let (status, progress) = match store.get(id).await {
                                Ok(r) => (r.status.as_str(), r.progress),
                                // The next read says what became of it.
                                Err(_) => continue,
                            };
                            if let Some(line) = encoder.keep_alive(sent, status, progress)
                                && !send(&tx, line).await
                            {
                                return;
                            }
                            last_sent = Instant::now();
                            continue;
                        }
                    }
                }
                StreamEnd::Failed(Box::new(ApiError::StreamInterrupted { retry_after_s: 1 }.problem_for(id)))
            }
            Ok(ChunkRead::Ended(end)) => match end {
                SeriesEnd::Complete { .. } => StreamEnd::Complete { status: "succeeded" },
                SeriesEnd::Cancelled { .. } => StreamEnd::Cancelled,
                SeriesEnd::Failed { failure, .. } => StreamEnd::Failed(Box::new(Problem {
                    instance: Some(format!("/v1/simulations/{id}")),
                    ..Problem::from_failure(&failure)
                })),
            },
            Err(e) => StreamEnd::Failed(Box::new(gone_problem(id, &e))),
        };
        let _ = send(&tx, encoder.end(sent, &how)).await;
        return;
    }
}

async fn status_word(store: &dyn Store, id: JobId) -> &'static str {
    store.get(id).await.map_or("gone", |r| r.status.as_str())
}

/// The whole selection of a finished job as one JSON document, written column by column.
pub async fn write_json_document(
    store: Arc<dyn Store>,
    id: JobId,
    selection: Selection,
    status: &'static str,
    tx: Sender,
) {
    let s = &selection;
    let head = json_document_head(s, status);
    if !send(&tx, head).await {
        return;
    }
    let mut count = 0u64;
    for (k, (&channel, name)) in s.channels.iter().zip(&s.names).enumerate() {
        let one = Selection { channels: vec![channel], ..s.clone() };
        if !send(&tx, json_document_channel(k, name)).await {
            return;
        }
        let mut index = 0u64;
        let mut first_value = true;
        count = 0;
        while let Ok(ChunkRead::Chunk(chunk)) = store.read_chunk(id, index).await {
            index += 1;
            let Some((_, columns)) = one.cut(&chunk) else { continue };
            let mut out = Vec::with_capacity(columns[0].len() * 12);
            for v in columns[0] {
                if !first_value {
                    out.push(b',');
                }
                first_value = false;
                let _ = serde_json::to_writer(&mut out, v);
            }
            count += columns[0].len() as u64;
            drop(columns);
            if !send(&tx, out).await {
                return;
            }
        }
        if !send(&tx, "]").await {
            return;
        }
    }
    let _ = send(&tx, json_document_tail(count)).await;
}

/// Documents the NDJSON body of `GET /v1/simulations/{id}/series` in `doc`: each line is one of
/// `header` (`HeaderLine`), `chunk` (`ChunkLine`), `progress` (`ProgressLine`), `end` (`EndLine`), or `error` (a `Problem`
/// whose type URI is under `problem_type`, with the `samples` sent before the failure), told
/// apart by `type`. The schema describes one line, as the event stream's describes one event.
pub fn document_lines(doc: &mut utoipa::openapi::OpenApi) {
    let line = |kind: &str, schema: &str, what: &str| {
        serde_json::json!({
            "description": what,
            "allOf": [
                {"$ref": format!("#/components/schemas/{schema}")},
                {"type": "object", "required": ["type"], "properties": {"type": {"type": "string", "enum": [kind]}}},
            ],
        })
    };
    let error = serde_json::json!({
        "description": "The job failed or vanished: a problem document; the stream ends",
        "allOf": [
            {"$ref": "#/components/schemas/Problem"},
            {
                "type": "object",
                "required": ["type", "problem_type", "samples"],
                "properties": {
                    "type": {"type": "string", "enum": ["error"]},
                    "problem_type": {"type": "string", "description": "The problem's type URI"},
                    "samples": {"type": "integer", "minimum": 0, "description": "Samples per channel sent before it"},
                },
            },
        ],
    });
    let lines = serde_json::json!({
        "description": "One line of the NDJSON body (every line is one JSON document)",
        "oneOf": [
            line("header", "HeaderLine", "The first line: channels, units, sample rate, samples expected"),
            line("chunk", "ChunkLine", "A chunk of the signal, one array per channel"),
            line("progress", "ProgressLine", "A keep-alive while a live stream has no new chunk (at least every server.stream_keepalive_s)"),
            line("end", "EndLine", "The last line of a stream not cut short by a failure"),
            error,
        ],
    });
    super::set_get_response_schema(doc, "/v1/simulations/{id}/series", "application/x-ndjson", lines);
}
