//! RFC 9457 problem documents: the body of every 4xx and 5xx response.

use crate::store::JobFailure;
use crate::validation::FieldError;
use serde::Serialize;
use utoipa::ToSchema;

/// The media type of problem documents.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Problem type URIs start with this; each error kind has one slug.
pub const PROBLEM_BASE: &str = "https://spall.dev/problems/";

/// An RFC 9457 problem document with spall's extensions (field errors, limits, solver numbers).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(example = json!({
    "type": "https://spall.dev/problems/validation",
    "title": "The request is invalid",
    "status": 422,
    "detail": "1 field is invalid",
    "instance": "/v1/simulations",
    "errors": [{"pointer": "/operating/shaft_speed_rpm", "message": "-5 rpm is outside the allowed range [10, 30000] rpm"}]
}))]
pub struct Problem {
    /// URI naming the kind of problem; stable, one per kind.
    #[serde(rename = "type")]
    pub type_uri: String,
    /// Short summary of the kind of problem.
    pub title: String,
    /// HTTP status code.
    pub status: u16,
    /// What went wrong in this occurrence.
    pub detail: String,
    /// The request path the problem occurred on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// The fields at fault, each with a JSON Pointer into the request (query parameters as `/name`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldError>,
    /// The configured limit that was exceeded, by name (e.g. `server.body_limit_bytes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit_name: Option<String>,
    /// The value of that limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    /// Seconds after which retrying makes sense (also in the Retry-After header).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retry_after_s: Option<u64>,
    /// Simulated time at which the solver failed (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    /// Newton iterations spent on the failing step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<u32>,
    /// Scaled Newton residual when the solver gave up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual: Option<f64>,
    /// The degree of freedom at fault (0 = ring x, 1 = ring y, 2.. = balls).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dof: Option<usize>,
    /// Attempts made at a job that was given up (each lost with its instance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attempts: Option<u32>,
    /// The output sample at fault (index from the start of the output).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample: Option<u64>,
    /// The output channel at fault.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// The id of the request, as in the `x-request-id` response header (logs carry it too).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}

impl Problem {
    /// A problem of type `slug` with no extensions.
    pub fn new(slug: &str, title: &str, status: u16, detail: impl Into<String>) -> Self {
        Self {
            type_uri: format!("{PROBLEM_BASE}{slug}"),
            title: title.into(),
            status,
            detail: detail.into(),
            instance: None,
            errors: Vec::new(),
            limit_name: None,
            limit: None,
            retry_after_s: None,
            time_s: None,
            iterations: None,
            residual: None,
            dof: None,
            attempts: None,
            sample: None,
            channel: None,
            request_id: None,
        }
    }

    /// The problem document a failed job shows in its `error` field and at the end of its streams.
    pub fn from_failure(failure: &JobFailure) -> Self {
        match failure {
            JobFailure::Solver { message, time_s, iterations, residual } => Self {
                time_s: *time_s,
                iterations: *iterations,
                residual: *residual,
                ..Self::new("solver-failure", "The solver failed", 500, message.clone())
            },
            JobFailure::NonFinite { message, time_s, dof } => Self {
                time_s: Some(*time_s),
                dof: Some(*dof),
                ..Self::new("solver-failure", "The solver failed", 500, message.clone())
            },
            JobFailure::NonFiniteOutput { message, sample, channel, time_s } => Self {
                time_s: Some(*time_s),
                sample: Some(*sample),
                channel: Some(channel.clone()),
                ..Self::new("non-finite-output", "The signal turned non-finite", 500, message.clone())
            },
            JobFailure::Refused { message } => {
                Self::new("simulation-refused", "The model refused the request", 422, message.clone())
            }
            JobFailure::AttemptsExhausted { message, attempts } => Self {
                attempts: Some(*attempts),
                ..Self::new("attempts-exhausted", "Every attempt at the job was lost", 500, message.clone())
            },
            JobFailure::Internal => {
                Self::new("internal", "Internal error", 500, "the job stopped on an internal error; it has been logged")
            }
        }
    }
}
