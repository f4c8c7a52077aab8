//! `spall analyze`: a measured recording's indicators, strongest envelope lines, fault markers
//! and verdict; `--json` prints the analysis document `POST /v1/analyses` returns.

use super::frequencies::{check_rpm, resolve_bearing};
use super::print_out;
use crate::signal::recording::{Column, DecodeOptions, Format, Unit, decode};
use crate::signal::{
    Analysis, AnalysisOptions, SignalError, SpectrumPlanner, SpeedSource, analyze_recording_with_speed,
};
use std::path::PathBuf;
use std::process::ExitCode;

/// Largest file read (bytes): the sample limit of the analysis, as text, with room to spare.
const MAX_FILE_BYTES: u64 = 1 << 30;

/// Arguments of `spall analyze`.
#[derive(Debug, Default, clap::Args)]
pub struct AnalyzeArgs {
    /// The recording: .csv, .wav, .mat or .json (see --format).
    pub file: PathBuf,
    /// Catalog designation of the bearing, e.g. "6205-2RS JEM".
    #[arg(long, required_unless_present = "geometry", conflicts_with = "geometry")]
    pub bearing: Option<String>,
    /// Explicit geometry as JSON, the request's `geometry` object.
    #[arg(long, value_name = "JSON")]
    pub geometry: Option<String>,
    /// Nominal shaft speed (rpm); not needed with --tach or --speed-table.
    #[arg(long, required_unless_present_any = ["tach", "speed_table"])]
    pub rpm: Option<f64>,
    /// The tach: CSV column (index or header), MATLAB variable or WAV channel of the same file;
    /// the speed comes from its rising edges and the analysis is in orders.
    #[arg(long, value_name = "COLUMN", conflicts_with_all = ["rpm", "speed_table"])]
    pub tach: Option<String>,
    /// Rising edges of the tach per revolution (e.g. 1024 for an encoder).
    #[arg(long = "tach-pulses-per-rev", value_name = "N", default_value_t = 1)]
    pub tach_pulses_per_rev: u32,
    /// A speed table: a text file of lines "t_s,rpm" (or JSON [[t_s, rpm], ...]); the analysis is in orders.
    #[arg(long = "speed-table", value_name = "FILE", conflicts_with = "rpm")]
    pub speed_table: Option<PathBuf>,
    /// Unit of the samples: g, m/s^2, mm/s^2, in/s^2, m/s, mm/s, um/s, in/s (velocity is differentiated).
    #[arg(long)]
    pub unit: String,
    /// Sample rate (Hz): required for CSV, JSON and most .mat files; refused if it contradicts a WAV's.
    #[arg(long = "sample-rate", value_name = "HZ")]
    pub sample_rate: Option<f64>,
    /// MATLAB variable to read, e.g. X130_DE_time.
    #[arg(long, value_name = "NAME")]
    pub variable: Option<String>,
    /// Column (CSV, JSON rows) or channel (WAV): zero-based index or header name.
    #[arg(long, value_name = "N")]
    pub column: Option<String>,
    /// Envelope band in Hz, e.g. 2000,5000; default: options.band_selection (the whole band, after
    /// cepstrum pre-whitening; '{"band_selection": "kurtogram"}' for the fast kurtogram's).
    #[arg(long, value_name = "LO,HI")]
    pub band: Option<String>,
    /// File format when the extension does not say: csv, wav, mat, json.
    #[arg(long)]
    pub format: Option<String>,
    /// Refine the shaft speed from the shaft lines (within 3 % of --rpm).
    #[arg(long)]
    pub refine_speed: bool,
    /// Further analysis options as JSON, e.g. '{"kind": "fft", "window": "flat_top"}'.
    #[arg(long, value_name = "JSON")]
    pub options: Option<String>,
    /// Print the analysis document as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `spall analyze`.
pub fn run(args: AnalyzeArgs) -> ExitCode {
    match analyze_file(&args) {
        Ok(analysis) if args.json => match serde_json::to_string_pretty(&analysis) {
            Ok(text) => print_out(&text),
            Err(e) => {
                eprintln!("spall analyze: cannot write JSON: {e}");
                ExitCode::FAILURE
            }
        },
        Ok(analysis) => print_out(report(&args, &analysis).trim_end()),
        Err(Failure::Input(message)) => {
            eprintln!("spall analyze: {message}");
            ExitCode::from(2)
        }
    }
}

enum Failure {
    /// The arguments, the file (missing, unreadable) or its contents are wrong: exit code 2,
    /// as `spall simulate` gives for a request it cannot read.
    Input(String),
}

/// The command-line flag that sets a parameter, for error messages.
fn flag_of(parameter: &str) -> Option<&'static str> {
    Some(match parameter {
        "sample_rate_hz" => "--sample-rate",
        "column" => "--column",
        "variable" => "--variable",
        "unit" => "--unit",
        "format" => "--format",
        "band_low_hz" | "band_high_hz" => "--band",
        "shaft_speed_rpm" => "--rpm",
        "tach" | "tach_pulses_per_rev" => "--tach",
        "speed_table" => "--speed-table",
        "file" | "samples" => return None,
        _ => "--options",
    })
}

fn signal_failure(e: SignalError) -> Failure {
    match flag_of(e.parameter()) {
        Some(flag) => Failure::Input(format!("{e} (see {flag})")),
        None => Failure::Input(e.to_string()),
    }
}

fn parse_band(text: &str) -> Result<(f64, f64), String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [lo, hi] = parts.as_slice() else {
        return Err(format!("--band {text:?}: expected two numbers LO,HI in Hz"));
    };
    match (lo.parse::<f64>(), hi.parse::<f64>()) {
        (Ok(lo), Ok(hi)) => Ok((lo, hi)),
        _ => Err(format!("--band {text:?}: expected two numbers LO,HI in Hz")),
    }
}

/// A speed table file: JSON [[t, rpm], ...] or lines "t,rpm" (comments with #, a header line skipped).
fn read_speed_table(path: &std::path::Path) -> Result<Vec<(f64, f64)>, Failure> {
    let text = std::fs::read_to_string(path).map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?;
    if text.trim_start().starts_with('[') {
        let points: Vec<[f64; 2]> = serde_json::from_str(&text)
            .map_err(|e| Failure::Input(format!("--speed-table {}: {e}", path.display())))?;
        return Ok(points.iter().map(|p| (p[0], p[1])).collect());
    }
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split([',', ';', '\t', ' ']).filter(|f| !f.is_empty()).collect();
        match fields.as_slice() {
            [t, r] => match (t.parse::<f64>(), r.parse::<f64>()) {
                (Ok(t), Ok(r)) => points.push((t, r)),
                _ if points.is_empty() && i == 0 => continue,
                _ => return Err(Failure::Input(format!("--speed-table line {}: expected t_s,rpm", i + 1))),
            },
            _ => return Err(Failure::Input(format!("--speed-table line {}: expected t_s,rpm", i + 1))),
        }
    }
    Ok(points)
}

fn analyze_file(args: &AnalyzeArgs) -> Result<Analysis, Failure> {
    if let Some(rpm) = args.rpm {
        check_rpm(rpm).map_err(Failure::Input)?;
    }
    let bearing = resolve_bearing(args.bearing.as_deref(), args.geometry.as_deref()).map_err(Failure::Input)?;
    let unit: Unit = args.unit.parse().map_err(signal_failure)?;
    let mut options: AnalysisOptions = match &args.options {
        Some(text) => serde_json::from_str(text).map_err(|e| Failure::Input(format!("--options: {e}")))?,
        None => AnalysisOptions::default(),
    };
    if let Some(band) = &args.band {
        let (lo, hi) = parse_band(band).map_err(Failure::Input)?;
        options.band_low_hz = Some(lo);
        options.band_high_hz = Some(hi);
    }
    if args.refine_speed {
        options.refine_speed = true;
    }
    let path = &args.file;
    let size = std::fs::metadata(path).map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?.len();
    if size > MAX_FILE_BYTES {
        return Err(Failure::Input(format!("{}: {size} bytes exceeds the limit of {MAX_FILE_BYTES}", path.display())));
    }
    let bytes = std::fs::read(path).map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?;
    let format = match &args.format {
        Some(name) => Format::from_name(name).map_err(signal_failure)?,
        None => Format::detect(path.file_name().and_then(|n| n.to_str()), &bytes).map_err(signal_failure)?,
    };
    let mut decode_options = DecodeOptions::new(unit);
    decode_options.sample_rate_hz = args.sample_rate;
    decode_options.variable = args.variable.clone();
    decode_options.column = args.column.as_deref().map(Column::parse);
    let recording = decode(&bytes, format, &decode_options).map_err(signal_failure)?;
    let tach = match &args.tach {
        Some(t) => {
            let mut o = DecodeOptions::new(Unit::MetrePerSecondSquared);
            o.sample_rate_hz = args.sample_rate;
            if format == Format::Mat {
                o.variable = Some(t.clone());
            } else {
                o.column = Some(Column::parse(t));
            }
            Some(decode(&bytes, format, &o).map_err(|e| Failure::Input(format!("--tach: {e}")))?)
        }
        None => None,
    };
    let table = args.speed_table.as_deref().map(read_speed_table).transpose()?;
    let speed = match (&tach, &table, args.rpm) {
        (Some(t), _, _) => SpeedSource::Tach { samples: &t.samples_m_s2, pulses_per_rev: args.tach_pulses_per_rev },
        (None, Some(points), _) => SpeedSource::Table(points),
        (None, None, Some(rpm)) => SpeedSource::Nominal(rpm),
        (None, None, None) => return Err(Failure::Input("give --rpm, --tach or --speed-table".into())),
    };
    let mut planner = SpectrumPlanner::new();
    analyze_recording_with_speed(&recording, &bearing.geometry, speed, &options, &mut planner).map_err(signal_failure)
}

/// The human-readable report.
fn report(args: &AnalyzeArgs, a: &Analysis) -> String {
    let mut out = String::new();
    let source = a.recording.as_ref().map_or(String::new(), |r| format!("{}, ", r.source));
    out.push_str(&format!(
        "{}: {source}{} samples at {} Hz ({:.2} s)\n",
        args.file.display(),
        a.samples,
        a.sample_rate_hz,
        a.duration_s
    ));
    if let Some(r) = &a.recording {
        out.push_str(&format!("  units: {}\n", r.conversion));
    }
    let bearing = args.bearing.as_deref().unwrap_or("explicit geometry");
    out.push_str(&format!("  bearing {bearing}, shaft {:.1} rpm ({})\n", a.shaft_speed.used_rpm, a.shaft_speed.note));
    if let (Some(lo), Some(hi)) = (a.shaft_speed.min_rpm, a.shaft_speed.max_rpm) {
        out.push_str(&format!("  speed {lo:.1}-{hi:.1} rpm: spectra in orders of the shaft frequency\n"));
    }
    let f = &a.fault_frequencies;
    out.push_str(&format!(
        "  f_r {:.2} Hz, FTF {:.2} Hz, BPFO {:.2} Hz, BPFI {:.2} Hz, BSF {:.2} Hz, 2BSF {:.2} Hz\n\n",
        f.shaft_hz, f.ftf_hz, f.bpfo_hz, f.bpfi_hz, f.bsf_hz, f.two_bsf_hz
    ));
    let t = &a.indicators.time;
    out.push_str("Indicators (about the mean)\n");
    out.push_str(&format!(
        "  RMS {:.4} m/s^2, peak {:.4} m/s^2, peak-to-peak {:.4} m/s^2, crest factor {:.2}, kurtosis {:.2}, skewness {:.3}\n",
        t.rms_m_s2, t.peak_m_s2, t.peak_to_peak_m_s2, t.crest_factor, t.kurtosis, t.skewness
    ));
    match &a.indicators.velocity {
        Some(v) => out.push_str(&format!(
            "  velocity RMS {:.0}-{:.0} Hz {:.3} mm/s: ISO 20816-3 zone {:?} for {:?}, {:?} support ({})\n\n",
            v.band.low_hz,
            v.band.high_hz,
            v.rms_mm_s,
            v.iso_20816_3.zone,
            v.iso_20816_3.machine_group,
            v.iso_20816_3.support,
            v.iso_20816_3.zone_meaning
        )),
        None => out.push_str("  velocity RMS: not available (Nyquist below 10 Hz)\n\n"),
    }
    let band = &a.envelope_band;
    let how = match &band.kurtogram {
        Some(k) => {
            format!("chosen by the fast kurtogram, level {:.1}, spectral kurtosis {:.2}", k.level, k.spectral_kurtosis)
        }
        None => "as given".to_string(),
    };
    out.push_str(&format!("Envelope band {:.0}-{:.0} Hz ({how})\n", band.low_hz, band.high_hz));
    out.push_str(&format!("Strongest lines of the {:?} spectrum ({})\n", a.spectrum.kind, a.spectrum.amplitude_unit));
    for l in &a.strongest_lines {
        out.push_str(&format!(
            "  {:>9.2} Hz  {:>11.4e}  {:>7.0}x median  {}\n",
            l.frequency_hz,
            l.amplitude,
            l.ratio_to_median,
            l.marker.as_deref().unwrap_or("")
        ));
    }
    out.push_str("\nMarkers (lines, without sidebands; all of them with --json)\n");
    out.push_str(&format!("  {:<10}{:>11}{:>11}{:>12}  collides with\n", "", "expected Hz", "found Hz", "prominence"));
    for m in a.markers.iter().filter(|m| m.sideband == 0) {
        let found = m.found_hz.map_or("-".to_string(), |f| format!("{f:.2}"));
        let prominence = m.prominence.map_or("-".to_string(), |p| format!("{p:.1}x"));
        out.push_str(&format!(
            "  {:<10}{:>11.2}{:>11}{:>12}  {}\n",
            m.label,
            m.expected_hz,
            found,
            prominence,
            m.collides_with.join(", ")
        ));
    }
    out.push_str(&format!("\nVerdict: {}\n", a.diagnosis.verdict.name()));
    for e in &a.diagnosis.evidence {
        out.push_str(&format!("  {e}\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_parse_or_explain() {
        assert_eq!(parse_band("2000,5000"), Ok((2000.0, 5000.0)));
        assert_eq!(parse_band(" 2e3 , 5e3 "), Ok((2000.0, 5000.0)));
        assert!(parse_band("2000").unwrap_err().contains("LO,HI"));
        assert!(parse_band("a,b").is_err());
    }

    #[test]
    fn parameters_map_to_their_flags() {
        assert_eq!(flag_of("sample_rate_hz"), Some("--sample-rate"));
        assert_eq!(flag_of("band_high_hz"), Some("--band"));
        assert_eq!(flag_of("harmonics"), Some("--options"));
        assert_eq!(flag_of("file"), None);
    }
}
