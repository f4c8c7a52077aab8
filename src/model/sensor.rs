//! The measurement path of MODEL.md §10: the outer race's force into a linear housing, the
//! accelerometer's base-excited resonances, and the machine's background.
//!
//! One-way coupling: the bearing model (§2-9) is not touched; this path reads the force the
//! solver's last evaluation already gave ([`BearingSystem::housing_force_n`](super::BearingSystem::housing_force_n))
//! and never feeds back. Everything here is linear and time-invariant, so it is discretised
//! exactly at the solver's step: a first-order hold of the input (the force linear between two
//! steps) and the matrix exponential of the continuous system give the exact response to that
//! input, with no frequency error at all. The background is added after decimation
//! ([`Background`]), so only the structure's response goes through the anti-alias filter.

use super::error::ModelError;
use super::random::{Rng, streams};
use nalgebra::DMatrix;
use std::f64::consts::TAU;

/// The housing: a linear mass on a spring and damper in each of x and y (same in both).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HousingParams {
    /// m_p (kg).
    pub mass_kg: f64,
    /// f_p (Hz): k_p = m_p (2 pi f_p)^2.
    pub natural_hz: f64,
    /// zeta_p: c_p = 2 zeta_p m_p (2 pi f_p).
    pub damping_ratio: f64,
}

/// One base-excited resonance between the housing and the sensor's reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResonanceParams {
    /// f_k (Hz).
    pub natural_hz: f64,
    /// zeta_k.
    pub damping_ratio: f64,
    /// g_k: the share of the resonance in the reading (0: no effect; about g/(2 zeta) at f_k).
    pub gain: f64,
}

/// A named tone of the background (mains, gear mesh).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneParams {
    /// Frequency (Hz).
    pub hz: f64,
    /// RMS (m/s^2).
    pub rms_m_s2: f64,
}

/// Everything else the machine does, added to the reading after decimation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BackgroundParams {
    /// RMS of white noise n_w (m/s^2).
    pub noise_rms_m_s2: f64,
    /// Peak amplitudes A_h (m/s^2) of the shaft harmonics h = 1, 2, ... (MODEL.md §10's
    /// `A_h cos(h Phi_s + phase_h)`).
    pub shaft_harmonics_m_s2: Vec<f64>,
    /// Tones at fixed frequencies.
    pub tones: Vec<ToneParams>,
}

impl BackgroundParams {
    /// The background's RMS: the parts are uncorrelated (distinct frequencies, independent noise).
    pub fn rms_m_s2(&self) -> f64 {
        let harmonics: f64 = self.shaft_harmonics_m_s2.iter().map(|a| 0.5 * a * a).sum();
        let tones: f64 = self.tones.iter().map(|t| t.rms_m_s2 * t.rms_m_s2).sum();
        (self.noise_rms_m_s2 * self.noise_rms_m_s2 + harmonics + tones).sqrt()
    }
}

/// The whole measurement path (MODEL.md §10).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorParams {
    /// The accelerometer's axis phi_s (rad, as the load angle).
    pub direction_rad: f64,
    /// The housing.
    pub housing: HousingParams,
    /// 0 to [`MAX_RESONANCES`] resonances.
    pub resonances: Vec<ResonanceParams>,
    /// The background.
    pub background: BackgroundParams,
}

/// The `sensor` section's defaults: MODEL.md §10's values fitted once to the CWRU 12 kHz drive-end
/// records at 0 HP (docs/model.md §10 gives the fit), then held fixed.
pub mod defaults {
    /// m_p (kg).
    pub const HOUSING_MASS_KG: f64 = 5.6;
    /// f_p (Hz).
    pub const HOUSING_HZ: f64 = 1400.0;
    /// zeta_p.
    pub const HOUSING_DAMPING: f64 = 0.05;
    /// f_1 (Hz).
    pub const RESONANCE_HZ: f64 = 3400.0;
    /// zeta_1.
    pub const RESONANCE_DAMPING: f64 = 0.025;
    /// g_1.
    pub const RESONANCE_GAIN: f64 = 1.0;
    /// n_w (m/s^2).
    pub const NOISE_RMS_M_S2: f64 = 0.7;
    /// A_1 (m/s^2): 1x at 0.5 mg.
    pub const SHAFT_HARMONICS_M_S2: [f64; 1] = [0.005];
}

/// The most resonances a path has (MODEL.md §10 asks for one or two; four leave room).
pub const MAX_RESONANCES: usize = 4;

impl SensorParams {
    /// Refuses values that have no physical meaning (the request layer reports them with pointers first).
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |name: &'static str, value: f64, expected: &'static str| {
            Err(ModelError::InvalidParameter { name, value, expected })
        };
        let h = self.housing;
        if !(h.mass_kg > 0.0 && h.mass_kg.is_finite()) {
            return bad("sensor.housing.mass_kg", h.mass_kg, "positive");
        }
        if !(h.natural_hz > 0.0 && h.natural_hz.is_finite()) {
            return bad("sensor.housing.natural_hz", h.natural_hz, "positive");
        }
        if !(h.damping_ratio > 0.0 && h.damping_ratio.is_finite()) {
            return bad("sensor.housing.damping_ratio", h.damping_ratio, "positive");
        }
        if self.resonances.len() > MAX_RESONANCES {
            return bad("sensor.resonances", self.resonances.len() as f64, "at most 4 resonances");
        }
        for r in &self.resonances {
            if !(r.natural_hz > 0.0 && r.natural_hz.is_finite()) {
                return bad("sensor.resonances.natural_hz", r.natural_hz, "positive");
            }
            if !(r.damping_ratio > 0.0 && r.damping_ratio.is_finite()) {
                return bad("sensor.resonances.damping_ratio", r.damping_ratio, "positive");
            }
            if !r.gain.is_finite() {
                return bad("sensor.resonances.gain", r.gain, "finite");
            }
        }
        Ok(())
    }

    /// k_p / m_p and c_p / m_p.
    fn housing_rates(&self) -> (f64, f64) {
        let w = TAU * self.housing.natural_hz;
        (w * w, 2.0 * self.housing.damping_ratio * w)
    }

    /// The reading over the force along the sensor's axis, H(s) = a_sensor / F_u, at `hz`:
    /// the housing's s^2 / (m_p (s^2 + 2 zeta_p w_p s + w_p^2)) times 1 + sum_k g_k (H_k(s) - 1).
    pub fn transfer(&self, hz: f64) -> (f64, f64) {
        let s = Complex(0.0, TAU * hz);
        let (k_m, c_m) = self.housing_rates();
        let housing = (s * s) / ((s * s + s.scale(c_m) + Complex(k_m, 0.0)).scale(self.housing.mass_kg));
        let mut shape = Complex(1.0, 0.0);
        for r in &self.resonances {
            let w = TAU * r.natural_hz;
            let num = s.scale(2.0 * r.damping_ratio * w) + Complex(w * w, 0.0);
            let h = num / (s * s + num);
            shape = shape + (h - Complex(1.0, 0.0)).scale(r.gain);
        }
        let t = housing * shape;
        (t.0, t.1)
    }

    /// The housing alone, a_p / F at `hz` (the `accel_housing_*` channels).
    pub fn housing_transfer(&self, hz: f64) -> (f64, f64) {
        Self { resonances: Vec::new(), ..self.clone() }.transfer(hz)
    }
}

/// A complex number, for the closed-form transfer functions only.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Complex(f64, f64);

impl Complex {
    fn scale(self, k: f64) -> Self {
        Complex(self.0 * k, self.1 * k)
    }
}

impl std::ops::Add for Complex {
    type Output = Complex;
    fn add(self, o: Complex) -> Complex {
        Complex(self.0 + o.0, self.1 + o.1)
    }
}

impl std::ops::Sub for Complex {
    type Output = Complex;
    fn sub(self, o: Complex) -> Complex {
        Complex(self.0 - o.0, self.1 - o.1)
    }
}

impl std::ops::Mul for Complex {
    type Output = Complex;
    fn mul(self, o: Complex) -> Complex {
        Complex(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
}

impl std::ops::Div for Complex {
    type Output = Complex;
    fn div(self, o: Complex) -> Complex {
        let d = o.0 * o.0 + o.1 * o.1;
        Complex((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
}

/// A single-input, single-output linear system x' = A x + B u, y = C x + D u, discretised exactly
/// for an input linear between steps (first-order hold):
/// x+ = Phi x + Gamma_1 u + Gamma_2 (u+ - u) / dt, Phi = exp(A dt), Gamma_1 = int_0^dt exp(A s) ds B,
/// Gamma_2 = int_0^dt exp(A s) (dt - s) ds B, all three read off one exponential of the augmented
/// matrix [[A, B, 0], [0, 0, 1], [0, 0, 0]] dt.
#[derive(Debug, Clone, PartialEq)]
struct ExactLinear {
    n: usize,
    /// Phi, row-major.
    phi: Vec<f64>,
    gamma_hold: Vec<f64>,
    /// Gamma_2 / dt.
    gamma_ramp: Vec<f64>,
    c: Vec<f64>,
    d: f64,
    x: Vec<f64>,
    next: Vec<f64>,
    u: f64,
}

impl ExactLinear {
    fn new(a: &DMatrix<f64>, b: &[f64], c: Vec<f64>, d: f64, dt: f64) -> Self {
        let n = b.len();
        let mut m = DMatrix::<f64>::zeros(n + 2, n + 2);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = a[(i, j)] * dt;
            }
            m[(i, n)] = b[i] * dt;
        }
        m[(n, n + 1)] = dt;
        let e = m.exp();
        let phi = (0..n * n).map(|k| e[(k / n, k % n)]).collect();
        let gamma_hold = (0..n).map(|i| e[(i, n)]).collect();
        // e[(i, n + 1)] = int_0^dt exp(A s)(dt - s) ds B (the augmented block carries one dt).
        let gamma_ramp = (0..n).map(|i| e[(i, n + 1)] / dt).collect();
        Self { n, phi, gamma_hold, gamma_ramp, c, d, x: vec![0.0; n], next: vec![0.0; n], u: 0.0 }
    }

    /// Starts at rest (x = 0) with the input at `u`.
    fn start(&mut self, u: f64) {
        self.x.iter_mut().for_each(|x| *x = 0.0);
        self.u = u;
    }

    /// Advances one step to input `u` and returns the output there.
    #[inline]
    fn step(&mut self, u: f64) -> f64 {
        let n = self.n;
        let slope = u - self.u;
        for i in 0..n {
            let row = &self.phi[i * n..(i + 1) * n];
            let mut acc = self.gamma_hold[i] * self.u + self.gamma_ramp[i] * slope;
            for (p, x) in row.iter().zip(&self.x) {
                acc += p * x;
            }
            self.next[i] = acc;
        }
        std::mem::swap(&mut self.x, &mut self.next);
        self.u = u;
        self.output()
    }

    /// y = C x + D u at the current state.
    fn output(&self) -> f64 {
        self.c.iter().zip(&self.x).map(|(c, x)| c * x).sum::<f64>() + self.d * self.u
    }
}

/// The accelerations the path gives at one internal step (m/s^2).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Readings {
    /// The accelerometer's reading before the background.
    pub sensor: f64,
    /// The housing's acceleration along x (0 unless the path was built with the housing channels).
    pub housing_x: f64,
    /// The housing's acceleration along y (0 unless the path was built with the housing channels).
    pub housing_y: f64,
}

/// The housing and the sensor's resonances, stepped at the solver's step.
///
/// The housing is driven by F_h minus its static value, the force of the static state the run
/// starts from ([`start`](Self::start)): that is the deterministic, causal "settled mean" of
/// MODEL.md §10. The housing then starts at rest at its static deflection, so no start transient
/// is added; a difference between the static force and the dynamic mean only shifts the housing's
/// rest position and leaves every acceleration unchanged once the housing's own transient
/// (time constant 1/(zeta_p w_p), 2.3 ms for the CWRU defaults) has died in the settling time.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasurementPath {
    direction: [f64; 2],
    mean: [f64; 2],
    /// States (s w_p, sd, z_1 w_1, zd_1, ...): the housing along the sensor's axis, then each
    /// resonance; positions scaled by their own w so that every entry of A dt is of order w dt.
    sensor: ExactLinear,
    /// The housing along x and y, when its channels are wanted.
    housing: Option<[ExactLinear; 2]>,
}

impl MeasurementPath {
    /// The path at step `dt_s` (s); `with_housing` adds the two `accel_housing_*` outputs.
    pub fn new(params: &SensorParams, dt_s: f64, with_housing: bool) -> Result<Self, ModelError> {
        params.validate()?;
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return Err(ModelError::InvalidParameter { name: "time step", value: dt_s, expected: "positive" });
        }
        let m = params.housing.mass_kg;
        let wp = TAU * params.housing.natural_hz;
        let (k_m, c_m) = params.housing_rates();
        let n = 2 + 2 * params.resonances.len();
        let mut a = DMatrix::<f64>::zeros(n, n);
        let mut b = vec![0.0; n];
        // Housing, q = s wp, qd = sd: q' = wp sd, sd' = -wp q - c/m sd + F/m.
        a[(0, 1)] = wp;
        a[(1, 0)] = -k_m / wp;
        a[(1, 1)] = -c_m;
        b[1] = 1.0 / m;
        // a_p = -wp q - c/m sd + F/m: its row (and feed-through) drives every resonance.
        let ap_row = [-k_m / wp, -c_m];
        let ap_d = 1.0 / m;
        let total_gain: f64 = params.resonances.iter().map(|r| r.gain).sum();
        let mut c = vec![0.0; n];
        c[0] = (1.0 - total_gain) * ap_row[0];
        c[1] = (1.0 - total_gain) * ap_row[1];
        for (k, r) in params.resonances.iter().enumerate() {
            let (i, w) = (2 + 2 * k, TAU * r.natural_hz);
            let two_zw = 2.0 * r.damping_ratio * w;
            // p = z w, zd: p' = w zd, zd' = -w p - 2 zeta w zd - a_p.
            a[(i, i + 1)] = w;
            a[(i + 1, i)] = -w;
            a[(i + 1, i + 1)] = -two_zw;
            a[(i + 1, 0)] = -ap_row[0];
            a[(i + 1, 1)] = -ap_row[1];
            b[i + 1] = -ap_d;
            // The sprung mass's absolute acceleration -(2 zeta w zd + w^2 z), times g_k.
            c[i] = -r.gain * w;
            c[i + 1] = -r.gain * two_zw;
        }
        let sensor = ExactLinear::new(&a, &b, c, (1.0 - total_gain) * ap_d, dt_s);
        let housing = with_housing.then(|| {
            let mut a = DMatrix::<f64>::zeros(2, 2);
            a[(0, 1)] = wp;
            a[(1, 0)] = -k_m / wp;
            a[(1, 1)] = -c_m;
            let one = ExactLinear::new(&a, &[0.0, 1.0 / m], ap_row.to_vec(), ap_d, dt_s);
            [one.clone(), one]
        });
        let (sin, cos) = params.direction_rad.sin_cos();
        Ok(Self { direction: [cos, sin], mean: [0.0; 2], sensor, housing })
    }

    /// Starts at rest with `static_force_n`, F_h of the static state, as the force's mean.
    pub fn start(&mut self, static_force_n: [f64; 2]) {
        self.mean = static_force_n;
        self.sensor.start(0.0);
        if let Some(h) = &mut self.housing {
            h[0].start(0.0);
            h[1].start(0.0);
        }
    }

    /// Advances one internal step to the housing force `force_n` (N) and returns the readings there.
    #[inline]
    pub fn step(&mut self, force_n: [f64; 2]) -> Readings {
        let fx = force_n[0] - self.mean[0];
        let fy = force_n[1] - self.mean[1];
        let sensor = self.sensor.step(self.direction[0] * fx + self.direction[1] * fy);
        let (housing_x, housing_y) = match &mut self.housing {
            Some(h) => (h[0].step(fx), h[1].step(fy)),
            None => (0.0, 0.0),
        };
        Readings { sensor, housing_x, housing_y }
    }
}

/// The background of MODEL.md §10 on the output grid: white noise, shaft harmonics following
/// the shaft angle (so a varying speed carries them along), and fixed tones. Seeded: the noise
/// and the phases have streams of their own, so adding a background changes no other draw.
#[derive(Debug, Clone)]
pub struct Background {
    noise: Option<(Rng, f64)>,
    /// (A_h, h, phase_h).
    harmonics: Vec<(f64, f64, f64)>,
    /// (peak amplitude, angular frequency, phase).
    tones: Vec<(f64, f64, f64)>,
}

impl Background {
    /// The background of `params` for a request seeded with `seed`.
    pub fn new(params: &BackgroundParams, seed: u64) -> Self {
        let mut phases = Rng::stream(seed, streams::SENSOR_PHASES);
        let harmonics = params
            .shaft_harmonics_m_s2
            .iter()
            .enumerate()
            .map(|(h, &a)| (a, (h + 1) as f64, TAU * phases.uniform()))
            .collect();
        let tones = params
            .tones
            .iter()
            .map(|t| (std::f64::consts::SQRT_2 * t.rms_m_s2, TAU * t.hz, TAU * phases.uniform()))
            .collect();
        let noise =
            (params.noise_rms_m_s2 > 0.0).then(|| (Rng::stream(seed, streams::SENSOR_NOISE), params.noise_rms_m_s2));
        Self { noise, harmonics, tones }
    }

    /// The background at output time `t_s` (s) with the shaft at angle `shaft_angle_rad`; called
    /// once per output sample, in order.
    pub fn sample(&mut self, t_s: f64, shaft_angle_rad: f64) -> f64 {
        let mut value = 0.0;
        for &(a, h, phase) in &self.harmonics {
            value += a * (h * shaft_angle_rad + phase).cos();
        }
        for &(a, w, phase) in &self.tones {
            value += a * (w * t_s + phase).cos();
        }
        if let Some((rng, rms)) = self.noise.as_mut() {
            value += *rms * rng.standard_normal();
        }
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CWRU defaults of MODEL.md §10 (housing 1.4 kHz, one resonance at 3.4 kHz).
    fn cwru_like() -> SensorParams {
        SensorParams {
            direction_rad: 270f64.to_radians(),
            housing: HousingParams { mass_kg: 7.0, natural_hz: 1400.0, damping_ratio: 0.05 },
            resonances: vec![ResonanceParams { natural_hz: 3400.0, damping_ratio: 0.025, gain: 1.0 }],
            background: BackgroundParams::default(),
        }
    }

    /// Drives the path with F along the sensor's axis = cos(2 pi f t) and returns the measured
    /// complex ratio reading / force after the transients, by projection over whole periods.
    fn measured_transfer(params: &SensorParams, hz: f64, dt: f64) -> (f64, f64) {
        let mut path = MeasurementPath::new(params, dt, true).unwrap();
        let (c, s) = (params.direction_rad.cos(), params.direction_rad.sin());
        let w = TAU * hz;
        path.start([0.0, 0.0]);
        // Transients die as exp(-zeta w t): 60 ms is > 25 time constants of every mode here;
        // then whole periods (at least 20 ms worth) for the projection.
        let settle = (0.06 / dt).ceil() as usize;
        let per_period = 1.0 / (hz * dt);
        let periods = (0.02 * hz).ceil().max(1.0);
        let count = (periods * per_period).round() as usize;
        let (mut re, mut im) = (0.0, 0.0);
        for k in 1..=settle + count {
            let t = k as f64 * dt;
            let f = (w * t).cos();
            let r = path.step([c * f, s * f]);
            if k > settle {
                // For y = Re(H e^{iwt}): <y cos> = Re H / 2, <y sin> = -Im H / 2.
                re += r.sensor * (w * t).cos();
                im -= r.sensor * (w * t).sin();
            }
        }
        let scale = 2.0 / count as f64;
        (re * scale, im * scale)
    }

    fn relative_error(got: (f64, f64), want: (f64, f64)) -> f64 {
        ((got.0 - want.0).powi(2) + (got.1 - want.1).powi(2)).sqrt() / (want.0.powi(2) + want.1.powi(2)).sqrt()
    }

    #[test]
    fn a_harmonic_force_matches_the_closed_form_transfer_within_half_a_percent() {
        // |H_sim / H - 1| < 0.005 bounds both the amplitude's relative error and the phase error (rad).
        let p = cwru_like();
        let dt = 1.0 / (84.0 * 12_000.0); // the CWRU preset's step
        // At the solver's step throughout: a coarse step would let the images of the sampled force
        // (at 1/dt - f, about (f dt)^2 of it) through the housing and back onto f, which at 0.1 Hz,
        // where the housing passes only (f / f_p)^2 = 5e-9 of F/m, is no longer negligible.
        for hz in [0.1, 1000.0, 1400.0, 3400.0, 6800.0] {
            let got = measured_transfer(&p, hz, dt);
            let want = p.transfer(hz);
            let err = relative_error(got, want);
            assert!(err < 0.005, "{hz} Hz: {got:?} vs closed form {want:?} ({err:e})");
        }
    }

    #[test]
    fn two_resonances_and_a_housing_off_its_axis_match_the_closed_form_too() {
        let mut p = cwru_like();
        p.direction_rad = 0.4;
        p.resonances.push(ResonanceParams { natural_hz: 2800.0, damping_ratio: 0.03, gain: 0.5 });
        let dt = 1.0 / (40.0 * 25_600.0);
        for hz in [1000.0, 2800.0, 3400.0, 6800.0] {
            let got = measured_transfer(&p, hz, dt);
            let err = relative_error(got, p.transfer(hz));
            assert!(err < 0.005, "{hz} Hz: {err:e}");
        }
    }

    #[test]
    fn the_closed_form_has_the_shape_section_10_describes() {
        let p = cwru_like();
        let m = p.housing.mass_kg;
        let abs = |(a, b): (f64, f64)| (a * a + b * b).sqrt();
        // Far above both modes the housing reads F/m and the resonance's H_k - 1 -> -1 cancels it
        // at gain 1: far above f_1 the reading falls.
        let high = abs(p.transfer(40_000.0)) * m;
        assert!(high < 0.05, "{high}");
        // At f_1 the resonance lifts the housing's response by about g / (2 zeta) = 20.
        let housing = abs(p.housing_transfer(3400.0));
        let lift = abs(p.transfer(3400.0)) / housing;
        assert!((lift - 20.0).abs() < 2.0, "{lift}");
    }

    #[test]
    fn a_resonance_with_gain_zero_changes_nothing() {
        let dt = 1.0 / (84.0 * 12_000.0);
        let plain = SensorParams { resonances: Vec::new(), ..cwru_like() };
        let mut silent = cwru_like();
        silent.resonances[0].gain = 0.0;
        let mut a = MeasurementPath::new(&plain, dt, true).unwrap();
        let mut b = MeasurementPath::new(&silent, dt, true).unwrap();
        a.start([1.0, -500.0]);
        b.start([1.0, -500.0]);
        let mut readings = Vec::new();
        for k in 0..20_000 {
            // An impulse train through a DC load, as a bearing gives.
            let f = if k % 1000 < 10 { 200.0 } else { 0.0 };
            let (ra, rb) = (a.step([1.0, -500.0 - f]), b.step([1.0, -500.0 - f]));
            assert_eq!(ra.housing_y, rb.housing_y);
            readings.push((ra.sensor, rb.sensor));
        }
        // The two exponentials are computed on matrices of different sizes, so equal up to round-off
        // of the largest reading (the housing's own, F/m).
        let peak = readings.iter().map(|r| r.0.abs()).fold(0.0, f64::max);
        for (k, (x, y)) in readings.iter().enumerate() {
            assert!((x - y).abs() <= 1e-9 * peak, "step {k}: {x} vs {y}");
        }
    }

    #[test]
    fn the_static_force_is_removed_so_a_constant_load_reads_nothing() {
        let mut p = MeasurementPath::new(&cwru_like(), 1e-6, true).unwrap();
        p.start([3.0, -700.0]);
        for _ in 0..1000 {
            let r = p.step([3.0, -700.0]);
            assert_eq!(r, Readings::default());
        }
    }

    #[test]
    fn the_background_has_its_requested_rms_over_ten_seconds() {
        let fs = 12_000.0;
        let params = BackgroundParams {
            noise_rms_m_s2: 0.6,
            shaft_harmonics_m_s2: vec![0.05, 0.02],
            tones: vec![ToneParams { hz: 120.0, rms_m_s2: 0.1 }],
        };
        let mut bg = Background::new(&params, 7);
        let rate = TAU * 29.95;
        let n = (10.0 * fs) as usize;
        let sum: f64 = (0..n)
            .map(|j| {
                let t = j as f64 / fs;
                bg.sample(t, rate * t).powi(2)
            })
            .sum();
        let rms = (sum / n as f64).sqrt();
        let want = params.rms_m_s2();
        assert!((rms / want - 1.0).abs() < 0.02, "{rms} vs {want}");
        // Seeded: the same seed gives the same samples, another seed others.
        let (mut a, mut b, mut c) =
            (Background::new(&params, 7), Background::new(&params, 7), Background::new(&params, 8));
        let (x, y, z) = (a.sample(0.1, 1.0), b.sample(0.1, 1.0), c.sample(0.1, 1.0));
        assert_eq!(x, y);
        assert_ne!(x, z);
    }

    #[test]
    fn shaft_harmonics_follow_the_shaft_angle() {
        // Only a 1x harmonic: the reading is a function of the angle alone, whatever the speed.
        let params = BackgroundParams { shaft_harmonics_m_s2: vec![0.2], ..BackgroundParams::default() };
        let mut slow = Background::new(&params, 3);
        let mut fast = Background::new(&params, 3);
        for k in 0..100 {
            let angle = 0.37 * k as f64;
            assert_eq!(slow.sample(k as f64 * 0.01, angle), fast.sample(k as f64 * 0.002, angle));
        }
    }
}
