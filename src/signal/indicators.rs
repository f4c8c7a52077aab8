//! Condition indicators of an acceleration record: RMS, peak, peak-to-peak, crest factor,
//! kurtosis, skewness, and velocity RMS in the ISO band with its ISO 20816-3 zone.

use super::envelope::Band;
use super::error::SignalError;
use super::iso20816::{MachineGroup, SOURCE_NOTE, Support, Zone, ZoneBoundaries};
use super::planner::SpectrumPlanner;
use super::spectrum::check_signal;
use super::window::Window;
use serde::Serialize;
use std::f64::consts::PI;

/// Lower edge of the ISO 20816-3 velocity band above 600 r/min (Hz).
pub const ISO_BAND_LOW_HZ: f64 = 10.0;
/// Upper edge of the ISO 20816-3 velocity band (Hz).
pub const ISO_BAND_HIGH_HZ: f64 = 1000.0;

/// Statistics of the record, computed about its mean (which is reported separately).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TimeIndicators {
    /// Mean (m/s^2): a sensor offset, removed before everything else.
    pub mean_m_s2: f64,
    /// Root mean square about the mean (m/s^2).
    pub rms_m_s2: f64,
    /// Largest absolute deviation from the mean (m/s^2).
    pub peak_m_s2: f64,
    /// Maximum minus minimum (m/s^2).
    pub peak_to_peak_m_s2: f64,
    /// Peak over RMS (sqrt 2 for a sinusoid).
    pub crest_factor: f64,
    /// Fourth standardised moment (3 for Gaussian noise, 1.5 for a sinusoid; not excess).
    pub kurtosis: f64,
    /// Third standardised moment (0 for a symmetric signal).
    pub skewness: f64,
}

/// ISO 20816-3 evaluation of a velocity RMS.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct IsoAssessment {
    /// Machine group the thresholds were taken for.
    pub machine_group: MachineGroup,
    /// Support the thresholds were taken for.
    pub support: Support,
    /// The zone the velocity falls in.
    pub zone: Zone,
    /// What the zone means.
    pub zone_meaning: String,
    /// The zone boundaries used (mm/s).
    pub boundaries: ZoneBoundaries,
    /// Where the thresholds come from and where they do not apply.
    pub note: String,
}

/// Velocity RMS in the ISO band, by integration in the frequency domain.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct VelocitySeverity {
    /// Velocity RMS over the band (mm/s).
    pub rms_mm_s: f64,
    /// The band integrated (Hz): 10-1000 Hz, cut at Nyquist when the sample rate is below 2 kHz.
    pub band: Band,
    /// The ISO 20816-3 zone.
    pub iso_20816_3: IsoAssessment,
    /// The same as `iso_20816_3`, under the name of the standard it replaced (ISO 10816-3:2009, same
    /// boundaries); kept for clients written against it.
    #[schema(deprecated)]
    pub iso_10816_3: IsoAssessment,
}

/// Every indicator of a record.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Indicators {
    /// Time-domain statistics.
    #[serde(flatten)]
    pub time: TimeIndicators,
    /// Velocity severity; absent when the record cannot reach the ISO band (Nyquist below 10 Hz).
    pub velocity: Option<VelocitySeverity>,
}

/// Time-domain statistics; a constant record is an error (no vibration, and no kurtosis).
pub fn time_indicators(samples: &[f64]) -> Result<TimeIndicators, SignalError> {
    if samples.is_empty() {
        return Err(SignalError::TooShort { samples: 0, min_samples: 2 });
    }
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let (mut m2, mut m3, mut m4) = (0.0, 0.0, 0.0);
    let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
    for &x in samples {
        let d = x - mean;
        let d2 = d * d;
        m2 += d2;
        m3 += d2 * d;
        m4 += d2 * d2;
        min = min.min(x);
        max = max.max(x);
    }
    let (m2, m3, m4) = (m2 / n, m3 / n, m4 / n);
    let rms = m2.sqrt();
    // Below round-off of the mean, the spread is no vibration.
    if rms.is_nan() || rms <= 1e-12 * mean.abs() || rms <= 0.0 {
        return Err(SignalError::ConstantSignal { value: mean });
    }
    let peak = (max - mean).max(mean - min);
    Ok(TimeIndicators {
        mean_m_s2: mean,
        rms_m_s2: rms,
        peak_m_s2: peak,
        peak_to_peak_m_s2: max - min,
        crest_factor: peak / rms,
        kurtosis: m4 / (m2 * m2),
        skewness: m3 / (m2 * rms),
    })
}

/// Velocity RMS (mm/s) of an acceleration record (m/s^2) over `band`: each Hann-windowed bin is
/// divided by its angular frequency and the band's power summed (Parseval, power-normalised).
pub fn velocity_rms_mm_s(
    samples: &[f64],
    sample_rate_hz: f64,
    band: Band,
    planner: &mut SpectrumPlanner,
) -> Result<f64, SignalError> {
    check_signal(samples, sample_rate_hz, 2)?;
    band.validate(sample_rate_hz, samples.len())?;
    let n = samples.len();
    let mean = samples.iter().sum::<f64>() / n as f64;
    let window = planner.window(Window::Hann, n);
    let power_sum: f64 = window.iter().map(|w| w * w).sum();
    let mut centred = planner.take_real(n);
    for (c, x) in centred.iter_mut().zip(samples) {
        *c = x - mean;
    }
    let bins = planner.real_forward(&centred, Some(&window));
    planner.recycle_real(centred);
    let resolution_hz = sample_rate_hz / n as f64;
    let (first, count) = band.bins(resolution_hz, n);
    let mut power = 0.0;
    for (k, bin) in bins.iter().enumerate().take(first + count).skip(first.max(1)) {
        let edge = n.is_multiple_of(2) && k == n / 2;
        let omega = 2.0 * PI * k as f64 * resolution_hz;
        let scale = if edge { 1.0 } else { 2.0 };
        power += scale * bin.norm_sqr() / (omega * omega);
    }
    planner.recycle_complex(bins);
    Ok((power / (n as f64 * power_sum)).sqrt() * 1e3)
}

/// Every indicator; velocity over 10-1000 Hz (cut at Nyquist) judged for `group` and `support`.
pub fn indicators(
    samples: &[f64],
    sample_rate_hz: f64,
    group: MachineGroup,
    support: Support,
    planner: &mut SpectrumPlanner,
) -> Result<Indicators, SignalError> {
    check_signal(samples, sample_rate_hz, 2)?;
    let time = time_indicators(samples)?;
    let band = Band::new(ISO_BAND_LOW_HZ, ISO_BAND_HIGH_HZ.min(0.5 * sample_rate_hz));
    let resolution_hz = sample_rate_hz / samples.len() as f64;
    let velocity = if band.width_hz() >= resolution_hz {
        let rms_mm_s = velocity_rms_mm_s(samples, sample_rate_hz, band, planner)?;
        let boundaries = ZoneBoundaries::of(group, support);
        let zone = boundaries.zone(rms_mm_s);
        let assessment = IsoAssessment {
            machine_group: group,
            support,
            zone,
            zone_meaning: zone.meaning().into(),
            boundaries,
            note: SOURCE_NOTE.into(),
        };
        Some(VelocitySeverity { rms_mm_s, band, iso_10816_3: assessment.clone(), iso_20816_3: assessment })
    } else {
        None
    };
    Ok(Indicators { time, velocity })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::synthetic::{Noise, sine};

    #[test]
    fn a_sinusoid_has_the_closed_form_indicators() {
        let x: Vec<f64> = sine(10_000, 10_000.0, 50.0, 3.0, 0.0).iter().map(|v| v + 0.25).collect();
        let t = time_indicators(&x).unwrap();
        assert!((t.mean_m_s2 - 0.25).abs() < 1e-12);
        assert!((t.rms_m_s2 - 3.0 / 2f64.sqrt()).abs() < 1e-12);
        assert!((t.peak_m_s2 - 3.0).abs() < 1e-12);
        assert!((t.peak_to_peak_m_s2 - 6.0).abs() < 1e-12);
        assert!((t.crest_factor - 2f64.sqrt()).abs() < 1e-12);
        assert!((t.kurtosis - 1.5).abs() < 1e-12);
        assert!(t.skewness.abs() < 1e-12);
    }

    #[test]
    fn gaussian_noise_has_kurtosis_three_and_an_exponential_is_skewed() {
        let x = Noise::new(9).gaussian(400_000, 1.0);
        let t = time_indicators(&x).unwrap();
        assert!((t.kurtosis - 3.0).abs() < 0.05, "{}", t.kurtosis);
        assert!(t.skewness.abs() < 0.02, "{}", t.skewness);
        let mut rng = Noise::new(3);
        let e: Vec<f64> = (0..400_000).map(|_| -rng.uniform().ln()).collect();
        let t = time_indicators(&e).unwrap();
        // Exponential: skewness 2, kurtosis 9
        assert!((t.skewness - 2.0).abs() < 0.1, "{}", t.skewness);
        assert!((t.kurtosis - 9.0).abs() < 0.8, "{}", t.kurtosis);
    }

    #[test]
    fn velocity_rms_integrates_an_acceleration_sinusoid() {
        let fs = 12_800.0;
        let n = 1 << 16;
        let mut planner = SpectrumPlanner::new();
        for (f, a) in [(100.0, 5.0), (37.3, 1.0), (800.0, 20.0)] {
            let x = sine(n, fs, f, a, 0.4);
            let v = velocity_rms_mm_s(&x, fs, Band::new(10.0, 1000.0), &mut planner).unwrap();
            let expected = a / (2.0 * PI * f) / 2f64.sqrt() * 1e3;
            assert!((v - expected).abs() < 2e-3 * expected, "{f} Hz: {v} vs {expected}");
        }
        // Outside the band: nothing (beyond Hann's leakage)
        let x = sine(n, fs, 3000.0, 50.0, 0.0);
        assert!(velocity_rms_mm_s(&x, fs, Band::new(10.0, 1000.0), &mut planner).unwrap() < 1e-6);
    }

    #[test]
    fn the_iso_zone_follows_the_velocity() {
        let fs = 10_000.0;
        let n = 50_000;
        let mut planner = SpectrumPlanner::new();
        // 3 mm/s RMS at 50 Hz: acceleration amplitude 3e-3 * sqrt 2 * 2 pi 50
        let a = 3e-3 * 2f64.sqrt() * 2.0 * PI * 50.0;
        let x = sine(n, fs, 50.0, a, 0.0);
        let i = indicators(&x, fs, MachineGroup::Group2, Support::Rigid, &mut planner).unwrap();
        let v = i.velocity.unwrap();
        assert!((v.rms_mm_s - 3.0).abs() < 0.01, "{}", v.rms_mm_s);
        assert_eq!(v.iso_20816_3.zone, Zone::C);
        assert!(v.iso_20816_3.note.contains("ISO 20816-3:2022") && v.iso_20816_3.note.contains("ISO 10816-3"));
        assert_eq!(v.iso_10816_3, v.iso_20816_3, "the old name carries the same assessment");
        let i = indicators(&x, fs, MachineGroup::Group1, Support::Flexible, &mut planner).unwrap();
        assert_eq!(i.velocity.unwrap().iso_20816_3.zone, Zone::A);
        // Below 2 kHz the band stops at Nyquist
        let slow = sine(5000, 1000.0, 50.0, a, 0.0);
        let i = indicators(&slow, 1000.0, MachineGroup::Group2, Support::Rigid, &mut planner).unwrap();
        assert_eq!(i.velocity.unwrap().band.high_hz, 500.0);
    }

    #[test]
    fn a_constant_record_is_refused() {
        assert_eq!(time_indicators(&[2.0; 100]), Err(SignalError::ConstantSignal { value: 2.0 }));
        assert!(matches!(time_indicators(&[0.0; 100]), Err(SignalError::ConstantSignal { .. })));
        assert!(time_indicators(&[]).is_err());
    }
}
