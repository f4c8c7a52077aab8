//! Pictures over HTTP, read back as SVG: every plot kind has its axes and units, the title names the
//! case, fault markers stand at the kinematic frequencies (detected ones in red), the verdict is in
//! the corner; a measured recording becomes a picture with one `Accept: image/svg+xml` upload.

use crate::common::svg::{Picture, Text};
use crate::common::*;
use serde_json::{Value, json};

/// The detected-marker red and the undetected grey of the light theme.
const RED: &str = "#C82828";
const GREY: &str = "#969696";

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

async fn svg(server: &TestServer, path: &str) -> (u16, String, String) {
    let r = server.client.get(server.url(path)).send().await.unwrap();
    let status = r.status().as_u16();
    let media = r.headers().get("content-type").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    (status, media, r.text().await.unwrap())
}

async fn finished_job(server: &TestServer, request: Value) -> (String, Value) {
    let (code, created) = post(server, &request).await;
    assert_eq!(code, 202, "{created}");
    let id = created["id"].as_str().unwrap().to_string();
    let status = wait_status(server, &id, |s| s["status"] == "succeeded" || s["status"] == "failed").await;
    assert_eq!(status["status"], "succeeded", "{status}");
    (id, status)
}

/// The frequency a marker label stands at, read through the x axis's tick labels.
fn at(picture: &Picture, label: &Text) -> f64 {
    picture.x_axis().value(label.x)
}

#[tokio::test]
async fn an_envelope_plot_marks_bpfo_where_kinematics_puts_it_and_states_band_and_verdict() {
    let server = start_real(test_config()).await;
    // The default request: UER204, 2100 rpm, 12 kN, a 0.3 mm outer-race defect.
    let (id, status) = finished_job(&server, json!({"output": {"duration_s": 0.5}})).await;
    let bpfo = f(&status["fault_frequencies"]["bpfo_hz"]);
    let bpfi = f(&status["fault_frequencies"]["bpfi_hz"]);

    let (code, media, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=envelope")).await;
    assert_eq!((code, media.as_str()), (200, "image/svg+xml"), "{body}");
    let p = Picture::parse(&body);
    assert_eq!((p.width, p.height), (800.0, 400.0));
    let title = p.text_containing("UER204");
    for part in ["2100 rpm", "12 kN", "outer race fault 0.3 mm"] {
        assert!(title.content.contains(part), "{part:?} not in the title {:?}", title.content);
    }
    assert!(p.text_containing("envelope band").content.contains(" Hz"), "the band is stated");
    p.text("frequency (Hz)");
    p.text("amplitude ((m/s^2)^2)");
    assert!(p.text_containing("verdict: ").content.starts_with("verdict: outer_race"));

    // Every labelled marker stands at its expected frequency (within two pixels), red exactly when
    // it is evidence of a detected fault in the diagnosis of the same spectrum (a detected family's
    // fundamental, or a harmonic or sideband that supported it); 1xBPFO is among them.
    let (_, analysis) = get_json(&server, &format!("/v1/simulations/{id}/spectrum")).await;
    let mut detected: Vec<String> = Vec::new();
    let families = analysis["diagnosis"]["families"].as_array().unwrap();
    for family in families.iter().filter(|f| f["fundamental_detected"] == true) {
        detected.push(family["fundamental"].as_str().unwrap().into());
        for list in ["supporting_harmonics", "supporting_sidebands"] {
            detected.extend(family[list].as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()));
        }
    }
    assert!(detected.iter().any(|l| l == "1xBPFO"), "{detected:?}");
    let x = p.x_axis();
    let px_hz = x.value_per_px.abs();
    let mut labelled = Vec::new();
    for marker in analysis["markers"].as_array().unwrap() {
        let label = marker["label"].as_str().unwrap();
        let Some(text) = p.texts.iter().find(|t| t.content == label) else { continue };
        let expected = f(&marker["expected_hz"]);
        assert!((at(&p, text) - expected).abs() < 2.0 * px_hz, "{label} at {} Hz, expected {expected}", at(&p, text));
        let red = detected.iter().any(|l| l == label);
        assert_eq!(text.fill, if red { RED } else { GREY }, "{label}: detected {red}");
        let line = p.vertical_lines().into_iter().find(|(lx, _)| (lx - text.x).abs() < 1.0);
        let (_, line) = line.unwrap_or_else(|| panic!("no marker line under {label}"));
        assert_eq!(line.stroke, text.fill, "{label}'s line has its label's colour");
        labelled.push(label);
    }
    assert!(labelled.contains(&"1xBPFO") && labelled.contains(&"2xBPFO"), "{labelled:?}");
    assert!((at(&p, p.text("1xBPFO")) - bpfo).abs() < 2.0 * px_hz);
    // BPFI has no fault behind it: drawn grey, where kinematics puts it.
    let grey_at_bpfi =
        p.vertical_lines().into_iter().any(|(lx, l)| l.stroke == GREY && (x.value(lx) - bpfi).abs() < px_hz);
    assert!(grey_at_bpfi, "an undetected BPFI marker at {bpfi} Hz");

    // The spectrum itself: a long polyline that stays inside the axes.
    let signal = p.signal();
    assert!(signal.points.len() > 200, "{}", signal.points.len());

    // Twice the size reads the same, larger; the picture is cached (same bytes).
    let (_, _, large) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=envelope&width=1600&height=800")).await;
    let large = Picture::parse(&large);
    assert_eq!((large.width, large.height), (1600.0, 800.0));
    assert!(large.text("1xBPFO").font_px > p.text("1xBPFO").font_px);
    let (_, _, again) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=envelope")).await;
    assert_eq!(again, body);

    // The amplitude spectrum: to Nyquist, in m/s^2, with the same marker positions.
    let (code, _, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=spectrum")).await;
    assert_eq!(code, 200);
    let s = Picture::parse(&body);
    s.text("amplitude (m/s^2)");
    let top = s.x_axis().value(s.signal().points.iter().map(|p| p.0).fold(f64::MIN, f64::max));
    let nyquist = f(&status["request"]["output"]["sample_rate_hz"]) / 2.0;
    assert!((top / nyquist - 1.0).abs() < 0.02, "the spectrum reaches Nyquist: {top} vs {nyquist}");
    // Its markers too stand at their frequencies: the diagnosis (of the envelope) counted 1xBPFO, so
    // a red line stands at BPFO (its label, a few pixels from the axis at this scale, does not fit).
    let hz_per_px = s.x_axis().value_per_px.abs();
    let red_at_bpfo = s
        .vertical_lines()
        .iter()
        .any(|(x, l)| l.stroke == RED && (s.x_axis().value(*x) - bpfo).abs() < 2.0 * hz_per_px);
    assert!(red_at_bpfo, "a red marker line at BPFO = {bpfo} Hz");
    // Zoomed in with max_hz, the label fits and stands over it.
    let (code, _, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=spectrum&max_hz=1000")).await;
    assert_eq!(code, 200, "{body}");
    let z = Picture::parse(&body);
    let label = z.text("1xBPFO");
    assert!((at(&z, label) - bpfo).abs() < 2.0 * z.x_axis().value_per_px.abs(), "{}", at(&z, label));
    assert_eq!(label.fill, RED);
    server.shutdown().await;
}

#[tokio::test]
async fn waveform_and_fault_size_plots_have_time_axes_and_the_law_s_values() {
    let server = start_real(test_config()).await;
    let request = json!({"fault": {"size": {"law": "linear", "from_mm": 0.1, "to_mm": 0.4}},
        "output": {"duration_s": 0.2, "channels": ["accel_y", "disp_x"]}});
    let (id, _) = finished_job(&server, request).await;

    let (code, media, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=waveform&channel=disp_x")).await;
    assert_eq!((code, media.as_str()), (200, "image/svg+xml"), "{body}");
    let w = Picture::parse(&body);
    w.text("time (s)");
    w.text("disp_x (m)");
    assert!(w.text_containing("UER204").content.contains("0.1 -> 0.4 mm"));
    let t = w.x_axis();
    let xs: Vec<f64> = w.signal().points.iter().map(|p| t.value(p.0)).collect();
    let (first, last) = (xs[0], xs[xs.len() - 1]);
    assert!(first.abs() < 0.002 && (last - 0.2).abs() < 0.002, "the whole 0.2 s: {first}..{last}");
    // Reduced to min/max per column: never more than two points per pixel.
    assert!(w.signal().points.len() <= 2 * 800, "{}", w.signal().points.len());

    // A window of it.
    let (_, _, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=waveform&start_s=0.05&end_s=0.1")).await;
    let win = Picture::parse(&body);
    let t = win.x_axis();
    let first = t.value(win.signal().points[0].0);
    assert!((first - 0.05).abs() < 0.001, "{first}");

    // The fault size: 0.1 mm at the start, 0.4 mm at the end, read through the y axis.
    let (code, _, body) = svg(&server, &format!("/v1/simulations/{id}/plot?kind=fault_size")).await;
    assert_eq!(code, 200, "{body}");
    let s = Picture::parse(&body);
    s.text("defect length (mm)");
    s.text("time (s)");
    let y = s.y_axis();
    let line = s.signal();
    let (start, end) = (y.value(line.points[0].1), y.value(line.points[line.points.len() - 1].1));
    assert!((start - 0.1).abs() < 0.005 && (end - 0.4).abs() < 0.005, "{start} -> {end} mm");
    server.shutdown().await;
}

#[tokio::test]
async fn plot_parameters_are_checked_by_name() {
    let server = start_real(test_config()).await;
    let (id, _) = finished_job(&server, json!({"fault": {"location": "none"}, "output": {"duration_s": 0.05}})).await;
    for (query, pointer) in [
        ("kind=bogus", "/kind"),
        ("width=10", "/width"),
        ("height=100000", "/height"),
        ("kind=envelope&start_s=0.01", "/start_s"),
        ("kind=waveform&max_hz=100", "/max_hz"),
        ("kind=waveform&channel=nope", "/channel"),
        ("kind=fault_size", "/kind"),
        ("kind=envelope&channel=disp_x", "/channel"),
    ] {
        let (code, media, body) = svg(&server, &format!("/v1/simulations/{id}/plot?{query}")).await;
        assert_eq!((code, media.as_str()), (422, "application/problem+json"), "{query}: {body}");
        let problem: Value = serde_json::from_str(&body).unwrap();
        let pointers: Vec<&str> =
            problem["errors"].as_array().unwrap().iter().filter_map(|e| e["pointer"].as_str()).collect();
        assert!(pointers.contains(&pointer), "{query}: {problem}");
    }
    let (code, _, _) = svg(&server, "/v1/simulations/0190b2f4-8c1e-7cc0-a2b5-7f3e1d9c4a10/plot").await;
    assert_eq!(code, 404);
    let (code, _, _) = svg(&server, &format!("/v1/simulations/{id}/plot?colour=red")).await;
    assert_eq!(code, 400);
    // A healthy bearing's envelope plot: titled so, with the verdict its spectrum gives (the ball
    // passage over the loaded zone alone raises a line at BPFO in so short a record).
    let (code, _, body) = svg(&server, &format!("/v1/simulations/{id}/plot")).await;
    assert_eq!(code, 200);
    let p = Picture::parse(&body);
    assert!(p.text_containing("UER204").content.ends_with("healthy"));
    let verdict = &p.text_containing("verdict: ").content;
    let (_, analysis) = get_json(&server, &format!("/v1/simulations/{id}/spectrum")).await;
    assert!(
        verdict.starts_with(&format!("verdict: {}", analysis["diagnosis"]["verdict"].as_str().unwrap())),
        "{verdict}"
    );
    server.shutdown().await;
}

#[tokio::test]
async fn a_cwru_recording_becomes_a_picture_in_one_upload() {
    let Some(path) = crate::data::cwru_file("130_outer_race_007_at6.mat") else { return };
    let bytes = std::fs::read(&path).unwrap();
    let server = start(test_config(), sine_work(256, None)).await;
    let query = "bearing=6205-2RS%20JEM&shaft_speed_rpm=1796&unit=g&sample_rate_hz=12000&variable=X130_DE_time";
    let r = server
        .client
        .post(server.url(&format!("/v1/analyses?{query}&width=1200&height=600")))
        .header("content-type", "application/x-matlab-data")
        .header("accept", "image/svg+xml")
        .body(bytes.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "image/svg+xml");
    let p = Picture::parse(&r.text().await.unwrap());
    assert_eq!((p.width, p.height), (1200.0, 600.0));
    let title = p.text_containing("6205-2RS JEM");
    assert!(title.content.contains("1796 rpm") && title.content.contains("X130_DE_time"), "{}", title.content);
    assert!(p.text_containing("verdict: ").content.starts_with("verdict: outer_race"));
    // CWRU: BPFO = 3.5848 x 29.93 Hz = 107.3 Hz.
    let bpfo = p.text("1xBPFO");
    assert_eq!(bpfo.fill, RED);
    assert!((p.x_axis().value(bpfo.x) / 107.3 - 1.0).abs() < 0.01, "{}", p.x_axis().value(bpfo.x));

    // Without the Accept header it stays JSON; a size out of bounds is a 422 by name.
    let r = server
        .client
        .post(server.url(&format!("/v1/analyses?{query}")))
        .header("content-type", "application/x-matlab-data")
        .body(bytes.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.headers()["content-type"], "application/json");
    let r = server
        .client
        .post(server.url(&format!("/v1/analyses?{query}&width=5")))
        .header("content-type", "application/x-matlab-data")
        .header("accept", "image/svg+xml")
        .body(bytes)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert_eq!(r.json::<Value>().await.unwrap()["errors"][0]["pointer"], "/width");
    server.shutdown().await;
}
