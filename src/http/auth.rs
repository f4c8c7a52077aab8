//! Access control in the HTTP layer: the route-level layer that authenticates each request, checks
//! its role against the route's rule and its tenant's request rate, and hands the [`Principal`] to
//! the handler; the job lookup that answers `404` for another tenant's work (existence never leaks);
//! and the OpenAPI security annotations (401/403/429 per operation, the bearer scheme).

use super::error::ApiError;
use super::state::AppState;
use crate::auth::{Access, AuthError, Principal, required_access};
use crate::config::AuthMode;
use crate::store::{JobId, JobRecord, Role, StoreError};
use axum::extract::{FromRequestParts, MatchedPath, Request, State};
use axum::http::header;
use axum::http::request::Parts;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

/// The tenant a response was served to, for the per-tenant request counters.
#[derive(Debug, Clone)]
pub struct ServedTenant(pub String);

/// Route-level layer: who is asking, may they, and are they within their rate.
pub async fn authenticate(State(app): State<AppState>, mut request: Request, next: Next) -> Response {
    let route = request.extensions().get::<MatchedPath>().map(|m| m.as_str().to_string()).unwrap_or_default();
    let config = &app.config().auth;
    let Some(access) = required_access(request.method(), &route) else {
        let method = request.method().to_string();
        // Another method of a route with rules: the 405 the router would give, without serving anything.
        if crate::auth::ROUTE_RULES.iter().any(|(_, path, _)| *path == route) {
            return ApiError::MethodNotAllowed { method, path: request.uri().path().to_string() }.into_response();
        }
        // A route without a rule is a bug: refuse rather than serve it open.
        return ApiError::Internal(format!("route {method} {route} has no access rule")).into_response();
    };
    let keyless = match access {
        Access::Open => true,
        Access::Docs => config.open_docs,
        Access::Metrics => config.open_metrics,
        Access::Role(_) => false,
    };
    if keyless || config.mode == AuthMode::None {
        request.extensions_mut().insert(Principal::anonymous());
        return next.run(request).await;
    }
    let header = request.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    let principal = match crate::auth::authenticate(app.store().as_ref(), config, header).await {
        Ok(p) => p,
        Err(AuthError::Rejected(why)) => return ApiError::Unauthorized(why).into_response(),
        Err(AuthError::Store(e)) => return ApiError::from(e).into_response(),
    };
    let needed = match access {
        Access::Role(role) => role,
        Access::Metrics => Role::Admin,
        _ => Role::Read,
    };
    if principal.role < needed {
        return ApiError::Forbidden { role: principal.role, needed }.into_response();
    }
    if let Some(q) = principal.quotas
        && let Err(wait) = app.rate_limiter().take_now(&principal.tenant, q.requests_per_s, q.burst)
    {
        let response = ApiError::RateLimited {
            tenant: principal.tenant.clone(),
            requests_per_s: q.requests_per_s,
            burst: q.burst,
            retry_after_s: wait.as_secs_f64().ceil().max(1.0) as u64,
        }
        .into_response();
        return served_to(response, &principal.tenant);
    }
    let tenant = principal.tenant.clone();
    request.extensions_mut().insert(principal);
    served_to(next.run(request).await, &tenant)
}

fn served_to(mut response: Response, tenant: &str) -> Response {
    response.extensions_mut().insert(ServedTenant(tenant.to_string()));
    response
}

impl<S: Send + Sync> FromRequestParts<S> for Principal {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        parts
            .extensions
            .get::<Principal>()
            .cloned()
            .ok_or_else(|| ApiError::Internal("no principal: the authentication layer did not run".into()))
    }
}

/// The job `id` as `principal` may see it: another tenant's job, live or deleted, is `404` like one
/// that never existed.
pub async fn visible_job(app: &AppState, principal: &Principal, id: JobId) -> Result<JobRecord, ApiError> {
    match app.store().get(id).await {
        Ok(record) if principal.sees(&record.tenant) => Ok(record),
        Ok(_) => Err(ApiError::JobNotFound(id)),
        Err(StoreError::Gone(id)) => match app.store().deleted_tenant(id).await? {
            Some(tenant) if principal.sees(&tenant) => Err(ApiError::JobGone(id)),
            _ => Err(ApiError::JobNotFound(id)),
        },
        Err(e) => Err(e.into()),
    }
}

/// Adds the bearer scheme and, on every operation that needs a key, its 401/403/429 answers.
pub fn document_security(doc: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::path::Operation;
    use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme};
    use utoipa::openapi::{ContentBuilder, Ref, ResponseBuilder};
    let components = doc.components.get_or_insert_with(Default::default);
    components.add_security_scheme(
        "api_key",
        SecurityScheme::Http(
            HttpBuilder::new()
                .scheme(HttpAuthScheme::Bearer)
                .bearer_format("spall_<id>_<secret>")
                .description(Some(
                    "An API key from `spall keys create` or POST /v1/keys, as `Authorization: Bearer <key>`. \
                     Needed when the service runs with auth.mode = \"api_key\" (see docs/security.md).",
                ))
                .build(),
        ),
    );
    let problem = |description: &str| {
        ResponseBuilder::new()
            .description(description)
            .content(
                crate::problem::PROBLEM_JSON,
                ContentBuilder::new().schema(Some(Ref::from_schema_name("Problem"))).build(),
            )
            .build()
    };
    let add = |op: &mut Operation, access: Access| {
        let role = match access {
            Access::Open => return,
            Access::Role(role) => role,
            Access::Metrics => Role::Admin,
            Access::Docs => Role::Read,
        };
        op.security =
            Some(vec![SecurityRequirement::new("api_key", Vec::<String>::new()), SecurityRequirement::default()]);
        let responses = &mut op.responses.responses;
        responses.entry("401".into()).or_insert_with(|| {
            problem(
                "No API key, or a malformed, unknown or revoked one (with auth.mode = \"api_key\"); \
                     WWW-Authenticate: Bearer",
            )
            .into()
        });
        if role > Role::Read {
            responses
                .entry("403".into())
                .or_insert_with(|| problem(&format!("The key's role is below `{}`", role.as_str())).into());
        }
        responses.entry("429".into()).or_insert_with(|| {
            problem(
                "The tenant's request rate (auth.quotas.requests_per_s, burst) or job quota is exceeded; \
                     retry after Retry-After seconds",
            )
            .into()
        });
    };
    for (path, item) in doc.paths.paths.iter_mut() {
        let ops: [(&axum::http::Method, Option<&mut Operation>); 3] = [
            (&axum::http::Method::GET, item.get.as_mut()),
            (&axum::http::Method::POST, item.post.as_mut()),
            (&axum::http::Method::DELETE, item.delete.as_mut()),
        ];
        for (method, op) in ops {
            if let (Some(op), Some(access)) = (op, required_access(method, path)) {
                add(op, access);
            }
        }
    }
}
