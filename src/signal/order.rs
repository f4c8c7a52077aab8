//! Computed order tracking (MODEL.md §9): a record resampled at constant shaft-angle steps, so that
//! lines proportional to the speed become fixed lines in orders of f_r whatever the speed does.
//!
//! The shaft angle comes from a speed table (integrated exactly: the speed is linear between
//! points) or from a tach's rising edges (timed to a fraction of a sample by linear interpolation
//! at the threshold, each edge 2 pi / pulses_per_rev further on). The record is low-passed before
//! it is resampled (anti-aliasing: at the slowest speed the new rate is lowest), then read at the
//! instants of equal angle by cubic interpolation.

use super::error::SignalError;
use super::planner::{SpectrumPlanner, fast_length};
use super::spectrum::median;
use serde::Serialize;
use std::f64::consts::TAU;

/// Slowest shaft speed order tracking accepts (rpm).
pub const MIN_ORDER_TRACKING_RPM: f64 = 1.0;
/// Most tach pulses per revolution accepted.
pub const MAX_TACH_PULSES_PER_REV: u32 = 65536;
/// Fewest tach edges accepted.
pub const MIN_TACH_EDGES: usize = 3;
/// A tach interval longer than this many times its neighbours' is a missing pulse.
pub const MISSING_PULSE_RATIO: f64 = 1.6;
/// A tach interval shorter than this fraction of its neighbours' is a spurious pulse.
pub const EXTRA_PULSE_RATIO: f64 = 0.6;
/// Points of the speed curve returned with an analysis.
pub const SPEED_CURVE_POINTS: usize = 200;
/// Fraction of the angular Nyquist order kept clean at the slowest speed.
const PASSBAND_FRACTION: f64 = 0.8;

/// The shaft angle against time: knots (t, Phi) with both increasing, linear between them.
#[derive(Debug, Clone, PartialEq)]
pub struct AngleCurve {
    times_s: Vec<f64>,
    angles_rad: Vec<f64>,
    /// Slowest and fastest speed over the record (rad/s), from the source (table or tach).
    speed_range: (f64, f64),
}

/// One point of a speed curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SpeedPoint {
    /// Time from the record's start (s).
    pub time_s: f64,
    /// Mean shaft speed over the interval around it (rpm).
    pub rpm: f64,
}

/// A record resampled at constant shaft-angle steps.
#[derive(Debug, Clone, PartialEq)]
pub struct AngleSignal {
    /// Samples, one every 1/`samples_per_rev` revolution.
    pub samples: Vec<f64>,
    /// Samples per revolution: the "sample rate" in orders.
    pub samples_per_rev: f64,
    /// Highest order free of aliasing over the whole record.
    pub clean_max_order: f64,
    /// The low-pass applied before resampling (Hz), `None` when none was needed.
    pub low_pass_hz: Option<f64>,
}

/// The threshold and edges found on a tach signal.
#[derive(Debug, Clone, PartialEq)]
pub struct TachEdges {
    /// Rising-edge instants (s from the record's start), to a fraction of a sample.
    pub times_s: Vec<f64>,
    /// The threshold the edges cross (signal unit, V for a 0-5 V tach).
    pub threshold: f64,
}

fn rpm(rad_per_s: f64) -> f64 {
    rad_per_s * 60.0 / TAU
}

/// Rising edges of a pulse train: the threshold halfway between its low and high levels (5th and
/// 95th percentiles, so a 0-5 V train crosses at 2.5 V whatever its duty cycle), armed again only
/// below 30 % of the swing (hysteresis against noise on the edges), each edge timed by linear
/// interpolation between the samples either side of the threshold.
pub fn tach_edges(samples: &[f64], sample_rate_hz: f64) -> Result<TachEdges, SignalError> {
    // Levels from a strided subsample: the percentiles of a pulse train need no more.
    let stride = (samples.len() / 65536).max(1);
    let mut sub: Vec<f64> = samples.iter().step_by(stride).copied().filter(|x| x.is_finite()).collect();
    if sub.len() < 2 {
        return Err(SignalError::TachTooFewEdges { edges: 0, min: MIN_TACH_EDGES });
    }
    let at = |sub: &mut Vec<f64>, q: f64| {
        let k = ((sub.len() - 1) as f64 * q).round() as usize;
        *sub.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let low = at(&mut sub, 0.05);
    let high = at(&mut sub, 0.95);
    let swing = high - low;
    // NaN-proof: a swing that is not clearly positive is flat.
    if swing.is_nan() || swing <= 1e-9 * high.abs().max(low.abs()).max(1e-12) {
        return Err(SignalError::TachFlat { swing });
    }
    let threshold = low + 0.5 * swing;
    let rearm = low + 0.3 * swing;
    let mut armed = samples.first().is_some_and(|&x| x < threshold);
    let mut times_s = Vec::new();
    for k in 1..samples.len() {
        let (a, b) = (samples[k - 1], samples[k]);
        if armed && a < threshold && b >= threshold {
            let fraction = (threshold - a) / (b - a);
            times_s.push(((k - 1) as f64 + fraction) / sample_rate_hz);
            armed = false;
        } else if !armed && b < rearm {
            armed = true;
        }
    }
    Ok(TachEdges { times_s, threshold })
}

impl AngleCurve {
    /// The angle of a speed table: points (t in s, speed in rpm), times strictly increasing,
    /// linear between them and held beyond the ends, over a record of `duration_s`.
    pub fn from_speed_table(points: &[(f64, f64)], duration_s: f64) -> Result<Self, SignalError> {
        if points.is_empty() {
            return Err(SignalError::SpeedTableInvalid { index: 0, reason: "the table is empty".into() });
        }
        for (i, &(t, r)) in points.iter().enumerate() {
            if !t.is_finite() || !r.is_finite() {
                return Err(SignalError::SpeedTableInvalid { index: i, reason: "not a finite number".into() });
            }
            if r < 0.0 {
                return Err(SignalError::SpeedTableInvalid { index: i, reason: format!("{r} rpm is negative") });
            }
            if i > 0 && t <= points[i - 1].0 {
                return Err(SignalError::SpeedTableInvalid {
                    index: i,
                    reason: format!("{t} s is not after the previous point's {} s", points[i - 1].0),
                });
            }
        }
        let speed = |t: f64| -> f64 {
            let k = points.partition_point(|p| p.0 <= t);
            let w = if k == 0 {
                points[0].1
            } else if k == points.len() {
                points[k - 1].1
            } else {
                let (a, b) = (points[k - 1], points[k]);
                a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
            };
            w * TAU / 60.0
        };
        // A grid fine enough for linear interpolation of the (piecewise quadratic) angle, with
        // the table's own points in it; each interval integrated exactly by the trapezoid rule.
        let grid = (duration_s * 2000.0).ceil().clamp(2.0, 1e6) as usize;
        let mut times: Vec<f64> = (0..=grid).map(|i| duration_s * i as f64 / grid as f64).collect();
        times.extend(points.iter().map(|p| p.0).filter(|&t| t > 0.0 && t < duration_s));
        times.sort_by(f64::total_cmp);
        times.dedup();
        let mut angles = Vec::with_capacity(times.len());
        let mut angle = 0.0;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut slowest_at = 0.0;
        for (i, &t) in times.iter().enumerate() {
            if i > 0 {
                angle += 0.5 * (speed(times[i - 1]) + speed(t)) * (t - times[i - 1]);
            }
            let w = speed(t);
            if w < lo {
                lo = w;
                slowest_at = t;
            }
            hi = hi.max(w);
            angles.push(angle);
        }
        if rpm(lo) < MIN_ORDER_TRACKING_RPM {
            return Err(SignalError::SpeedTooLow { rpm: rpm(lo), time_s: slowest_at, min_rpm: MIN_ORDER_TRACKING_RPM });
        }
        Ok(Self { times_s: times, angles_rad: angles, speed_range: (lo, hi) })
    }

    /// The angle of exact samples (t, Phi), both strictly increasing (e.g. a simulation's profile).
    pub fn from_samples(times_s: Vec<f64>, angles_rad: Vec<f64>) -> Result<Self, SignalError> {
        let rates: Vec<f64> =
            times_s.windows(2).zip(angles_rad.windows(2)).map(|(t, a)| (a[1] - a[0]) / (t[1] - t[0])).collect();
        let lo = rates.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = rates.iter().copied().fold(0.0, f64::max);
        if lo.is_nan() || rpm(lo) < MIN_ORDER_TRACKING_RPM {
            let at = rates.iter().position(|&r| r == lo).map_or(0.0, |i| times_s[i]);
            return Err(SignalError::SpeedTooLow { rpm: rpm(lo), time_s: at, min_rpm: MIN_ORDER_TRACKING_RPM });
        }
        Ok(Self { times_s, angles_rad, speed_range: (lo, hi) })
    }

    /// The angle of a tach signal: each rising edge 2 pi / `pulses_per_rev` after the previous.
    /// Refuses a train with a missing or spurious pulse (an interval outside 0.6-1.6 times the
    /// median of its eight neighbours), naming the edge.
    pub fn from_tach(tach: &[f64], sample_rate_hz: f64, pulses_per_rev: u32) -> Result<(Self, TachEdges), SignalError> {
        if pulses_per_rev == 0 || pulses_per_rev > MAX_TACH_PULSES_PER_REV {
            return Err(SignalError::OutOfRange {
                parameter: "tach_pulses_per_rev",
                value: f64::from(pulses_per_rev),
                min: 1.0,
                max: f64::from(MAX_TACH_PULSES_PER_REV),
                unit: "",
            });
        }
        let edges = tach_edges(tach, sample_rate_hz)?;
        let t = &edges.times_s;
        if t.len() < MIN_TACH_EDGES {
            return Err(SignalError::TachTooFewEdges { edges: t.len(), min: MIN_TACH_EDGES });
        }
        let intervals: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let mut window = Vec::with_capacity(9);
        for (i, &d) in intervals.iter().enumerate() {
            window.clear();
            let (a, b) = (i.saturating_sub(4), (i + 5).min(intervals.len()));
            window.extend(intervals[a..b].iter().enumerate().filter(|&(k, _)| a + k != i).map(|(_, &v)| v));
            let Some(expected) = median(&mut window) else { continue };
            let ratio = d / expected;
            if ratio > MISSING_PULSE_RATIO {
                return Err(SignalError::TachMissingPulse {
                    edge: i,
                    time_s: t[i],
                    interval_s: d,
                    expected_s: expected,
                });
            }
            if ratio < EXTRA_PULSE_RATIO {
                return Err(SignalError::TachExtraPulse { edge: i, time_s: t[i], interval_s: d, expected_s: expected });
            }
        }
        let step = TAU / f64::from(pulses_per_rev);
        let angles: Vec<f64> = (0..t.len()).map(|k| k as f64 * step).collect();
        // The speed range over one revolution's worth of edges (single intervals carry the
        // edges' timing noise).
        let span = (pulses_per_rev as usize).min(t.len() - 1).max(1);
        let rates: Vec<f64> = (0..t.len() - span).map(|k| span as f64 * step / (t[k + span] - t[k])).collect();
        let lo = rates.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = rates.iter().copied().fold(0.0, f64::max);
        if rpm(lo) < MIN_ORDER_TRACKING_RPM {
            return Err(SignalError::SpeedTooLow { rpm: rpm(lo), time_s: t[0], min_rpm: MIN_ORDER_TRACKING_RPM });
        }
        let curve = Self { times_s: t.clone(), angles_rad: angles, speed_range: (lo, hi) };
        Ok((curve, edges))
    }

    /// Slowest and fastest shaft speed (rpm).
    pub fn rpm_range(&self) -> (f64, f64) {
        (rpm(self.speed_range.0), rpm(self.speed_range.1))
    }

    /// The first and last instants the curve covers (s).
    pub fn time_span(&self) -> (f64, f64) {
        (self.times_s[0], self.times_s[self.times_s.len() - 1])
    }

    /// Mean speed over the curve (rpm).
    pub fn mean_rpm(&self) -> f64 {
        let (t0, t1) = self.time_span();
        rpm((self.angles_rad[self.angles_rad.len() - 1] - self.angles_rad[0]) / (t1 - t0))
    }

    /// The angle at time `t` (linear between knots, extrapolated at the end speeds).
    pub fn angle_at(&self, t: f64) -> f64 {
        let (ts, a) = (&self.times_s, &self.angles_rad);
        let k = ts.partition_point(|&x| x <= t).clamp(1, ts.len() - 1);
        a[k - 1] + (a[k] - a[k - 1]) * (t - ts[k - 1]) / (ts[k] - ts[k - 1])
    }

    /// The mean speed over `points` equal intervals of [start, end] (s): the curve returned with an analysis.
    pub fn speed_curve(&self, start_s: f64, end_s: f64, points: usize) -> Vec<SpeedPoint> {
        let (t0, t1) = self.time_span();
        let (a, b) = (start_s.max(t0), end_s.min(t1));
        if points == 0 || b <= a {
            return Vec::new();
        }
        let h = (b - a) / points as f64;
        (0..points)
            .map(|i| {
                let (l, r) = (a + i as f64 * h, a + (i + 1) as f64 * h);
                SpeedPoint { time_s: 0.5 * (l + r), rpm: rpm((self.angle_at(r) - self.angle_at(l)) / h) }
            })
            .collect()
    }

    /// Resamples `samples` (at `sample_rate_hz`, t = 0 at the first) at constant angle steps so
    /// that orders up to `max_order` are free of aliasing over the whole record: low-pass at
    /// 0.8 of the angular Nyquist order at the slowest speed, then cubic interpolation at the
    /// instants of equal angle within the part of the record the curve covers.
    pub fn resample(
        &self,
        samples: &[f64],
        sample_rate_hz: f64,
        max_order: f64,
        planner: &mut SpectrumPlanner,
    ) -> Result<AngleSignal, SignalError> {
        let (lo, hi) = (self.speed_range.0 / TAU, self.speed_range.1 / TAU);
        // The samples per revolution that keep max_order clean at the fastest speed after a
        // low-pass placed for the slowest.
        let samples_per_rev = (2.0 * max_order * hi / (PASSBAND_FRACTION * lo)).ceil().max(8.0);
        let samples_per_rev = fast_length(samples_per_rev as usize) as f64;
        let cutoff_hz = PASSBAND_FRACTION * 0.5 * samples_per_rev * lo;
        let nyquist_hz = 0.5 * sample_rate_hz;
        let n = samples.len();
        let filtered: Vec<f64>;
        let (source, low_pass_hz) = if cutoff_hz < nyquist_hz {
            let mut bins = planner.real_forward(samples, None);
            let first = ((cutoff_hz * n as f64 / sample_rate_hz).ceil() as usize).min(bins.len());
            bins[first..].fill(realfft::num_complex::Complex64::new(0.0, 0.0));
            filtered = planner.real_inverse(&mut bins, n);
            planner.recycle_complex(bins);
            (&filtered[..], Some(cutoff_hz))
        } else {
            (samples, None)
        };
        // The angles the record covers: from its first to its last sample, within the curve.
        let (c0, c1) = self.time_span();
        let t_start = c0.max(0.0);
        let t_end = c1.min((n - 1) as f64 / sample_rate_hz);
        if t_end <= t_start {
            return Err(SignalError::TachTooFewEdges { edges: self.times_s.len(), min: MIN_TACH_EDGES });
        }
        let (phi0, phi1) = (self.angle_at(t_start), self.angle_at(t_end));
        let step = TAU / samples_per_rev;
        let count = ((phi1 - phi0) / step).floor() as usize + 1;
        let mut out = Vec::with_capacity(count);
        let (ts, a) = (&self.times_s, &self.angles_rad);
        let mut k = ts.partition_point(|&x| x <= t_start).clamp(1, ts.len() - 1);
        for m in 0..count {
            let phi = phi0 + m as f64 * step;
            while k + 1 < a.len() && a[k] < phi {
                k += 1;
            }
            let t = ts[k - 1] + (ts[k] - ts[k - 1]) * (phi - a[k - 1]) / (a[k] - a[k - 1]);
            out.push(cubic(source, t * sample_rate_hz));
        }
        Ok(AngleSignal { samples: out, samples_per_rev, clean_max_order: cutoff_hz / hi, low_pass_hz })
    }
}

/// `x` at fractional index `position` by Catmull-Rom cubic interpolation (clamped at the ends).
#[inline]
fn cubic(x: &[f64], position: f64) -> f64 {
    let last = x.len() - 1;
    let position = position.clamp(0.0, last as f64);
    let i = (position.floor() as usize).min(last);
    let u = position - i as f64;
    let at = |j: isize| x[(i as isize + j).clamp(0, last as isize) as usize];
    let (p0, p1, p2, p3) = (at(-1), at(0), at(1), at(2));
    p1 + 0.5 * u * (p2 - p0 + u * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + u * (3.0 * (p1 - p2) + p3 - p0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 0/5 V tach of `p` pulses per revolution for the angle `phi(t)`.
    fn tach(n: usize, fs: f64, p: f64, phi: impl Fn(f64) -> f64) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let c = p * phi(i as f64 / fs) / TAU;
                if c - c.floor() < 0.5 { 5.0 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn tach_edges_are_timed_within_a_fraction_of_a_sample() {
        // A ramp 12 -> 28 Hz over 1 s at 200 kHz, 1024 pulses per revolution (the Ottawa set's encoder).
        let fs = 200_000.0;
        let phi = |t: f64| TAU * (12.0 * t + 8.0 * t * t);
        let x = tach(200_000, fs, 1024.0, phi);
        let (curve, edges) = AngleCurve::from_tach(&x, fs, 1024).unwrap();
        assert!((edges.threshold - 2.5).abs() < 1e-12);
        // Exactly the edges the angle passes (edge k at phi = 2 pi k / 1024, k >= 1).
        let expected = (1024.0 * phi(199_999.0 / fs) / TAU).floor() as usize;
        assert_eq!(edges.times_s.len(), expected);
        // Each edge within half a sample of the true crossing.
        for (k, &t) in edges.times_s.iter().enumerate().step_by(97) {
            let target = TAU * (k + 1) as f64 / 1024.0;
            let truth = (-12.0 + (144.0 + 32.0 * target / TAU).sqrt()) / 16.0;
            assert!((t - truth).abs() <= 0.5 / fs + 1e-12, "edge {k}: {t} vs {truth}");
        }
        let (lo, hi) = curve.rpm_range();
        // The range is of one-revolution means: the first revolution lasts t1 with 12 t1 + 8 t1^2 = 1,
        // the last ends at 1 s (phi = 20 revolutions) and began at t2 with 12 t2 + 8 t2^2 = 19.
        let t1 = (-12.0 + (144.0f64 + 32.0).sqrt()) / 16.0;
        let t2 = (-12.0 + (144.0f64 + 32.0 * 19.0).sqrt()) / 16.0;
        assert!((lo - 60.0 / t1).abs() < 0.005 * lo, "{lo} vs {}", 60.0 / t1);
        assert!((hi - 60.0 / (1.0 - t2)).abs() < 0.005 * hi, "{hi} vs {}", 60.0 / (1.0 - t2));
        let mid = curve.speed_curve(0.45, 0.55, 1)[0];
        assert!((mid.rpm - 60.0 * (12.0 + 16.0 * 0.5)).abs() < 0.5, "{mid:?}");
    }

    #[test]
    fn a_missing_or_extra_pulse_is_refused_with_its_edge() {
        let fs = 50_000.0;
        let phi = |t: f64| TAU * 20.0 * t;
        let mut x = tach(50_000, fs, 60.0, phi);
        // Remove pulse 100 (its high half) and look for the error there.
        let period = fs / (20.0 * 60.0);
        let start = (100.0 * period).ceil() as usize;
        for v in &mut x[start - 2..start + (0.5 * period) as usize + 2] {
            *v = 0.0;
        }
        let e = AngleCurve::from_tach(&x, fs, 60).unwrap_err();
        let SignalError::TachMissingPulse { edge, interval_s, expected_s, .. } = e else { panic!("{e:?}") };
        assert_eq!(edge, 98);
        assert!((interval_s / expected_s - 2.0).abs() < 0.05);
        let mut y = tach(50_000, fs, 60.0, phi);
        // A glitch in the middle of a low half.
        let low = (200.5 * period + 0.25 * period) as usize;
        y[low] = 5.0;
        y[low + 1] = 5.0;
        assert!(matches!(AngleCurve::from_tach(&y, fs, 60), Err(SignalError::TachExtraPulse { .. })));
        assert!(matches!(AngleCurve::from_tach(&[1.0; 1000], fs, 1), Err(SignalError::TachFlat { .. })));
    }

    #[test]
    fn a_chirp_resampled_in_angle_is_one_order_line() {
        // x = cos(3.5 Phi(t)) under a 10 -> 20 Hz ramp: a single line at order 3.5 once resampled.
        let fs = 10_000.0;
        let n = 40_000;
        let points = [(0.0, 600.0), (4.0, 1200.0)];
        let curve = AngleCurve::from_speed_table(&points, (n - 1) as f64 / fs).unwrap();
        let phi = |t: f64| TAU * (10.0 * t + 1.25 * t * t);
        let x: Vec<f64> = (0..n).map(|i| (3.5 * phi(i as f64 / fs)).cos()).collect();
        let mut planner = SpectrumPlanner::new();
        let a = curve.resample(&x, fs, 10.0, &mut planner).unwrap();
        assert!(a.clean_max_order >= 10.0, "{}", a.clean_max_order);
        // Every resampled value is cos(3.5 * 2 pi m / P).
        let worst = a
            .samples
            .iter()
            .enumerate()
            .skip(50)
            .take(a.samples.len() - 100)
            .map(|(m, v)| (v - (3.5 * TAU * m as f64 / a.samples_per_rev).cos()).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2e-3, "worst {worst}");
        // A tone above the clean order at the slowest speed is removed, not folded back.
        let high: Vec<f64> = (0..n).map(|i| (0.45 * fs * TAU * i as f64 / fs).cos()).collect();
        let b = curve.resample(&high, fs, 10.0, &mut planner).unwrap();
        let rms = (b.samples.iter().map(|v| v * v).sum::<f64>() / b.samples.len() as f64).sqrt();
        assert!(rms < 1e-3, "{rms}");
    }

    #[test]
    fn speed_tables_are_checked() {
        assert!(matches!(
            AngleCurve::from_speed_table(&[(0.0, 100.0), (0.0, 200.0)], 1.0),
            Err(SignalError::SpeedTableInvalid { index: 1, .. })
        ));
        assert!(matches!(
            AngleCurve::from_speed_table(&[(0.0, -1.0)], 1.0),
            Err(SignalError::SpeedTableInvalid { index: 0, .. })
        ));
        assert!(matches!(
            AngleCurve::from_speed_table(&[(0.0, 100.0), (1.0, 0.0)], 2.0),
            Err(SignalError::SpeedTooLow { .. })
        ));
        let c = AngleCurve::from_speed_table(&[(0.0, 600.0)], 2.0).unwrap();
        assert!((c.angle_at(1.5) - 1.5 * TAU * 10.0).abs() < 1e-9);
        assert_eq!(c.rpm_range(), (600.0, 600.0));
    }
}
