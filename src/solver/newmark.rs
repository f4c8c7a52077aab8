//! The Newmark-family stepper: implicit steps of `M a = f(t, u, v)` solved by Newton (MODEL.md §6).
//!
//! The stepper owns the state (t, u, v, a) and every scratch vector, sized once from `dofs()`;
//! a step allocates nothing and costs O(dofs) outside the system's own force and solve. On any
//! failure the state is left exactly as it was before the step, so nothing non-finite leaks.

use super::cpu::x86_64_v3_available;
use super::error::SolverError;
use super::scheme::{Scheme, SchemeCoefficients};
use super::system::{NewtonWeights, SecondOrderSystem};

/// Newton's iteration cap, convergence tolerances and how often the Newton matrix is rebuilt.
///
/// A step has converged when the last correction moved no displacement by more than
/// `max(correction_rel_tol * displacement_scale, correction_abs_tol_m)` (the correction is
/// `beta dt^2 da`) and the residual it was computed from satisfies
/// `|r|_inf <= residual_tol * force_scale`. The default `residual_tol = 1e-8` sits far above the
/// round-off floor of a contact force (a 1e-18 m ulp of a 17 mm radius times a 1e8-1e9 N/m
/// tangent is ~1e-9 N, i.e. ~1e-13 of a 12 kN load) yet far below any physical force; the
/// displacement test is usually the tighter of the two.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Most iterations per step (default 25).
    pub max_iterations: u32,
    /// Displacement tolerance relative to the system's `displacement_scale()` (default 1e-12).
    pub correction_rel_tol: f64,
    /// Absolute displacement tolerance floor (m, default 1e-16).
    pub correction_abs_tol_m: f64,
    /// Residual tolerance relative to the system's `force_scale()` (default 1e-8).
    pub residual_tol: f64,
    /// How many steps one Newton matrix may serve (default 1). 0: a new matrix at every iteration
    /// (full Newton). n >= 1: the matrix is rebuilt at the first iteration of a step once it has
    /// served n steps, and at every iteration from the third on; the second iteration, which
    /// usually only confirms convergence, reuses it (a chord step: same tests, same tolerances).
    pub max_tangent_age_steps: u32,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            correction_rel_tol: 1e-12,
            correction_abs_tol_m: 1e-16,
            residual_tol: 1e-8,
            max_tangent_age_steps: 1,
        }
    }
}

impl NewtonOptions {
    /// Most steps a Newton matrix may be reused for.
    pub const MAX_TANGENT_AGE_STEPS: u32 = 1 << 20;

    /// Checks every option against its range.
    pub fn validate(&self) -> Result<(), SolverError> {
        if !(1..=1000).contains(&self.max_iterations) {
            return Err(SolverError::OutOfRange {
                parameter: "Newton max_iterations",
                value: f64::from(self.max_iterations),
                range: "[1, 1000]",
            });
        }
        if self.max_tangent_age_steps > Self::MAX_TANGENT_AGE_STEPS {
            return Err(SolverError::OutOfRange {
                parameter: "Newton max_tangent_age_steps",
                value: f64::from(self.max_tangent_age_steps),
                range: "[0, 1048576]",
            });
        }
        for (parameter, value) in [
            ("Newton correction_rel_tol", self.correction_rel_tol),
            ("Newton correction_abs_tol_m", self.correction_abs_tol_m),
            ("Newton residual_tol", self.residual_tol),
        ] {
            if !(value > 0.0 && value < 1.0) {
                return Err(SolverError::OutOfRange { parameter, value, range: "(0, 1)" });
            }
        }
        Ok(())
    }
}

/// How a converged step went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Newton iterations used (each is one force evaluation and one solve).
    pub iterations: u32,
    /// `|beta dt^2 da|_inf` of the last correction (m).
    pub correction_m: f64,
    /// `|r|_inf / force_scale` of the residual the last correction was computed from.
    pub scaled_residual: f64,
}

/// The Newton matrix the system holds, as far as the stepper knows.
#[derive(Debug, Clone, Copy)]
struct Tangent {
    /// The last `force_and_tangent` succeeded and no step has failed since.
    valid: bool,
    /// Steps it has served.
    age: u32,
    /// The weights it was built with.
    weights: NewtonWeights,
}

/// A Newmark-beta, HHT-alpha or generalised-alpha integrator of one [`SecondOrderSystem`].
#[derive(Debug, Clone)]
pub struct NewmarkStepper {
    coefficients: SchemeCoefficients,
    options: NewtonOptions,
    time_s: f64,
    u: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    /// f(t, u, v) at the accepted state: the alpha schemes weight it into the next step.
    force: Vec<f64>,
    /// The diagonal mass, fixed at construction (the contract's mass is constant).
    mass: Vec<f64>,
    u_trial: Vec<f64>,
    v_trial: Vec<f64>,
    a_trial: Vec<f64>,
    force_trial: Vec<f64>,
    /// Right-hand side of the Newton solve, overwritten by the correction da.
    rhs: Vec<f64>,
    /// The old-state part of the residual, alpha_m M a - alpha_f f, fixed within a step (alpha schemes only).
    history: Vec<f64>,
    tangent: Tangent,
    /// The step runs compiled for x86-64-v3 (AVX2, FMA).
    wide_simd: bool,
}

// The loops live in functions of slices: distinct `&mut` arguments tell the compiler that they
// do not overlap, so it vectorises them without run-time overlap checks. Each loop does the
// first `len % 4` entries one by one, then blocks of four written as four-lane expressions: a
// system that keeps a few scalar unknowns first and vectors after them (the bearing: ring x, y,
// then the balls) then reads and writes the same 32-byte blocks as the stepper, so every load is
// forwarded from one store (a load that spans two stores waits for both to reach the cache).
// The reductions keep the max and the sum of |x| per lane; the sum turns non-finite when any x
// is NaN or infinite (or when it overflows, which the slow path then tells apart).

/// Entries per block of the loops.
const LANES: usize = 4;

/// Four lanes.
type Lanes = [f64; LANES];

/// `f` applied lane by lane.
#[inline(always)]
fn lanes(f: impl Fn(usize) -> f64) -> Lanes {
    [f(0), f(1), f(2), f(3)]
}

/// The larger of two non-negative numbers (one `maxsd`/`maxpd`; NaN is caught by the sums instead).
#[inline(always)]
fn larger(x: f64, y: f64) -> f64 {
    if x > y { x } else { y }
}

/// Running max and sum of |x|: one lane for the head, four for the blocks.
#[derive(Clone, Copy)]
struct Reduction {
    max: f64,
    sum: f64,
    max4: Lanes,
    sum4: Lanes,
}

impl Reduction {
    const ZERO: Self = Self { max: 0.0, sum: 0.0, max4: [0.0; LANES], sum4: [0.0; LANES] };

    #[inline(always)]
    fn add(&mut self, x: f64) {
        let a = x.abs();
        self.max = larger(a, self.max);
        self.sum += a;
    }

    #[inline(always)]
    fn add4(&mut self, x: Lanes) {
        let a = lanes(|l| x[l].abs());
        self.max4 = lanes(|l| larger(a[l], self.max4[l]));
        self.sum4 = lanes(|l| self.sum4[l] + a[l]);
    }

    /// (max |x|, sum |x|).
    #[inline(always)]
    fn finish(self) -> (f64, f64) {
        let (m, s) = (self.max4, self.sum4);
        (larger(self.max, larger(larger(m[0], m[1]), larger(m[2], m[3]))), self.sum + ((s[0] + s[1]) + (s[2] + s[3])))
    }
}

/// The scalar head and the blocks of four of a slice.
#[inline(always)]
fn split(x: &[f64]) -> (&[f64], &[Lanes]) {
    let (head, body) = x.split_at(x.len() % LANES);
    (head, body.as_chunks::<LANES>().0)
}

/// [`split`] of a mutable slice.
#[inline(always)]
fn split_mut(x: &mut [f64]) -> (&mut [f64], &mut [Lanes]) {
    let (head, body) = x.split_at_mut(x.len() % LANES);
    (head, body.as_chunks_mut::<LANES>().0)
}

/// The predictor a+ = a (with it the Newmark update is the Taylor step whatever beta and gamma
/// are), into (ut, vt, at).
#[inline(always)]
fn predict(ut: &mut [f64], vt: &mut [f64], at: &mut [f64], u: &[f64], v: &[f64], a: &[f64], dt: f64) {
    let half_dt2 = 0.5 * dt * dt;
    let n = ut.len();
    let (ut, vt, at) = (split_mut(ut), split_mut(&mut vt[..n]), split_mut(&mut at[..n]));
    let (u, v, a) = (split(&u[..n]), split(&v[..n]), split(&a[..n]));
    let h = ut.0.len();
    let (vth, ath, uh, vh, ah) = (&mut vt.0[..h], &mut at.0[..h], &u.0[..h], &v.0[..h], &a.0[..h]);
    for i in 0..h {
        ut.0[i] = uh[i] + dt * vh[i] + half_dt2 * ah[i];
        vth[i] = vh[i] + dt * ah[i];
        ath[i] = ah[i];
    }
    let b = ut.1.len();
    let (vtb, atb, ub, vb, ab) = (&mut vt.1[..b], &mut at.1[..b], &u.1[..b], &v.1[..b], &a.1[..b]);
    for j in 0..b {
        let (u, v, a) = (ub[j], vb[j], ab[j]);
        ut.1[j] = lanes(|l| u[l] + dt * v[l] + half_dt2 * a[l]);
        vtb[j] = lanes(|l| v[l] + dt * a[l]);
        atb[j] = a;
    }
}

/// The old-state part of an alpha scheme's residual, alpha_m M a - alpha_f f (not a hot loop).
#[inline(always)]
fn history_terms(history: &mut [f64], mass: &[f64], a: &[f64], force: &[f64], alpha_m: f64, alpha_f: f64) {
    let n = history.len();
    let (m, a, f) = (&mass[..n], &a[..n], &force[..n]);
    for i in 0..n {
        history[i] = alpha_m * m[i] * a[i] - alpha_f * f[i];
    }
}

/// Writes -r = f+ - M a+ (Newmark-beta) into `rhs`; returns max and sum of |r|.
#[inline(always)]
fn negative_residual(rhs: &mut [f64], force: &[f64], mass: &[f64], accel: &[f64]) -> (f64, f64) {
    let n = rhs.len();
    let (r, f, m, a) = (split_mut(rhs), split(&force[..n]), split(&mass[..n]), split(&accel[..n]));
    let mut reduction = Reduction::ZERO;
    let h = r.0.len();
    let (fh, mh, ah) = (&f.0[..h], &m.0[..h], &a.0[..h]);
    for i in 0..h {
        let x = fh[i] - mh[i] * ah[i];
        r.0[i] = x;
        reduction.add(x);
    }
    let b = r.1.len();
    let (fb, mb, ab) = (&f.1[..b], &m.1[..b], &a.1[..b]);
    for j in 0..b {
        let (f, m, a) = (fb[j], mb[j], ab[j]);
        let x = lanes(|l| f[l] - m[l] * a[l]);
        r.1[j] = x;
        reduction.add4(x);
    }
    reduction.finish()
}

/// Writes -r = (1 - alpha_f) f+ - (1 - alpha_m) M a+ - history into `rhs`; returns max and sum
/// of |r| (not a hot loop: the default scheme takes the one above).
#[inline(always)]
fn negative_residual_alpha(
    rhs: &mut [f64],
    force: &[f64],
    mass: &[f64],
    accel: &[f64],
    history: &[f64],
    mass_weight: f64,
    force_weight: f64,
) -> (f64, f64) {
    let n = rhs.len();
    let (f, m, a, h) = (&force[..n], &mass[..n], &accel[..n], &history[..n]);
    let mut reduction = Reduction::ZERO;
    for i in 0..n {
        let r = force_weight * f[i] - mass_weight * m[i] * a[i] - h[i];
        rhs[i] = r;
        reduction.add(r);
    }
    reduction.finish()
}

/// Applies the correction da to (u, v, a); returns max and sum of |da|.
#[inline(always)]
fn correct(ut: &mut [f64], vt: &mut [f64], at: &mut [f64], da: &[f64], beta_dt2: f64, gamma_dt: f64) -> (f64, f64) {
    let n = ut.len();
    let (ut, vt, at, da) = (split_mut(ut), split_mut(&mut vt[..n]), split_mut(&mut at[..n]), split(&da[..n]));
    let mut correction = Reduction::ZERO;
    let h = ut.0.len();
    let (vth, ath, dh) = (&mut vt.0[..h], &mut at.0[..h], &da.0[..h]);
    for i in 0..h {
        let d = dh[i];
        ut.0[i] += beta_dt2 * d;
        vth[i] += gamma_dt * d;
        ath[i] += d;
        correction.add(d);
    }
    let b = ut.1.len();
    let (vtb, atb, db) = (&mut vt.1[..b], &mut at.1[..b], &da.1[..b]);
    for j in 0..b {
        let (d, u, v, a) = (db[j], ut.1[j], vtb[j], atb[j]);
        ut.1[j] = lanes(|l| u[l] + beta_dt2 * d[l]);
        vtb[j] = lanes(|l| v[l] + gamma_dt * d[l]);
        atb[j] = lanes(|l| a[l] + d[l]);
        correction.add4(d);
    }
    correction.finish()
}

/// Sum of |x| over three slices: non-finite when any x is NaN or infinite (or it overflows).
#[inline(always)]
fn abs_sum(x: &[f64], y: &[f64], z: &[f64]) -> f64 {
    let mut reduction = Reduction::ZERO;
    for s in [x, y, z] {
        let (head, blocks) = split(s);
        head.iter().for_each(|x| reduction.add(*x));
        blocks.iter().for_each(|x| reduction.add4(*x));
    }
    reduction.finish().1
}

/// The first index whose value is NaN or infinite.
fn first_non_finite(values: &[f64]) -> Option<usize> {
    values.iter().position(|x| !x.is_finite())
}

impl NewmarkStepper {
    /// Starts at (t0, u0, v0) with the consistent acceleration a0 = M^-1 f(t0, u0, v0).
    pub fn new<S: SecondOrderSystem>(
        system: &mut S,
        scheme: Scheme,
        options: NewtonOptions,
        t0: f64,
        u0: &[f64],
        v0: &[f64],
    ) -> Result<Self, SolverError> {
        let coefficients = scheme.coefficients()?;
        options.validate()?;
        let dofs = system.dofs();
        for (what, len) in [("u0", u0.len()), ("v0", v0.len()), ("mass diagonal", system.mass_diagonal().len())] {
            if len != dofs {
                return Err(SolverError::DofMismatch { what, len, dofs });
            }
        }
        if !t0.is_finite() {
            return Err(SolverError::OutOfRange { parameter: "initial time", value: t0, range: "finite" });
        }
        if let Some(dof) = first_non_finite(u0).or_else(|| first_non_finite(v0)) {
            return Err(SolverError::NonFinite { time_s: t0, dof });
        }
        let mass = system.mass_diagonal().to_vec();
        if let Some(dof) = mass.iter().position(|m| !(*m > 0.0 && m.is_finite())) {
            return Err(SolverError::InvalidMass { dof, mass_kg: mass[dof] });
        }
        for (parameter, value) in
            [("system displacement_scale", system.displacement_scale()), ("system force_scale", system.force_scale())]
        {
            if !(value > 0.0 && value.is_finite()) {
                return Err(SolverError::OutOfRange { parameter, value, range: "(0, inf)" });
            }
        }
        let mut force = vec![0.0; dofs];
        system.force(t0, u0, v0, &mut force)?;
        if let Some(dof) = first_non_finite(&force) {
            return Err(SolverError::NonFinite { time_s: t0, dof });
        }
        let a: Vec<f64> = force.iter().zip(&mass).map(|(f, m)| f / m).collect();
        if let Some(dof) = first_non_finite(&a) {
            return Err(SolverError::NonFinite { time_s: t0, dof });
        }
        Ok(Self {
            coefficients,
            options,
            time_s: t0,
            u: u0.to_vec(),
            v: v0.to_vec(),
            a,
            force,
            mass,
            u_trial: vec![0.0; dofs],
            v_trial: vec![0.0; dofs],
            a_trial: vec![0.0; dofs],
            force_trial: vec![0.0; dofs],
            rhs: vec![0.0; dofs],
            history: vec![0.0; dofs],
            tangent: Tangent {
                valid: false,
                age: 0,
                weights: NewtonWeights { mass: 0.0, damping: 0.0, stiffness: 0.0 },
            },
            wide_simd: x86_64_v3_available(),
        })
    }

    /// Advances by `dt` (s): predictor a+ = a, then Newton until both tolerances hold.
    ///
    /// Calls `system.accept_step` with the new state once converged. On error the stepper's
    /// state is unchanged (the system may be retried, e.g. with a smaller step).
    pub fn step<S: SecondOrderSystem>(&mut self, system: &mut S, dt: f64) -> Result<StepReport, SolverError> {
        let result = self.dispatch_step(system, dt);
        if result.is_err() {
            // The system's matrix may belong to a rejected state, or be half built.
            self.tangent.valid = false;
        }
        result
    }

    fn dispatch_step<S: SecondOrderSystem>(&mut self, system: &mut S, dt: f64) -> Result<StepReport, SolverError> {
        #[cfg(target_arch = "x86_64")]
        if self.wide_simd {
            // SAFETY: `wide_simd` is set only when the CPU reports AVX2 and FMA.
            return unsafe { self.step_wide(system, dt) };
        }
        self.step_body(system, dt)
    }

    /// [`step`](Self::step) compiled for x86-64-v3: the O(dofs) loops run on 256-bit registers.
    /// rustc never contracts a multiply and an add into an FMA, so the bits equal the baseline's.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn step_wide<S: SecondOrderSystem>(&mut self, system: &mut S, dt: f64) -> Result<StepReport, SolverError> {
        self.step_body(system, dt)
    }

    #[inline(always)]
    fn step_body<S: SecondOrderSystem>(&mut self, system: &mut S, dt: f64) -> Result<StepReport, SolverError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(SolverError::OutOfRange { parameter: "time step (s)", value: dt, range: "(0, inf)" });
        }
        let dofs = self.u.len();
        if system.dofs() != dofs {
            return Err(SolverError::DofMismatch { what: "system", len: system.dofs(), dofs });
        }
        let SchemeCoefficients { alpha_m, alpha_f, beta, gamma } = self.coefficients;
        // Newmark-beta has no old-state terms in its residual: r = M a+ - f+.
        let newmark = alpha_m == 0.0 && alpha_f == 0.0;
        let time_s = self.time_s + dt;
        let beta_dt2 = beta * dt * dt;
        let gamma_dt = gamma * dt;
        let mass_weight = 1.0 - alpha_m;
        let force_weight = 1.0 - alpha_f;
        let weights =
            NewtonWeights { mass: mass_weight, damping: force_weight * gamma_dt, stiffness: force_weight * beta_dt2 };

        predict(&mut self.u_trial, &mut self.v_trial, &mut self.a_trial, &self.u, &self.v, &self.a, dt);
        if !newmark {
            history_terms(&mut self.history, &self.mass, &self.a, &self.force, alpha_m, alpha_f);
        }

        let tolerance_m =
            self.options.correction_abs_tol_m.max(self.options.correction_rel_tol * system.displacement_scale());
        let residual_limit = self.options.residual_tol;
        let inverse_force_scale = 1.0 / system.force_scale();
        let mut scaled_residual = f64::INFINITY;
        let mut correction_m = f64::INFINITY;
        let max_age = self.options.max_tangent_age_steps;
        let reuse_at_first =
            max_age > 0 && self.tangent.valid && self.tangent.age < max_age && self.tangent.weights == weights;

        for iteration in 1..=self.options.max_iterations {
            let rebuild = max_age == 0 || iteration >= 3 || (iteration == 1 && !reuse_at_first);
            if rebuild {
                self.tangent.valid = false;
                system.force_and_tangent(time_s, &self.u_trial, &self.v_trial, weights, &mut self.force_trial)?;
                self.tangent = Tangent { valid: true, age: 0, weights };
            } else {
                system.force(time_s, &self.u_trial, &self.v_trial, &mut self.force_trial)?;
            }
            let (residual_max, residual_sum) = if newmark {
                negative_residual(&mut self.rhs, &self.force_trial, &self.mass, &self.a_trial)
            } else {
                negative_residual_alpha(
                    &mut self.rhs,
                    &self.force_trial,
                    &self.mass,
                    &self.a_trial,
                    &self.history,
                    mass_weight,
                    force_weight,
                )
            };
            // A NaN or infinity makes the sum non-finite; a finite sum that overflowed is re-checked value by value.
            if !residual_sum.is_finite()
                && let Some(dof) = first_non_finite(&self.rhs)
            {
                return Err(SolverError::NonFinite { time_s, dof });
            }
            scaled_residual = residual_max * inverse_force_scale;

            system.solve_in_place(&mut self.rhs)?;
            let (correction_max, correction_sum) =
                correct(&mut self.u_trial, &mut self.v_trial, &mut self.a_trial, &self.rhs, beta_dt2, gamma_dt);
            if !correction_sum.is_finite()
                && let Some(dof) = first_non_finite(&self.rhs)
            {
                return Err(SolverError::NonFinite { time_s, dof });
            }
            correction_m = beta_dt2 * correction_max;

            if correction_m <= tolerance_m && scaled_residual <= residual_limit {
                // Finite corrections of a finite state can still overflow it.
                if !abs_sum(&self.u_trial, &self.v_trial, &self.a_trial).is_finite() {
                    let (u, v, a) = (&self.u_trial, &self.v_trial, &self.a_trial);
                    let bad = (0..dofs).find(|&i| !(u[i].is_finite() && v[i].is_finite() && a[i].is_finite()));
                    if let Some(dof) = bad {
                        return Err(SolverError::NonFinite { time_s, dof });
                    }
                }
                std::mem::swap(&mut self.u, &mut self.u_trial);
                std::mem::swap(&mut self.v, &mut self.v_trial);
                std::mem::swap(&mut self.a, &mut self.a_trial);
                // The force of the last evaluation, one correction (<= tolerance_m) behind: its
                // error is the tangent times that correction, far below the residual tolerance.
                std::mem::swap(&mut self.force, &mut self.force_trial);
                self.time_s = time_s;
                self.tangent.age = self.tangent.age.saturating_add(1);
                system.accept_step(self.time_s, &self.u, &self.v, &self.a);
                return Ok(StepReport { iterations: iteration, correction_m, scaled_residual });
            }
        }
        Err(SolverError::NewtonNotConverged {
            time_s,
            iterations: self.options.max_iterations,
            scaled_residual,
            correction_m,
            tolerance_m,
        })
    }

    /// Simulated time of the state (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Generalised displacements u.
    pub fn displacement(&self) -> &[f64] {
        &self.u
    }

    /// Generalised velocities v.
    pub fn velocity(&self) -> &[f64] {
        &self.v
    }

    /// The scheme's acceleration variable a. For Newmark-beta it is M^-1 f at the state; for the
    /// alpha schemes it is the algorithmic acceleration, a second-order estimate of the
    /// acceleration at t + (alpha_m - alpha_f) dt, so use [`equilibrium_acceleration`](Self::equilibrium_acceleration) for output.
    pub fn acceleration(&self) -> &[f64] {
        &self.a
    }

    /// The force f(t, u, v) at the state (from the last Newton evaluation).
    pub fn force(&self) -> &[f64] {
        &self.force
    }

    /// M^-1 f(t, u, v) for one degree of freedom: the acceleration at the state itself, second
    /// order in dt for every scheme.
    pub fn equilibrium_acceleration(&self, dof: usize) -> f64 {
        self.force[dof] / self.mass[dof]
    }

    /// The scheme's coefficients in use.
    pub fn coefficients(&self) -> SchemeCoefficients {
        self.coefficients
    }

    /// Newton's options in use.
    pub fn options(&self) -> NewtonOptions {
        self.options
    }

    /// Number of degrees of freedom.
    pub fn dofs(&self) -> usize {
        self.u.len()
    }
}

#[cfg(test)]
#[path = "newmark_tests.rs"]
mod tests;
