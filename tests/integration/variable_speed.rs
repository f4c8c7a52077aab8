//! MODEL.md §9 through the whole chain: request -> normalisation -> solver with a varying speed
//! -> the `shaft_speed_rpm` and `tach_v` channels -> order tracking -> diagnosis.

use spall::bearing::catalog;
use spall::signal::{
    AnalysisOptions, AngleCurve, Band, SpectrumKind, SpectrumPlanner, Verdict, Window, analyze_orders,
    squared_envelope_spectrum,
};
use spall::sim::{Channel, Flow, Limits, Simulation, SimulationRequest, normalize, parse_json, run};
use std::f64::consts::TAU;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// A finished simulation: its normalised form and every channel's samples.
struct Run {
    sim: Simulation,
    channels: Vec<Vec<f64>>,
}

impl Run {
    fn channel(&self, c: Channel) -> &[f64] {
        let i = self.sim.config.output.channels.iter().position(|&x| x == c).expect("channel requested");
        &self.channels[i]
    }
}

fn simulate(body: &str) -> Run {
    let request: SimulationRequest = parse_json(body.as_bytes()).unwrap_or_else(|e| panic!("{body}: {e:?}"));
    let sim = normalize(&request, &Limits::default()).unwrap_or_else(|e| panic!("{body}: {e:?}"));
    let mut channels = vec![Vec::new(); sim.config.output.channels.len()];
    run(&sim, 8192, &AtomicBool::new(false), &mut |_| {}, &mut |chunk| {
        for (all, part) in channels.iter_mut().zip(&chunk.samples) {
            all.extend(part.iter().map(|&v| f64::from(v)));
        }
        Flow::Continue
    })
    .unwrap_or_else(|e| panic!("{body}: {e}"));
    Run { sim, channels }
}

/// The run-up preset (4 s, 1200 -> 2400 rpm, 0.3 mm outer-race fault), simulated once.
fn run_up() -> Arc<Run> {
    static RUN: OnceLock<Arc<Run>> = OnceLock::new();
    RUN.get_or_init(|| {
        Arc::new(simulate(
            r#"{"preset": "uer204-runup-outer", "output": {"noise_rms_m_s2": 0.5,
                "channels": ["accel_y", "shaft_speed_rpm", "tach_v"]}, "seed": 3}"#,
        ))
    })
    .clone()
}

#[test]
fn a_constant_profile_reproduces_the_constant_speed_signal_bit_for_bit() {
    let plain = r#"{"preset": "zheng2024-inner-2250", "dynamics": {"unbalance_kg_m": 1e-4},
        "output": {"duration_s": 0.05, "slip": 0.01, "channels": ["accel_x", "accel_y"]}, "seed": 5}"#;
    let constant = r#"{"preset": "zheng2024-inner-2250", "dynamics": {"unbalance_kg_m": 1e-4},
        "operating": {"speed_profile": {"kind": "constant"}},
        "output": {"duration_s": 0.05, "slip": 0.01, "channels": ["accel_x", "accel_y"]}, "seed": 5}"#;
    let a = simulate(plain);
    let b = simulate(constant);
    assert_eq!(a.channels, b.channels);
    // A flat table takes the variable-speed path: the same signal to rounding.
    let flat = r#"{"preset": "zheng2024-inner-2250", "dynamics": {"unbalance_kg_m": 1e-4},
        "operating": {"speed_profile": {"kind": "table", "points": [[0, 2250], [1, 2250]]}},
        "output": {"duration_s": 0.05, "slip": 0.01, "channels": ["accel_x", "accel_y"]}, "seed": 5}"#;
    let c = simulate(flat);
    for (x, y) in a.channels.iter().zip(&c.channels) {
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = x.iter().zip(y).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(worst < 1e-4 * peak, "flat table departs by {worst} of {peak}");
    }
}

#[test]
fn the_speed_and_tach_channels_follow_the_profile() {
    let r = simulate(
        r#"{"operating": {"speed_profile": {"kind": "sine", "mean_rpm": 1800, "amplitude_rpm": 300, "frequency_hz": 5}},
            "output": {"duration_s": 0.3, "tach_pulses_per_rev": 3,
                       "channels": ["accel_y", "shaft_speed_rpm", "tach_v"]}}"#,
    );
    let fs = r.sim.config.output.sample_rate_hz;
    let speed = r.channel(Channel::ShaftSpeedRpm);
    let tach = r.channel(Channel::TachV);
    for (j, &v) in speed.iter().enumerate().step_by(251) {
        let t = j as f64 / fs;
        let expected = 1800.0 + 300.0 * (TAU * 5.0 * t).sin();
        assert!((v - expected).abs() < 1e-3, "sample {j}: {v} rpm vs {expected}");
    }
    // High at Phi = 0, 0 or 5 V, and exactly floor(p Phi(T) / 2 pi) rising edges.
    assert_eq!(tach[0], 5.0);
    assert!(tach.iter().all(|&v| v == 0.0 || v == 5.0));
    let t_end = (tach.len() - 1) as f64 / fs;
    let phi_end = TAU * (30.0 * t_end + 5.0 * (1.0 - (TAU * 5.0 * t_end).cos()) / (TAU * 5.0));
    let rising = tach.windows(2).filter(|w| w[0] < 2.5 && w[1] >= 2.5).count();
    assert_eq!(rising, (3.0 * phi_end / TAU).floor() as usize);
}

#[test]
fn a_run_up_is_a_fixed_line_in_orders_and_a_smear_in_hz() {
    let r = run_up();
    let fs = r.sim.config.output.sample_rate_hz;
    let accel = r.channel(Channel::AccelY);
    let g = catalog::lookup("UER204").unwrap().geometry;
    // The status document's ranges: BPFO 62-123 Hz, the orders unchanged.
    let ranges = r.sim.config.fault_frequency_ranges.expect("ranges for a varying speed");
    assert!((ranges.bpfo_hz.min - 61.66).abs() < 0.01 && (ranges.bpfo_hz.max - 123.32).abs() < 0.01, "{ranges:?}");
    assert!((ranges.orders.bpfo - 3.0831).abs() < 1e-4);
    let band = r.sim.plan.envelope_band_hz;
    let mut planner = SpectrumPlanner::new();
    // In Hz, the line spreads over the sweep: its peak stands far less above the floor.
    let hz = squared_envelope_spectrum(accel, fs, Band::new(band[0], band[1]), Window::Hann, Some(400.0), &mut planner)
        .unwrap();
    let hz_peak = hz.spectrum.peak_in(50.0, 135.0).unwrap();
    let hz_floor = hz.spectrum.median_in(50.0, 135.0, None).unwrap();
    // In orders, from the tach channel alone.
    let (curve, _) = AngleCurve::from_tach(r.channel(Channel::TachV), fs, 1).unwrap();
    let options = AnalysisOptions {
        kind: SpectrumKind::OrderEnvelope,
        band_low_hz: Some(band[0]),
        band_high_hz: Some(band[1]),
        max_hz: Some(12.0),
        ..AnalysisOptions::default()
    };
    let a = analyze_orders(accel, fs, &g, &curve, &options, &mut planner).unwrap();
    let spectrum = spall::signal::Spectrum {
        resolution_hz: a.spectrum.resolution_hz,
        amplitudes: a.spectrum.amplitudes.iter().map(|&v| f64::from(v)).collect(),
    };
    let peak = spectrum.peak_in(1.5, 11.0).unwrap();
    assert!((peak.frequency_hz / 3.0831 - 1.0).abs() < 0.005, "strongest order line at {}", peak.frequency_hz);
    let order_floor = spectrum.median_in(2.0, 4.0, None).unwrap();
    let (order_prominence, hz_prominence) = (peak.amplitude / order_floor, hz_peak.amplitude / hz_floor);
    assert!(order_prominence > 4.0 * hz_prominence, "orders {order_prominence:.1}x against Hz {hz_prominence:.1}x");
    assert_eq!(a.diagnosis.verdict, Verdict::OuterRace, "{:#?}", a.diagnosis.evidence);
    let (lo, hi) = (a.shaft_speed.min_rpm.unwrap(), a.shaft_speed.max_rpm.unwrap());
    // One-revolution means: within 2 % of the ramp's ends.
    assert!((lo / 1200.0 - 1.0).abs() < 0.02 && (hi / 2400.0 - 1.0).abs() < 0.02, "{lo} - {hi} rpm");
    // The speed channel agrees with the tach.
    let speed = r.channel(Channel::ShaftSpeedRpm);
    let curve_mid = a.shaft_speed.speed_curve.as_ref().unwrap()[100];
    let at = (curve_mid.time_s * fs) as usize;
    assert!((curve_mid.rpm - speed[at]).abs() < 0.01 * speed[at], "{curve_mid:?} vs {}", speed[at]);
}
