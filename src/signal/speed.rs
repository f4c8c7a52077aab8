//! Shaft speed refined from the spectrum: the comb f_r, 2 f_r, 3 f_r that stands highest above
//! its floor within +/- 3 % of the nominal speed (harmonics on a 50 or 60 Hz mains line left
//! out). Real speeds drift 1-2 % from nameplate values.

use super::spectrum::Spectrum;
use serde::Serialize;

/// Largest relative departure from the nominal speed searched.
pub const MAX_SPEED_DEVIATION: f64 = 0.03;
/// Shaft harmonics the comb uses.
const COMB_HARMONICS: u32 = 3;
/// Mains frequencies: their harmonics sit just above 2 f_r, 4 f_r ... of 4-pole motors (slip)
/// and would pull the estimate, so shaft harmonics that land on them are not used.
const MAINS_HZ: [f64; 2] = [50.0, 60.0];

/// The speed the analysis used, and how it was obtained.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ShaftSpeed {
    /// Speed given by the caller (rpm).
    pub nominal_rpm: f64,
    /// Speed every marker was computed at (rpm).
    pub used_rpm: f64,
    /// Shaft frequency at the speed used (Hz).
    pub shaft_hz: f64,
    /// True when the speed was refined from the spectrum.
    pub refined: bool,
    /// Which spectrum the shaft lines were read from, when refined.
    pub refined_from: Option<String>,
    /// How far the strongest shaft line stood above its floor, when one was looked for.
    pub shaft_line_prominence: Option<f64>,
    /// What was done, in words.
    pub note: String,
    /// Slowest speed over the record, when it varies (rpm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_rpm: Option<f64>,
    /// Fastest speed over the record, when it varies (rpm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_rpm: Option<f64>,
    /// The speed over the record (mean over equal intervals), when it varies.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_curve: Option<Vec<super::order::SpeedPoint>>,
}

impl ShaftSpeed {
    /// The nominal speed, not refined.
    pub fn nominal(rpm: f64, note: impl Into<String>) -> Self {
        Self {
            nominal_rpm: rpm,
            used_rpm: rpm,
            shaft_hz: rpm / 60.0,
            refined: false,
            refined_from: None,
            shaft_line_prominence: None,
            note: note.into(),
            min_rpm: None,
            max_rpm: None,
            speed_curve: None,
        }
    }
}

/// The result of searching one spectrum for the shaft comb.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CombFit {
    shaft_hz: f64,
    /// Largest prominence of one harmonic at that speed.
    best_prominence: f64,
}

/// Searches `spectrum` for the shaft comb within +/- 3 % of `nominal_hz`.
fn fit_comb(spectrum: &Spectrum, nominal_hz: f64) -> Option<CombFit> {
    let df = spectrum.resolution_hz;
    let top = f64::from(COMB_HARMONICS) * nominal_hz * (1.0 + 2.0 * MAX_SPEED_DEVIATION);
    if spectrum.len() < 8 || top > spectrum.max_hz() || nominal_hz < 4.0 * df {
        return None;
    }
    let floors: Vec<f64> = (1..=COMB_HARMONICS)
        .map(|h| {
            let c = f64::from(h) * nominal_hz;
            spectrum.median_in(c * 0.9, c * 1.1, None).unwrap_or(0.0).max(f64::MIN_POSITIVE)
        })
        .collect();
    let amplitude_at = |f: f64| spectrum.amplitudes.get((f / df).round() as usize).copied().unwrap_or(0.0);
    // A harmonic on a mains line tells nothing about the shaft: it counts neither way.
    let on_mains = |f: f64| {
        MAINS_HZ.iter().any(|&m| {
            let k = (f / m).round();
            k >= 1.0 && (f - k * m).abs() <= 2.0 * df + 1e-3 * f
        })
    };
    // Half a bin at the highest harmonic; at most a few thousand steps.
    let step = (0.5 * df / (f64::from(COMB_HARMONICS) * nominal_hz)).max(2.0 * MAX_SPEED_DEVIATION / 4000.0);
    let steps = (2.0 * MAX_SPEED_DEVIATION / step).ceil() as usize;
    let mut best: Option<(f64, f64)> = None;
    for i in 0..=steps {
        let alpha = 1.0 - MAX_SPEED_DEVIATION + i as f64 * step;
        let f = alpha * nominal_hz;
        let score: f64 = (1..=COMB_HARMONICS)
            .zip(&floors)
            .filter(|(h, _)| !on_mains(f64::from(*h) * f))
            .map(|(h, floor)| (amplitude_at(f64::from(h) * f) / floor).max(1e-6).ln())
            .sum();
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((f, score));
        }
    }
    let (coarse_hz, _) = best?;
    // Refine each harmonic's peak and weight it by its order (higher harmonics resolve speed better).
    let (mut sum, mut weights, mut best_prominence) = (0.0, 0.0, 0.0f64);
    for (h, floor) in (1..=COMB_HARMONICS).zip(&floors) {
        let c = f64::from(h) * coarse_hz;
        if on_mains(c) {
            continue;
        }
        if let Some(peak) = spectrum.peak_near(c, 1.5 * df) {
            let prominence = peak.amplitude / floor;
            best_prominence = best_prominence.max(prominence);
            if prominence > 1.0 {
                let w = f64::from(h) * prominence.ln();
                sum += w * peak.frequency_hz / f64::from(h);
                weights += w;
            }
        }
    }
    let shaft_hz = if weights > 0.0 { sum / weights } else { coarse_hz };
    Some(CombFit { shaft_hz, best_prominence })
}

/// Refines the nominal speed from the shaft comb of the first of `spectra` (named, in order of
/// preference) where a shaft line stands `min_prominence` above its floor; keeps the nominal
/// speed when none does. Put the envelope spectrum first: the amplitude spectrum holds mains lines
/// (50/60 Hz and harmonics) that sit close to 2 f_r and 3 f_r on common motors.
pub fn refine_shaft_speed(spectra: &[(&str, &Spectrum)], nominal_rpm: f64, min_prominence: f64) -> ShaftSpeed {
    let nominal_hz = nominal_rpm / 60.0;
    let mut best_seen: Option<(&str, f64)> = None;
    for (name, spectrum) in spectra {
        let Some(fit) = fit_comb(spectrum, nominal_hz) else { continue };
        let deviation = fit.shaft_hz / nominal_hz - 1.0;
        if fit.best_prominence >= min_prominence && deviation.abs() <= MAX_SPEED_DEVIATION {
            let used_rpm = fit.shaft_hz * 60.0;
            return ShaftSpeed {
                nominal_rpm,
                used_rpm,
                shaft_hz: fit.shaft_hz,
                refined: true,
                refined_from: Some(name.to_string()),
                shaft_line_prominence: Some(fit.best_prominence),
                note: format!(
                    "speed refined from f_r, 2 f_r, 3 f_r in the {name}: {used_rpm:.2} rpm, {:+.2} % from nominal",
                    100.0 * deviation
                ),
                min_rpm: None,
                max_rpm: None,
                speed_curve: None,
            };
        }
        if best_seen.is_none_or(|(_, p)| fit.best_prominence > p) {
            best_seen = Some((name, fit.best_prominence));
        }
    }
    match best_seen {
        Some((name, prominence)) => {
            let mut s = ShaftSpeed::nominal(
                nominal_rpm,
                format!(
                    "speed not refined: no shaft line within 3 % of {nominal_hz:.3} Hz stands {min_prominence}x above its \
                     floor (best {prominence:.1}x in the {name})"
                ),
            );
            s.shaft_line_prominence = Some(prominence);
            s
        }
        None => ShaftSpeed::nominal(nominal_rpm, "speed not refined: the spectra do not reach 3 f_r with margin"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::planner::SpectrumPlanner;
    use crate::signal::spectrum::{SpectrumOptions, amplitude_spectrum};
    use crate::signal::synthetic::{Noise, add, sine};

    #[test]
    fn a_drifted_shaft_comb_is_found() {
        let fs = 4096.0;
        let n = 1 << 16;
        let true_hz = 29.93 * 1.018;
        let mut x = Noise::new(4).gaussian(n, 1.0);
        for h in 1..=3 {
            x = add(&x, &sine(n, fs, f64::from(h) * true_hz, 0.5 / f64::from(h), 0.3 * f64::from(h)));
        }
        let s = amplitude_spectrum(&x, fs, &SpectrumOptions::default(), &mut SpectrumPlanner::new()).unwrap();
        let speed = refine_shaft_speed(&[("amplitude spectrum", &s)], 29.93 * 60.0, 10.0);
        assert!(speed.refined, "{}", speed.note);
        assert!((speed.shaft_hz - true_hz).abs() < 0.002 * true_hz, "{} vs {true_hz}", speed.shaft_hz);
        assert_eq!(speed.refined_from.as_deref(), Some("amplitude spectrum"));
    }

    #[test]
    fn without_a_shaft_line_the_nominal_speed_is_kept() {
        let fs = 4096.0;
        let x = Noise::new(8).gaussian(1 << 15, 1.0);
        let s = amplitude_spectrum(&x, fs, &SpectrumOptions::default(), &mut SpectrumPlanner::new()).unwrap();
        let speed = refine_shaft_speed(&[("amplitude spectrum", &s)], 1800.0, 10.0);
        assert!(!speed.refined);
        assert_eq!(speed.used_rpm, 1800.0);
        assert!(speed.note.contains("not refined"), "{}", speed.note);
    }
}
