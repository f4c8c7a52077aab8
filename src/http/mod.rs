//! The axum router, handlers per resource, problem+json errors, streaming and the OpenAPI document.

pub mod analysis_runner;
pub mod auth;
pub mod error;
pub mod events;
pub mod extract;
mod links;
pub mod metrics;
pub mod middleware;
pub mod routes;
pub mod series_body;
pub mod serve;
pub mod spectrum_params;
pub mod state;
pub mod views;

pub use crate::problem::Problem;
pub use error::ApiError;
pub use serve::{ServeError, serve};
pub use state::AppState;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::uri::PathAndQuery;
use axum::http::{HeaderName, HeaderValue, Method, Uri, header};
use axum::response::{IntoResponse, Response};
use routes::{analysis, campaigns, catalog, dataset, keys, ops, page, plots, simulations};
use std::sync::OnceLock;
use tower::ServiceExt;
use tower_http::compression::CompressionLayer;
use tower_http::cors::{AllowOrigin, CorsLayer};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::{DefaultOnResponse, TraceLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "spall",
        description = "Reference vibration signatures of rolling bearings with early, evolving local faults \
            (Zheng, Xiang & Luo, Sci. Rep. 14, 23687, 2024), served over HTTP/JSON: POST a simulation, follow its \
            signal live, fetch envelope or FFT spectra annotated with BPFO/BPFI/BSF/FTF and a diagnosis, or analyse \
            a measured recording. Every error is an RFC 9457 problem document (application/problem+json) whose \
            `errors[].pointer` is a JSON Pointer into the request (a query or header parameter appears as `/name`). \
            A browsable page of this document is at /docs.",
        license(name = "MIT OR Apache-2.0"),
    ),
    tags(
        (name = "simulations", description = "Queue simulations, follow and fetch their signals"),
        (name = "analysis", description = "Spectra, fault markers and diagnosis"),
        (name = "campaigns", description = "Sweeps and run-to-failure lives: many simulations served as a labelled dataset"),
        (name = "bearings", description = "The bearing catalog and kinematic fault frequencies"),
        (name = "operations", description = "Health, readiness, metrics, this document"),
        (name = "keys", description = "API keys (admin): create, list, revoke"),
    ),
    // SeriesFormat and PlotKind are referenced by query parameters, the events' data by the event
    // stream's schema (`events::document_stream`) and the series lines by the NDJSON schema
    // (`series_body::document_lines`), which utoipa does not collect on its own.
    components(schemas(Problem, crate::validation::FieldError, crate::series::SeriesFormat, routes::plots::PlotKind,
        routes::campaigns::ManifestFormat, routes::campaigns::TrendFormat, routes::dataset::DatasetFormat,
        events::ChunkEvent, events::ProgressEvent, events::DoneEvent, events::ErrorEvent,
        crate::series::HeaderLine, crate::series::ChunkLine, crate::series::ProgressLine, crate::series::EndLine))
)]
struct ApiDoc;

/// The routes with their OpenAPI description, before state and layers.
fn documented_routes() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(simulations::create_simulation, simulations::list_simulations))
        .routes(routes!(simulations::get_simulation, simulations::delete_simulation))
        .routes(routes!(simulations::get_series))
        .routes(routes!(simulations::get_events))
        .routes(routes!(campaigns::create_campaign, campaigns::list_campaigns))
        .routes(routes!(campaigns::get_campaign, campaigns::delete_campaign))
        .routes(routes!(campaigns::get_manifest))
        .routes(routes!(campaigns::get_trend))
        .routes(routes!(dataset::get_dataset))
        .routes(routes!(campaigns::list_campaign_presets))
        .routes(routes!(analysis::get_spectrum))
        .routes(routes!(plots::get_plot))
        .routes(routes!(analysis::create_analysis))
        .routes(routes!(catalog::list_bearings))
        .routes(routes!(catalog::get_bearing))
        .routes(routes!(catalog::get_frequencies))
        .routes(routes!(catalog::list_presets))
        .routes(routes!(keys::create_key, keys::list_keys))
        .routes(routes!(keys::delete_key))
        .routes(routes!(ops::healthz))
        .routes(routes!(ops::readyz))
        .routes(routes!(ops::metrics))
        .routes(routes!(openapi_json))
        .split_for_parts()
}

/// The OpenAPI 3.1 document of the service (what `spall openapi` prints and `api/openapi.json` holds).
pub fn openapi() -> utoipa::openapi::OpenApi {
    let mut doc = documented_routes().1;
    auth::document_security(&mut doc);
    events::document_stream(&mut doc);
    series_body::document_lines(&mut doc);
    links::document_links(&mut doc);
    doc
}

/// Sets the schema of `media` in the 200 response of `GET path` to `schema` (JSON), for what
/// utoipa's attributes cannot say (streams of typed frames or lines).
fn set_get_response_schema(doc: &mut utoipa::openapi::OpenApi, path: &str, media: &str, schema: serde_json::Value) {
    use utoipa::openapi::{RefOr, Schema};
    let Ok(schema) = serde_json::from_value::<RefOr<Schema>>(schema) else { return };
    let content = doc
        .paths
        .paths
        .get_mut(path)
        .and_then(|item| item.get.as_mut())
        .and_then(|operation| operation.responses.responses.get_mut("200"))
        .and_then(|response| match response {
            RefOr::T(response) => response.content.get_mut(media),
            RefOr::Ref(_) => None,
        });
    if let Some(RefOr::T(content)) = content {
        content.schema = Some(schema);
    }
}

/// The OpenAPI document as pretty JSON with a final newline.
pub fn openapi_json_text() -> String {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let mut text = openapi().to_pretty_json().unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        text.push('\n');
        text
    })
    .clone()
}

/// This OpenAPI 3.1 document.
#[utoipa::path(get, path = "/openapi.json", tag = "operations",
    responses((status = 200, description = "The OpenAPI 3.1 document", body = Object)))]
async fn openapi_json() -> Response {
    let mut response = openapi_json_text().into_response();
    response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    response
}

/// CORS for the configured origins, or none when the list is empty (config checks each origin).
fn cors_layer(origins: &[String]) -> Option<CorsLayer> {
    let allow = match origins {
        [] => return None,
        [any] if any == "*" => AllowOrigin::any(),
        list => AllowOrigin::list(list.iter().filter_map(|o| HeaderValue::from_str(o).ok())),
    };
    let request_id = HeaderName::from_static("x-request-id");
    Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([Method::GET, Method::POST, Method::DELETE])
            .allow_headers([
                header::CONTENT_TYPE,
                header::AUTHORIZATION,
                HeaderName::from_static("idempotency-key"),
                HeaderName::from_static("last-event-id"),
                request_id.clone(),
            ])
            .expose_headers([
                header::LOCATION,
                header::RETRY_AFTER,
                header::CONTENT_TYPE,
                header::CONTENT_DISPOSITION,
                header::WWW_AUTHENTICATE,
                HeaderName::from_static("idempotent-replayed"),
                request_id,
            ])
            .max_age(std::time::Duration::from_secs(600)),
    )
}

/// `/v1/simulations/` is `/v1/simulations`: trailing slashes are dropped before routing, except on `/docs/`,
/// the page's own address (`/docs` redirects there).
fn trim_trailing_slash(mut request: axum::extract::Request) -> axum::extract::Request {
    let path = request.uri().path();
    if path.len() <= 1 || !path.ends_with('/') || path == "/docs/" {
        return request;
    }
    let trimmed = match path.trim_end_matches('/') {
        "" => "/",
        t => t,
    };
    let target = match request.uri().query() {
        Some(query) => format!("{trimmed}?{query}"),
        None => trimmed.to_string(),
    };
    let mut parts = request.uri().clone().into_parts();
    if let Ok(path_and_query) = PathAndQuery::try_from(target) {
        parts.path_and_query = Some(path_and_query);
        if let Ok(uri) = Uri::from_parts(parts) {
            *request.uri_mut() = uri;
        }
    }
    request
}

/// The whole service: documented routes, `/docs`, problem+json for every error, request ids, tracing, metrics,
/// CORS when configured, trailing slashes ignored.
pub fn app(state: AppState) -> Router {
    let cors = cors_layer(&state.config().server.cors_allow_origins);
    let limit = state.config().server.body_limit_bytes;
    let body_read_timeout = std::time::Duration::from_secs_f64(state.config().server.body_read_timeout_s);
    let (api, _) = documented_routes();
    let docs = utoipa_swagger_ui::SwaggerUi::new("/docs").config(utoipa_swagger_ui::Config::from("/openapi.json"));
    let trace = TraceLayer::new_for_http()
        .make_span_with(|request: &axum::http::Request<axum::body::Body>| {
            let id = request.headers().get("x-request-id").and_then(|v| v.to_str().ok()).unwrap_or("-");
            tracing::info_span!("request", method = %request.method(), path = %request.uri().path(), request_id = %id)
        })
        .on_response(DefaultOnResponse::new().level(tracing::Level::INFO));
    let service = api
        .merge(Router::from(docs))
        .merge(page::routes())
        .fallback(middleware::route_not_found)
        .method_not_allowed_fallback(middleware::method_not_allowed)
        .route_layer(axum::middleware::from_fn_with_state(state.clone(), auth::authenticate))
        .route_layer(axum::middleware::from_fn(middleware::expose_matched_path))
        .layer(axum::Extension(extract::BodyLimit(limit)))
        .layer(axum::Extension(extract::BodyReadTimeout(body_read_timeout)))
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::refuse_declared_oversize))
        .layer(axum::middleware::from_fn(middleware::finish_problems))
        .layer(axum::middleware::from_fn_with_state(state.clone(), middleware::count_requests))
        .layer(CompressionLayer::new())
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(trace)
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid));
    let service = match cors {
        Some(cors) => service.layer(cors),
        None => service,
    };
    Router::new().fallback_service(service.with_state(state).map_request(trim_trailing_slash))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use axum::body::{Body, to_bytes};
    use axum::http::{Request, StatusCode};
    use std::sync::Arc;
    use tower::ServiceExt;

    async fn test_app() -> (AppState, Router) {
        let factory: crate::jobs::WorkFactory = Arc::new(|_sim: &crate::sim::Simulation, _| -> crate::jobs::Work {
            Box::new(|_ctx: &crate::jobs::RunContext| Ok(crate::jobs::RunOutcome::default()))
        });
        let store: Arc<dyn crate::store::Store> = Arc::new(crate::store::MemoryStore::new());
        let state = crate::service::start_on(Config::embedded_default(), store, factory, 0).await.unwrap();
        (state.clone(), app(state))
    }

    async fn call(router: &Router, request: Request<Body>) -> (StatusCode, axum::http::HeaderMap, serde_json::Value) {
        let response = router.clone().oneshot(request).await.unwrap();
        let (parts, body) = response.into_parts();
        let bytes = to_bytes(body, 1 << 20).await.unwrap();
        (parts.status, parts.headers, serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null))
    }

    #[tokio::test]
    async fn routing_errors_are_problems_with_instance_and_request_id() {
        let (_, router) = test_app().await;
        let (status, headers, body) = call(&router, Request::get("/nowhere").body(Body::empty()).unwrap()).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
        assert_eq!(headers["content-type"], "application/problem+json");
        assert_eq!(body["instance"], "/nowhere");
        assert_eq!(body["request_id"], headers["x-request-id"].to_str().unwrap());
        let (status, _, body) = call(&router, Request::post("/healthz").body(Body::empty()).unwrap()).await;
        assert_eq!(status, StatusCode::METHOD_NOT_ALLOWED);
        assert_eq!(body["type"], "https://spall.dev/problems/method-not-allowed");
    }

    #[tokio::test]
    async fn a_client_request_id_is_kept() {
        let (_, router) = test_app().await;
        let request = Request::get("/v1/bearings/none").header("x-request-id", "abc-123").body(Body::empty()).unwrap();
        let (status, headers, body) = call(&router, request).await;
        assert_eq!(status, StatusCode::NOT_FOUND);
        assert_eq!(headers["x-request-id"], "abc-123");
        assert_eq!(body["request_id"], "abc-123");
    }

    #[tokio::test]
    async fn frequencies_match_model_md_for_the_uer204() {
        let (_, router) = test_app().await;
        let request =
            Request::get("/v1/bearings/uer-204/frequencies?shaft_speed_rpm=2100").body(Body::empty()).unwrap();
        let (status, _, body) = call(&router, request).await;
        assert_eq!(status, StatusCode::OK);
        assert_eq!(body["designation"], "UER204");
        let f = &body["frequencies"];
        assert!((f["bpfo_hz"].as_f64().unwrap() - 107.91).abs() < 5e-3, "{f}");
        assert!((f["bpfi_hz"].as_f64().unwrap() - 172.09).abs() < 5e-3, "{f}");
        assert!((f["ftf_hz"].as_f64().unwrap() - 13.488).abs() < 5e-4, "{f}");
        assert!((f["bsf_hz"].as_f64().unwrap() - 72.33).abs() < 5e-3, "{f}");
    }

    #[tokio::test]
    async fn catalog_and_presets_are_listed_and_a_roller_bearing_says_so() {
        let (_, router) = test_app().await;
        let (_, _, bearings) = call(&router, Request::get("/v1/bearings").body(Body::empty()).unwrap()).await;
        let items = bearings["items"].as_array().unwrap();
        assert_eq!(items.len(), crate::bearing::catalog::entries().len());
        let roller = items.iter().find(|b| b["designation"] == "ZA-2115").unwrap();
        assert_eq!(roller["simulatable"], false);
        let (_, _, presets) = call(&router, Request::get("/v1/presets").body(Body::empty()).unwrap()).await;
        let names: Vec<&str> =
            presets["items"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
        assert!(names.contains(&"zheng2024-outer-2100"), "{names:?}");
    }

    #[tokio::test]
    async fn metrics_label_requests_by_route_template() {
        let (_, router) = test_app().await;
        call(&router, Request::get("/v1/bearings/UER204").body(Body::empty()).unwrap()).await;
        let response = router.clone().oneshot(Request::get("/metrics").body(Body::empty()).unwrap()).await.unwrap();
        assert!(response.headers()["content-type"].to_str().unwrap().starts_with("text/plain; version=0.0.4"));
        let text = String::from_utf8(to_bytes(response.into_body(), 1 << 20).await.unwrap().to_vec()).unwrap();
        assert!(
            text.contains(
                r#"spall_http_requests_total{method="GET",route="/v1/bearings/{designation}",status="200"} 1"#
            ),
            "{text}"
        );
        assert!(text.contains("spall_job_duration_seconds_bucket{le=\"+Inf\"} 0"), "{text}");
    }
}
