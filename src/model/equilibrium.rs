//! The static start: f(0, u, v = 0) = 0 by damped Newton from a rigid-ring Stribeck guess (MODEL.md §2).
//!
//! With v = 0 the rolling term rho omega_c e_t stays in the inner deflection rate, so the race
//! contacts keep the small Kramer force it causes; edge contacts use their elastic part only.
//! A ball whose weight beats its centrifugal force and that the ring does not touch has no
//! static position: it rests on the outer race with no load and is held out of the Newton system.

use super::bearing_model::BearingModel;
use super::error::ModelError;
use super::system::{BearingSystem, FIRST_BALL, RING_X, RING_Y};
use crate::solver::{NewmarkStepper, NewtonOptions, NewtonWeights, Scheme, SolverError, SystemError};
use std::f64::consts::PI;

/// Largest Newton step (m) in any degree of freedom.
pub const STATIC_STEP_LIMIT_M: f64 = 2e-6;
/// Converged when |f|_2 / F_scale is at most this.
pub const STATIC_TOLERANCE: f64 = 1e-10;
/// Newton iterations before giving up.
pub const STATIC_MAX_ITERATIONS: usize = 100;
/// Stribeck's load-distribution factor: Q_max = 4.37 F_r / Z.
const STRIBECK_FACTOR: f64 = 4.37;

/// The static equilibrium and the figures derived from its tangent.
#[derive(Debug, Clone, PartialEq)]
pub struct StaticState {
    /// u = (x, y, rho_1 .. rho_Z) at equilibrium (m).
    pub displacement: Vec<f64>,
    /// Ball-to-inner-race loads (N).
    pub inner_loads_n: Vec<f64>,
    /// Ball-to-outer-race loads (N).
    pub outer_loads_n: Vec<f64>,
    /// Ball-to-edge loads (E-, E+) with the `edge` model (N).
    pub edge_loads_n: Vec<[f64; 2]>,
    /// Balls resting on the outer race without load, held out of the Newton system.
    pub resting_balls: Vec<bool>,
    /// |(x, y)|: how far the ring centre moved (m).
    pub ring_deflection_m: f64,
    /// Newton iterations used.
    pub iterations: usize,
    /// Final residual |f|_2 / F_scale.
    pub residual: f64,
    /// f_ball = sqrt(max_j K_t,jj / m_b) / (2 pi): the ball-between-races mode (Hz).
    pub ball_mode_hz: f64,
    /// The two ring modes of the static tangent, lower first (Hz).
    pub ring_modes_hz: [f64; 2],
}

impl StaticState {
    /// The initial velocities of a run: zero.
    pub fn initial_velocity(&self) -> Vec<f64> {
        vec![0.0; self.displacement.len()]
    }

    /// The largest load on any ball, inner or outer contact or edges (N).
    pub fn most_loaded_ball_n(&self) -> f64 {
        let edges = self.edge_loads_n.iter().map(|e| e[0] + e[1]);
        self.inner_loads_n.iter().chain(&self.outer_loads_n).copied().chain(edges).fold(0.0, f64::max)
    }

    /// dt_max = 1/(2 pi f_ball): the largest internal step that resolves the ball mode (s).
    pub fn max_time_step_s(&self) -> f64 {
        if self.ball_mode_hz > 0.0 { 1.0 / (2.0 * PI * self.ball_mode_hz) } else { f64::INFINITY }
    }

    /// Refuses a step that does not resolve the ball-between-races mode (MODEL.md §6).
    pub fn check_time_step(&self, time_step_s: f64) -> Result<(), ModelError> {
        let max_time_step_s = self.max_time_step_s();
        if time_step_s > max_time_step_s {
            Err(ModelError::TimeStepTooLarge { time_step_s, max_time_step_s, ball_mode_hz: self.ball_mode_hz })
        } else {
            Ok(())
        }
    }

    /// The envelope band for the spectrum tests: [0.5 f_ring,min, 2.5 f_ring,max] (Hz).
    pub fn envelope_band_hz(&self) -> (f64, f64) {
        (0.5 * self.ring_modes_hz[0], 2.5 * self.ring_modes_hz[1])
    }
}

fn static_error(e: SystemError, iteration: usize) -> ModelError {
    match e {
        SystemError::NonFinite { dof, .. } => ModelError::StaticNonFinite { iteration, dof },
        SystemError::Singular { dof, pivot, .. } => ModelError::StaticSingular { iteration, dof, pivot },
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl BearingModel {
    /// The force the static residual is scaled by: the radial load, or the weight when larger (N).
    fn static_force_scale(&self) -> f64 {
        let k = &self.constants;
        k.load_x.hypot(k.load_y).max(k.ring_mass * k.gravity).max(1.0)
    }

    /// The outer-race sink a ball rests at: with edge contacts, the curvature-limited depth.
    fn resting_sink(&self, system: &BearingSystem, j: usize) -> f64 {
        match &system.defect {
            Some(d) if d.edge.is_some() && system.frame.in_span.contains(&j) => {
                let limit = d.shape.pivot.max_depth_m(d.instant.size_m).min(d.shape.depth_m);
                if matches!(d.shape.location, super::params::DefectLocation::Outer { .. }) { limit } else { 0.0 }
            }
            _ => system.frame.sink_outer[j],
        }
    }

    /// The mass weight (1/s^2) of the static continuation: mu m_ring is the linearised series
    /// stiffness of one ball carrying Stribeck's Q_max (at least 1 N).
    fn continuation_mass_weight(&self) -> f64 {
        let k = &self.constants;
        let series = self.contact_stiffness().series_n_per_m1_5();
        let q_max = (STRIBECK_FACTOR * self.static_force_scale() / k.balls as f64).max(1.0);
        1.5 * series.powf(2.0 / 3.0) * q_max.cbrt() / k.ring_mass
    }

    /// Rigid-ring Stribeck guess: ring along the load, each ball on the outer race with its share.
    fn stribeck_guess(&self, system: &BearingSystem) -> Vec<f64> {
        let k = &self.constants;
        let stiffness = self.contact_stiffness();
        let series = stiffness.series_n_per_m1_5();
        let gamma = 2.0 * k.half_clearance;
        // The ring carries the load, its weight and the unbalance at t = 0.
        let (fx, fy) = (system.frame.applied_x, system.frame.applied_y);
        let load = fx.hypot(fy);
        let direction = fy.atan2(fx);
        let z = k.balls as f64;
        let ring_shift = (STRIBECK_FACTOR * load / (z * series)).powf(2.0 / 3.0) + gamma;
        let mut u = vec![0.0; k.balls + 2];
        u[RING_X] = ring_shift * direction.cos();
        u[RING_Y] = ring_shift * direction.sin();
        let pitch_radius = 0.5 * (k.inner_radius + k.outer_radius);
        let centrifugal = k.ball_mass * k.cage_rate * k.cage_rate * pitch_radius;
        for j in 0..k.balls {
            let psi = system.cage.angles.angle[j] - direction;
            let overlap = (ring_shift * psi.cos() - gamma).max(0.0);
            let q = (series * overlap.powf(1.5)).max(centrifugal);
            u[FIRST_BALL + j] = k.outer_radius - k.ball_radius
                + k.half_clearance
                + self.resting_sink(system, j)
                + (q / k.k_outer).powf(2.0 / 3.0);
        }
        u
    }

    /// Marks the balls that rest without load and puts them on the outer race; true if the set changed.
    fn update_resting(&self, system: &mut BearingSystem, u: &mut [f64]) -> bool {
        let k = self.constants;
        let mut changed = false;
        for j in 0..k.balls {
            let rest = k.outer_radius - k.ball_radius + k.half_clearance + self.resting_sink(system, j);
            let body = system.frame.centrifugal[j] * rest - system.frame.gravity[j];
            let (c, s) = (system.cage.angles.cos[j], system.cage.angles.sin[j]);
            let inner_gap = (rest * c - u[RING_X]).hypot(rest * s - u[RING_Y]);
            let inner_deflection = k.inner_reach() - inner_gap - system.frame.sink_inner[j];
            let resting = body <= 0.0 && inner_deflection <= 0.0;
            if resting {
                u[FIRST_BALL + j] = rest;
            }
            changed |= resting != system.frozen[j];
            system.frozen[j] = resting;
        }
        system.any_frozen = system.frozen.iter().any(|&f| f);
        changed
    }

    /// Solves the static equilibrium at t = 0 and derives f_ball, dt_max and the ring modes.
    pub fn static_equilibrium(&self) -> Result<StaticState, ModelError> {
        let mut system = self.new_system();
        system.static_edges = true;
        let dofs = self.dofs();
        let scale = self.static_force_scale();
        let stiffness_only = NewtonWeights { mass: 0.0, damping: 0.0, stiffness: 1.0 };
        let rest = vec![0.0; dofs];
        let mut u = self.stribeck_guess(&system);
        let mut force = vec![0.0; dofs];
        let mut step = vec![0.0; dofs];
        let mut trial = vec![0.0; dofs];
        let mut residual = f64::INFINITY;
        // Weight of the mass in the Newton matrix K_t + mu M: zero (plain Newton) unless the
        // ring touches no ball and K_t is singular; then a pseudo-time step (see below).
        let mut mu = 0.0;
        let continuation = self.continuation_mass_weight();
        for iteration in 0..STATIC_MAX_ITERATIONS {
            self.update_resting(&mut system, &mut u);
            let weights = NewtonWeights { mass: mu, ..stiffness_only };
            match system.evaluate::<true>(0.0, &u, &rest, weights, &mut force) {
                Ok(()) => {}
                // Without a contact the ring has no stiffness: K_t + mu M with mu M as stiff as
                // one loaded contact moves it along the net force until balls take the load
                // (pseudo-transient continuation); mu shrinks back to zero as it converges.
                Err(SystemError::Singular { .. }) if mu == 0.0 => {
                    mu = continuation;
                    let weights = NewtonWeights { mass: mu, ..stiffness_only };
                    system
                        .evaluate::<true>(0.0, &u, &rest, weights, &mut force)
                        .map_err(|e| static_error(e, iteration))?;
                }
                Err(e) => return Err(static_error(e, iteration)),
            }
            residual = norm(&force) / scale;
            if residual <= STATIC_TOLERANCE {
                return Ok(self.finish(&system, u, iteration, residual));
            }
            // K_t = -df/du, so f(u + du) ~ f - K_t du = 0 at du = K_t^-1 f.
            step.copy_from_slice(&force);
            system.jac.solve(&mut step);
            let largest = step.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            if !largest.is_finite() {
                let dof = step.iter().position(|x| !x.is_finite()).unwrap_or(0);
                return Err(ModelError::StaticNonFinite { iteration, dof });
            }
            let mut lambda = if largest > STATIC_STEP_LIMIT_M { STATIC_STEP_LIMIT_M / largest } else { 1.0 };
            loop {
                for ((t, x), d) in trial.iter_mut().zip(&u).zip(&step) {
                    *t = x + lambda * d;
                }
                system
                    .evaluate::<false>(0.0, &trial, &rest, stiffness_only, &mut force)
                    .map_err(|e| static_error(e, iteration))?;
                let r = norm(&force) / scale;
                if r < residual || lambda * largest < 1e-15 {
                    break;
                }
                lambda *= 0.5;
            }
            u.copy_from_slice(&trial);
            if mu > 0.0 {
                mu = if mu > 1e-12 * continuation { 0.25 * mu } else { 0.0 };
            }
        }
        Err(ModelError::StaticNotConverged { iterations: STATIC_MAX_ITERATIONS, residual })
    }

    /// The static state from a converged system (its tangent evaluated at `u`).
    fn finish(&self, system: &BearingSystem, u: Vec<f64>, iterations: usize, residual: f64) -> StaticState {
        let k = &self.constants;
        let jac = &system.jac;
        let active = |j: &usize| !system.frozen[*j];
        let stiffest = (0..k.balls).filter(active).map(|j| jac.diag[j]).fold(0.0f64, f64::max);
        let ball_mode_hz = (stiffest / k.ball_mass).sqrt() / (2.0 * PI);
        // Dynamic condensation of the balls onto the ring: S(l) = R - sum B_j C_j / (d_j - l m_b),
        // iterated to a fixed point for each ring eigenvalue l = omega^2.
        let mut ring_modes_hz = [0.0; 2];
        for (mode, out) in ring_modes_hz.iter_mut().enumerate() {
            let mut lambda = 0.0f64;
            for _ in 0..8 {
                let [mut sxx, mut sxy, mut syx, mut syy] = jac.ring;
                for j in (0..k.balls).filter(active) {
                    let d = jac.diag[j] - lambda * k.ball_mass;
                    sxx -= jac.ring_ball_x[j] * jac.ball_ring_x[j] / d;
                    sxy -= jac.ring_ball_x[j] * jac.ball_ring_y[j] / d;
                    syx -= jac.ring_ball_y[j] * jac.ball_ring_x[j] / d;
                    syy -= jac.ring_ball_y[j] * jac.ball_ring_y[j] / d;
                }
                let half_trace = 0.5 * (sxx + syy) / k.ring_mass;
                let det = (sxx * syy - sxy * syx) / (k.ring_mass * k.ring_mass);
                let root = (half_trace * half_trace - det).max(0.0).sqrt();
                lambda = if mode == 0 { half_trace - root } else { half_trace + root };
            }
            *out = lambda.max(0.0).sqrt() / (2.0 * PI);
        }
        StaticState {
            ring_deflection_m: u[RING_X].hypot(u[RING_Y]),
            displacement: u,
            inner_loads_n: system.scratch.inner_load.clone(),
            outer_loads_n: system.scratch.outer_load.clone(),
            edge_loads_n: system.scratch.edge_load.clone(),
            resting_balls: system.frozen.clone(),
            iterations,
            residual,
            ball_mode_hz,
            ring_modes_hz,
        }
    }

    /// The system a run steps: starts at `state` (its edge contacts compliant where closed).
    pub fn system(&self, state: &StaticState) -> BearingSystem {
        let mut system = self.new_system();
        system.set_scales(state.ring_deflection_m.max(1e-6), self.static_force_scale());
        if state.displacement.len() == self.dofs() {
            system.seed_edge_states(&state.displacement);
        }
        system
    }

    /// The system at `state` and a stepper starting there at rest at t = 0: where every run starts.
    pub fn start_at_rest(
        &self,
        state: &StaticState,
        scheme: Scheme,
        options: NewtonOptions,
    ) -> Result<(BearingSystem, NewmarkStepper), SolverError> {
        let mut system = self.system(state);
        let stepper =
            NewmarkStepper::new(&mut system, scheme, options, 0.0, &state.displacement, &state.initial_velocity())?;
        Ok((system, stepper))
    }
}
