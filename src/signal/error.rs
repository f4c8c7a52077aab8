//! The one error type of the signal layer: every variant names the parameter at fault and
//! carries the numbers, so the service can answer with a problem that points at the field.

use crate::bearing::GeometryError;
use crate::validation::{listing, number, quote, with_unit};

/// Which part of a request a [`SignalError`] is about, so the caller can build a pointer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorScope {
    /// A field of [`super::AnalysisOptions`] (or of the spectrum query that mirrors it).
    Options,
    /// A field of [`super::recording::DecodeOptions`] or the uploaded file itself.
    Recording,
    /// An argument of the entry point: `samples`, `sample_rate_hz`, `shaft_speed_rpm`.
    Input,
    /// A field of the bearing geometry.
    Bearing,
}

/// Everything that can go wrong while decoding or analysing a signal.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    /// A numeric parameter outside its allowed range.
    #[error(
        "{parameter}: {} is outside the allowed range [{}, {}]{}",
        with_unit(*value, unit), number(*min), number(*max), if unit.is_empty() { String::new() } else { format!(" {unit}") }
    )]
    OutOfRange {
        /// Parameter name as spelled in the request.
        parameter: &'static str,
        /// The value given.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
        /// Unit of the value.
        unit: &'static str,
    },
    /// A numeric parameter that is NaN or infinite.
    #[error("{parameter} must be a finite number, got {}", number(*value))]
    NotFinite {
        /// Parameter name as spelled in the request.
        parameter: &'static str,
        /// The value given.
        value: f64,
    },
    /// Only one edge of the envelope band was given.
    #[error("{given} was given without {missing}: give both band edges, or neither to let the kurtogram choose")]
    BandIncomplete {
        /// The edge that was given.
        given: &'static str,
        /// The edge that is missing.
        missing: &'static str,
    },
    /// The lower band edge is negative.
    #[error("band_low_hz {} Hz must not be negative", number(*low_hz))]
    BandNegative {
        /// Lower edge (Hz).
        low_hz: f64,
    },
    /// The lower band edge is not below the upper one.
    #[error("band_low_hz {} Hz must be below band_high_hz {} Hz", number(*low_hz), number(*high_hz))]
    BandInverted {
        /// Lower edge (Hz).
        low_hz: f64,
        /// Upper edge (Hz).
        high_hz: f64,
    },
    /// The upper band edge is above the Nyquist frequency.
    #[error("band_high_hz {} Hz is above the Nyquist frequency {} Hz of this signal", number(*high_hz), number(*nyquist_hz))]
    BandAboveNyquist {
        /// Upper edge (Hz).
        high_hz: f64,
        /// Half the sample rate (Hz).
        nyquist_hz: f64,
    },
    /// The band is narrower than one frequency bin of the record.
    #[error(
        "band {}-{} Hz is {} Hz wide, narrower than the record's resolution {} Hz",
        number(*low_hz), number(*high_hz), number(*width_hz), number(*resolution_hz)
    )]
    BandNarrowerThanResolution {
        /// Lower edge (Hz).
        low_hz: f64,
        /// Upper edge (Hz).
        high_hz: f64,
        /// high - low (Hz).
        width_hz: f64,
        /// Sample rate over record length (Hz).
        resolution_hz: f64,
    },
    /// The spectrum's frequency limit is above the Nyquist frequency.
    #[error("max_hz {} Hz is above the Nyquist frequency {} Hz of this signal", number(*max_hz), number(*nyquist_hz))]
    MaxHzAboveNyquist {
        /// The limit given (Hz).
        max_hz: f64,
        /// Half the sample rate (Hz).
        nyquist_hz: f64,
    },
    /// The spectrum's frequency limit is below one bin.
    #[error("max_hz {} Hz is below the spectrum's resolution {} Hz", number(*max_hz), number(*resolution_hz))]
    MaxHzBelowResolution {
        /// The limit given (Hz).
        max_hz: f64,
        /// The resolution (Hz).
        resolution_hz: f64,
    },
    /// A Welch segment longer than the signal.
    #[error("welch_segment {segment} samples exceeds the {samples} samples of the signal")]
    WelchSegmentTooLong {
        /// Segment length (samples).
        segment: usize,
        /// Signal length (samples).
        samples: usize,
    },
    /// A Welch segment too short to be a spectrum.
    #[error("welch_segment {segment} samples is below the minimum of {min} samples")]
    WelchSegmentTooShort {
        /// Segment length (samples).
        segment: usize,
        /// The minimum (samples).
        min: usize,
    },
    /// Welch overlap without a segment length.
    #[error("welch_overlap was given without welch_segment")]
    WelchOverlapWithoutSegment,
    /// Welch averaging asked for the envelope spectrum.
    #[error("Welch averaging (welch_segment) applies to kind = fft; the envelope spectrum uses the whole record")]
    WelchWithEnvelope,
    /// Too few samples to analyse.
    #[error("the signal has {samples} samples; at least {min_samples} are needed")]
    TooShort {
        /// Samples given.
        samples: usize,
        /// The minimum.
        min_samples: usize,
    },
    /// More samples than the analysis accepts.
    #[error("the signal has {samples} samples, above the limit of {max_samples}")]
    TooLong {
        /// Samples given.
        samples: usize,
        /// The limit.
        max_samples: usize,
    },
    /// A sample that is NaN or infinite.
    #[error("sample {index} is not a finite number ({})", number(*value))]
    NonFiniteSample {
        /// Zero-based index of the sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// No fault family's fundamental can be measured: the record is too short to resolve the
    /// lines or the envelope spectrum does not reach them, so no verdict would mean anything.
    #[error(
        "no fault line can be measured: {lines} need a resolution finer than {needed_resolution_hz:.3} Hz \
         (a record of at least {needed_duration_s:.3} s; this one is {duration_s:.3} s, {resolution_hz:.3} Hz) \
         and an envelope spectrum reaching {needed_reach_hz:.1} Hz (this one reaches {reach_hz:.1} Hz: \
         band {band_width_hz:.1} Hz wide, Nyquist {nyquist_hz:.1} Hz)"
    )]
    FaultLinesUnresolvable {
        /// The fundamentals, e.g. "BPFO 0.51 Hz, BPFI 0.79 Hz and 2xBSF 0.66 Hz".
        lines: String,
        /// Resolution the lowest fundamental needs (Hz).
        needed_resolution_hz: f64,
        /// Record length that gives it (s).
        needed_duration_s: f64,
        /// This record's length (s).
        duration_s: f64,
        /// This record's resolution (Hz).
        resolution_hz: f64,
        /// Highest frequency the fundamentals' windows reach (Hz).
        needed_reach_hz: f64,
        /// Highest frequency of this envelope spectrum (Hz).
        reach_hz: f64,
        /// Width of the envelope band (Hz).
        band_width_hz: f64,
        /// Half the sample rate (Hz).
        nyquist_hz: f64,
    },
    /// A finite sample whose conversion to SI overflows f64 (e.g. 1e308 g).
    #[error(
        "sample {index} ({} {unit}) overflows when converted to SI (x {}): the result exceeds the largest \
         finite number, about 1.8e308",
        number(*value), number(*factor)
    )]
    ConversionOverflow {
        /// Zero-based index of the sample.
        index: usize,
        /// Its raw value.
        value: f64,
        /// The declared unit.
        unit: &'static str,
        /// The factor applied (scale times the unit's factor).
        factor: f64,
    },
    /// A signal that never changes: there is no vibration to analyse.
    #[error("the signal is constant ({} m/s^2): there is no vibration to analyse", number(*value))]
    ConstantSignal {
        /// The constant value (m/s^2).
        value: f64,
    },
    /// The bearing geometry cannot describe a bearing.
    #[error("bearing geometry: {0}")]
    Geometry(GeometryError),

    /// A format name that is not one of csv, wav, mat, json.
    #[error("unknown recording format {}: expected csv, wav, mat or json", quote(name))]
    UnknownFormat {
        /// The name given.
        name: String,
    },
    /// A unit name that is not known.
    #[error("unknown unit {}: expected one of {}", quote(unit), super::recording::Unit::NAMES.join(", "))]
    UnknownUnit {
        /// The name given.
        unit: String,
    },
    /// An empty upload.
    #[error("the {format} input is empty: no samples")]
    EmptyInput {
        /// Format name.
        format: &'static str,
    },
    /// A CSV line that cannot be read.
    #[error("CSV line {line}: {message}")]
    Csv {
        /// One-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A JSON document that cannot be read.
    #[error("JSON: {message}")]
    Json {
        /// What is wrong, with serde_json's line and column when it gives them.
        message: String,
    },
    /// A WAV file that cannot be read.
    #[error("WAV: {message}")]
    Wav {
        /// What is wrong.
        message: String,
    },
    /// A MATLAB file that cannot be read.
    #[error("MAT: {message}")]
    Mat {
        /// What is wrong, with the byte offset when known.
        message: String,
    },
    /// A column or channel that does not exist.
    #[error("{format}: column {requested} does not exist; available: {}", listing(.available))]
    ColumnMissing {
        /// Format name.
        format: &'static str,
        /// The column asked for.
        requested: String,
        /// The columns the file has.
        available: Vec<String>,
    },
    /// Several columns or channels and none chosen.
    #[error("{format}: the input has {} columns ({}); choose one with `column`", .available.len(), listing(.available))]
    ColumnRequired {
        /// Format name.
        format: &'static str,
        /// The columns the file has.
        available: Vec<String>,
    },
    /// A MATLAB variable that is not in the file.
    #[error("MAT: no variable {}; the file holds: {}", quote(name), listing(.available))]
    VariableMissing {
        /// The name asked for.
        name: String,
        /// The variables the file holds, with their class and size.
        available: Vec<String>,
    },
    /// Several candidate variables and none chosen.
    #[error("MAT: choose a variable with `variable`; the file holds: {}", listing(.available))]
    VariableRequired {
        /// The variables the file holds, with their class and size.
        available: Vec<String>,
    },
    /// A variable of a class that holds no samples (struct, cell, char, sparse, object, complex).
    #[error("MAT: variable {} is a {class}, not a numeric vector{}", quote(name), if .class == "struct" { " (struct variables are not read: save the field as its own variable)" } else { "" })]
    VariableUnsupported {
        /// The variable's name.
        name: String,
        /// Its MATLAB class.
        class: String,
    },
    /// A numeric variable that is a matrix, not a vector.
    #[error("MAT: variable {} is {}, not a vector", quote(name), .dims.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(" x "))]
    VariableNotVector {
        /// The variable's name.
        name: String,
        /// Its dimensions.
        dims: Vec<usize>,
    },
    /// No sample rate in the file and none declared.
    #[error("{format} files carry no sample rate: give sample_rate_hz")]
    SampleRateRequired {
        /// Format name.
        format: &'static str,
    },
    /// The declared sample rate disagrees with the file's.
    #[error("sample_rate_hz {} Hz contradicts the file's {} Hz", number(*declared_hz), number(*file_hz))]
    SampleRateContradicts {
        /// The rate the caller declared (Hz).
        declared_hz: f64,
        /// The rate the file carries (Hz).
        file_hz: f64,
    },
    /// The file claims or holds more samples than allowed.
    #[error("{format}: {samples} samples exceeds the limit of {limit}")]
    TooManySamples {
        /// Format name.
        format: &'static str,
        /// Samples claimed or found.
        samples: u64,
        /// The limit.
        limit: usize,
    },
    /// The tach channel barely moves: no pulses to find.
    #[error("tach: the channel spans only {} between its 5th and 95th percentiles: no pulses found", number(*swing))]
    TachFlat {
        /// 95th minus 5th percentile of the tach samples (V).
        swing: f64,
    },
    /// Too few tach edges to follow the speed.
    #[error("tach: {edges} rising edges found, at least {min} are needed to follow the speed")]
    TachTooFewEdges {
        /// Rising edges found.
        edges: usize,
        /// Fewest accepted.
        min: usize,
    },
    /// A tach interval much longer than its neighbours: a pulse is missing.
    #[error(
        "tach: the interval after edge {edge} (t = {time_s:.6} s) lasts {interval_s:.3e} s, {:.2} times its neighbours' \
         {expected_s:.3e} s: a pulse is missing (check tach_pulses_per_rev and the signal)",
        interval_s / expected_s
    )]
    TachMissingPulse {
        /// Index of the edge that starts the interval.
        edge: usize,
        /// Its time (s).
        time_s: f64,
        /// The interval (s).
        interval_s: f64,
        /// The median of the neighbouring intervals (s).
        expected_s: f64,
    },
    /// A tach interval much shorter than its neighbours: a spurious pulse.
    #[error(
        "tach: the interval after edge {edge} (t = {time_s:.6} s) lasts {interval_s:.3e} s, {:.2} of its neighbours' \
         {expected_s:.3e} s: a spurious pulse (noise on the tach?)",
        interval_s / expected_s
    )]
    TachExtraPulse {
        /// Index of the edge that starts the interval.
        edge: usize,
        /// Its time (s).
        time_s: f64,
        /// The interval (s).
        interval_s: f64,
        /// The median of the neighbouring intervals (s).
        expected_s: f64,
    },
    /// A tach channel of another length than the signal.
    #[error("tach: {tach} samples against the signal's {samples}: the tach must be sampled with the signal")]
    TachLengthMismatch {
        /// Tach samples.
        tach: usize,
        /// Signal samples.
        samples: usize,
    },
    /// A speed table that does not describe a turning shaft over the record.
    #[error("speed_table: point {index}: {reason}")]
    SpeedTableInvalid {
        /// Index of the offending point.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Order tracking needs the shaft turning throughout.
    #[error(
        "the shaft speed falls to {} rpm at t = {time_s:.3} s, below the {} rpm order tracking needs",
        number(*rpm), number(*min_rpm)
    )]
    SpeedTooLow {
        /// The lowest speed found (rpm).
        rpm: f64,
        /// Where (s).
        time_s: f64,
        /// Lowest accepted (rpm).
        min_rpm: f64,
    },
}

impl SignalError {
    /// The name of the parameter at fault, as spelled in the request or the options.
    pub fn parameter(&self) -> &'static str {
        use SignalError::*;
        match self {
            OutOfRange { parameter, .. } | NotFinite { parameter, .. } => parameter,
            BandIncomplete { missing, .. } => missing,
            BandNegative { .. } | BandInverted { .. } => "band_low_hz",
            BandAboveNyquist { .. } | BandNarrowerThanResolution { .. } => "band_high_hz",
            MaxHzAboveNyquist { .. } | MaxHzBelowResolution { .. } => "max_hz",
            WelchSegmentTooLong { .. } | WelchSegmentTooShort { .. } | WelchWithEnvelope => "welch_segment",
            WelchOverlapWithoutSegment => "welch_overlap",
            TooShort { .. }
            | TooLong { .. }
            | NonFiniteSample { .. }
            | ConversionOverflow { .. }
            | ConstantSignal { .. }
            | FaultLinesUnresolvable { .. } => "samples",
            Geometry(e) => e.field,
            UnknownFormat { .. } => "format",
            UnknownUnit { .. } => "unit",
            EmptyInput { .. } | Csv { .. } | Json { .. } | Wav { .. } | Mat { .. } | TooManySamples { .. } => "file",
            ColumnMissing { .. } | ColumnRequired { .. } => "column",
            VariableMissing { .. }
            | VariableRequired { .. }
            | VariableUnsupported { .. }
            | VariableNotVector { .. } => "variable",
            SampleRateRequired { .. } | SampleRateContradicts { .. } => "sample_rate_hz",
            TachFlat { .. }
            | TachTooFewEdges { .. }
            | TachMissingPulse { .. }
            | TachExtraPulse { .. }
            | TachLengthMismatch { .. } => "tach",
            SpeedTableInvalid { .. } | SpeedTooLow { .. } => "speed_table",
        }
    }

    /// Which part of the request the parameter belongs to.
    pub fn scope(&self) -> ErrorScope {
        use SignalError::*;
        match self {
            OutOfRange { parameter, .. } | NotFinite { parameter, .. } => {
                if matches!(*parameter, "sample_rate_hz" | "shaft_speed_rpm" | "samples") {
                    ErrorScope::Input
                } else if matches!(*parameter, "scale") {
                    ErrorScope::Recording
                } else {
                    ErrorScope::Options
                }
            }
            BandIncomplete { .. }
            | BandNegative { .. }
            | BandInverted { .. }
            | BandAboveNyquist { .. }
            | BandNarrowerThanResolution { .. }
            | MaxHzAboveNyquist { .. }
            | MaxHzBelowResolution { .. }
            | WelchSegmentTooLong { .. }
            | WelchSegmentTooShort { .. }
            | WelchOverlapWithoutSegment
            | WelchWithEnvelope => ErrorScope::Options,
            TooShort { .. }
            | TooLong { .. }
            | NonFiniteSample { .. }
            | ConversionOverflow { .. }
            | ConstantSignal { .. }
            | FaultLinesUnresolvable { .. }
            | SpeedTableInvalid { .. }
            | SpeedTooLow { .. } => ErrorScope::Input,
            Geometry(_) => ErrorScope::Bearing,
            _ => ErrorScope::Recording,
        }
    }
}

impl From<GeometryError> for SignalError {
    fn from(e: GeometryError) -> Self {
        SignalError::Geometry(e)
    }
}

/// Checks that a parameter is finite and within `[min, max]`.
pub(crate) fn check_range(
    parameter: &'static str,
    value: f64,
    min: f64,
    max: f64,
    unit: &'static str,
) -> Result<f64, SignalError> {
    if !value.is_finite() {
        Err(SignalError::NotFinite { parameter, value })
    } else if value < min || value > max {
        Err(SignalError::OutOfRange { parameter, value, min, max, unit })
    } else {
        Ok(value)
    }
}
