//! Physics checks of the assembled model (MODEL.md §7): static figures, force balance, symmetry,
//! the analytic tangent against finite differences, and the arrowhead solve against dense LU.

use super::edge::EdgeContact;
use super::*;
use crate::bearing::Geometry;
use crate::solver::{NewtonWeights, SecondOrderSystem};
use nalgebra::{DMatrix, DVector};

fn uer204() -> ModelParams {
    ModelParams::new(Geometry::ball_mm(8, 7.92, 34.55, 0.0))
}

fn with_defect(defect: DefectParams) -> ModelParams {
    ModelParams { defect: Some(defect), ..uer204() }
}

const STIFFNESS: NewtonWeights = NewtonWeights { mass: 0.0, damping: 0.0, stiffness: 1.0 };
// With the mass on, so that balls without damping still give a factorable matrix; M is subtracted.
const MASS_AND_STIFFNESS: NewtonWeights = NewtonWeights { mass: 1.0, damping: 0.0, stiffness: 1.0 };
const MASS_AND_DAMPING: NewtonWeights = NewtonWeights { mass: 1.0, damping: 1.0, stiffness: 0.0 };

/// A deterministic, irregular perturbation pattern in [-1, 1].
fn pattern(k: usize, salt: f64) -> f64 {
    ((k as f64 + 1.0) * 12.9898 + salt * 78.233).sin()
}

/// A system off equilibrium: the static state perturbed, with velocities, at time `t`.
struct Probe {
    system: BearingSystem,
    t: f64,
    u: Vec<f64>,
    v: Vec<f64>,
}

fn probe(params: ModelParams, t: f64, displacement_noise_m: f64, velocity_noise_m_per_s: f64) -> Probe {
    let model = BearingModel::new(params).unwrap();
    let state = model.static_equilibrium().unwrap();
    let system = model.system(&state);
    let u: Vec<f64> =
        state.displacement.iter().enumerate().map(|(k, x)| x + displacement_noise_m * pattern(k, 1.0)).collect();
    let v: Vec<f64> = (0..u.len()).map(|k| velocity_noise_m_per_s * pattern(k, 2.0)).collect();
    Probe { system, t, u, v }
}

fn force_at(system: &mut BearingSystem, t: f64, u: &[f64], v: &[f64]) -> Vec<f64> {
    let mut f = vec![0.0; u.len()];
    system.force(t, u, v, &mut f).unwrap();
    f
}

/// The analytic K_t or C_t (as the arrowhead holds it) against central differences of the force.
fn assert_tangent_matches(p: &mut Probe, label: &str) {
    let n = p.u.len();
    for (weights, of_velocity) in [(MASS_AND_STIFFNESS, false), (MASS_AND_DAMPING, true)] {
        let mut f = vec![0.0; n];
        p.system.force_and_tangent(p.t, &p.u, &p.v, weights, &mut f).unwrap();
        let mut analytic = p.system.jac.to_dense();
        for (k, m) in p.system.mass_diagonal().iter().enumerate() {
            analytic[(k, k)] -= m;
        }
        let h = if of_velocity { 1e-5 } else { 1e-10 };
        let scale = analytic.amax();
        for k in 0..n {
            let (mut up, mut um, mut vp, mut vm) = (p.u.clone(), p.u.clone(), p.v.clone(), p.v.clone());
            if of_velocity {
                vp[k] += h;
                vm[k] -= h;
            } else {
                up[k] += h;
                um[k] -= h;
            }
            let fp = force_at(&mut p.system, p.t, &up, &vp);
            let fm = force_at(&mut p.system, p.t, &um, &vm);
            for i in 0..n {
                let numeric = -(fp[i] - fm[i]) / (2.0 * h);
                let a = analytic[(i, k)];
                let tol = 1e-6 * a.abs().max(numeric.abs()) + 1e-7 * scale;
                assert!(
                    (numeric - a).abs() <= tol,
                    "{label}: {} [{i}][{k}] analytic {a:e} vs finite difference {numeric:e} (scale {scale:e})",
                    if of_velocity { "C_t" } else { "K_t" }
                );
            }
        }
    }
}

/// The arrowhead solve against a dense LU of the same J, at Newmark and static weights.
fn assert_solve_matches_dense(p: &mut Probe, label: &str) {
    let n = p.u.len();
    let dt = 0.9765625e-6;
    for w in [NewtonWeights { mass: 1.0, damping: 0.5 * dt, stiffness: 0.25 * dt * dt }, STIFFNESS] {
        let mut f = vec![0.0; n];
        p.system.force_and_tangent(p.t, &p.u, &p.v, w, &mut f).unwrap();
        let dense: DMatrix<f64> = p.system.jac.to_dense();
        let rhs: Vec<f64> = (0..n).map(|k| 1e3 * pattern(k, 3.0)).collect();
        let mut x = rhs.clone();
        p.system.solve_in_place(&mut x).unwrap();
        let reference = dense.clone().lu().solve(&DVector::from_vec(rhs.clone())).unwrap();
        for k in 0..n {
            assert!(
                (x[k] - reference[k]).abs() <= 1e-9 * reference.amax(),
                "{label}: solve [{k}] {} vs LU {}",
                x[k],
                reference[k]
            );
        }
        // And J x = rhs.
        let back = &dense * DVector::from_vec(x);
        for k in 0..n {
            assert!((back[k] - rhs[k]).abs() <= 1e-7 * 1e3, "{label}: residual [{k}]");
        }
    }
}

/// The time at which ball 7 (index 6, at 270 deg at t = 0) sits at span position `phi` of a
/// defect centred at 270 deg that moves at `defect_rate` (0 outer, omega_s inner).
fn time_at_span_position(model: &BearingModel, size_m: f64, span_radius_m: f64, phi: f64, defect_rate: f64) -> f64 {
    let half = 0.5 * size_m / span_radius_m;
    phi * half / (model.cage_speed_rad_per_s() - defect_rate)
}

fn check_configuration(params: ModelParams, t: f64, label: &str) -> Probe {
    let mut p = probe(params, t, 0.2e-6, 2e-3);
    assert_tangent_matches(&mut p, label);
    assert_solve_matches_dense(&mut p, label);
    p
}

#[test]
fn tangent_matches_finite_differences_healthy() {
    check_configuration(uer204(), 0.0, "healthy t=0");
    check_configuration(uer204(), 1.234e-3, "healthy t=1.2 ms");
    let mut p = uer204();
    p.unbalance_kg_m = 1e-4;
    p.geometry.clearance_m = 5e-6;
    check_configuration(p, 3.3e-3, "unbalance, 5 um clearance");
    let p = ModelParams { slip: Some(SlipParams { fraction: 0.02, seed: 11 }), ..uer204() };
    let probe = check_configuration(p, 0.05, "slip 0.02");
    let rates = &probe.system.cage.rate;
    assert!(rates.iter().any(|&r| (r - rates[0]).abs() > 1e-3), "slip must move the balls apart: {rates:?}");
}

#[test]
fn tangent_matches_finite_differences_for_each_defect_and_profile() {
    let g = uer204().geometry;
    let model = BearingModel::new(uer204()).unwrap();
    let omega_s = uer204().shaft_speed_rad_per_s;
    let size = 0.5e-3;
    for profile in [DefectProfile::Ramp { ramp_fraction: 0.1 }, DefectProfile::Rect, DefectProfile::Arc] {
        for phi in [-0.9, -0.3] {
            let t = time_at_span_position(&model, size, g.outer_race_radius_m(), phi, 0.0);
            let d = DefectParams { profile, ..DefectParams::outer(size) };
            let p = check_configuration(with_defect(d), t, &format!("outer {profile:?} phi {phi}"));
            assert!(p.system.frame.sink_outer[6] > 0.0, "ball 7 must be in the defect");
            let t = time_at_span_position(&model, size, g.inner_race_radius_m(), phi, omega_s);
            let d = DefectParams { profile, ..DefectParams::inner(size) };
            let p = check_configuration(with_defect(d), t, &format!("inner {profile:?} phi {phi}"));
            assert!(p.system.frame.sink_inner[6] > 0.0, "ball 7 must be in the defect");
        }
    }
    // Ball defect: ball 1 meets the outer race at spin phase 0 (t = 0) and the inner near pi.
    let spin_rate = g.outer_race_radius_m() / g.ball_radius_m() * model.cage_speed_rad_per_s();
    for (t, label) in [(1e-6, "ball on outer"), (std::f64::consts::PI / spin_rate + 2e-6, "ball on inner")] {
        let p = check_configuration(with_defect(DefectParams::ball(size)), t, label);
        let f = &p.system.frame;
        assert!(f.sink_outer[0] > 0.0 || f.sink_inner[0] > 0.0, "{label}: the defect must touch a race");
    }
}

#[test]
fn tangent_matches_finite_differences_with_edge_contacts() {
    let g = uer204().geometry;
    let model = BearingModel::new(uer204()).unwrap();
    let omega_s = uer204().shaft_speed_rad_per_s;
    // 0.3 mm: the ball bridges, both edges carry. 0.8 mm near an edge: the far edge is open.
    for (size, phi, both) in [(0.3e-3, 0.2, true), (0.8e-3, -0.85, false)] {
        let t = time_at_span_position(&model, size, g.outer_race_radius_m(), phi, 0.0);
        let mut p = probe(with_defect(DefectParams::outer(size).with_edge_impact()), t, 0.1e-6, 2e-3);
        for state in [EdgeContact::Compliant, EdgeContact::Impact { speed: 0.3 }] {
            if let Some(d) = &mut p.system.defect {
                d.edge_states[6] = [state; 2];
            }
            let label = format!("outer edge {size} phi {phi} {state:?}");
            assert_tangent_matches(&mut p, &label);
            assert_solve_matches_dense(&mut p, &label);
            let loads = p.system.edge_loads_n()[6];
            assert!(loads[0] > 0.0 || loads[1] > 0.0, "{label}: an edge must carry");
            assert_eq!(loads[0] > 0.0 && loads[1] > 0.0, both, "{label}: edges {loads:?}");
        }
        let t = time_at_span_position(&model, size, g.inner_race_radius_m(), -phi, omega_s);
        let mut p = probe(with_defect(DefectParams::inner(size).with_edge_impact()), t, 0.1e-6, 2e-3);
        for state in [EdgeContact::Compliant, EdgeContact::Impact { speed: 0.3 }] {
            if let Some(d) = &mut p.system.defect {
                d.edge_states[6] = [state; 2];
            }
            let label = format!("inner edge {size} phi {} {state:?}", -phi);
            assert_tangent_matches(&mut p, &label);
            assert_solve_matches_dense(&mut p, &label);
            let loads = p.system.edge_loads_n()[6];
            assert!(loads[0] > 0.0 || loads[1] > 0.0, "{label}: an edge must carry");
        }
    }
}

/// The force just outside and just inside the span as ball 7 crosses its boundary at `phi`
/// (same state), and the loads [race outside, this boundary's edge inside, far edge inside].
fn force_across_boundary(params: ModelParams, span_radius_m: f64, phi: f64, defect_rate: f64) -> [Vec<f64>; 3] {
    let model = BearingModel::new(params.clone()).unwrap();
    let t = time_at_span_position(&model, 0.3e-3, span_radius_m, phi, defect_rate);
    let mut p = probe(params, t, 0.0, 0.0);
    let (u, v) = (p.u.clone(), p.v.clone());
    // 1e-10 s moves the ball 1.2e-5 of the half span.
    let outward = if phi * (model.cage_speed_rad_per_s() - defect_rate) > 0.0 { 1e-10 } else { -1e-10 };
    let outside = force_at(&mut p.system, t + outward, &u, &v);
    let race_load = if defect_rate == 0.0 { p.system.outer_loads_n()[6] } else { p.system.inner_loads_n()[6] };
    let inside = force_at(&mut p.system, t - outward, &u, &v);
    let edges = p.system.edge_loads_n()[6];
    // The edge at this boundary carries what the race carried; the far edge nothing yet.
    let (own, far) = if phi < 0.0 { (edges[0], edges[1]) } else { (edges[1], edges[0]) };
    [outside, inside, vec![race_load, own, far]]
}

#[test]
fn edge_contacts_take_the_load_over_from_the_race_continuously() {
    // MODEL.md §5 as written (K_e = K/2 throughout, the far edge already within the ball's
    // Hertz zone) drops the outer-race ball's support here from 7038 N to 3519 + 2410 N.
    let g = uer204().geometry;
    let omega_s = uer204().shaft_speed_rad_per_s;
    let outer = with_defect(DefectParams::outer(0.3e-3).with_edge_impact());
    let inner = with_defect(DefectParams::inner(0.3e-3).with_edge_impact());
    for (label, params, radius, rate) in
        [("outer", outer, g.outer_race_radius_m(), 0.0), ("inner", inner, g.inner_race_radius_m(), omega_s)]
    {
        for phi in [-1.0, 1.0] {
            let [outside, inside, loads] = force_across_boundary(params.clone(), radius, phi, rate);
            let [race, own, far] = [loads[0], loads[1], loads[2]];
            assert!(race > 5e3, "{label} phi {phi}: ball 7 is loaded ({race} N)");
            for dof in [RING_X, RING_Y, FIRST_BALL + 6] {
                let jump = (outside[dof] - inside[dof]).abs();
                assert!(jump < 2e-4 * race, "{label} phi {phi}: dof {dof} jumps {jump} N of {race} N");
            }
            assert!((own / race - 1.0).abs() < 2e-4 && far < 1e-3 * race, "{label} phi {phi}: {race} -> {own} + {far}");
        }
    }
}

fn static_of(params: ModelParams) -> StaticState {
    BearingModel::new(params).unwrap().static_equilibrium().unwrap()
}

fn close(value: f64, expected: f64, relative: f64) -> bool {
    (value / expected - 1.0).abs() <= relative
}

#[test]
fn uer204_static_state_matches_model_md() {
    let s = static_of(uer204());
    let q = s.most_loaded_ball_n();
    assert!(close(q, 6567.0, 1e-3), "most loaded ball {q} N");
    assert!(close(s.ring_deflection_m, 80.39e-6, 1e-3), "ring deflection {:e}", s.ring_deflection_m);
    // 4.378 F_r / Z
    assert!(close(q / (12e3 / 8.0), 4.378, 1e-3));
    assert!(s.residual <= 1e-10 && s.iterations < 10, "{} iterations, residual {:e}", s.iterations, s.residual);
    assert!(s.resting_balls.iter().all(|r| !r));
    let mut p = uer204();
    p.geometry.clearance_m = 0.0;
    let q0 = static_of(p).most_loaded_ball_n();
    assert!(close(q0, 6544.0, 1e-3), "zero clearance: {q0} N");
}

/// Asserts Newton's equilibrium of the static state: ring (load + weight against the balls'
/// inner loads) and every ball (outer load = inner load's radial part + centrifugal - weight).
fn assert_static_balance(params: ModelParams) -> StaticState {
    let model = BearingModel::new(params.clone()).unwrap();
    let s = model.static_equilibrium().unwrap();
    let (x, y) = (s.displacement[RING_X], s.displacement[RING_Y]);
    let m_b = model.ball_mass_kg();
    let omega_c = model.cage_speed_rad_per_s();
    let z = params.geometry.balls as usize;
    let scale = params.radial_load_n.max(1.0);
    let (mut fx, mut fy) = (0.0, 0.0);
    for j in 0..z {
        let alpha = std::f64::consts::TAU * j as f64 / z as f64;
        let rho = s.displacement[FIRST_BALL + j];
        let (dx, dy) = (rho * alpha.cos() - x, rho * alpha.sin() - y);
        let chi = dx.hypot(dy);
        let q = s.inner_loads_n[j];
        fx += q * dx / chi;
        fy += q * dy / chi;
        if s.resting_balls[j] {
            continue;
        }
        let radial = q * (dx * alpha.cos() + dy * alpha.sin()) / chi;
        let body = m_b * rho * omega_c * omega_c - m_b * 9.80665 * alpha.sin();
        assert!((s.outer_loads_n[j] - radial - body).abs() < 1e-9 * scale.max(body.abs()), "ball {j}");
    }
    // The balls push the ring with the load plus its weight.
    let weight = params.ring_mass_kg * 9.80665;
    let (load_x, load_y) = (
        params.radial_load_n * params.load_angle_rad.cos(),
        params.radial_load_n * params.load_angle_rad.sin() - weight,
    );
    assert!((fx - load_x).abs() < 1e-9 * scale, "fx {fx} against {load_x}");
    assert!((fy - load_y).abs() < 1e-9 * scale, "fy {fy} against {load_y}");
    s
}

#[test]
fn static_forces_balance_on_ring_and_balls() {
    assert_static_balance(uer204());
}

#[test]
fn a_fast_lightly_loaded_bearing_finds_its_static_state() {
    // At 30000 rpm and 10 N the centrifugal force (~90 N per ball) pushes every ball off the
    // ring in the Stribeck guess: the tangent is singular until the ring sinks onto the balls.
    let params = ModelParams { shaft_speed_rad_per_s: rpm_to_rad_per_s(30000.0), radial_load_n: 10.0, ..uer204() };
    let s = assert_static_balance(params);
    assert!(s.residual <= 1e-10, "residual {:e}", s.residual);
    assert!(s.inner_loads_n.iter().any(|&q| q > 0.0));
    assert!(s.ring_modes_hz[0] > 0.0 && s.ball_mode_hz > 0.0);
}

#[test]
fn load_at_six_oclock_gives_a_symmetric_state() {
    // Without contact damping the state is mirror-symmetric about the vertical to rounding.
    let mut p = uer204();
    p.contact_damping_s = 0.0;
    let s = static_of(p);
    assert!(s.displacement[RING_X].abs() < 1e-15, "x = {:e}", s.displacement[RING_X]);
    for (a, b) in [(5, 7), (4, 0), (3, 1)] {
        assert!((s.inner_loads_n[a] - s.inner_loads_n[b]).abs() <= 1e-9 * s.inner_loads_n[6], "{a} vs {b}");
    }
    // With it, the rolling term of the inner deflection rate loads the balls entering the zone a
    // little more: x stays within 0.05 % of y.
    let s = static_of(uer204());
    assert!(s.displacement[RING_X].abs() < 5e-4 * s.displacement[RING_Y].abs());
    assert!(s.displacement[RING_Y] < 0.0);
}

#[test]
fn top_balls_rest_below_the_speed_where_weight_beats_centrifugal_force() {
    // m_b omega_c^2 rho = m_b g at omega_c = 23.83 rad/s: 590 rpm on the UER204.
    let resting = |rpm: f64| {
        let mut p = uer204();
        p.shaft_speed_rad_per_s = rpm_to_rad_per_s(rpm);
        static_of(p)
    };
    let slow = resting(570.0);
    assert!(slow.resting_balls[2], "ball 3 (at 90 deg) must rest at 570 rpm: {:?}", slow.resting_balls);
    assert_eq!(slow.outer_loads_n[2], 0.0);
    assert!(close(slow.most_loaded_ball_n(), 6567.0, 2e-3));
    let fast = resting(610.0);
    assert!(fast.resting_balls.iter().all(|r| !r), "{:?}", fast.resting_balls);
    assert!(fast.outer_loads_n[2] > 0.0);
}

#[test]
fn edge_model_softens_the_support_as_the_defect_grows() {
    // MODEL.md §5: about 81.4 / 83.7 / 89.1 um against 80.39 um healthy. This model keeps the
    // clearance in the edge penetration (continuity with the race at phi = +-1) and lands
    // 0.25-0.3 um above those figures (without it they are reproduced to 0.02 um).
    let healthy = static_of(uer204()).ring_deflection_m;
    let mut previous = healthy;
    for (size, reference) in [(0.3e-3, 81.4e-6), (0.5e-3, 83.7e-6), (0.8e-3, 89.1e-6)] {
        let s = static_of(with_defect(DefectParams::outer(size).with_edge_impact()));
        let d = s.ring_deflection_m;
        assert!(close(d, reference, 5e-3), "{size}: {d:e} vs {reference:e}");
        assert!(d > previous, "{size}: {d:e} not above {previous:e}");
        previous = d;
        // The ball at the centre bridges the defect: equal loads on both edges, none on the race.
        let [minus, plus] = s.edge_loads_n[6];
        assert!(minus > 1e3 && (minus - plus).abs() < 1e-6 * minus, "{size}: {minus} {plus}");
        assert_eq!(s.outer_loads_n[6], 0.0);
    }
}

#[test]
fn depth_profile_defect_under_a_ball_softens_the_support_too() {
    let healthy = static_of(uer204());
    let mut previous = healthy.ring_deflection_m;
    for size in [0.3e-3, 0.5e-3, 0.8e-3] {
        let s = static_of(with_defect(DefectParams::outer(size)));
        assert!(s.ring_deflection_m > previous);
        assert!(s.outer_loads_n[6] < healthy.outer_loads_n[6]);
        previous = s.ring_deflection_m;
    }
}

#[test]
fn ball_mode_and_time_step_limit_match_model_md() {
    let s = static_of(uer204());
    assert!(close(s.ball_mode_hz, 78.5e3, 2e-3), "f_ball {} Hz", s.ball_mode_hz);
    assert!(close(s.max_time_step_s(), 2.03e-6, 2e-3), "dt_max {:e}", s.max_time_step_s());
    let e = s.check_time_step(100e-6).unwrap_err();
    assert_eq!(
        e.to_string(),
        "time step 100 us exceeds 2.03 us: the ball-between-races mode at 78.5 kHz is not resolved"
    );
    assert!(s.check_time_step(0.9765625e-6).is_ok());
    // f_ball is the ball between two Hertz springs: sqrt((k_i + k_o)/m_b) from the loads.
    let model = BearingModel::new(uer204()).unwrap();
    let k = model.contact_stiffness();
    let slope = |kk: f64, q: f64| 1.5 * kk.powf(2.0 / 3.0) * q.powf(1.0 / 3.0);
    let spring = slope(k.inner_n_per_m1_5, s.inner_loads_n[6]) + slope(k.outer_n_per_m1_5, s.outer_loads_n[6]);
    let expected = (spring / model.ball_mass_kg()).sqrt() / (2.0 * std::f64::consts::PI);
    assert!(close(s.ball_mode_hz, expected, 1e-3), "{} vs {expected}", s.ball_mode_hz);
}

#[test]
fn ring_modes_match_the_static_load_deflection_slope() {
    // The condensed tangent's ring modes against sqrt(k/m_t) with k from two static solves.
    let base = uer204();
    let s = static_of(base.clone());
    let slope = |dx: f64, dy: f64| {
        let mut p = base.clone();
        let (fx, fy) = (12e3 * p.load_angle_rad.cos() + dx, 12e3 * p.load_angle_rad.sin() + dy);
        p.radial_load_n = fx.hypot(fy);
        p.load_angle_rad = fy.atan2(fx);
        static_of(p).displacement
    };
    let df = 20.0;
    let (up, down) = (slope(0.0, df), slope(0.0, -df));
    let k_vertical = 2.0 * df / (up[RING_Y] - down[RING_Y]).abs();
    let (right, left) = (slope(df, 0.0), slope(-df, 0.0));
    let k_horizontal = 2.0 * df / (right[RING_X] - left[RING_X]).abs();
    let f = |k: f64| (k / 1.5).sqrt() / (2.0 * std::f64::consts::PI);
    let [low, high] = s.ring_modes_hz;
    assert!(close(low, f(k_horizontal), 1e-2), "horizontal {low} vs {}", f(k_horizontal));
    assert!(close(high, f(k_vertical), 1e-2), "vertical {high} vs {}", f(k_vertical));
    let (band_low, band_high) = s.envelope_band_hz();
    assert!(
        band_low > 500.0 && band_low < 1000.0 && band_high > 4000.0 && band_high < 5500.0,
        "{band_low} {band_high}"
    );
}

#[test]
fn healthy_bearing_and_a_defect_no_ball_touches_give_the_same_force() {
    let model_t = |params: ModelParams| {
        let m = BearingModel::new(params).unwrap();
        let s = m.static_equilibrium().unwrap();
        (m.system(&s), s.displacement)
    };
    let (mut healthy, u) = model_t(uer204());
    // A defect at 292.5 deg lies between balls 7 and 8 at t = 0.
    let mut d = DefectParams::outer(0.3e-3);
    d.location = DefectLocation::Outer { angle_rad: 292.5f64.to_radians() };
    let (mut faulty, _) = model_t(with_defect(d));
    let v: Vec<f64> = (0..u.len()).map(|k| 1e-3 * pattern(k, 4.0)).collect();
    assert_eq!(force_at(&mut healthy, 0.0, &u, &v), force_at(&mut faulty, 0.0, &u, &v));
    assert!(faulty.frame.sink_outer.iter().all(|&h| h == 0.0));
    // Half a ball spacing later ball 7 is on the defect floor: its outer load drops.
    let t = (22.5f64).to_radians() / healthy.k.cage_rate;
    let fh = force_at(&mut healthy, t, &u, &v);
    let ff = force_at(&mut faulty, t, &u, &v);
    assert!((faulty.frame.sink_outer[6] - 2.31e-6).abs() < 0.01e-6, "{:e}", faulty.frame.sink_outer[6]);
    assert!(ff[FIRST_BALL + 6] > fh[FIRST_BALL + 6], "less outer push-back on ball 7");
}

#[test]
fn wide_and_portable_ball_loops_agree_bit_for_bit() {
    let mut a = probe(with_defect(DefectParams::outer(0.3e-3)), 2.2e-5, 0.2e-6, 2e-3);
    let mut b = probe(with_defect(DefectParams::outer(0.3e-3)), 2.2e-5, 0.2e-6, 2e-3);
    b.system.use_portable_loop();
    let w = NewtonWeights { mass: 1.0, damping: 0.5e-6, stiffness: 0.25e-12 };
    let (mut fa, mut fb) = (vec![0.0; 10], vec![0.0; 10]);
    a.system.force_and_tangent(a.t, &a.u, &a.v, w, &mut fa).unwrap();
    b.system.force_and_tangent(b.t, &b.u, &b.v, w, &mut fb).unwrap();
    assert_eq!(fa, fb);
    assert_eq!(a.system.jac.to_dense(), b.system.jac.to_dense());
}

#[test]
fn non_finite_states_fail_with_the_degree_of_freedom() {
    let mut p = probe(uer204(), 0.0, 0.0, 0.0);
    let mut u = p.u.clone();
    u[FIRST_BALL + 3] = f64::NAN;
    let mut f = vec![0.0; u.len()];
    let e = p.system.force_and_tangent(0.0, &u, &p.v, STIFFNESS, &mut f).unwrap_err();
    assert_eq!(e, crate::solver::SystemError::NonFinite { time_s: 0.0, dof: FIRST_BALL + 3 });
    // A good state still evaluates afterwards.
    p.system.force_and_tangent(0.0, &p.u, &p.v, STIFFNESS, &mut f).unwrap();
    assert!(f.iter().all(|x| x.is_finite()));
}

/// f(t, u, v) written out from MODEL.md §2 one ball at a time, with the system's own ball
/// angles and defect sinks at `t`: what the vectorised ball loop must reproduce to round-off.
fn reference_force(s: &BearingSystem, u: &[f64], v: &[f64]) -> Vec<f64> {
    let (k, frame) = (&s.k, &s.frame);
    let (x, y, xd, yd) = (u[RING_X], u[RING_Y], v[RING_X], v[RING_Y]);
    let hertz = |stiffness: f64, delta: f64, rate: f64| {
        if delta <= 0.0 {
            return 0.0;
        }
        (stiffness * delta.powf(1.5) + k.contact_damping * 1.5 * stiffness * delta.sqrt() * rate).max(0.0)
    };
    let mut f = vec![0.0; u.len()];
    f[RING_X] = frame.applied_x - k.support_damping * xd;
    f[RING_Y] = frame.applied_y - k.support_damping * yd;
    for j in 0..k.balls {
        let (c, sn, w) = (s.cage.angles.cos[j], s.cage.angles.sin[j], s.cage.rate[j]);
        let (rho, rhod) = (u[FIRST_BALL + j], v[FIRST_BALL + j]);
        let (dx, dy) = (rho * c - x, rho * sn - y);
        let chi = dx.hypot(dy);
        let (nx, ny) = (dx / chi, dy / chi);
        let delta_in = k.inner_radius + k.ball_radius - chi - k.half_clearance - frame.sink_inner[j];
        let delta_out = rho + k.ball_radius - k.outer_radius - k.half_clearance - frame.sink_outer[j];
        let approach = nx * (rhod * c - rho * w * sn - xd) + ny * (rhod * sn + rho * w * c - yd);
        let q_in = hertz(k.k_inner, delta_in, -approach - frame.sink_inner_rate[j]);
        let q_out = hertz(k.k_outer, delta_out, rhod - frame.sink_outer_rate[j]);
        f[RING_X] -= q_in * nx;
        f[RING_Y] -= q_in * ny;
        f[FIRST_BALL + j] =
            k.ball_mass * rho * w * w - k.ball_mass * k.gravity * sn - q_out + q_in * (nx * c + ny * sn);
    }
    f
}

#[test]
fn vectorised_force_equals_the_equations_written_out_ball_by_ball() {
    let g = uer204().geometry;
    let model = BearingModel::new(uer204()).unwrap();
    let omega_s = uer204().shaft_speed_rad_per_s;
    let size = 0.5e-3;
    let outer_t = |phi| time_at_span_position(&model, size, g.outer_race_radius_m(), phi, 0.0);
    let inner_t = |phi| time_at_span_position(&model, size, g.inner_race_radius_m(), phi, omega_s);
    let mut unbalanced = uer204();
    unbalanced.unbalance_kg_m = 1e-4;
    let cases = [
        (uer204(), 1.234e-3, "healthy"),
        (unbalanced, 3.3e-3, "unbalance"),
        (ModelParams { slip: Some(SlipParams { fraction: 0.02, seed: 11 }), ..uer204() }, 0.05, "slip"),
        (with_defect(DefectParams::outer(size)), outer_t(-0.9), "outer, ball 7 on the ramp"),
        (with_defect(DefectParams::outer(size)), outer_t(-0.3), "outer, ball 7 on the floor"),
        (with_defect(DefectParams::inner(size)), inner_t(-0.9), "inner, ball 7 on the ramp"),
        (with_defect(DefectParams::ball(size)), 1e-6, "ball defect on the outer race"),
        (ModelParams::new(Geometry::ball_mm(9, 7.9375, 39.04, 0.0)), 2e-3, "nine balls"),
    ];
    for (params, t, label) in cases {
        for portable in [false, true] {
            let mut p = probe(params.clone(), t, 0.2e-6, 2e-3);
            if portable {
                p.system.use_portable_loop();
            }
            let f = force_at(&mut p.system, p.t, &p.u, &p.v);
            let reference = reference_force(&p.system, &p.u, &p.v);
            for (dof, (a, b)) in f.iter().zip(&reference).enumerate() {
                // Round-off of ~7 kN contact loads, far below any physical force.
                assert!((a - b).abs() <= 1e-12 * 12e3, "{label} (portable {portable}) dof {dof}: {a} vs {b}");
            }
        }
    }
}

/// A run-up 1200 -> 2400 rpm over 4 s after 0.05 s of settling (MODEL.md §9's check).
fn run_up() -> SpeedSchedule {
    SpeedSchedule::new(SpeedProfile::ramp(rpm_to_rad_per_s(1200.0), rpm_to_rad_per_s(2400.0), 0.0, 4.0), 0.05)
}

#[test]
fn variable_speed_moves_the_cage_by_the_integrated_angle_with_instantaneous_forces() {
    let mut params = with_defect(DefectParams::inner(0.3e-3));
    params.unbalance_kg_m = 1e-4;
    params.variable_speed = Some(run_up());
    let mut p = probe(params, 0.0, 0.0, 0.0);
    let g = 7.92 / 34.55;
    let mut reference = run_up();
    // The static start is solved at f_r(0) = 20 Hz.
    assert!((p.system.k.shaft_rate - rpm_to_rad_per_s(1200.0)).abs() < 1e-12);
    for &t in &[0.01, 0.05, 1.3, 2.05, 3.9, 4.5] {
        let (u, v) = (p.u.clone(), p.v.clone());
        force_at(&mut p.system, t, &u, &v);
        let now = reference.at(t);
        let omega_c = 0.5 * (1.0 - g) * now.rate_rad_per_s;
        for j in 0..8 {
            // alpha_j = ((1 - g)/2) Phi_s + 2 pi (j - 1)/Z, alphadot_j = omega_c(t).
            let alpha = 0.5 * (1.0 - g) * now.angle_rad + std::f64::consts::TAU * j as f64 / 8.0;
            let a = p.system.cage.angles.angle[j];
            assert!((a - alpha).abs() < 1e-9 * alpha.abs().max(1.0), "t {t} ball {j}: {a} vs {alpha}");
            assert!((p.system.cage.angles.cos[j] - alpha.cos()).abs() < 1e-12);
            assert!((p.system.cage.rate[j] - omega_c).abs() < 1e-9 * omega_c);
            let centrifugal = p.system.k.ball_mass * omega_c * omega_c;
            assert!((p.system.frame.centrifugal[j] - centrifugal).abs() < 1e-12 * centrifugal);
        }
        // Unbalance: m_u e [omega^2 (cos, sin)(Phi) + omegadot (sin, -cos)(Phi)].
        let (s, c) = now.angle_rad.sin_cos();
        let (w, wd) = (now.rate_rad_per_s, now.acceleration_rad_per_s2);
        let k = p.system.k;
        let fx = k.load_x + 1e-4 * (w * w * c + wd * s);
        let fy = k.load_y - k.ring_mass * k.gravity + 1e-4 * (w * w * s - wd * c);
        assert!((p.system.frame.applied_x - fx).abs() < 1e-9 * k.load_y.abs(), "t {t}");
        assert!((p.system.frame.applied_y - fy).abs() < 1e-9 * k.load_y.abs(), "t {t}");
        assert_eq!(p.system.shaft_rate_rad_per_s(), w);
    }
    // The ramp's acceleration enters: 2 pi * 20 Hz / 4 s.
    assert!((reference.at(2.0).acceleration_rad_per_s2 - rpm_to_rad_per_s(1200.0) / 4.0).abs() < 1e-9);
}

#[test]
fn variable_speed_force_tangent_matches_finite_differences() {
    for defect in
        [DefectParams::outer(0.3e-3), DefectParams::inner(0.3e-3).with_edge_impact(), DefectParams::ball(0.3e-3)]
    {
        let mut params = with_defect(defect.clone());
        params.variable_speed = Some(run_up());
        let mut p = probe(params, 1.234, 0.2e-6, 2e-3);
        assert_tangent_matches(&mut p, &format!("{defect:?} at variable speed"));
    }
}

#[test]
fn a_flat_profile_gives_the_constant_speed_force() {
    let mut params = with_defect(DefectParams::inner(0.3e-3));
    params.unbalance_kg_m = 1e-4;
    params.shaft_speed_rad_per_s = rpm_to_rad_per_s(2100.0);
    let mut constant = probe(params.clone(), 0.0, 0.1e-6, 1e-3);
    let w = rpm_to_rad_per_s(2100.0);
    params.variable_speed = Some(SpeedSchedule::new(SpeedProfile::Table { knots: vec![(0.0, w), (1.0, w)] }, 0.05));
    let mut flat = probe(params, 0.0, 0.1e-6, 1e-3);
    let (u, v) = (constant.u.clone(), constant.v.clone());
    for &t in &[0.0, 0.013, 0.3, 0.71] {
        let a = force_at(&mut constant.system, t, &u, &v);
        let b = force_at(&mut flat.system, t, &u, &v);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-7 * x.abs().max(1.0), "t {t}: {x} vs {y}");
        }
    }
}
