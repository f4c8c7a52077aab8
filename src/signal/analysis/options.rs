//! The options of an analysis, their defaults and the checks that do not need the signal.

use crate::signal::diagnosis::{DEFAULT_MIN_MODULATION, DEFAULT_MIN_PROMINENCE};
use crate::signal::envelope::Band;
use crate::signal::error::{SignalError, check_range};
use crate::signal::iso20816::{MachineGroup, Support};
use crate::signal::kurtogram::MAX_KURTOGRAM_LEVEL;
use crate::signal::limits::{
    MAX_ABS_SAMPLE_M_S2, MAX_ANALYSIS_SAMPLES, MAX_HARMONICS, MAX_LINES, MAX_SIDEBANDS, MIN_ANALYSIS_SAMPLES,
};
use crate::signal::spectrum::{MAX_WELCH_OVERLAP, MIN_WELCH_SEGMENT, Welch, check_signal};
use crate::signal::window::Window;
use serde::{Deserialize, Serialize};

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

/// What is done to the signal before the band choice and the envelope.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Preprocess {
    /// Cepstrum pre-whitening (default): every DFT bin divided by its magnitude, which removes the
    /// discrete lines and the resonances' colouring at once (Randall & Antoni 2011).
    #[default]
    CepstrumWhitening,
    /// The signal as recorded.
    None,
}

/// How the envelope band is chosen when the caller gives none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum BandSelection {
    /// The whole band above DC up to Nyquist (default): after whitening, every band carries the
    /// impacts equally (Smith & Randall 2015's best method on the CWRU data).
    #[default]
    FullBand,
    /// The band of largest spectral kurtosis in Antoni's fast kurtogram (2007), computed on the
    /// preprocessed signal.
    Kurtogram,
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
    /// Preprocessing: `cepstrum_whitening` (default) or `none`.
    pub preprocess: Preprocess,
    /// The envelope band when none is given: `full_band` (default) or `kurtogram`.
    pub band_selection: BandSelection,
    /// Lower edge of the envelope band (Hz); give both edges or neither (then `band_selection` chooses).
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
            preprocess: Preprocess::CepstrumWhitening,
            band_selection: BandSelection::FullBand,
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

    pub(crate) fn welch(&self) -> Option<Welch> {
        self.welch_segment.map(|segment| Welch { segment, overlap: self.welch_overlap.unwrap_or(0.5) })
    }
}

/// Checks the signal, sample rate and speed given to [`analyze`].
pub(crate) fn check_input(samples: &[f64], sample_rate_hz: f64, shaft_speed_rpm: f64) -> Result<(), SignalError> {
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

/// The band the caller gave (both edges), checked against the signal.
pub(crate) fn explicit_band(
    options: &AnalysisOptions,
    sample_rate_hz: f64,
    n: usize,
) -> Result<Option<Band>, SignalError> {
    match (options.band_low_hz, options.band_high_hz) {
        (Some(lo), Some(hi)) => {
            let band = Band::new(lo, hi);
            band.validate(sample_rate_hz, n)?;
            Ok(Some(band))
        }
        _ => Ok(None),
    }
}
