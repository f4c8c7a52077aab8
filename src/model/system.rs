//! The bearing as a second-order system `M a = f(t, u, v)` for the Newmark steppers (MODEL.md §2, §6).
//!
//! State `u = (x, y, rho_1 .. rho_Z)`: the ring centre and each ball's radial position. One pass
//! over the balls evaluates the force and the arrowhead Newton matrix together; everything that
//! depends on time only (ball angles with their cos/sin, gravity, defect sinks, the applied load)
//! is computed once per new `t` and reused by the Newton iterations at that `t`.

use super::arrowhead::Arrowhead;
use super::cage::{CageAngles, Phase};
use super::contact::{self, ContactKinematics, ContactLoad, ContactTerms, Weights};
use super::defect::{DefectInstant, DefectShape, wrap_angle};
use super::edge::{EdgeContact, EdgeLaw};
use super::evolution::{SizeLaw, SizeSample};
use super::lanes::{F8, Real};
use super::params::DefectLocation;
use super::slip::Slip;
use super::speed::{SpeedSample, SpeedSchedule};
use crate::solver::{NewtonWeights, SecondOrderSystem, SystemError, x86_64_v3_available};
use std::f64::consts::PI;

/// Index of the ring's x displacement in the state vector.
pub const RING_X: usize = 0;
/// Index of the ring's y displacement in the state vector.
pub const RING_Y: usize = 1;
/// Index of ball 1's radial position in the state vector.
pub const FIRST_BALL: usize = 2;

/// The resolved constants of a bearing model (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Constants {
    pub balls: usize,
    pub ball_radius: f64,
    pub half_clearance: f64,
    pub inner_radius: f64,
    pub outer_radius: f64,
    pub k_inner: f64,
    pub k_outer: f64,
    pub contact_damping: f64,
    pub ring_mass: f64,
    pub ball_mass: f64,
    pub support_damping: f64,
    pub cage_rate: f64,
    /// omega_c / omega_s = (1 - g)/2: the cage angle is this times the shaft angle.
    pub cage_ratio: f64,
    pub shaft_rate: f64,
    pub load_x: f64,
    pub load_y: f64,
    pub unbalance: f64,
    pub gravity: f64,
    pub cage_angle: f64,
}

impl Constants {
    /// rho + this - H_out is the outer deflection.
    pub fn outer_offset(&self) -> f64 {
        self.ball_radius - self.outer_radius - self.half_clearance
    }

    /// This - chi - H_in is the inner deflection.
    pub fn inner_reach(&self) -> f64 {
        self.inner_radius + self.ball_radius - self.half_clearance
    }

    /// The edge reach: r_b - gamma_0/2 minus the distance to an edge is its deflection.
    pub fn edge_reach(&self) -> f64 {
        self.ball_radius - self.half_clearance
    }
}

/// A defect with its size history and, with the `edge` model, the edge contact states.
#[derive(Debug, Clone)]
pub(crate) struct DefectRuntime {
    pub shape: DefectShape,
    pub law: SizeLaw,
    pub sampled_at: f64,
    pub sample: SizeSample,
    pub instant: DefectInstant,
    pub edge: Option<EdgeLaw>,
    pub edge_states: Vec<[EdgeContact; 2]>,
    /// sin, cos of a fixed defect's centre angle.
    pub centre_sin_cos: (f64, f64),
    /// The rotating centre of an inner-race defect.
    pub centre_phase: Phase,
    /// Screening threshold on cos(alpha - theta_d) for the current span.
    pub candidate_cos: f64,
}

impl DefectRuntime {
    /// A defect before its first evaluation.
    pub fn new(shape: DefectShape, law: SizeLaw, edge: Option<EdgeLaw>, balls: usize, shaft_rate: f64) -> Self {
        let angle = match shape.location {
            DefectLocation::Outer { angle_rad } | DefectLocation::Inner { angle_rad } => angle_rad,
            DefectLocation::Ball => 0.0,
        };
        Self {
            centre_sin_cos: angle.sin_cos(),
            centre_phase: Phase::new(shaft_rate, angle),
            candidate_cos: 1.0,
            shape,
            law,
            sampled_at: f64::NEG_INFINITY,
            sample: SizeSample { size_m: 0.0, rate_m_per_s: 0.0 },
            instant: shape.instant(0.0, 0.0),
            edge,
            edge_states: vec![[EdgeContact::FRESH; 2]; balls],
        }
    }
}

/// A defect edge point and its velocity; relative to the ring centre for an inner-race defect.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct EdgePoint {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
}

/// Everything that depends on time only, for the last `t` evaluated.
#[derive(Debug, Clone)]
pub(crate) struct Frame {
    pub t: f64,
    pub gravity: Vec<f64>,
    pub centrifugal: Vec<f64>,
    pub sink_outer: Vec<f64>,
    pub sink_outer_rate: Vec<f64>,
    pub sink_inner: Vec<f64>,
    pub sink_inner_rate: Vec<f64>,
    pub applied_x: f64,
    pub applied_y: f64,
    pub in_span: Vec<usize>,
    /// Span position phi of each ball in `in_span` (indexed by ball).
    pub span_position: Vec<f64>,
    /// Balls whose sinks are nonzero (cleared at the next frame).
    pub touched: Vec<usize>,
    pub edges: [EdgePoint; 2],
    pub edges_on_ring: bool,
}

impl Frame {
    fn new(balls: usize) -> Self {
        Self {
            t: f64::NAN,
            gravity: vec![0.0; balls],
            centrifugal: vec![0.0; balls],
            sink_outer: vec![0.0; balls],
            sink_outer_rate: vec![0.0; balls],
            sink_inner: vec![0.0; balls],
            sink_inner_rate: vec![0.0; balls],
            applied_x: 0.0,
            applied_y: 0.0,
            in_span: Vec::with_capacity(balls),
            span_position: vec![0.0; balls],
            touched: Vec::with_capacity(balls),
            edges: [EdgePoint::default(); 2],
            edges_on_ring: false,
        }
    }
}

/// Per-ball results of the last evaluation that the reduction and diagnostics read.
#[derive(Debug, Clone)]
pub(crate) struct Scratch {
    pub inner_load: Vec<f64>,
    pub outer_load: Vec<f64>,
    pub edge_load: Vec<[f64; 2]>,
}

impl Scratch {
    fn new(balls: usize) -> Self {
        let z = || vec![0.0; balls];
        Self { inner_load: z(), outer_load: z(), edge_load: vec![[0.0; 2]; balls] }
    }
}

/// The bearing's equations of motion as a [`SecondOrderSystem`] for the Newmark steppers.
#[derive(Debug, Clone)]
pub struct BearingSystem {
    pub(crate) k: Constants,
    mass: Vec<f64>,
    pub(crate) cage: CageAngles,
    shaft: Phase,
    slip: Option<Slip>,
    /// A varying speed (MODEL.md §9); `None` keeps the constant-speed path, bit for bit.
    speed: Option<SpeedSchedule>,
    /// The speed at the last frame (variable speed only).
    speed_now: SpeedSample,
    slip_offset: Vec<f64>,
    slip_rate: Vec<f64>,
    spin_origin: f64,
    pub(crate) frame: Frame,
    pub(crate) defect: Option<DefectRuntime>,
    pub(crate) jac: Arrowhead,
    pub(crate) scratch: Scratch,
    /// The static state's edge law: elastic part only.
    pub(crate) static_edges: bool,
    /// Balls held out of the static Newton system (resting on the outer race, no load).
    pub(crate) frozen: Vec<bool>,
    pub(crate) any_frozen: bool,
    displacement_scale: f64,
    force_scale: f64,
    accepted_size_m: f64,
    wide_simd: bool,
}

/// The ring's state, broadcast into the ball loop.
#[derive(Debug, Clone, Copy)]
struct RingState {
    x: f64,
    y: f64,
    xd: f64,
    yd: f64,
}

/// The ball loop's inputs, one slice per quantity so that the loop vectorises.
struct BallInputs<'a> {
    rho: &'a [f64],
    rhod: &'a [f64],
    cos: &'a [f64],
    sin: &'a [f64],
    rate: &'a [f64],
    gravity: &'a [f64],
    centrifugal: &'a [f64],
    sink_outer: &'a [f64],
    sink_outer_rate: &'a [f64],
    sink_inner: &'a [f64],
    sink_inner_rate: &'a [f64],
}

/// The ring's totals over the balls: force and ring block of the Newton matrix.
#[derive(Debug, Clone, Copy, Default)]
struct RingSums {
    fx: f64,
    fy: f64,
    j: [f64; 4],
}

/// One ball's (or eight balls') share of the force and the Newton matrix.
struct BallTerms<T> {
    force: T,
    inner_load: T,
    outer_load: T,
    contact: ContactTerms<T>,
    diag: T,
}

/// The race contacts, centrifugal force and gravity of a ball, or of eight balls at once.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn ball_terms<T: Real>(
    k: &Constants,
    ring: RingState,
    w: Weights,
    (c, sn, ad): (T, T, T),
    (r, rd): (T, T),
    (gravity, centrifugal): (T, T),
    (sink_o, sink_o_rate): (T, T),
    (sink_i, sink_i_rate): (T, T),
) -> BallTerms<T> {
    let floor = T::splat(contact::MIN_DEFLECTION_FOR_SLOPE_M);
    let outer_deflection = r + T::splat(k.outer_offset()) - sink_o;
    let outer_root = outer_deflection.at_least(floor).sqrt();
    let (dx, dy) = (r * c - T::splat(ring.x), r * sn - T::splat(ring.y));
    let distance = (dx * dx + dy * dy).sqrt();
    let inner_deflection = T::splat(k.inner_reach()) - distance - sink_i;
    let inner_root = inner_deflection.at_least(floor).sqrt();
    // 1/|d| starts as soon as |d| is known, in parallel with the inner root: the force needs no
    // other reciprocal, so its chain is one square root shorter. The slopes share a second one.
    let inverse_distance = T::splat(1.0) / distance;
    let q = T::splat(1.0) / (outer_root * inner_root);
    let kin = contact::kinematics_from_distance(
        dx,
        dy,
        rd * c - r * ad * sn - T::splat(ring.xd),
        rd * sn + r * ad * c - T::splat(ring.yd),
        distance,
        inverse_distance,
    );
    let outer = contact::kramer_from_root(
        k.k_outer,
        k.contact_damping,
        outer_deflection,
        rd - sink_o_rate,
        outer_root,
        q * inner_root,
    );
    let inner = contact::kramer_from_root(
        k.k_inner,
        k.contact_damping,
        inner_deflection,
        -kin.separation_rate - sink_i_rate,
        inner_root,
        q * outer_root,
    );
    let t = contact::contact_terms::<T, true>(&kin, inner, c, sn, ad, w);
    let diag = t.j_ball_ball
        + T::splat(w.damping) * outer.rate_slope
        + T::splat(w.stiffness) * (outer.slope - centrifugal)
        + T::splat(w.mass * k.ball_mass);
    BallTerms {
        force: centrifugal * r - gravity - outer.force + t.ball,
        inner_load: inner.force,
        outer_load: outer.force,
        contact: t,
        diag,
    }
}

/// The fused force and tangent pass over the balls: eight at a time, then the remainder.
///
/// Eight lanes rather than four: two independent 256-bit chains hide the latency of the square
/// roots and the division that each lane's chain waits on.
///
/// Writes each ball's force, loads and Newton-matrix entries, and returns the ring's totals
/// (summed lane-wise, then across lanes: the same order on every CPU).
#[inline(always)]
fn ball_loop<const TANGENT: bool>(
    k: &Constants,
    ring: RingState,
    w: Weights,
    i: &BallInputs<'_>,
    force: &mut [f64],
    scratch: &mut Scratch,
    jac: &mut Arrowhead,
) -> RingSums {
    let n = i.rho.len();
    // Every slice cut to n up front, so that no access below needs its own bounds check.
    let i = &BallInputs {
        rho: &i.rho[..n],
        rhod: &i.rhod[..n],
        cos: &i.cos[..n],
        sin: &i.sin[..n],
        rate: &i.rate[..n],
        gravity: &i.gravity[..n],
        centrifugal: &i.centrifugal[..n],
        sink_outer: &i.sink_outer[..n],
        sink_outer_rate: &i.sink_outer_rate[..n],
        sink_inner: &i.sink_inner[..n],
        sink_inner_rate: &i.sink_inner_rate[..n],
    };
    let force = &mut force[..n];
    let (inner_load, outer_load) = (&mut scratch.inner_load[..n], &mut scratch.outer_load[..n]);
    let (ring_ball_x, ring_ball_y) = (&mut jac.ring_ball_x[..n], &mut jac.ring_ball_y[..n]);
    let (ball_ring_x, ball_ring_y) = (&mut jac.ball_ring_x[..n], &mut jac.ball_ring_y[..n]);
    let diag = &mut jac.diag[..n];
    let chunks = n / 8;
    let full = 8 * chunks;
    let zero = F8::splat(0.0);
    let (mut fx, mut fy, mut jr) = (zero, zero, [zero; 4]);
    for chunk in 0..chunks {
        let j = 8 * chunk;
        let at = |s: &[f64]| F8::load(s, j);
        let b = ball_terms::<F8>(
            k,
            ring,
            w,
            (at(i.cos), at(i.sin), at(i.rate)),
            (at(i.rho), at(i.rhod)),
            (at(i.gravity), at(i.centrifugal)),
            (at(i.sink_outer), at(i.sink_outer_rate)),
            (at(i.sink_inner), at(i.sink_inner_rate)),
        );
        b.force.store(force, j);
        b.inner_load.store(inner_load, j);
        b.outer_load.store(outer_load, j);
        fx = fx + b.contact.ring_x;
        fy = fy + b.contact.ring_y;
        if TANGENT {
            let c = &b.contact;
            jr = [jr[0] + c.j_xx, jr[1] + c.j_xy, jr[2] + c.j_yx, jr[3] + c.j_yy];
            c.j_x_ball.store(ring_ball_x, j);
            c.j_y_ball.store(ring_ball_y, j);
            c.j_ball_x.store(ball_ring_x, j);
            c.j_ball_y.store(ball_ring_y, j);
            b.diag.store(diag, j);
        }
    }
    let mut sums = RingSums { fx: fx.sum(), fy: fy.sum(), j: [jr[0].sum(), jr[1].sum(), jr[2].sum(), jr[3].sum()] };
    for j in full..n {
        let b = ball_terms::<f64>(
            k,
            ring,
            w,
            (i.cos[j], i.sin[j], i.rate[j]),
            (i.rho[j], i.rhod[j]),
            (i.gravity[j], i.centrifugal[j]),
            (i.sink_outer[j], i.sink_outer_rate[j]),
            (i.sink_inner[j], i.sink_inner_rate[j]),
        );
        force[j] = b.force;
        inner_load[j] = b.inner_load;
        outer_load[j] = b.outer_load;
        sums.fx += b.contact.ring_x;
        sums.fy += b.contact.ring_y;
        if TANGENT {
            let c = &b.contact;
            sums.j = [sums.j[0] + c.j_xx, sums.j[1] + c.j_xy, sums.j[2] + c.j_yx, sums.j[3] + c.j_yy];
            ring_ball_x[j] = c.j_x_ball;
            ring_ball_y[j] = c.j_y_ball;
            ball_ring_x[j] = c.j_ball_x;
            ball_ring_y[j] = c.j_ball_y;
            diag[j] = b.diag;
        }
    }
    sums
}

impl BearingSystem {
    /// A system at rest with no evaluation yet; `defect` and `slip` as resolved by the model.
    pub(crate) fn new(
        k: Constants,
        defect: Option<DefectRuntime>,
        slip: Option<Slip>,
        speed: Option<SpeedSchedule>,
    ) -> Self {
        let n = k.balls;
        let mut mass = vec![k.ball_mass; n + 2];
        mass[RING_X] = k.ring_mass;
        mass[RING_Y] = k.ring_mass;
        let mut system = Self {
            k,
            mass,
            cage: CageAngles::new(n, k.cage_rate, k.cage_angle),
            shaft: Phase::new(k.shaft_rate, 0.0),
            slip,
            speed,
            speed_now: SpeedSample { angle_rad: 0.0, rate_rad_per_s: k.shaft_rate, acceleration_rad_per_s2: 0.0 },
            slip_offset: vec![0.0; n],
            slip_rate: vec![0.0; n],
            spin_origin: 0.0,
            frame: Frame::new(n),
            defect,
            jac: Arrowhead::new(n),
            scratch: Scratch::new(n),
            static_edges: false,
            frozen: vec![false; n],
            any_frozen: false,
            displacement_scale: 1e-6,
            force_scale: 1.0,
            accepted_size_m: 0.0,
            wide_simd: x86_64_v3_available(),
        };
        // Constant without slip (the frame refreshes it with slip).
        for (c, rate) in system.frame.centrifugal.iter_mut().zip(&system.cage.rate) {
            *c = k.ball_mass * rate * rate;
        }
        system.update_frame(0.0);
        system.spin_origin = system.cage.angles.angle[0];
        system.frame.t = f64::NAN;
        system.update_frame(0.0);
        system.accepted_size_m = system.defect.as_ref().map_or(0.0, |d| d.sample.size_m);
        system
    }

    /// Sets the scales the stepper's convergence tests use.
    pub(crate) fn set_scales(&mut self, displacement_m: f64, force_n: f64) {
        self.displacement_scale = displacement_m;
        self.force_scale = force_n;
    }

    /// Runs the portable ball loop even on CPUs with AVX2 (to compare the two paths).
    pub fn use_portable_loop(&mut self) {
        self.wide_simd = false;
    }

    /// Whether the x86-64-v3 ball loop is in use.
    pub fn uses_wide_simd(&self) -> bool {
        self.wide_simd
    }

    /// Number of balls Z.
    pub fn balls(&self) -> usize {
        self.k.balls
    }

    /// The defect length Delta_l (m) at the last accepted step (0 for a healthy bearing): the
    /// `fault_size_mm` channel.
    pub fn fault_size_m(&self) -> f64 {
        self.accepted_size_m
    }

    /// Ball-to-inner-race loads (N) at the last evaluation.
    pub fn inner_loads_n(&self) -> &[f64] {
        &self.scratch.inner_load
    }

    /// Ball-to-outer-race loads (N) at the last evaluation.
    pub fn outer_loads_n(&self) -> &[f64] {
        &self.scratch.outer_load
    }

    /// Ball-to-edge loads (N) at the last evaluation, (E-, E+) per ball; zero outside the span.
    pub fn edge_loads_n(&self) -> &[[f64; 2]] {
        &self.scratch.edge_load
    }

    /// The force the balls put on the outer race at the last evaluation (N, x and y): MODEL.md
    /// §10's F_h = sum_j Q_o,j e_r,j, plus the reactions of an outer-race defect's edges. It reads
    /// the loads of that evaluation (no contact is evaluated again); `u` is the state it was at
    /// (the stepper's accepted state, one correction below tolerance from it), for the edges' normals.
    pub fn housing_force_n(&self, u: &[f64]) -> [f64; 2] {
        let n = self.k.balls;
        let angles = &self.cage.angles;
        let (mut fx, mut fy) = (0.0, 0.0);
        for ((q, c), s) in self.scratch.outer_load[..n].iter().zip(&angles.cos[..n]).zip(&angles.sin[..n]) {
            fx += q * c;
            fy += q * s;
        }
        if !self.frame.edges_on_ring {
            for &j in &self.frame.in_span {
                let r = u[FIRST_BALL + j];
                let (bx, by) = (r * angles.cos[j], r * angles.sin[j]);
                for (e, &load) in self.scratch.edge_load[j].iter().enumerate() {
                    if load == 0.0 {
                        continue;
                    }
                    // The edge pushes the ball along n_e = (b - E)/|b - E|; the ball pushes the race back.
                    let p = self.frame.edges[e];
                    let (dx, dy) = (bx - p.x, by - p.y);
                    let g = dx.hypot(dy);
                    if g > 0.0 {
                        fx -= load * dx / g;
                        fy -= load * dy / g;
                    }
                }
            }
        }
        [fx, fy]
    }

    /// The shaft speed omega_s (rad/s) at the last frame.
    pub fn shaft_rate_rad_per_s(&self) -> f64 {
        if self.speed.is_some() { self.speed_now.rate_rad_per_s } else { self.k.shaft_rate }
    }

    /// The integrated shaft angle Phi_s (rad) at the last frame.
    pub fn shaft_angle_rad(&self) -> f64 {
        if self.speed.is_some() { self.speed_now.angle_rad } else { self.k.shaft_rate * self.frame.t }
    }

    /// Computes everything that depends on time only, once per new `t`.
    #[inline(always)]
    pub(crate) fn update_frame(&mut self, t: f64) {
        // Newton's later iterations and the accepted state come back at the same t.
        if t != self.frame.t {
            self.refresh_frame(t);
        }
    }

    /// [`update_frame`](Self::update_frame) at a new `t`.
    fn refresh_frame(&mut self, t: f64) {
        let k = self.k;
        let n = k.balls;
        self.frame.t = t;
        if let Some(schedule) = &mut self.speed {
            let now = schedule.at(t);
            self.speed_now = now;
            let (cage_angle, cage_rate) = (k.cage_ratio * now.angle_rad, k.cage_ratio * now.rate_rad_per_s);
            let offsets = match &mut self.slip {
                Some(slip) => {
                    slip.offsets_at(t, &mut self.slip_offset, &mut self.slip_rate);
                    Some((&self.slip_offset[..], &self.slip_rate[..]))
                }
                None => None,
            };
            self.cage.update_variable(cage_angle, cage_rate, offsets);
            // omega_c(t): the centrifugal force follows the speed.
            for (c, rate) in self.frame.centrifugal[..n].iter_mut().zip(&self.cage.rate[..n]) {
                *c = k.ball_mass * rate * rate;
            }
        } else {
            self.refresh_cage_constant_speed(t);
        }
        self.refresh_loads_and_defect(t);
    }

    /// The cage at a constant speed: today's path, kept as it was so that it stays bit for bit.
    fn refresh_cage_constant_speed(&mut self, t: f64) {
        let k = self.k;
        let n = k.balls;
        match &mut self.slip {
            Some(slip) => {
                slip.offsets_at(t, &mut self.slip_offset, &mut self.slip_rate);
                self.cage.update(t, Some((&self.slip_offset, &self.slip_rate)));
                // Without slip every ball turns at omega_c and this never changes.
                for (c, rate) in self.frame.centrifugal[..n].iter_mut().zip(&self.cage.rate[..n]) {
                    *c = k.ball_mass * rate * rate;
                }
            }
            None => self.cage.update(t, None),
        }
    }

    /// Gravity, the applied load, unbalance and the defect's sinks at `t` (cage already moved).
    fn refresh_loads_and_defect(&mut self, t: f64) {
        let k = self.k;
        let n = k.balls;
        let variable = self.speed.is_some();
        let now = self.speed_now;
        let shaft_rate = if variable { now.rate_rad_per_s } else { k.shaft_rate };
        let f = &mut self.frame;
        let angles = &self.cage.angles;
        let weight = k.ball_mass * k.gravity;
        for (g, sin) in f.gravity[..n].iter_mut().zip(&angles.sin[..n]) {
            *g = weight * sin;
        }
        f.applied_x = k.load_x;
        f.applied_y = k.load_y - k.ring_mass * k.gravity;
        if k.unbalance != 0.0 {
            if variable {
                // m_u e [omega^2 (cos, sin)(Phi) + omegadot (sin, -cos)(Phi)] (MODEL.md §9).
                let (_, c, s) = self.shaft.update_angle(now.angle_rad);
                let radial = k.unbalance * now.rate_rad_per_s * now.rate_rad_per_s;
                let tangential = k.unbalance * now.acceleration_rad_per_s2;
                f.applied_x += radial * c + tangential * s;
                f.applied_y += radial * s - tangential * c;
            } else {
                let (_, c, s) = self.shaft.update(t);
                let amplitude = k.unbalance * k.shaft_rate * k.shaft_rate;
                f.applied_x += amplitude * c;
                f.applied_y += amplitude * s;
            }
        }
        f.in_span.clear();
        let Some(d) = &mut self.defect else { return };
        if t > d.sampled_at {
            let sample = d.law.sample(t);
            d.sampled_at = t;
            if sample != d.sample || d.instant.size_m != sample.size_m {
                d.instant = d.shape.instant(sample.size_m, sample.rate_m_per_s);
                // Balls with cos(alpha - theta_d) above this may be in the span (5 % margin).
                d.candidate_cos = (1.05 * d.instant.half_span_rad + 1e-6).min(PI).cos();
            }
            d.sample = sample;
        }
        for &j in &f.touched {
            // The edge loads of a ball that may have left the span: "zero outside the span".
            self.scratch.edge_load[j] = [0.0; 2];
            f.sink_outer[j] = 0.0;
            f.sink_outer_rate[j] = 0.0;
            f.sink_inner[j] = 0.0;
            f.sink_inner_rate[j] = 0.0;
        }
        f.touched.clear();
        let instant = d.instant;
        if instant.half_span_rad <= 0.0 {
            return;
        }
        let rates = &self.cage.rate;
        // Where the defect's centre is and how fast its race turns: the outer race stands still, the
        // inner race turns with the shaft; a ball defect meets both races, once each per spin.
        let (centre, cos_d, sin_d, race_rate, on_ring) = match d.shape.location {
            DefectLocation::Outer { angle_rad } => {
                let (sin_d, cos_d) = d.centre_sin_cos;
                (angle_rad, cos_d, sin_d, 0.0, false)
            }
            DefectLocation::Inner { angle_rad } => {
                let (centre, cos_d, sin_d) = if variable {
                    d.centre_phase.update_angle(now.angle_rad)
                } else {
                    let (_, cos_d, sin_d) = d.centre_phase.update(t);
                    (angle_rad + k.shaft_rate * t, cos_d, sin_d)
                };
                (centre, cos_d, sin_d, shaft_rate, true)
            }
            DefectLocation::Ball => {
                // Spin phase relative to the cage: the defect faces the outer race at 0, the inner at pi.
                let spin_ratio = k.outer_radius / k.ball_radius;
                let spin = spin_ratio * (angles.angle[0] - self.spin_origin);
                let spin_rate = spin_ratio * rates[0];
                let (h, h_rate) = d.shape.sink(&instant, wrap_angle(spin), spin_rate);
                f.sink_outer[0] = h;
                f.sink_outer_rate[0] = h_rate;
                let (h, h_rate) = d.shape.sink(&instant, wrap_angle(spin - PI), spin_rate);
                f.sink_inner[0] = h;
                f.sink_inner_rate[0] = h_rate;
                f.touched.push(0);
                return;
            }
        };
        // The balls in the span of a raceway defect, on whichever race it is.
        let (sink, sink_rate) = if on_ring {
            (&mut f.sink_inner, &mut f.sink_inner_rate)
        } else {
            (&mut f.sink_outer, &mut f.sink_outer_rate)
        };
        let (cos, sin) = (&angles.cos[..n], &angles.sin[..n]);
        for j in 0..n {
            // A cheap dot product screens the balls; the few candidates get the exact angle.
            if cos[j] * cos_d + sin[j] * sin_d > d.candidate_cos {
                let rel = wrap_angle(angles.angle[j] - centre);
                if rel.abs() <= instant.half_span_rad {
                    // The ball's angular rate relative to the race the defect is on.
                    let (h, h_rate) = d.shape.sink(&instant, rel, rates[j] - race_rate);
                    sink[j] = h;
                    sink_rate[j] = h_rate;
                    f.span_position[j] = rel / instant.half_span_rad;
                    f.touched.push(j);
                }
            }
        }
        if d.edge.is_none() || f.touched.is_empty() {
            return;
        }
        f.in_span.extend_from_slice(&f.touched);
        // Edge points E-, E+ and their velocities (the span widens as the defect grows).
        let (radius, centre_rate) = if on_ring { (k.inner_radius, shaft_rate) } else { (k.outer_radius, 0.0) };
        let half_rate = 0.5 * instant.size_rate_m_per_s / d.shape.span_radius_m;
        for (e, sign) in [(0usize, -1.0f64), (1, 1.0)] {
            let (s, c) = (centre + sign * instant.half_span_rad).sin_cos();
            let speed = radius * (centre_rate + sign * half_rate);
            f.edges[e] = EdgePoint { x: radius * c, y: radius * s, vx: -speed * s, vy: speed * c };
        }
        f.edges_on_ring = on_ring;
    }

    /// The separation kinematics of ball `j` to edge `e` at state (u, v).
    fn edge_kinematics(&self, j: usize, e: usize, u: &[f64], v: &[f64]) -> ContactKinematics {
        let (c, s, ad) = (self.cage.angles.cos[j], self.cage.angles.sin[j], self.cage.rate[j]);
        let (r, rd) = (u[FIRST_BALL + j], v[FIRST_BALL + j]);
        let p = self.frame.edges[e];
        let (mut dx, mut dy) = (r * c - p.x, r * s - p.y);
        let (mut ddx, mut ddy) = (rd * c - r * ad * s - p.vx, rd * s + r * ad * c - p.vy);
        if self.frame.edges_on_ring {
            dx -= u[RING_X];
            dy -= u[RING_Y];
            ddx -= v[RING_X];
            ddy -= v[RING_Y];
        }
        contact::kinematics(dx, dy, ddx, ddy)
    }

    /// The edge contacts of the balls inside the span: added to the force and the Newton matrix.
    fn add_edge_contacts<const TANGENT: bool>(
        &mut self,
        u: &[f64],
        v: &[f64],
        w: Weights,
        force: &mut [f64],
    ) -> (f64, f64) {
        let (mut fx, mut fy) = (0.0, 0.0);
        let Some(law) = self.defect.as_ref().and_then(|d| d.edge) else { return (fx, fy) };
        for loads in &mut self.scratch.edge_load {
            *loads = [0.0; 2];
        }
        let reach = self.k.edge_reach();
        for idx in 0..self.frame.in_span.len() {
            let j = self.frame.in_span[idx];
            let (c, s, ad) = (self.cage.angles.cos[j], self.cage.angles.sin[j], self.cage.rate[j]);
            let phi = self.frame.span_position[j];
            for e in 0..2 {
                let kin = self.edge_kinematics(j, e, u, v);
                let delta = reach - kin.distance;
                let rate = -kin.separation_rate;
                let here = law.at(e, phi);
                let load: ContactLoad = if self.static_edges {
                    contact::elastic(here.stiffness, delta)
                } else {
                    match &self.defect {
                        Some(d) => d.edge_states[j][e].load(&here, delta, rate),
                        None => ContactLoad::default(),
                    }
                };
                if load.force == 0.0 && load.slope == 0.0 {
                    continue;
                }
                let t = if self.frame.edges_on_ring {
                    contact::contact_terms::<f64, true>(&kin, load, c, s, ad, w)
                } else {
                    contact::contact_terms::<f64, false>(&kin, load, c, s, ad, w)
                };
                self.scratch.edge_load[j][e] = load.force;
                force[FIRST_BALL + j] += t.ball;
                fx += t.ring_x;
                fy += t.ring_y;
                if TANGENT {
                    let m = &mut self.jac;
                    m.ring[0] += t.j_xx;
                    m.ring[1] += t.j_xy;
                    m.ring[2] += t.j_yx;
                    m.ring[3] += t.j_yy;
                    m.ring_ball_x[j] += t.j_x_ball;
                    m.ring_ball_y[j] += t.j_y_ball;
                    m.ball_ring_x[j] += t.j_ball_x;
                    m.ball_ring_y[j] += t.j_ball_y;
                    m.diag[j] += t.j_ball_ball;
                }
            }
        }
        (fx, fy)
    }

    /// f(t, u, v) and, with `TANGENT`, the factorized J = wm M + wc C_t + wk K_t.
    #[inline]
    pub(crate) fn evaluate<const TANGENT: bool>(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        weights: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        #[cfg(target_arch = "x86_64")]
        if self.wide_simd {
            // SAFETY: `wide_simd` is set only when the CPU reports AVX2 and FMA.
            return unsafe { self.evaluate_wide::<TANGENT>(t, u, v, weights, force) };
        }
        self.evaluate_body::<TANGENT>(t, u, v, weights, force)
    }

    /// [`evaluate`](Self::evaluate) compiled for x86-64-v3 (AVX2, FMA): the ball loop, the
    /// reductions and the factorization run on 256-bit registers. rustc never contracts a
    /// multiply and an add into an FMA by itself, so the results equal the baseline's bit for bit.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn evaluate_wide<const TANGENT: bool>(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        weights: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        self.evaluate_body::<TANGENT>(t, u, v, weights, force)
    }

    /// The solve compiled for x86-64-v3.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn solve_wide(&self, rhs: &mut [f64]) {
        self.jac.solve(rhs)
    }

    #[inline(always)]
    fn evaluate_body<const TANGENT: bool>(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        weights: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        let n = self.k.balls;
        let dofs = n + 2;
        let (u, v, force) = (&u[..dofs], &v[..dofs], &mut force[..dofs]);
        self.update_frame(t);
        let w = Weights { mass: weights.mass, damping: weights.damping, stiffness: weights.stiffness };
        let ring = RingState { x: u[RING_X], y: u[RING_Y], xd: v[RING_X], yd: v[RING_Y] };
        let sums = {
            let f = &self.frame;
            let inputs = BallInputs {
                rho: &u[FIRST_BALL..],
                rhod: &v[FIRST_BALL..],
                cos: &self.cage.angles.cos,
                sin: &self.cage.angles.sin,
                rate: &self.cage.rate,
                gravity: &f.gravity,
                centrifugal: &f.centrifugal,
                sink_outer: &f.sink_outer,
                sink_outer_rate: &f.sink_outer_rate,
                sink_inner: &f.sink_inner,
                sink_inner_rate: &f.sink_inner_rate,
            };
            ball_loop::<TANGENT>(&self.k, ring, w, &inputs, &mut force[FIRST_BALL..], &mut self.scratch, &mut self.jac)
        };
        let mut fx = self.frame.applied_x - self.k.support_damping * ring.xd + sums.fx;
        let mut fy = self.frame.applied_y - self.k.support_damping * ring.yd + sums.fy;
        if TANGENT {
            let ring_diag = w.mass * self.k.ring_mass + w.damping * self.k.support_damping;
            self.jac.ring = [ring_diag + sums.j[0], sums.j[1], sums.j[2], ring_diag + sums.j[3]];
        }
        if !self.frame.in_span.is_empty() {
            let (ex, ey) = self.add_edge_contacts::<TANGENT>(u, v, w, force);
            fx += ex;
            fy += ey;
        }
        force[RING_X] = fx;
        force[RING_Y] = fy;
        if self.any_frozen {
            for j in 0..n {
                if self.frozen[j] {
                    force[FIRST_BALL + j] = 0.0;
                    if TANGENT {
                        self.jac.diag[j] = 1.0;
                        self.jac.ring_ball_x[j] = 0.0;
                        self.jac.ring_ball_y[j] = 0.0;
                        self.jac.ball_ring_x[j] = 0.0;
                        self.jac.ball_ring_y[j] = 0.0;
                    }
                }
            }
        }
        // One sum instead of a test per entry: a NaN or infinity anywhere makes it non-finite.
        // A bad ball also spoils the ring's sum, so the balls are searched first.
        if !force.iter().sum::<f64>().is_finite() {
            let ball = force[FIRST_BALL..].iter().position(|f| !f.is_finite()).map(|j| FIRST_BALL + j);
            if let Some(dof) = ball.or_else(|| force.iter().position(|f| !f.is_finite())) {
                return Err(SystemError::NonFinite { time_s: t, dof });
            }
        }
        if TANGENT {
            self.jac.factor().map_err(|z| SystemError::Singular { time_s: t, dof: z.dof, pivot: z.pivot })?;
        }
        Ok(())
    }

    /// Deflection and rate of ball `j`'s contact with edge `e` at (u, v).
    fn edge_deflection(&self, j: usize, e: usize, u: &[f64], v: &[f64]) -> (f64, f64) {
        let kin = self.edge_kinematics(j, e, u, v);
        (self.k.edge_reach() - kin.distance, -kin.separation_rate)
    }

    /// Starts every edge contact closed in state `u` (at rest) as compliant, the other contacts
    /// of balls in the span open at rest, and those of balls outside it fresh.
    pub(crate) fn seed_edge_states(&mut self, u: &[f64]) {
        let v = vec![0.0; u.len()];
        self.update_frame(self.frame.t);
        let mut states = vec![[EdgeContact::FRESH; 2]; self.k.balls];
        if self.defect.as_ref().is_some_and(|d| d.edge.is_some()) {
            for &j in &self.frame.in_span {
                for (e, state) in states[j].iter_mut().enumerate() {
                    *state = if self.edge_deflection(j, e, u, &v).0 > 0.0 {
                        EdgeContact::Compliant
                    } else {
                        EdgeContact::Open { last_rate: 0.0 }
                    };
                }
            }
        }
        if let Some(d) = &mut self.defect {
            d.edge_states = states;
        }
    }
}

impl SecondOrderSystem for BearingSystem {
    fn dofs(&self) -> usize {
        self.k.balls + 2
    }

    fn mass_diagonal(&self) -> &[f64] {
        &self.mass
    }

    #[inline]
    fn force_and_tangent(
        &mut self,
        t: f64,
        u: &[f64],
        v: &[f64],
        weights: NewtonWeights,
        force: &mut [f64],
    ) -> Result<(), SystemError> {
        self.evaluate::<true>(t, u, v, weights, force)
    }

    #[inline]
    fn force(&mut self, t: f64, u: &[f64], v: &[f64], force: &mut [f64]) -> Result<(), SystemError> {
        let unused = NewtonWeights { mass: 0.0, damping: 0.0, stiffness: 0.0 };
        self.evaluate::<false>(t, u, v, unused, force)
    }

    #[inline]
    fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), SystemError> {
        #[cfg(target_arch = "x86_64")]
        if self.wide_simd {
            // SAFETY: `wide_simd` is set only when the CPU reports AVX2 and FMA.
            unsafe { self.solve_wide(rhs) };
        } else {
            self.jac.solve(rhs);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.jac.solve(rhs);
        // No finiteness scan here: the factorization refused zero or non-finite pivots, the
        // force was checked, and the stepper checks every correction it applies.
        Ok(())
    }

    fn displacement_scale(&self) -> f64 {
        self.displacement_scale
    }

    fn force_scale(&self) -> f64 {
        self.force_scale
    }

    fn accept_step(&mut self, t: f64, u: &[f64], v: &[f64], _a: &[f64]) {
        self.update_frame(t);
        let Some((size_m, edges)) = self.defect.as_ref().map(|d| (d.sample.size_m, d.edge.is_some())) else { return };
        self.accepted_size_m = size_m;
        if !edges {
            return;
        }
        for j in 0..self.k.balls {
            let next = if self.frame.in_span.contains(&j) {
                let mut states = self.defect.as_ref().map_or([EdgeContact::FRESH; 2], |d| d.edge_states[j]);
                for (e, state) in states.iter_mut().enumerate() {
                    let (delta, rate) = self.edge_deflection(j, e, u, v);
                    *state = state.advance(delta, rate);
                }
                states
            } else {
                [EdgeContact::FRESH; 2]
            };
            if let Some(d) = &mut self.defect {
                d.edge_states[j] = next;
            }
        }
    }
}
