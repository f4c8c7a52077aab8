//! Measured responses of the real decimator: tones and impulses pushed through it.

use super::*;
use std::f64::consts::PI;

/// The decimation factors tested: passthrough, pure half-band chains, odd primes, mixed cascades,
/// the default (25.6 kHz at 1 us) and CWRU's 12 kHz at 1 us.
const FACTORS: [usize; 10] = [1, 2, 3, 5, 8, 13, 21, 40, 84, 90];

/// Pushes `cos(2 pi f t)` (f in units of fs_out) on channel 0 and `-2 sin(2 pi f t)` on channel 1;
/// returns the settled output frames of channel 0 with their output-grid times (k - latency).
fn settled_tone_output(n: usize, f: f64, outputs: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut decimator = Decimator::new(n, 2).unwrap();
    let latency = decimator.output_latency();
    // Frames before this one still see the zero initial history.
    let first_settled = latency + decimator.delay_input_samples().div_ceil(n) + 1;
    let (mut times, mut ch0, mut ch1) = (Vec::new(), Vec::new(), Vec::new());
    let mut k = 0usize;
    let mut index = 0u64;
    while ch0.len() < outputs {
        let phase = 2.0 * PI * f * index as f64 / n as f64;
        index += 1;
        if let Some(frame) = decimator.push(&[phase.cos(), -2.0 * phase.sin()]).unwrap() {
            if k >= first_settled {
                times.push(k as f64 - latency as f64);
                ch0.push(frame[0]);
                ch1.push(frame[1]);
            }
            k += 1;
        }
    }
    (times, ch0, ch1)
}

/// Least-squares amplitude and phase of `y ~ A cos(2 pi f t) + B sin(2 pi f t)`.
fn fit_tone(times: &[f64], y: &[f64], f: f64) -> (f64, f64) {
    let (mut cc, mut ss, mut cs, mut yc, mut ys) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&t, &v) in times.iter().zip(y) {
        let (s, c) = (2.0 * PI * f * t).sin_cos();
        cc += c * c;
        ss += s * s;
        cs += c * s;
        yc += v * c;
        ys += v * s;
    }
    let det = cc * ss - cs * cs;
    let a = (yc * ss - ys * cs) / det;
    let b = (ys * cc - yc * cs) / det;
    ((a * a + b * b).sqrt(), (-b).atan2(a))
}

#[test]
fn passband_is_flat_and_in_phase_up_to_0_4_fs_out() {
    for n in FACTORS {
        let mut worst_db = 0.0f64;
        let mut worst_phase = 0.0f64;
        for i in 1..=40 {
            let f = 0.4 * i as f64 / 40.0;
            let (times, y, y1) = settled_tone_output(n, f, 200);
            let (gain, phase) = fit_tone(&times, &y, f);
            // Channel 1 carried -2 sin: amplitude 2, phase +pi/2 relative to channel 0.
            let (gain1, phase1) = fit_tone(&times, &y1, f);
            assert!((gain1 / gain - 2.0).abs() < 1e-9, "N = {n}, f = {f}: channel gains {gain} {gain1}");
            assert!((phase1 - phase - PI / 2.0).abs() < 1e-9, "N = {n}, f = {f}: channel phases");
            worst_db = worst_db.max((20.0 * gain.log10()).abs());
            worst_phase = worst_phase.max(phase.abs());
        }
        // The spec asks for 0.05 dB; each Kaiser stage ripples by ~6e-5 (83 dB design).
        assert!(worst_db < 0.01, "N = {n}: passband ripple {worst_db} dB");
        // Linear phase with exactly the reported delay: no residual phase at any frequency.
        assert!(worst_phase < 1e-6, "N = {n}: phase error {worst_phase} rad after removing the delay");
    }
}

#[test]
fn everything_that_would_alias_is_80_db_down() {
    for n in FACTORS.into_iter().filter(|&n| n > 1) {
        let nyquist = n as f64 / 2.0;
        // The stopband edge, tones near every multiple of fs_out (which alias to near DC and to
        // just below 0.5 fs_out), and a few in between, up to the input Nyquist.
        let mut tones = vec![0.5, 0.5 + 1e-3, 0.55, 0.7, nyquist];
        for m in 1..=(n / 2) {
            for offset in [-0.48, -0.3, -0.05, 0.0, 0.013, 0.25, 0.5] {
                tones.push(m as f64 + offset);
            }
        }
        tones.retain(|&f| (0.5..=nyquist).contains(&f));
        let limit = 1e-4; // -80 dB
        for f in tones {
            let (_, y, y1) = settled_tone_output(n, f, 120);
            let peak = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let peak1 = y1.iter().fold(0.0f64, |a, v| a.max(v.abs())) / 2.0;
            assert!(
                peak < limit && peak1 < limit,
                "N = {n}: tone at {f} fs_out comes out at {:.1} dB",
                20.0 * peak.max(peak1).log10()
            );
        }
    }
}

#[test]
fn dc_gain_is_one() {
    for n in FACTORS {
        let mut decimator = Decimator::new(n, 1).unwrap();
        let settle = decimator.output_latency() + decimator.delay_input_samples().div_ceil(n) + 1;
        let mut outputs = Vec::new();
        while outputs.len() < settle + 50 {
            if let Some(frame) = decimator.push(&[1.0]).unwrap() {
                outputs.push(frame[0]);
            }
        }
        for y in &outputs[settle..] {
            assert!((y - 1.0).abs() < 1e-14, "N = {n}: DC output {y}");
        }
    }
}

#[test]
fn an_impulse_peaks_at_the_reported_delay_symmetrically() {
    for n in FACTORS {
        let mut decimator = Decimator::new(n, 1).unwrap();
        let latency = decimator.output_latency();
        let at = 10 * n; // an input index on the output grid: output grid index 10
        let mut outputs = Vec::new();
        for index in 0..(at + 2 * decimator.delay_input_samples() + 4 * n) {
            let x = if index == at { 1.0 } else { 0.0 };
            if let Some(frame) = decimator.push(&[x]).unwrap() {
                outputs.push(frame[0]);
            }
        }
        let peak = outputs.iter().enumerate().fold(0, |best, (k, y)| if *y > outputs[best] { k } else { best });
        assert_eq!(peak, 10 + latency, "N = {n}: peak at frame {peak}");
        let height = outputs[peak];
        for j in 1..=latency.min(peak) {
            let (before, after) = (outputs[peak - j], outputs[peak + j]);
            assert!((before - after).abs() <= 1e-14 * height, "N = {n}: frames +-{j}: {before} vs {after}");
        }
        // The cascade's impulse response sums to its DC gain over one output period: energy N.
        assert!(height > 0.5 / n as f64, "N = {n}: peak height {height}");
    }
}

#[test]
fn passthrough_returns_every_frame_unchanged() {
    let mut decimator = Decimator::new(1, 3).unwrap();
    assert_eq!(decimator.delay_input_samples(), 0);
    assert_eq!(decimator.macs_per_output_sample(), 0);
    for i in 0..10 {
        let frame = [i as f64, -(i as f64), 0.5];
        assert_eq!(decimator.push(&frame).unwrap(), Some(&frame[..]));
    }
}

#[test]
fn one_frame_comes_out_every_n_pushes() {
    for n in FACTORS {
        let mut decimator = Decimator::new(n, 2).unwrap();
        let mut emitted = Vec::new();
        for index in 0..(20 * n) {
            if decimator.push(&[0.0, 0.0]).unwrap().is_some() {
                emitted.push(index);
            }
        }
        // Outputs sit at input indices k N + (delay mod N): exactly the output grid after the delay.
        let phase = decimator.delay_input_samples() % n;
        assert_eq!(emitted.len(), 20, "N = {n}");
        for (k, index) in emitted.iter().enumerate() {
            assert_eq!(*index, k * n + phase, "N = {n}");
        }
    }
}

#[test]
fn reset_restores_the_fresh_state() {
    let mut fresh = Decimator::new(40, 1).unwrap();
    let mut used = fresh.clone();
    for i in 0..1234 {
        used.push(&[(i as f64).sin()]).unwrap();
    }
    used.reset();
    for i in 0..4000 {
        let x = [(0.01 * i as f64).cos()];
        assert_eq!(fresh.push(&x).unwrap().map(<[f64]>::to_vec), used.push(&x).unwrap().map(<[f64]>::to_vec));
    }
}

#[test]
fn default_cascade_is_planned_as_documented_and_far_cheaper_than_one_filter() {
    let decimator = Decimator::new(40, 2).unwrap();
    let factors: Vec<usize> = decimator.stages().iter().map(|s| s.factor).collect();
    assert_eq!(factors, [5, 2, 2, 2]);
    let stages = decimator.stages();
    // The two middle stages are half-bands: about half their taps are zero.
    for s in &stages[1..3] {
        assert!(s.nonzero_taps <= s.taps.div_ceil(2) + 1, "{s:?}");
    }
    // One Kaiser filter at the full rate with the same spec: ~2000 taps per output sample.
    let direct = crate::solver::fir::kaiser_taps(83.0, 0.1 / 40.0);
    assert!(direct > 1800, "direct design {direct} taps");
    assert!(decimator.macs_per_output_sample() * 3 < direct, "cascade {} MACs", decimator.macs_per_output_sample());
    assert_eq!(Decimator::new(84, 1).unwrap().stages().iter().map(|s| s.factor).collect::<Vec<_>>(), [7, 3, 2, 2]);
    assert_eq!(Decimator::new(21, 1).unwrap().stages().iter().map(|s| s.factor).collect::<Vec<_>>(), [7, 3]);
}

#[test]
fn steps_per_sample_follows_model_md_and_smooth_choice_only_grows() {
    assert_eq!(steps_per_sample(25_600.0, 1e-6).unwrap(), 40);
    assert_eq!(steps_per_sample(12_000.0, 1e-6).unwrap(), 84);
    assert_eq!(steps_per_sample(10_000.0, 1e-5).unwrap(), 10);
    assert_eq!(steps_per_sample(25_600.0, 1.0).unwrap(), 1);
    assert_eq!(choose_steps_per_sample(25_600.0, 1e-6).unwrap(), 40);
    assert_eq!(choose_steps_per_sample(12_000.0, 1e-6).unwrap(), 90);
    // 1/(1000 Hz * 0.992 ms / 1000) -> 1009, a prime; the next 5-smooth number is 1024.
    assert_eq!(steps_per_sample(1000.0, 1.0 / 1_008_500.0).unwrap(), 1009);
    assert_eq!(choose_steps_per_sample(1000.0, 1.0 / 1_008_500.0).unwrap(), 1024);
    assert!(matches!(steps_per_sample(0.0, 1e-6), Err(SolverError::OutOfRange { .. })));
    assert!(matches!(steps_per_sample(25_600.0, f64::NAN), Err(SolverError::OutOfRange { .. })));
    assert!(matches!(steps_per_sample(25_600.0, 1e-12), Err(SolverError::OutOfRange { .. })));
}

#[test]
fn bad_configurations_are_refused() {
    assert!(matches!(Decimator::new(0, 1), Err(SolverError::OutOfRange { .. })));
    assert!(matches!(Decimator::new(40, 0), Err(SolverError::OutOfRange { .. })));
    let spec = AntiAliasSpec { passband_edge: 0.5, ..AntiAliasSpec::default() };
    assert!(matches!(Decimator::with_spec(40, 1, spec), Err(SolverError::OutOfRange { .. })));
    // A large prime needs one sharp stage of ~50 N taps: refused past the limit, with numbers.
    match Decimator::new(65_521, 1) {
        Err(SolverError::TooManyTaps { steps_per_sample, taps, limit }) => {
            assert_eq!(steps_per_sample, 65_521);
            assert!(taps > limit);
        }
        other => panic!("expected TooManyTaps, got {other:?}"),
    }
    let mut decimator = Decimator::new(40, 2).unwrap();
    assert!(matches!(decimator.push(&[1.0]), Err(SolverError::DofMismatch { len: 1, dofs: 2, .. })));
}

#[test]
fn the_x86_64_v3_cascade_gives_the_portable_cascades_bits() {
    if !x86_64_v3_available() {
        // CI sets SPALL_REQUIRE_SIMD=1 where /proc/cpuinfo lists both: there the comparison must run.
        assert!(
            std::env::var("SPALL_REQUIRE_SIMD").as_deref() != Ok("1"),
            "SPALL_REQUIRE_SIMD=1 but this CPU has no AVX2 + FMA"
        );
        // Past the harness's capture, and into CI's count of skips (SPALL_SKIP_LOG).
        let line =
            "*** SKIPPED the_x86_64_v3_cascade_gives_the_portable_cascades_bits: this CPU has no AVX2 + FMA ***\n";
        let _ = std::io::Write::write_all(&mut std::io::stderr(), line.as_bytes());
        if let Some(path) = std::env::var_os("SPALL_SKIP_LOG") {
            let log = std::fs::OpenOptions::new().create(true).append(true).open(path);
            let _ = log.and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()));
        }
        return;
    }
    for n in FACTORS {
        let mut wide = Decimator::new(n, 3).unwrap();
        let mut portable = Decimator::new(n, 3).unwrap();
        portable.wide_simd = false;
        assert!(wide.wide_simd);
        let mut outputs = 0;
        for i in 0..(50 * n) {
            let x = i as f64 * 0.37;
            let frame = [x.sin(), (1.3 * x).cos() * 1e3, if i % 17 == 0 { 1e-6 } else { 0.0 }];
            let a = wide.push(&frame).unwrap().map(<[f64]>::to_vec);
            let b = portable.push(&frame).unwrap().map(<[f64]>::to_vec);
            if let (Some(a), Some(b)) = (&a, &b) {
                let (a, b): (Vec<u64>, Vec<u64>) =
                    (a.iter().map(|x| x.to_bits()).collect(), b.iter().map(|x| x.to_bits()).collect());
                assert_eq!(a, b, "N = {n}, input {i}");
                outputs += 1;
            } else {
                assert_eq!(a.is_some(), b.is_some(), "N = {n}, input {i}");
            }
        }
        assert_eq!(outputs, 50, "N = {n}");
    }
}
