//! Operations: liveness, readiness (503 while draining or while the store is unreachable) and
//! Prometheus metrics.

use crate::http::error::ApiError;
use crate::http::state::AppState;
use crate::http::views::Health;
use crate::problem::Problem;
use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "operations",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health { status: "ok".into() })
}

/// Readiness: 200 while accepting jobs and the job store answers; 503 once shutdown began, or while the
/// store is unreachable (from an observation at most a second old).
#[utoipa::path(get, path = "/readyz", tag = "operations",
    responses(
        (status = 200, description = "Accepting jobs", body = Health),
        (status = 503, description = "Draining for shutdown (jobs finish, new ones are refused; `draining`), or the job store is unreachable (`store-unavailable`, with the reason)", body = Problem, content_type = "application/problem+json",
            headers(("Retry-After" = u64, description = "Seconds"))),
    ))]
pub async fn readyz(axum::extract::State(app): State<AppState>) -> Result<Json<Health>, ApiError> {
    if app.queue().is_draining() {
        return Err(ApiError::Draining { retry_after_s: app.config().jobs.retry_after_s });
    }
    if let Err(reason) = crate::store::readiness(app.store().as_ref()).await {
        return Err(crate::store::StoreError::Unavailable(reason).into());
    }
    Ok(Json(Health { status: "ready".into() }))
}

/// Prometheus metrics: HTTP requests by route and status, jobs by status, queue depth, solver steps, job durations.
#[utoipa::path(get, path = "/metrics", tag = "operations",
    responses((status = 200, description = "Prometheus text format 0.0.4", body = String, content_type = "text/plain")))]
pub async fn metrics(State(app): State<AppState>) -> Response {
    let mut response = app.http_metrics().render(&app).await.into_response();
    response
        .headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"));
    response
}
