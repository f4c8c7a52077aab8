//! End to end with the real physics: a real server on an ephemeral port runs `sim::run` for each
//! job. A preset runs to success with duration x rate samples, its NDJSON, CSV, WAV and JSON forms
//! agree, its status shows the normalised request, the plan, the fault frequencies, the solver's
//! work and a summary computed from the signal; a long job streams chunks while it runs and stops
//! when cancelled.

use crate::common::*;
use serde_json::{Value, json};

/// Every null in a document, by the key it sits under (a filled-in request has none).
fn nulls(v: &Value, key: &str, out: &mut Vec<String>) {
    match v {
        Value::Null => out.push(key.to_string()),
        Value::Array(a) => a.iter().for_each(|x| nulls(x, key, out)),
        Value::Object(o) => o.iter().for_each(|(k, x)| nulls(x, k, out)),
        _ => {}
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

async fn ndjson_of(server: &TestServer, path: &str) -> Vec<String> {
    let r = server.client.get(server.url(path)).send().await.unwrap();
    assert_eq!(r.status(), 200, "{path}");
    LineReader::new(r).rest().await
}

#[tokio::test]
async fn a_preset_runs_to_success_and_every_form_of_its_signal_agrees() {
    let server = start_real(test_config()).await;
    let body = json!({"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.1}});
    let r = server.client.post(server.url("/v1/simulations")).json(&body).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let created: Value = r.json().await.unwrap();
    assert_eq!(created["status"], "queued");
    let id = created["id"].as_str().unwrap().to_string();
    assert_eq!(location, format!("/v1/simulations/{id}"));

    // Followed from the start, the stream carries the whole signal and ends with the job.
    let lines = ndjson_of(&server, &format!("/v1/simulations/{id}/series")).await;
    let (header, columns, end) = ndjson_columns(&lines);
    assert_eq!(header["sample_rate_hz"], 25600.0);
    assert_eq!(header["channels"], json!(["accel_x", "accel_y"]));
    assert_eq!(header["units"]["accel_y"], "m/s^2");
    assert_eq!((end["type"].as_str(), end["status"].as_str()), (Some("end"), Some("succeeded")), "{end}");
    assert_eq!(end["samples"], 2560);
    assert_eq!(columns[0].len(), 2560, "0.1 s x 25.6 kHz");
    assert_eq!(columns[1].len(), 2560);
    // Chunks of jobs.chunk_samples (1024), the last one shorter.
    let sizes: Vec<usize> = lines[1..lines.len() - 1]
        .iter()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["samples"]["accel_y"].as_array().unwrap().len())
        .collect();
    assert_eq!(sizes, vec![1024, 1024, 512]);
    assert!(columns.iter().flatten().all(|v| v.is_finite()));
    let rms = |x: &[f32]| {
        let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / x.len() as f64;
        (x.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
    };
    assert!(rms(&columns[1]) > 0.0, "the ring vibrates");

    // Status: succeeded, with what ran and what it cost.
    let s = wait_status(&server, &id, |s| s["status"] == "succeeded").await;
    assert_eq!(s["progress"], 1.0);
    assert!(s["eta_s"].is_null());
    let stamp = |k: &str| chrono::DateTime::parse_from_rfc3339(s[k].as_str().unwrap()).unwrap();
    assert!(stamp("created_at") <= stamp("started_at") && stamp("started_at") <= stamp("finished_at"));

    let request = &s["request"];
    let mut found = Vec::new();
    nulls(request, "request", &mut found);
    assert!(found.is_empty(), "nulls in the normalised request at {found:?}: {request}");
    assert_eq!(request["preset"], "zheng2024-outer-2100");
    assert_eq!(request["bearing"]["designation"], "UER204");
    let g = &request["bearing"]["geometry"];
    assert_eq!((g["balls"].as_u64(), f(&g["ball_diameter_mm"]), f(&g["pitch_diameter_mm"])), (Some(8), 7.92, 34.55));
    assert_eq!((f(&g["inner_groove_conformity"]), f(&g["clearance_um"])), (0.52, 1.0));
    let op = &request["operating"];
    assert_eq!(
        (f(&op["shaft_speed_rpm"]), f(&op["radial_load_n"]), f(&op["load_angle_deg"])),
        (2100.0, 12000.0, 270.0)
    );
    let fault = &request["fault"];
    assert_eq!((fault["location"].as_str(), fault["profile"].as_str()), (Some("outer"), Some("ramp")));
    assert_eq!((f(&fault["angle_deg"]), f(&fault["depth_mm"]), f(&fault["ramp_fraction"])), (270.0, 0.1, 0.1));
    assert_eq!(fault["size"]["law"], "staged");
    assert_eq!(fault["size"]["stages_mm"], json!([0.3, 0.5, 0.8]));
    for filled in ["stage_durations_s", "growth_exponent", "cv", "initial_mm"] {
        assert!(!fault["size"][filled].is_null(), "fault.size.{filled} is filled in: {}", fault["size"]);
    }
    // The restitution applies to the `edge` model only, so it is not part of a `none` request.
    assert_eq!(fault["impact"], json!({"model": "none"}));
    let d = &request["dynamics"];
    assert_eq!((f(&d["rotor_mass_kg"]), f(&d["support_damping_n_s_per_m"])), (1.5, 1850.0));
    assert_eq!((f(&d["contact_damping_s"]), f(&d["unbalance_kg_m"])), (2.5e-6, 0.0));
    let solver = &request["solver"];
    assert_eq!(solver["scheme"], "newmark");
    assert_eq!((f(&solver["time_step_s"]), f(&solver["beta"]), f(&solver["gamma"])), (1e-6, 0.25, 0.5));
    let out = &request["output"];
    assert_eq!((f(&out["duration_s"]), f(&out["settle_s"]), f(&out["sample_rate_hz"])), (0.1, 0.05, 25600.0));
    assert_eq!(out["channels"], json!(["accel_x", "accel_y"]));
    assert_eq!((f(&out["noise_rms_m_s2"]), f(&out["slip"])), (0.0, 0.0));
    assert_eq!(request["seed"], 0);

    // The plan (MODEL.md §6): N = ceil(1/(25600 x 1 us)) = 40, dt = 1/(40 x 25600) s; steps = N x samples.
    let plan = &s["plan"];
    assert_eq!(f(&plan["time_step_s"]), 1.0 / (40.0 * 25600.0));
    assert_eq!(plan["steps_per_sample"], 40);
    assert_eq!(plan["output_samples"], 2560);
    assert_eq!(plan["internal_steps"], 40 * (1280 + 2560));
    assert_eq!(plan["impact_model"], "none");
    assert!((f(&plan["max_time_step_s"]) / 2.03e-6 - 1.0).abs() < 0.05, "{plan}");
    assert!((70e3..100e3).contains(&f(&plan["ball_mode_hz"])), "{plan}");
    let (ring_lo, ring_hi) = (f(&plan["ring_modes_hz"][0]), f(&plan["ring_modes_hz"][1]));
    let (band_lo, band_hi) = (f(&plan["envelope_band_hz"][0]), f(&plan["envelope_band_hz"][1]));
    assert!(ring_lo <= ring_hi && (band_lo - 0.5 * ring_lo).abs() < 1e-6 && (band_hi - 2.5 * ring_hi).abs() < 1e-6);
    assert!(band_hi < 12800.0, "the band fits below Nyquist: {plan}");
    assert!((f(&s["fault_frequencies"]["bpfo_hz"]) - 107.91).abs() < 0.01, "{}", s["fault_frequencies"]);

    // The solver's work: every planned step (plus the anti-alias filter's flush), about two Newton iterations each.
    let work = &s["solver"];
    let steps = work["steps"].as_u64().unwrap();
    assert!(steps >= 40 * (1280 + 2560), "{work}");
    assert!(work["newton_iterations"].as_u64().unwrap() >= steps, "{work}");
    assert!((1.0..10.0).contains(&f(&work["mean_iterations_per_step"])), "{work}");

    // The summary is the signal's own statistics.
    for (k, name) in ["accel_x", "accel_y"].iter().enumerate() {
        let c = &s["summary"][name];
        assert_eq!(c["unit"], "m/s^2");
        assert!((f(&c["rms"]) / rms(&columns[k]) - 1.0).abs() < 1e-6, "{name}: {c}");
        let peak = columns[k].iter().map(|&v| f64::from(v) - f(&c["mean"])).fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((f(&c["peak"]) / peak - 1.0).abs() < 1e-6, "{name}: {c}");
        assert!(f(&c["crest_factor"]) >= 1.0 && f(&c["kurtosis"]) >= 1.0, "{name}: {c}");
    }
    let metrics = server.client.get(server.url("/metrics")).send().await.unwrap().text().await.unwrap();
    let total = |name: &str| -> u64 {
        metrics.lines().find_map(|l| l.strip_prefix(&format!("{name} "))).unwrap().trim().parse().unwrap()
    };
    assert_eq!(total("spall_solver_steps_total"), steps);
    assert_eq!(total("spall_solver_newton_iterations_total"), work["newton_iterations"].as_u64().unwrap());

    // CSV: the same values at the same times.
    let csv = server.client.get(server.url(&format!("/v1/simulations/{id}/series?format=csv"))).send().await.unwrap();
    assert!(csv.headers()["content-type"].to_str().unwrap().starts_with("text/csv"));
    let text = csv.text().await.unwrap();
    let mut rows = text.lines();
    assert_eq!(rows.next(), Some("t_s,accel_x,accel_y"));
    let rows: Vec<Vec<f64>> = rows.map(|r| r.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 2560);
    for (i, row) in rows.iter().enumerate() {
        assert!((row[0] - i as f64 / 25600.0).abs() < 1e-12);
        assert_eq!((row[1] as f32, row[2] as f32), (columns[0][i], columns[1][i]), "row {i}");
    }

    // WAV: 32-bit float frames, interleaved, bit for bit.
    let wav = server.client.get(server.url(&format!("/v1/simulations/{id}/series?format=wav"))).send().await.unwrap();
    assert_eq!(wav.headers()["content-type"], "audio/wav");
    let bytes = wav.bytes().await.unwrap();
    let mut reader = hound::WavReader::new(std::io::Cursor::new(bytes.to_vec())).unwrap();
    assert_eq!((reader.spec().channels, reader.spec().sample_rate), (2, 25600));
    let frames: Vec<f32> = reader.samples::<f32>().map(|s| s.unwrap()).collect();
    assert_eq!(frames.len(), 2 * 2560);
    for i in 0..2560 {
        assert_eq!((frames[2 * i], frames[2 * i + 1]), (columns[0][i], columns[1][i]), "frame {i}");
    }

    // JSON: one document.
    let (_, doc) = get_json(&server, &format!("/v1/simulations/{id}/series?format=json")).await;
    assert_eq!(doc["sample_count"], 2560);
    let typed: spall::series::SeriesDocument =
        serde_json::from_value(doc.clone()).expect("the documented fields, no other");
    assert_eq!(
        (typed.status.as_str(), typed.channels.len(), typed.units["accel_y"].as_str()),
        ("succeeded", 2, "m/s^2")
    );
    let y: Vec<f32> = doc["samples"]["accel_y"].as_array().unwrap().iter().map(|v| f(v) as f32).collect();
    assert_eq!(y, columns[1]);

    // A window of one channel is the same slice of the signal.
    let part =
        ndjson_of(&server, &format!("/v1/simulations/{id}/series?channels=accel_y&start_s=0.05&end_s=0.06")).await;
    let (header, cols, end) = ndjson_columns(&part);
    assert_eq!((header["channels"].clone(), header["start_s"].clone()), (json!(["accel_y"]), json!(0.05)));
    assert_eq!(end["samples"], 256);
    assert_eq!(cols[0], columns[1][1280..1536].to_vec());

    // Same request, same seed: the same signal, bit for bit.
    let (_, again) = post(&server, &body).await;
    let again = again["id"].as_str().unwrap().to_string();
    let (_, repeated, _) = ndjson_columns(&ndjson_of(&server, &format!("/v1/simulations/{again}/series")).await);
    assert_eq!(repeated, columns);
    server.shutdown().await;
}

#[tokio::test]
async fn a_long_job_streams_while_it_runs_and_a_cancel_stops_it() {
    let server = start_real(test_config()).await;
    // 5 s of signal is about 5 M internal steps: it is still running when its first chunks arrive,
    // however loaded the machine; the test cancels it long before its end.
    let (code, created) =
        post(&server, &json!({"preset": "zheng2024-outer-2100", "output": {"duration_s": 5.0}})).await;
    assert_eq!(code, 202);
    let id = created["id"].as_str().unwrap().to_string();
    let response = server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    assert_eq!(response.headers()["content-type"], "application/x-ndjson");
    let mut reader = LineReader::new(response);
    let mut lines = vec![reader.next_line().await.unwrap()];
    let first: Value = serde_json::from_str(&reader.next_line().await.unwrap()).unwrap();
    assert_eq!((first["type"].as_str(), first["index"].as_u64()), (Some("chunk"), Some(0)));
    assert_eq!(first["samples"]["accel_y"].as_array().unwrap().len(), 1024);
    lines.push(first.to_string());
    // The chunk came while the job runs.
    let (_, status) = get_json(&server, &format!("/v1/simulations/{id}")).await;
    assert_eq!(status["status"], "running", "{status}");
    assert!(f(&status["progress"]) < 1.0);
    // Progress and an ETA follow.
    let running = wait_status(&server, &id, |s| s["status"] == "running" && s["eta_s"].as_f64().is_some()).await;
    assert!(f(&running["progress"]) > 0.0 && f(&running["eta_s"]) > 0.0, "{running}");
    assert_eq!(running["plan"]["output_samples"], 128_000);
    // What needs the whole signal waits for the end.
    for path in ["series?format=json", "series?format=wav", "spectrum"] {
        let r = server.client.get(server.url(&format!("/v1/simulations/{id}/{path}"))).send().await.unwrap();
        assert_eq!(r.status(), 409, "{path}");
        assert_eq!(r.json::<Value>().await.unwrap()["type"], "https://spall.dev/problems/job-state");
    }
    lines.push(reader.next_line().await.unwrap());

    let r = server.client.delete(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
    assert_eq!(r.status(), 202);
    assert_eq!(r.json::<Value>().await.unwrap()["cancel_requested"], true);
    lines.extend(reader.rest().await);
    let (_, columns, end) = ndjson_columns(&lines);
    assert_eq!((end["type"].as_str(), end["status"].as_str()), (Some("end"), Some("cancelled")), "{end}");
    let sent = columns[0].len() as u64;
    assert_eq!(end["samples"].as_u64(), Some(sent));
    assert!((2048..128_000).contains(&sent), "{sent}");
    let cancelled = wait_status(&server, &id, |s| s["status"] == "cancelled").await;
    let steps = cancelled["solver"]["steps"].as_u64().unwrap();
    // The run stopped at an output sample: at least the settling and the samples sent, far from the 5.05 s planned.
    assert!(steps >= 40 * (1280 + sent) && steps < cancelled["plan"]["internal_steps"].as_u64().unwrap(), "{steps}");
    assert!(cancelled["summary"].is_null() && cancelled["error"].is_null());
    // What was produced stays readable.
    let (_, doc) = get_json(&server, &format!("/v1/simulations/{id}/series?format=json")).await;
    assert_eq!(doc["status"], "cancelled");
    assert!(doc["sample_count"].as_u64().unwrap() >= sent);

    // Deleting the finished job: 204, then 410 everywhere.
    let r = server.client.delete(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
    assert_eq!(r.status(), 204);
    for path in ["", "/series", "/events", "/spectrum"] {
        let r = server.client.get(server.url(&format!("/v1/simulations/{id}{path}"))).send().await.unwrap();
        assert_eq!(r.status(), 410, "{path}");
        assert_eq!(r.json::<Value>().await.unwrap()["type"], "https://spall.dev/problems/gone");
    }
    server.shutdown().await;
}
