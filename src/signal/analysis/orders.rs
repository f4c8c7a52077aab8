//! The analysis in orders of the shaft frequency, for a speed that varies (a speed table or a
//! tach), by computed order tracking of the squared envelope (MODEL.md §9).

use super::document::{Analysis, to_document, truncated};
use super::options::{AnalysisOptions, Preprocess, SpectrumKind, check_input, explicit_band};
use super::stages::{
    check_fault_lines_measured, diagnose_envelope, marker_reach_hz, marker_settings, returned_envelope,
    transform_and_choose_band,
};
use crate::bearing::{FaultFrequencies, FaultFrequencyRanges, Geometry};
use crate::signal::envelope::{Band, complex_envelope};
use crate::signal::error::SignalError;
use crate::signal::indicators::indicators;
use crate::signal::lines::strongest_lines;
use crate::signal::markers::{marker_specs, measure_markers};
use crate::signal::notes::Note;
use crate::signal::order::{AngleCurve, SPEED_CURVE_POINTS};
use crate::signal::planner::{SpectrumPlanner, fast_length};
use crate::signal::spectrum::{Spectrum, one_sided_amplitude};
use crate::signal::speed::ShaftSpeed;
use crate::signal::window::Window;

/// Default highest order of an `order` spectrum.
pub const DEFAULT_MAX_ORDER: f64 = 200.0;

/// Analyses an acceleration signal (m/s^2) whose speed varies, in orders of the shaft frequency:
/// the envelope band is chosen in Hz (the resonances do not move with speed), the squared
/// envelope is formed in time, then resampled at constant shaft-angle steps along `curve`; the
/// markers and the diagnosis are read on that order envelope spectrum (MODEL.md §9). `kind`
/// `envelope` and `fft` are served as `order_envelope` and `order`.
pub fn analyze_orders(
    samples_m_s2: &[f64],
    sample_rate_hz: f64,
    bearing: &Geometry,
    curve: &AngleCurve,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<Analysis, SignalError> {
    let (min_rpm, max_rpm) = curve.rpm_range();
    let mean_rpm = curve.mean_rpm();
    check_input(samples_m_s2, sample_rate_hz, mean_rpm)?;
    bearing.validate()?;
    options.validate()?;
    let kind = match options.kind {
        SpectrumKind::Envelope | SpectrumKind::OrderEnvelope => SpectrumKind::OrderEnvelope,
        SpectrumKind::Fft | SpectrumKind::Order => SpectrumKind::Order,
    };
    if options.welch_segment.is_some() {
        return Err(SignalError::WelchWithEnvelope);
    }
    let n = samples_m_s2.len();
    let duration_s = n as f64 / sample_rate_hz;
    let nyquist_hz = 0.5 * sample_rate_hz;
    let explicit_band = explicit_band(options, sample_rate_hz, n)?;
    let settings = marker_settings(options);
    let mut notes = vec![Note::OrderTracked { min_rpm, max_rpm, mean_rpm }];
    let indicators = indicators(samples_m_s2, sample_rate_hz, options.machine_group, options.support, planner)?;

    let fastest = FaultFrequencies::at_rpm(bearing, max_rpm);
    let (bins, pick) =
        transform_and_choose_band(samples_m_s2, sample_rate_hz, explicit_band, &fastest, options, planner)?;
    let band = pick.band;
    // In orders, f_r = 1: the frequencies at 60 rpm are the orders.
    let orders = FaultFrequencies::at_rpm(bearing, 60.0);
    let specs = marker_specs(&orders, options.harmonics, options.sidebands);
    // The envelope holds nothing above the band's width: at the fastest speed that is this order.
    let band_orders = band.width_hz() / (max_rpm / 60.0);
    let reach_orders = marker_reach_hz(&orders, options, &settings);
    let diagnosis_max_order = reach_orders.min(band_orders);

    // The squared envelope in time, evaluated at four times the band's bins so that the cubic
    // interpolation of the resampling reads it well inside its Nyquist frequency.
    let resolution_hz = sample_rate_hz / n as f64;
    let (first, count) = band.bins(resolution_hz, n);
    let points = fast_length((4 * count).max(64));
    let z = complex_envelope(&bins, n, first, count, points, planner);
    planner.recycle_complex(bins);
    let squared: Vec<f64> = z.iter().map(|v| v.norm_sqr()).collect();
    planner.recycle_complex(z);
    let envelope_rate_hz = points as f64 / duration_s;
    let display_max_order = match kind {
        SpectrumKind::OrderEnvelope => options.max_hz.unwrap_or(diagnosis_max_order).max(diagnosis_max_order),
        _ => diagnosis_max_order,
    };
    let tracked = curve.resample(&squared, envelope_rate_hz, display_max_order.min(band_orders), planner)?;
    let (envelope, mean_squared_envelope) =
        angle_spectrum(&tracked.samples, tracked.samples_per_rev, true, options.window, planner);
    let envelope = truncated(&envelope, tracked.clean_max_order.min(tracked.samples_per_rev * 0.5));
    let band_choice = pick.choice(mean_squared_envelope);
    notes.push(pick.note());
    if options.preprocess == Preprocess::CepstrumWhitening {
        notes.push(Note::CepstrumWhitened);
    }
    let revolutions = tracked.samples.len() as f64 / tracked.samples_per_rev;
    notes.push(Note::OrderResampling {
        samples_per_rev: tracked.samples_per_rev,
        revolutions,
        clean_max_order: tracked.clean_max_order,
    });

    let diagnosis_view = truncated(&envelope, diagnosis_max_order);
    let envelope_markers = measure_markers(&diagnosis_view, &specs, &settings);
    check_fault_lines_measured(
        &envelope_markers,
        &settings,
        revolutions,
        diagnosis_view.max_hz(),
        Band::new(0.0, band_orders),
        0.5 * tracked.samples_per_rev,
    )?;
    let diagnosis = diagnose_envelope(&diagnosis_view, &envelope_markers, mean_squared_envelope, band, options);
    let (returned, markers, document) = match kind {
        SpectrumKind::OrderEnvelope => {
            let (view, markers) =
                returned_envelope(&envelope, &diagnosis_view, envelope_markers, display_max_order, &specs, &settings);
            let doc = to_document(&view, kind, options.window, Some(band_choice.clone()), None);
            (view, markers, doc)
        }
        _ => {
            let max_order =
                options.max_hz.unwrap_or((PASSBAND_FOR_DEFAULT * nyquist_hz / (max_rpm / 60.0)).min(DEFAULT_MAX_ORDER));
            let raw = curve.resample(samples_m_s2, sample_rate_hz, max_order, planner)?;
            let (spectrum, _) = angle_spectrum(&raw.samples, raw.samples_per_rev, false, options.window, planner);
            let view = truncated(&spectrum, max_order.min(raw.clean_max_order));
            let markers = measure_markers(&view, &specs, &settings);
            let doc = to_document(&view, kind, options.window, None, None);
            (view, markers, doc)
        }
    };
    let line_floor = (3.0 * returned.resolution_hz).max(0.5 * orders.ftf_hz);
    let strongest_lines = strongest_lines(&returned, options.lines, line_floor, returned.max_hz(), &markers);
    let mut shaft_speed = ShaftSpeed::nominal(mean_rpm, "speed varies: the mean over the record is shown");
    shaft_speed.min_rpm = Some(min_rpm);
    shaft_speed.max_rpm = Some(max_rpm);
    shaft_speed.speed_curve = Some(curve.speed_curve(0.0, duration_s, SPEED_CURVE_POINTS));
    Ok(Analysis {
        recording: None,
        samples: n,
        sample_rate_hz,
        duration_s,
        shaft_speed,
        fault_frequencies: FaultFrequencies::at_rpm(bearing, mean_rpm),
        fault_frequency_ranges: Some(FaultFrequencyRanges::between_rpm(bearing, min_rpm, max_rpm)),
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

/// Fraction of Nyquist (at the fastest speed) the default `order` spectrum reaches.
const PASSBAND_FOR_DEFAULT: f64 = 0.4;

/// The one-sided amplitude spectrum of an angle-domain signal (`samples_per_rev` per revolution,
/// so the abscissa is in orders), mean removed and windowed; returns it and the mean removed.
fn angle_spectrum(
    samples: &[f64],
    samples_per_rev: f64,
    remove_mean: bool,
    window: Window,
    planner: &mut SpectrumPlanner,
) -> (Spectrum, f64) {
    let m = samples.len();
    let mean = if remove_mean { samples.iter().sum::<f64>() / m as f64 } else { 0.0 };
    let w = planner.window(window, m);
    let window_sum: f64 = w.iter().sum();
    let centred: Vec<f64> = samples.iter().map(|x| x - mean).collect();
    let bins = planner.real_forward(&centred, Some(&w));
    let amplitudes = (0..bins.len()).map(|k| one_sided_amplitude(bins[k], k, m, window_sum)).collect();
    planner.recycle_complex(bins);
    (Spectrum { resolution_hz: samples_per_rev / m as f64, amplitudes }, mean)
}
