//! Squared-envelope spectrum: band-pass and analytic signal in one step (keep the band's bins of
//! the record's DFT, doubled, shifted to baseband), squared magnitude, mean removed, windowed,
//! transformed.
//!
//! The band's complex envelope is evaluated on just enough points for |z|^2 not to alias (twice
//! the band's bins, or twice the frequency limit), which is what makes 2^20 samples cheap: the
//! inverse transform is as long as the band, not the record. The filter is ideal (brick-wall) and
//! circular over the record; the envelope's bin spacing stays sample rate / record length.

use super::error::SignalError;
use super::planner::{SpectrumPlanner, fast_length};
use super::spectrum::{Spectrum, bins_under, check_signal, one_sided_amplitude};
use super::window::Window;
use realfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

/// A frequency band (Hz), both edges included.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Band {
    /// Lower edge (Hz).
    pub low_hz: f64,
    /// Upper edge (Hz).
    pub high_hz: f64,
}

impl Band {
    /// The band from `low_hz` to `high_hz`.
    pub fn new(low_hz: f64, high_hz: f64) -> Self {
        Self { low_hz, high_hz }
    }

    /// high - low (Hz).
    pub fn width_hz(&self) -> f64 {
        self.high_hz - self.low_hz
    }

    /// Checks the band against a record of `samples` at `sample_rate_hz`: never clamped.
    pub fn validate(&self, sample_rate_hz: f64, samples: usize) -> Result<(), SignalError> {
        let (low_hz, high_hz) = (self.low_hz, self.high_hz);
        if !low_hz.is_finite() {
            return Err(SignalError::NotFinite { parameter: "band_low_hz", value: low_hz });
        }
        if !high_hz.is_finite() {
            return Err(SignalError::NotFinite { parameter: "band_high_hz", value: high_hz });
        }
        if low_hz < 0.0 {
            return Err(SignalError::BandNegative { low_hz });
        }
        if low_hz >= high_hz {
            return Err(SignalError::BandInverted { low_hz, high_hz });
        }
        let nyquist_hz = 0.5 * sample_rate_hz;
        if high_hz > nyquist_hz * (1.0 + 1e-12) {
            return Err(SignalError::BandAboveNyquist { high_hz, nyquist_hz });
        }
        let resolution_hz = sample_rate_hz / samples.max(1) as f64;
        if high_hz - low_hz < resolution_hz {
            return Err(SignalError::BandNarrowerThanResolution {
                low_hz,
                high_hz,
                width_hz: high_hz - low_hz,
                resolution_hz,
            });
        }
        Ok(())
    }

    /// The DFT bins `first..first + count` of an `n`-point record the band covers.
    pub(crate) fn bins(&self, resolution_hz: f64, n: usize) -> (usize, usize) {
        let last_bin = n / 2;
        let first = ((self.low_hz / resolution_hz - 1e-9).ceil().max(0.0) as usize).min(last_bin);
        let last = ((self.high_hz / resolution_hz + 1e-9).floor().max(0.0) as usize).min(last_bin);
        (first, (last + 1).saturating_sub(first))
    }
}

/// A squared-envelope spectrum with the band it was computed in.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeSpectrum {
    /// The spectrum of |z|^2, in (signal unit)^2; a carrier `a (1 + m cos)` reads `2 m a^2` at the
    /// modulation frequency.
    pub spectrum: Spectrum,
    /// The band actually used.
    pub band: Band,
    /// Mean of the squared envelope (the line removed at 0 Hz): twice the band's power.
    pub mean_squared_envelope: f64,
    /// Window applied to the squared envelope.
    pub window: Window,
}

/// Minimum record length for an envelope spectrum (samples).
pub const MIN_ENVELOPE_SAMPLES: usize = 16;

/// The squared-envelope spectrum of `samples` in `band`, windowed by `window`, up to `max_hz`
/// (default: the band's width, above which |z|^2 has no content).
pub fn squared_envelope_spectrum(
    samples: &[f64],
    sample_rate_hz: f64,
    band: Band,
    window: Window,
    max_hz: Option<f64>,
    planner: &mut SpectrumPlanner,
) -> Result<EnvelopeSpectrum, SignalError> {
    check_signal(samples, sample_rate_hz, MIN_ENVELOPE_SAMPLES)?;
    band.validate(sample_rate_hz, samples.len())?;
    let bins = planner.real_forward(samples, None);
    let result = envelope_spectrum_from_bins(&bins, samples.len(), sample_rate_hz, band, window, max_hz, planner);
    planner.recycle_complex(bins);
    result
}

/// As [`squared_envelope_spectrum`], from the record's unwindowed one-sided DFT (`n` samples),
/// so one forward transform can serve the kurtogram and the envelope. The band must be valid.
pub(crate) fn envelope_spectrum_from_bins(
    bins: &[Complex64],
    n: usize,
    sample_rate_hz: f64,
    band: Band,
    window: Window,
    max_hz: Option<f64>,
    planner: &mut SpectrumPlanner,
) -> Result<EnvelopeSpectrum, SignalError> {
    let resolution_hz = sample_rate_hz / n as f64;
    let nyquist_hz = 0.5 * sample_rate_hz;
    let (first, count) = band.bins(resolution_hz, n);
    let limit = max_hz.or(Some(band.width_hz().max(resolution_hz).min(nyquist_hz)));
    let keep = bins_under(limit, resolution_hz, nyquist_hz, n / 2 + 1)?;
    let points = fast_length((2 * count).max(2 * keep).max(2));
    let z = complex_envelope(bins, n, first, count, points, planner);
    let mut squared = planner.take_real(0);
    squared.extend(z.iter().map(|v| v.norm_sqr()));
    planner.recycle_complex(z);
    let mean_squared_envelope = squared.iter().sum::<f64>() / points as f64;
    let w = planner.window(window, points);
    let window_sum: f64 = w.iter().sum();
    for (s, w) in squared.iter_mut().zip(w.iter()) {
        *s = (*s - mean_squared_envelope) * w;
    }
    let transformed = planner.real_forward(&squared, None);
    planner.recycle_real(squared);
    let keep = keep.min(transformed.len());
    let amplitudes = (0..keep).map(|k| one_sided_amplitude(transformed[k], k, points, window_sum)).collect();
    planner.recycle_complex(transformed);
    Ok(EnvelopeSpectrum { spectrum: Spectrum { resolution_hz, amplitudes }, band, mean_squared_envelope, window })
}

/// The analytic signal of the band `first..first + count` of an `n`-point record, shifted to
/// baseband and evaluated at `points` instants spread over the record; |z| is the band's envelope.
pub(crate) fn complex_envelope(
    bins: &[Complex64],
    n: usize,
    first: usize,
    count: usize,
    points: usize,
    planner: &mut SpectrumPlanner,
) -> Vec<Complex64> {
    let mut z = planner.take_complex_for_output(points);
    z[count.min(points)..].fill(Complex64::new(0.0, 0.0));
    let scale = 1.0 / n as f64;
    for (j, slot) in z.iter_mut().enumerate().take(count.min(points)) {
        let k = first + j;
        // The analytic signal doubles positive frequencies; 0 Hz and Nyquist have no mirror.
        let edge = k == 0 || (n.is_multiple_of(2) && k == n / 2);
        let weight = if edge { scale } else { 2.0 * scale };
        *slot = bins[k] * weight;
    }
    planner.complex_inverse(&mut z);
    z
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::synthetic::{Noise, add, amplitude_modulated, sine};

    #[test]
    fn the_envelope_of_an_am_carrier_recovers_the_modulation() {
        let fs = 10_000.0;
        let n = 20_000; // 0.5 Hz bins
        let (a, m) = (2.0, 0.4);
        let x = amplitude_modulated(n, fs, 2500.0, 37.0, m, a);
        let mut p = SpectrumPlanner::new();
        for window in [Window::Hann, Window::FlatTop, Window::Rectangular] {
            let e = squared_envelope_spectrum(&x, fs, Band::new(2000.0, 3000.0), window, Some(200.0), &mut p).unwrap();
            let line = e.spectrum.peak_in(5.0, 200.0).unwrap();
            assert!((line.frequency_hz - 37.0).abs() < 1e-6, "{window:?}: {}", line.frequency_hz);
            // |z|^2 = a^2 (1 + m cos)^2: 2 m a^2 at f_m, m^2 a^2 / 2 at 2 f_m, mean a^2 (1 + m^2/2)
            assert!((line.amplitude - 2.0 * m * a * a).abs() < 1e-9, "{window:?}: {}", line.amplitude);
            let second = e.spectrum.amplitude_near(74.0, 0.1).unwrap();
            assert!((second - 0.5 * m * m * a * a).abs() < 1e-9, "{second}");
            assert!((e.mean_squared_envelope - a * a * (1.0 + 0.5 * m * m)).abs() < 1e-9);
            assert!((e.spectrum.max_hz() - 200.0).abs() < 1e-9);
        }
    }

    #[test]
    fn the_band_isolates_one_carrier_and_rejects_another() {
        let fs = 8192.0;
        let n = 8192;
        let inside = amplitude_modulated(n, fs, 3000.0, 50.0, 0.5, 1.0);
        let outside = amplitude_modulated(n, fs, 1000.0, 120.0, 0.9, 3.0);
        let x = add(&inside, &outside);
        let e = squared_envelope_spectrum(
            &x,
            fs,
            Band::new(2500.0, 3500.0),
            Window::Hann,
            None,
            &mut SpectrumPlanner::new(),
        )
        .unwrap();
        assert!((e.spectrum.amplitude_near(50.0, 0.5).unwrap() - 1.0).abs() < 1e-9);
        assert!(e.spectrum.amplitude_near(120.0, 2.0).unwrap() < 1e-9);
        // Default limit: the band's width
        assert!((e.spectrum.max_hz() - 1000.0).abs() < 1.0);
    }

    #[test]
    fn a_noise_floor_is_flat_and_the_whole_band_works() {
        let fs = 1000.0;
        let n = 4096;
        let x = add(&Noise::new(5).gaussian(n, 1.0), &sine(n, fs, 100.0, 0.1, 0.0));
        let e = squared_envelope_spectrum(
            &x,
            fs,
            Band::new(0.0, 500.0),
            Window::Hann,
            Some(500.0),
            &mut SpectrumPlanner::new(),
        )
        .unwrap();
        // Whole band: |z|^2 is the squared envelope of the full signal; its mean is twice the power
        let power = x.iter().map(|v| v * v).sum::<f64>() / n as f64;
        assert!(
            (e.mean_squared_envelope - 2.0 * power).abs() < 0.01 * power,
            "{} vs {}",
            e.mean_squared_envelope,
            power
        );
        assert!(e.spectrum.amplitudes.iter().all(|a| a.is_finite()));
    }

    #[test]
    fn invalid_bands_are_errors_never_clamped() {
        let x = sine(1000, 1000.0, 100.0, 1.0, 0.0);
        let mut p = SpectrumPlanner::new();
        let mut run = |lo, hi| squared_envelope_spectrum(&x, 1000.0, Band::new(lo, hi), Window::Hann, None, &mut p);
        assert_eq!(run(300.0, 200.0).unwrap_err(), SignalError::BandInverted { low_hz: 300.0, high_hz: 200.0 });
        assert_eq!(run(200.0, 200.0).unwrap_err().parameter(), "band_low_hz");
        let e = run(100.0, 600.0).unwrap_err();
        assert_eq!(e, SignalError::BandAboveNyquist { high_hz: 600.0, nyquist_hz: 500.0 });
        assert_eq!(e.parameter(), "band_high_hz");
        let e = run(100.0, 100.5).unwrap_err();
        assert!(
            matches!(e, SignalError::BandNarrowerThanResolution { resolution_hz, .. } if resolution_hz == 1.0),
            "{e}"
        );
        assert_eq!(run(-1.0, 100.0).unwrap_err(), SignalError::BandNegative { low_hz: -1.0 });
        assert_eq!(run(f64::NAN, 100.0).unwrap_err().parameter(), "band_low_hz");
        assert!(run(100.0, 500.0).is_ok());
    }
}
