//! The one entry point shared by `GET /v1/simulations/{id}/spectrum`, `POST /v1/analyses` and
//! `spall analyze`: indicators, the spectrum asked for, fault markers, the strongest lines and a
//! diagnosis, in one serialisable document. Split by concept: [`options`] (and their checks),
//! [`document`] (what is returned), [`hz`] (the pipeline at a constant speed), [`orders`] (the
//! pipeline in orders) and `stages` (what the two share).

pub mod document;
pub mod hz;
pub mod options;
pub mod orders;
mod stages;
#[cfg(test)]
mod tests;

pub use crate::signal::limits::{
    MAX_ABS_SAMPLE_M_S2, MAX_ANALYSIS_SAMPLES, MAX_HARMONICS, MAX_LINES, MAX_SIDEBANDS, MIN_ANALYSIS_SAMPLES,
};
pub use document::{Analysis, BandChoice, BandSource, RecordingInfo, SpectrumAxis, SpectrumDocument, WelchApplied};
pub use hz::analyze;
pub use options::{AnalysisOptions, BandSelection, Preprocess, SpectrumKind};
pub use orders::{DEFAULT_MAX_ORDER, analyze_orders};

use crate::bearing::Geometry;
use crate::signal::error::SignalError;
use crate::signal::notes::Note;
use crate::signal::order::AngleCurve;
use crate::signal::planner::SpectrumPlanner;
use crate::signal::recording::Recording;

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
