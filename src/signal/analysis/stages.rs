//! The stages the Hz and the order pipelines share: one forward transform and the band chosen on
//! it, how far the markers reach, the refusal when no fault line can be measured, and the
//! diagnosis read on an envelope spectrum.

use super::document::{BandChoice, BandSource, truncated};
use super::options::{AnalysisOptions, BandSelection, Preprocess};
use crate::bearing::FaultFrequencies;
use crate::signal::diagnosis::{Diagnosis, DiagnosisSettings, diagnose};
use crate::signal::envelope::Band;
use crate::signal::error::SignalError;
use crate::signal::kurtogram::{KurtogramChoice, KurtogramOptions, MAX_KURTOGRAM_LEVEL, kurtogram_from_bins};
use crate::signal::markers::{Family, Marker, MarkerSettings, MarkerSpec, measure_markers};
use crate::signal::notes::Note;
use crate::signal::planner::SpectrumPlanner;
use crate::signal::spectrum::Spectrum;
use crate::signal::whitening::cepstrum_prewhiten;
use realfft::num_complex::Complex64;

/// The envelope band as chosen, and who chose it.
#[derive(Debug, Clone, Copy)]
pub(super) struct BandPick {
    /// The band.
    pub band: Band,
    /// The caller or the kurtogram.
    pub source: BandSource,
    /// The kurtogram's cell, when it chose.
    pub kurtogram: Option<KurtogramChoice>,
}

impl BandPick {
    /// The document's account of the band, with the mean squared envelope measured in it.
    pub fn choice(&self, mean_squared_envelope_m2_s4: f64) -> BandChoice {
        BandChoice {
            low_hz: self.band.low_hz,
            high_hz: self.band.high_hz,
            source: self.source,
            kurtogram: self.kurtogram,
            mean_squared_envelope_m2_s4,
        }
    }

    /// The note saying where the envelope band came from: the kurtogram's choice, or the caller's.
    pub fn note(&self) -> Note {
        match self.kurtogram {
            Some(k) => Note::BandByKurtogram {
                low_hz: self.band.low_hz,
                high_hz: self.band.high_hz,
                level: k.level,
                spectral_kurtosis: k.spectral_kurtosis,
            },
            None if self.source == BandSource::FullBand => {
                Note::BandFull { low_hz: self.band.low_hz, high_hz: self.band.high_hz }
            }
            None => Note::BandGiven { low_hz: self.band.low_hz, high_hz: self.band.high_hz },
        }
    }
}

/// One forward transform of the signal, preprocessed as `options.preprocess` says (cepstrum
/// pre-whitening), and the envelope band chosen on it: the caller's, else the whole band above
/// DC, or the kurtogram's narrowest band leaving room for `frequencies` (the nominal ones in Hz;
/// in orders, those at the fastest speed). The bins go back to the planner when the choice fails;
/// on success the caller owns them (and recycles them).
pub(super) fn transform_and_choose_band(
    samples_m_s2: &[f64],
    sample_rate_hz: f64,
    explicit: Option<Band>,
    frequencies: &FaultFrequencies,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<(Vec<Complex64>, BandPick), SignalError> {
    let n = samples_m_s2.len();
    let mut bins = planner.real_forward(samples_m_s2, None);
    if options.preprocess == Preprocess::CepstrumWhitening {
        cepstrum_prewhiten(&mut bins, n);
    }
    if let Some(band) = explicit {
        return Ok((bins, BandPick { band, source: BandSource::Explicit, kurtogram: None }));
    }
    if options.band_selection == BandSelection::FullBand {
        // From the first bin above DC to Nyquist.
        let band = Band::new(sample_rate_hz / n as f64, 0.5 * sample_rate_hz);
        return Ok((bins, BandPick { band, source: BandSource::FullBand, kurtogram: None }));
    }
    let kurtogram = kurtogram_from_bins(
        &bins,
        n,
        sample_rate_hz,
        &KurtogramOptions {
            max_level: options.kurtogram_max_level.unwrap_or_else(|| default_kurtogram_level(n)),
            min_bandwidth_hz: kurtogram_min_bandwidth_hz(frequencies, options),
        },
        planner,
    );
    match kurtogram {
        Ok(k) => Ok((bins, BandPick { band: k.best.band, source: BandSource::Kurtogram, kurtogram: Some(k.best) })),
        Err(e) => {
            planner.recycle_complex(bins);
            Err(e)
        }
    }
}

/// The highest frequency any marker needs, with the search window and floor around it (Hz).
pub(super) fn marker_reach_hz(f: &FaultFrequencies, options: &AnalysisOptions, settings: &MarkerSettings) -> f64 {
    let h = f64::from(options.harmonics);
    let s = f64::from(options.sidebands);
    let top = (h * f.bpfi_hz + s * f.shaft_hz).max(h * f.two_bsf_hz + s * f.ftf_hz).max(h * f.bpfo_hz);
    top * (1.0 + settings.tolerance_fraction * (1.0 + settings.floor_span))
}

/// The kurtogram's narrowest band: room for the highest fundamental twice plus its sidebands.
pub(super) fn kurtogram_min_bandwidth_hz(f: &FaultFrequencies, options: &AnalysisOptions) -> f64 {
    let s = f64::from(options.sidebands);
    2.0 * f.bpfo_hz.max(f.bpfi_hz).max(f.two_bsf_hz) + s * f.shaft_hz
}

/// Refuses an analysis where no fault family's fundamental (outer race, inner race, ball) could
/// be measured: a verdict `none` there would read as "healthy" when nothing was looked at.
pub(super) fn check_fault_lines_measured(
    markers: &[Marker],
    settings: &MarkerSettings,
    duration_s: f64,
    reach_hz: f64,
    band: Band,
    nyquist_hz: f64,
) -> Result<(), SignalError> {
    let fundamentals: Vec<&Marker> = markers
        .iter()
        .filter(|m| m.is_fundamental() && matches!(m.family, Family::OuterRace | Family::InnerRace | Family::Ball))
        .collect();
    if fundamentals.is_empty() || fundamentals.iter().any(|m| m.prominence.is_some()) {
        return Ok(());
    }
    let lowest_hz = fundamentals.iter().map(|m| m.expected_hz).fold(f64::INFINITY, f64::min);
    // The window half-width is at least min_bins bins; it must end above the DC bin's half.
    let needed_resolution_hz = lowest_hz / (settings.min_bins + 0.5);
    let needed_reach_hz = fundamentals.iter().map(|m| m.search_hz.high_hz).fold(0.0, f64::max);
    let names: Vec<String> = fundamentals.iter().map(|m| format!("{} {:.2} Hz", m.label, m.expected_hz)).collect();
    let lines = match names.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
        _ => names.join(""),
    };
    Err(SignalError::FaultLinesUnresolvable {
        lines,
        needed_resolution_hz,
        needed_duration_s: 1.0 / needed_resolution_hz,
        duration_s,
        resolution_hz: 1.0 / duration_s,
        needed_reach_hz,
        reach_hz,
        band_width_hz: band.width_hz(),
        nyquist_hz,
    })
}

/// Antoni's rule of thumb for the depth of the kurtogram: log2(N) - 7 levels.
pub(super) fn default_kurtogram_level(samples: usize) -> u32 {
    let log2 = usize::BITS - 1 - samples.leading_zeros();
    log2.saturating_sub(7).min(MAX_KURTOGRAM_LEVEL)
}

/// How markers are searched, from the options' tolerance.
pub(super) fn marker_settings(options: &AnalysisOptions) -> MarkerSettings {
    MarkerSettings {
        tolerance_fraction: options.tolerance_percent / 100.0,
        collision_fraction: options.tolerance_percent / 200.0,
        ..Default::default()
    }
}

/// The notes on markers the diagnosis could not measure: too near DC, or beyond its reach.
pub(super) fn unmeasured_marker_notes(markers: &[Marker], resolution_hz: f64, reach_hz: f64, band: Band) -> Vec<Note> {
    let too_near_dc = |m: &&Marker| m.prominence.is_none() && m.search_hz.low_hz <= 0.5 * resolution_hz;
    let below = markers.iter().filter(too_near_dc).count();
    let unmeasured = markers.iter().filter(|m| m.prominence.is_none()).count();
    let mut notes = Vec::new();
    if below > 0 {
        notes.push(Note::MarkersNearDc { count: below, resolution_hz });
    }
    if unmeasured > below {
        notes.push(Note::MarkersBeyond { count: unmeasured - below, max_hz: reach_hz, band_width_hz: band.width_hz() });
    }
    notes
}

/// The verdict read on the diagnosis view of an envelope spectrum.
pub(super) fn diagnose_envelope(
    view: &Spectrum,
    markers: &[Marker],
    mean_squared_envelope: f64,
    band: Band,
    options: &AnalysisOptions,
) -> Diagnosis {
    let settings = DiagnosisSettings {
        min_prominence: options.min_prominence,
        min_modulation: options.min_modulation,
        ..Default::default()
    };
    diagnose(view, markers, mean_squared_envelope, band, &settings)
}

/// The envelope spectrum as returned, up to `max`, with its markers (those of the diagnosis when
/// the view is the same).
pub(super) fn returned_envelope(
    envelope: &Spectrum,
    diagnosis_view: &Spectrum,
    diagnosis_markers: Vec<Marker>,
    max: f64,
    specs: &[MarkerSpec],
    settings: &MarkerSettings,
) -> (Spectrum, Vec<Marker>) {
    let view = truncated(envelope, max);
    let markers =
        if view.len() == diagnosis_view.len() { diagnosis_markers } else { measure_markers(&view, specs, settings) };
    (view, markers)
}
