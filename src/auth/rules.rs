//! Which role each route needs: one table, checked by the authentication layer on every matched
//! route, and by a test that walks the router's routes (a route without a rule fails it, and is
//! refused at run time rather than served open).

use crate::store::Role;
use axum::http::Method;

/// What a route needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// No key (health and readiness probes).
    Open,
    /// No key when `auth.open_docs`, else any key.
    Docs,
    /// No key when `auth.open_metrics`, else an admin key.
    Metrics,
    /// A key of at least this role.
    Role(Role),
}

/// The rule of every route: method, path template (as axum matches it), access.
pub const ROUTE_RULES: &[(Method, &str, Access)] = &[
    (Method::GET, "/healthz", Access::Open),
    // The page holds no data (it asks for a key and sends it with its calls to /v1).
    (Method::GET, "/", Access::Open),
    (Method::GET, "/page.js", Access::Open),
    (Method::GET, "/page.css", Access::Open),
    (Method::GET, "/readyz", Access::Open),
    (Method::GET, "/metrics", Access::Metrics),
    (Method::GET, "/openapi.json", Access::Docs),
    (Method::GET, "/docs", Access::Docs),
    (Method::GET, "/docs/", Access::Docs),
    (Method::GET, "/docs/{*rest}", Access::Docs),
    (Method::GET, "/v1/bearings", Access::Role(Role::Read)),
    (Method::GET, "/v1/bearings/{designation}", Access::Role(Role::Read)),
    (Method::GET, "/v1/bearings/{designation}/frequencies", Access::Role(Role::Read)),
    (Method::GET, "/v1/presets", Access::Role(Role::Read)),
    (Method::GET, "/v1/simulations", Access::Role(Role::Read)),
    (Method::POST, "/v1/simulations", Access::Role(Role::Submit)),
    (Method::GET, "/v1/simulations/{id}", Access::Role(Role::Read)),
    (Method::DELETE, "/v1/simulations/{id}", Access::Role(Role::Submit)),
    (Method::GET, "/v1/simulations/{id}/series", Access::Role(Role::Read)),
    (Method::GET, "/v1/simulations/{id}/events", Access::Role(Role::Read)),
    (Method::GET, "/v1/simulations/{id}/spectrum", Access::Role(Role::Read)),
    (Method::GET, "/v1/simulations/{id}/plot", Access::Role(Role::Read)),
    (Method::GET, "/v1/campaigns", Access::Role(Role::Read)),
    (Method::POST, "/v1/campaigns", Access::Role(Role::Submit)),
    (Method::GET, "/v1/campaigns/{id}", Access::Role(Role::Read)),
    (Method::DELETE, "/v1/campaigns/{id}", Access::Role(Role::Submit)),
    (Method::GET, "/v1/campaigns/{id}/manifest", Access::Role(Role::Read)),
    (Method::GET, "/v1/campaigns/{id}/trend", Access::Role(Role::Read)),
    (Method::GET, "/v1/campaigns/{id}/dataset", Access::Role(Role::Read)),
    (Method::GET, "/v1/campaign-presets", Access::Role(Role::Read)),
    // An analysis costs CPU like a job: submit, not read.
    (Method::POST, "/v1/analyses", Access::Role(Role::Submit)),
    (Method::GET, "/v1/keys", Access::Role(Role::Admin)),
    (Method::POST, "/v1/keys", Access::Role(Role::Admin)),
    (Method::DELETE, "/v1/keys/{id}", Access::Role(Role::Admin)),
];

/// The access a request to the route template `path` with `method` needs; `None` for a route
/// without a rule (refused). `HEAD` follows `GET`.
pub fn required_access(method: &Method, path: &str) -> Option<Access> {
    let method = if method == Method::HEAD { &Method::GET } else { method };
    ROUTE_RULES.iter().find(|(m, p, _)| m == method && *p == path).map(|(_, _, access)| *access)
}
