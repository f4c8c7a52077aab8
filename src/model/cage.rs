//! Ball angles imposed by the cage, with their cosines and sines kept by rotation.
//!
//! A time step advances every angle by a small increment, so instead of one `sin_cos` per ball
//! per step the stored (cos, sin) pairs are rotated by the increment (a short Taylor series is
//! exact to rounding for the increments of a step); every [`RESEED_INTERVAL`] updates, or after
//! a large jump, they are recomputed from the angles so that rounding cannot drift.

use std::f64::consts::TAU;

/// Updates between exact recomputations of the (cos, sin) pairs.
pub const RESEED_INTERVAL: u32 = 1024;
/// Increments above this (rad) are not rotated but recomputed.
const MAX_ROTATED_INCREMENT_RAD: f64 = 0.02;

/// cos and sin of a small angle by their Taylor series (error below 1e-21 for |h| <= 0.02).
///
/// Multiplies by reciprocal factorial ratios rather than dividing: this runs for every ball at
/// every step.
#[inline]
fn small_sin_cos(h: f64) -> (f64, f64) {
    const S3: f64 = 1.0 / 6.0;
    const S5: f64 = 1.0 / 20.0;
    const S7: f64 = 1.0 / 42.0;
    const C2: f64 = 0.5;
    const C4: f64 = 1.0 / 12.0;
    const C6: f64 = 1.0 / 30.0;
    const C8: f64 = 1.0 / 56.0;
    let h2 = h * h;
    let sin = h * (1.0 - h2 * S3 * (1.0 - h2 * S5 * (1.0 - h2 * S7)));
    let cos = 1.0 - h2 * C2 * (1.0 - h2 * C4 * (1.0 - h2 * C6 * (1.0 - h2 * C8)));
    (sin, cos)
}

/// A set of angles with their (cos, sin), advanced by rotation.
#[derive(Debug, Clone)]
pub struct RotatingAngles {
    /// The angles (rad).
    pub angle: Vec<f64>,
    /// Their cosines.
    pub cos: Vec<f64>,
    /// Their sines.
    pub sin: Vec<f64>,
    increment: Vec<f64>,
    updates_since_seed: u32,
    seeded: bool,
    /// The last common increment and its (sin, cos): a fixed step repeats it, and the series
    /// would otherwise sit on the path from one time step's state to the next.
    common_rotation: (f64, (f64, f64)),
}

impl RotatingAngles {
    /// `count` angles, all zero until the first [`set`](Self::set).
    pub fn new(count: usize) -> Self {
        Self {
            angle: vec![0.0; count],
            cos: vec![1.0; count],
            sin: vec![0.0; count],
            increment: vec![0.0; count],
            updates_since_seed: 0,
            seeded: false,
            common_rotation: (0.0, (0.0, 1.0)),
        }
    }

    /// Moves to new angles (`new_angle(j)` for each j), rotating the stored pairs when every
    /// increment is small and recomputing them otherwise.
    pub fn set(&mut self, mut new_angle: impl FnMut(usize) -> f64) {
        let n = self.angle.len();
        let (angle, increment) = (&mut self.angle[..n], &mut self.increment[..n]);
        let mut largest = 0.0f64;
        for j in 0..n {
            let a = new_angle(j);
            increment[j] = a - angle[j];
            angle[j] = a;
            largest = largest.max(increment[j].abs());
        }
        let rotate = self.seeded && self.updates_since_seed < RESEED_INTERVAL && largest <= MAX_ROTATED_INCREMENT_RAD;
        if !rotate {
            self.seed();
            return;
        }
        // Straight-line and branch-free: vectorises.
        let (cos, sin) = (&mut self.cos[..n], &mut self.sin[..n]);
        for j in 0..n {
            let (s, c) = small_sin_cos(increment[j]);
            let (c0, s0) = (cos[j], sin[j]);
            cos[j] = c0 * c - s0 * s;
            sin[j] = s0 * c + c0 * s;
        }
        self.updates_since_seed += 1;
    }

    /// Moves to new angles that all advanced by the same `increment` (rad) since the last
    /// update: one series for all of them, then a rotation each.
    pub fn set_common(&mut self, increment: f64, mut new_angle: impl FnMut(usize) -> f64) {
        let n = self.angle.len();
        for (j, a) in self.angle[..n].iter_mut().enumerate() {
            *a = new_angle(j);
        }
        let rotate =
            self.seeded && self.updates_since_seed < RESEED_INTERVAL && increment.abs() <= MAX_ROTATED_INCREMENT_RAD;
        if !rotate {
            self.seed();
            return;
        }
        let (s, c) = small_sin_cos(increment);
        let (cos, sin) = (&mut self.cos[..n], &mut self.sin[..n]);
        for j in 0..n {
            let (c0, s0) = (cos[j], sin[j]);
            cos[j] = c0 * c - s0 * s;
            sin[j] = s0 * c + c0 * s;
        }
        self.updates_since_seed += 1;
    }

    /// Moves to the angles `offset + base[j]` (one per stored angle), which all advanced by the
    /// same `increment` (rad): [`set_common`](Self::set_common) without a closure per angle, so
    /// that both loops vectorise.
    pub fn set_common_offset(&mut self, increment: f64, offset: f64, base: &[f64]) {
        let n = self.angle.len();
        for (a, b) in self.angle[..n].iter_mut().zip(&base[..n]) {
            *a = offset + b;
        }
        let rotate =
            self.seeded && self.updates_since_seed < RESEED_INTERVAL && increment.abs() <= MAX_ROTATED_INCREMENT_RAD;
        if !rotate {
            self.seed();
            return;
        }
        if increment != self.common_rotation.0 {
            self.common_rotation = (increment, small_sin_cos(increment));
        }
        let (s, c) = self.common_rotation.1;
        for (cos, sin) in self.cos[..n].iter_mut().zip(&mut self.sin[..n]) {
            let (c0, s0) = (*cos, *sin);
            *cos = c0 * c - s0 * s;
            *sin = s0 * c + c0 * s;
        }
        self.updates_since_seed += 1;
    }

    /// Recomputes every pair from its angle.
    fn seed(&mut self) {
        for j in 0..self.angle.len() {
            let (s, c) = self.angle[j].sin_cos();
            self.sin[j] = s;
            self.cos[j] = c;
        }
        self.updates_since_seed = 0;
        self.seeded = true;
    }
}

/// Ball angles alpha_j(t) = omega_c t + alpha_0 + 2 pi j/Z + s_j(t) and their rates.
#[derive(Debug, Clone)]
pub struct CageAngles {
    cage_rate: f64,
    base: Vec<f64>,
    /// Current angles with cos and sin.
    pub angles: RotatingAngles,
    /// alphadot_j (rad/s).
    pub rate: Vec<f64>,
    time: f64,
    /// The cage angle of the last variable-speed update (rad).
    cage_angle: f64,
}

impl CageAngles {
    /// `balls` balls evenly spaced from `cage_angle_rad`, turning at `cage_rate` (rad/s).
    pub fn new(balls: usize, cage_rate: f64, cage_angle_rad: f64) -> Self {
        let base = (0..balls).map(|j| cage_angle_rad + TAU * j as f64 / balls as f64).collect();
        Self {
            cage_rate,
            base,
            angles: RotatingAngles::new(balls),
            rate: vec![cage_rate; balls],
            time: 0.0,
            cage_angle: 0.0,
        }
    }

    /// The cage speed omega_c (rad/s).
    pub fn cage_rate(&self) -> f64 {
        self.cage_rate
    }

    /// The angle of ball `j` at time `t` without jitter (rad).
    pub fn nominal_angle(&self, j: usize, t: f64) -> f64 {
        self.cage_rate * t + self.base[j]
    }

    /// Moves to time `t`; `offsets` (angle and rate per ball) add the slip jitter.
    pub fn update(&mut self, t: f64, offsets: Option<(&[f64], &[f64])>) {
        let cage = self.cage_rate * t;
        let base = &self.base;
        match offsets {
            Some((offset, offset_rate)) => {
                self.angles.set(|j| cage + base[j] + offset[j]);
                let cage_rate = self.cage_rate;
                for (rate, offset) in self.rate.iter_mut().zip(offset_rate) {
                    *rate = cage_rate + offset;
                }
            }
            None => {
                // Without jitter every ball turns by omega_c (t - t_last): rotating all of them by
                // that one increment keeps the pairs on the exact angles to rounding.
                let increment = self.cage_rate * (t - self.time);
                self.angles.set_common_offset(increment, cage, base);
            }
        }
        self.time = t;
    }

    /// Moves to the cage angle `cage_angle` (rad, the integrated ((1 - g)/2) Phi_s of MODEL.md
    /// §9) turning at `cage_rate` (rad/s); `offsets` add the slip jitter.
    pub fn update_variable(&mut self, cage_angle: f64, cage_rate: f64, offsets: Option<(&[f64], &[f64])>) {
        let base = &self.base;
        match offsets {
            Some((offset, offset_rate)) => {
                self.angles.set(|j| cage_angle + base[j] + offset[j]);
                for (rate, offset) in self.rate.iter_mut().zip(offset_rate) {
                    *rate = cage_rate + offset;
                }
            }
            None => {
                let increment = cage_angle - self.cage_angle;
                self.angles.set_common_offset(increment, cage_angle, base);
                self.rate.fill(cage_rate);
            }
        }
        self.cage_angle = cage_angle;
    }
}

/// One rotating phase omega t + phase0 (the shaft: unbalance and inner-race defect).
#[derive(Debug, Clone)]
pub struct Phase {
    rate: f64,
    phase0: f64,
    angle: RotatingAngles,
}

impl Phase {
    /// A phase turning at `rate` (rad/s) from `phase0` (rad).
    pub fn new(rate: f64, phase0: f64) -> Self {
        Self { rate, phase0, angle: RotatingAngles::new(1) }
    }

    /// Moves to time `t`; returns (angle, cos, sin).
    pub fn update(&mut self, t: f64) -> (f64, f64, f64) {
        let a = self.rate * t + self.phase0;
        self.angle.set(|_| a);
        (self.angle.angle[0], self.angle.cos[0], self.angle.sin[0])
    }

    /// Moves to `angle` + phase0 for an integrated shaft angle `angle` (rad); returns (angle, cos, sin).
    pub fn update_angle(&mut self, angle: f64) -> (f64, f64, f64) {
        let a = angle + self.phase0;
        self.angle.set(|_| a);
        (self.angle.angle[0], self.angle.cos[0], self.angle.sin[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_sin_cos_is_exact_to_rounding() {
        for &h in &[1e-8, 8e-5, 1e-3, 0.02, -0.015] {
            let (s, c) = small_sin_cos(h);
            assert!((s - h.sin()).abs() < 2e-17, "{h}");
            assert!((c - h.cos()).abs() < 2e-16, "{h}");
        }
    }

    #[test]
    fn rotation_tracks_exact_angles_over_many_steps() {
        let omega_c = 84.75;
        let dt = 0.9765625e-6;
        let mut cage = CageAngles::new(8, omega_c, 0.0);
        let mut worst = 0.0f64;
        for n in 0..200_000u32 {
            let t = f64::from(n) * dt;
            cage.update(t, None);
            // Newton evaluates the same t again: nothing may move.
            cage.update(t, None);
            for j in 0..8 {
                let (s, c) = cage.nominal_angle(j, t).sin_cos();
                worst = worst.max((cage.angles.cos[j] - c).abs()).max((cage.angles.sin[j] - s).abs());
            }
        }
        assert!(worst < 1e-13, "drift {worst:e}");
    }

    #[test]
    fn large_jumps_are_recomputed() {
        let mut p = Phase::new(100.0, 0.3);
        p.update(0.0);
        let (a, c, s) = p.update(1.234);
        assert!((a - (123.4 + 0.3)).abs() < 1e-12);
        assert!((c - a.cos()).abs() < 1e-15 && (s - a.sin()).abs() < 1e-15);
    }
}
