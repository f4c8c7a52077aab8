//! The OpenAPI document: committed = generated, every endpoint of DESIGN.md documented with its
//! problem responses, served at /openapi.json, and a /docs page that needs nothing from the internet.

use crate::common::*;
use serde_json::Value;

fn generated() -> Value {
    serde_json::from_str(&spall::http::openapi_json_text()).unwrap()
}

/// Every `$ref` string in `value`, with where it sits.
fn refs<'a>(value: &'a Value, at: String, out: &mut Vec<(String, &'a str)>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                match (k.as_str(), v) {
                    ("$ref", Value::String(r)) => out.push((at.clone(), r)),
                    _ => refs(v, format!("{at}/{k}"), out),
                }
            }
        }
        Value::Array(items) => items.iter().enumerate().for_each(|(i, v)| refs(v, format!("{at}/{i}"), out)),
        _ => {}
    }
}

#[test]
fn every_ref_in_the_spec_resolves() {
    let spec = generated();
    let mut found = Vec::new();
    refs(&spec, String::new(), &mut found);
    assert!(found.len() > 50, "{} refs", found.len());
    let dangling: Vec<_> = found
        .iter()
        .filter(|(_, r)| r.strip_prefix('#').is_none_or(|pointer| spec.pointer(pointer).is_none()))
        .collect();
    assert!(dangling.is_empty(), "refs that point nowhere: {dangling:?}");
}

#[test]
fn the_committed_spec_equals_the_generated_one() {
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.json"))
        .expect("api/openapi.json is committed");
    assert!(
        committed == spall::http::openapi_json_text(),
        "api/openapi.json is stale: regenerate it with `cargo run -- openapi > api/openapi.json`"
    );
}

#[test]
fn every_design_md_endpoint_is_documented_with_its_problems() {
    let spec = generated();
    assert_eq!(spec["openapi"], "3.1.0");
    let expected = [
        ("post", "/v1/simulations", &["400", "413", "415", "422", "429", "503"][..]),
        ("get", "/v1/simulations", &["400", "422"]),
        ("get", "/v1/simulations/{id}", &["400", "404", "410"]),
        ("delete", "/v1/simulations/{id}", &["400", "404", "410"]),
        ("get", "/v1/simulations/{id}/series", &["400", "404", "409", "410", "422"]),
        ("get", "/v1/simulations/{id}/events", &["400", "404", "410"]),
        ("get", "/v1/simulations/{id}/spectrum", &["400", "404", "409", "410", "422"]),
        ("post", "/v1/analyses", &["400", "413", "415", "422"]),
        ("get", "/v1/bearings", &[]),
        ("get", "/v1/bearings/{designation}", &["404"]),
        ("get", "/v1/bearings/{designation}/frequencies", &["400", "404", "422"]),
        ("get", "/v1/presets", &[]),
        ("get", "/openapi.json", &[]),
        ("get", "/healthz", &[]),
        ("get", "/readyz", &["503"]),
        ("get", "/metrics", &[]),
    ];
    for (method, path, problems) in expected {
        let op = &spec["paths"][path][method];
        assert!(op.is_object(), "{method} {path} is not documented");
        assert!(op["description"].is_string() || op["summary"].is_string(), "{method} {path} has no description");
        for code in problems {
            let content = &op["responses"][code]["content"]["application/problem+json"];
            assert!(content.is_object(), "{method} {path} does not document its {code} problem");
            assert_eq!(content["schema"]["$ref"], "#/components/schemas/Problem");
        }
    }
    let problem = &spec["components"]["schemas"]["Problem"];
    assert!(problem["example"].is_object() || problem["examples"].is_array(), "the Problem schema has an example");
    let series_params: Vec<&str> = spec["paths"]["/v1/simulations/{id}/series"]["get"]["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for name in ["id", "format", "channels", "start_s", "end_s"] {
        assert!(series_params.contains(&name), "series lacks parameter {name}");
    }
    let params = |path: &str, method: &str| -> Vec<String> {
        spec["paths"][path][method]["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap().to_string())
            .collect()
    };
    let spectrum = params("/v1/simulations/{id}/spectrum", "get");
    for name in ["kind", "channel", "band_low_hz", "band_high_hz", "max_hz", "harmonics"] {
        assert!(spectrum.contains(&name.to_string()), "spectrum lacks parameter {name}");
    }
    let upload = params("/v1/analyses", "post");
    for name in ["bearing", "shaft_speed_rpm", "unit", "sample_rate_hz", "variable"] {
        assert!(upload.contains(&name.to_string()), "analyses lacks parameter {name}");
    }
    let bodies = &spec["paths"]["/v1/analyses"]["post"]["requestBody"]["content"];
    for media in ["application/json", "text/csv", "audio/wav", "application/x-matlab-data"] {
        assert!(bodies[media].is_object(), "analyses does not document a {media} body");
    }
    let status = &spec["components"]["schemas"]["SimulationStatus"]["properties"];
    assert_eq!(status["plan"]["$ref"], "#/components/schemas/Plan", "{status}");
}

#[tokio::test]
async fn the_spec_and_an_offline_docs_page_are_served() {
    let server = start(test_config(), sine_work(256, None)).await;
    let served: Value = server.client.get(server.url("/openapi.json")).send().await.unwrap().json().await.unwrap();
    assert_eq!(served, generated());
    let page = server.client.get(server.url("/docs/")).send().await.unwrap();
    assert_eq!(page.status(), 200);
    let html = page.text().await.unwrap();
    assert!(html.contains("swagger-ui"), "{html}");
    // Every asset the page loads comes from this server: no CDN.
    assert!(!html.contains("http://") && !html.contains("https://"), "the page refers to another host:\n{html}");
    let init = server.client.get(server.url("/docs/swagger-initializer.js")).send().await.unwrap();
    assert_eq!(init.status(), 200);
    let init = init.text().await.unwrap();
    assert!(init.contains("/openapi.json"), "{init}");
    for asset in ["swagger-ui.css", "swagger-ui-bundle.js", "swagger-ui-standalone-preset.js"] {
        let r = server.client.get(server.url(&format!("/docs/{asset}"))).send().await.unwrap();
        assert_eq!(r.status(), 200, "{asset}");
        assert!(r.bytes().await.unwrap().len() > 10_000, "{asset} is embedded");
    }
    server.shutdown().await;
}
