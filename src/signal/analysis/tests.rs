//! The analysis end to end on synthetic records.

use super::*;
use crate::bearing::FaultFrequencies;
use crate::bearing::catalog;
use crate::signal::diagnosis::Verdict;
use crate::signal::markers::Family;
use crate::signal::synthetic::{ImpulseTrain, Noise, add};
use crate::signal::window::Window;

fn cwru_de() -> Geometry {
    catalog::lookup("6205-2RS JEM").unwrap().geometry
}

/// A bearing-like record: impacts at `rate` ringing 3.2 kHz, in noise, at 12 kHz.
fn record(rate: f64, modulation: Option<(f64, f64)>, seed: u64) -> Vec<f64> {
    let fs = 12_000.0;
    let n = 1 << 17;
    let mut train = ImpulseTrain::new(rate, 3200.0, 0.04, 6.0);
    train.modulation = modulation;
    train.jitter = 0.01;
    train.seed = seed;
    add(&train.samples(n, fs), &Noise::new(seed).gaussian(n, 1.0))
}

#[test]
fn synthetic_outer_and_inner_race_faults_and_noise_are_told_apart() {
    let g = cwru_de();
    let rpm = 1797.0;
    let f = FaultFrequencies::at_rpm(&g, rpm);
    let mut planner = SpectrumPlanner::new();
    let opts = AnalysisOptions::default();
    let outer = analyze(&record(f.bpfo_hz * 1.005, None, 1), 12_000.0, &g, rpm, &opts, &mut planner).unwrap();
    assert_eq!(outer.diagnosis.verdict, Verdict::OuterRace, "{:#?}", outer.diagnosis.evidence);
    assert!(outer.envelope_band.low_hz <= 3200.0 && 3200.0 <= outer.envelope_band.high_hz);
    let inner =
        analyze(&record(f.bpfi_hz, Some((f.shaft_hz, 0.8)), 2), 12_000.0, &g, rpm, &opts, &mut planner).unwrap();
    assert_eq!(inner.diagnosis.verdict, Verdict::InnerRace, "{:#?}", inner.diagnosis.evidence);
    assert!(!inner.diagnosis.families[1].supporting_sidebands.is_empty());
    let noise = Noise::new(3).gaussian(1 << 17, 1.0);
    let healthy = analyze(&noise, 12_000.0, &g, rpm, &opts, &mut planner).unwrap();
    assert_eq!(healthy.diagnosis.verdict, Verdict::None, "{:#?}", healthy.diagnosis.evidence);
    // Every number is finite, and the JSON keeps the verdict where the API promises it
    let json = serde_json::to_value(&outer).unwrap();
    assert_eq!(json["diagnosis"]["verdict"], "outer_race");
    assert!(!serde_json::to_string(&outer).unwrap().contains("null,null"));
}

#[test]
fn a_constant_speed_record_analysed_in_orders_gives_the_same_verdict_as_in_hz() {
    let g = cwru_de();
    let rpm = 1797.0;
    let f = FaultFrequencies::at_rpm(&g, rpm);
    let mut planner = SpectrumPlanner::new();
    let hz = AnalysisOptions::default();
    let orders = AnalysisOptions { kind: SpectrumKind::OrderEnvelope, ..AnalysisOptions::default() };
    let cases = [
        (record(f.bpfo_hz, None, 11), Verdict::OuterRace),
        (record(f.bpfi_hz, Some((f.shaft_hz, 0.8)), 12), Verdict::InnerRace),
        (Noise::new(13).gaussian(1 << 17, 1.0), Verdict::None),
    ];
    for (x, expected) in cases {
        let a = analyze(&x, 12_000.0, &g, rpm, &hz, &mut planner).unwrap();
        let b = analyze(&x, 12_000.0, &g, rpm, &orders, &mut planner).unwrap();
        assert_eq!(a.diagnosis.verdict, expected, "{:#?}", a.diagnosis.evidence);
        assert_eq!(b.diagnosis.verdict, expected, "{:#?}", b.diagnosis.evidence);
        assert_eq!(b.spectrum.axis, SpectrumAxis::Order);
        assert_eq!(b.envelope_band.low_hz, a.envelope_band.low_hz);
        if expected == Verdict::OuterRace {
            // The line sits at BPFO's order, 3.5848.
            let m = b.markers.iter().find(|m| m.is_fundamental() && m.family == Family::OuterRace).unwrap();
            assert!((m.expected_hz - 3.5848).abs() < 1e-3, "{}", m.expected_hz);
            assert!(m.prominence.unwrap() > 10.0);
        }
    }
    // The order spectrum of the raw signal is served too.
    let raw = AnalysisOptions { kind: SpectrumKind::Order, ..AnalysisOptions::default() };
    let x = record(f.bpfo_hz, None, 14);
    let c = analyze(&x, 12_000.0, &g, rpm, &raw, &mut planner).unwrap();
    assert_eq!((c.spectrum.kind, c.spectrum.amplitude_unit.as_str()), (SpectrumKind::Order, "m/s^2"));
    assert_eq!(c.diagnosis.verdict, Verdict::OuterRace);
}

#[test]
fn a_record_that_cannot_resolve_any_fault_line_is_refused_not_called_healthy() {
    let g = cwru_de();
    let mut planner = SpectrumPlanner::new();
    let opts = AnalysisOptions::default();
    // 10 rpm: BPFO 0.60 Hz, BPFI 0.90 Hz, BSF 0.24 Hz in a 0.34 s record (2.9 Hz bins).
    let short = Noise::new(5).gaussian(4096, 1.0);
    let error = analyze(&short, 12_000.0, &g, 10.0, &opts, &mut planner).unwrap_err();
    let SignalError::FaultLinesUnresolvable { needed_duration_s, duration_s, .. } = &error else { panic!("{error:?}") };
    assert!((duration_s - 4096.0 / 12_000.0).abs() < 1e-12);
    // BSF at 10 rpm is the lowest line: 2.5 bins of it need 2.5 / 0.2362 Hz = 10.6 s.
    let bsf = FaultFrequencies::at_rpm(&g, 10.0).bsf_hz;
    assert!((needed_duration_s - 2.5 / bsf).abs() < 1e-9, "{needed_duration_s} s");
    assert_eq!(error.parameter(), "samples");
    assert!(error.to_string().contains("BPFO 0.60 Hz"), "{error}");
    // Sampled at 64 Hz, no envelope spectrum reaches BPFO (107 Hz) at 1797 rpm.
    let slow = Noise::new(6).gaussian(4096, 1.0);
    let error = analyze(&slow, 64.0, &g, 1797.0, &opts, &mut planner).unwrap_err();
    assert!(matches!(error, SignalError::FaultLinesUnresolvable { nyquist_hz: 32.0, .. }), "{error:?}");
    // Long enough at the same speed, the record is analysed (and found healthy).
    let long = Noise::new(7).gaussian(1 << 18, 1.0);
    let healthy = analyze(&long, 12_000.0, &g, 60.0, &opts, &mut planner).unwrap();
    assert_eq!(healthy.diagnosis.verdict, Verdict::None);
}

#[test]
fn the_fft_kind_with_welch_returns_the_amplitude_spectrum() {
    let g = cwru_de();
    let f = FaultFrequencies::at_rpm(&g, 1797.0);
    let x = record(f.bpfo_hz, None, 4);
    let opts = AnalysisOptions {
        kind: SpectrumKind::Fft,
        welch_segment: Some(4096),
        max_hz: Some(5000.0),
        ..Default::default()
    };
    let a = analyze(&x, 12_000.0, &g, 1797.0, &opts, &mut SpectrumPlanner::new()).unwrap();
    assert_eq!(a.spectrum.kind, SpectrumKind::Fft);
    assert_eq!(a.spectrum.amplitude_unit, "m/s^2");
    assert!((a.spectrum.resolution_hz - 12_000.0 / 4096.0).abs() < 1e-12);
    assert_eq!(a.spectrum.welch.unwrap().segments, 63);
    assert!((a.spectrum.max_hz - 5000.0).abs() < a.spectrum.resolution_hz);
    assert_eq!(a.spectrum.frequencies_hz.len(), a.spectrum.amplitudes.len());
    // The diagnosis still comes from the envelope
    assert_eq!(a.diagnosis.verdict, Verdict::OuterRace);
}

#[test]
fn bad_options_name_their_parameter() {
    let g = cwru_de();
    let x = Noise::new(1).gaussian(4096, 1.0);
    let mut p = SpectrumPlanner::new();
    let run = |o: AnalysisOptions, p: &mut SpectrumPlanner| analyze(&x, 12_000.0, &g, 1797.0, &o, p).unwrap_err();
    let cases: Vec<(AnalysisOptions, &str)> = vec![
        (AnalysisOptions { band_low_hz: Some(2000.0), ..Default::default() }, "band_high_hz"),
        (
            AnalysisOptions { band_low_hz: Some(5000.0), band_high_hz: Some(2000.0), ..Default::default() },
            "band_low_hz",
        ),
        (
            AnalysisOptions { band_low_hz: Some(2000.0), band_high_hz: Some(7000.0), ..Default::default() },
            "band_high_hz",
        ),
        (
            AnalysisOptions { band_low_hz: Some(2000.0), band_high_hz: Some(2001.0), ..Default::default() },
            "band_high_hz",
        ),
        (AnalysisOptions { harmonics: 0, ..Default::default() }, "harmonics"),
        (AnalysisOptions { sidebands: 50, ..Default::default() }, "sidebands"),
        (AnalysisOptions { tolerance_percent: f64::NAN, ..Default::default() }, "tolerance_percent"),
        (AnalysisOptions { max_hz: Some(9000.0), ..Default::default() }, "max_hz"),
        (AnalysisOptions { welch_segment: Some(1024), ..Default::default() }, "welch_segment"),
        (AnalysisOptions { kind: SpectrumKind::Fft, welch_segment: Some(8192), ..Default::default() }, "welch_segment"),
        (AnalysisOptions { welch_overlap: Some(0.5), ..Default::default() }, "welch_overlap"),
        (AnalysisOptions { kurtogram_max_level: Some(13), ..Default::default() }, "kurtogram_max_level"),
        (AnalysisOptions { lines: 1000, ..Default::default() }, "lines"),
    ];
    for (options, parameter) in cases {
        let e = run(options.clone(), &mut p);
        assert_eq!(e.parameter(), parameter, "{options:?}: {e}");
        assert_eq!(e.scope(), crate::signal::ErrorScope::Options, "{e}");
    }
    let e = analyze(&x, 12_000.0, &g, -5.0, &AnalysisOptions::default(), &mut p).unwrap_err();
    assert_eq!(e.parameter(), "shaft_speed_rpm");
    let e = analyze(&x[..100], 12_000.0, &g, 1797.0, &AnalysisOptions::default(), &mut p).unwrap_err();
    assert_eq!(e, SignalError::TooShort { samples: 100, min_samples: MIN_ANALYSIS_SAMPLES });
    let mut bad = g;
    bad.balls = 1;
    let e = analyze(&x, 12_000.0, &bad, 1797.0, &AnalysisOptions::default(), &mut p).unwrap_err();
    assert_eq!((e.parameter(), e.scope()), ("balls", crate::signal::ErrorScope::Bearing));
    let e = analyze(&[1.0; 1000], 12_000.0, &g, 1797.0, &AnalysisOptions::default(), &mut p).unwrap_err();
    assert!(matches!(e, SignalError::ConstantSignal { .. }));
}

/// Every null in a document, with the key it sits under.
fn nulls(v: &serde_json::Value, key: &str, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => out.push(key.to_string()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| nulls(x, key, out)),
        serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| nulls(x, k, out)),
        _ => {}
    }
}

#[test]
fn an_ottawa_style_mat_file_with_a_1024_pulse_encoder_is_diagnosed_in_orders() {
    // The layout of the University of Ottawa variable-speed set (Huang & Baddour 2018): a MAT file
    // with `Channel_1` (accelerometer) and `Channel_2` (raw encoder pulses, 0/5 V, 1024 per
    // revolution), 200 kHz, the speed wandering 14 -> 24 Hz. Here 2 s of a run-up with impacts at
    // BPFO's order, ringing 5 kHz, in noise.
    use crate::signal::recording::mat::tests::{doubles, mat_file};
    use crate::signal::recording::{DecodeOptions, Format, Unit, decode};
    let (fs, seconds, ppr) = (200_000.0, 2.0, 1024u32);
    let n = (fs * seconds) as usize;
    let g = cwru_de();
    let bpfo_order = crate::bearing::FaultFrequencies::at_rpm(&g, 60.0).bpfo_hz;
    // Shaft angle under a linear 14 -> 24 Hz ramp (rev).
    let revs = |t: f64| 14.0 * t + 2.5 * t * t;
    let mut accel = Noise::new(3).gaussian(n, 0.6);
    let mut k = 1.0;
    loop {
        // The time of the k-th impact: revs(t) = k / bpfo_order, solved for t.
        let target = k / bpfo_order;
        let t = (-14.0 + (14.0f64 * 14.0 + 10.0 * target).sqrt()) / 5.0;
        let start = (t * fs).ceil() as usize;
        if start >= n {
            break;
        }
        for (j, v) in accel[start..n.min(start + 600)].iter_mut().enumerate() {
            let tau = j as f64 / fs;
            *v += 8.0
                * (-2.0 * std::f64::consts::PI * 5000.0 * 0.03 * tau).exp()
                * (2.0 * std::f64::consts::PI * 5000.0 * tau).sin();
        }
        k += 1.0;
    }
    let encoder: Vec<f64> =
        (0..n).map(|i| if (revs(i as f64 / fs) * f64::from(ppr)).fract() < 0.5 { 5.0 } else { 0.0 }).collect();
    let file = mat_file(&[(doubles("Channel_1", &accel), false), (doubles("Channel_2", &encoder), true)]);
    let mut options = DecodeOptions::new(Unit::G);
    options.sample_rate_hz = Some(fs);
    options.variable = Some("Channel_1".into());
    let recording = decode(&file, Format::Mat, &options).unwrap();
    options.variable = Some("Channel_2".into());
    options.unit = Unit::MetrePerSecondSquared;
    let tach = decode(&file, Format::Mat, &options).unwrap();
    let mut planner = SpectrumPlanner::new();
    let speed = SpeedSource::Tach { samples: &tach.samples_m_s2, pulses_per_rev: ppr };
    let a = analyze_recording_with_speed(&recording, &g, speed, &AnalysisOptions::default(), &mut planner).unwrap();
    assert_eq!(a.diagnosis.verdict, Verdict::OuterRace, "{:?}", a.diagnosis);
    // The range is taken over one revolution's worth of edges: the first and last revolutions'
    // mean speeds, within 2 % of the ends of the ramp.
    let shaft = &a.shaft_speed;
    assert!((shaft.min_rpm.unwrap() / (14.0 * 60.0) - 1.0).abs() < 0.02, "{:?}", shaft.min_rpm);
    assert!((shaft.max_rpm.unwrap() / (24.0 * 60.0) - 1.0).abs() < 0.02, "{:?}", shaft.max_rpm);
}

#[test]
fn awkward_signals_give_finite_documents() {
    // serde_json writes NaN and infinity as null: only optional fields may be null
    let optional = [
        "recording",
        "refined_from",
        "shaft_line_prominence",
        "velocity",
        "kurtogram",
        "band",
        "welch",
        "found_hz",
        "amplitude",
        "noise_floor",
        "prominence",
        "marker",
        "fundamental_prominence",
        "fundamental_modulation",
        "band_low_hz",
        "band_high_hz",
        "max_hz",
        "welch_segment",
        "welch_overlap",
        "kurtogram_max_level",
        "sideband_of",
    ];
    let g = cwru_de();
    let mut p = SpectrumPlanner::new();
    let fs = 12_000.0;
    let n = 1 << 14;
    let pure = crate::signal::synthetic::sine(n, fs, 1000.0, 3.0, 0.0);
    let impulses = ImpulseTrain::new(107.0, 3000.0, 0.05, 1.0).samples(n, fs);
    let mut spike = vec![0.0; n];
    spike[100] = 1e9;
    let cases: Vec<(Vec<f64>, f64, f64)> =
        vec![(pure, fs, 1797.0), (impulses, fs, 1797.0), (spike, fs, 1797.0), (record(100.0, None, 9), 1.0, 1.0)];
    for (i, (x, rate, rpm)) in cases.into_iter().enumerate() {
        let a = analyze(&x[..n], rate, &g, rpm, &AnalysisOptions::default(), &mut p).unwrap();
        let mut found = Vec::new();
        nulls(&serde_json::to_value(&a).unwrap(), "", &mut found);
        found.retain(|k| !optional.contains(&k.as_str()));
        assert!(found.is_empty(), "case {i}: null (NaN or infinite) at {found:?}");
        assert!(a.spectrum.amplitudes.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn the_documents_have_schemas_for_the_openapi_spec() {
    use utoipa::PartialSchema;
    let analysis = serde_json::to_value(Analysis::schema()).unwrap();
    let text = analysis.to_string();
    for field in ["diagnosis", "spectrum", "markers", "strongest_lines", "shaft_speed", "indicators"] {
        assert!(text.contains(field), "{field} missing from the Analysis schema");
    }
    let options = serde_json::to_value(AnalysisOptions::schema()).unwrap().to_string();
    assert!(options.contains("band_low_hz") && options.contains("welch_segment"), "{options}");
}

#[test]
fn options_reject_unknown_fields_and_fill_defaults() {
    let o: AnalysisOptions = serde_json::from_str(r#"{"kind": "fft", "window": "flat_top"}"#).unwrap();
    assert_eq!(o.kind, SpectrumKind::Fft);
    assert_eq!(o.window, Window::FlatTop);
    assert_eq!(o.harmonics, 3);
    assert!(serde_json::from_str::<AnalysisOptions>(r#"{"harmonic": 3}"#).is_err());
    assert!(serde_json::from_str::<AnalysisOptions>(r#"{"window": "hamming"}"#).is_err());
}
