//! Cross-cutting layers: every error becomes a problem document with `instance` and the request id;
//! every response is counted by route template and status.

use super::error::{ApiError, problem_value_response};
use super::state::AppState;
use crate::problem::{PROBLEM_JSON, Problem};
use axum::body::{Body, to_bytes};
use axum::extract::{MatchedPath, Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde_json::{Map, Value};

/// Largest problem body the finisher re-reads (ours are a few hundred bytes).
const PROBLEM_BODY_LIMIT: usize = 1 << 20;

/// Route-level layer: copies the matched route template into the response so the outer layers can label it.
pub async fn expose_matched_path(request: Request, next: Next) -> Response {
    let matched = request.extensions().get::<MatchedPath>().cloned();
    let mut response = next.run(request).await;
    if let Some(m) = matched {
        response.extensions_mut().insert(m);
    }
    response
}

/// Counts the response by method, route template (or `unmatched`) and status.
pub async fn count_requests(State(app): State<AppState>, request: Request, next: Next) -> Response {
    let method = request.method().to_string();
    let response = next.run(request).await;
    let route = response.extensions().get::<MatchedPath>().map_or("unmatched", |m| m.as_str()).to_string();
    app.http_metrics().record(&method, &route, response.status().as_u16());
    if let Some(super::auth::ServedTenant(tenant)) = response.extensions().get() {
        app.http_metrics().record_tenant(tenant, response.status().as_u16());
    }
    response
}

/// Makes every 4xx/5xx a problem document (including axum's and tower's own), with `instance` and `request_id`.
pub async fn finish_problems(request: Request, next: Next) -> Response {
    let path = request.uri().path().to_string();
    let method = request.method().to_string();
    let request_id = request.headers().get("x-request-id").and_then(|v| v.to_str().ok()).map(str::to_owned);
    let response = next.run(request).await;
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with(PROBLEM_JSON));
    let (parts, body) = response.into_parts();
    let parsed = if is_problem {
        to_bytes(body, PROBLEM_BODY_LIMIT).await.ok().and_then(|b| serde_json::from_slice::<Value>(&b).ok())
    } else {
        if status.is_server_error() {
            let text = to_bytes(body, PROBLEM_BODY_LIMIT).await.unwrap_or_default();
            tracing::error!(status = status.as_u16(), body = %String::from_utf8_lossy(&text), "unhandled server error");
        }
        None
    };
    let mut problem = match parsed {
        Some(Value::Object(map)) => map,
        _ => match serde_json::to_value(fallback_problem(status, &method, &path)) {
            Ok(Value::Object(map)) => map,
            _ => Map::new(),
        },
    };
    problem.entry("instance").or_insert(Value::from(path));
    if let Some(id) = request_id {
        problem.insert("request_id".into(), Value::from(id));
    }
    let retry_after = problem.get("retry_after_s").and_then(Value::as_u64);
    let mut rebuilt = problem_value_response(status, &Value::Object(problem), retry_after);
    for (name, value) in parts.headers.iter() {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            rebuilt.headers_mut().insert(name.clone(), value.clone());
        }
    }
    rebuilt.extensions_mut().extend(parts.extensions);
    rebuilt
}

/// The problem for an error response some layer produced without one.
fn fallback_problem(status: StatusCode, method: &str, path: &str) -> Problem {
    match status {
        StatusCode::NOT_FOUND => ApiError::RouteNotFound(path.to_string()).problem(),
        StatusCode::METHOD_NOT_ALLOWED => {
            ApiError::MethodNotAllowed { method: method.to_string(), path: path.to_string() }.problem()
        }
        StatusCode::PAYLOAD_TOO_LARGE => Problem::new(
            "payload-too-large",
            "The request body is too large",
            413,
            "the request body exceeds server.body_limit_bytes",
        ),
        s if s.is_server_error() => ApiError::Internal(String::new()).problem(),
        s => Problem::new(
            "http",
            s.canonical_reason().unwrap_or("Client error"),
            s.as_u16(),
            format!("{method} {path} failed with {}", s.as_u16()),
        ),
    }
}

/// Refuses a body whose declared `Content-Length` exceeds `server.body_limit_bytes` before reading any of it,
/// so a client announcing a huge body gets its 413 at once instead of a server waiting for bytes.
pub async fn refuse_declared_oversize(State(app): State<AppState>, request: Request, next: Next) -> Response {
    let limit = app.config().server.body_limit_bytes;
    match super::extract::declared_length(request.headers()) {
        Some(length) if length > limit as u64 => ApiError::PayloadTooLarge { limit }.into_response(),
        _ => next.run(request).await,
    }
}

/// The handler for paths no route matches.
pub async fn route_not_found(request: Request<Body>) -> Response {
    ApiError::RouteNotFound(request.uri().path().to_string()).into_response()
}

/// The handler for a known path with an unsupported method.
pub async fn method_not_allowed(request: Request<Body>) -> Response {
    ApiError::MethodNotAllowed { method: request.method().to_string(), path: request.uri().path().to_string() }
        .into_response()
}
