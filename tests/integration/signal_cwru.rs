//! The analysis path on real recordings: the CWRU drive-end files of `../shared/data/cwru`
//! (see its README). Skips, loudly, only when the data folder is absent.

use spall::bearing::{FaultFrequencies, catalog};
use spall::signal::recording::{DecodeOptions, Format, Recording, Unit, decode};
use spall::signal::{AnalysisOptions, Band, SpectrumPlanner, Verdict, Window, analyze, squared_envelope_spectrum};

/// The drive-end signal (g -> m/s^2) and the file's own speed, or `None` (with a loud message)
/// when the data folder is absent.
fn load(file: &str, id: &str) -> Option<(Recording, f64)> {
    let path = crate::data::cwru_file(file)?;
    let bytes = std::fs::read(&path).expect("readable data file");
    let options = DecodeOptions::new(Unit::G).with_sample_rate(12_000.0);
    let signal = decode(&bytes, Format::Mat, &options.clone().with_variable(format!("X{id}_DE_time"))).unwrap();
    let rpm = decode(&bytes, Format::Mat, &options.with_variable(format!("X{id}RPM"))).unwrap();
    // The RPM scalar went through the g conversion too
    Some((signal, rpm.samples_m_s2[0] / 9.80665))
}

fn cwru_de() -> spall::bearing::Geometry {
    catalog::lookup("6205-2RS JEM").unwrap().geometry
}

/// The README's analysis: band 2-5 kHz, Hann, whole record; line at `f` over the 5-1000 Hz median.
fn readme_ratio(r: &Recording, f_hz: f64) -> (f64, f64, f64) {
    let mut planner = SpectrumPlanner::new();
    let e = squared_envelope_spectrum(
        &r.samples_m_s2,
        r.sample_rate_hz,
        Band::new(2000.0, 5000.0),
        Window::Hann,
        Some(1000.0),
        &mut planner,
    )
    .unwrap();
    let median = e.spectrum.median_in(5.0, 1000.0, None).unwrap();
    let line = e.spectrum.peak_near(f_hz, 0.02 * f_hz).unwrap();
    let strongest = e.spectrum.peak_in(5.0, 1000.0).unwrap();
    (line.amplitude / median, line.frequency_hz, strongest.frequency_hz)
}

#[test]
fn recordings_decode_with_the_readme_sizes_and_speeds() {
    for (file, id, samples, rpm) in [
        ("97_normal.mat", "097", 243_938, 1796.0),
        ("105_inner_race_007.mat", "105", 121_265, 1797.0),
        ("130_outer_race_007_at6.mat", "130", 121_991, 1796.0),
    ] {
        let Some((r, file_rpm)) = load(file, id) else { return };
        assert_eq!(r.samples_m_s2.len(), samples, "{file}");
        assert!((file_rpm - rpm).abs() < 1.0, "{file}: {file_rpm} rpm");
        assert_eq!(r.sample_rate_hz, 12_000.0);
        assert!(r.samples_m_s2.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn outer_race_130_is_outer_race_with_a_strong_bpfo() {
    let Some((r, rpm)) = load("130_outer_race_007_at6.mat", "130") else { return };
    let f = FaultFrequencies::at_rpm(&cwru_de(), rpm);
    let (ratio, line_hz, strongest_hz) = readme_ratio(&r, f.bpfo_hz);
    eprintln!(
        "130, band 2-5 kHz: BPFO line at {line_hz:.2} Hz is {ratio:.0}x the 5-1000 Hz median; strongest {strongest_hz:.2} Hz"
    );
    assert!((strongest_hz - 107.6).abs() < 0.3, "{strongest_hz}");
    assert!(ratio > 500.0, "{ratio}");
    let mut planner = SpectrumPlanner::new();
    let explicit = AnalysisOptions { band_low_hz: Some(2000.0), band_high_hz: Some(5000.0), ..Default::default() };
    for options in [AnalysisOptions::default(), explicit] {
        let a = analyze(&r.samples_m_s2, r.sample_rate_hz, &cwru_de(), rpm, &options, &mut planner).unwrap();
        let bpfo = a.markers.iter().find(|m| m.label == "1xBPFO").unwrap();
        let found = bpfo.found_hz.unwrap();
        let prominence = bpfo.prominence.unwrap();
        eprintln!(
            "130, band {:.0}-{:.0} Hz ({:?}): verdict {:?}, BPFO at {found:.2} Hz, {prominence:.0}x its floor; scores {:?}",
            a.envelope_band.low_hz,
            a.envelope_band.high_hz,
            a.envelope_band.source,
            a.diagnosis.verdict,
            a.diagnosis.scores
        );
        assert_eq!(a.diagnosis.verdict, Verdict::OuterRace, "{:#?}", a.diagnosis.evidence);
        assert!((found / 107.3 - 1.0).abs() < 0.01, "{found}");
        // Whitened (the default), the floor around BPFO is the whole band's: 40x, not the ~900x
        // of the raw 2-5 kHz band.
        assert!(prominence > 20.0, "{prominence}");
        let outer = &a.diagnosis.families[0];
        assert!(outer.supporting_harmonics.contains(&"2xBPFO".to_string()), "{:?}", outer);
        assert_eq!(a.strongest_lines[0].marker.as_deref(), Some("1xBPFO"), "{:?}", a.strongest_lines[0]);
    }
}

#[test]
fn inner_race_105_is_inner_race_near_162_hz() {
    let Some((r, rpm)) = load("105_inner_race_007.mat", "105") else { return };
    let f = FaultFrequencies::at_rpm(&cwru_de(), rpm);
    let (ratio, line_hz, strongest_hz) = readme_ratio(&r, f.bpfi_hz);
    eprintln!(
        "105, band 2-5 kHz: BPFI line at {line_hz:.2} Hz is {ratio:.0}x the 5-1000 Hz median; strongest {strongest_hz:.2} Hz"
    );
    assert!((strongest_hz - 161.7).abs() < 0.3, "{strongest_hz}");
    assert!(ratio > 150.0, "{ratio}");
    let mut planner = SpectrumPlanner::new();
    let explicit = AnalysisOptions { band_low_hz: Some(2000.0), band_high_hz: Some(5000.0), ..Default::default() };
    let refined = AnalysisOptions { refine_speed: true, ..Default::default() };
    for options in [AnalysisOptions::default(), explicit, refined] {
        let a = analyze(&r.samples_m_s2, r.sample_rate_hz, &cwru_de(), rpm, &options, &mut planner).unwrap();
        let bpfi = a.markers.iter().find(|m| m.label == "1xBPFI").unwrap();
        let found = bpfi.found_hz.unwrap();
        eprintln!(
            "105, band {:.0}-{:.0} Hz ({:?}), {:.1} rpm: verdict {:?}, BPFI at {found:.2} Hz, {:.0}x its floor; scores {:?}",
            a.envelope_band.low_hz,
            a.envelope_band.high_hz,
            a.envelope_band.source,
            a.shaft_speed.used_rpm,
            a.diagnosis.verdict,
            bpfi.prominence.unwrap(),
            a.diagnosis.scores
        );
        assert_eq!(a.diagnosis.verdict, Verdict::InnerRace, "{:#?}", a.diagnosis.evidence);
        assert!((found - 162.0).abs() < 1.5, "{found}");
        let inner = &a.diagnosis.families[1];
        assert!(!inner.supporting_sidebands.is_empty(), "{inner:?}");
        assert!((a.shaft_speed.used_rpm / rpm - 1.0).abs() < 0.01);
    }
}

#[test]
fn normal_97_is_none() {
    let Some((r, rpm)) = load("97_normal.mat", "097") else { return };
    let f = FaultFrequencies::at_rpm(&cwru_de(), rpm);
    let (bpfo_ratio, _, strongest_hz) = readme_ratio(&r, f.bpfo_hz);
    let (bpfi_ratio, _, _) = readme_ratio(&r, f.bpfi_hz);
    eprintln!(
        "97, band 2-5 kHz: BPFO {bpfo_ratio:.1}x, BPFI {bpfi_ratio:.1}x the 5-1000 Hz median; strongest {strongest_hz:.2} Hz"
    );
    assert!(bpfo_ratio < 10.0 && bpfi_ratio < 10.0, "{bpfo_ratio} {bpfi_ratio}");
    assert!((strongest_hz - 29.93).abs() < 0.2, "the shaft line dominates: {strongest_hz}");
    let mut planner = SpectrumPlanner::new();
    let explicit = AnalysisOptions { band_low_hz: Some(2000.0), band_high_hz: Some(5000.0), ..Default::default() };
    let refined = AnalysisOptions { refine_speed: true, ..Default::default() };
    for options in [AnalysisOptions::default(), explicit, refined] {
        let a = analyze(&r.samples_m_s2, r.sample_rate_hz, &cwru_de(), rpm, &options, &mut planner).unwrap();
        let p =
            |label: &str| a.diagnosis.families.iter().find(|f| f.fundamental == label).unwrap().fundamental_prominence;
        eprintln!(
            "97, band {:.0}-{:.0} Hz ({:?}), {:.1} rpm: verdict {:?}, BPFO {:.1}x, BPFI {:.1}x; scores {:?}",
            a.envelope_band.low_hz,
            a.envelope_band.high_hz,
            a.envelope_band.source,
            a.shaft_speed.used_rpm,
            a.diagnosis.verdict,
            p("1xBPFO").unwrap(),
            p("1xBPFI").unwrap(),
            a.diagnosis.scores
        );
        assert_eq!(a.diagnosis.verdict, Verdict::None, "{:#?}", a.diagnosis.evidence);
        // The refined speed stays on the shaft line, not on the 60 Hz mains line next to 2 f_r
        assert!((a.shaft_speed.used_rpm - rpm).abs() < 3.0, "{}", a.shaft_speed.note);
    }
}
