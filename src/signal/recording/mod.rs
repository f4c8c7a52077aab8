//! Reading measured recordings from bytes (the service receives uploads as bytes): CSV, WAV,
//! MATLAB v5 `.mat` and JSON arrays, in a unit the caller declares, converted exactly to m/s^2.
//!
//! Velocity recordings (`m/s`, `mm/s`, `um/s`, `in/s`) are differentiated to acceleration in the
//! frequency domain (multiplying each bin by j omega) after removing a straight line chosen so the
//! record's periodic extension has no jump; the line's slope is added back as a constant
//! acceleration. Exact for periodic band-limited content; a record that starts and ends out of
//! phase keeps a small error near its ends. Every allocation is bounded by the input's size and
//! by `max_samples`; corrupt and truncated files give a typed error, never a panic.

mod csv;
mod json;
pub(crate) mod mat;
mod units;
mod wav;

pub use mat::{MatVariable, mat_variables};
pub use units::{INCH_M, STANDARD_GRAVITY_M_S2, Unit};

use super::error::{SignalError, check_range};
use super::limits::MAX_ANALYSIS_SAMPLES;
use super::planner::SpectrumPlanner;
use crate::validation::quote;
use realfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The container of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// Comma, semicolon, tab or space separated text; optional header; `#` comments.
    Csv,
    /// RIFF WAVE, integer (8-32 bit, scaled to +/-1 full scale) or 32-bit float.
    Wav,
    /// MATLAB v5 (also v7, compressed); one numeric vector variable.
    Mat,
    /// A JSON array of numbers, an array of rows, or an object of named arrays.
    Json,
}

impl Format {
    /// The name used in requests and errors.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "CSV",
            Format::Wav => "WAV",
            Format::Mat => "MAT",
            Format::Json => "JSON",
        }
    }

    /// The format named `csv`, `wav`, `mat` or `json` (any case).
    pub fn from_name(name: &str) -> Result<Self, SignalError> {
        match name.trim().trim_start_matches('.').to_ascii_lowercase().as_str() {
            "csv" | "txt" | "tsv" => Ok(Format::Csv),
            "wav" | "wave" => Ok(Format::Wav),
            "mat" => Ok(Format::Mat),
            "json" => Ok(Format::Json),
            _ => Err(SignalError::UnknownFormat { name: name.to_string() }),
        }
    }

    /// The format of a file from its extension, else from its first bytes.
    pub fn detect(file_name: Option<&str>, bytes: &[u8]) -> Result<Self, SignalError> {
        if let Some(ext) = file_name.and_then(|n| n.rsplit_once('.')).map(|(_, e)| e)
            && let Ok(f) = Format::from_name(ext)
        {
            return Ok(f);
        }
        if bytes.starts_with(b"RIFF") {
            return Ok(Format::Wav);
        }
        if bytes.starts_with(b"MATLAB") {
            return Ok(Format::Mat);
        }
        let first = bytes.iter().copied().find(|b| !b.is_ascii_whitespace() && *b != 0xEF && *b != 0xBB && *b != 0xBF);
        match first {
            Some(b'[') | Some(b'{') => Ok(Format::Json),
            Some(_) => Ok(Format::Csv),
            None => Err(SignalError::EmptyInput { format: "recording" }),
        }
    }
}

/// Which column (CSV, JSON rows or object), or channel (WAV), to read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum Column {
    /// Zero-based index.
    Index(usize),
    /// Header name (CSV) or key (JSON object).
    Name(String),
}

impl std::fmt::Display for Column {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Column::Index(i) => write!(f, "{i}"),
            Column::Name(n) => f.write_str(&quote(n)),
        }
    }
}

impl Column {
    /// A column from command-line text: a number is an index, anything else a name.
    pub fn parse(text: &str) -> Self {
        match text.trim().parse::<usize>() {
            Ok(i) => Column::Index(i),
            Err(_) => Column::Name(text.trim().to_string()),
        }
    }
}

/// How to read a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DecodeOptions {
    /// Unit of the samples after `scale`: g, m/s^2, mm/s^2, in/s^2, m/s, mm/s, um/s, in/s. Required.
    #[schema(value_type = String, example = "g")]
    pub unit: Unit,
    /// Sample rate (Hz): required for CSV, JSON and `.mat` files that carry none; refused when it
    /// contradicts the file's.
    #[serde(default)]
    pub sample_rate_hz: Option<f64>,
    /// Column (CSV, JSON) or channel (WAV), zero-based, or a header name; required when there are several.
    #[serde(default)]
    pub column: Option<Column>,
    /// MATLAB variable (or JSON object key); required when the file holds several vectors.
    #[serde(default)]
    pub variable: Option<String>,
    /// Factor applied to the raw values before the unit (a sensitivity; WAV integers are first
    /// scaled to +/-1 full scale). Default 1.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Most samples accepted (default 2^24).
    #[serde(default = "default_max_samples")]
    pub max_samples: usize,
}

fn default_scale() -> f64 {
    1.0
}

fn default_max_samples() -> usize {
    MAX_ANALYSIS_SAMPLES
}

impl DecodeOptions {
    /// Options with only the unit set.
    pub fn new(unit: Unit) -> Self {
        Self { unit, sample_rate_hz: None, column: None, variable: None, scale: 1.0, max_samples: MAX_ANALYSIS_SAMPLES }
    }

    /// The same options with a declared sample rate.
    pub fn with_sample_rate(mut self, sample_rate_hz: f64) -> Self {
        self.sample_rate_hz = Some(sample_rate_hz);
        self
    }

    /// The same options with a variable name.
    pub fn with_variable(mut self, name: impl Into<String>) -> Self {
        self.variable = Some(name.into());
        self
    }

    /// The same options with a column.
    pub fn with_column(mut self, column: Column) -> Self {
        self.column = Some(column);
        self
    }
}

/// A decoded recording, in m/s^2.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Recording {
    /// The samples, converted to m/s^2.
    pub samples_m_s2: Vec<f64>,
    /// Sample rate (Hz): the file's or the declared one (they agree when both exist).
    pub sample_rate_hz: f64,
    /// The sample rate the file itself carries, if any.
    pub file_sample_rate_hz: Option<f64>,
    /// The unit declared for the raw values.
    #[schema(value_type = String)]
    pub declared_unit: Unit,
    /// Where the samples came from: the variable, column or channel read.
    pub source: String,
    /// How the raw values were turned into m/s^2.
    pub conversion: String,
}

/// Raw values and what the container says about them.
pub(crate) struct RawSignal {
    pub values: Vec<f64>,
    pub file_sample_rate_hz: Option<f64>,
    pub source: String,
}

/// Decodes a recording of `format` from `bytes`.
pub fn decode(bytes: &[u8], format: Format, options: &DecodeOptions) -> Result<Recording, SignalError> {
    check_options(options)?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(SignalError::EmptyInput { format: format.name() });
    }
    let raw = match format {
        Format::Csv => csv::decode(bytes, options)?,
        Format::Json => json::decode(bytes, options)?,
        Format::Wav => wav::decode(bytes, options)?,
        Format::Mat => mat::decode(bytes, options)?,
    };
    convert(raw, format, options)
}

/// A recording from samples already in memory (a JSON request's `samples` array), converted in
/// place: no text round trip, so the peak memory stays near the samples' own size.
pub fn from_samples(values: Vec<f64>, options: &DecodeOptions) -> Result<Recording, SignalError> {
    check_options(options)?;
    if values.len() > options.max_samples {
        return Err(SignalError::TooManySamples {
            format: "JSON",
            samples: values.len() as u64,
            limit: options.max_samples,
        });
    }
    convert(RawSignal { values, file_sample_rate_hz: None, source: "samples".into() }, Format::Json, options)
}

fn check_options(options: &DecodeOptions) -> Result<(), SignalError> {
    if let Some(rate) = options.sample_rate_hz {
        check_range("sample_rate_hz", rate, f64::MIN_POSITIVE, 1e8, "Hz")?;
    }
    check_range("scale", options.scale, -1e12, 1e12, "")?;
    if options.scale == 0.0 {
        return Err(SignalError::OutOfRange { parameter: "scale", value: 0.0, min: 1e-12, max: 1e12, unit: "" });
    }
    Ok(())
}

/// The raw values in m/s^2: the sample rate settled, the unit (and scale) applied, velocity differentiated.
fn convert(raw: RawSignal, format: Format, options: &DecodeOptions) -> Result<Recording, SignalError> {
    if raw.values.is_empty() {
        return Err(SignalError::EmptyInput { format: format.name() });
    }
    if let Some((index, &value)) = raw.values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(SignalError::NonFiniteSample { index, value });
    }
    let sample_rate_hz = match (options.sample_rate_hz, raw.file_sample_rate_hz) {
        (Some(declared), Some(file)) if (declared - file).abs() > 1e-9 * file.abs() => {
            return Err(SignalError::SampleRateContradicts { declared_hz: declared, file_hz: file });
        }
        (_, Some(file)) => file,
        (Some(declared), None) => declared,
        (None, None) => return Err(SignalError::SampleRateRequired { format: format.name() }),
    };
    check_range("sample_rate_hz", sample_rate_hz, f64::MIN_POSITIVE, 1e8, "Hz")?;
    let factor = options.scale * options.unit.factor_to_si();
    let mut values = raw.values;
    for (index, v) in values.iter_mut().enumerate() {
        let converted = *v * factor;
        if !converted.is_finite() {
            // Every raw value is finite (checked above): the product overflowed f64.
            return Err(SignalError::ConversionOverflow { index, value: *v, unit: options.unit.name(), factor });
        }
        *v = converted;
    }
    let scale_text = if options.scale == 1.0 { String::new() } else { format!("x {} then ", options.scale) };
    let conversion = if options.unit.is_velocity() {
        values = differentiate(&values, sample_rate_hz);
        format!(
            "{scale_text}{} x {} = m/s, differentiated in the frequency domain (j omega, after removing the drift line) to m/s^2",
            options.unit,
            options.unit.factor_to_si()
        )
    } else {
        format!("{scale_text}{} x {} = m/s^2", options.unit, options.unit.factor_to_si())
    };
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(SignalError::NonFiniteSample { index, value });
    }
    Ok(Recording {
        samples_m_s2: values,
        sample_rate_hz,
        file_sample_rate_hz: raw.file_sample_rate_hz,
        declared_unit: options.unit,
        source: raw.source,
        conversion,
    })
}

/// The derivative of a velocity record (m/s) in m/s^2, exact for band-limited periodic content.
pub fn differentiate(velocity: &[f64], sample_rate_hz: f64) -> Vec<f64> {
    let n = velocity.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let first = velocity[0];
    // The line whose removal makes the periodic extension continue naturally: it joins the first
    // sample to one step past the last, the step being the mean of the first and last increments.
    let step = if n >= 3 { 0.5 * ((velocity[1] - velocity[0]) + (velocity[n - 1] - velocity[n - 2])) } else { 0.0 };
    let slope = (velocity[n - 1] + step - first) / n as f64;
    let detrended: Vec<f64> = velocity.iter().enumerate().map(|(i, v)| v - first - slope * i as f64).collect();
    let mut planner = SpectrumPlanner::new();
    let mut bins = planner.real_forward(&detrended, None);
    let resolution_hz = sample_rate_hz / n as f64;
    for (k, b) in bins.iter_mut().enumerate() {
        let omega = 2.0 * PI * k as f64 * resolution_hz;
        // The Nyquist bin's derivative is not defined for a real signal: drop it.
        *b = if n.is_multiple_of(2) && k == n / 2 { Complex64::new(0.0, 0.0) } else { *b * Complex64::new(0.0, omega) };
    }
    let mut out = planner.real_inverse(&mut bins, n);
    let constant = slope * sample_rate_hz;
    out.iter_mut().for_each(|v| *v += constant);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::synthetic::sine;

    #[test]
    fn units_convert_exactly() {
        let csv = b"1\n-2\n0.5\n";
        let r = decode(csv, Format::Csv, &DecodeOptions::new(Unit::G).with_sample_rate(100.0)).unwrap();
        assert_eq!(r.samples_m_s2, vec![9.80665, -19.6133, 4.903325]);
        let r =
            decode(csv, Format::Csv, &DecodeOptions::new(Unit::InchPerSecondSquared).with_sample_rate(100.0)).unwrap();
        assert_eq!(r.samples_m_s2, vec![0.0254, -0.0508, 0.0127]);
        assert!(r.conversion.contains("0.0254"), "{}", r.conversion);
        let mut o = DecodeOptions::new(Unit::MillimetrePerSecondSquared).with_sample_rate(100.0);
        o.scale = 10.0;
        let r = decode(csv, Format::Csv, &o).unwrap();
        assert_eq!(r.samples_m_s2, vec![0.01, -0.02, 0.005]);
    }

    #[test]
    fn velocity_is_differentiated_to_acceleration() {
        let fs = 1000.0;
        let n = 1000;
        // 5 mm/s at 40 Hz plus a drift: acceleration amplitude 5e-3 * 2 pi 40
        let v: Vec<f64> = sine(n, fs, 40.0, 5.0, 0.2).iter().enumerate().map(|(i, x)| x + 0.001 * i as f64).collect();
        let text: String = v.iter().map(|x| format!("{x}\n")).collect();
        let r =
            decode(text.as_bytes(), Format::Csv, &DecodeOptions::new(Unit::MillimetrePerSecond).with_sample_rate(fs))
                .unwrap();
        let a = 5e-3 * 2.0 * PI * 40.0;
        let expected: Vec<f64> = sine(n, fs, 40.0, a, 0.2 + PI / 2.0);
        let drift = 0.001e-3 * fs;
        // Exact but for a small end effect: the record stops mid-cycle of the drift estimate
        let err = r.samples_m_s2[100..900]
            .iter()
            .zip(&expected[100..900])
            .map(|(x, e)| (x - e - drift).abs())
            .fold(0.0, f64::max);
        assert!(err < 2e-3 * a, "max error {err} of {a}");
        // A record without drift, whole cycles: exact everywhere to round-off of the step estimate
        let v = sine(n, fs, 40.0, 1.0, 0.0);
        let d = differentiate(&v, fs);
        let e = sine(n, fs, 40.0, 2.0 * PI * 40.0, PI / 2.0);
        let err = d.iter().zip(&e).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(err < 1e-2 * 2.0 * PI * 40.0, "{err}");
        assert!(r.conversion.contains("differentiated"));
    }

    #[test]
    fn sample_rates_are_required_or_checked() {
        let e = decode(b"1\n2\n", Format::Csv, &DecodeOptions::new(Unit::G)).unwrap_err();
        assert_eq!(e, SignalError::SampleRateRequired { format: "CSV" });
        assert_eq!(e.parameter(), "sample_rate_hz");
        let e = decode(b"1\n2\n", Format::Csv, &DecodeOptions::new(Unit::G).with_sample_rate(-3.0)).unwrap_err();
        assert_eq!(e.parameter(), "sample_rate_hz");
    }

    #[test]
    fn formats_are_detected() {
        assert_eq!(Format::detect(Some("a/b/130.MAT"), b"").unwrap(), Format::Mat);
        assert_eq!(Format::detect(None, b"RIFF....WAVE").unwrap(), Format::Wav);
        assert_eq!(Format::detect(None, b"MATLAB 5.0 MAT-file").unwrap(), Format::Mat);
        assert_eq!(Format::detect(Some("x.dat"), b"  [1, 2]").unwrap(), Format::Json);
        assert_eq!(Format::detect(None, b"t,x\n0,1\n").unwrap(), Format::Csv);
        assert!(Format::detect(None, b"  \n").is_err());
        assert_eq!(Format::from_name("Parquet").unwrap_err().parameter(), "format");
    }

    proptest::proptest! {
        #![proptest_config(proptest::test_runner::Config::with_cases(400))]
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..600)) {
            let options = DecodeOptions::new(Unit::G).with_sample_rate(1000.0);
            for format in [Format::Csv, Format::Json, Format::Wav, Format::Mat] {
                let _ = decode(&bytes, format, &options);
            }
            // With a plausible header in front, the parsers go further before failing
            let mut wav = b"RIFF\x24\x00\x00\x00WAVEfmt ".to_vec();
            wav.extend_from_slice(&bytes);
            let _ = decode(&wav, Format::Wav, &options);
            let mut mat = vec![b' '; 126];
            mat[..6].copy_from_slice(b"MATLAB");
            mat.extend_from_slice(b"IM");
            mat.extend_from_slice(&bytes);
            let _ = decode(&mat, Format::Mat, &options);
        }

        #[test]
        fn arbitrary_text_never_panics(text in "[-0-9eE.,;\t \n#a-zNa\\[\\]{}\"]{0,300}") {
            let options = DecodeOptions::new(Unit::MetrePerSecondSquared).with_sample_rate(1000.0);
            let _ = decode(text.as_bytes(), Format::Csv, &options);
            let _ = decode(text.as_bytes(), Format::Json, &options);
            let _ = decode(text.as_bytes(), Format::Csv, &options.clone().with_column(Column::Index(1)));
        }
    }

    #[test]
    fn empty_input_is_named() {
        for format in [Format::Csv, Format::Json, Format::Wav, Format::Mat] {
            let e = decode(b"", format, &DecodeOptions::new(Unit::G).with_sample_rate(1.0)).unwrap_err();
            assert!(matches!(e, SignalError::EmptyInput { .. }), "{format:?}: {e}");
        }
    }
}
