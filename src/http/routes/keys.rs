//! `/v1/keys`: API keys for admins — create (the key is shown once), list, revoke.

use crate::auth::{IssueError, NewKey, Principal, issue_key, revoke_key};
use crate::http::error::ApiError;
use crate::http::extract::JsonBody;
use crate::http::state::AppState;
use crate::problem::Problem;
use crate::store::{KeyRecord, QuotaOverrides, Role};
use crate::validation::FieldError;
use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use chrono::{DateTime, Utc};
use serde::Serialize;
use utoipa::ToSchema;

/// An API key as listed: never its secret.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct KeyView {
    /// The key's public id (the part after `spall_`); it names the key in logs.
    pub id: String,
    /// The tenant whose work it acts on.
    pub tenant: String,
    /// `read`, `submit` or `admin`.
    pub role: Role,
    /// Its label.
    pub name: String,
    /// When it was made.
    pub created_at: DateTime<Utc>,
    /// When it was revoked (refused since).
    pub revoked_at: Option<DateTime<Utc>>,
    /// Its overrides of `[auth.quotas]`.
    pub quotas: QuotaOverrides,
}

impl KeyView {
    /// The view of a stored key.
    pub fn of(k: &KeyRecord) -> Self {
        Self {
            id: k.id.clone(),
            tenant: k.tenant.clone(),
            role: k.role,
            name: k.name.clone(),
            created_at: k.created_at,
            revoked_at: k.revoked_at,
            quotas: k.quotas,
        }
    }
}

/// A new key: the whole key, shown this once, and its record.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CreatedKey {
    /// The key to send as `Authorization: Bearer <key>`. Only its hash is stored: it cannot be shown again.
    #[schema(example = "spall_0123456789ab_<64 hex digits>")]
    pub key: String,
    /// The key's record.
    #[serde(flatten)]
    pub record: KeyView,
}

/// Every API key.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct KeyList {
    /// Oldest first.
    pub items: Vec<KeyView>,
}

/// Creates an API key for a tenant and role; the response is the only time the key is shown.
#[utoipa::path(
    post, path = "/v1/keys", tag = "keys",
    request_body(content = NewKey, content_type = "application/json"),
    responses(
        (status = 201, description = "Created; `key` is shown this once", body = CreatedKey),
        (status = 400, description = "Malformed JSON", body = Problem, content_type = "application/problem+json"),
        (status = 415, description = "Content-Type is not application/json", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "An invalid tenant name, label or quota, or an unknown field", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn create_key(
    State(app): State<AppState>,
    principal: Principal,
    body: JsonBody<NewKey>,
) -> Result<Response, ApiError> {
    let (key, record) = issue_key(app.store().as_ref(), body.value).await.map_err(|e| match e {
        IssueError::Invalid((pointer, message)) => ApiError::Validation(vec![FieldError::new(pointer.into(), message)]),
        IssueError::Random(why) => ApiError::Internal(why),
        IssueError::Store(e) => e.into(),
    })?;
    tracing::info!(target: "audit", action = "key_create", tenant = %principal.tenant, key = principal.key_label(),
        new_key = %record.id, new_key_tenant = %record.tenant, role = record.role.as_str(), "API key created");
    let created = CreatedKey { key: key.reveal(), record: KeyView::of(&record) };
    Ok((StatusCode::CREATED, Json(created)).into_response())
}

/// Lists every API key (never their secrets).
#[utoipa::path(
    get, path = "/v1/keys", tag = "keys",
    responses((status = 200, description = "Every key, oldest first", body = KeyList))
)]
pub async fn list_keys(State(app): State<AppState>) -> Result<Json<KeyList>, ApiError> {
    let keys = app.store().keys().await?;
    Ok(Json(KeyList { items: keys.iter().map(KeyView::of).collect() }))
}

/// Revokes an API key: every replica refuses it from the next request on.
#[utoipa::path(
    delete, path = "/v1/keys/{id}", tag = "keys",
    params(("id" = String, Path, description = "The key's public id")),
    responses(
        (status = 200, description = "Revoked (revoking again keeps the first time)", body = KeyView),
        (status = 404, description = "No such key", body = Problem, content_type = "application/problem+json"),
    )
)]
pub async fn delete_key(
    State(app): State<AppState>,
    principal: Principal,
    Path(id): Path<String>,
) -> Result<Json<KeyView>, ApiError> {
    let record = revoke_key(app.store().as_ref(), &id).await?.ok_or_else(|| ApiError::KeyNotFound(id.clone()))?;
    tracing::info!(target: "audit", action = "key_revoke", tenant = %principal.tenant, key = principal.key_label(),
        revoked_key = %record.id, "API key revoked");
    Ok(Json(KeyView::of(&record)))
}
