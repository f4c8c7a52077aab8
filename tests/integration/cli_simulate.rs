//! `spall simulate`, run as a user runs it: the request document of the API on the command line,
//! the signal in the API's encodings.

use std::io::Write;
use std::process::{Command, Output, Stdio};

/// Runs `spall simulate ARGS` with `stdin` on its standard input.
fn simulate(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_spall"))
        .arg("simulate")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the spall binary starts");
    child.stdin.take().expect("stdin is piped").write_all(stdin.as_bytes()).expect("the request is written");
    child.wait_with_output().expect("the spall binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A short run of the default bearing: 25 ms at 10 kHz after 10 ms of settling (N = 100 steps per sample).
const SHORT: &str = r#"{"output": {"duration_s": 0.025, "settle_s": 0.01, "sample_rate_hz": 10000}}"#;
const SHORT_SAMPLES: usize = 250;

/// CSV text as (header, rows of numbers).
fn parse_csv(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().expect("a header line").split(',').map(str::to_owned).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap_or_else(|_| panic!("not a number in {l:?}"))).collect())
        .collect();
    (header, rows)
}

/// NDJSON text as one JSON value per line.
fn parse_ndjson(text: &str) -> Vec<serde_json::Value> {
    text.lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"))).collect()
}

/// One channel's samples from NDJSON chunk lines, in order.
fn ndjson_channel(lines: &[serde_json::Value], name: &str) -> Vec<f32> {
    lines
        .iter()
        .filter(|l| l["type"] == "chunk")
        .flat_map(|l| l["samples"][name].as_array().expect("a sample array").clone())
        .map(|v| v.as_f64().expect("a number") as f32)
        .collect()
}

#[test]
fn csv_has_the_header_and_duration_times_rate_rows() {
    let o = simulate(&["--request", "-", "--format", "csv"], SHORT);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = parse_csv(&stdout(&o));
    assert_eq!(header, ["t_s", "accel_x", "accel_y"]);
    assert_eq!(rows.len(), SHORT_SAMPLES);
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 3, "row {i}");
        assert!((row[0] - i as f64 / 10000.0).abs() < 1e-12, "row {i} at t = {}", row[0]);
        assert!(row[1].is_finite() && row[2].is_finite(), "row {i}");
    }
    // The defect and the rolling balls make the ring vibrate: the signal is not a constant.
    let first = rows[0][2];
    assert!(rows.iter().any(|r| (r[2] - first).abs() > 1e-3), "accel_y is constant");
    // The summary names the counts it ran.
    let summary = stderr(&o);
    assert!(summary.contains("250 samples x 2 channels"), "{summary}");
    assert!(summary.contains("Newton iterations per step"), "{summary}");
}

#[test]
fn ndjson_lines_parse_and_their_counts_match() {
    let o = simulate(&["--request", "-", "--format", "ndjson", "--chunk-samples", "64", "--quiet"], SHORT);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).is_empty(), "--quiet printed {}", stderr(&o));
    let lines = parse_ndjson(&stdout(&o));
    let header = &lines[0];
    assert_eq!(header["type"], "header");
    assert_eq!(header["sample_rate_hz"], 10000.0);
    assert_eq!(header["channels"], serde_json::json!(["accel_x", "accel_y"]));
    assert_eq!(header["units"]["accel_y"], "m/s^2");
    assert_eq!(header["samples_expected"], SHORT_SAMPLES);
    let chunks: Vec<&serde_json::Value> = lines.iter().filter(|l| l["type"] == "chunk").collect();
    assert_eq!(chunks.len(), SHORT_SAMPLES.div_ceil(64));
    let mut counted = 0;
    for (i, chunk) in chunks.iter().enumerate() {
        assert_eq!(chunk["index"], i);
        assert!((chunk["start_s"].as_f64().unwrap() - counted as f64 / 10000.0).abs() < 1e-12, "{chunk}");
        let n = chunk["samples"]["accel_x"].as_array().unwrap().len();
        assert_eq!(chunk["samples"]["accel_y"].as_array().unwrap().len(), n);
        assert!(n == 64 || i == chunks.len() - 1, "chunk {i} has {n} samples");
        counted += n;
    }
    assert_eq!(counted, SHORT_SAMPLES);
    let end = lines.last().unwrap();
    assert_eq!(end["type"], "end");
    assert_eq!(end["samples"], SHORT_SAMPLES);
    assert_eq!(end["status"], "succeeded");
    assert_eq!(lines.len(), chunks.len() + 2);
}

#[test]
fn preset_and_request_merge_with_the_request_winning() {
    let request = r#"{"output": {"duration_s": 0.02, "settle_s": 0.005, "sample_rate_hz": 5000,
                     "channels": ["fault_size_mm", "accel_y"]}}"#;
    let o = simulate(&["--preset", "zheng2024-inner-2400", "--request", "-", "--quiet"], request);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = parse_csv(&stdout(&o));
    // The request's output fields override the preset's defaults ...
    assert_eq!(header, ["t_s", "fault_size_mm", "accel_y"]);
    assert_eq!(rows.len(), 100);
    // ... and the preset's staged law (0.14 / 0.43 / 0.71 mm, its life mapped onto the signal)
    // replaces the default constant 0.3 mm: the defect grows, never shrinks, and stays below 0.71 mm.
    let sizes: Vec<f64> = rows.iter().map(|r| r[1]).collect();
    assert!(sizes.windows(2).all(|w| w[1] >= w[0]), "the defect shrank: {sizes:?}");
    assert!(sizes[0] < 0.14, "starts at {} mm, past the generation stage", sizes[0]);
    assert!(sizes[sizes.len() - 1] > sizes[0] && sizes[sizes.len() - 1] <= 0.71 + 1e-6, "{sizes:?}");

    // Without a request the preset alone runs (its own defaults), here checked through the summary.
    let o = simulate(&["--preset", "zheng2024-inner-2400", "--request", "-"], r#"{"output": {"duration_s": 0.005}}"#);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("128 samples x 2 channels at 25600 Hz"), "{}", stderr(&o));

    // Two different presets are a contradiction, not a silent choice.
    let o = simulate(&["--preset", "zheng2024-inner-2400", "--request", "-"], r#"{"preset": "zheng2024-outer-2100"}"#);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).starts_with("error: /preset: "), "{}", stderr(&o));
}

#[test]
fn bad_fields_exit_2_with_one_pointer_per_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("signal.csv");
    let o = simulate(
        &["--request", "-", "--out", out.to_str().unwrap()],
        r#"{"operating": {"shaft_speed_rpm": -5, "radial_load_n": 0}, "output": {"channels": ["accel_y", "accel_y"]}}"#,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let errors: Vec<String> = stderr(&o).lines().map(str::to_owned).collect();
    let pointers: Vec<&str> =
        errors.iter().map(|l| l.strip_prefix("error: ").unwrap().split(':').next().unwrap()).collect();
    assert_eq!(pointers, ["/operating/shaft_speed_rpm", "/operating/radial_load_n", "/output/channels/1"]);
    assert!(errors[0].contains("-5 rpm"), "{}", errors[0]);
    assert!(o.stdout.is_empty());
    assert!(!out.exists(), "a refused request created its output file");

    // A type error and an unknown field name their place too.
    let o = simulate(&["--request", "-"], r#"{"operating": {"shaft_speed_rpm": "fast"}}"#);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).starts_with("error: /operating/shaft_speed_rpm: "), "{}", stderr(&o));
    let o = simulate(&["--request", "-"], r#"{"output": {"duraton_s": 1}}"#);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("duraton_s"), "{}", stderr(&o));
    // A file that is not there.
    let o = simulate(&["--request", dir.path().join("missing.json").to_str().unwrap()], "");
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing.json"), "{}", stderr(&o));
}

#[test]
fn an_unknown_preset_is_refused_with_the_known_names() {
    let o = simulate(&["--preset", "zheng2099"], "");
    assert_eq!(o.status.code(), Some(2));
    let text = stderr(&o);
    assert!(text.starts_with("error: /preset: "), "{text}");
    assert!(text.contains("zheng2099") && text.contains("zheng2024-outer-2100"), "{text}");
    assert!(o.stdout.is_empty());
}

#[test]
fn the_same_request_gives_the_same_bytes() {
    // Seeded randomness on: measurement noise and ball slip.
    let request = r#"{"output": {"duration_s": 0.02, "settle_s": 0.005, "sample_rate_hz": 10000,
                     "noise_rms_m_s2": 0.5, "slip": 0.01}, "seed": 11}"#;
    let a = simulate(&["--request", "-", "--format", "ndjson", "--quiet"], request);
    let b = simulate(&["--request", "-", "--format", "ndjson", "--quiet"], request);
    assert!(a.status.success() && b.status.success(), "{}", stderr(&a));
    assert!(a.stdout.len() > 1000);
    assert!(a.stdout == b.stdout, "two runs of one request differ");
    // The seed is what decides: another seed, another noise.
    let other = simulate(&["--request", "-", "--format", "ndjson", "--quiet"], &request.replace("11", "12"));
    assert!(other.status.success());
    assert!(other.stdout != a.stdout, "the seed changed nothing");
}

#[test]
fn csv_ndjson_and_json_carry_the_same_values() {
    let request = r#"{"output": {"duration_s": 0.02, "settle_s": 0.005, "sample_rate_hz": 10000,
                     "channels": ["accel_y", "disp_y", "fault_size_mm"]}}"#;
    let csv = simulate(&["--request", "-", "--format", "csv", "--quiet"], request);
    let ndjson = simulate(&["--request", "-", "--format", "ndjson", "--chunk-samples", "37", "--quiet"], request);
    let dir = tempfile::tempdir().unwrap();
    let json_path = dir.path().join("signal.json");
    let json =
        simulate(&["--request", "-", "--format", "json", "--out", json_path.to_str().unwrap(), "--quiet"], request);
    for o in [&csv, &ndjson, &json] {
        assert!(o.status.success(), "{}", stderr(o));
    }
    assert!(json.stdout.is_empty(), "--out still wrote to stdout");
    let (header, rows) = parse_csv(&stdout(&csv));
    let lines = parse_ndjson(&stdout(&ndjson));
    let document: serde_json::Value = serde_json::from_slice(&std::fs::read(&json_path).unwrap()).unwrap();
    assert_eq!(document["sample_count"], 200);
    assert_eq!(document["status"], "succeeded");
    assert_eq!(document["channels"], serde_json::json!(["accel_y", "disp_y", "fault_size_mm"]));
    assert_eq!(document["units"]["disp_y"], "m");
    for (column, name) in header.iter().enumerate().skip(1) {
        // Both texts are the shortest decimal that reads back as the f32: compare the f32 bit for bit.
        let from_csv: Vec<f32> = rows.iter().map(|r| r[column] as f32).collect();
        let from_ndjson = ndjson_channel(&lines, name);
        let from_json: Vec<f32> =
            document["samples"][name].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect();
        assert_eq!(from_csv.len(), 200, "{name}");
        assert_eq!(from_csv, from_ndjson, "{name}: csv and ndjson differ");
        assert_eq!(from_csv, from_json, "{name}: csv and json differ");
    }
    // Under the 12 kN downward load the ring sits at its static deflection, 80.39 um below the
    // outer ring centre (MODEL.md section 7), and vibrates about it by far less.
    let disp_y: Vec<f64> = rows.iter().map(|r| r[2]).collect();
    let mean = disp_y.iter().sum::<f64>() / disp_y.len() as f64;
    assert!((mean + 80.39e-6).abs() < 0.02 * 80.39e-6, "mean disp_y {mean} m");
    assert!(disp_y.iter().all(|d| (d - mean).abs() < 5e-6), "disp_y strays from its mean {mean} m");
}
