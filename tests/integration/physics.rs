//! What the model must reproduce (MODEL.md §7), through the whole chain a user gets: request ->
//! normalisation -> static start -> Newmark steps -> anti-alias decimation -> squared-envelope
//! spectrum. Spectra compare absolute squared-envelope amplitudes (same band, window, length)
//! against the healthy bearing; the band is the plan's [0.5 f_ring,min, 2.5 f_ring,max].
//!
//! The vertical ring acceleration (`accel_y`, the load direction) carries the fault signature.

use spall::bearing::FaultFrequencies;
use spall::model::{BearingModel, DefectParams, ModelParams, StaticState};
use spall::signal::{
    Band, EnvelopeSpectrum, SpectrumOptions, SpectrumPlanner, Window, amplitude_spectrum, squared_envelope_spectrum,
    time_indicators,
};
use spall::sim::{Flow, Limits, Simulation, SimulationRequest, normalize, parse_json, run};
use spall::solver::{NewtonOptions, Scheme, SolverError};
use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, OnceLock};

/// A finished simulation: its normalised form and its `accel_y` samples.
struct Run {
    sim: Simulation,
    accel_y: Vec<f64>,
}

impl Run {
    fn frequencies(&self) -> FaultFrequencies {
        self.sim.config.fault_frequencies
    }

    /// The squared-envelope spectrum of `accel_y` in the plan's band, Hann window, whole record.
    fn envelope(&self) -> EnvelopeSpectrum {
        self.envelope_in(self.sim.plan.envelope_band_hz)
    }

    fn envelope_in(&self, band: [f64; 2]) -> EnvelopeSpectrum {
        let fs = self.sim.config.output.sample_rate_hz;
        let mut planner = SpectrumPlanner::new();
        squared_envelope_spectrum(
            &self.accel_y,
            fs,
            Band::new(band[0], band[1]),
            Window::Hann,
            Some(1500.0),
            &mut planner,
        )
        .expect("envelope spectrum")
    }
}

/// The squared-envelope amplitude at `f` (largest bin within one bin of it).
fn line(env: &EnvelopeSpectrum, f: f64) -> f64 {
    env.spectrum.amplitude_near(f, env.spectrum.resolution_hz).expect("line inside the spectrum")
}

fn db(ratio: f64) -> f64 {
    10.0 * ratio.log10()
}

/// One simulation per request body, computed by whichever test asks first.
type RunCache = Mutex<HashMap<String, Arc<OnceLock<Arc<Run>>>>>;

/// Runs a request once per test binary, however many tests ask for it.
fn simulate(body: &str) -> Arc<Run> {
    static CACHE: OnceLock<RunCache> = OnceLock::new();
    let slot = {
        let mut cache = CACHE.get_or_init(Default::default).lock().unwrap();
        cache.entry(body.to_owned()).or_default().clone()
    };
    slot.get_or_init(|| Arc::new(simulate_uncached(body))).clone()
}

fn simulate_uncached(body: &str) -> Run {
    let request: SimulationRequest = parse_json(body.as_bytes()).unwrap_or_else(|e| panic!("{body}: {e:?}"));
    let mut request = request;
    let output = request.output.get_or_insert_with(Default::default);
    output.channels.get_or_insert_with(|| vec![spall::sim::Channel::AccelY]);
    let sim = normalize(&request, &Limits::default()).unwrap_or_else(|e| panic!("{body}: {e:?}"));
    let y =
        sim.config.output.channels.iter().position(|c| *c == spall::sim::Channel::AccelY).expect("accel_y requested");
    let mut accel_y = Vec::with_capacity(sim.config.timing.output_samples as usize);
    let cancel = AtomicBool::new(false);
    run(&sim, 8192, &cancel, &mut |_| {}, &mut |chunk| {
        accel_y.extend(chunk.samples[y].iter().map(|&v| f64::from(v)));
        Flow::Continue
    })
    .unwrap_or_else(|e| panic!("{body}: {e}"));
    assert_eq!(accel_y.len() as u64, sim.config.timing.output_samples);
    Run { sim, accel_y }
}

const HEALTHY: &str = r#"{"fault": {"location": "none"}}"#;
/// The default request: a 0.3 mm outer-race defect, impact model `none`.
const OUTER_03: &str = r#"{}"#;

/// An outer-race defect of `size_mm` with `impact`, everything else default, N internal steps per sample.
fn outer_at(size_mm: f64, impact: &str, steps_per_sample: u32) -> String {
    if size_mm == 0.3 && impact == "none" && steps_per_sample == 40 {
        return OUTER_03.to_owned();
    }
    // Exactly 1/(N fs): N = ceil(1/(fs dt)) is N, the round-off of the product being absorbed
    // by steps_per_sample's tolerance for ratios that are integers up to round-off.
    let dt = 1.0 / (f64::from(steps_per_sample) * 25600.0);
    format!(
        r#"{{"fault": {{"size": {{"law": "constant", "size_mm": {size_mm}}}, "impact": {{"model": "{impact}"}}}},
            "solver": {{"time_step_s": {dt:e}}}}}"#
    )
}

fn outer(size_mm: f64, impact: &str) -> String {
    outer_at(size_mm, impact, 40)
}

#[test]
fn outer_race_fault_peaks_at_bpfo_within_one_bin_with_its_harmonics() {
    let (fault, healthy) = (simulate(OUTER_03), simulate(HEALTHY));
    let f = fault.frequencies();
    let (env, env_h) = (fault.envelope(), healthy.envelope());
    let peak = env.spectrum.peak_in(5.0, 1000.0).unwrap();
    let bin = env.spectrum.resolution_hz;
    assert!(
        (peak.frequency_hz - f.bpfo_hz).abs() <= bin,
        "strongest line {} Hz, BPFO {} Hz",
        peak.frequency_hz,
        f.bpfo_hz
    );
    for k in [1.0, 2.0, 3.0] {
        let gain = db(line(&env, k * f.bpfo_hz) / line(&env_h, k * f.bpfo_hz));
        assert!(gain >= 20.0, "{k} x BPFO stands {gain:.1} dB above the healthy bearing's");
    }
}

#[test]
fn inner_race_fault_shows_bpfi_with_shaft_sidebands() {
    let (fault, healthy) = (simulate(r#"{"fault": {"location": "inner"}}"#), simulate(HEALTHY));
    let f = fault.frequencies();
    let (env, env_h) = (fault.envelope(), healthy.envelope());
    let bin = env.spectrum.resolution_hz;
    // BPFI is the strongest line between its sidebands, within one bin of the kinematic value.
    let local = env.spectrum.peak_in(f.bpfi_hz - 0.4 * f.shaft_hz, f.bpfi_hz + 0.4 * f.shaft_hz).unwrap();
    assert!((local.frequency_hz - f.bpfi_hz).abs() <= bin, "line {} Hz, BPFI {} Hz", local.frequency_hz, f.bpfi_hz);
    for (name, freq) in [
        ("BPFI", f.bpfi_hz),
        ("BPFI - f_r", f.bpfi_hz - f.shaft_hz),
        ("BPFI + f_r", f.bpfi_hz + f.shaft_hz),
        ("2 BPFI", 2.0 * f.bpfi_hz),
    ] {
        let gain = db(line(&env, freq) / line(&env_h, freq));
        assert!(gain >= 20.0, "{name} ({freq:.2} Hz) stands {gain:.1} dB above the healthy bearing's");
    }
    // The sidebands are real lines, not the skirt of BPFI: each is a local maximum.
    for freq in [f.bpfi_hz - f.shaft_hz, f.bpfi_hz + f.shaft_hz] {
        let p = env.spectrum.peak_in(freq - 0.4 * f.shaft_hz, freq + 0.4 * f.shaft_hz).unwrap();
        assert!(
            (p.frequency_hz - freq).abs() <= bin,
            "sideband expected at {freq:.2} Hz, strongest at {} Hz",
            p.frequency_hz
        );
    }
}

#[test]
fn ball_fault_peaks_at_two_bsf_with_cage_sidebands() {
    let (fault, healthy) = (simulate(r#"{"fault": {"location": "ball"}}"#), simulate(HEALTHY));
    let f = fault.frequencies();
    let (env, env_h) = (fault.envelope(), healthy.envelope());
    let bin = env.spectrum.resolution_hz;
    let peak = env.spectrum.peak_in(5.0, 1000.0).unwrap();
    assert!(
        (peak.frequency_hz - f.two_bsf_hz).abs() <= bin,
        "strongest line {} Hz, 2 BSF {} Hz",
        peak.frequency_hz,
        f.two_bsf_hz
    );
    for (name, freq) in
        [("2 BSF - FTF", f.two_bsf_hz - f.ftf_hz), ("2 BSF + FTF", f.two_bsf_hz + f.ftf_hz), ("FTF", f.ftf_hz)]
    {
        let gain = db(line(&env, freq) / line(&env_h, freq));
        assert!(gain >= 20.0, "{name} ({freq:.2} Hz) stands {gain:.1} dB above the healthy bearing's");
        let p = env.spectrum.peak_in(freq - 0.4 * f.ftf_hz, freq + 0.4 * f.ftf_hz).unwrap();
        assert!(
            (p.frequency_hz - freq).abs() <= bin,
            "{name} expected at {freq:.2} Hz, strongest at {} Hz",
            p.frequency_hz
        );
    }
}

#[test]
fn a_healthy_bearing_shows_no_impacts() {
    let (healthy, fault) = (simulate(HEALTHY), simulate(OUTER_03));
    let h = time_indicators(&healthy.accel_y).unwrap();
    let d = time_indicators(&fault.accel_y).unwrap();
    // Varying compliance only: a smooth periodic signal far below 0.1 g, no impulsive peaks.
    assert!(h.peak_m_s2 < 0.1 * 9.80665, "healthy peak {} m/s^2", h.peak_m_s2);
    assert!(h.crest_factor < 4.0, "healthy crest factor {}", h.crest_factor);
    // The defect's impacts: peaks above 10 g and a crest factor above 5.
    assert!(d.peak_m_s2 > 10.0 * 9.80665, "0.3 mm defect peak {} m/s^2", d.peak_m_s2);
    assert!(d.crest_factor > 5.0, "0.3 mm defect crest factor {}", d.crest_factor);
}

/// The fraction of a record's power that lies within three bins of a harmonic of `f` (Hann window).
fn power_on_harmonics(samples: &[f64], fs: f64, f: f64) -> f64 {
    let options = SpectrumOptions { window: Window::Hann, max_hz: None, welch: None };
    let spectrum = amplitude_spectrum(samples, fs, &options, &mut SpectrumPlanner::new()).expect("spectrum");
    let (mut on, mut all) = (0.0, 0.0);
    for (k, a) in spectrum.amplitudes.iter().enumerate().skip(1) {
        let frequency = k as f64 * spectrum.resolution_hz;
        let power = a * a;
        all += power;
        if (frequency - (frequency / f).round() * f).abs() <= 3.0 * spectrum.resolution_hz {
            on += power;
        }
    }
    on / all
}

/// Both ring channels of a healthy bearing are ball-pass periodic: varying compliance and the balls
/// entering and leaving the load zone near 3 and 9 o'clock, nothing else. The horizontal channel is
/// the larger one (17.8 m/s^2 peak, docs/model.md §8) but its power, like the vertical one's, lies
/// on the harmonics of BPFO: no impact of any other period, no sub-harmonic, no drift.
#[test]
fn a_healthy_bearings_vibration_is_ball_pass_periodic_in_both_directions() {
    let mut request: SimulationRequest = parse_json(
        br#"{"fault": {"location": "none"},
        "output": {"duration_s": 1.0, "channels": ["accel_x", "accel_y"]}}"#,
    )
    .unwrap();
    request.seed = Some(0);
    let sim = normalize(&request, &Limits::default()).unwrap();
    let mut channels = [Vec::new(), Vec::new()];
    run(&sim, 8192, &AtomicBool::new(false), &mut |_| {}, &mut |chunk| {
        for (channel, samples) in channels.iter_mut().zip(&chunk.samples) {
            channel.extend(samples.iter().map(|&v| f64::from(v)));
        }
        Flow::Continue
    })
    .unwrap();
    let fs = sim.config.output.sample_rate_hz;
    let bpfo = sim.config.fault_frequencies.bpfo_hz;
    for (name, samples) in ["accel_x", "accel_y"].iter().zip(&channels) {
        let fraction = power_on_harmonics(samples, fs, bpfo);
        assert!(fraction > 0.999, "{name}: {:.5} of the power on BPFO harmonics", fraction);
    }
    // An inner-race defect's strikes come at BPFI, not on the ball pass: the same measure sees them.
    let inner = simulate(r#"{"fault": {"location": "inner", "angle_deg": 270}}"#);
    let fraction = power_on_harmonics(&inner.accel_y, fs, bpfo);
    assert!(fraction < 0.9, "inner-race defect: {fraction:.5} of the power on BPFO harmonics");
}

fn growth_through_the_stages(impact: &str) {
    let healthy = simulate(HEALTHY);
    let bpfo = healthy.frequencies().bpfo_hz;
    let base = line(&healthy.envelope(), bpfo);
    let lines: Vec<f64> =
        [0.3, 0.5, 0.8].iter().map(|&s| line(&simulate(&outer(s, impact)).envelope(), bpfo)).collect();
    let gain_03 = db(lines[0] / base);
    assert!(
        gain_03 >= 20.0,
        "{impact}: 0.3 mm stands {gain_03:.1} dB above healthy (lines {lines:?}, healthy {base:e})"
    );
    assert!(
        lines[0] < lines[1] && lines[1] < lines[2],
        "{impact}: BPFO line must grow over 0.3 / 0.5 / 0.8 mm: {lines:?}"
    );
}

#[test]
fn the_fault_line_grows_with_the_defect_depth_profile_model() {
    growth_through_the_stages("none");
}

#[test]
fn the_fault_line_grows_with_the_edge_model() {
    growth_through_the_stages("edge");
}

/// The paper's computed defect lines (Zheng et al. 2024): 107.5 Hz outer at 2100 rpm, 185 Hz and
/// 196.6 Hz inner at 2250 and 2400 rpm, through its presets (staged growth over the signal).
#[test]
fn the_papers_computed_lines_are_matched_within_one_percent() {
    for (preset, paper_hz, inner) in [
        ("zheng2024-outer-2100", 107.5, false),
        ("zheng2024-inner-2250", 185.0, true),
        ("zheng2024-inner-2400", 196.6, true),
    ] {
        let run = simulate(&format!(r#"{{"preset": "{preset}"}}"#));
        let f = run.frequencies();
        let expected = if inner { f.bpfi_hz } else { f.bpfo_hz };
        let env = run.envelope();
        let p = env.spectrum.peak_in(expected - 0.4 * f.shaft_hz, expected + 0.4 * f.shaft_hz).unwrap();
        let error = (p.frequency_hz / paper_hz - 1.0).abs();
        assert!(error < 0.01, "{preset}: defect line {:.2} Hz against the paper's {paper_hz} Hz", p.frequency_hz);
        if inner {
            // The inner-race cases also report the rotation line: 37.49 and 39.99 Hz.
            let paper_rotation = if paper_hz < 190.0 { 37.49 } else { 39.99 };
            let r = env.spectrum.peak_in(0.8 * f.shaft_hz, 1.2 * f.shaft_hz).unwrap();
            assert!(
                (r.frequency_hz / paper_rotation - 1.0).abs() < 0.01,
                "{preset}: rotation line {:.2} Hz against the paper's {paper_rotation} Hz",
                r.frequency_hz
            );
        }
    }
}

/// MODEL.md §7 with either impact model (the reference sees < 0.2 %).
#[test]
fn doubling_the_internal_steps_per_sample_changes_rms_and_fault_line_by_under_two_percent() {
    for impact in ["none", "edge"] {
        let coarse = simulate(&outer_at(0.3, impact, 40));
        let fine = simulate(&outer_at(0.3, impact, 80));
        assert_eq!((coarse.sim.plan.steps_per_sample, fine.sim.plan.steps_per_sample), (40, 80));
        let rms = |r: &Run| time_indicators(&r.accel_y).unwrap().rms_m_s2;
        let bpfo = coarse.frequencies().bpfo_hz;
        let d_rms = (rms(&fine) / rms(&coarse) - 1.0).abs();
        let d_line = (line(&fine.envelope(), bpfo) / line(&coarse.envelope(), bpfo) - 1.0).abs();
        assert!(d_rms < 0.02, "{impact}: RMS changed by {:.3} %", 100.0 * d_rms);
        assert!(d_line < 0.02, "{impact}: BPFO line changed by {:.3} %", 100.0 * d_line);
    }
}

#[test]
fn same_request_and_seed_give_the_same_signal_bit_for_bit() {
    let body = r#"{"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.1, "noise_rms_m_s2": 2.0, "slip": 0.015}, "seed": 42}"#;
    let a = simulate_uncached(body);
    let b = simulate_uncached(body);
    assert!(a.accel_y.iter().zip(&b.accel_y).all(|(x, y)| x.to_bits() == y.to_bits()), "two runs differ");
    let c = simulate_uncached(&body.replace("42", "43"));
    let differing = a.accel_y.iter().zip(&c.accel_y).filter(|(x, y)| x != y).count();
    assert!(differing > a.accel_y.len() / 2, "another seed changed only {differing} samples");
}

#[test]
fn measurement_noise_adds_its_variance() {
    let clean = simulate(r#"{"fault": {"location": "none"}, "output": {"duration_s": 0.5}}"#);
    let noisy = simulate(r#"{"fault": {"location": "none"}, "output": {"duration_s": 0.5, "noise_rms_m_s2": 3.0}}"#);
    let rms = |r: &Run| time_indicators(&r.accel_y).unwrap().rms_m_s2;
    let expected = (rms(&clean).powi(2) + 9.0).sqrt();
    assert!((rms(&noisy) / expected - 1.0).abs() < 0.02, "noisy RMS {} against {expected}", rms(&noisy));
}

/// With measurement noise on, peak-to-floor ratios mean something: the analysis a user would run
/// on a recording calls the simulated fault by its name, and the healthy bearing `none`.
#[test]
fn with_noise_the_diagnosis_names_the_simulated_fault() {
    use spall::signal::{AnalysisOptions, analyze};
    for (body, verdict) in [
        (r#"{"fault": {"location": "none"}, "output": {"noise_rms_m_s2": 5.0}, "seed": 1}"#, "none"),
        (r#"{"output": {"noise_rms_m_s2": 5.0}, "seed": 1}"#, "outer_race"),
        (r#"{"fault": {"location": "inner"}, "output": {"noise_rms_m_s2": 5.0}, "seed": 1}"#, "inner_race"),
    ] {
        let run = simulate(body);
        let band = run.sim.plan.envelope_band_hz;
        let options: AnalysisOptions =
            // Without slip the simulated impacts are strictly periodic: pre-whitening would remove
            // them with the other discrete lines (docs/diagnosis.md), so this reads the raw envelope.
            serde_json::from_value(
                serde_json::json!({"band_low_hz": band[0], "band_high_hz": band[1], "preprocess": "none"}),
            )
            .unwrap();
        let mut planner = SpectrumPlanner::new();
        let analysis = analyze(
            &run.accel_y,
            run.sim.config.output.sample_rate_hz,
            &run.sim.config.bearing.geometry,
            run.sim.config.operating.shaft_speed_rpm,
            &options,
            &mut planner,
        )
        .unwrap();
        let got = serde_json::to_value(&analysis.diagnosis).unwrap();
        assert_eq!(got["verdict"], verdict, "{body}: {got}");
    }
}

/// The paper's own step, 1e-4 s, does not resolve the ball mode: the service refuses it with
/// both numbers, and forcing it through the stepper ends in a typed error, never a NaN.
#[test]
fn the_papers_time_step_is_refused_and_fails_typed_when_forced() {
    let request: SimulationRequest =
        parse_json(br#"{"fault": {"location": "none"}, "solver": {"time_step_s": 1e-4}}"#).unwrap();
    let errors = normalize(&request, &Limits::default()).unwrap_err();
    assert_eq!(errors[0].pointer, "/solver/time_step_s");
    assert_eq!(
        errors[0].message,
        "time step 100 us exceeds 2.03 us: the ball-between-races mode at 78.5 kHz is not resolved"
    );

    let geometry = spall::bearing::lookup("UER204").unwrap().geometry;
    let mut params = ModelParams::new(geometry);
    params.defect = Some(DefectParams::outer(0.3e-3));
    let model = BearingModel::new(params).unwrap();
    let state: StaticState = model.static_equilibrium().unwrap();
    let (mut system, mut stepper) = model.start_at_rest(&state, Scheme::default(), NewtonOptions::default()).unwrap();
    let mut failure = None;
    for _ in 0..2000 {
        match stepper.step(&mut system, 1e-4) {
            Ok(_) => assert!(stepper.displacement().iter().all(|u| u.is_finite()), "a NaN leaked into the state"),
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    match failure {
        Some(SolverError::NewtonNotConverged { time_s, iterations, scaled_residual, .. }) => {
            assert!(
                time_s > 0.0 && iterations > 0 && scaled_residual.is_finite(),
                "{time_s} {iterations} {scaled_residual}"
            );
        }
        Some(SolverError::NonFinite { .. }) | Some(SolverError::System(_)) => {}
        other => panic!("the paper's step should fail with a typed error, got {other:?}"),
    }
    assert!(stepper.displacement().iter().all(|u| u.is_finite()), "the state must stay as it was");
}
