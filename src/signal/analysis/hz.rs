//! The analysis in Hz at a constant shaft speed: the entry point shared by
//! `GET /v1/simulations/{id}/spectrum`, `POST /v1/analyses` and `spall analyze`.

use super::document::{Analysis, WelchApplied, to_document, truncated};
use super::options::{AnalysisOptions, Preprocess, SpectrumKind, check_input, explicit_band};
use super::orders::analyze_orders;
use super::stages::{
    check_fault_lines_measured, diagnose_envelope, marker_reach_hz, marker_settings, returned_envelope,
    transform_and_choose_band, unmeasured_marker_notes,
};
use crate::bearing::{FaultFrequencies, Geometry};
use crate::signal::envelope::{Band, envelope_spectrum_from_bins};
use crate::signal::error::SignalError;
use crate::signal::indicators::indicators;
use crate::signal::lines::strongest_lines;
use crate::signal::markers::{MarkerSettings, marker_specs, measure_markers};
use crate::signal::notes::Note;
use crate::signal::order::AngleCurve;
use crate::signal::planner::SpectrumPlanner;
use crate::signal::spectrum::{Spectrum, SpectrumOptions, Welch, amplitude_spectrum, welch_segments};
use crate::signal::speed::{MAX_SPEED_DEVIATION, ShaftSpeed, refine_shaft_speed};

/// What the options allow of a signal of `n` samples at `sample_rate_hz`, checked up front: the
/// spectrum's resolution and Nyquist frequency, Welch averaging, and a band the caller gave.
struct HzFrame {
    n: usize,
    resolution_hz: f64,
    nyquist_hz: f64,
    welch: Option<Welch>,
    explicit_band: Option<Band>,
}

impl HzFrame {
    fn check(options: &AnalysisOptions, n: usize, sample_rate_hz: f64) -> Result<Self, SignalError> {
        let resolution_hz = sample_rate_hz / n as f64;
        let nyquist_hz = 0.5 * sample_rate_hz;
        if let Some(max_hz) = options.max_hz {
            if max_hz > nyquist_hz * (1.0 + 1e-12) {
                return Err(SignalError::MaxHzAboveNyquist { max_hz, nyquist_hz });
            }
            if max_hz < resolution_hz {
                return Err(SignalError::MaxHzBelowResolution { max_hz, resolution_hz });
            }
        }
        let welch = options.welch();
        if let Some(w) = welch
            && w.segment > n
        {
            return Err(SignalError::WelchSegmentTooLong { segment: w.segment, samples: n });
        }
        let explicit_band = explicit_band(options, sample_rate_hz, n)?;
        Ok(Self { n, resolution_hz, nyquist_hz, welch, explicit_band })
    }
}

/// The highest frequencies of an analysis in Hz: what the diagnosis reads, what the returned
/// spectrum shows, and how far the envelope is computed (to serve both when the envelope is
/// the spectrum returned; only the diagnosis otherwise).
struct Reach {
    diagnosis_max_hz: f64,
    display_max_hz: f64,
    envelope_max_hz: f64,
}

impl Reach {
    fn of(
        nominal: &FaultFrequencies,
        band: Band,
        frame: &HzFrame,
        options: &AnalysisOptions,
        settings: &MarkerSettings,
    ) -> Self {
        // Markers may move by the speed search; reach that far (within the band's envelope content).
        let margin = if options.refine_speed { 1.0 + MAX_SPEED_DEVIATION } else { 1.0 };
        let diagnosis_max_hz = (marker_reach_hz(nominal, options, settings) * margin)
            .min(band.width_hz())
            .min(frame.nyquist_hz)
            .max(frame.resolution_hz);
        let display_max_hz = match options.kind {
            SpectrumKind::Envelope => options.max_hz.unwrap_or(diagnosis_max_hz),
            _ => options.max_hz.unwrap_or(frame.nyquist_hz),
        };
        let envelope_max_hz = match options.kind {
            SpectrumKind::Envelope => diagnosis_max_hz.max(display_max_hz),
            _ => diagnosis_max_hz,
        };
        Self { diagnosis_max_hz, display_max_hz, envelope_max_hz }
    }
}

/// The amplitude spectrum, when it is returned (`fft`) or the speed search reads it.
fn amplitude_spectrum_if_needed(
    samples_m_s2: &[f64],
    sample_rate_hz: f64,
    frame: &HzFrame,
    reach: &Reach,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<Option<Spectrum>, SignalError> {
    if options.kind != SpectrumKind::Fft && !options.refine_speed {
        return Ok(None);
    }
    let returned = options.kind == SpectrumKind::Fft;
    let spectrum_options = SpectrumOptions {
        window: options.window,
        max_hz: Some(if returned { reach.display_max_hz } else { frame.nyquist_hz }),
        welch: if returned { frame.welch } else { None },
    };
    Ok(Some(amplitude_spectrum(samples_m_s2, sample_rate_hz, &spectrum_options, planner)?))
}

/// The shaft speed the markers are placed at: searched near the nominal one in the spectra, or the nominal.
fn shaft_speed_used(
    envelope: &Spectrum,
    amplitude: Option<&Spectrum>,
    shaft_speed_rpm: f64,
    options: &AnalysisOptions,
) -> ShaftSpeed {
    if !options.refine_speed {
        return ShaftSpeed::nominal(shaft_speed_rpm, "nominal speed (refine_speed is off)");
    }
    let mut spectra: Vec<(&str, &Spectrum)> = vec![("envelope spectrum", envelope)];
    if let Some(s) = amplitude {
        spectra.push(("amplitude spectrum", s));
    }
    refine_shaft_speed(&spectra, shaft_speed_rpm, options.min_prominence)
}

/// Analyses an acceleration signal (m/s^2) of a bearing at a nominal shaft speed, in stages:
/// check the options; indicators; one forward transform for the band choice (caller's or
/// kurtogram) and the squared-envelope spectrum; the amplitude spectrum when needed; the shaft
/// speed; markers and diagnosis on the envelope; the spectrum asked for, its markers and lines.
pub fn analyze(
    samples_m_s2: &[f64],
    sample_rate_hz: f64,
    bearing: &Geometry,
    shaft_speed_rpm: f64,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<Analysis, SignalError> {
    check_input(samples_m_s2, sample_rate_hz, shaft_speed_rpm)?;
    if options.kind.in_orders() {
        // A constant speed is a speed table of one point.
        let duration_s = samples_m_s2.len() as f64 / sample_rate_hz;
        let curve = AngleCurve::from_speed_table(&[(0.0, shaft_speed_rpm)], duration_s)?;
        return analyze_orders(samples_m_s2, sample_rate_hz, bearing, &curve, options, planner);
    }
    bearing.validate()?;
    options.validate()?;
    let frame = HzFrame::check(options, samples_m_s2.len(), sample_rate_hz)?;
    let n = frame.n;
    let settings = marker_settings(options);
    let mut notes = Vec::new();

    let indicators = indicators(samples_m_s2, sample_rate_hz, options.machine_group, options.support, planner)?;
    if indicators.velocity.is_none() {
        notes.push(Note::NoVelocityRms);
    }

    // One forward transform serves the kurtogram and the envelope.
    let nominal = FaultFrequencies::at_rpm(bearing, shaft_speed_rpm);
    let (bins, pick) =
        transform_and_choose_band(samples_m_s2, sample_rate_hz, frame.explicit_band, &nominal, options, planner)?;
    let band = pick.band;
    let reach = Reach::of(&nominal, band, &frame, options, &settings);
    let envelope = envelope_spectrum_from_bins(
        &bins,
        n,
        sample_rate_hz,
        band,
        options.window,
        Some(reach.envelope_max_hz),
        planner,
    );
    planner.recycle_complex(bins);
    let envelope = envelope?;
    let band_choice = pick.choice(envelope.mean_squared_envelope);
    notes.push(pick.note());
    if options.preprocess == Preprocess::CepstrumWhitening {
        notes.push(Note::CepstrumWhitened);
    }

    let amplitude = amplitude_spectrum_if_needed(samples_m_s2, sample_rate_hz, &frame, &reach, options, planner)?;
    let shaft_speed = shaft_speed_used(&envelope.spectrum, amplitude.as_ref(), shaft_speed_rpm, options);
    notes.push(Note::ShaftSpeed(shaft_speed.note.clone()));
    let frequencies = FaultFrequencies::at_rpm(bearing, shaft_speed.used_rpm);
    let specs = marker_specs(&frequencies, options.harmonics, options.sidebands);

    let diagnosis_view = truncated(&envelope.spectrum, reach.diagnosis_max_hz);
    let envelope_markers = measure_markers(&diagnosis_view, &specs, &settings);
    notes.extend(unmeasured_marker_notes(&envelope_markers, frame.resolution_hz, diagnosis_view.max_hz(), band));
    check_fault_lines_measured(
        &envelope_markers,
        &settings,
        n as f64 / sample_rate_hz,
        diagnosis_view.max_hz(),
        band,
        frame.nyquist_hz,
    )?;
    let diagnosis =
        diagnose_envelope(&diagnosis_view, &envelope_markers, envelope.mean_squared_envelope, band, options);

    let (returned, markers, document) = match options.kind {
        SpectrumKind::Envelope => {
            let (view, markers) = returned_envelope(
                &envelope.spectrum,
                &diagnosis_view,
                envelope_markers,
                reach.display_max_hz,
                &specs,
                &settings,
            );
            let doc = to_document(&view, SpectrumKind::Envelope, options.window, Some(band_choice.clone()), None);
            notes.push(Note::EnvelopeUnits);
            (view, markers, doc)
        }
        _ => {
            let full =
                amplitude.unwrap_or_else(|| Spectrum { resolution_hz: frame.resolution_hz, amplitudes: Vec::new() });
            let view = truncated(&full, reach.display_max_hz);
            let markers = measure_markers(&view, &specs, &settings);
            let applied = frame.welch.map(|w| WelchApplied {
                segment: w.segment,
                overlap: w.overlap,
                segments: welch_segments(n, &w),
            });
            let doc = to_document(&view, SpectrumKind::Fft, options.window, None, applied);
            (view, markers, doc)
        }
    };
    let line_floor_hz = (3.0 * returned.resolution_hz).max(0.5 * frequencies.ftf_hz);
    let strongest_lines = strongest_lines(&returned, options.lines, line_floor_hz, returned.max_hz(), &markers);

    Ok(Analysis {
        recording: None,
        samples: n,
        sample_rate_hz,
        duration_s: n as f64 / sample_rate_hz,
        shaft_speed,
        fault_frequencies: frequencies,
        fault_frequency_ranges: None,
        indicators,
        envelope_band: band_choice,
        spectrum: document,
        markers,
        strongest_lines,
        diagnosis,
        options: options.clone(),
        notes,
    })
}
