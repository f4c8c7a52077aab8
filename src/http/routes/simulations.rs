//! `/v1/simulations`: create (validate, enqueue), list, status, cancel/delete, series, events.

use crate::auth::Principal;
use crate::http::auth::visible_job;
use crate::http::error::ApiError;
use crate::http::events::{follow_events, last_possible_event_id};
use crate::http::extract::{JsonBody, Params, QueryParams, page, page_expects, parse_job_id};
use crate::http::series_body::{channel_body, follow, write_json_document};
use crate::http::state::AppState;
use crate::http::views::{SimulationList, SimulationStatus};
use crate::jobs::{CancelOutcome, NewJob, SimulationJob, Submitted};
use crate::problem::Problem;
use crate::series::{CsvEncoder, Encoder, NdjsonEncoder, Selection, SeriesFormat, WavEncoder};
use crate::sim::{SimulationRequest, normalize};
use crate::store::{ChunkRead, IdempotencyTag, JobStatus, ListQuery, SeriesEnd};
use crate::validation::FieldError;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use std::time::Duration;
use utoipa::IntoParams;

/// Longest accepted `Idempotency-Key`.
const MAX_IDEMPOTENCY_KEY: usize = 255;

fn idempotency_tag(headers: &HeaderMap, request: &SimulationRequest) -> Result<Option<IdempotencyTag>, ApiError> {
    let Some(value) = headers.get("idempotency-key") else { return Ok(None) };
    let bad = |message: String| ApiError::InvalidParameter(FieldError::new("/Idempotency-Key".into(), message));
    let key = value.to_str().map_err(|_| bad("the Idempotency-Key header must be visible ASCII".into()))?;
    if key.is_empty() || key.len() > MAX_IDEMPOTENCY_KEY {
        return Err(bad(format!(
            "the Idempotency-Key must have 1 to {MAX_IDEMPOTENCY_KEY} characters, got {}",
            key.len()
        )));
    }
    // The parsed request, re-serialized, so formatting and key order do not make two bodies differ.
    let canonical = serde_json::to_vec(request).map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok(Some(IdempotencyTag::new(key, &canonical)))
}

fn accepted(record: &crate::store::JobRecord, replayed: bool) -> Response {
    let status = SimulationStatus::of(record);
    let mut response = (StatusCode::ACCEPTED, Json(status)).into_response();
    let location = format!("/v1/simulations/{}", record.id);
    if let Ok(value) = HeaderValue::from_str(&location) {
        response.headers_mut().insert(header::LOCATION, value);
    }
    if replayed {
        response.headers_mut().insert("idempotent-replayed", HeaderValue::from_static("true"));
    }
    response
}

/// The job of a normalised simulation, submitted by `principal` (no idempotency key, no campaign).
pub(crate) fn simulation_job(
    simulation: crate::sim::Simulation,
    app: &AppState,
    principal: &Principal,
) -> Result<NewJob<SimulationJob>, ApiError> {
    SimulationJob::new_job(simulation, app.config().jobs.chunk_samples, &principal.tenant, principal.job_quota())
        .map_err(|e| ApiError::Internal(e.to_string()))
}

/// Validates a simulation request and queues it.
#[utoipa::path(
    post, path = "/v1/simulations", tag = "simulations",
    request_body(content = SimulationRequest, content_type = "application/json",
        description = "Every field optional; defaults reproduce the paper's first case. Unknown fields are refused."),
    params(("Idempotency-Key" = Option<String>, Header, min_length = 1, max_length = 255, pattern = "^[\\x21-\\x7e]+$",
        description = "Repeating a request with the same key and body returns the same job; another body gets 422. \
            1 to 255 visible ASCII characters")),
    responses(
        (status = 202, description = "Queued (or, with a known Idempotency-Key, the earlier job)", body = SimulationStatus,
            headers(("Location" = String, description = "The job's status URL"))),
        (status = 400, description = "Malformed JSON or a bad Idempotency-Key", body = Problem, content_type = "application/problem+json"),
        (status = 408, description = "The body did not arrive whole within server.body_read_timeout_s", body = Problem, content_type = "application/problem+json"),
        (status = 413, description = "Body (or its declared Content-Length) larger than server.body_limit_bytes", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Content-Type is not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Invalid fields, unknown fields, a limit exceeded, or an Idempotency-Key reused with another body", body = Problem, content_type = "application/problem+json"),
        (status = 429, description = "The shared queue is full (limit_name jobs.queue_capacity), the tenant has as many \
            jobs waiting as its quota allows (auth.quotas.max_queued_jobs) or is over its request rate \
            (auth.quotas.requests_per_s); retry after Retry-After seconds", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds"))),
        (status = 503, description = "Shutting down: running jobs finish, new ones are refused; retry after \
            Retry-After seconds (another instance)", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds"))),
    )
)]
pub async fn create_simulation(
    State(app): State<AppState>,
    principal: Principal,
    headers: HeaderMap,
    body: JsonBody<SimulationRequest>,
) -> Result<Response, ApiError> {
    let retry_after_s = app.config().jobs.retry_after_s;
    // Refused before the solver work of normalising: a draining instance takes no new jobs.
    if app.queue().is_draining() {
        return Err(ApiError::Draining { retry_after_s });
    }
    let request = body.value;
    let tag = idempotency_tag(&headers, &request)?;
    let limits = app.config().limits.simulation_limits();
    // Normalising builds the model and solves its static state: solver work, kept off the reactor.
    let simulation = tokio::task::spawn_blocking(move || normalize(&request, &limits))
        .await
        .map_err(|e| ApiError::Internal(format!("normalisation task failed: {e}")))?
        .map_err(ApiError::refusal)?;
    let mut job = simulation_job(simulation, &app, &principal)?;
    job.idempotency = tag;
    match app.queue().submit(job).await.map_err(|e| ApiError::from_submit(e, retry_after_s))? {
        Submitted::Created(record) => {
            tracing::info!(target: "audit", action = "create", tenant = %principal.tenant, key = principal.key_label(),
                job = %record.id, "simulation created");
            Ok(accepted(&record, false))
        }
        Submitted::Existing(record) => Ok(accepted(&record, true)),
    }
}

/// Query of the listing.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListParams {
    /// Page size, 1..=100 (default 20).
    pub limit: Option<usize>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
    /// Only simulations in this status.
    pub status: Option<JobStatus>,
}

impl QueryParams for ListParams {
    fn expects(name: &str) -> Option<String> {
        page_expects(name)
    }
}

/// Lists simulations, newest first.
#[utoipa::path(
    get, path = "/v1/simulations", tag = "simulations", params(ListParams),
    responses(
        (status = 200, description = "One page, newest first", body = SimulationList),
        (status = 400, description = "An unknown or repeated parameter", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value that does not parse or is out of range (limit outside 1..=100, unknown \
            status, a cursor that is no next_cursor)", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn list_simulations(
    State(app): State<AppState>,
    principal: Principal,
    Params(params): Params<ListParams>,
) -> Result<Json<SimulationList>, ApiError> {
    let (limit, cursor) = page(params.limit, params.cursor.as_deref())?;
    let query = ListQuery { limit, cursor, status: params.status, tenant: principal.tenant_filter() };
    let page = app.store().list(&query).await?;
    Ok(Json(SimulationList {
        items: page.records.iter().map(SimulationStatus::of).collect(),
        next_cursor: page.next_cursor,
    }))
}

/// A simulation's status, progress, normalized request and outcome.
#[utoipa::path(
    get, path = "/v1/simulations/{id}", tag = "simulations",
    params(("id" = uuid::Uuid, Path, description = "Simulation id (UUID)")),
    responses(
        (status = 200, description = "The status", body = SimulationStatus),
        (status = 400, description = "The id is not a UUID", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted or evicted", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_simulation(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
) -> Result<Json<SimulationStatus>, ApiError> {
    let id = parse_job_id(&id)?;
    Ok(Json(SimulationStatus::of(&visible_job(&app, &principal, id).await?)))
}

/// Cancels a queued or running simulation, or deletes a finished one.
#[utoipa::path(
    delete, path = "/v1/simulations/{id}", tag = "simulations",
    params(("id" = uuid::Uuid, Path, description = "Simulation id (UUID)")),
    responses(
        (status = 200, description = "Was queued: now cancelled", body = SimulationStatus),
        (status = 202, description = "Is running: it stops within one step batch", body = SimulationStatus),
        (status = 204, description = "Was finished: deleted (the id answers 410 from now on)"),
        (status = 400, description = "The id is not a UUID", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Already deleted or evicted", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn delete_simulation(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let id = parse_job_id(&id)?;
    visible_job(&app, &principal, id).await?;
    let outcome = app.queue().cancel(id).await?;
    let action = match outcome {
        CancelOutcome::Cancelled(_) | CancelOutcome::Stopping(_) => "cancel",
        CancelOutcome::Deleted => "delete",
    };
    tracing::info!(target: "audit", action, tenant = %principal.tenant, key = principal.key_label(), job = %id,
        "simulation {action}");
    Ok(match outcome {
        CancelOutcome::Cancelled(r) => (StatusCode::OK, Json(SimulationStatus::of(&r))).into_response(),
        CancelOutcome::Stopping(r) => (StatusCode::ACCEPTED, Json(SimulationStatus::of(&r))).into_response(),
        CancelOutcome::Deleted => {
            app.spectra().forget(id);
            StatusCode::NO_CONTENT.into_response()
        }
    })
}

/// Query of the series.
#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SeriesParams {
    /// `ndjson` (default; follows a running job), `csv` (follows too), `json` or `wav` (finished jobs).
    pub format: Option<SeriesFormat>,
    /// Comma-separated channels of the simulation, e.g. `accel_x,accel_y` (default: all, in request order).
    pub channels: Option<String>,
    /// Start of the window (s from the start of the output), default 0.
    pub start_s: Option<f64>,
    /// End of the window (s), default the end of the signal.
    pub end_s: Option<f64>,
}

impl QueryParams for SeriesParams {}

/// The signal, streamed chunk by chunk; while the job runs, NDJSON and CSV follow it live to its end.
#[utoipa::path(
    get, path = "/v1/simulations/{id}/series", tag = "simulations",
    params(("id" = uuid::Uuid, Path, description = "Simulation id (UUID)"), SeriesParams),
    responses(
        (status = 200, description = "The signal. NDJSON: a `header` line, `chunk` lines (`samples` keyed by channel, \
            in the channel's unit), then an `end` line with the sample count, or an `error` line (a problem) if the job \
            failed. CSV: `t_s,<channels>` and one row per sample; an abnormal end is a last `# ...` line. JSON: one \
            document with an array per channel. WAV: 32-bit float, one WAV channel per signal channel, values in the \
            channel's unit.",
            content(
                (String = "application/x-ndjson"),
                (String = "text/csv"),
                (crate::series::SeriesDocument = "application/json"),
                (Vec<u8> = "audio/wav"),
            )),
        (status = 400, description = "The id is not a UUID, or a parameter is unknown or repeated", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "`json` or `wav` asked of a job that has not finished", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted or evicted", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value that does not parse (e.g. unknown format), unknown channel, window outside \
            the signal, or a sample rate WAV cannot carry", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_series(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(params): Params<SeriesParams>,
) -> Result<Response, ApiError> {
    let id = parse_job_id(&id)?;
    let record = visible_job(&app, &principal, id).await?;
    let format = params.format.unwrap_or_default();
    let selection = Selection::of(&record, params.channels.as_deref(), params.start_s, params.end_s)
        .map_err(ApiError::Validation)?;
    let store = app.store().clone();
    if !format.follows_live() && !record.status.is_terminal() {
        return Err(ApiError::JobConflict {
            id,
            status: record.status,
            why: format!("format={format:?} needs a finished simulation; ndjson and csv follow a running one")
                .to_lowercase(),
        });
    }
    let (tx, body) = channel_body();
    match format {
        SeriesFormat::Ndjson | SeriesFormat::Csv => {
            let encoder: Box<dyn Encoder> = if format == SeriesFormat::Ndjson {
                Box::new(NdjsonEncoder::new(selection.clone()))
            } else {
                Box::new(CsvEncoder::new(selection.clone()))
            };
            tokio::spawn(follow(store, id, selection, encoder, tx, app.closing(), stream_keepalive(&app)));
        }
        SeriesFormat::Json => {
            tokio::spawn(write_json_document(store, id, selection, record.status.as_str(), tx));
        }
        SeriesFormat::Wav => {
            let produced = match app.store().read_chunk(id, u64::MAX).await? {
                ChunkRead::Ended(
                    SeriesEnd::Complete { samples }
                    | SeriesEnd::Cancelled { samples }
                    | SeriesEnd::Failed { samples, .. },
                ) => samples,
                _ => 0,
            };
            let frames = selection.end.min(produced).saturating_sub(selection.first);
            let fs = selection.sample_rate_hz;
            let rate = fs.round();
            if (fs - rate).abs() > 1e-9 || rate > f64::from(u32::MAX) {
                return Err(ApiError::Validation(vec![FieldError::new(
                    "/format".into(),
                    format!("WAV needs an integer sample rate; this signal is at {fs} Hz"),
                )]));
            }
            let encoder = WavEncoder::new(selection.channels.len(), frames, rate as u32).ok_or_else(|| {
                ApiError::Validation(vec![FieldError::new(
                    "/format".into(),
                    "the selection is larger than a WAV file can hold (4 GiB); narrow start_s/end_s".into(),
                )])
            })?;
            tokio::spawn(follow(store, id, selection, Box::new(encoder), tx, app.closing(), stream_keepalive(&app)));
        }
    }
    let mut response = Response::new(body);
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(format.media_type()));
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if format == SeriesFormat::Wav
        && let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{id}.wav\""))
    {
        response.headers_mut().insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(response)
}

/// Query of the event stream: it takes none, but an unknown parameter is refused rather than ignored.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventsParams {}

impl QueryParams for EventsParams {}

/// Server-Sent Events of a simulation: `progress`, `chunk`, then `done` or `error`.
#[utoipa::path(
    get, path = "/v1/simulations/{id}/events", tag = "simulations",
    params(
        ("id" = uuid::Uuid, Path, description = "Simulation id (UUID)"),
        ("Last-Event-ID" = Option<String>, Header, pattern = "^[0-9]{1,19}$", description = "Resume after this event id: an integer the \
            stream sent (at most the last chunk's id, or the `done`/`error` id once the job ended)"),
    ),
    responses(
        (status = 200, description = "An event stream. `chunk` (id = index + 1): {index, start_sample, samples}; \
            `progress`: {status, progress, eta_s}; `done`: {status, samples, chunks}; `error`: a problem document. \
            Keep-alive comments every server.stream_keepalive_s (default 5 s, at most 10).", content_type = "text/event-stream", body = String),
        (status = 400, description = "The id or Last-Event-ID does not parse, Last-Event-ID is beyond what the \
            stream can have sent, or a query parameter was given (the stream takes none)", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such simulation", body = Problem, content_type = "application/problem+json"),
        (status = 410, description = "Deleted or evicted", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn get_events(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
    Params(EventsParams {}): Params<EventsParams>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let id = parse_job_id(&id)?;
    visible_job(&app, &principal, id).await?;
    let bad_id = |message: String| ApiError::InvalidParameter(FieldError::new("/Last-Event-ID".into(), message));
    let last = match headers.get("last-event-id") {
        None => 0,
        Some(v) => v
            .to_str()
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
            .ok_or_else(|| bad_id("Last-Event-ID must be an event id this stream sent (an integer)".into()))?,
    };
    // Ids only grow while the job runs, so a bound read now holds for the whole stream.
    let possible = last_possible_event_id(app.store().as_ref(), id).await?;
    if last > possible {
        return Err(bad_id(format!(
            "Last-Event-ID must be an event id this stream sent: {last} is beyond the last one it can have sent \
             ({possible})"
        )));
    }
    let (tx, rx) = tokio::sync::mpsc::channel(16);
    tokio::spawn(follow_events(app.store().clone(), id, last, tx, app.closing()));
    let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
    Ok(Sse::new(stream).keep_alive(KeepAlive::new().interval(stream_keepalive(&app))).into_response())
}

/// The longest silence of a live stream (`server.stream_keepalive_s`).
fn stream_keepalive(app: &AppState) -> Duration {
    Duration::from_secs_f64(app.config().server.stream_keepalive_s)
}
