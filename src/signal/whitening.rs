//! Cepstrum pre-whitening (CPW): every bin of the record's DFT divided by its magnitude, which is
//! the real cepstrum set to zero except at quefrency 0 (Randall & Antoni, MSSP 25, 2011, 485-520;
//! Borghesani, Pennacchi, Randall, Sawalhi, Ricci, MSSP 36, 2013, 370-384). It removes at once the
//! discrete lines (shaft and its harmonics, mains, gear meshes: every rahmonic family) and the
//! transfer path's resonances, leaving the impulsive part of the signal spread evenly over the
//! band; the squared envelope of the whitened signal then shows the fault's repetition rate
//! without a band having to be chosen (Smith & Randall, MSSP 64-65, 2015, 100-131).

use realfft::num_complex::Complex64;

/// Whitens the one-sided DFT `bins` of an `n`-sample real record in place: unit magnitude in every
/// bin, phase kept, DC and empty bins zero, then scaled so that the whitened record keeps the
/// original's power without its mean (Parseval), so amplitudes stay in the signal's unit.
pub fn cepstrum_prewhiten(bins: &mut [Complex64], n: usize) {
    // Parseval weights of the one-sided DFT: DC and (for even n) Nyquist once, the others twice.
    let weight = |k: usize| if k == 0 || (n.is_multiple_of(2) && k == n / 2) { 1.0 } else { 2.0 };
    let mut power_before = 0.0;
    let mut power_after = 0.0;
    for (k, b) in bins.iter_mut().enumerate() {
        let magnitude = b.norm();
        if k == 0 || !magnitude.is_normal() {
            *b = Complex64::new(0.0, 0.0);
            continue;
        }
        power_before += weight(k) * magnitude * magnitude;
        power_after += weight(k);
        *b /= magnitude;
    }
    if power_after > 0.0 {
        let scale = (power_before / power_after).sqrt();
        bins.iter_mut().for_each(|b| *b *= scale);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signal::SpectrumPlanner;
    use crate::signal::synthetic::{ImpulseTrain, Noise, add, sine};

    fn rms(x: &[f64]) -> f64 {
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64).sqrt()
    }

    #[test]
    fn whitening_flattens_the_spectrum_and_keeps_the_power() {
        let (fs, n) = (12_000.0, 1 << 14);
        let x: Vec<f64> =
            add(&sine(n, fs, 500.0, 10.0, 0.0), &Noise::new(2).gaussian(n, 0.1)).iter().map(|v| v + 3.0).collect();
        let mut planner = SpectrumPlanner::new();
        let mut bins = planner.real_forward(&x, None);
        cepstrum_prewhiten(&mut bins, n);
        assert_eq!(bins[0], Complex64::new(0.0, 0.0));
        let first = bins[1].norm();
        assert!(bins[1..].iter().all(|b| (b.norm() - first).abs() < 1e-9 * first));
        let y = planner.real_inverse(&mut bins, n);
        assert!((rms(&y) / rms(&x) - 1.0).abs() < 1e-9, "{} vs {}", rms(&y), rms(&x));
    }

    #[test]
    fn whitening_keeps_impacts_and_removes_a_strong_tone() {
        // A tone 30 dB above the impacts' ringing dominates the raw kurtosis; whitened, the
        // impacts stand out (kurtosis well above a Gaussian's 3).
        let (fs, n) = (12_000.0, 1 << 16);
        let mut train = ImpulseTrain::new(107.0, 3000.0, 0.05, 1.0);
        train.jitter = 0.01;
        let impacts = train.samples(n, fs);
        let x = add(&add(&impacts, &sine(n, fs, 60.0, 30.0, 0.0)), &Noise::new(4).gaussian(n, 0.05));
        let kurtosis = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let s2 = v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len() as f64;
            v.iter().map(|a| (a - m).powi(4)).sum::<f64>() / v.len() as f64 / (s2 * s2)
        };
        let mut planner = SpectrumPlanner::new();
        let mut bins = planner.real_forward(&x, None);
        cepstrum_prewhiten(&mut bins, n);
        let y = planner.real_inverse(&mut bins, n);
        assert!(kurtosis(&x) < 2.0, "{}", kurtosis(&x));
        assert!(kurtosis(&y) > 4.0, "{}", kurtosis(&y));
    }
}
