//! Closed-form checks of the Newmark-family stepper on small test problems.

use super::*;
use crate::solver::system::SystemError;
use std::f64::consts::PI;

/// Decoupled linear oscillators `m x'' + c x' + k x = F cos(Omega t)`, one per degree of freedom.
#[derive(Debug, Clone)]
struct LinearOscillators {
    mass: Vec<f64>,
    damping: Vec<f64>,
    stiffness: Vec<f64>,
    force_amplitude: Vec<f64>,
    forcing_rad_s: f64,
    jacobian: Vec<f64>,
    displacement_scale_m: f64,
}

impl LinearOscillators {
    fn sdof(m: f64, c: f64, k: f64, force_amplitude: f64, forcing_rad_s: f64, displacement_scale_m: f64) -> Self {
        Self::new(vec![m], vec![c], vec![k], vec![force_amplitude], forcing_rad_s, displacement_scale_m)
    }

    fn new(
        mass: Vec<f64>,
        damping: Vec<f64>,
        stiffness: Vec<f64>,
        force_amplitude: Vec<f64>,
        forcing_rad_s: f64,
        displacement_scale_m: f64,
    ) -> Self {
        let n = mass.len();
        Self { mass, damping, stiffness, force_amplitude, forcing_rad_s, jacobian: vec![0.0; n], displacement_scale_m }
    }
}

impl SecondOrderSystem for LinearOscillators {
    fn dofs(&self) -> usize {
        self.mass.len()
    }
    fn mass_diagonal(&self) -> &[f64] {
        &self.mass
    }
    fn force_and_tangent(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        w: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        self.force(t, u, v, force)?;
        for i in 0..self.mass.len() {
            self.jacobian[i] = w.mass * self.mass[i] + w.damping * self.damping[i] + w.stiffness * self.stiffness[i];
        }
        Ok(())
    }
    fn force(&mut self, t: f64, u: &[f64], v: &[f64], force: &mut [f64]) -> Result<(), SystemError> {
        let drive = (self.forcing_rad_s * t).cos();
        for i in 0..self.mass.len() {
            force[i] = self.force_amplitude[i] * drive - self.damping[i] * v[i] - self.stiffness[i] * u[i];
        }
        Ok(())
    }
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), SystemError> {
        for (r, j) in rhs.iter_mut().zip(&self.jacobian) {
            *r /= j;
        }
        Ok(())
    }
    fn displacement_scale(&self) -> f64 {
        self.displacement_scale_m
    }
    fn force_scale(&self) -> f64 {
        self.stiffness.iter().fold(0.0f64, |a, k| a.max(*k)) * self.displacement_scale_m
    }
}

/// The exact response of `m x'' + c x' + k x = F cos(Omega t)` from (u0, v0) at t = 0 (underdamped).
struct ExactSdof {
    zeta_omega: f64,
    omega_d: f64,
    particular_cos: f64,
    particular_sin: f64,
    forcing_rad_s: f64,
    homogeneous_cos: f64,
    homogeneous_sin: f64,
}

impl ExactSdof {
    fn new(m: f64, c: f64, k: f64, force_amplitude: f64, forcing_rad_s: f64, u0: f64, v0: f64) -> Self {
        let omega_n = (k / m).sqrt();
        let zeta_omega = c / (2.0 * m);
        let omega_d = (omega_n * omega_n - zeta_omega * zeta_omega).sqrt();
        // Particular solution P cos + Q sin: (k - m W^2) P + c W Q = F, (k - m W^2) Q - c W P = 0.
        let stiff = k - m * forcing_rad_s * forcing_rad_s;
        let damp = c * forcing_rad_s;
        let det = stiff * stiff + damp * damp;
        let particular_cos = force_amplitude * stiff / det;
        let particular_sin = force_amplitude * damp / det;
        let homogeneous_cos = u0 - particular_cos;
        let homogeneous_sin = (v0 - particular_sin * forcing_rad_s + zeta_omega * homogeneous_cos) / omega_d;
        Self { zeta_omega, omega_d, particular_cos, particular_sin, forcing_rad_s, homogeneous_cos, homogeneous_sin }
    }

    /// (displacement, velocity, acceleration) at t.
    fn at(&self, t: f64) -> (f64, f64, f64) {
        let decay = (-self.zeta_omega * t).exp();
        let (s, c) = (self.omega_d * t).sin_cos();
        let (a, b, z, wd) = (self.homogeneous_cos, self.homogeneous_sin, self.zeta_omega, self.omega_d);
        let uh = decay * (a * c + b * s);
        let vh = decay * ((-a * wd - z * b) * s + (b * wd - z * a) * c);
        let ah = -z * vh + decay * wd * ((-a * wd - z * b) * c - (b * wd - z * a) * s);
        let (sp, cp) = (self.forcing_rad_s * t).sin_cos();
        let w = self.forcing_rad_s;
        let up = self.particular_cos * cp + self.particular_sin * sp;
        let vp = w * (-self.particular_cos * sp + self.particular_sin * cp);
        let ap = -w * w * up;
        (uh + up, vh + vp, ah + ap)
    }
}

const SCHEMES: [Scheme; 3] = [Scheme::AVERAGE_ACCELERATION, Scheme::HHT_DEFAULT, Scheme::GENERALIZED_ALPHA_DEFAULT];

/// Runs a SDOF problem to `end_s` in `steps` steps; returns the worst errors in (u, v, M^-1 f)
/// against the exact solution, relative to the solution's own amplitudes.
fn sdof_errors(scheme: Scheme, steps: usize, forced: bool) -> (f64, f64, f64) {
    let (m, k) = (2.0, 2.0 * (2.0 * PI * 50.0f64).powi(2));
    let c = 2.0 * 0.02 * (k * m).sqrt();
    let (force_amplitude, forcing) = if forced { (50.0, 2.0 * PI * 35.0) } else { (0.0, 0.0) };
    let (u0, v0) = (1e-3, 0.2);
    let mut system = LinearOscillators::sdof(m, c, k, force_amplitude, forcing, 1e-3);
    let exact = ExactSdof::new(m, c, k, force_amplitude, forcing, u0, v0);
    let mut stepper = NewmarkStepper::new(&mut system, scheme, NewtonOptions::default(), 0.0, &[u0], &[v0]).unwrap();
    let end_s = 0.1;
    let dt = end_s / steps as f64;
    let (mut eu, mut ev, mut ea) = (0.0f64, 0.0f64, 0.0f64);
    let (mut su, mut sv, mut sa) = (0.0f64, 0.0f64, 0.0f64);
    for n in 1..=steps {
        stepper.step(&mut system, dt).unwrap();
        let (u, v, a) = exact.at(n as f64 * dt);
        eu = eu.max((stepper.displacement()[0] - u).abs());
        ev = ev.max((stepper.velocity()[0] - v).abs());
        ea = ea.max((stepper.equilibrium_acceleration(0) - a).abs());
        su = su.max(u.abs());
        sv = sv.max(v.abs());
        sa = sa.max(a.abs());
    }
    (eu / su, ev / sv, ea / sa)
}

#[test]
fn free_damped_vibration_matches_the_closed_form() {
    for scheme in SCHEMES {
        let (eu, ev, ea) = sdof_errors(scheme, 20_000, false);
        // omega dt = 1.6e-3: the phase error (omega dt)^2 / 12 per radian over 31 rad is ~1e-5.
        assert!(eu < 3e-5 && ev < 3e-5 && ea < 3e-5, "{scheme:?}: errors {eu:e} {ev:e} {ea:e}");
    }
}

#[test]
fn harmonically_forced_vibration_matches_the_closed_form() {
    for scheme in SCHEMES {
        let (eu, ev, ea) = sdof_errors(scheme, 20_000, true);
        assert!(eu < 3e-5 && ev < 3e-5 && ea < 3e-5, "{scheme:?}: errors {eu:e} {ev:e} {ea:e}");
    }
}

#[test]
fn every_scheme_converges_at_second_order() {
    for scheme in SCHEMES {
        let errors: Vec<(f64, f64, f64)> = [250, 500, 1000].iter().map(|&n| sdof_errors(scheme, n, true)).collect();
        for pair in errors.windows(2) {
            let ratios = [pair[0].0 / pair[1].0, pair[0].1 / pair[1].1, pair[0].2 / pair[1].2];
            for ratio in ratios {
                assert!((3.6..4.4).contains(&ratio), "{scheme:?}: error ratio {ratio} per halving, errors {errors:?}");
            }
        }
    }
}

#[test]
fn alpha_schemes_acceleration_variable_lags_by_alpha_m_minus_alpha_f() {
    // The algorithmic acceleration of HHT / generalised-alpha estimates a(t + (alpha_m - alpha_f) dt):
    // against a(t) its error is first order, against the shifted time second order.
    for scheme in [Scheme::HHT_DEFAULT, Scheme::GENERALIZED_ALPHA_DEFAULT] {
        let shift = scheme.coefficients().unwrap();
        let shift = shift.alpha_m - shift.alpha_f;
        let errors = |steps: usize| -> (f64, f64) {
            let (m, k, c) = (1.0, (2.0 * PI * 50.0f64).powi(2), 0.0);
            let mut system = LinearOscillators::sdof(m, c, k, 0.0, 0.0, 1e-3);
            let exact = ExactSdof::new(m, c, k, 0.0, 0.0, 1e-3, 0.0);
            let mut stepper =
                NewmarkStepper::new(&mut system, scheme, NewtonOptions::default(), 0.0, &[1e-3], &[0.0]).unwrap();
            // A short run at small omega dt, where the lag (first order) dominates the phase error.
            let dt = 0.01 / steps as f64;
            let (mut at_t, mut at_shifted) = (0.0f64, 0.0f64);
            for n in 1..=steps {
                stepper.step(&mut system, dt).unwrap();
                let t = n as f64 * dt;
                at_t = at_t.max((stepper.acceleration()[0] - exact.at(t).2).abs());
                at_shifted = at_shifted.max((stepper.acceleration()[0] - exact.at(t + shift * dt).2).abs());
            }
            (at_t, at_shifted)
        };
        let (coarse, fine) = (errors(2000), errors(4000));
        let first_order = coarse.0 / fine.0;
        let second_order = coarse.1 / fine.1;
        assert!((1.8..2.2).contains(&first_order), "{scheme:?}: ratio against a(t) {first_order}");
        assert!((3.6..4.4).contains(&second_order), "{scheme:?}: ratio against the shifted time {second_order}");
    }
}

#[test]
fn average_acceleration_conserves_the_energy_of_an_undamped_oscillator() {
    let (m, k) = (0.5, 4e6);
    let mut system = LinearOscillators::sdof(m, 0.0, k, 0.0, 0.0, 1e-3);
    let mut stepper =
        NewmarkStepper::new(&mut system, Scheme::AVERAGE_ACCELERATION, NewtonOptions::default(), 0.0, &[1e-3], &[0.3])
            .unwrap();
    let energy = |s: &NewmarkStepper| 0.5 * m * s.velocity()[0].powi(2) + 0.5 * k * s.displacement()[0].powi(2);
    let e0 = energy(&stepper);
    let mut worst = 0.0f64;
    // omega dt = 0.28 (coarse, so a dissipative scheme would show): 100 000 steps, ~4500 periods.
    for _ in 0..100_000 {
        stepper.step(&mut system, 1e-4).unwrap();
        worst = worst.max((energy(&stepper) - e0).abs() / e0);
    }
    assert!(worst < 1e-11, "relative energy drift {worst:e}");
    // A dissipative member loses energy on the same problem: the check can tell.
    let mut damped_system = LinearOscillators::sdof(m, 0.0, k, 0.0, 0.0, 1e-3);
    let mut damped = NewmarkStepper::new(
        &mut damped_system,
        Scheme::GeneralizedAlpha { rho_inf: 0.5 },
        NewtonOptions::default(),
        0.0,
        &[1e-3],
        &[0.3],
    )
    .unwrap();
    for _ in 0..10_000 {
        damped.step(&mut damped_system, 1e-4).unwrap();
    }
    assert!(energy(&damped) < 0.5 * e0, "{} of {e0}", energy(&damped));
}

/// The one-step amplification matrix of the undamped oscillator on (u, v, a), measured by
/// stepping the real stepper from the three unit states.
fn amplification_matrix(scheme: Scheme, omega_dt: f64) -> nalgebra::Matrix3<f64> {
    let (m, k, dt) = (1.0, omega_dt * omega_dt, 1.0);
    let mut system = LinearOscillators::sdof(m, 0.0, k, 0.0, 0.0, 1.0);
    let mut matrix = nalgebra::Matrix3::zeros();
    for column in 0..3 {
        let mut stepper =
            NewmarkStepper::new(&mut system, scheme, NewtonOptions::default(), 0.0, &[0.0], &[0.0]).unwrap();
        let mut unit = [0.0; 3];
        unit[column] = 1.0;
        stepper.u[0] = unit[0];
        stepper.v[0] = unit[1];
        stepper.a[0] = unit[2];
        stepper.force[0] = -k * unit[0];
        stepper.step(&mut system, dt).unwrap();
        matrix[(0, column)] = stepper.u[0];
        matrix[(1, column)] = stepper.v[0];
        matrix[(2, column)] = stepper.a[0];
    }
    matrix
}

fn spectral_radius(matrix: nalgebra::Matrix3<f64>) -> f64 {
    matrix.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

#[test]
fn high_frequency_spectral_radius_matches_theory() {
    let hht_alpha = -0.05;
    let cases = [
        (Scheme::AVERAGE_ACCELERATION, 1.0),
        (Scheme::HHT_DEFAULT, (1.0 + hht_alpha) / (1.0 - hht_alpha)),
        (Scheme::GENERALIZED_ALPHA_DEFAULT, 0.9),
        (Scheme::GeneralizedAlpha { rho_inf: 0.5 }, 0.5),
        (Scheme::GeneralizedAlpha { rho_inf: 0.0 }, 0.0),
    ];
    for (scheme, rho_inf) in cases {
        // Generalised-alpha's three roots meet at -rho_inf, so they approach it slowly, as
        // (omega dt)^(-2/3); HHT's as (omega dt)^-2.
        let rho = spectral_radius(amplification_matrix(scheme, 1e6));
        assert!((rho - rho_inf).abs() < 1e-3, "{scheme:?}: spectral radius {rho} at omega dt = 1e6, theory {rho_inf}");
        // At low frequency every member is (nearly) non-dissipative: second order.
        let rho_low = spectral_radius(amplification_matrix(scheme, 0.05));
        assert!((1.0 - rho_low) < 1e-4, "{scheme:?}: spectral radius {rho_low} at omega dt = 0.05");
    }
}

#[test]
fn alpha_schemes_kill_a_stiff_mode_and_keep_a_soft_one() {
    // Two decoupled modes: 20 Hz and omega dt = 1000. Average acceleration keeps the stiff mode's
    // energy; the alpha schemes remove it while the soft mode stays accurate.
    let dt = 1e-4;
    let soft_k = (2.0 * PI * 20.0f64).powi(2);
    let stiff_k = (1000.0f64 / dt).powi(2);
    let exact = ExactSdof::new(1.0, 0.0, soft_k, 0.0, 0.0, 1e-3, 0.0);
    for (scheme, stiff_survives) in
        [(Scheme::AVERAGE_ACCELERATION, true), (Scheme::HHT_DEFAULT, false), (Scheme::GENERALIZED_ALPHA_DEFAULT, false)]
    {
        let mut system =
            LinearOscillators::new(vec![1.0; 2], vec![0.0; 2], vec![soft_k, stiff_k], vec![0.0; 2], 0.0, 1e-3);
        let mut stepper =
            NewmarkStepper::new(&mut system, scheme, NewtonOptions::default(), 0.0, &[1e-3, 0.0], &[0.0, 1e-3 * 1e7])
                .unwrap();
        let steps = 2000;
        for _ in 0..steps {
            stepper.step(&mut system, dt).unwrap();
        }
        let stiff_energy = 0.5 * stepper.velocity()[1].powi(2) + 0.5 * stiff_k * stepper.displacement()[1].powi(2);
        let stiff_energy0 = 0.5 * (1e-3 * 1e7f64).powi(2);
        let soft_error = (stepper.displacement()[0] - exact.at(steps as f64 * dt).0).abs() / 1e-3;
        assert!(soft_error < 2e-2, "{scheme:?}: soft-mode error {soft_error}");
        if stiff_survives {
            assert!((stiff_energy / stiff_energy0 - 1.0).abs() < 1e-9, "{scheme:?}: {stiff_energy}");
        } else {
            assert!(
                stiff_energy / stiff_energy0 < 1e-30,
                "{scheme:?}: stiff energy ratio {}",
                stiff_energy / stiff_energy0
            );
        }
    }
}

/// A hardening Duffing oscillator `m x'' + c x' + k x + k3 x^3 = F cos(Omega t)`.
struct Duffing {
    m: f64,
    c: f64,
    k: f64,
    k3: f64,
    force_amplitude: f64,
    forcing_rad_s: f64,
    jacobian: f64,
    evaluations: usize,
}

impl Duffing {
    fn acceleration(&self, t: f64, u: f64, v: f64) -> f64 {
        (self.force_amplitude * (self.forcing_rad_s * t).cos() - self.c * v - self.k * u - self.k3 * u * u * u) / self.m
    }
}

impl SecondOrderSystem for Duffing {
    fn dofs(&self) -> usize {
        1
    }
    fn mass_diagonal(&self) -> &[f64] {
        std::slice::from_ref(&self.m)
    }
    fn force_and_tangent(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        w: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        self.force(t, u, v, force)?;
        self.jacobian = w.mass * self.m + w.damping * self.c + w.stiffness * (self.k + 3.0 * self.k3 * u[0] * u[0]);
        self.evaluations += 1;
        Ok(())
    }
    fn force(&mut self, t: f64, u: &[f64], v: &[f64], force: &mut [f64]) -> Result<(), SystemError> {
        force[0] = self.m * self.acceleration(t, u[0], v[0]);
        Ok(())
    }
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), SystemError> {
        rhs[0] /= self.jacobian;
        Ok(())
    }
    fn displacement_scale(&self) -> f64 {
        1e-2
    }
    fn force_scale(&self) -> f64 {
        self.force_amplitude
    }
}

#[test]
fn hardening_duffing_converges_in_few_iterations_and_matches_a_fine_reference() {
    let mut system = duffing();
    let (u0, v0, end_s) = (1e-2, 0.0, 0.5f64);
    // Reference: classical RK4 with a step 50 times finer (its error ~ (h omega)^4, negligible).
    let reference = {
        let (mut t, mut u, mut v) = (0.0, u0, v0);
        let h = 1e-6;
        for _ in 0..(end_s / h).round() as usize {
            let f = |t: f64, u: f64, v: f64| (v, system.acceleration(t, u, v));
            let k1 = f(t, u, v);
            let k2 = f(t + h / 2.0, u + h / 2.0 * k1.0, v + h / 2.0 * k1.1);
            let k3 = f(t + h / 2.0, u + h / 2.0 * k2.0, v + h / 2.0 * k2.1);
            let k4 = f(t + h, u + h * k3.0, v + h * k3.1);
            u += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            t += h;
        }
        u
    };
    let mut stepper =
        NewmarkStepper::new(&mut system, Scheme::AVERAGE_ACCELERATION, NewtonOptions::default(), 0.0, &[u0], &[v0])
            .unwrap();
    let dt = 5e-5;
    let steps = (end_s / dt).round() as usize;
    let mut most = 0;
    for _ in 0..steps {
        most = most.max(stepper.step(&mut system, dt).unwrap().iterations);
    }
    let mean = system.evaluations as f64 / steps as f64;
    assert!(most <= 4 && mean <= 3.0, "iterations: at most {most}, mean {mean}");
    let error = (stepper.displacement()[0] - reference).abs() / u0;
    assert!(error < 1e-3, "error against RK4 {error:e}");
}

/// The way a [`Faulty`] system misbehaves.
#[derive(Debug, Clone, Copy)]
enum Fault {
    /// A NaN force once u passes this displacement (m), as a model would past a singular contact.
    NanForceBeyond(f64),
    /// A tangent ten times softer than the truth, so every Newton correction overshoots 9-fold.
    SofterTangent,
    /// A singular Newton matrix for any t after this time (s).
    SingularAfter(f64),
}

/// A linear oscillator that misbehaves as its [`Fault`] says.
struct Faulty {
    inner: LinearOscillators,
    fault: Fault,
    /// The time of the last tangent evaluation (s).
    now_s: f64,
}

impl Faulty {
    /// m = 1 kg, k = 1e4 N/m, undamped and unforced, displacement scale 1 mm.
    fn sdof(fault: Fault) -> Self {
        Self { inner: LinearOscillators::sdof(1.0, 0.0, 1e4, 0.0, 0.0, 1e-3), fault, now_s: 0.0 }
    }
}

impl SecondOrderSystem for Faulty {
    fn dofs(&self) -> usize {
        1
    }
    fn mass_diagonal(&self) -> &[f64] {
        self.inner.mass_diagonal()
    }
    fn force_and_tangent(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        w: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        self.now_s = t;
        self.inner.force_and_tangent(t, u, v, w, force)?;
        match self.fault {
            Fault::NanForceBeyond(threshold_m) if u[0] > threshold_m => force[0] = f64::NAN,
            Fault::SofterTangent => self.inner.jacobian[0] *= 0.1,
            _ => {}
        }
        Ok(())
    }
    fn force(&mut self, t: f64, u: &[f64], v: &[f64], force: &mut [f64]) -> Result<(), SystemError> {
        self.inner.force(t, u, v, force)
    }
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), SystemError> {
        if let Fault::SingularAfter(time_s) = self.fault
            && self.now_s > time_s
        {
            return Err(SystemError::Singular { time_s: self.now_s, dof: 0, pivot: 0.0 });
        }
        self.inner.solve_in_place(rhs)
    }
    fn displacement_scale(&self) -> f64 {
        self.inner.displacement_scale()
    }
    fn force_scale(&self) -> f64 {
        self.inner.force_scale()
    }
}

#[test]
fn a_non_finite_force_is_a_typed_error_and_the_state_stays_clean() {
    let mut system = Faulty::sdof(Fault::NanForceBeyond(5e-4));
    let mut stepper =
        NewmarkStepper::new(&mut system, Scheme::AVERAGE_ACCELERATION, NewtonOptions::default(), 0.0, &[0.0], &[1.0])
            .unwrap();
    let dt = 1e-5;
    let error = loop {
        let before = (stepper.time_s(), stepper.displacement()[0], stepper.velocity()[0], stepper.acceleration()[0]);
        match stepper.step(&mut system, dt) {
            Ok(_) => assert!(stepper.time_s() < 1.0, "never crossed the threshold"),
            Err(e) => {
                let after =
                    (stepper.time_s(), stepper.displacement()[0], stepper.velocity()[0], stepper.acceleration()[0]);
                assert_eq!(before, after, "the state changed on a failed step");
                break e;
            }
        }
    };
    match error {
        SolverError::NonFinite { time_s, dof } => {
            assert_eq!(dof, 0);
            // u = sin(100 t)/100 crosses 5e-4 at t = asin(0.05)/100 = 0.50 ms.
            assert!((time_s - (0.05f64).asin() / 100.0).abs() < 2.0 * dt, "failed at {time_s}");
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    assert!(
        stepper.displacement().iter().chain(stepper.velocity()).chain(stepper.acceleration()).all(|x| x.is_finite())
    );
}

#[test]
fn newton_that_cannot_converge_reports_its_numbers() {
    let mut system = Faulty::sdof(Fault::SofterTangent);
    let options = NewtonOptions { max_iterations: 12, ..NewtonOptions::default() };
    let mut stepper =
        NewmarkStepper::new(&mut system, Scheme::AVERAGE_ACCELERATION, options, 0.0, &[1e-3], &[0.0]).unwrap();
    match stepper.step(&mut system, 1e-3) {
        Err(SolverError::NewtonNotConverged { time_s, iterations, scaled_residual, correction_m, tolerance_m }) => {
            assert_eq!(time_s, 1e-3);
            assert_eq!(iterations, 12);
            assert_eq!(tolerance_m, 1e-15);
            // The error grows about 9-fold per iteration: far from converged, and finite.
            assert!(scaled_residual > 1.0 && scaled_residual.is_finite(), "residual {scaled_residual}");
            assert!(correction_m > 1e-6 && correction_m.is_finite(), "correction {correction_m}");
        }
        other => panic!("expected NewtonNotConverged, got {other:?}"),
    }
    assert_eq!(stepper.time_s(), 0.0);
    assert_eq!(stepper.displacement(), &[1e-3]);
}

#[test]
fn a_linear_step_converges_in_two_iterations() {
    // Newton is exact for a linear system after one solve; the second iteration confirms it.
    let mut system = LinearOscillators::sdof(1.0, 3.0, 1e6, 10.0, 300.0, 1e-3);
    let mut stepper = NewmarkStepper::new(
        &mut system,
        Scheme::GENERALIZED_ALPHA_DEFAULT,
        NewtonOptions::default(),
        0.0,
        &[1e-4],
        &[0.0],
    )
    .unwrap();
    for _ in 0..100 {
        let report = stepper.step(&mut system, 1e-5).unwrap();
        assert_eq!(report.iterations, 2, "{report:?}");
        assert!(report.correction_m <= 1e-15 && report.scaled_residual <= 1e-8, "{report:?}");
    }
}

#[test]
fn bad_parameters_are_refused_with_their_value_and_range() {
    let cases = [
        (Scheme::NewmarkBeta { beta: 0.0, gamma: 0.5 }, "Newmark beta", 0.0),
        (Scheme::NewmarkBeta { beta: 0.25, gamma: 0.4 }, "Newmark gamma", 0.4),
        (Scheme::HhtAlpha { alpha: -0.4 }, "HHT alpha", -0.4),
        (Scheme::HhtAlpha { alpha: 0.1 }, "HHT alpha", 0.1),
        (Scheme::GeneralizedAlpha { rho_inf: 1.5 }, "generalised-alpha rho_inf", 1.5),
        (Scheme::GeneralizedAlpha { rho_inf: f64::NAN }, "generalised-alpha rho_inf", f64::NAN),
    ];
    for (scheme, name, bad) in cases {
        match scheme.coefficients() {
            Err(SolverError::OutOfRange { parameter, value, .. }) => {
                assert_eq!(parameter, name);
                assert!(value == bad || (value.is_nan() && bad.is_nan()));
            }
            other => panic!("{scheme:?}: expected OutOfRange, got {other:?}"),
        }
    }
    let message = Scheme::HhtAlpha { alpha: -0.4 }.coefficients().unwrap_err().to_string();
    assert_eq!(message, "HHT alpha = -0.4 is outside [-1/3, 0]");

    let mut system = LinearOscillators::sdof(1.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    let new = |system: &mut LinearOscillators, options: NewtonOptions, u0: &[f64]| {
        NewmarkStepper::new(system, Scheme::default(), options, 0.0, u0, &[0.0])
    };
    assert!(matches!(
        new(&mut system, NewtonOptions { max_iterations: 0, ..Default::default() }, &[0.0]),
        Err(SolverError::OutOfRange { parameter: "Newton max_iterations", .. })
    ));
    assert!(matches!(new(&mut system, NewtonOptions::default(), &[0.0, 1.0]), Err(SolverError::DofMismatch { .. })));
    assert!(matches!(new(&mut system, NewtonOptions::default(), &[f64::NAN]), Err(SolverError::NonFinite { .. })));
    let mut stepper = new(&mut system, NewtonOptions::default(), &[0.0]).unwrap();
    assert!(matches!(stepper.step(&mut system, 0.0), Err(SolverError::OutOfRange { parameter: "time step (s)", .. })));
    system.mass[0] = 0.0;
    assert!(matches!(new(&mut system, NewtonOptions::default(), &[0.0]), Err(SolverError::InvalidMass { dof: 0, .. })));
}

#[test]
fn a_system_error_passes_through_with_its_numbers() {
    let mut system = Faulty::sdof(Fault::SingularAfter(2.5e-4));
    let mut stepper =
        NewmarkStepper::new(&mut system, Scheme::default(), NewtonOptions::default(), 0.0, &[1e-3], &[0.0]).unwrap();
    let dt = 1e-4;
    assert!(stepper.step(&mut system, dt).is_ok());
    assert!(stepper.step(&mut system, dt).is_ok());
    let before = stepper.displacement()[0];
    match stepper.step(&mut system, dt) {
        Err(SolverError::System(SystemError::Singular { time_s, dof: 0, .. })) => {
            assert!((time_s - 3e-4).abs() < 1e-12);
        }
        other => panic!("expected a passed-through Singular, got {other:?}"),
    }
    assert_eq!(stepper.displacement()[0], before);
    assert!((stepper.time_s() - 2e-4).abs() < 1e-15);
}

/// A hardening Duffing oscillator, counting its tangents: k3 x^2 = 4 k at x = 1 cm, strongly nonlinear.
fn duffing() -> Duffing {
    let k = (2.0 * PI * 10.0f64).powi(2);
    Duffing {
        m: 1.0,
        c: 2.0,
        k,
        k3: 4.0 * k / 1e-4,
        force_amplitude: 40.0,
        forcing_rad_s: 2.0 * PI * 12.0,
        jacobian: 0.0,
        evaluations: 0,
    }
}

#[test]
fn a_reused_newton_matrix_reaches_the_full_newton_state_with_fewer_tangents() {
    let (dt, steps) = (5e-5, 10_000);
    let run = |max_tangent_age_steps: u32| {
        let mut system = duffing();
        let options = NewtonOptions { max_tangent_age_steps, ..NewtonOptions::default() };
        let mut stepper =
            NewmarkStepper::new(&mut system, Scheme::AVERAGE_ACCELERATION, options, 0.0, &[1e-2], &[0.0]).unwrap();
        let tolerance = f64::max(1e-12 * system.displacement_scale(), 1e-16);
        let mut iterations = 0u64;
        for _ in 0..steps {
            let report = stepper.step(&mut system, dt).unwrap();
            iterations += u64::from(report.iterations);
            assert!(report.correction_m <= tolerance && report.scaled_residual <= 1e-8, "{report:?}");
        }
        (stepper.displacement()[0], stepper.velocity()[0], iterations, system.evaluations as u64, tolerance)
    };
    let (u_full, v_full, iterations_full, tangents_full, tolerance) = run(0);
    assert_eq!(tangents_full, iterations_full, "full Newton builds a matrix at every iteration");
    for age in [1, 16] {
        let (u, v, iterations, tangents, _) = run(age);
        // Both are converged states of the same equations: they differ by less than the tolerance
        // (each step's leftover error is below it and the oscillator is damped).
        assert!((u - u_full).abs() <= 10.0 * tolerance, "age {age}: u {u} vs {u_full}");
        assert!((v - v_full).abs() <= 10.0 * tolerance / dt, "age {age}: v {v} vs {v_full}");
        assert!(iterations <= iterations_full + iterations_full / 20, "age {age}: {iterations} vs {iterations_full}");
        assert!(tangents < iterations, "age {age}: {tangents} tangents for {iterations} iterations");
        if age == 16 {
            assert!(tangents < steps as u64, "age 16: {tangents} tangents for {steps} steps");
        }
    }
}

#[test]
fn a_tangent_age_beyond_the_limit_is_refused() {
    let mut system = LinearOscillators::sdof(1.0, 0.0, 1.0, 0.0, 0.0, 1.0);
    let options =
        NewtonOptions { max_tangent_age_steps: NewtonOptions::MAX_TANGENT_AGE_STEPS + 1, ..Default::default() };
    match NewmarkStepper::new(&mut system, Scheme::default(), options, 0.0, &[0.0], &[0.0]) {
        Err(SolverError::OutOfRange { parameter, value, .. }) => {
            assert_eq!(parameter, "Newton max_tangent_age_steps");
            assert_eq!(value, f64::from(NewtonOptions::MAX_TANGENT_AGE_STEPS + 1));
        }
        other => panic!("expected OutOfRange, got {other:?}"),
    }
}
