//! Variable shaft speed (MODEL.md §9): the speed f_r(t) of a profile and its exact integral, the
//! shaft angle Phi_s(t) that replaces every `omega t` of §1-5.
//!
//! Profiles are given on output time t_o = t - settle; during settling the speed holds its value
//! at t_o = 0, so the static start is solved at that speed. A ramp is a two-point table. The
//! angle is exact for every profile: the trapezoid rule is exact on a piecewise-linear speed, and
//! the sine's integral is closed form.

use std::f64::consts::TAU;

/// A shaft-speed profile in SI units (rad/s) on output time.
#[derive(Debug, Clone, PartialEq)]
pub enum SpeedProfile {
    /// Linear between knots (t_o in s, omega_s in rad/s), constant before the first and after the
    /// last; times strictly increasing. A ramp is two knots.
    Table {
        /// The knots.
        knots: Vec<(f64, f64)>,
    },
    /// omega_m + omega_v sin(2 pi f_w t_o).
    Sine {
        /// Mean speed omega_m (rad/s).
        mean_rad_per_s: f64,
        /// Amplitude omega_v (rad/s), below the mean.
        amplitude_rad_per_s: f64,
        /// Frequency of the wander f_w (Hz).
        frequency_hz: f64,
    },
}

/// The speed, its rate of change and the angle at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedSample {
    /// Shaft angle Phi_s since t = 0, the start of settling (rad).
    pub angle_rad: f64,
    /// omega_s (rad/s).
    pub rate_rad_per_s: f64,
    /// d omega_s / dt (rad/s^2).
    pub acceleration_rad_per_s2: f64,
}

/// A profile anchored on the solver's time axis (t = 0 at the start of settling).
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedSchedule {
    profile: SpeedProfile,
    settle_s: f64,
    /// Angle accumulated over output time at each knot (Table only).
    knot_angles: Vec<f64>,
    /// The segment the last lookup fell in: time mostly moves forward by one step.
    cursor: usize,
}

impl SpeedProfile {
    /// A ramp from `from` to `to` (rad/s) between `start_s` and `end_s` of output time.
    pub fn ramp(from_rad_per_s: f64, to_rad_per_s: f64, start_s: f64, end_s: f64) -> Self {
        SpeedProfile::Table { knots: vec![(start_s, from_rad_per_s), (end_s, to_rad_per_s)] }
    }

    /// omega_s at output time `t_o` (clamped to the profile's value at 0 before it).
    pub fn rate_at(&self, t_o: f64) -> f64 {
        let t_o = t_o.max(0.0);
        match self {
            SpeedProfile::Table { knots } => table_rate(knots, t_o),
            SpeedProfile::Sine { mean_rad_per_s, amplitude_rad_per_s, frequency_hz } => {
                mean_rad_per_s + amplitude_rad_per_s * (TAU * frequency_hz * t_o).sin()
            }
        }
    }

    /// The smallest and largest omega_s over output time [0, duration_s] (rad/s).
    pub fn range_over(&self, duration_s: f64) -> (f64, f64) {
        match self {
            SpeedProfile::Table { knots } => {
                let mut values = vec![self.rate_at(0.0), self.rate_at(duration_s)];
                values.extend(knots.iter().filter(|(t, _)| (0.0..=duration_s).contains(t)).map(|k| k.1));
                values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
            }
            SpeedProfile::Sine { mean_rad_per_s, amplitude_rad_per_s, frequency_hz } => {
                // A full period reached gives both extremes; otherwise sample finely.
                if duration_s * frequency_hz >= 1.0 {
                    (mean_rad_per_s - amplitude_rad_per_s, mean_rad_per_s + amplitude_rad_per_s)
                } else {
                    let n = 4096;
                    (0..=n)
                        .map(|i| self.rate_at(duration_s * i as f64 / n as f64))
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
                }
            }
        }
    }

    /// The largest |d omega_s / dt| of the profile (rad/s^2).
    pub fn max_acceleration(&self) -> f64 {
        match self {
            SpeedProfile::Table { knots } => {
                knots.windows(2).map(|w| ((w[1].1 - w[0].1) / (w[1].0 - w[0].0)).abs()).fold(0.0, f64::max)
            }
            SpeedProfile::Sine { amplitude_rad_per_s, frequency_hz, .. } => {
                amplitude_rad_per_s.abs() * TAU * frequency_hz.abs()
            }
        }
    }
}

/// omega_s of a table at `t_o` >= 0.
fn table_rate(knots: &[(f64, f64)], t_o: f64) -> f64 {
    let Some(&(t0, w0)) = knots.first() else { return 0.0 };
    if t_o <= t0 {
        return w0;
    }
    let (t_last, w_last) = knots[knots.len() - 1];
    if t_o >= t_last {
        return w_last;
    }
    let k = knots.partition_point(|&(t, _)| t <= t_o) - 1;
    let (ta, wa) = knots[k];
    let (tb, wb) = knots[k + 1];
    wa + (wb - wa) * (t_o - ta) / (tb - ta)
}

impl SpeedSchedule {
    /// The profile with settling of `settle_s` before output time 0.
    pub fn new(profile: SpeedProfile, settle_s: f64) -> Self {
        let knot_angles = match &profile {
            SpeedProfile::Table { knots } => {
                // Angle over output time from t_o = 0 to each knot (negative knot times are
                // handled by the clamp: before 0 the speed is that at 0).
                knots.iter().map(|&(t, _)| table_angle_from_zero(knots, t)).collect()
            }
            SpeedProfile::Sine { .. } => Vec::new(),
        };
        Self { profile, settle_s, knot_angles, cursor: 0 }
    }

    /// The profile.
    pub fn profile(&self) -> &SpeedProfile {
        &self.profile
    }

    /// omega_s at t = 0 (rad/s): the static start's speed.
    pub fn initial_rate(&self) -> f64 {
        self.profile.rate_at(0.0)
    }

    /// The angle over output time [0, t_o] (rad), t_o >= 0.
    pub fn output_angle(&mut self, t_o: f64) -> f64 {
        let t_o = t_o.max(0.0);
        match &self.profile {
            SpeedProfile::Sine { mean_rad_per_s, amplitude_rad_per_s, frequency_hz } => {
                let w = TAU * frequency_hz;
                mean_rad_per_s * t_o + amplitude_rad_per_s * (1.0 - (w * t_o).cos()) / w
            }
            SpeedProfile::Table { knots } => {
                let (t0, w0) = knots[0];
                if t_o <= t0 {
                    return w0 * t_o;
                }
                let last = knots.len() - 1;
                if t_o >= knots[last].0 {
                    return self.knot_angles[last] + knots[last].1 * (t_o - knots[last].0);
                }
                // The segment [k, k+1] containing t_o, from the last one.
                let mut k = self.cursor.min(last - 1);
                while k > 0 && knots[k].0 > t_o {
                    k -= 1;
                }
                while k + 1 < last && knots[k + 1].0 <= t_o {
                    k += 1;
                }
                self.cursor = k;
                let (ta, wa) = knots[k];
                let (tb, wb) = knots[k + 1];
                let tau = t_o - ta;
                self.knot_angles[k] + wa * tau + 0.5 * (wb - wa) / (tb - ta) * tau * tau
            }
        }
    }

    /// Speed, acceleration and angle Phi_s at solver time `t` (from the start of settling).
    pub fn at(&mut self, t: f64) -> SpeedSample {
        let t_o = t - self.settle_s;
        if t_o <= 0.0 {
            let rate = self.initial_rate();
            return SpeedSample { angle_rad: rate * t, rate_rad_per_s: rate, acceleration_rad_per_s2: 0.0 };
        }
        let angle_rad = self.initial_rate() * self.settle_s + self.output_angle(t_o);
        let (rate_rad_per_s, acceleration_rad_per_s2) = match &self.profile {
            SpeedProfile::Sine { mean_rad_per_s, amplitude_rad_per_s, frequency_hz } => {
                let w = TAU * frequency_hz;
                let (s, c) = (w * t_o).sin_cos();
                (mean_rad_per_s + amplitude_rad_per_s * s, amplitude_rad_per_s * w * c)
            }
            SpeedProfile::Table { knots } => {
                let rate = table_rate(knots, t_o);
                let last = knots.len() - 1;
                let slope = if t_o <= knots[0].0 || t_o >= knots[last].0 {
                    0.0
                } else {
                    let k = knots.partition_point(|&(t, _)| t <= t_o) - 1;
                    (knots[k + 1].1 - knots[k].1) / (knots[k + 1].0 - knots[k].0)
                };
                (rate, slope)
            }
        };
        SpeedSample { angle_rad, rate_rad_per_s, acceleration_rad_per_s2 }
    }
}

/// The angle of a table over output time [0, t] for t >= 0, by the trapezoid rule segment by
/// segment (exact on a piecewise-linear speed). Knots before 0 count only from 0.
fn table_angle_from_zero(knots: &[(f64, f64)], t: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    // Breakpoints inside (0, t), then trapezoids between consecutive breakpoints.
    let mut points = vec![0.0];
    points.extend(knots.iter().map(|k| k.0).filter(|&k| k > 0.0 && k < t));
    points.push(t);
    points.windows(2).map(|w| 0.5 * (table_rate(knots, w[0]) + table_rate(knots, w[1])) * (w[1] - w[0])).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The angle by brute-force midpoint integration of the speed.
    fn integrate(profile: &SpeedProfile, settle: f64, t: f64) -> f64 {
        let n = 2_000_000;
        let h = t / n as f64;
        (0..n).map(|i| profile.rate_at((i as f64 + 0.5) * h - settle) * h).sum()
    }

    #[test]
    fn angles_are_the_integral_of_the_speed() {
        let ramp = SpeedProfile::ramp(125.66, 251.33, 0.5, 4.5);
        let sine = SpeedProfile::Sine { mean_rad_per_s: 200.0, amplitude_rad_per_s: 40.0, frequency_hz: 0.7 };
        let table = SpeedProfile::Table { knots: vec![(-1.0, 100.0), (0.2, 150.0), (1.0, 90.0), (1.5, 300.0)] };
        for profile in [ramp, sine, table] {
            let mut s = SpeedSchedule::new(profile.clone(), 0.05);
            for &t in &[0.01, 0.05, 0.3, 0.9, 1.7, 2.4, 5.0] {
                let exact = integrate(&profile, 0.05, t);
                let got = s.at(t).angle_rad;
                assert!((got - exact).abs() < 1e-7 * exact.max(1.0), "{profile:?} t {t}: {got} vs {exact}");
            }
            // Backwards in time too (Newton and restarts revisit earlier instants).
            let a = s.at(0.3).angle_rad;
            assert!((a - integrate(&profile, 0.05, 0.3)).abs() < 1e-7 * a);
        }
    }

    #[test]
    fn speed_and_acceleration_follow_the_profile() {
        let mut s = SpeedSchedule::new(SpeedProfile::ramp(100.0, 200.0, 0.0, 4.0), 0.05);
        assert_eq!(s.at(0.0).rate_rad_per_s, 100.0);
        assert_eq!(s.at(0.02).acceleration_rad_per_s2, 0.0);
        let mid = s.at(2.05);
        assert!((mid.rate_rad_per_s - 150.0).abs() < 1e-9);
        assert!((mid.acceleration_rad_per_s2 - 25.0).abs() < 1e-12);
        assert_eq!(s.at(5.0).rate_rad_per_s, 200.0);
        assert_eq!(s.at(5.0).acceleration_rad_per_s2, 0.0);
        let p = SpeedProfile::Sine { mean_rad_per_s: 200.0, amplitude_rad_per_s: 40.0, frequency_hz: 0.5 };
        assert_eq!(p.range_over(3.0), (160.0, 240.0));
        assert!((p.max_acceleration() - 40.0 * TAU * 0.5).abs() < 1e-12);
        let (lo, hi) = SpeedProfile::ramp(100.0, 200.0, 0.0, 4.0).range_over(1.0);
        assert_eq!(lo, 100.0);
        assert!((hi - 125.0).abs() < 1e-12);
    }
}
