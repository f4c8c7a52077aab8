//! The one entry point shared by `GET /v1/simulations/{id}/spectrum`, `POST /v1/analyses` and
//! `spall analyze`: indicators, the spectrum asked for, fault markers, the strongest lines and a
//! diagnosis, in one serialisable document.

use super::diagnosis::{DEFAULT_MIN_MODULATION, DEFAULT_MIN_PROMINENCE, Diagnosis, DiagnosisSettings, diagnose};
use super::envelope::complex_envelope;
use super::envelope::{Band, envelope_spectrum_from_bins};
use super::error::{SignalError, check_range};
use super::indicators::{Indicators, indicators};
use super::iso20816::{MachineGroup, Support};
use super::kurtogram::{KurtogramChoice, KurtogramOptions, MAX_KURTOGRAM_LEVEL, kurtogram_from_bins};
use super::lines::{Line, strongest_lines};
use super::markers::{Family, Marker, MarkerSettings, MarkerSpec, marker_specs, measure_markers};
use super::notes::Note;
use super::order::{AngleCurve, SPEED_CURVE_POINTS};
use super::planner::SpectrumPlanner;
use super::planner::fast_length;
use super::recording::Recording;
use super::spectrum::one_sided_amplitude;
use super::spectrum::{
    MAX_WELCH_OVERLAP, MIN_WELCH_SEGMENT, Spectrum, SpectrumOptions, Welch, amplitude_spectrum, check_signal,
    welch_segments,
};
use super::speed::{MAX_SPEED_DEVIATION, ShaftSpeed, refine_shaft_speed};
use super::window::Window;
use crate::bearing::{FaultFrequencies, FaultFrequencyRanges, Geometry};
use realfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

/// Fewest samples an analysis accepts.
pub const MIN_ANALYSIS_SAMPLES: usize = 256;
/// Most samples an analysis accepts (11 min at 25.6 kHz).
pub const MAX_ANALYSIS_SAMPLES: usize = 1 << 24;
/// Largest sample magnitude accepted (m/s^2), so squared envelopes stay finite in f32.
pub const MAX_ABS_SAMPLE_M_S2: f64 = 1e12;
/// Most harmonics per marker source.
pub const MAX_HARMONICS: u32 = 20;
/// Most sidebands either side.
pub const MAX_SIDEBANDS: u32 = 10;
/// Most strongest lines reported.
pub const MAX_LINES: usize = 100;

/// Which spectrum the document carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumKind {
    /// Squared-envelope spectrum, amplitudes in (m/s^2)^2.
    #[default]
    Envelope,
    /// Amplitude spectrum of the signal, amplitudes in m/s^2.
    Fft,
    /// Order spectrum: the signal resampled at constant shaft-angle steps, amplitudes in m/s^2,
    /// abscissa in orders of the shaft frequency.
    Order,
    /// Order envelope spectrum: the squared envelope formed in a band in Hz, then resampled in
    /// angle; amplitudes in (m/s^2)^2, abscissa in orders.
    OrderEnvelope,
}

impl SpectrumKind {
    /// True for the kinds whose abscissa is in orders.
    pub fn in_orders(self) -> bool {
        matches!(self, SpectrumKind::Order | SpectrumKind::OrderEnvelope)
    }
}

/// The abscissa of a spectrum document.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpectrumAxis {
    /// Hz: `frequencies_hz`, `resolution_hz`, `max_hz` and the markers' `_hz` fields are in Hz.
    Hz,
    /// Orders of the shaft frequency: the same fields hold orders (1 = once per revolution).
    Order,
}

/// Options of an analysis; every field is optional and has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisOptions {
    /// Spectrum returned: `envelope` (default), `fft`, `order_envelope` or `order`. Markers are
    /// measured on it; the diagnosis always uses the envelope spectrum (in orders for the order kinds).
    pub kind: SpectrumKind,
    /// Window of the returned spectrum and of the squared envelope: `hann` (default), `flat_top`, `rectangular`.
    pub window: Window,
    /// Lower edge of the envelope band (Hz); give both edges or neither (then the kurtogram chooses).
    pub band_low_hz: Option<f64>,
    /// Upper edge of the envelope band (Hz), at most Nyquist.
    pub band_high_hz: Option<f64>,
    /// Highest frequency of the returned spectrum (Hz); default: the highest marker for
    /// `envelope` (within the band's width), Nyquist for `fft`. For `order` and `order_envelope`
    /// the highest order (default: the highest marker, or up to 200 orders for `order`).
    pub max_hz: Option<f64>,
    /// Harmonics per characteristic frequency, 1..=20 (default 3).
    pub harmonics: u32,
    /// Sidebands either side of each BPFI (f_r) and 2 BSF (FTF) harmonic, 0..=10 (default 2).
    pub sidebands: u32,
    /// Half-width of each marker's search window, percent of its frequency (default 2, at least two bins).
    pub tolerance_percent: f64,
    /// Refine the shaft speed from the shaft lines within +/- 3 % of nominal (default false).
    pub refine_speed: bool,
    /// Welch segment length (samples) for `kind = fft`; default: the whole record at once.
    pub welch_segment: Option<usize>,
    /// Welch overlap fraction, 0..=0.95 (default 0.5 when `welch_segment` is given).
    pub welch_overlap: Option<f64>,
    /// Deepest kurtogram level, 0..=12; default log2(samples) - 7.
    pub kurtogram_max_level: Option<u32>,
    /// A fault fundamental must stand this many times above its local floor (default 10).
    pub min_prominence: f64,
    /// A fault fundamental must be at least this fraction of the mean squared envelope (default 0.02).
    pub min_modulation: f64,
    /// ISO 20816-3 machine group: `group1` or `group2` (default).
    pub machine_group: MachineGroup,
    /// ISO 20816-3 support: `rigid` (default) or `flexible`.
    pub support: Support,
    /// Number of strongest lines reported, 0..=100 (default 10).
    pub lines: usize,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            kind: SpectrumKind::Envelope,
            window: Window::Hann,
            band_low_hz: None,
            band_high_hz: None,
            max_hz: None,
            harmonics: 3,
            sidebands: 2,
            tolerance_percent: 2.0,
            refine_speed: false,
            welch_segment: None,
            welch_overlap: None,
            kurtogram_max_level: None,
            min_prominence: DEFAULT_MIN_PROMINENCE,
            min_modulation: DEFAULT_MIN_MODULATION,
            machine_group: MachineGroup::Group2,
            support: Support::Rigid,
            lines: 10,
        }
    }
}

/// How the envelope band was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BandSource {
    /// Given by the caller.
    Explicit,
    /// Chosen by the fast kurtogram.
    Kurtogram,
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

impl AnalysisOptions {
    /// Checks every option that does not depend on the signal.
    pub fn validate(&self) -> Result<(), SignalError> {
        check_range("harmonics", f64::from(self.harmonics), 1.0, f64::from(MAX_HARMONICS), "")?;
        check_range("sidebands", f64::from(self.sidebands), 0.0, f64::from(MAX_SIDEBANDS), "")?;
        check_range("tolerance_percent", self.tolerance_percent, 0.01, 10.0, "%")?;
        check_range("min_prominence", self.min_prominence, 1.0, 1e9, "")?;
        check_range("min_modulation", self.min_modulation, 0.0, 10.0, "")?;
        check_range("lines", self.lines as f64, 0.0, MAX_LINES as f64, "")?;
        if let Some(level) = self.kurtogram_max_level {
            check_range("kurtogram_max_level", f64::from(level), 0.0, f64::from(MAX_KURTOGRAM_LEVEL), "")?;
        }
        if let Some(max_hz) = self.max_hz {
            check_range("max_hz", max_hz, f64::MIN_POSITIVE, 1e8, "Hz")?;
        }
        match (self.band_low_hz, self.band_high_hz) {
            (Some(_), None) => {
                return Err(SignalError::BandIncomplete { given: "band_low_hz", missing: "band_high_hz" });
            }
            (None, Some(_)) => {
                return Err(SignalError::BandIncomplete { given: "band_high_hz", missing: "band_low_hz" });
            }
            _ => {}
        }
        if let Some(overlap) = self.welch_overlap {
            if self.welch_segment.is_none() {
                return Err(SignalError::WelchOverlapWithoutSegment);
            }
            check_range("welch_overlap", overlap, 0.0, MAX_WELCH_OVERLAP, "")?;
        }
        if let Some(segment) = self.welch_segment {
            if self.kind == SpectrumKind::Envelope {
                return Err(SignalError::WelchWithEnvelope);
            }
            if segment < MIN_WELCH_SEGMENT {
                return Err(SignalError::WelchSegmentTooShort { segment, min: MIN_WELCH_SEGMENT });
            }
        }
        Ok(())
    }

    fn welch(&self) -> Option<Welch> {
        self.welch_segment.map(|segment| Welch { segment, overlap: self.welch_overlap.unwrap_or(0.5) })
    }
}

/// Checks the signal, sample rate and speed given to [`analyze`].
fn check_input(samples: &[f64], sample_rate_hz: f64, shaft_speed_rpm: f64) -> Result<(), SignalError> {
    check_signal(samples, sample_rate_hz, MIN_ANALYSIS_SAMPLES)?;
    if samples.len() > MAX_ANALYSIS_SAMPLES {
        return Err(SignalError::TooLong { samples: samples.len(), max_samples: MAX_ANALYSIS_SAMPLES });
    }
    if let Some(&x) = samples.iter().find(|x| x.abs() > MAX_ABS_SAMPLE_M_S2) {
        return Err(SignalError::OutOfRange {
            parameter: "samples",
            value: x,
            min: -MAX_ABS_SAMPLE_M_S2,
            max: MAX_ABS_SAMPLE_M_S2,
            unit: "m/s^2",
        });
    }
    check_range("shaft_speed_rpm", shaft_speed_rpm, 1.0, 200_000.0, "rpm")?;
    Ok(())
}

/// The highest frequency any marker needs, with the search window and floor around it (Hz).
fn marker_reach_hz(f: &FaultFrequencies, options: &AnalysisOptions, settings: &MarkerSettings) -> f64 {
    let h = f64::from(options.harmonics);
    let s = f64::from(options.sidebands);
    let top = (h * f.bpfi_hz + s * f.shaft_hz).max(h * f.two_bsf_hz + s * f.ftf_hz).max(h * f.bpfo_hz);
    top * (1.0 + settings.tolerance_fraction * (1.0 + settings.floor_span))
}

/// The kurtogram's narrowest band: room for the highest fundamental twice plus its sidebands.
fn kurtogram_min_bandwidth_hz(f: &FaultFrequencies, options: &AnalysisOptions) -> f64 {
    let s = f64::from(options.sidebands);
    2.0 * f.bpfo_hz.max(f.bpfi_hz).max(f.two_bsf_hz) + s * f.shaft_hz
}

/// Refuses an analysis where no fault family's fundamental (outer race, inner race, ball) could
/// be measured: a verdict `none` there would read as "healthy" when nothing was looked at.
fn check_fault_lines_measured(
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
fn default_kurtogram_level(samples: usize) -> u32 {
    let log2 = usize::BITS - 1 - samples.leading_zeros();
    log2.saturating_sub(7).min(MAX_KURTOGRAM_LEVEL)
}

fn to_document(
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

fn truncated(spectrum: &Spectrum, max_hz: f64) -> Spectrum {
    let keep = spectrum.bins_in(0.0, max_hz).end.max(1).min(spectrum.len());
    Spectrum { resolution_hz: spectrum.resolution_hz, amplitudes: spectrum.amplitudes[..keep].to_vec() }
}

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

/// The band the caller gave (both edges), checked against the signal.
fn explicit_band(options: &AnalysisOptions, sample_rate_hz: f64, n: usize) -> Result<Option<Band>, SignalError> {
    match (options.band_low_hz, options.band_high_hz) {
        (Some(lo), Some(hi)) => {
            let band = Band::new(lo, hi);
            band.validate(sample_rate_hz, n)?;
            Ok(Some(band))
        }
        _ => Ok(None),
    }
}

/// How markers are searched, from the options' tolerance.
fn marker_settings(options: &AnalysisOptions) -> MarkerSettings {
    MarkerSettings {
        tolerance_fraction: options.tolerance_percent / 100.0,
        collision_fraction: options.tolerance_percent / 200.0,
        ..Default::default()
    }
}

/// The envelope band: the caller's, or the kurtogram's choice on the signal's `bins`, its
/// narrowest band leaving room for `frequencies` (the nominal ones in Hz; in orders, those at the
/// fastest speed).
fn choose_band(
    bins: &[Complex64],
    n: usize,
    sample_rate_hz: f64,
    explicit: Option<Band>,
    frequencies: &FaultFrequencies,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<(Band, BandSource, Option<KurtogramChoice>), SignalError> {
    if let Some(band) = explicit {
        return Ok((band, BandSource::Explicit, None));
    }
    let kurtogram = kurtogram_from_bins(
        bins,
        n,
        sample_rate_hz,
        &KurtogramOptions {
            max_level: options.kurtogram_max_level.unwrap_or_else(|| default_kurtogram_level(n)),
            min_bandwidth_hz: kurtogram_min_bandwidth_hz(frequencies, options),
        },
        planner,
    )?;
    Ok((kurtogram.best.band, BandSource::Kurtogram, Some(kurtogram.best)))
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

/// The notes on markers the diagnosis could not measure: too near DC, or beyond its reach.
fn unmeasured_marker_notes(markers: &[Marker], resolution_hz: f64, reach_hz: f64, band: Band) -> Vec<Note> {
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
fn diagnose_envelope(
    view: &Spectrum,
    markers: &[Marker],
    mean_squared_envelope: f64,
    options: &AnalysisOptions,
) -> Diagnosis {
    let settings = DiagnosisSettings {
        min_prominence: options.min_prominence,
        min_modulation: options.min_modulation,
        ..Default::default()
    };
    diagnose(view, markers, mean_squared_envelope, &settings)
}

/// The envelope spectrum as returned, up to `max`, with its markers (those of the diagnosis when
/// the view is the same).
fn returned_envelope(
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
    let bins = planner.real_forward(samples_m_s2, None);
    let nominal = FaultFrequencies::at_rpm(bearing, shaft_speed_rpm);
    let (band, source, kurtogram) =
        match choose_band(&bins, n, sample_rate_hz, frame.explicit_band, &nominal, options, planner) {
            Ok(chosen) => chosen,
            Err(e) => {
                planner.recycle_complex(bins);
                return Err(e);
            }
        };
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
    let band_choice = BandChoice {
        low_hz: band.low_hz,
        high_hz: band.high_hz,
        source,
        kurtogram,
        mean_squared_envelope_m2_s4: envelope.mean_squared_envelope,
    };
    notes.push(band_note(band, kurtogram.as_ref()));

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
    let diagnosis = diagnose_envelope(&diagnosis_view, &envelope_markers, envelope.mean_squared_envelope, options);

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

/// The note saying where the envelope band came from: the kurtogram's choice, or the caller's.
fn band_note(band: Band, kurtogram: Option<&KurtogramChoice>) -> Note {
    match kurtogram {
        Some(k) => Note::BandByKurtogram {
            low_hz: band.low_hz,
            high_hz: band.high_hz,
            level: k.level,
            spectral_kurtosis: k.spectral_kurtosis,
        },
        None => Note::BandGiven { low_hz: band.low_hz, high_hz: band.high_hz },
    }
}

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

    let bins = planner.real_forward(samples_m_s2, None);
    let fastest = FaultFrequencies::at_rpm(bearing, max_rpm);
    let (band, source, kurtogram) =
        match choose_band(&bins, n, sample_rate_hz, explicit_band, &fastest, options, planner) {
            Ok(chosen) => chosen,
            Err(e) => {
                planner.recycle_complex(bins);
                return Err(e);
            }
        };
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
    let band_choice = BandChoice {
        low_hz: band.low_hz,
        high_hz: band.high_hz,
        source,
        kurtogram,
        mean_squared_envelope_m2_s4: mean_squared_envelope,
    };
    notes.push(band_note(band, kurtogram.as_ref()));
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
    let diagnosis = diagnose_envelope(&diagnosis_view, &envelope_markers, mean_squared_envelope, options);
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

/// Where the shaft speed of a recording comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedSource<'a> {
    /// A nominal constant speed (rpm): the analysis in Hz.
    Nominal(f64),
    /// A speed table: points (t in s from the record's start, rpm), linear between them.
    Table(&'a [(f64, f64)]),
    /// A tach signal of the record's length and rate, with its pulses per revolution.
    Tach {
        /// The tach samples (any unit: the threshold is halfway between its levels).
        samples: &'a [f64],
        /// Rising edges per revolution.
        pulses_per_rev: u32,
    },
}

/// Analyses a decoded recording at the speed `speed` gives: in Hz at a nominal speed, in orders
/// (by computed order tracking) from a speed table or a tach.
pub fn analyze_recording_with_speed(
    recording: &Recording,
    bearing: &Geometry,
    speed: SpeedSource<'_>,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<Analysis, SignalError> {
    let x = &recording.samples_m_s2;
    let fs = recording.sample_rate_hz;
    let mut analysis = match speed {
        SpeedSource::Nominal(rpm) => return analyze_recording(recording, bearing, rpm, options, planner),
        SpeedSource::Table(points) => {
            let curve = AngleCurve::from_speed_table(points, x.len() as f64 / fs)?;
            analyze_orders(x, fs, bearing, &curve, options, planner)?
        }
        SpeedSource::Tach { samples, pulses_per_rev } => {
            if samples.len() != x.len() {
                return Err(SignalError::TachLengthMismatch { tach: samples.len(), samples: x.len() });
            }
            let (curve, edges) = AngleCurve::from_tach(samples, fs, pulses_per_rev)?;
            let mut a = analyze_orders(x, fs, bearing, &curve, options, planner)?;
            a.notes.push(Note::TachSpeed { edges: edges.times_s.len(), threshold: edges.threshold, pulses_per_rev });
            a
        }
    };
    analysis.recording = Some(RecordingInfo {
        source: recording.source.clone(),
        declared_unit: recording.declared_unit.name().to_string(),
        conversion: recording.conversion.clone(),
        file_sample_rate_hz: recording.file_sample_rate_hz,
    });
    Ok(analysis)
}

/// Analyses a decoded recording: [`analyze`] with the recording's provenance in the document.
pub fn analyze_recording(
    recording: &Recording,
    bearing: &Geometry,
    shaft_speed_rpm: f64,
    options: &AnalysisOptions,
    planner: &mut SpectrumPlanner,
) -> Result<Analysis, SignalError> {
    let mut analysis =
        analyze(&recording.samples_m_s2, recording.sample_rate_hz, bearing, shaft_speed_rpm, options, planner)?;
    analysis.recording = Some(RecordingInfo {
        source: recording.source.clone(),
        declared_unit: recording.declared_unit.name().to_string(),
        conversion: recording.conversion.clone(),
        file_sample_rate_hz: recording.file_sample_rate_hz,
    });
    Ok(analysis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::catalog;
    use crate::signal::diagnosis::Verdict;
    use crate::signal::synthetic::{ImpulseTrain, Noise, add};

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
        let SignalError::FaultLinesUnresolvable { needed_duration_s, duration_s, .. } = &error else {
            panic!("{error:?}")
        };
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
            (
                AnalysisOptions { kind: SpectrumKind::Fft, welch_segment: Some(8192), ..Default::default() },
                "welch_segment",
            ),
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
}
