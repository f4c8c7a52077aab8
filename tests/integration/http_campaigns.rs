//! Campaigns over HTTP with the real solver: a sweep and a life run end to end, their manifests label
//! every record (checked against the bearing endpoint and the axes), a campaign and its seed give the
//! same signals again, refusals name the axis values and the limits, and a campaign is cancelled and
//! then deleted with its records.

use crate::common::*;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

async fn post_campaign(server: &TestServer, body: &Value) -> (u16, Value, Option<String>) {
    let r = server.client.post(server.url("/v1/campaigns")).json(body).send().await.unwrap();
    let status = r.status().as_u16();
    let location = r.headers().get("location").map(|l| l.to_str().unwrap().to_string());
    (status, r.json().await.unwrap(), location)
}

/// Polls the campaign until it is in a terminal status (bounded), returning its status document.
async fn wait_campaign(server: &TestServer, id: &str) -> Value {
    for _ in 0..12_000 {
        let (code, s) = get_json(server, &format!("/v1/campaigns/{id}")).await;
        assert_eq!(code, 200, "{s}");
        if ["succeeded", "failed", "cancelled"].contains(&s["status"].as_str().unwrap()) {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("campaign {id} never finished");
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_runs_end_to_end_and_its_manifest_labels_every_record() {
    let server = start_real(test_config()).await;
    let (code, accepted, location) = post_campaign(&server, &six_record_sweep(7)).await;
    assert_eq!(code, 202, "{accepted}");
    let id = accepted["id"].as_str().unwrap().to_string();
    assert_eq!(location.as_deref(), Some(format!("/v1/campaigns/{id}").as_str()));
    assert_eq!((accepted["kind"].as_str(), accepted["records"].as_u64()), (Some("sweep"), Some(6)));
    assert_eq!(accepted["counts"]["queued"], 6);
    assert_eq!(accepted["request"]["design"]["kind"], "grid");
    assert_eq!(accepted["axes"], json!(["/fault/size/size_mm", "/operating/shaft_speed_rpm"]));
    let done = wait_campaign(&server, &id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!((done["counts"]["succeeded"].as_u64(), f(&done["progress"])), (Some(6), 1.0));
    assert!(done["finished_at"].is_string() && done["eta_s"].is_null());

    let (code, manifest) = get_json(&server, &format!("/v1/campaigns/{id}/manifest")).await;
    assert_eq!(code, 200, "{manifest}");
    let rows = manifest["records"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    let columns: Vec<&str> =
        manifest["columns"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    for needed in [
        "index",
        "id",
        "status",
        "seed",
        "/fault/size/size_mm",
        "/operating/shaft_speed_rpm",
        "fault_location",
        "fault_size_mm",
        "shaft_speed_rpm",
        "radial_load_n",
        "bpfo_hz",
        "bpfi_hz",
        "bsf_hz",
        "ftf_hz",
        "accel_y.rms_m_s2",
        "accel_y.peak_m_s2",
        "accel_y.kurtosis",
        "accel_y.crest_factor",
        "accel_y.verdict",
    ] {
        assert!(columns.contains(&needed), "{needed} missing from {columns:?}");
    }
    // Only a life has a trend.
    assert!(done["links"].get("trend").is_none(), "{done}");
    let (code, p) = get_json(&server, &format!("/v1/campaigns/{id}/trend")).await;
    assert_eq!((code, p["type"].as_str()), (409, Some("https://spall.dev/problems/campaign-kind")), "{p}");
    let mut seeds = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        // The grid's order: the size varies slowest, the speed fastest; the range's ends are exact.
        let (size, speed) = ([0.1, 0.3][i / 3], [1200.0, 1800.0, 2400.0][i % 3]);
        assert_eq!((row["index"].as_u64(), row["status"].as_str()), (Some(i as u64), Some("succeeded")));
        assert_eq!((f(&row["/fault/size/size_mm"]), f(&row["fault_size_mm"])), (size, size));
        assert_eq!((f(&row["/operating/shaft_speed_rpm"]), f(&row["shaft_speed_rpm"])), (speed, speed));
        assert_eq!((row["fault_location"].as_str(), f(&row["radial_load_n"])), (Some("outer"), 12000.0));
        // The ground truth is the bearing endpoint's kinematics at the record's speed.
        let (_, kin) = get_json(&server, &format!("/v1/bearings/UER204/frequencies?shaft_speed_rpm={speed}")).await;
        for key in ["bpfo_hz", "bpfi_hz", "bsf_hz", "ftf_hz"] {
            assert!((f(&row[key]) - f(&kin["frequencies"][key])).abs() < 1e-9, "{key}: {row} vs {kin}");
        }
        assert!(f(&row["accel_y.rms_m_s2"]) > 0.0 && f(&row["accel_y.kurtosis"]) > 0.0, "{row}");
        assert!(f(&row["accel_y.envelope_bpfo_m2_s4"]) > 0.0, "{row}");
        seeds.push(row["seed"].as_u64().unwrap());
        // Each record is an ordinary simulation that knows its campaign.
        let (code, record) = get_json(&server, &format!("/v1/simulations/{}", row["id"].as_str().unwrap())).await;
        assert_eq!(code, 200);
        assert_eq!(record["campaign"]["id"].as_str(), Some(id.as_str()));
        assert_eq!(record["campaign"]["index"], i as u64);
        assert_eq!(record["request"]["seed"].as_u64(), Some(seeds[i]));
        assert_eq!(f(&record["summary"]["accel_y"]["rms"]), f(&row["accel_y.rms_m_s2"]));
        // The verdict column is the record's own diagnosis (a 50 ms record: a verdict of some kind).
        assert_eq!(record["summary"]["accel_y"]["diagnosis"]["verdict"], row["accel_y.verdict"]);
        assert!(row["accel_y.verdict"].is_string(), "{row}");
    }
    seeds.sort_unstable();
    seeds.dedup();
    assert_eq!(seeds.len(), 6, "every record has its own seed");
    assert!(seeds.iter().all(|&s| s < 1 << 53), "seeds stay exact in a double: {seeds:?}");
    // BPFO is proportional to the speed (rigid kinematics): 2400 rpm gives twice 1200's.
    assert!((f(&rows[2]["bpfo_hz"]) / f(&rows[0]["bpfo_hz"]) - 2.0).abs() < 1e-12);

    // CSV: the same table, a header of the same names.
    let r = server.client.get(server.url(&format!("/v1/campaigns/{id}/manifest?format=csv"))).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/csv"));
    let text = r.text().await.unwrap();
    let lines: Vec<&str> = text.trim_end().split("\r\n").collect();
    assert_eq!(lines.len(), 7, "{text}");
    assert_eq!(lines[0].split(',').collect::<Vec<_>>(), columns);
    for (line, row) in lines[1..].iter().zip(rows) {
        let cells: Vec<&str> = line.split(',').collect();
        for (name, cell) in columns.iter().zip(&cells) {
            match &row[*name] {
                // (The JSON was read without serde_json's float_roundtrip: within an ulp or two.)
                Value::Number(n) => {
                    let (csv, json) = (cell.parse::<f64>().unwrap(), n.as_f64().unwrap());
                    assert!((csv - json).abs() <= 1e-14 * json.abs(), "{name}: {csv} vs {json}");
                }
                Value::String(s) => assert_eq!(cell, s, "{name}"),
                other => panic!("{name}: {other}"),
            }
        }
    }
    let (_, list) = get_json(&server, "/v1/campaigns").await;
    assert_eq!(list["items"][0]["id"].as_str(), Some(id.as_str()));

    // The dataset: one float32 array per channel (records x samples) and the manifest's labels.
    let bytes = dataset(&server, &id).await;
    let arrays = crate::common::npz::read(&bytes);
    let names: Vec<&str> = arrays.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "accel_y",
            "index",
            "seed",
            "status",
            "fault_location",
            "samples",
            "fault_size_mm",
            "shaft_speed_rpm",
            "radial_load_n",
            "ftf_hz",
            "bsf_hz",
            "bpfo_hz",
            "bpfi_hz"
        ]
    );
    let array = |name: &str| arrays.iter().find(|a| a.name == name).unwrap();
    assert_eq!(array("accel_y").shape, [6, 1280], "6 records of 0.05 s at 25.6 kHz");
    let signals = array("accel_y").f32();
    for (i, row) in rows.iter().enumerate() {
        let url = server.url(&format!("/v1/simulations/{}/series?format=json", row["id"].as_str().unwrap()));
        let doc: Value = server.client.get(url).send().await.unwrap().json().await.unwrap();
        let series: Vec<f32> = doc["samples"]["accel_y"].as_array().unwrap().iter().map(|v| f(v) as f32).collect();
        assert_eq!(signals[i * 1280..(i + 1) * 1280], series[..], "record {i}'s row is its signal");
    }
    assert_eq!(array("index").i64(), (0..6).collect::<Vec<i64>>());
    assert_eq!(array("samples").i64(), [1280; 6]);
    assert_eq!(array("status").strings(), ["succeeded"; 6]);
    assert_eq!(array("fault_location").strings(), ["outer"; 6]);
    let manifest_seeds: Vec<u64> = rows.iter().map(|r| r["seed"].as_u64().unwrap()).collect();
    assert_eq!(array("seed").u64(), manifest_seeds);
    assert_eq!(array("fault_size_mm").f64(), [0.1, 0.1, 0.1, 0.3, 0.3, 0.3]);
    assert_eq!(array("shaft_speed_rpm").f64(), [1200.0, 1800.0, 2400.0, 1200.0, 1800.0, 2400.0]);
    for (i, bpfo) in array("bpfo_hz").f64().iter().enumerate() {
        assert!((bpfo - f(&rows[i]["bpfo_hz"])).abs() <= 1e-12 * bpfo);
    }
    assert_eq!(dataset(&server, &id).await, bytes, "read again, the same bytes");
    server.shutdown().await;
}

/// The campaign's `.npz`, whole.
async fn dataset(server: &TestServer, id: &str) -> Vec<u8> {
    let r = server.client.get(server.url(&format!("/v1/campaigns/{id}/dataset?format=npz"))).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/x-npz");
    r.bytes().await.unwrap().to_vec()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_same_campaign_and_seed_give_the_same_signals_and_another_seed_does_not() {
    let server = start_real(test_config()).await;
    let small = |seed: u64| {
        json!({"kind": "sweep",
               "base": {"output": {"duration_s": 0.02, "settle_s": 0.02, "channels": ["accel_y"], "noise_rms_m_s2": 0.5}},
               "axes": [{"pointer": "/operating/radial_load_n", "values": [6000, 6000]}],
               "seed": seed})
    };
    let mut signals = Vec::new();
    let mut seeds = Vec::new();
    let mut datasets = Vec::new();
    for seed in [3, 3, 4] {
        let (code, c, _) = post_campaign(&server, &small(seed)).await;
        assert_eq!(code, 202, "{c}");
        let id = c["id"].as_str().unwrap();
        // The dataset streams while the records run, and ends with the campaign.
        datasets.push(dataset(&server, id).await);
        assert_eq!(wait_campaign(&server, id).await["status"], "succeeded");
        let (_, manifest) = get_json(&server, &format!("/v1/campaigns/{id}/manifest")).await;
        let mut these = Vec::new();
        for row in manifest["records"].as_array().unwrap() {
            let url = server.url(&format!("/v1/simulations/{}/series?format=json", row["id"].as_str().unwrap()));
            let doc: Value = server.client.get(url).send().await.unwrap().json().await.unwrap();
            these.push(doc["samples"]["accel_y"].clone());
            seeds.push(row["seed"].as_u64().unwrap());
        }
        signals.push(these);
    }
    assert_eq!(signals[0], signals[1], "same campaign, same seed: the same samples");
    assert_eq!(datasets[0], datasets[1], "same campaign, same seed: the same .npz, byte for byte");
    assert_ne!(datasets[0], datasets[2]);
    assert_eq!(seeds[..2], seeds[2..4]);
    // Records whose parameters agree still differ: each has its own seed, so its own noise.
    assert_ne!(seeds[0], seeds[1]);
    assert_ne!(signals[0][0], signals[0][1]);
    assert_ne!(signals[2][0], signals[0][0], "another campaign seed, other signals");
    server.shutdown().await;
}

#[tokio::test]
async fn refusals_name_the_axis_values_and_the_limits() {
    let mut config = test_config();
    config.limits.max_campaign_records = 4;
    config.limits.max_campaign_steps = 1_000_000;
    let server = start(config, sine_work(256, None)).await;
    let with_axes = |axes: Value| json!({"kind": "sweep", "base": {"output": {"duration_s": 0.01}}, "axes": axes});
    let refused = |body: Value| {
        let server = &server;
        async move {
            let (code, problem, _) = post_campaign(server, &body).await;
            assert_eq!(code, 422, "{problem}");
            problem
        }
    };
    let pointers = |p: &Value| -> Vec<String> {
        p["errors"].as_array().unwrap().iter().map(|e| e["pointer"].as_str().unwrap().to_string()).collect()
    };
    let p = refused(with_axes(json!([{"pointer": "/operating/nowhere/x", "values": [1]}]))).await;
    assert_eq!(pointers(&p), ["/axes/0/pointer"]);
    let p = refused(with_axes(json!([{"pointer": "/seed", "values": [1], "range": {"from": 1, "to": 2, "count": 2}}])))
        .await;
    assert_eq!(pointers(&p), ["/axes/0/range"]);
    let p = refused(with_axes(json!([{"pointer": "/operating/shaft_speed_rpm", "range": {"from": 1000, "to": 2000}}])))
        .await;
    assert_eq!(pointers(&p), ["/axes/0/range/count"], "a grid needs a count");
    // One bad combination: the record is named by its axis values, the field by its place in the base.
    let p = refused(with_axes(json!([{"pointer": "/operating/shaft_speed_rpm", "values": [1200, 99999]}]))).await;
    assert_eq!(pointers(&p), ["/base/operating/shaft_speed_rpm"]);
    let message = p["errors"][0]["message"].as_str().unwrap();
    assert!(message.starts_with("record 1 (/operating/shaft_speed_rpm = 99999)"), "{message}");
    // A value of the wrong type is named too.
    let p = refused(with_axes(json!([{"pointer": "/operating/shaft_speed_rpm", "values": ["fast"]}]))).await;
    assert!(p["errors"][0]["message"].as_str().unwrap().contains("record 0"), "{p}");
    // Limits of the campaign as a whole, named with their values.
    let p = refused(with_axes(json!([{"pointer": "/seed", "values": [1, 2, 3, 4, 5]}]))).await;
    assert_eq!((p["limit_name"].as_str(), f(&p["limit"])), (Some("limits.max_campaign_records"), 4.0), "{p}");
    let p = refused(json!({"kind": "sweep", "base": {"output": {"duration_s": 0.5}},
        "axes": [{"pointer": "/seed", "values": [1, 2]}]}))
    .await;
    assert_eq!((p["limit_name"].as_str(), f(&p["limit"])), (Some("limits.max_campaign_steps"), 1e6), "{p}");
    // A simulation limit hit by a record is named as for a simulation.
    let p = refused(json!({"kind": "sweep", "base": {},
        "axes": [{"pointer": "/output/duration_s", "values": [0.01, 500]}]}))
    .await;
    assert_eq!(p["limit_name"], "limits.max_duration_s", "{p}");
    // A life needs the staged law; unknown fields are refused.
    let p = refused(json!({"kind": "life", "base": {"fault": {"size": {"law": "constant", "size_mm": 0.3}}}})).await;
    assert_eq!(pointers(&p), ["/base/fault/size"]);
    let p = refused(json!({"kind": "sweep", "base": {}, "axes": [], "extra": 1})).await;
    assert_eq!(pointers(&p), ["/extra"], "{p}");
    // Inside the base, a field's pointer is kept too.
    let p = refused(json!({"kind": "sweep", "base": {"output": {"duration_s": "long"}}, "axes": []})).await;
    assert_eq!(pointers(&p), ["/base/output/duration_s"], "{p}");
    let p = refused(json!({"kind": "life", "base": {}, "axes": []})).await;
    assert!(p["errors"][0]["message"].as_str().unwrap().contains("belong to a sweep"), "{p}");
    let (_, list) = get_json(&server, "/v1/campaigns").await;
    assert_eq!(list["items"], json!([]), "nothing refused was stored");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_life_runs_to_failure_and_its_remaining_life_counts_down() {
    let server = start_real(test_config()).await;
    let body = json!({"kind": "life",
        "base": {"preset": "zheng2024-outer-2100", "output": {"settle_s": 0.02, "channels": ["accel_y"]}},
        "life": {"snapshot_s": 0.05, "interval_s": 900, "stage_hours": [0.5, 0.5, 0.5], "max_duration_h": 4},
        "seed": 1});
    let (code, accepted, _) = post_campaign(&server, &body).await;
    assert_eq!(code, 202, "{accepted}");
    assert_eq!(accepted["request"]["life"]["failure_mm"], 0.8, "the law's end is the default failure size");
    let id = accepted["id"].as_str().unwrap();
    let done = wait_campaign(&server, id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let failure_h = f(&done["failure_h"]);
    let (_, manifest) = get_json(&server, &format!("/v1/campaigns/{id}/manifest")).await;
    let rows = manifest["records"].as_array().unwrap();
    assert!(rows.len() >= 3, "{} snapshots", rows.len());
    for (i, row) in rows.iter().enumerate() {
        assert!((f(&row["time_h"]) - 0.25 * i as f64).abs() < 1e-12, "{row}");
        // The last snapshot lies at or past the failure: nothing is left of its life.
        assert!((f(&row["rul_h"]) - (failure_h - f(&row["time_h"])).max(0.0)).abs() < 1e-9, "{row}");
        assert_eq!(f(&row["fault_size_mm"]), f(&row["/fault/size/size_mm"]));
    }
    let sizes: Vec<f64> = rows.iter().map(|r| f(&r["fault_size_mm"])).collect();
    assert!(sizes.windows(2).all(|w| w[1] >= w[0]), "faults never heal: {sizes:?}");
    assert!(sizes[sizes.len() - 1] >= 0.8 * (1.0 - 1e-9), "the last snapshot is at the failure size: {sizes:?}");
    assert!(f(&rows[rows.len() - 1]["time_h"]) >= failure_h && failure_h > f(&rows[rows.len() - 2]["time_h"]));
    // A 0.8 mm spall shakes the housing harder than the 6 um defect the life starts from.
    let last = &rows[rows.len() - 1];
    for indicator in ["accel_y.rms_m_s2", "accel_y.envelope_bpfo_m2_s4"] {
        assert!(
            f(&last[indicator]) > f(&rows[0][indicator]),
            "{indicator}: {} vs {}",
            last[indicator],
            rows[0][indicator]
        );
    }
    let arrays = crate::common::npz::read(&dataset(&server, id).await);
    let array = |name: &str| arrays.iter().find(|a| a.name == name).unwrap_or_else(|| panic!("no {name}"));
    // (The manifest was read without serde_json's float_roundtrip: within an ulp or two.)
    for name in ["time_h", "rul_h"] {
        for (npz, row) in array(name).f64().iter().zip(rows) {
            assert!((npz - f(&row[name])).abs() <= 1e-15 * npz.abs().max(1.0), "{name}: {npz} vs {}", row[name]);
        }
    }
    assert_eq!(array("accel_y").shape, [rows.len(), 1280]);

    // The trend: the same snapshots in life order, scored, with the diagnosis's first detection.
    assert_eq!(done["links"]["trend"], format!("/v1/campaigns/{id}/trend"));
    let (code, trend) = get_json(&server, &format!("/v1/campaigns/{id}/trend")).await;
    assert_eq!(code, 200, "{trend}");
    assert_eq!(f(&trend["failure_h"]), failure_h);
    let snapshots = trend["snapshots"].as_array().unwrap();
    assert_eq!(snapshots.len(), rows.len());
    for (snapshot, row) in snapshots.iter().zip(rows) {
        for column in
            ["index", "time_h", "fault_size_mm", "rul_h", "status", "id", "accel_y.rms_m_s2", "accel_y.verdict"]
        {
            assert_eq!(snapshot[column], row[column], "{column}");
        }
    }
    let verdicts: Vec<&str> = rows.iter().map(|r| r["accel_y.verdict"].as_str().unwrap()).collect();
    eprintln!("verdicts over the life: {verdicts:?}; scores {}", trend["scores"]);
    // A 0.8 mm outer-race spall is what the diagnosis is for: the last snapshot names it.
    assert_eq!(verdicts.last(), Some(&"outer_race"), "{verdicts:?}");
    let first = verdicts.iter().position(|v| *v == "outer_race").unwrap();
    let detection = &trend["detections"][0];
    assert_eq!(
        (detection["channel"].as_str(), detection["expected_verdict"].as_str()),
        (Some("accel_y"), Some("outer_race"))
    );
    assert_eq!(detection["first"]["index"], first);
    assert_eq!(f(&detection["first"]["time_h"]), f(&rows[first]["time_h"]));
    assert_eq!(detection["from_first_snapshot"], first == 0);
    // A channel that names the fault from the first snapshot says nothing of when it became detectable.
    if first == 0 {
        assert!(trend["detection_h"].is_null(), "{trend}");
    } else {
        assert_eq!(f(&trend["detection_h"]), f(&rows[first]["time_h"]));
    }
    let sustained = verdicts.iter().rposition(|v| *v != "outer_race").map_or(0, |k| k + 1);
    assert_eq!(detection["sustained"]["index"], sustained);
    let score =
        |column: &str| trend["scores"].as_array().unwrap().iter().find(|s| s["column"] == column).unwrap().clone();
    let rms = score("accel_y.rms_m_s2");
    assert_eq!(rms["snapshots"], rows.len());
    // The RMS grows with the spall from snapshot to snapshot: a monotonic, trending indicator.
    let values: Vec<f64> = rows.iter().map(|r| f(&r["accel_y.rms_m_s2"])).collect();
    let ups = values.windows(2).filter(|w| w[1] > w[0]).count() as f64;
    let downs = values.windows(2).filter(|w| w[1] < w[0]).count() as f64;
    assert!((f(&rms["monotonicity"]) - (ups - downs).abs() / (rows.len() - 1) as f64).abs() < 1e-12, "{rms}");
    assert!(f(&rms["trendability"]) > 0.5, "{rms}");
    let r = server.client.get(server.url(&format!("/v1/campaigns/{id}/trend?format=csv"))).send().await.unwrap();
    assert_eq!(r.headers()["content-type"], "text/csv; charset=utf-8");
    let csv = r.text().await.unwrap();
    assert!(csv.starts_with("index,time_h,fault_size_mm,rul_h,status,id,accel_y.rms_m_s2,"), "{csv}");
    assert_eq!(csv.lines().count(), rows.len() + 1);
    // The picture: one point per finished snapshot of the indicator asked for.
    let r = server
        .client
        .get(server.url(&format!("/v1/campaigns/{id}/trend?format=svg&indicator=accel_y.peak_m_s2")))
        .send()
        .await
        .unwrap();
    assert_eq!((r.status().as_u16(), r.headers()["content-type"].to_str().unwrap()), (200, "image/svg+xml"));
    let svg = r.text().await.unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(doc.descendants().filter(|n| n.has_tag_name("circle")).count(), rows.len());
    assert!(doc.descendants().filter_map(|n| n.text()).any(|t| t.contains("failure size")), "{svg}");
    let (code, p) = get_json(&server, &format!("/v1/campaigns/{id}/trend?format=svg&indicator=accel_y.verdict")).await;
    assert_eq!((code, p["errors"][0]["pointer"].as_str()), (422, Some("/indicator")), "{p}");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_is_cancelled_then_deleted_with_its_records() {
    let mut config = test_config();
    config.jobs.workers = 1;
    let gate = Arc::new(AtomicBool::new(false));
    let server = start(config, sine_work(64, Some(Arc::clone(&gate)))).await;
    let body = json!({"kind": "sweep", "base": {"output": {"duration_s": 0.05}},
        "axes": [{"pointer": "/seed", "values": [1, 2, 3]}]});
    let (code, c, _) = post_campaign(&server, &body).await;
    assert_eq!(code, 202, "{c}");
    let id = c["id"].as_str().unwrap();
    let (_, manifest) = get_json(&server, &format!("/v1/campaigns/{id}/manifest")).await;
    let records: Vec<String> =
        manifest["records"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap().to_string()).collect();
    wait_status(&server, &records[0], |s| s["status"] == "running").await;
    let r = server.client.delete(server.url(&format!("/v1/campaigns/{id}"))).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let stopping: Value = r.json().await.unwrap();
    assert_eq!(stopping["cancel_requested"], true);
    assert_eq!(stopping["counts"]["cancelled"], 2, "{stopping}");
    let done = wait_campaign(&server, id).await;
    assert_eq!((done["status"].as_str(), done["counts"]["cancelled"].as_u64()), (Some("cancelled"), Some(3)));
    gate.store(true, Ordering::Relaxed);
    // Cancelled records are NaN rows of the dataset; their labels say why.
    let arrays = crate::common::npz::read(&dataset(&server, id).await);
    assert!(arrays[0].f32().iter().all(|v| v.is_nan()), "{}", arrays[0].name);
    assert_eq!(arrays.iter().find(|a| a.name == "status").unwrap().strings(), ["cancelled"; 3]);
    let r = server.client.delete(server.url(&format!("/v1/campaigns/{id}"))).send().await.unwrap();
    assert_eq!(r.status(), 204);
    let (code, gone) = get_json(&server, &format!("/v1/campaigns/{id}")).await;
    assert_eq!((code, gone["type"].as_str()), (410, Some("https://spall.dev/problems/gone")));
    for record in &records {
        assert_eq!(get_json(&server, &format!("/v1/simulations/{record}")).await.0, 410);
    }
    let (code, _) = get_json(&server, &format!("/v1/campaigns/{}", uuid::Uuid::now_v7())).await;
    assert_eq!(code, 404);
    let (code, p) = get_json(&server, "/v1/campaigns/not-a-uuid").await;
    assert_eq!((code, p["errors"][0]["pointer"].as_str()), (400, Some("/id")));
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_presets_expand_to_a_cwru_like_set_and_an_xjtu_sy_like_life() {
    let server = start(test_config(), sine_work(4096, None)).await;
    let (code, list) = get_json(&server, "/v1/campaign-presets").await;
    assert_eq!(code, 200);
    let names: Vec<&str> = list["items"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["cwru-6205-classification", "xjtu-sy-uer204-life"]);
    let (code, cwru, _) = post_campaign(&server, &json!({"preset": "cwru-6205-classification"})).await;
    assert_eq!(code, 202, "{cwru}");
    assert_eq!((cwru["kind"].as_str(), cwru["records"].as_u64()), (Some("sweep"), Some(144)));
    let id = cwru["id"].as_str().unwrap();
    let (_, manifest) = get_json(&server, &format!("/v1/campaigns/{id}/manifest")).await;
    let rows = manifest["records"].as_array().unwrap();
    for location in ["none", "outer", "inner", "ball"] {
        let these: Vec<&Value> = rows.iter().filter(|r| r["fault_location"] == location).collect();
        assert_eq!(these.len(), 36, "{location}");
        let mut sizes: Vec<f64> = these.iter().map(|r| f(&r["fault_size_mm"])).collect();
        sizes.dedup();
        let expected: &[f64] = if location == "none" { &[0.0] } else { &[0.1778, 0.3556, 0.5334] };
        let mut distinct = sizes.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        assert_eq!(distinct, expected, "{location}");
    }
    assert_eq!(rows.iter().filter(|r| r["shaft_speed_rpm"] == 1730.0).count(), 36);
    assert!(rows.iter().all(|r| [1, 2, 3].contains(&r["seed"].as_u64().unwrap())), "the seed axis sets the seeds");
    assert_eq!(rows[0]["bpfo_hz"].as_f64().map(|b| (b - 107.36).abs() < 0.05), Some(true), "{}", rows[0]);

    let (code, life, _) = post_campaign(&server, &json!({"preset": "xjtu-sy-uer204-life", "seed": 2})).await;
    assert_eq!(code, 202, "{life}");
    assert_eq!((life["kind"].as_str(), life["request"]["seed"].as_u64()), (Some("life"), Some(2)));
    assert_eq!(life["request"]["life"]["snapshot_s"], 1.28);
    // Seeded, so exact: the staged law (2 + 1.5 + 0.5 h nominal) reaches 0.8 mm at 5.13 h with
    // seed 2; snapshots every 60 s from t = 0 up to the first at or past the failure size.
    let records = life["records"].as_u64().unwrap();
    let failure_h = f(&life["failure_h"]);
    assert!((failure_h - 5.130_501_302_083_333).abs() < 1e-9, "{failure_h}");
    assert_eq!(records, (failure_h * 3600.0 / 60.0).ceil() as u64 + 1);
    assert_eq!(records, 309);

    let (code, p, _) = post_campaign(&server, &json!({"preset": "nope"})).await;
    assert_eq!(code, 422);
    assert!(p["errors"][0]["message"].as_str().unwrap().contains("cwru-6205-classification"), "{p}");
    let (code, p, _) = post_campaign(&server, &json!({"preset": "xjtu-sy-uer204-life", "kind": "sweep"})).await;
    assert_eq!(code, 422, "{p}");
    for campaign in [id, life["id"].as_str().unwrap()] {
        let r = server.client.delete(server.url(&format!("/v1/campaigns/{campaign}"))).send().await.unwrap();
        assert!([202, 204].contains(&r.status().as_u16()));
    }
    server.shutdown().await;
}
