//! Signal analysis: spectra, envelope, kurtogram, indicators, fault markers, diagnosis, and the
//! decoding of measured recordings. Pure: values in, values out; the caller owns the FFT planner.
//!
//! The entry point is [`analyze`]; the pieces are public for tests and benches, e.g. the
//! squared-envelope amplitude at a fault frequency is
//! `squared_envelope_spectrum(x, fs, Band::new(lo, hi), Window::Hann, None, &mut planner)?
//! .spectrum.amplitude_near(f, tolerance_hz)`.

pub mod analysis;
pub mod diagnosis;
pub mod envelope;
pub mod error;
pub mod indicators;
pub mod iso20816;
pub mod kurtogram;
pub mod limits;
pub mod lines;
pub mod markers;
pub mod notes;
pub mod order;
pub mod planner;
pub mod recording;
pub mod spectrum;
pub mod speed;
pub mod synthetic;
pub mod whitening;
pub mod window;

pub use analysis::{
    Analysis, AnalysisOptions, BandChoice, BandSelection, BandSource, Preprocess, RecordingInfo, SpectrumAxis,
    SpectrumDocument, SpectrumKind, SpeedSource, analyze, analyze_orders, analyze_recording,
    analyze_recording_with_speed,
};
pub use diagnosis::{Diagnosis, DiagnosisSettings, Verdict, diagnose};
pub use envelope::{Band, EnvelopeSpectrum, squared_envelope_spectrum};
pub use error::{ErrorScope, SignalError};
pub use indicators::{Indicators, TimeIndicators, indicators, time_indicators, velocity_rms_mm_s};
pub use kurtogram::{Kurtogram, KurtogramOptions, fast_kurtogram};
pub use markers::{Marker, MarkerSettings, marker_specs, measure_markers};
pub use order::{AngleCurve, AngleSignal, SpeedPoint, TachEdges, tach_edges};
pub use planner::SpectrumPlanner;
pub use spectrum::{Peak, Spectrum, SpectrumOptions, Welch, amplitude_spectrum};
pub use window::Window;
