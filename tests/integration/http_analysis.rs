//! Spectra and diagnosis over HTTP with the real physics and real data: the envelope spectrum of a
//! finished outer-race simulation marks BPFO where kinematics puts it; the same samples posted to
//! `POST /v1/analyses` give the same analysis; a CWRU outer-race recording uploaded as its .mat
//! file is diagnosed `outer_race`.

use crate::common::*;
use serde_json::{Value, json};

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn marker<'a>(analysis: &'a Value, label: &str) -> &'a Value {
    analysis["markers"].as_array().unwrap().iter().find(|m| m["label"] == label).unwrap_or_else(|| panic!("{label}"))
}

#[tokio::test]
async fn the_spectrum_of_an_outer_race_job_marks_bpfo_and_posting_its_samples_gives_the_same_analysis() {
    let server = start_real(test_config()).await;
    // The default request: UER204, 2100 rpm, 12 kN, a 0.3 mm outer-race defect at 6 o'clock.
    let (code, created) = post(&server, &json!({"output": {"duration_s": 0.5}})).await;
    assert_eq!(code, 202, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let status = wait_status(&server, &id, |s| s["status"] == "succeeded" || s["status"] == "failed").await;
    assert_eq!(status["status"], "succeeded", "{status}");
    let plan_band = [f(&status["plan"]["envelope_band_hz"][0]), f(&status["plan"]["envelope_band_hz"][1])];

    let r = server.client.get(server.url(&format!("/v1/simulations/{id}/spectrum"))).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/json");
    let bytes = r.bytes().await.unwrap();
    let s: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!((s["simulation_id"].as_str(), s["channel"].as_str()), (Some(id.as_str()), Some("accel_y")));
    // No band asked for: the plan's, and the response says so.
    assert_eq!(s["band_origin"], "plan");
    assert_eq!([f(&s["envelope_band"]["low_hz"]), f(&s["envelope_band"]["high_hz"])], plan_band);
    assert!(s["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("plan.envelope_band_hz")));
    assert_eq!(s["spectrum"]["kind"], "envelope");
    // 0.5 s of signal: 2 Hz bins. BPFO = (Z/2) f_r (1 - D cos psi / d_m) = 107.91 Hz at 2100 rpm (MODEL.md §1).
    let resolution = f(&s["spectrum"]["resolution_hz"]);
    assert!((resolution - 2.0).abs() < 1e-9, "{resolution}");
    let bpfo = marker(&s, "1xBPFO");
    assert!((f(&bpfo["expected_hz"]) - 107.91).abs() < 0.01, "{bpfo}");
    assert!((f(&bpfo["found_hz"]) - 107.91).abs() <= resolution, "the BPFO line lies within one bin: {bpfo}");
    assert!(f(&bpfo["prominence"]) > 1.0, "{bpfo}");
    assert_eq!(s["diagnosis"]["verdict"], "outer_race", "{}", s["diagnosis"]);
    assert_eq!(
        s["spectrum"]["frequencies_hz"].as_array().unwrap().len(),
        s["spectrum"]["amplitudes"].as_array().unwrap().len()
    );

    // The second request is served from the cache: the same document.
    let again = server.client.get(server.url(&format!("/v1/simulations/{id}/spectrum"))).send().await.unwrap();
    assert_eq!(again.bytes().await.unwrap(), bytes);

    // A band from the query is used as given and said to be.
    let (code, q) =
        get_json(&server, &format!("/v1/simulations/{id}/spectrum?band_low_hz=1000&band_high_hz=6000")).await;
    assert_eq!(code, 200, "{q}");
    assert_eq!(q["band_origin"], "query");
    assert_eq!((f(&q["envelope_band"]["low_hz"]), f(&q["envelope_band"]["high_hz"])), (1000.0, 6000.0));
    // The amplitude spectrum of the other channel, up to Nyquist.
    let (code, fft) =
        get_json(&server, &format!("/v1/simulations/{id}/spectrum?kind=fft&channel=accel_x&harmonics=2")).await;
    assert_eq!(code, 200, "{fft}");
    assert_eq!((fft["channel"].as_str(), fft["spectrum"]["kind"].as_str()), (Some("accel_x"), Some("fft")));
    assert_eq!(fft["spectrum"]["amplitude_unit"], "m/s^2");
    assert!((f(&fft["spectrum"]["max_hz"]) - 12800.0).abs() <= resolution, "{}", fft["spectrum"]["max_hz"]);
    assert!(fft["markers"].as_array().unwrap().iter().all(|m| m["harmonic"].as_u64() <= Some(2)));

    // The same samples as a JSON analysis, with the same band: the same markers and verdict.
    let (_, doc) = get_json(&server, &format!("/v1/simulations/{id}/series?format=json&channels=accel_y")).await;
    let body = json!({
        "samples": doc["samples"]["accel_y"],
        "sample_rate_hz": 25600,
        "unit": "m/s^2",
        "bearing": {"designation": "UER204"},
        "shaft_speed_rpm": 2100,
        "band_hz": plan_band,
        // A simulation's spectra are read unwhitened (docs/diagnosis.md): ask for the same.
        "options": {"preprocess": "none"},
    });
    let r = server.client.post(server.url("/v1/analyses")).json(&body).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let a: Value = r.json().await.unwrap();
    assert_eq!(a["samples"], 12800);
    assert_eq!(a["recording"]["declared_unit"], "m/s^2");
    assert_eq!(a["diagnosis"]["verdict"], s["diagnosis"]["verdict"]);
    // The series writes each f32 in its shortest decimal form, which reads back within f32 rounding
    // (a relative 6e-8 per sample): the spectra agree to that order of their largest line.
    let (ours, theirs) =
        (a["spectrum"]["amplitudes"].as_array().unwrap(), s["spectrum"]["amplitudes"].as_array().unwrap());
    assert_eq!(ours.len(), theirs.len());
    let largest = theirs.iter().map(f).fold(0.0, f64::max);
    for (k, (x, y)) in ours.iter().zip(theirs).enumerate() {
        assert!((f(x) - f(y)).abs() <= 1e-5 * largest, "bin {k}: {x} vs {y} (largest {largest})");
    }
    let theirs = marker(&a, "1xBPFO");
    assert!((f(&theirs["found_hz"]) - f(&bpfo["found_hz"])).abs() < 1e-3, "{theirs} vs {bpfo}");
    assert!((f(&theirs["amplitude"]) / f(&bpfo["amplitude"]) - 1.0).abs() < 1e-4, "{theirs} vs {bpfo}");
    server.shutdown().await;
}

#[tokio::test]
async fn a_cwru_outer_race_recording_uploaded_as_mat_is_diagnosed_outer_race() {
    let Some(path) = crate::data::cwru_file("130_outer_race_007_at6.mat") else { return };
    let bytes = std::fs::read(&path).unwrap();
    let server = start(test_config(), sine_work(256, None)).await;
    let upload = |query: &str| {
        server
            .client
            .post(server.url(&format!("/v1/analyses?{query}")))
            .header("content-type", "application/x-matlab-data")
            .body(bytes.clone())
            .send()
    };
    let base = "bearing=6205-2RS%20JEM&shaft_speed_rpm=1796&unit=g&sample_rate_hz=12000";
    let r = upload(&format!("{base}&variable=X130_DE_time")).await.unwrap();
    assert_eq!(r.status(), 200);
    let a: Value = r.json().await.unwrap();
    assert_eq!(a["diagnosis"]["verdict"], "outer_race", "{}", a["diagnosis"]);
    assert_eq!(a["samples"], 121_991, "the README's sample count");
    assert!(a["recording"]["source"].as_str().unwrap().contains("X130_DE_time"), "{}", a["recording"]);
    // CWRU: BPFO = 3.5848 x 29.93 Hz = 107.3 Hz; the line is within 1 %.
    let bpfo = marker(&a, "1xBPFO");
    assert!((f(&bpfo["found_hz"]) / 107.3 - 1.0).abs() < 0.01, "{bpfo}");

    // The file holds several vectors: without `variable` the answer lists them.
    let r = upload(base).await.unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["errors"][0]["pointer"], "/variable", "{p}");
    assert!(p["errors"][0]["message"].as_str().unwrap().contains("X130_DE_time"), "{p}");
    let r = upload(&format!("{base}&variable=X999_DE_time")).await.unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["errors"][0]["pointer"], "/variable");
    server.shutdown().await;
}

#[tokio::test]
async fn a_simulated_run_up_exported_as_csv_and_posted_back_with_its_tach_is_diagnosed_outer_race() {
    let server = start_real(test_config()).await;
    // The run-up preset: 1200 -> 2400 rpm over 4 s, 0.3 mm outer-race fault, with a little noise.
    let (code, created) =
        post(&server, &json!({"preset": "uer204-runup-outer", "output": {"noise_rms_m_s2": 0.5}, "seed": 4})).await;
    assert_eq!(code, 202, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let status = wait_status(&server, &id, |s| s["status"] == "succeeded" || s["status"] == "failed").await;
    assert_eq!(status["status"], "succeeded", "{status}");
    // The status document gives ranges in Hz, the orders fixed.
    let ff = &status["fault_frequencies"];
    assert!(
        (f(&ff["bpfo_hz"]["min"]) - 61.66).abs() < 0.01 && (f(&ff["bpfo_hz"]["max"]) - 123.32).abs() < 0.01,
        "{ff}"
    );
    assert!((f(&ff["orders"]["bpfo"]) - 3.0831).abs() < 1e-4, "{ff}");

    // The spectrum of a variable-speed job is in orders without being asked.
    let (code, s) = get_json(&server, &format!("/v1/simulations/{id}/spectrum")).await;
    assert_eq!(code, 200, "{s}");
    assert_eq!(
        (s["spectrum"]["kind"].as_str(), s["spectrum"]["axis"].as_str()),
        (Some("order_envelope"), Some("order"))
    );
    assert_eq!(s["diagnosis"]["verdict"], "outer_race", "{}", s["diagnosis"]);
    let bpfo = marker(&s, "1xBPFO");
    assert!((f(&bpfo["expected_hz"]) - 3.0831).abs() < 1e-3, "{bpfo}");

    // The round trip a user would try: accel_y and tach_v as CSV, posted back with the tach column.
    let csv = server
        .client
        .get(server.url(&format!("/v1/simulations/{id}/series?format=csv&channels=accel_y,tach_v")))
        .send()
        .await
        .unwrap();
    assert_eq!(csv.status(), 200);
    let body = csv.bytes().await.unwrap();
    let r = server
        .client
        .post(server.url(
            "/v1/analyses?bearing=UER204&unit=m/s%5E2&sample_rate_hz=25600&column=accel_y&tach=tach_v&tach_pulses_per_rev=1",
        ))
        .header("content-type", "text/csv")
        .body(body.clone())
        .send()
        .await
        .unwrap();
    let code = r.status().as_u16();
    let a: Value = r.json().await.unwrap();
    assert_eq!(code, 200, "{a}");
    assert_eq!(a["diagnosis"]["verdict"], "outer_race", "{}", a["diagnosis"]);
    assert_eq!(a["spectrum"]["axis"], "order");
    let (lo, hi) = (f(&a["shaft_speed"]["min_rpm"]), f(&a["shaft_speed"]["max_rpm"]));
    assert!((lo / 1200.0 - 1.0).abs() < 0.02 && (hi / 2400.0 - 1.0).abs() < 0.02, "{lo}-{hi} rpm");
    assert!(a["shaft_speed"]["speed_curve"].as_array().unwrap().len() > 10);
    // Without a speed the upload is refused, naming it.
    let r = server
        .client
        .post(server.url("/v1/analyses?bearing=UER204&unit=m/s%5E2&sample_rate_hz=25600&column=accel_y"))
        .header("content-type", "text/csv")
        .body(body)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    assert!(p.to_string().contains("shaft_speed_rpm"), "{p}");
}
