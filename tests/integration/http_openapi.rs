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

/// A number of the request with the bounds the spec gives it.
#[derive(Debug)]
struct BoundedField {
    pointer: String,
    integer: bool,
    minimum: Option<f64>,
    maximum: Option<f64>,
    exclusive_minimum: Option<f64>,
    exclusive_maximum: Option<f64>,
}

/// The object schema `schema` stands for: itself, its `$ref`, or the `$ref` of an optional field's
/// `oneOf [ref, null]`.
fn object_behind<'a>(schemas: &'a Value, schema: &'a Value) -> Option<&'a Value> {
    let target = |s: &'a Value| -> Option<&'a Value> {
        let name = s["$ref"].as_str()?.strip_prefix("#/components/schemas/")?;
        Some(&schemas[name])
    };
    let resolved = target(schema).or_else(|| {
        let branches = schema["oneOf"].as_array()?;
        let refs: Vec<_> = branches.iter().filter_map(target).collect();
        (refs.len() == 1 && branches.len() == 2).then(|| refs[0])
    })?;
    resolved["properties"].is_object().then_some(resolved)
}

/// Every number reached through plain objects from `schema` (not through lists or tagged variants).
fn bounded_fields(schemas: &Value, schema: &Value, at: &str, out: &mut Vec<BoundedField>) {
    for (name, property) in schema["properties"].as_object().into_iter().flatten() {
        let pointer = format!("{at}/{name}");
        if let Some(object) = object_behind(schemas, property) {
            bounded_fields(schemas, object, &pointer, out);
            continue;
        }
        let field = BoundedField {
            integer: property["type"] == "integer"
                || property["type"].as_array().is_some_and(|t| t.contains(&"integer".into())),
            minimum: property["minimum"].as_f64(),
            maximum: property["maximum"].as_f64(),
            exclusive_minimum: property["exclusiveMinimum"].as_f64(),
            exclusive_maximum: property["exclusiveMaximum"].as_f64(),
            pointer,
        };
        let bounds = [field.minimum, field.maximum, field.exclusive_minimum, field.exclusive_maximum];
        if bounds.iter().any(Option::is_some) {
            out.push(field);
        }
    }
}

/// What a field needs beside it to be read at all: the fields that apply to one variant only
/// (`alpha` to `hht`...), a geometry's required fields, and a bearing large enough for a 10 mm
/// deep defect (the depth must stay below the ball diameter).
fn context_for(pointer: &str) -> Value {
    let geometry = |extra: Value| {
        let mut g = serde_json::json!({"balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55});
        g.as_object_mut().unwrap().extend(extra.as_object().unwrap().clone());
        serde_json::json!({"bearing": {"geometry": g}})
    };
    match pointer {
        "/fault/impact/restitution" | "/fault/impact/edge_stiffness_n_per_m1_5" => {
            serde_json::json!({"fault": {"impact": {"model": "edge"}}})
        }
        "/solver/alpha" => serde_json::json!({"solver": {"scheme": "hht"}}),
        "/solver/rho_inf" => serde_json::json!({"solver": {"scheme": "generalized_alpha"}}),
        // 100 balls of 1 mm fit on a 1 m pitch circle; a 200 mm ball fits under a 2 m one.
        "/bearing/geometry/balls" => {
            geometry(serde_json::json!({"ball_diameter_mm": 1.0, "pitch_diameter_mm": 1000.0}))
        }
        "/bearing/geometry/ball_diameter_mm" => geometry(serde_json::json!({"pitch_diameter_mm": 2000.0})),
        p if p.starts_with("/bearing/geometry/") => geometry(serde_json::json!({})),
        "/fault/depth_mm" => {
            geometry(serde_json::json!({"balls": 9, "ball_diameter_mm": 12.7, "pitch_diameter_mm": 65.0}))
        }
        _ => serde_json::json!({}),
    }
}

/// Fixed bounds a bound of the model shadows, so the bound itself is refused there: the value,
/// and the words the refusal must give instead.
const SHADOWED: &[(&str, f64, &str)] = &[
    // The step must resolve the ball-between-races mode, about a microsecond on any bearing.
    ("/solver/time_step_s", 1e-3, "ball"),
];

/// The pointers and messages `spall` refuses with `value` at `pointer` in the field's context
/// (parse, then normalise).
fn refused_at(pointer: &str, value: f64, integer: bool) -> Vec<(String, String)> {
    let mut request = context_for(pointer);
    let mut node = &mut request;
    let parts: Vec<&str> = pointer.trim_start_matches('/').split('/').collect();
    for part in &parts[..parts.len() - 1] {
        node = node.as_object_mut().unwrap().entry(part.to_string()).or_insert_with(|| serde_json::json!({}));
    }
    let leaf = if integer { serde_json::json!(value as i64) } else { serde_json::json!(value) };
    node.as_object_mut().unwrap().insert(parts[parts.len() - 1].to_string(), leaf);
    let bytes = serde_json::to_vec(&request).unwrap();
    match spall::sim::parse_json::<spall::sim::SimulationRequest>(&bytes) {
        Err(e) => vec![(e.pointer, e.message)],
        Ok(parsed) => match spall::sim::normalize(&parsed, &spall::sim::Limits::accepted()) {
            Ok(_) => Vec::new(),
            Err(errors) => errors.into_iter().map(|e| (e.pointer, e.message)).collect(),
        },
    }
}

/// The spec's bounds on the request's numbers (those reached through plain objects: not inside
/// lists or tagged variants such as `fault.size`) are the validator's own: a value just outside
/// an inclusive bound, and an exclusive bound itself, are refused at that field; an inclusive
/// bound is not (the configured limits, which vary by
/// deployment, are lifted here: `Limits::accepted()`; where a bound of the model shadows the fixed
/// one, `SHADOWED` says so and the refusal must name it). Schema-driven clients and the service agree.
#[test]
fn the_specs_bounds_on_request_numbers_are_the_validators() {
    let spec = generated();
    let schemas = &spec["components"]["schemas"];
    let mut fields = Vec::new();
    bounded_fields(schemas, &schemas["SimulationRequest"], "", &mut fields);
    assert!(fields.len() >= 30, "bounded numbers found: {fields:?}");
    let mut disagreements = Vec::new();
    for field in &fields {
        let step = |v: f64| if field.integer { 1.0 } else { v.abs().max(1e-12) * 1e-6 };
        let mut cases = Vec::new();
        if let Some(max) = field.maximum {
            cases.push((max, false));
            cases.push((max + step(max), true));
        }
        if let Some(min) = field.minimum {
            cases.push((min, false));
            cases.push((min - step(min), true));
        }
        if let Some(bound) = field.exclusive_minimum {
            cases.push((bound, true));
        }
        if let Some(bound) = field.exclusive_maximum {
            cases.push((bound, true));
        }
        for (value, outside) in cases {
            let refusals = refused_at(&field.pointer, value, field.integer);
            let here: Vec<&String> = refusals.iter().filter(|(p, _)| *p == field.pointer).map(|(_, m)| m).collect();
            if let Some((_, _, words)) = SHADOWED.iter().find(|(p, v, _)| *p == field.pointer && *v == value) {
                assert!(
                    here.iter().any(|m| m.contains(words)),
                    "{} = {value}: {here:?} does not say {words:?}",
                    field.pointer
                );
                continue;
            }
            let refused = !here.is_empty();
            if refused != outside {
                disagreements.push(format!(
                    "{} = {value}: the spec says {}, spall {}",
                    field.pointer,
                    if outside { "invalid" } else { "valid" },
                    if refused { format!("refuses it there: {here:?}") } else { "accepts it".into() }
                ));
            }
        }
    }
    assert!(disagreements.is_empty(), "spec and validator disagree:\n{}", disagreements.join("\n"));
}
