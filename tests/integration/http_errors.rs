//! Bad requests: each gets the right 4xx problem document, with a pointer where a field is at fault,
//! and the server keeps serving.

use crate::common::*;
use serde_json::{Value, json};

/// One bad request and what it must get.
struct Case {
    name: &'static str,
    method: &'static str,
    path: String,
    content_type: Option<&'static str>,
    headers: Vec<(&'static str, String)>,
    body: Option<Vec<u8>>,
    status: u16,
    slug: &'static str,
    /// The pointer one of `errors` must carry (None: no field is at fault).
    pointer: Option<&'static str>,
}

fn case(name: &'static str, method: &'static str, path: impl Into<String>, status: u16, slug: &'static str) -> Case {
    Case {
        name,
        method,
        path: path.into(),
        content_type: None,
        headers: Vec::new(),
        body: None,
        status,
        slug,
        pointer: None,
    }
}

fn post_json(name: &'static str, body: &str, status: u16, slug: &'static str, pointer: Option<&'static str>) -> Case {
    Case {
        content_type: Some("application/json"),
        body: Some(body.as_bytes().to_vec()),
        pointer,
        ..case(name, "POST", "/v1/simulations", status, slug)
    }
}

fn at(mut c: Case, pointer: &'static str) -> Case {
    c.pointer = Some(pointer);
    c
}

#[tokio::test]
async fn bad_requests_get_the_right_problem_and_the_server_keeps_serving() {
    let mut config = test_config();
    config.server.body_limit_bytes = 1 << 20;
    let server = start(config, sine_work(256, None)).await;
    let (_, job) = post(&server, &json!({"output": {"duration_s": 0.1}})).await;
    let id = job["id"].as_str().unwrap().to_string();
    wait_status(&server, &id, |s| s["status"] == "succeeded").await;
    let series = format!("/v1/simulations/{id}/series");
    let spectrum = format!("/v1/simulations/{id}/spectrum");
    let unknown_id = "0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10";
    let upload = "/v1/analyses?bearing=6205-2RS%20JEM&shaft_speed_rpm=1797";
    // A valid JSON analysis (1 s of a 3 kHz carrier at 12 kHz), for variations with one thing wrong.
    let carrier: Vec<f64> =
        (0..12_000).map(|i| (2.0 * std::f64::consts::PI * 3000.0 * i as f64 / 12_000.0).sin()).collect();
    let analysis = json!({"samples": carrier, "sample_rate_hz": 12000, "unit": "g",
        "bearing": {"designation": "6205-2RS JEM"}, "shaft_speed_rpm": 1797, "band_hz": [2000, 5000]});
    let analysis_json = analysis.to_string();
    let analysis_with = |pointer: &str, value: Value| {
        let mut v = analysis.clone();
        *v.pointer_mut(pointer).unwrap() = value;
        v.to_string().into_bytes()
    };

    let cases = vec![
        // The body of POST /v1/simulations
        post_json("malformed JSON", r#"{"seed": 1"#, 400, "malformed-body", None),
        post_json("trailing characters", r#"{} x"#, 400, "malformed-body", None),
        post_json("not an object", "[]", 422, "validation", None),
        post_json("null body", "null", 422, "validation", None),
        Case {
            content_type: Some("text/plain"),
            body: Some(b"{}".to_vec()),
            ..case("wrong content type", "POST", "/v1/simulations", 415, "unsupported-media-type")
        },
        Case {
            body: Some(b"{}".to_vec()),
            ..case("no content type", "POST", "/v1/simulations", 415, "unsupported-media-type")
        },
        post_json(
            "wrong type",
            r#"{"operating": {"shaft_speed_rpm": "fast"}}"#,
            422,
            "validation",
            Some("/operating/shaft_speed_rpm"),
        ),
        post_json("unknown top-level field", r#"{"sed": 3}"#, 422, "validation", None),
        post_json(
            "unknown nested field",
            r#"{"operating": {"shaft_speed": 2100}}"#,
            422,
            "validation",
            Some("/operating"),
        ),
        post_json(
            "zero speed",
            r#"{"operating": {"shaft_speed_rpm": 0}}"#,
            422,
            "validation",
            Some("/operating/shaft_speed_rpm"),
        ),
        post_json(
            "negative load",
            r#"{"operating": {"radial_load_n": -100}}"#,
            422,
            "validation",
            Some("/operating/radial_load_n"),
        ),
        post_json(
            "NaN as a string",
            r#"{"operating": {"radial_load_n": "NaN"}}"#,
            422,
            "validation",
            Some("/operating/radial_load_n"),
        ),
        post_json(
            "huge number",
            r#"{"operating": {"radial_load_n": 1e400}}"#,
            422,
            "validation",
            Some("/operating/radial_load_n"),
        ),
        post_json("negative seed", r#"{"seed": -1}"#, 422, "validation", Some("/seed")),
        post_json(
            "unknown designation",
            r#"{"bearing": {"designation": "6999-ZZ"}}"#,
            422,
            "validation",
            Some("/bearing/designation"),
        ),
        post_json(
            "roller bearing",
            r#"{"bearing": {"designation": "ZA-2115"}}"#,
            422,
            "validation",
            Some("/bearing/designation"),
        ),
        post_json(
            "two balls",
            r#"{"bearing": {"geometry": {"balls": 2, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55}}}"#,
            422,
            "validation",
            Some("/bearing/geometry/balls"),
        ),
        post_json(
            "defect longer than half a ball",
            r#"{"fault": {"size": {"law": "constant", "size_mm": 5}}}"#,
            422,
            "validation",
            Some("/fault/size/size_mm"),
        ),
        post_json(
            "time step far too large",
            r#"{"solver": {"time_step_s": 0.01}}"#,
            422,
            "validation",
            Some("/solver/time_step_s"),
        ),
        post_json(
            "time step above the ball mode's limit",
            r#"{"solver": {"time_step_s": 5e-6}}"#,
            422,
            "validation",
            Some("/solver/time_step_s"),
        ),
        post_json(
            "defect just past half a ball",
            r#"{"fault": {"size": {"law": "constant", "size_mm": 4.0}}}"#,
            422,
            "validation",
            Some("/fault/size"),
        ),
        post_json(
            "roller bearing by geometry",
            r#"{"bearing": {"geometry": {"kind": "roller", "balls": 12, "ball_diameter_mm": 8, "pitch_diameter_mm": 40}}}"#,
            422,
            "validation",
            Some("/bearing/geometry/kind"),
        ),
        post_json(
            "duration over the limit",
            r#"{"output": {"duration_s": 1000}}"#,
            422,
            "validation",
            Some("/output/duration_s"),
        ),
        post_json("zero duration", r#"{"output": {"duration_s": 0}}"#, 422, "validation", Some("/output/duration_s")),
        post_json(
            "sample rate over the limit",
            r#"{"output": {"sample_rate_hz": 1e7}}"#,
            422,
            "validation",
            Some("/output/sample_rate_hz"),
        ),
        post_json(
            "zero sample rate",
            r#"{"output": {"sample_rate_hz": 0}}"#,
            422,
            "validation",
            Some("/output/sample_rate_hz"),
        ),
        post_json(
            "steps per job over the limit",
            r#"{"output": {"duration_s": 20}, "solver": {"time_step_s": 1e-8}}"#,
            422,
            "validation",
            Some("/output/duration_s"),
        ),
        post_json(
            "too many channels",
            r#"{"output": {"channels": ["accel_x","accel_y","vel_x","vel_y","disp_x","disp_y","fault_size_mm","accel_x"]}}"#,
            422,
            "validation",
            Some("/output/channels"),
        ),
        post_json(
            "bad channel",
            r#"{"output": {"channels": ["accel_y", "accel_q"]}}"#,
            422,
            "validation",
            Some("/output/channels/1"),
        ),
        post_json("unknown preset", r#"{"preset": "zheng2025"}"#, 422, "validation", Some("/preset")),
        Case {
            content_type: Some("application/json"),
            body: Some(format!(r#"{{"seed": 1, "pad": "{}"}}"#, "x".repeat(2 << 20)).into_bytes()),
            ..case("body too large", "POST", "/v1/simulations", 413, "payload-too-large")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(b"{}".to_vec()),
            headers: vec![("Idempotency-Key", "k".repeat(300))],
            ..case("idempotency key too long", "POST", "/v1/simulations", 400, "invalid-parameter")
        },
        // Ids, listing parameters
        at(case("bad id", "GET", "/v1/simulations/not-a-uuid", 400, "invalid-parameter"), "/id"),
        case("unknown id", "GET", format!("/v1/simulations/{unknown_id}"), 404, "not-found"),
        at(case("bad id on delete", "DELETE", "/v1/simulations/42", 400, "invalid-parameter"), "/id"),
        at(case("limit zero", "GET", "/v1/simulations?limit=0", 422, "validation"), "/limit"),
        at(case("limit not a number", "GET", "/v1/simulations?limit=abc", 422, "validation"), "/limit"),
        at(case("negative limit", "GET", "/v1/simulations?limit=-1", 422, "validation"), "/limit"),
        at(case("bad cursor", "GET", "/v1/simulations?cursor=zzz", 422, "validation"), "/cursor"),
        at(case("unknown status filter", "GET", "/v1/simulations?status=done", 422, "validation"), "/status"),
        at(case("unknown list parameter", "GET", "/v1/simulations?colour=red", 400, "invalid-parameter"), "/colour"),
        at(case("repeated limit", "GET", "/v1/simulations?limit=1&limit=2", 400, "invalid-parameter"), "/limit"),
        at(
            case("repeated status", "GET", "/v1/simulations?status=running&status=queued", 400, "invalid-parameter"),
            "/status",
        ),
        // Series
        at(case("bad format", "GET", format!("{series}?format=mp3"), 422, "validation"), "/format"),
        at(
            case("repeated format", "GET", format!("{series}?format=csv&format=csv"), 400, "invalid-parameter"),
            "/format",
        ),
        at(case("channel not in the job", "GET", format!("{series}?channels=accel_q"), 422, "validation"), "/channels"),
        at(
            case("channel listed twice", "GET", format!("{series}?channels=accel_x,accel_x"), 422, "validation"),
            "/channels",
        ),
        at(case("negative start", "GET", format!("{series}?start_s=-1"), 422, "validation"), "/start_s"),
        at(case("end before start", "GET", format!("{series}?start_s=0.05&end_s=0.01"), 422, "validation"), "/end_s"),
        at(case("end past the signal", "GET", format!("{series}?end_s=100"), 422, "validation"), "/end_s"),
        at(case("start not a number", "GET", format!("{series}?start_s=soon"), 422, "validation"), "/start_s"),
        case("series of an unknown job", "GET", format!("/v1/simulations/{unknown_id}/series"), 404, "not-found"),
        Case {
            headers: vec![("Last-Event-ID", "abc".into())],
            pointer: Some("/Last-Event-ID"),
            ..case("bad Last-Event-ID", "GET", format!("/v1/simulations/{id}/events"), 400, "invalid-parameter")
        },
        // Spectrum
        at(case("bad kind", "GET", format!("{spectrum}?kind=wavelet"), 422, "validation"), "/kind"),
        at(case("bad spectrum channel", "GET", format!("{spectrum}?channel=accel_q"), 422, "validation"), "/channel"),
        at(
            case(
                "band above Nyquist",
                "GET",
                format!("{spectrum}?band_low_hz=1000&band_high_hz=20000"),
                422,
                "validation",
            ),
            "/band_high_hz",
        ),
        at(
            case("inverted band", "GET", format!("{spectrum}?band_low_hz=5000&band_high_hz=1000"), 422, "validation"),
            "/band_high_hz",
        ),
        at(case("half a band", "GET", format!("{spectrum}?band_low_hz=1000"), 422, "validation"), "/band_high_hz"),
        at(
            case(
                "band narrower than a bin",
                "GET",
                format!("{spectrum}?band_low_hz=1000&band_high_hz=1001"),
                422,
                "validation",
            ),
            "/band_high_hz",
        ),
        at(case("max_hz above Nyquist", "GET", format!("{spectrum}?max_hz=13000"), 422, "validation"), "/max_hz"),
        at(case("zero harmonics", "GET", format!("{spectrum}?harmonics=0"), 422, "validation"), "/harmonics"),
        at(case("harmonics not a number", "GET", format!("{spectrum}?harmonics=all"), 422, "validation"), "/harmonics"),
        at(case("repeated kind", "GET", format!("{spectrum}?kind=fft&kind=fft"), 400, "invalid-parameter"), "/kind"),
        case("unknown spectrum parameter", "GET", format!("{spectrum}?window=hann"), 400, "invalid-parameter"),
        case("spectrum of an unknown job", "GET", format!("/v1/simulations/{unknown_id}/spectrum"), 404, "not-found"),
        // Analyses
        Case {
            body: Some(b"1\n2\n".to_vec()),
            ..case("analysis without content type", "POST", "/v1/analyses", 415, "unsupported-media-type")
        },
        Case {
            content_type: Some("image/png"),
            body: Some(vec![0x89, b'P', b'N', b'G']),
            ..case("analysis of a picture", "POST", "/v1/analyses", 415, "unsupported-media-type")
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n".to_vec()),
            pointer: Some("/bearing"),
            ..case("upload without its parameters", "POST", "/v1/analyses", 422, "validation")
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n".to_vec()),
            pointer: Some("/unit"),
            ..case("upload in an unknown unit", "POST", format!("{upload}&unit=furlongs"), 422, "validation")
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n".to_vec()),
            pointer: Some("/bearing"),
            ..case(
                "upload of an unknown bearing",
                "POST",
                "/v1/analyses?bearing=6999&shaft_speed_rpm=1797&unit=g",
                422,
                "validation",
            )
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n3\n".to_vec()),
            pointer: Some("/sample_rate_hz"),
            ..case("CSV without a sample rate", "POST", format!("{upload}&unit=g"), 422, "validation")
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n3\n".to_vec()),
            ..case("a recording too short", "POST", format!("{upload}&unit=g&sample_rate_hz=12000"), 422, "validation")
        },
        Case {
            content_type: Some("audio/wav"),
            body: Some(b"RIFF\x10\0\0\0WAVEjunk".to_vec()),
            ..case("a corrupt WAV", "POST", format!("{upload}&unit=g"), 422, "validation")
        },
        Case {
            content_type: Some("text/csv"),
            body: Some(b"1\n2\n".to_vec()),
            ..case("unknown upload parameter", "POST", format!("{upload}&unit=g&colour=red"), 400, "invalid-parameter")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(analysis_json.clone().into_bytes()),
            pointer: Some("/bearing"),
            ..case("JSON analysis with query parameters", "POST", format!("{upload}&unit=g"), 400, "invalid-parameter")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(b"{\"samplez\": [1, 2]}".to_vec()),
            ..case("JSON analysis with an unknown field", "POST", "/v1/analyses", 422, "validation")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(analysis_with("/unit", json!("parsecs"))),
            pointer: Some("/unit"),
            ..case("JSON analysis in an unknown unit", "POST", "/v1/analyses", 422, "validation")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(analysis_with("/shaft_speed_rpm", json!(-5))),
            pointer: Some("/shaft_speed_rpm"),
            ..case("JSON analysis at a negative speed", "POST", "/v1/analyses", 422, "validation")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(analysis_with("/band_hz/1", json!(7000))),
            pointer: Some("/band_hz/1"),
            ..case("JSON analysis band above Nyquist", "POST", "/v1/analyses", 422, "validation")
        },
        Case {
            content_type: Some("application/json"),
            body: Some(analysis_with("/bearing/designation", json!("6999"))),
            pointer: Some("/bearing/designation"),
            ..case("JSON analysis of an unknown bearing", "POST", "/v1/analyses", 422, "validation")
        },
        // Bearings
        case("unknown bearing", "GET", "/v1/bearings/6999", 404, "not-found"),
        at(
            case("frequencies without speed", "GET", "/v1/bearings/UER204/frequencies", 422, "validation"),
            "/shaft_speed_rpm",
        ),
        at(
            case("negative speed", "GET", "/v1/bearings/UER204/frequencies?shaft_speed_rpm=-5", 422, "validation"),
            "/shaft_speed_rpm",
        ),
        at(
            case("NaN speed", "GET", "/v1/bearings/UER204/frequencies?shaft_speed_rpm=NaN", 422, "validation"),
            "/shaft_speed_rpm",
        ),
        at(
            case("infinite speed", "GET", "/v1/bearings/UER204/frequencies?shaft_speed_rpm=inf", 422, "validation"),
            "/shaft_speed_rpm",
        ),
        at(
            case(
                "speed not a number",
                "GET",
                "/v1/bearings/UER204/frequencies?shaft_speed_rpm=fast",
                422,
                "validation",
            ),
            "/shaft_speed_rpm",
        ),
        // Routing
        case("missing route", "GET", "/v2/simulations", 404, "not-found"),
        case("wrong method", "PUT", "/v1/simulations", 405, "method-not-allowed"),
        case("wrong method on the catalog", "DELETE", "/v1/bearings", 405, "method-not-allowed"),
    ];
    assert!(cases.len() >= 30, "{} cases", cases.len());

    let mut seen = std::collections::HashSet::new();
    for c in &cases {
        assert!(seen.insert(c.name), "case {} twice", c.name);
        let method = reqwest::Method::from_bytes(c.method.as_bytes()).unwrap();
        let mut request = server.client.request(method, server.url(&c.path));
        if let Some(ct) = c.content_type {
            request = request.header("content-type", ct);
        }
        for (k, v) in &c.headers {
            request = request.header(*k, v);
        }
        if let Some(body) = &c.body {
            request = request.body(body.clone());
        }
        let response = request.send().await.unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let status = response.status().as_u16();
        let content_type = response.headers().get("content-type").map(|v| v.to_str().unwrap().to_string());
        let text = response.text().await.unwrap();
        assert_eq!(status, c.status, "{}: {text}", c.name);
        assert_eq!(content_type.as_deref(), Some("application/problem+json"), "{}", c.name);
        let problem: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}: {text}", c.name));
        assert_eq!(problem["type"], format!("https://spall.dev/problems/{}", c.slug), "{}: {text}", c.name);
        assert_eq!(problem["status"], c.status, "{}", c.name);
        assert!(problem["title"].is_string() && problem["detail"].is_string(), "{}: {text}", c.name);
        assert_eq!(problem["instance"], c.path.split('?').next().unwrap(), "{}", c.name);
        assert!(!text.contains("panicked") && !text.contains("src/"), "{}: internals shown: {text}", c.name);
        if let Some(pointer) = c.pointer {
            let pointers: Vec<&str> = problem["errors"]
                .as_array()
                .map(|a| a.iter().filter_map(|e| e["pointer"].as_str()).collect())
                .unwrap_or_default();
            assert!(
                pointers.iter().any(|p| p.starts_with(pointer)),
                "{}: pointers {pointers:?}, wanted {pointer}",
                c.name
            );
        }
        // After every bad request the server still answers.
        let health = server.client.get(server.url("/healthz")).send().await.unwrap();
        assert_eq!(health.status(), 200, "after {}", c.name);
    }

    // A value that does not parse and one out of range get the same explanation, with the range.
    for query in ["limit=-1", "limit=0", "limit=abc"] {
        let (code, p) = get_json(&server, &format!("/v1/simulations?{query}")).await;
        assert_eq!(code, 422, "{query}: {p}");
        assert!(p["errors"][0]["message"].as_str().unwrap().contains("an integer in 1..=100"), "{query}: {p}");
    }

    // Limits are refused with the limit named, by its config key and value.
    let (_, p) = post(&server, &json!({"output": {"duration_s": 1000}})).await;
    assert!(p["errors"][0]["message"].as_str().unwrap().contains("20"), "{p}");
    let eight = ["accel_x", "accel_y", "vel_x", "vel_y", "disp_x", "disp_y", "fault_size_mm", "accel_x"];
    for (request, name, limit) in [
        (json!({"output": {"duration_s": 21}}), "limits.max_duration_s", 20.0),
        (json!({"output": {"duration_s": 20}, "solver": {"time_step_s": 1e-8}}), "limits.max_steps_per_job", 5e7),
        (json!({"output": {"sample_rate_hz": 1e7}}), "limits.max_sample_rate_hz", 204800.0),
        (json!({"output": {"sample_rate_hz": 10}}), "limits.min_sample_rate_hz", 1000.0),
        (json!({"output": {"settle_s": 3}}), "limits.max_settle_s", 2.0),
        (json!({"output": {"channels": eight}}), "limits.max_channels", 7.0),
    ] {
        let (code, p) = post(&server, &request).await;
        assert_eq!((code, p["limit_name"].as_str(), p["limit"].as_f64()), (422, Some(name), Some(limit)), "{p}");
        assert_eq!(p["type"], "https://spall.dev/problems/validation", "{p}");
    }
    let (_, p) = post(&server, &json!({"output": {"duration_s": 0}})).await;
    assert!(p.get("limit_name").is_none(), "a zero duration is no limit: {p}");
    let big = server
        .client
        .post(server.url("/v1/simulations"))
        .header("content-type", "application/json")
        .body(vec![b' '; 2 << 20])
        .send()
        .await
        .unwrap();
    let p: Value = big.json().await.unwrap();
    assert_eq!(p["limit_name"], "server.body_limit_bytes");
    assert_eq!(p["limit"], (1 << 20) as f64);

    // The valid analysis those variations came from is analysed.
    let r = server
        .client
        .post(server.url("/v1/analyses"))
        .header("content-type", "application/json")
        .body(analysis_json.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    // A time step the ball mode does not allow: refused with the step asked for, the largest allowed
    // and the mode (MODEL.md §6).
    let (_, p) = post(&server, &json!({"solver": {"time_step_s": 5e-6}})).await;
    let message = p["errors"][0]["message"].as_str().unwrap();
    assert!(message.starts_with("time step 5") && message.contains("exceeds 2.03 us"), "{p}");
    assert!(message.contains("ball-between-races mode at 7") && message.contains("kHz is not resolved"), "{p}");

    // A signal too short to analyse (128 samples, under the 256 an analysis needs): no parameter is at fault.
    let (_, tiny) = post(&server, &json!({"output": {"duration_s": 0.005}})).await;
    let tiny = tiny["id"].as_str().unwrap().to_string();
    wait_status(&server, &tiny, |s| s["status"] == "succeeded").await;
    let (code, p) = get_json(&server, &format!("/v1/simulations/{tiny}/spectrum")).await;
    assert_eq!((code, p["type"].as_str()), (422, Some("https://spall.dev/problems/unanalysable-signal")), "{p}");
    assert!(p["detail"].as_str().unwrap().contains("256"), "{p}");

    // The job made at the start is untouched and still streams.
    let r = server.client.get(server.url(&series)).send().await.unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await;
}

/// POSTs raw bytes as JSON to `path`; returns (status, body).
async fn post_raw(server: &TestServer, path: &str, body: Vec<u8>) -> (u16, Value) {
    let r = server.client.post(server.url(path)).header("content-type", "application/json").body(body).send().await;
    let r = r.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap())
}

fn messages(problem: &Value) -> Vec<String> {
    problem["errors"].as_array().unwrap().iter().map(|e| e["message"].as_str().unwrap().to_string()).collect()
}

#[tokio::test]
async fn oversized_lists_and_echoed_input_give_small_problems_with_their_pointer() {
    let server = start(test_config(), sine_work(256, None)).await;
    // Two million channel entries (about 20 MB): one error naming the limit, not one per entry.
    let channels = vec!["\"accel_x\""; 2_000_000].join(",");
    let body = format!(r#"{{"output":{{"channels":[{channels}]}}}}"#).into_bytes();
    let (code, p) = post_raw(&server, "/v1/simulations", body).await;
    assert_eq!(code, 422, "{p}");
    let errors = p["errors"].as_array().unwrap();
    assert_eq!(errors.len(), 1, "{}", &p.to_string()[..500]);
    assert_eq!(errors[0]["pointer"], "/output/channels");
    assert!(errors[0]["message"].as_str().unwrap().contains("limits.max_channels"), "{p}");

    // A 20 MB designation is quoted in 64 characters with its length, and keeps its pointer.
    let long = "X".repeat(20_000_000);
    let body = serde_json::to_vec(&json!({"bearing": {"designation": long}})).unwrap();
    let (code, p) = post_raw(&server, "/v1/simulations", body).await;
    assert_eq!(code, 422);
    assert_eq!(
        p["type"],
        "https://spall.dev/problems/validation",
        "{}",
        &p.to_string()[..300.min(p.to_string().len())]
    );
    assert_eq!(p["errors"][0]["pointer"], "/bearing/designation");
    let message = &messages(&p)[0];
    assert!(message.len() < 300 && message.contains("(20000000 characters)"), "{message}");

    // The same for a preset name, a channel name (serde's message) and an analysis unit.
    // (The message lists the known presets: ten names since the CWRU classes joined.)
    let (_, p) = post(&server, &json!({"preset": "p".repeat(100_000)})).await;
    assert!(messages(&p)[0].len() < 400 && messages(&p)[0].contains("(100000 characters)"), "{p}");
    let (_, p) = post(&server, &json!({"output": {"channels": ["c".repeat(100_000)]}})).await;
    assert_eq!(p["errors"][0]["pointer"], "/output/channels/0");
    assert!(messages(&p)[0].len() < 400 && messages(&p)[0].contains("(100000 characters)"), "{p}");
    let samples: Vec<f64> = (0..4096).map(|i| (i as f64 * 0.7).sin()).collect();
    let analysis = json!({"samples": samples, "sample_rate_hz": 12000, "unit": "u".repeat(100_000),
        "bearing": {"designation": "6205-2RS JEM"}, "shaft_speed_rpm": 1797});
    let (code, p) = post_raw(&server, "/v1/analyses", analysis.to_string().into_bytes()).await;
    assert_eq!((code, p["errors"][0]["pointer"].as_str()), (422, Some("/unit")), "{p}");
    assert!(messages(&p)[0].len() < 400 && messages(&p)[0].contains("(100000 characters)"), "{p}");
    server.shutdown().await;
}

#[tokio::test]
async fn numbers_in_messages_are_compact() {
    let server = start(test_config(), sine_work(256, None)).await;
    let (_, p) = post(&server, &json!({"operating": {"shaft_speed_rpm": 1e308}})).await;
    assert_eq!(messages(&p), ["1e308 rpm is outside the allowed range [10, 30000] rpm"]);
    let (_, p) = post(&server, &json!({"output": {"duration_s": 1e300, "noise_rms_m_s2": 1e200}})).await;
    let m = messages(&p);
    assert!(m.iter().any(|m| m.starts_with("1e300 s exceeds the limit of ") && m.len() < 40), "{m:?}");
    assert!(m.iter().any(|m| m == "1e200 m/s^2 is outside the allowed range [0, 10000] m/s^2"), "{m:?}");
    // A unitless quantity has no stray spaces.
    let (_, p) = post(&server, &json!({"solver": {"gamma": 0}})).await;
    assert!(messages(&p).contains(&"0 is outside the allowed range [0.5, 1]".to_string()), "{p}");
    // A sample that overflows on the way to m/s^2 says so.
    let mut samples: Vec<f64> = (0..4096).map(|i| (i as f64 * 0.7).sin()).collect();
    samples[0] = 1e308;
    let analysis = json!({"samples": samples, "sample_rate_hz": 12000, "unit": "g",
        "bearing": {"designation": "6205-2RS JEM"}, "shaft_speed_rpm": 1797});
    let (code, p) = post_raw(&server, "/v1/analyses", analysis.to_string().into_bytes()).await;
    assert_eq!(code, 422, "{p}");
    let m = &messages(&p)[0];
    assert!(m.contains("sample 0 (1e308 g) overflows when converted to SI"), "{m}");
    // A query parameter of a raw upload.
    let csv: String = samples[1..].iter().map(|x| format!("{x}\n")).collect();
    let r = server
        .client
        .post(server.url("/v1/analyses?bearing=6205-2RS%20JEM&shaft_speed_rpm=1e308&unit=g&sample_rate_hz=12000"))
        .header("content-type", "text/csv")
        .body(csv)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert!(messages(&p)[0].contains("1e308 rpm"), "{p}");
    server.shutdown().await;
}

#[tokio::test]
async fn design_md_example_is_accepted() {
    let server = start(test_config(), sine_work(256, None)).await;
    // DESIGN.md's "The simulation request" example, copied verbatim.
    let body = include_str!("fixtures/design_md_request.json");
    let (code, job) = post_raw(&server, "/v1/simulations", body.as_bytes().to_vec()).await;
    assert_eq!(code, 202, "{job}");
    let output = &job["request"]["output"];
    assert_eq!(output["noise_rms_m_s2"], 0.0, "{job}");
    assert_eq!(job["request"]["fault"]["impact"], json!({"model": "none", "restitution": 0.6}), "{job}");
    server.shutdown().await;
}

#[tokio::test]
async fn an_upload_over_max_upload_samples_is_refused_naming_the_limit() {
    let mut config = test_config();
    config.limits.max_upload_samples = 1000;
    let server = start(config, sine_work(256, None)).await;
    let signal: Vec<f64> = (0..1001).map(|i| (i as f64 * 0.3).sin()).collect();
    let csv: String = signal.iter().map(|v| format!("{v}\n")).collect();
    let query = "/v1/analyses?bearing=UER204&shaft_speed_rpm=2100&unit=m/s%5E2&sample_rate_hz=25600";
    let raw = server.client.post(server.url(query)).header("content-type", "text/csv").body(csv).send().await.unwrap();
    let json = server
        .client
        .post(server.url("/v1/analyses"))
        .json(&json!({"bearing": {"designation": "UER204"}, "shaft_speed_rpm": 2100, "unit": "m/s^2", "sample_rate_hz": 25600,
            "samples": signal}))
        .send()
        .await
        .unwrap();
    for response in [raw, json] {
        assert_eq!(response.status(), 422);
        let p: Value = response.json().await.unwrap();
        assert_eq!(
            (p["limit_name"].as_str(), p["limit"].as_f64()),
            (Some("limits.max_upload_samples"), Some(1000.0)),
            "{p}"
        );
        assert!(p["errors"][0]["message"].as_str().unwrap().contains("1001 samples"), "{p}");
    }
    // One sample fewer is analysed.
    let fewer: String = signal[..1000].iter().map(|v| format!("{v}\n")).collect();
    let r = server.client.post(server.url(query)).header("content-type", "text/csv").body(fewer).send().await.unwrap();
    assert_eq!(r.status(), 200);
    server.shutdown().await;
}
