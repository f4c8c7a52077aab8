//! The page at `/`: one HTML document, its script and its style, compiled into the binary (no CDN,
//! works offline). It holds no data: it calls `/v1` from the browser, with the key the user enters
//! when the server asks for one.

use axum::http::{HeaderName, HeaderValue, header};
use axum::response::{IntoResponse, Response};

const INDEX_HTML: &str = include_str!("../page/index.html");
const PAGE_JS: &str = include_str!("../page/page.js");
const PAGE_CSS: &str = include_str!("../page/page.css");

/// Scripts, styles and connections from this origin only; pictures also from blob: URLs (the
/// plots are fetched with the key, then shown).
const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; img-src 'self' blob:; object-src 'none'; \
    base-uri 'none'; frame-ancestors 'none'; form-action 'none'";

fn asset(body: &'static str, media_type: &'static str) -> Response {
    let mut response = body.into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(media_type));
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    headers.insert(HeaderName::from_static("x-content-type-options"), HeaderValue::from_static("nosniff"));
    response
}

/// The page.
pub async fn index() -> Response {
    asset(INDEX_HTML, "text/html; charset=utf-8")
}

/// Its script.
pub async fn script() -> Response {
    asset(PAGE_JS, "text/javascript; charset=utf-8")
}

/// Its style.
pub async fn style() -> Response {
    asset(PAGE_CSS, "text/css; charset=utf-8")
}

/// The page's routes, outside the API document.
pub fn routes<S: Clone + Send + Sync + 'static>() -> axum::Router<S> {
    use axum::routing::get;
    axum::Router::new().route("/", get(index)).route("/page.js", get(script)).route("/page.css", get(style))
}
