//! The HTTP layer's one error enum; each variant is one problem type, mapped in one `IntoResponse`.

use crate::auth::KeyRejection;
use crate::jobs::SubmitError;
use crate::problem::{PROBLEM_JSON, Problem};
use crate::signal::SignalError;
use crate::store::{JobId, JobStatus, Role, StoreError};
use crate::validation::{FieldError, Limit, limit_of};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Everything a request can fail with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ApiError {
    /// The body is not well-formed JSON or does not fit the schema (type, unknown field).
    #[error("{}", .0.message)]
    MalformedBody(FieldError),
    /// Fields are well-formed but invalid (range, consistency, limits).
    #[error("{} field(s) invalid", .0.len())]
    Validation(Vec<FieldError>),
    /// Fields go beyond a configured limit (duration, steps, sample rate, channels, upload samples).
    #[error("{} field(s) beyond {}", errors.len(), limit.name())]
    OverLimit {
        /// The fields at fault.
        errors: Vec<FieldError>,
        /// The limit (its config key and value).
        limit: Limit,
    },
    /// A query or path parameter does not parse.
    #[error("{}", .0.message)]
    InvalidParameter(FieldError),
    /// The body's media type is not one this endpoint reads.
    #[error("unsupported media type {got:?}; expected {expected}")]
    UnsupportedMediaType {
        /// What the client sent.
        got: String,
        /// What the endpoint accepts.
        expected: &'static str,
    },
    /// The body exceeds `server.body_limit_bytes`.
    #[error("the request body exceeds the limit of {limit} bytes")]
    PayloadTooLarge {
        /// The limit (bytes).
        limit: usize,
    },
    /// The body did not arrive whole within `server.body_read_timeout_s`.
    #[error("the request body did not arrive within {timeout_s} s")]
    BodyReadTimeout {
        /// The timeout (s).
        timeout_s: f64,
    },
    /// No such job.
    #[error("no simulation {0}")]
    JobNotFound(JobId),
    /// The job was deleted or evicted.
    #[error("simulation {0} was deleted or evicted")]
    JobGone(JobId),
    /// No such campaign.
    #[error("no campaign {0}")]
    CampaignNotFound(crate::store::CampaignId),
    /// The campaign was deleted.
    #[error("campaign {0} was deleted")]
    CampaignGone(crate::store::CampaignId),
    /// The campaign is not of the kind the request needs (a trend of a sweep).
    #[error("campaign {id}: {why}")]
    CampaignConflict {
        /// The campaign.
        id: crate::store::CampaignId,
        /// What the request needs.
        why: String,
    },
    /// No such bearing in the catalog.
    #[error("unknown bearing designation {0:?}")]
    BearingNotFound(String),
    /// No route matches the path.
    #[error("no route {0}")]
    RouteNotFound(String),
    /// The route exists but not with this method.
    #[error("method {method} is not allowed on {path}")]
    MethodNotAllowed {
        /// The method used.
        method: String,
        /// The path.
        path: String,
    },
    /// The job is not in a state that allows this (e.g. `format=json` while it runs).
    #[error("simulation {id} is {}: {why}", status.as_str())]
    JobConflict {
        /// The job.
        id: JobId,
        /// Its status.
        status: JobStatus,
        /// What the request needs.
        why: String,
    },
    /// The queue is full.
    #[error("the job queue is full ({capacity} waiting)")]
    QueueFull {
        /// The capacity.
        capacity: usize,
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// The idempotency key was used with another body.
    #[error("Idempotency-Key {0:?} was already used with a different request body")]
    IdempotencyConflict(String),
    /// The signal would exceed the store's byte budget.
    #[error("the signal would take {bytes} bytes; store.max_bytes is {limit}")]
    OverStoreBudget {
        /// Bytes needed.
        bytes: u64,
        /// The budget.
        limit: u64,
    },
    /// The signal cannot be analysed, for a reason no parameter is at fault for (e.g. too short, constant).
    #[error("{0}")]
    Unanalysable(String),
    /// The service is shutting down: it finishes its jobs but takes no new ones.
    #[error("the service is shutting down and takes no new simulations; retry in {retry_after_s} s (another instance)")]
    Draining {
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// This instance shut down while a stream followed an unfinished job (which went back to the queue).
    #[error(
        "this instance shut down before the job finished; the job went back to the queue and runs on another \
         instance: request it again (from another instance) in {retry_after_s} s"
    )]
    StreamInterrupted {
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// The job store cannot be reached; the reason is logged, not shown.
    #[error("the job store is unavailable; retry in {retry_after_s} s")]
    StoreUnavailable {
        /// What the database said (logged).
        reason: String,
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// No usable API key.
    #[error("{}", .0.explain())]
    Unauthorized(KeyRejection),
    /// The key's role is too weak for the route.
    #[error("this needs a key of role `{}` or above; this key's role is `{}`", needed.as_str(), role.as_str())]
    Forbidden {
        /// The key's role.
        role: Role,
        /// What the route needs.
        needed: Role,
    },
    /// The tenant's request rate is exceeded.
    #[error(
        "tenant {tenant:?} is over its request rate ({requests_per_s}/s, bursts of {burst}); retry in {retry_after_s} s"
    )]
    RateLimited {
        /// The tenant.
        tenant: String,
        /// Its rate.
        requests_per_s: f64,
        /// Its burst.
        burst: u64,
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// The tenant has as many jobs waiting as its quota allows.
    #[error("tenant {tenant:?} has {limit} jobs waiting, its quota; retry in {retry_after_s} s")]
    TenantQuotaFull {
        /// The tenant.
        tenant: String,
        /// The quota.
        limit: u64,
        /// Retry-After seconds.
        retry_after_s: u64,
    },
    /// No API key with this id.
    #[error("no API key {0:?}")]
    KeyNotFound(String),
    /// A bug; the detail is logged, never shown.
    #[error("internal error: {0}")]
    Internal(String),
}

impl ApiError {
    /// The HTTP status of this error.
    pub fn status(&self) -> StatusCode {
        match self {
            Self::MalformedBody(_) | Self::InvalidParameter(_) => StatusCode::BAD_REQUEST,
            Self::Validation(_)
            | Self::OverLimit { .. }
            | Self::IdempotencyConflict(_)
            | Self::OverStoreBudget { .. }
            | Self::Unanalysable(_) => StatusCode::UNPROCESSABLE_ENTITY,
            Self::UnsupportedMediaType { .. } => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Self::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Self::BodyReadTimeout { .. } => StatusCode::REQUEST_TIMEOUT,
            Self::JobNotFound(_)
            | Self::CampaignNotFound(_)
            | Self::BearingNotFound(_)
            | Self::RouteNotFound(_)
            | Self::KeyNotFound(_) => StatusCode::NOT_FOUND,
            Self::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            Self::Forbidden { .. } => StatusCode::FORBIDDEN,
            Self::RateLimited { .. } | Self::TenantQuotaFull { .. } => StatusCode::TOO_MANY_REQUESTS,
            Self::JobGone(_) | Self::CampaignGone(_) => StatusCode::GONE,
            Self::MethodNotAllowed { .. } => StatusCode::METHOD_NOT_ALLOWED,
            Self::JobConflict { .. } | Self::CampaignConflict { .. } => StatusCode::CONFLICT,
            Self::QueueFull { .. } => StatusCode::TOO_MANY_REQUESTS,
            Self::Draining { .. } | Self::StoreUnavailable { .. } | Self::StreamInterrupted { .. } => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The problem document (without `instance`, which the middleware adds).
    pub fn problem(&self) -> Problem {
        let status = self.status().as_u16();
        let detail = self.to_string();
        match self {
            Self::MalformedBody(e) => Problem {
                errors: vec![e.clone()],
                ..Problem::new("malformed-body", "The request body cannot be read", status, detail)
            },
            Self::Validation(errors) => Problem {
                errors: errors.clone(),
                ..Problem::new(
                    "validation",
                    "The request is invalid",
                    status,
                    match errors.as_slice() {
                        [one] => one.message.clone(),
                        many => format!("{} fields are invalid", many.len()),
                    },
                )
            },
            Self::OverLimit { errors, limit } => Problem {
                limit_name: Some(limit.name().into()),
                limit: Some(limit.value()),
                ..Self::Validation(errors.clone()).problem()
            },
            Self::InvalidParameter(e) => Problem {
                errors: vec![e.clone()],
                ..Problem::new("invalid-parameter", "A parameter cannot be read", status, detail)
            },
            Self::UnsupportedMediaType { .. } => {
                Problem::new("unsupported-media-type", "Unsupported media type", status, detail)
            }
            Self::PayloadTooLarge { limit } => Problem {
                limit_name: Some("server.body_limit_bytes".into()),
                limit: Some(*limit as f64),
                ..Problem::new("payload-too-large", "The request body is too large", status, detail)
            },
            Self::BodyReadTimeout { timeout_s } => Problem {
                limit_name: Some("server.body_read_timeout_s".into()),
                limit: Some(*timeout_s),
                ..Problem::new("body-timeout", "The request body did not arrive in time", status, detail)
            },
            Self::JobNotFound(_) => Problem::new("not-found", "No such simulation", status, detail),
            Self::JobGone(_) => Problem::new("gone", "The simulation is gone", status, detail),
            Self::CampaignNotFound(_) => Problem::new("not-found", "No such campaign", status, detail),
            Self::CampaignGone(_) => Problem::new("gone", "The campaign is gone", status, detail),
            Self::BearingNotFound(_) => Problem {
                errors: vec![FieldError::new(
                    "/designation".into(),
                    "not in the catalog; GET /v1/bearings lists it".into(),
                )],
                ..Problem::new("not-found", "No such bearing", status, detail)
            },
            Self::RouteNotFound(_) => Problem::new("not-found", "No such resource", status, detail),
            Self::MethodNotAllowed { .. } => Problem::new("method-not-allowed", "Method not allowed", status, detail),
            Self::JobConflict { .. } => {
                Problem::new("job-state", "The simulation is not in the right state", status, detail)
            }
            Self::CampaignConflict { .. } => {
                Problem::new("campaign-kind", "The campaign is not of the kind this needs", status, detail)
            }
            Self::QueueFull { retry_after_s, capacity } => Problem {
                retry_after_s: Some(*retry_after_s),
                limit_name: Some("jobs.queue_capacity".into()),
                limit: Some(*capacity as f64),
                ..Problem::new("queue-full", "Too many simulations waiting", status, detail)
            },
            Self::IdempotencyConflict(_) => {
                Problem::new("idempotency-conflict", "Idempotency-Key reused", status, detail)
            }
            Self::OverStoreBudget { limit, .. } => Problem {
                limit_name: Some("store.max_bytes".into()),
                limit: Some(*limit as f64),
                ..Problem::new("limit-exceeded", "The request exceeds a limit", status, detail)
            },
            Self::Unanalysable(_) => {
                Problem::new("unanalysable-signal", "The signal cannot be analysed", status, detail)
            }
            Self::Draining { retry_after_s } => Problem {
                retry_after_s: Some(*retry_after_s),
                ..Problem::new("unavailable", "Shutting down", status, detail)
            },
            Self::StreamInterrupted { retry_after_s } => Problem {
                retry_after_s: Some(*retry_after_s),
                ..Problem::new("unavailable", "The instance shut down", status, detail)
            },
            Self::StoreUnavailable { retry_after_s, .. } => Problem {
                retry_after_s: Some(*retry_after_s),
                ..Problem::new("store-unavailable", "The job store is unavailable", status, detail)
            },
            Self::Unauthorized(_) => Problem::new("unauthorized", "An API key is needed", status, detail),
            Self::Forbidden { .. } => Problem::new("forbidden", "The key's role does not allow this", status, detail),
            Self::RateLimited { requests_per_s, retry_after_s, .. } => Problem {
                retry_after_s: Some(*retry_after_s),
                limit_name: Some("auth.quotas.requests_per_s".into()),
                limit: Some(*requests_per_s),
                ..Problem::new("rate-limited", "Too many requests from this tenant", status, detail)
            },
            Self::TenantQuotaFull { limit, retry_after_s, .. } => Problem {
                retry_after_s: Some(*retry_after_s),
                limit_name: Some("auth.quotas.max_queued_jobs".into()),
                limit: Some(*limit as f64),
                ..Problem::new("tenant-quota", "Too many jobs of this tenant waiting", status, detail)
            },
            Self::KeyNotFound(_) => Problem::new("not-found", "No such API key", status, detail),
            Self::Internal(_) => {
                Problem::new("internal", "Internal error", status, "an internal error occurred; it has been logged")
            }
        }
    }
}

impl ApiError {
    /// A signal-layer error as a 422: a validation problem at `pointer` when a parameter is at fault
    /// (the caller maps the signal's parameter name to where it sits in the request), else `Unanalysable`.
    pub fn from_signal(error: &SignalError, pointer: Option<String>) -> Self {
        match pointer {
            Some(pointer) => Self::Validation(vec![FieldError::new(pointer, error.to_string())]),
            None => Self::Unanalysable(error.to_string()),
        }
    }
}

/// Retry-After when the store cannot be reached: about a connection timeout.
const STORE_RETRY_AFTER_S: u64 = 5;

impl From<crate::plot::PlotError> for ApiError {
    fn from(e: crate::plot::PlotError) -> Self {
        Self::Internal(e.to_string())
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound(id) => Self::JobNotFound(id),
            StoreError::Gone(id) => Self::JobGone(id),
            StoreError::NoCampaign(id) => Self::CampaignNotFound(id),
            StoreError::CampaignGone(id) => Self::CampaignGone(id),
            StoreError::Duplicate(id) => Self::Internal(format!("duplicate job id {id}")),
            StoreError::Unavailable(reason) => Self::StoreUnavailable { reason, retry_after_s: STORE_RETRY_AFTER_S },
            e @ (StoreError::Fenced { .. } | StoreError::Corrupt(_)) => Self::Internal(e.to_string()),
        }
    }
}

impl ApiError {
    /// A request's field errors: a limit refusal, naming the limit, when one of them went beyond a
    /// configured limit; otherwise a validation problem.
    pub fn refusal(errors: Vec<FieldError>) -> Self {
        match limit_of(&errors) {
            Some(limit) => Self::OverLimit { errors, limit },
            None => Self::Validation(errors),
        }
    }

    /// A refused submission; `draining_retry_after_s` is what a client is told to wait when shutdown began.
    pub fn from_submit(e: SubmitError, draining_retry_after_s: u64) -> Self {
        match e {
            SubmitError::QueueFull { capacity, retry_after_s } => Self::QueueFull { capacity, retry_after_s },
            SubmitError::TenantQuotaFull { tenant, limit, retry_after_s } => {
                Self::TenantQuotaFull { tenant, limit, retry_after_s }
            }
            SubmitError::Draining => Self::Draining { retry_after_s: draining_retry_after_s },
            SubmitError::IdempotencyConflict { key } => Self::IdempotencyConflict(key),
            SubmitError::OverBudget { bytes, limit } => Self::OverStoreBudget { bytes, limit },
            SubmitError::Store(e) => e.into(),
        }
    }
}

/// Renders a problem document with its status and media type.
pub fn problem_response(problem: &Problem) -> Response {
    let status = StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let value = serde_json::to_value(problem).unwrap_or_default();
    problem_value_response(status, &value, problem.retry_after_s)
}

/// Renders an already-serialized problem document.
pub fn problem_value_response(status: StatusCode, problem: &serde_json::Value, retry_after_s: Option<u64>) -> Response {
    let body = serde_json::to_vec(problem).unwrap_or_else(|_| b"{}".to_vec());
    let mut response = (status, body).into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    if let Some(s) = retry_after_s {
        response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
    }
    response
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        match &self {
            Self::Internal(detail) => tracing::error!(detail = %detail, "internal error"),
            // The store's health logs the loss and the recovery once; each refused request only here.
            Self::StoreUnavailable { reason, .. } => tracing::debug!(reason = %reason, "the job store is unavailable"),
            _ => {}
        }
        let mut response = problem_response(&self.problem());
        if matches!(self, Self::Unauthorized(_)) {
            response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"spall\""));
        }
        response
    }
}
