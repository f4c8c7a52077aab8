//! What an analysis tells its caller beside the numbers: one typed note per circumstance, rendered
//! to text in one place. Responses carry the text; code that needs to know which note it is (the
//! spectrum route replacing "as given" by where the band really came from) matches the variant.

use serde::{Serialize, Serializer};
use std::fmt;

/// One note of an analysis.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    /// The record cannot reach the ISO band, so it has no velocity severity.
    NoVelocityRms,
    /// The fast kurtogram chose the envelope band.
    BandByKurtogram {
        /// The band (Hz).
        low_hz: f64,
        /// The band (Hz).
        high_hz: f64,
        /// The kurtogram level of the chosen band.
        level: f64,
        /// Its spectral kurtosis.
        spectral_kurtosis: f64,
    },
    /// The envelope band is the whole band above DC (`band_selection = full_band`).
    BandFull {
        /// The band (Hz).
        low_hz: f64,
        /// The band (Hz).
        high_hz: f64,
    },
    /// The signal was cepstrum pre-whitened before the band choice and the envelope.
    CepstrumWhitened,
    /// The caller gave the envelope band.
    BandGiven {
        /// The band (Hz).
        low_hz: f64,
        /// The band (Hz).
        high_hz: f64,
    },
    /// The band is the simulation's planned one, used because the query gave none.
    BandFromPlan {
        /// The band (Hz).
        low_hz: f64,
        /// The band (Hz).
        high_hz: f64,
    },
    /// The simulation's planned band reaches above the signal's Nyquist frequency.
    PlanBandAboveNyquist {
        /// The planned band (Hz).
        low_hz: f64,
        /// The planned band (Hz).
        high_hz: f64,
        /// Half the sample rate (Hz).
        nyquist_hz: f64,
    },
    /// The simulation has no planned band.
    NoPlanBand,
    /// How the shaft speed used was found (the speed search's own account).
    ShaftSpeed(String),
    /// Markers too near 0 Hz for the record's resolution.
    MarkersNearDc {
        /// How many.
        count: usize,
        /// The record's frequency resolution (Hz).
        resolution_hz: f64,
    },
    /// Markers beyond the envelope spectrum's reach.
    MarkersBeyond {
        /// How many.
        count: usize,
        /// The envelope spectrum's highest frequency (Hz).
        max_hz: f64,
        /// The envelope band's width (Hz).
        band_width_hz: f64,
    },
    /// The unit of envelope amplitudes.
    EnvelopeUnits,
    /// A varying speed: the spectra are in orders, by computed order tracking.
    OrderTracked {
        /// Lowest speed (rpm).
        min_rpm: f64,
        /// Highest speed (rpm).
        max_rpm: f64,
        /// Mean speed (rpm).
        mean_rpm: f64,
    },
    /// The resampling of order tracking.
    OrderResampling {
        /// Samples per revolution.
        samples_per_rev: f64,
        /// Revolutions in the record.
        revolutions: f64,
        /// Highest order free of aliasing.
        clean_max_order: f64,
    },
    /// The speed came from a tachometer channel.
    TachSpeed {
        /// Edges found.
        edges: usize,
        /// The threshold they were found at.
        threshold: f64,
        /// Pulses per revolution.
        pulses_per_rev: u32,
    },
}

impl fmt::Display for Note {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Note::NoVelocityRms => {
                write!(f, "no velocity RMS: the record's Nyquist frequency is below the ISO band's 10 Hz")
            }
            Note::BandByKurtogram { low_hz, high_hz, level, spectral_kurtosis } => write!(
                f,
                "envelope band {low_hz:.0}-{high_hz:.0} Hz chosen by the fast kurtogram (level {level:.1}, spectral \
                 kurtosis {spectral_kurtosis:.2})"
            ),
            Note::BandGiven { low_hz, high_hz } => write!(f, "envelope band {low_hz:.0}-{high_hz:.0} Hz as given"),
            Note::BandFull { low_hz, high_hz } => write!(
                f,
                "envelope band {low_hz:.1}-{high_hz:.0} Hz: the whole band above DC (band_selection full_band)"
            ),
            Note::CepstrumWhitened => write!(
                f,
                "the signal was cepstrum pre-whitened (each DFT bin divided by its magnitude, power kept): envelope \
                 amplitudes are those of the whitened signal (preprocess cepstrum_whitening)"
            ),
            Note::BandFromPlan { low_hz, high_hz } => write!(
                f,
                "envelope band {low_hz:.0}-{high_hz:.0} Hz is the simulation's plan.envelope_band_hz (0.5 x the lower \
                 and 2.5 x the upper ring mode of the static state), used because the query gave no band"
            ),
            Note::PlanBandAboveNyquist { low_hz, high_hz, nyquist_hz } => write!(
                f,
                "the plan's envelope band {low_hz:.0}-{high_hz:.0} Hz reaches above this signal's Nyquist frequency \
                 {nyquist_hz:.0} Hz, so band_selection chose the band"
            ),
            Note::NoPlanBand => {
                write!(f, "the simulation has no planned envelope band, so band_selection chose the band")
            }
            Note::ShaftSpeed(account) => f.write_str(account),
            Note::MarkersNearDc { count, resolution_hz } => write!(
                f,
                "{count} markers lie too near 0 Hz for this record's {resolution_hz:.3} Hz resolution and were not \
                 measured"
            ),
            Note::MarkersBeyond { count, max_hz, band_width_hz } => write!(
                f,
                "{count} markers lie beyond the envelope spectrum's {max_hz:.0} Hz (the band is {band_width_hz:.0} Hz \
                 wide) and were not measured"
            ),
            Note::EnvelopeUnits => write!(
                f,
                "envelope amplitudes are in (m/s^2)^2: a carrier a(1 + m cos) reads 2 m a^2 at its modulation"
            ),
            Note::OrderTracked { min_rpm, max_rpm, mean_rpm } => write!(
                f,
                "speed {min_rpm:.1}-{max_rpm:.1} rpm (mean {mean_rpm:.1}): spectra in orders of the shaft frequency, \
                 by computed order tracking"
            ),
            Note::OrderResampling { samples_per_rev, revolutions, clean_max_order } => write!(
                f,
                "order tracking: {samples_per_rev:.0} samples per revolution over {revolutions:.1} revolutions, clean \
                 to order {clean_max_order:.1}"
            ),
            Note::TachSpeed { edges, threshold, pulses_per_rev } => {
                write!(f, "speed from {edges} tach edges at threshold {threshold:.3} ({pulses_per_rev} per revolution)")
            }
        }
    }
}

/// A note is served as its text.
impl Serialize for Note {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notes_render_as_their_text_and_serialise_as_it() {
        let band = Note::BandGiven { low_hz: 2000.4, high_hz: 8000.0 };
        assert_eq!(band.to_string(), "envelope band 2000-8000 Hz as given");
        assert_eq!(serde_json::to_value(&band).unwrap(), serde_json::json!("envelope band 2000-8000 Hz as given"));
        let k = Note::BandByKurtogram { low_hz: 3200.0, high_hz: 6400.0, level: 2.5, spectral_kurtosis: 7.126 };
        assert_eq!(
            k.to_string(),
            "envelope band 3200-6400 Hz chosen by the fast kurtogram (level 2.5, spectral kurtosis 7.13)"
        );
        let beyond = Note::MarkersBeyond { count: 3, max_hz: 500.0, band_width_hz: 499.6 };
        assert_eq!(
            beyond.to_string(),
            "3 markers lie beyond the envelope spectrum's 500 Hz (the band is 500 Hz wide) and were not measured"
        );
        assert_eq!(Note::ShaftSpeed("nominal speed".into()).to_string(), "nominal speed");
        let tach = Note::TachSpeed { edges: 40, threshold: 2.5, pulses_per_rev: 1 };
        assert_eq!(tach.to_string(), "speed from 40 tach edges at threshold 2.500 (1 per revolution)");
    }
}
