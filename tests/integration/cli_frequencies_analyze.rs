//! `spall frequencies` and `spall analyze`, run as a user runs them.

use spall::bearing::{FaultFrequencies, catalog};
use spall::signal::synthetic::{ImpulseTrain, Noise, add};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn spall(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spall")).args(args).output().expect("the spall binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn frequencies_prints_a_table_in_hz_and_orders() {
    let o = spall(&["frequencies", "6205-2RS JEM", "--rpm", "1797", "--harmonics", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let bpfo = text.lines().find(|l| l.starts_with("BPFO")).expect("a BPFO row");
    let cells: Vec<&str> = bpfo.split_whitespace().collect();
    assert_eq!(cells[1], "3.5848", "{bpfo}");
    assert!((cells[2].parse::<f64>().unwrap() - 3.5848 * 1797.0 / 60.0).abs() < 0.01, "{bpfo}");
    assert!((cells[3].parse::<f64>().unwrap() - 2.0 * 3.5848 * 1797.0 / 60.0).abs() < 0.02, "{bpfo}");
    for row in ["FTF", "BPFI", "BSF"] {
        assert!(text.lines().any(|l| l.starts_with(row)), "no {row} row: {text}");
    }
}

#[test]
fn frequencies_json_keys_carry_units() {
    let g = r#"{"balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55}"#;
    let o = spall(&["frequencies", "--geometry", g, "--rpm", "2100", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    // MODEL.md section 1: UER204 at 2100 rpm
    for (key, expected) in [("bpfo_hz", 107.91), ("bpfi_hz", 172.09), ("ftf_hz", 13.488), ("bsf_hz", 72.33)] {
        assert!((v[key].as_f64().unwrap() - expected).abs() < 5e-3, "{key}: {}", v[key]);
    }
    assert!((v["orders"]["bpfi"].as_f64().unwrap() - 4.9169).abs() < 5e-5);
}

#[test]
fn frequencies_errors_name_the_problem() {
    let o = spall(&["frequencies", "6999-ZZ", "--rpm", "1000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("6999-ZZ"), "{}", stderr(&o));
    let o = spall(&["frequencies", "UER204", "--rpm", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--rpm"), "{}", stderr(&o));
    let o = spall(&[
        "frequencies",
        "--geometry",
        r#"{"balls": 2, "ball_diameter_mm": 8, "pitch_diameter_mm": 35}"#,
        "--rpm",
        "1000",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("geometry/balls"), "{}", stderr(&o));
    let o = spall(&["frequencies", "--rpm", "1000"]);
    assert_eq!(o.status.code(), Some(2), "neither a designation nor a geometry");
}

/// An outer-race-like record for the CWRU drive-end bearing at 1797 rpm: impacts at BPFO
/// ringing 3.5 kHz, in noise, at 12 kHz, in g.
fn outer_race_g(seconds: f64) -> Vec<f64> {
    let fs = 12_000.0;
    let n = (seconds * fs) as usize;
    let f = FaultFrequencies::at_rpm(&catalog::lookup("6205-2RS JEM").unwrap().geometry, 1797.0);
    let mut train = ImpulseTrain::new(f.bpfo_hz * 1.004, 3500.0, 0.04, 0.8);
    train.jitter = 0.01;
    add(&train.samples(n, fs), &Noise::new(5).gaussian(n, 0.1))
}

fn write_csv(dir: &Path, samples: &[f64]) -> PathBuf {
    let path = dir.join("rig.csv");
    let mut text = String::from("t_s,accel_g\n");
    for (i, x) in samples.iter().enumerate() {
        text.push_str(&format!("{},{x}\n", i as f64 / 12_000.0));
    }
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn analyze_a_csv_recording_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path(), &outer_race_g(4.0));
    let csv = csv.to_str().unwrap();
    let base = ["analyze", csv, "--bearing", "6205-2RS JEM", "--rpm", "1797", "--unit", "g"];
    let with = |extra: &[&str]| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend_from_slice(extra);
        spall(&a)
    };
    let o = with(&["--sample-rate", "12000", "--column", "accel_g", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["diagnosis"]["verdict"], "outer_race", "{}", v["diagnosis"]["evidence"]);
    assert_eq!(v["recording"]["source"], "column 1 (accel_g)");
    assert_eq!(v["sample_rate_hz"], 12_000.0);
    assert!(v["spectrum"]["frequencies_hz"].as_array().unwrap().len() > 100);
    assert!(v["indicators"]["rms_m_s2"].as_f64().unwrap() > 0.0);
    // The text report says the same
    let o = with(&["--sample-rate", "12000", "--column", "1", "--band", "2500,4500"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("Verdict: outer_race"), "{text}");
    assert!(text.contains("Envelope band 2500-4500 Hz (as given)"), "{text}");
    assert!(text.contains("1xBPFO"), "{text}");
    // CSV carries no sample rate
    let o = with(&["--column", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--sample-rate"), "{}", stderr(&o));
    // Two columns and none chosen
    let o = with(&["--sample-rate", "12000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("accel_g") && stderr(&o).contains("--column"), "{}", stderr(&o));
    // Bad bands are refused, never clamped
    let o = with(&["--sample-rate", "12000", "--column", "1", "--band", "5000,2000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("band_low_hz"), "{}", stderr(&o));
    let o = with(&["--sample-rate", "12000", "--column", "1", "--band", "2000,9000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("Nyquist"), "{}", stderr(&o));
    // Unknown units and options are named
    let o = spall(&[
        "analyze",
        csv,
        "--bearing",
        "6205-2RS JEM",
        "--rpm",
        "1797",
        "--unit",
        "furlong",
        "--sample-rate",
        "12000",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("m/s^2"), "{}", stderr(&o));
    let o = with(&["--sample-rate", "12000", "--column", "1", "--options", r#"{"harmonic": 3}"#]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("harmonic"), "{}", stderr(&o));
}

#[test]
fn analyze_a_wav_recording_and_refuse_a_contradicting_rate() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.wav");
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 12_000,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let mut w = hound::WavWriter::create(&path, spec).unwrap();
    for x in outer_race_g(3.0) {
        w.write_sample(x as f32).unwrap();
    }
    w.finalize().unwrap();
    let wav = path.to_str().unwrap();
    let o = spall(&["analyze", wav, "--bearing", "6205-2RS JEM", "--rpm", "1797", "--unit", "g", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["diagnosis"]["verdict"], "outer_race");
    assert_eq!(v["recording"]["file_sample_rate_hz"], 12_000.0);
    let o =
        spall(&["analyze", wav, "--bearing", "6205-2RS JEM", "--rpm", "1797", "--unit", "g", "--sample-rate", "25600"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("contradicts"), "{}", stderr(&o));
}

#[test]
fn analyze_refuses_missing_and_corrupt_files() {
    // A file that is not there is bad input, exit 2, as `spall simulate --request` gives.
    let o = spall(&["analyze", "/nonexistent/x.mat", "--bearing", "UER204", "--rpm", "2100", "--unit", "g"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/x.mat"), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("garbage.mat");
    std::fs::write(&path, b"MATLAB 5.0 MAT-file, but then nothing useful").unwrap();
    let o = spall(&[
        "analyze",
        path.to_str().unwrap(),
        "--bearing",
        "UER204",
        "--rpm",
        "2100",
        "--unit",
        "g",
        "--sample-rate",
        "25600",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("MAT: truncated"), "{}", stderr(&o));
}

#[test]
fn analyze_cwru_130_prints_the_verdict_where_the_api_puts_it() {
    let Some(path) = crate::data::cwru_file("130_outer_race_007_at6.mat") else { return };
    let file = path.to_str().unwrap();
    let args = ["analyze", file, "--bearing", "6205-2RS JEM", "--rpm", "1796", "--unit", "g"];
    // The .mat carries no sample rate, and holds several variables
    let o = spall(&[&args[..], &["--variable", "X130_DE_time"]].concat());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--sample-rate"), "{}", stderr(&o));
    let o = spall(&[&args[..], &["--sample-rate", "12000"]].concat());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("X130_DE_time (double 121991x1)"), "{}", stderr(&o));
    let o = spall(&[&args[..], &["--sample-rate", "12000", "--variable", "X130_DE_time", "--json"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["diagnosis"]["verdict"], "outer_race");
    let bpfo = v["markers"].as_array().unwrap().iter().find(|m| m["label"] == "1xBPFO").unwrap();
    assert!((bpfo["found_hz"].as_f64().unwrap() / 107.3 - 1.0).abs() < 0.01, "{bpfo}");
}

/// A run-up record for the CWRU drive-end bearing: 20 -> 30 Hz over 4 s at 12 kHz, impacts at
/// BPFO's order ringing 3.5 kHz in noise (g), and a 0/5 V tach of one pulse per revolution.
fn run_up_csv(dir: &Path) -> PathBuf {
    let fs = 12_000.0;
    let n = (4.0 * fs) as usize;
    let turns = |t: f64| 20.0 * t + 1.25 * t * t;
    let bpfo = FaultFrequencies::at_rpm(&catalog::lookup("6205-2RS JEM").unwrap().geometry, 60.0).bpfo_hz;
    let noise = Noise::new(9).gaussian(n, 0.1);
    let mut x = noise.clone();
    let mut k = 1.0;
    loop {
        // Impact k where bpfo * turns(t) = k.
        let t_k = (-20.0 + (400.0 + 5.0 * k / bpfo).sqrt()) / 2.5;
        if t_k >= 4.0 {
            break;
        }
        let first = (t_k * fs).ceil() as usize;
        for (i, v) in x.iter_mut().enumerate().skip(first).take(120) {
            let dt = i as f64 / fs - t_k;
            *v += 0.8 * (-dt / 0.004).exp() * (std::f64::consts::TAU * 3500.0 * dt).sin();
        }
        k += 1.0;
    }
    let path = dir.join("run_up.csv");
    let mut text = String::from("t_s,accel_g,tach_v\n");
    for (i, v) in x.iter().enumerate() {
        let c = turns(i as f64 / fs);
        let tach = if c - c.floor() < 0.5 { 5.0 } else { 0.0 };
        text.push_str(&format!("{},{v},{tach}\n", i as f64 / fs));
    }
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn analyze_a_run_up_in_orders_from_its_tach_column_or_a_speed_table() {
    let dir = tempfile::tempdir().unwrap();
    let csv = run_up_csv(dir.path());
    let csv = csv.to_str().unwrap();
    let base = ["analyze", csv, "--bearing", "6205-2RS JEM", "--unit", "g", "--sample-rate", "12000"];
    let with = |extra: &[&str]| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend_from_slice(extra);
        spall(&a)
    };
    let o = with(&["--column", "accel_g", "--tach", "tach_v", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["diagnosis"]["verdict"], "outer_race", "{}", v["diagnosis"]["evidence"]);
    assert_eq!(v["spectrum"]["axis"], "order");
    let (lo, hi) = (v["shaft_speed"]["min_rpm"].as_f64().unwrap(), v["shaft_speed"]["max_rpm"].as_f64().unwrap());
    assert!((lo / 1200.0 - 1.0).abs() < 0.03 && (hi / 1800.0 - 1.0).abs() < 0.03, "{lo}-{hi}");
    // The same from a speed table file, in the text report.
    let table = dir.path().join("speed.csv");
    std::fs::write(&table, "t_s,rpm\n0,1200\n4,1800\n").unwrap();
    let o = with(&["--column", "accel_g", "--speed-table", table.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("Verdict: outer_race"), "{text}");
    assert!(text.contains("spectra in orders"), "{text}");
    // A tach column that is not a tach is refused, naming --tach.
    let o = with(&["--column", "accel_g", "--tach", "t_s"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tach"), "{}", stderr(&o));
}
