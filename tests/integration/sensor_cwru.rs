//! The measurement path of MODEL.md §10 against the CWRU drive-end records at 0 HP: the four
//! CWRU-class presets' `accel_sensor` (2 s at 12 kHz, settled part) against records 130 (outer
//! race), 105 (inner race), 118 (ball) and 97 (healthy, read at 48 kHz), with §10's bounds, and the
//! service's own diagnosis of each preset. Skips, loudly, only when the data folder is absent.

use spall::bearing::catalog;
use spall::signal::recording::{DecodeOptions, Format, Unit, decode};
use spall::signal::{AnalysisOptions, SpectrumOptions, SpectrumPlanner, Verdict, Welch, Window};
use spall::signal::{amplitude_spectrum, analyze, time_indicators};
use spall::sim::{Channel, Flow, Limits, normalize, parse_json, run};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// The figures §10 compares.
#[derive(Debug, Clone, Copy)]
struct Levels {
    rms: f64,
    kurtosis: f64,
    crest: f64,
    /// Share of the power in 2.5-4 kHz (Welch, Hann, 4096-sample segments at 12 kHz).
    band_share: f64,
}

fn levels(x: &[f64], fs: f64) -> Levels {
    let t = time_indicators(x).unwrap();
    let segment = ((4096.0 * fs / 12_000.0) as usize).next_power_of_two();
    let options = SpectrumOptions { window: Window::Hann, max_hz: None, welch: Some(Welch { segment, overlap: 0.5 }) };
    let s = amplitude_spectrum(x, fs, &options, &mut SpectrumPlanner::new()).unwrap();
    let power = |lo: f64, hi: f64| s.bins_in(lo, hi).map(|k| s.amplitudes[k].powi(2)).sum::<f64>();
    let band_share = power(2500.0, 4000.0) / power(s.resolution_hz, 0.5 * fs);
    Levels { rms: t.rms_m_s2, kurtosis: t.kurtosis, crest: t.crest_factor, band_share }
}

/// The drive-end signal of a record (m/s^2) at `fs`.
fn record(path: PathBuf, id: &str, fs: f64) -> Vec<f64> {
    let bytes = std::fs::read(&path).expect("readable data file");
    let options = DecodeOptions::new(Unit::G).with_sample_rate(fs).with_variable(format!("X{id}_DE_time"));
    decode(&bytes, Format::Mat, &options).unwrap().samples_m_s2
}

/// The preset's `accel_sensor`, 2 s at 12 kHz after its settling.
fn simulate(preset: &str) -> Vec<f64> {
    let body = format!(r#"{{"preset": "{preset}", "output": {{"duration_s": 2.0, "channels": ["accel_sensor"]}}}}"#);
    let sim = normalize(&parse_json(body.as_bytes()).unwrap(), &Limits::default()).unwrap();
    assert_eq!(sim.config.output.channels, [Channel::AccelSensor]);
    let mut x = Vec::new();
    run(&sim, 1 << 16, &AtomicBool::new(false), &mut |_| {}, &mut |chunk| {
        x.extend(chunk.samples[0].iter().map(|&v| f64::from(v)));
        Flow::Continue
    })
    .unwrap();
    x
}

/// The service's verdict on a 12 kHz signal of the CWRU drive-end bearing at 1797 rpm.
fn verdict(x: &[f64], fs: f64, rpm: f64) -> (Verdict, String) {
    let bearing = catalog::lookup("6205-2RS JEM").unwrap().geometry;
    let a = analyze(x, fs, &bearing, rpm, &AnalysisOptions::default(), &mut SpectrumPlanner::new()).unwrap();
    (a.diagnosis.verdict, format!("{:?}", a.diagnosis.scores))
}

/// A bound check that records what it found instead of stopping at the first miss.
fn within(failures: &mut Vec<String>, what: &str, simulated: f64, measured: f64, factor: f64) {
    let ratio = simulated / measured;
    if !(ratio <= factor && ratio >= 1.0 / factor) {
        failures
            .push(format!("{what}: simulated {simulated:.3} vs measured {measured:.3} ({ratio:.2}x, bound {factor}x)"));
    }
}

/// Which of §10's checks a run asserts: the ones the calibrated path meets, or the ones it does
/// not meet yet (the inner race's and the ball's path, MODEL.md §10 [open]; see docs/model.md §12).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Checks {
    Met,
    Open,
}

/// Simulates the four presets, compares them with the records, and returns the failures of the
/// `checks` asked for, with the whole table printed.
fn compare(checks: Checks) -> Option<Vec<String>> {
    let cases = [
        ("cwru-6205-outer-1797", "cwru", "130_outer_race_007_at6.mat", "130", 12_000.0, Verdict::OuterRace),
        ("cwru-6205-inner-1797", "cwru", "105_inner_race_007.mat", "105", 12_000.0, Verdict::InnerRace),
        ("cwru-6205-ball-1797", "cwru-12k-de", "12k_Drive_End_B007_0_118.mat", "118", 12_000.0, Verdict::Ball),
        ("cwru-6205-healthy-1797", "cwru", "97_normal.mat", "097", 48_000.0, Verdict::None),
    ];
    let mut paths = Vec::new();
    for (_, folder, file, ..) in cases {
        paths.push(crate::data::data_file(folder, file)?);
    }
    // The four simulations at once (2 s each at dt = 0.99 us).
    let simulated: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = cases.iter().map(|c| s.spawn(move || simulate(c.0))).collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (mut met, mut open) = (Vec::new(), Vec::new());
    let mut table = String::from(
        "record | RMS sim / meas (m/s^2) | kurtosis sim / meas | crest sim / meas | 2.5-4 kHz sim / meas | verdict sim / meas\n",
    );
    let mut rms = Vec::new();
    for ((case, path), sim) in cases.iter().zip(paths).zip(&simulated) {
        let (preset, _, _, id, fs, family) = *case;
        let measured = record(path, id, fs);
        let (m, s) = (levels(&measured, fs), levels(sim, 12_000.0));
        let (sim_verdict, sim_scores) = verdict(sim, 12_000.0, 1797.0);
        let (rec_verdict, _) = verdict(&measured, fs, 1797.0);
        table += &format!(
            "{id} | {:.3} / {:.3} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {} / {} {sim_scores}\n",
            s.rms,
            m.rms,
            s.kurtosis,
            m.kurtosis,
            s.crest,
            m.crest,
            s.band_share,
            m.band_share,
            sim_verdict.name(),
            rec_verdict.name()
        );
        let wrong_family =
            format!("{preset}: the diagnosis of accel_sensor says {}, not {}", sim_verdict.name(), family.name());
        match family {
            Verdict::OuterRace => {
                within(&mut met, &format!("{id} RMS"), s.rms, m.rms, 1.5);
                within(&mut met, &format!("{id} kurtosis"), s.kurtosis, m.kurtosis, 1.5);
            }
            Verdict::InnerRace => {
                within(&mut open, &format!("{id} RMS"), s.rms, m.rms, 1.5);
                within(&mut open, &format!("{id} kurtosis"), s.kurtosis, m.kurtosis, 1.5);
            }
            // §10: ball faults stay near kurtosis 3 at the sensor (118: 2.98).
            Verdict::Ball => within(&mut open, &format!("{id} kurtosis"), s.kurtosis, m.kurtosis, 1.5),
            _ => within(&mut met, &format!("{id} RMS"), s.rms, m.rms, 2.0),
        }
        if sim_verdict != family {
            if family == Verdict::Ball { open.push(wrong_family) } else { met.push(wrong_family) }
        }
        rms.push((s.rms, m.rms));
    }
    let (sim_ratio, measured_ratio) = (rms[1].0 / rms[0].0, rms[1].1 / rms[0].1);
    table += &format!("IR/OR RMS ratio: simulated {sim_ratio:.3}, measured {measured_ratio:.3}\n");
    within(&mut open, "IR/OR RMS ratio", sim_ratio, measured_ratio, 1.5);
    eprintln!("{table}");
    let failures = if checks == Checks::Met { met } else { open };
    Some(failures.into_iter().map(|f| format!("{f}\n{table}")).collect())
}

#[test]
fn the_outer_race_and_healthy_presets_read_like_records_130_and_97_and_every_race_preset_is_diagnosed() {
    let Some(failures) = compare(Checks::Met) else { return };
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// MODEL.md §10's bounds the calibrated path does not meet yet: the inner race reads about twice
/// too loud and too impulsive at every preload tried, and the ball far too loud (docs/model.md §12).
/// Run with `--ignored` to see the figures; the lead decides how the [open] path is modelled.
#[test]
#[ignore = "MODEL.md §10 [open]: the inner race's and the ball's path to the housing is not modelled yet"]
fn the_inner_race_and_ball_presets_read_like_records_105_and_118() {
    let Some(failures) = compare(Checks::Open) else { return };
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
