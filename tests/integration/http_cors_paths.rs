//! Browsers and sloppy URLs: CORS for the configured origins only (none by default), and the
//! trailing-slash form of every API route answered like the route itself.

use crate::common::*;
use serde_json::json;

const DASHBOARD: &str = "https://dash.example.com";

async fn preflight(server: &TestServer, origin: &str) -> reqwest::Response {
    server
        .client
        .request(reqwest::Method::OPTIONS, server.url("/v1/simulations"))
        .header("Origin", origin)
        .header("Access-Control-Request-Method", "POST")
        .header("Access-Control-Request-Headers", "content-type, idempotency-key")
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn cors_answers_the_configured_origins_and_exposes_what_a_client_reads() {
    let mut config = test_config();
    config.server.cors_allow_origins = vec![DASHBOARD.into()];
    let server = start(config, sine_work(256, None)).await;
    let r = preflight(&server, DASHBOARD).await;
    assert!(r.status().is_success(), "{}", r.status());
    let header = |r: &reqwest::Response, name: &str| {
        r.headers().get(name).map(|v| v.to_str().unwrap().to_ascii_lowercase()).unwrap_or_default()
    };
    assert_eq!(header(&r, "access-control-allow-origin"), DASHBOARD);
    assert!(header(&r, "access-control-allow-methods").contains("post"), "{:?}", r.headers());
    assert!(header(&r, "access-control-allow-headers").contains("idempotency-key"), "{:?}", r.headers());

    // The actual request: its response headers are readable by the page, errors included.
    let r = server
        .client
        .post(server.url("/v1/simulations"))
        .header("Origin", DASHBOARD)
        .json(&json!({"output": {"duration_s": 0.01}}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    assert_eq!(header(&r, "access-control-allow-origin"), DASHBOARD);
    let exposed = header(&r, "access-control-expose-headers");
    for name in ["location", "retry-after", "content-type"] {
        assert!(exposed.contains(name), "{name} not exposed: {exposed}");
    }
    let r = server.client.get(server.url("/v1/bearings/none")).header("Origin", DASHBOARD).send().await.unwrap();
    assert_eq!((r.status().as_u16(), header(&r, "access-control-allow-origin")), (404, DASHBOARD.into()));

    // Another origin gets no permission.
    let r = preflight(&server, "https://elsewhere.example.com").await;
    assert_eq!(header(&r, "access-control-allow-origin"), "");
    server.shutdown().await;

    let mut config = test_config();
    config.server.cors_allow_origins = vec!["*".into()];
    let server = start(config, sine_work(256, None)).await;
    let r = preflight(&server, "https://anyone.example.org").await;
    assert_eq!(header(&r, "access-control-allow-origin"), "*");
    server.shutdown().await;
}

#[tokio::test]
async fn without_configured_origins_there_are_no_cors_headers() {
    let server = start(test_config(), sine_work(256, None)).await;
    let r = preflight(&server, DASHBOARD).await;
    assert_eq!(r.status(), 405, "no CORS: OPTIONS is not a method of the API");
    assert!(r.headers().get("access-control-allow-origin").is_none(), "{:?}", r.headers());
    let r = server.client.get(server.url("/v1/presets")).header("Origin", DASHBOARD).send().await.unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none(), "{:?}", r.headers());
    server.shutdown().await;
}

#[tokio::test]
async fn a_trailing_slash_is_the_same_route() {
    let server = start(test_config(), sine_work(256, None)).await;
    let r = server.client.post(server.url("/v1/simulations/")).json(&json!({"output": {"duration_s": 0.01}})).send();
    let r = r.await.unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<serde_json::Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    wait_status(&server, &id, |s| s["status"] == "succeeded").await;
    for (with_slash, without) in [
        ("/v1/simulations/".to_string(), "/v1/simulations".to_string()),
        ("/v1/simulations/?limit=1".into(), "/v1/simulations?limit=1".into()),
        (format!("/v1/simulations/{id}/"), format!("/v1/simulations/{id}")),
        ("/v1/bearings/".into(), "/v1/bearings".into()),
        (
            "/v1/bearings/UER204/frequencies/?shaft_speed_rpm=2100".into(),
            "/v1/bearings/UER204/frequencies?shaft_speed_rpm=2100".into(),
        ),
        ("/v1/presets/".into(), "/v1/presets".into()),
        ("/healthz/".into(), "/healthz".into()),
    ] {
        let (a_code, a) = get_json(&server, &with_slash).await;
        let (b_code, b) = get_json(&server, &without).await;
        assert_eq!((a_code, &a), (b_code, &b), "{with_slash} vs {without}");
        assert_eq!(a_code, 200, "{with_slash}: {a}");
    }
    // A problem on the slashed form names the route, and an unknown path stays 404.
    let (code, p) = get_json(&server, "/v1/simulations/?limit=0").await;
    assert_eq!((code, p["instance"].as_str()), (422, Some("/v1/simulations")), "{p}");
    assert_eq!(get_json(&server, "/v2/simulations/").await.0, 404);
    // The docs page keeps its own address: /docs redirects to /docs/, which serves the page.
    let r = server.client.get(server.url("/docs")).send().await.unwrap();
    assert_eq!((r.status().as_u16(), r.url().path()), (200, "/docs/"));
    server.shutdown().await;
}
