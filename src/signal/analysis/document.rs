//! The documents an analysis returns: the whole analysis, its spectrum, the band used and where
//! a recording came from.

use super::options::{AnalysisOptions, SpectrumKind};
use crate::bearing::{FaultFrequencies, FaultFrequencyRanges};
use crate::signal::diagnosis::Diagnosis;
use crate::signal::indicators::Indicators;
use crate::signal::kurtogram::KurtogramChoice;
use crate::signal::lines::Line;
use crate::signal::markers::Marker;
use crate::signal::notes::Note;
use crate::signal::spectrum::Spectrum;
use crate::signal::speed::ShaftSpeed;
use crate::signal::window::Window;
use serde::Serialize;

/// The abscissa of a spectrum document.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumAxis {
    /// Hz: `frequencies_hz`, `resolution_hz`, `max_hz` and the markers' `_hz` fields are in Hz.
    Hz,
    /// Orders of the shaft frequency: the same fields hold orders (1 = once per revolution).
    Order,
}

/// How the envelope band was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BandSource {
    /// Given by the caller.
    Explicit,
    /// Chosen by the fast kurtogram.
    Kurtogram,
    /// The whole band above DC (`band_selection = full_band`).
    FullBand,
}

/// The envelope band used, and why.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct BandChoice {
    /// Lower edge (Hz).
    pub low_hz: f64,
    /// Upper edge (Hz).
    pub high_hz: f64,
    /// Who chose it.
    pub source: BandSource,
    /// The kurtogram's cell, when it chose.
    pub kurtogram: Option<KurtogramChoice>,
    /// Mean of the squared envelope in the band ((m/s^2)^2): twice the band's power.
    pub mean_squared_envelope_m2_s4: f64,
}

/// Welch averaging as applied.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct WelchApplied {
    /// Segment length (samples).
    pub segment: usize,
    /// Overlap fraction.
    pub overlap: f64,
    /// Segments averaged.
    pub segments: usize,
}

/// A spectrum as served: compact f32 vectors, with everything needed to read them.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SpectrumDocument {
    /// `envelope`, `fft`, `order` or `order_envelope`.
    pub kind: SpectrumKind,
    /// Hz, or orders for `order` and `order_envelope` (then every `_hz` field of the spectrum,
    /// its markers and lines is in orders).
    pub axis: SpectrumAxis,
    /// Window used.
    pub window: Window,
    /// Unit of `amplitudes`: `m/s^2` (fft) or `(m/s^2)^2` (envelope).
    pub amplitude_unit: String,
    /// Bin spacing (Hz).
    pub resolution_hz: f64,
    /// Frequency of the last bin (Hz).
    pub max_hz: f64,
    /// The envelope band (envelope only).
    pub band: Option<BandChoice>,
    /// Welch averaging (fft only, when asked).
    pub welch: Option<WelchApplied>,
    /// Frequency of each bin (Hz).
    pub frequencies_hz: Vec<f32>,
    /// Amplitude of each bin, in `amplitude_unit`.
    pub amplitudes: Vec<f32>,
}

/// Where an analysed recording came from (absent for simulated signals).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RecordingInfo {
    /// The variable, column or channel read.
    pub source: String,
    /// The unit the caller declared for the raw values.
    pub declared_unit: String,
    /// How the raw values were turned into m/s^2.
    pub conversion: String,
    /// The sample rate the file itself carries, if any (Hz).
    pub file_sample_rate_hz: Option<f64>,
}

/// The whole analysis of one signal.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Analysis {
    /// The recording analysed, for `POST /v1/analyses` and `spall analyze`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingInfo>,
    /// Samples analysed.
    pub samples: usize,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Record length (s).
    pub duration_s: f64,
    /// The shaft speed used, and whether it was refined.
    pub shaft_speed: ShaftSpeed,
    /// The bearing's characteristic frequencies at the speed used (the mean speed when it varies).
    pub fault_frequencies: FaultFrequencies,
    /// With a varying speed, the frequencies' ranges over the record (orders unchanged).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault_frequency_ranges: Option<FaultFrequencyRanges>,
    /// Condition indicators.
    pub indicators: Indicators,
    /// The envelope band the diagnosis used (also in `spectrum.band` for `kind = envelope`).
    pub envelope_band: BandChoice,
    /// The spectrum asked for.
    pub spectrum: SpectrumDocument,
    /// Fault markers measured on `spectrum`.
    pub markers: Vec<Marker>,
    /// The strongest lines of `spectrum`.
    pub strongest_lines: Vec<Line>,
    /// Verdict, scores and evidence, from the envelope spectrum.
    pub diagnosis: Diagnosis,
    /// The options, with defaults filled in.
    pub options: AnalysisOptions,
    /// What else the caller should know.
    #[schema(value_type = Vec<String>)]
    pub notes: Vec<Note>,
}

/// The served form of `spectrum`: f32 vectors with its kind, axis, unit, band and Welch account.
pub(super) fn to_document(
    spectrum: &Spectrum,
    kind: SpectrumKind,
    window: Window,
    band: Option<BandChoice>,
    welch: Option<WelchApplied>,
) -> SpectrumDocument {
    SpectrumDocument {
        kind,
        window,
        axis: if kind.in_orders() { SpectrumAxis::Order } else { SpectrumAxis::Hz },
        amplitude_unit: match kind {
            SpectrumKind::Envelope | SpectrumKind::OrderEnvelope => "(m/s^2)^2".into(),
            SpectrumKind::Fft | SpectrumKind::Order => "m/s^2".into(),
        },
        resolution_hz: spectrum.resolution_hz,
        max_hz: spectrum.max_hz(),
        band,
        welch,
        frequencies_hz: (0..spectrum.len()).map(|k| spectrum.frequency_hz(k) as f32).collect(),
        amplitudes: spectrum.amplitudes.iter().map(|&a| a as f32).collect(),
    }
}

/// `spectrum` up to `max_hz` (at least its first bin).
pub(super) fn truncated(spectrum: &Spectrum, max_hz: f64) -> Spectrum {
    let keep = spectrum.bins_in(0.0, max_hz).end.max(1).min(spectrum.len());
    Spectrum { resolution_hz: spectrum.resolution_hz, amplitudes: spectrum.amplitudes[..keep].to_vec() }
}
