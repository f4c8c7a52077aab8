//! Dynamic checks with the Newmark stepper (MODEL.md §6, §7).

use super::edge::EdgeContact;
use super::*;
use crate::bearing::Geometry;
use crate::solver::{NewmarkStepper, NewtonOptions, Scheme};

fn uer204() -> ModelParams {
    ModelParams::new(Geometry::ball_mm(8, 7.92, 34.55, 0.0))
}

/// A simulated run: the ring accelerations from `record_from_s` on, and Newton statistics.
struct Run {
    accel_y: Vec<f64>,
    accel_x: Vec<f64>,
    iterations: u64,
    most_iterations: u32,
    steps: u64,
    impacts: usize,
    system: BearingSystem,
}

fn run(params: ModelParams, dt: f64, duration_s: f64, record_from_s: f64) -> Run {
    let model = BearingModel::new(params).unwrap();
    let state = model.static_equilibrium().unwrap();
    state.check_time_step(dt).unwrap();
    let (mut system, mut stepper) = model.start_at_rest(&state, Scheme::default(), NewtonOptions::default()).unwrap();
    let steps = (duration_s / dt).round() as u64;
    let (mut accel_x, mut accel_y, mut iterations, mut most_iterations, mut impacts) =
        (Vec::new(), Vec::new(), 0, 0, 0);
    for k in 1..=steps {
        let report = stepper.step(&mut system, dt).unwrap();
        iterations += u64::from(report.iterations);
        most_iterations = most_iterations.max(report.iterations);
        if k as f64 * dt >= record_from_s {
            accel_x.push(stepper.acceleration()[RING_X]);
            accel_y.push(stepper.acceleration()[RING_Y]);
        }
        if let Some(d) = &system.defect {
            impacts += d.edge_states.iter().flatten().filter(|s| matches!(s, EdgeContact::Impact { .. })).count();
        }
        assert!(stepper.displacement().iter().chain(stepper.velocity()).all(|x| x.is_finite()));
    }
    Run { accel_y, accel_x, iterations, most_iterations, steps, impacts, system }
}

const DT: f64 = 0.9765625e-6;

fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn peak_to_peak(x: &[f64]) -> f64 {
    x.iter().fold(f64::MIN, |m, v| m.max(*v)) - x.iter().fold(f64::MAX, |m, v| m.min(*v))
}

fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f64, f64::max)
}

fn with_defect(defect: DefectParams) -> ModelParams {
    ModelParams { defect: Some(defect), ..uer204() }
}

#[test]
fn default_case_converges_in_two_newton_iterations_and_stays_finite() {
    // 20 ms of the default case: UER204, 2100 rpm, 12 kN, 0.3 mm outer-race defect, profile `ramp`.
    let r = run(with_defect(DefectParams::outer(0.3e-3)), DT, 0.02, 0.0);
    let mean = r.iterations as f64 / r.steps as f64;
    assert!((1.9..=2.2).contains(&mean), "{mean} iterations per step");
    assert!(r.most_iterations <= 4, "a step took {} iterations", r.most_iterations);
    assert!(r.accel_y.iter().chain(&r.accel_x).all(|a| a.is_finite()));
    // Two balls cross the defect in 20 ms (BPFO 107.9 Hz): the vertical channel feels them.
    let healthy = run(uer204(), DT, 0.02, 0.0);
    assert!(rms(&r.accel_y) > 10.0 * rms(&healthy.accel_y), "{} vs {}", rms(&r.accel_y), rms(&healthy.accel_y));
}

#[test]
fn noise_free_ring_acceleration_is_periodic_at_bpfo() {
    // The configuration repeats every ball pass, so with a step that divides 1/BPFO the settled
    // response repeats sample for sample, healthy (varying compliance) or with an outer defect.
    let model = BearingModel::new(uer204()).unwrap();
    let period = 2.0 * std::f64::consts::PI / (8.0 * model.cage_speed_rad_per_s());
    let per = (period / 1e-6).ceil() as usize;
    let dt = period / per as f64;
    for params in [uer204(), with_defect(DefectParams::outer(0.3e-3))] {
        let label = if params.defect.is_some() { "outer 0.3 mm" } else { "healthy" };
        let r = run(params, dt, 0.05 + 2.0 * period, 0.05);
        let n = r.accel_y.len();
        for (channel, a) in [("y", &r.accel_y), ("x", &r.accel_x)] {
            let (first, second) = (&a[n - 2 * per..n - per], &a[n - per..]);
            let swing = peak_to_peak(first);
            assert!(swing > 0.1, "{label} {channel}: the compliance must vary ({swing} m/s^2)");
            let repeat = largest_difference(first, second);
            assert!(repeat < 1e-5 * swing, "{label} {channel}: period-to-period {repeat:e} of {swing:e}");
            // ... and not at half the period: BPFO is the fundamental.
            let half = largest_difference(first, &a[n - 2 * per + per / 2..n - per + per / 2]);
            assert!(half > 0.1 * swing, "{label} {channel}: half-period shift {half:e} of {swing:e}");
        }
    }
}

#[test]
fn halving_the_step_changes_the_response_by_under_two_percent() {
    let params = with_defect(DefectParams::outer(0.3e-3));
    let coarse = run(params.clone(), DT, 0.03, 0.02);
    let fine = run(params, 0.5 * DT, 0.03, 0.02);
    let fine_on_coarse: Vec<f64> = fine.accel_y.iter().skip(1).step_by(2).copied().collect();
    let n = coarse.accel_y.len().min(fine_on_coarse.len());
    let (a, b) = (rms(&coarse.accel_y[..n]), rms(&fine_on_coarse[..n]));
    assert!((a / b - 1.0).abs() < 0.02, "RMS {a} at dt vs {b} at dt/2");
}

#[test]
fn every_defect_kind_runs_converged_and_finite() {
    let mut growing = DefectParams::outer(0.3e-3);
    growing.size = SizeLaw::Linear { from_m: 0.3e-3, to_m: 0.5e-3, start_s: 0.002, end_s: 0.008 };
    let cases = [
        ("inner ramp", DefectParams::inner(0.3e-3)),
        ("ball ramp", DefectParams::ball(0.3e-3)),
        ("outer rect", DefectParams { profile: DefectProfile::Rect, ..DefectParams::outer(0.3e-3) }),
        ("outer arc", DefectParams { profile: DefectProfile::Arc, ..DefectParams::outer(0.3e-3) }),
        ("outer edge", DefectParams::outer(0.3e-3).with_edge_impact()),
        ("inner edge", DefectParams::inner(0.3e-3).with_edge_impact()),
        ("outer edge 1 mm", DefectParams::outer(1.0e-3).with_edge_impact()),
        ("growing", growing),
    ];
    for (label, defect) in cases {
        let r = run(with_defect(defect), DT, 0.01, 0.0);
        let mean = r.iterations as f64 / r.steps as f64;
        assert!(mean < 2.5 && r.most_iterations <= 8, "{label}: {mean} per step, at most {}", r.most_iterations);
        assert!(peak(&r.accel_y).is_finite() && peak(&r.accel_y) > 0.0, "{label}");
        if label == "growing" {
            assert!((r.system.fault_size_m() - 0.5e-3).abs() < 1e-12, "{label}: {}", r.system.fault_size_m());
        }
        // MODEL.md §5: a loaded ball bridges a 0.3 mm defect (both edges closed as it enters,
        // taking over from the race) and never strikes it; the far edge of a 1 mm defect is open
        // when the ball enters and closes faster than 0.1 m/s as the ball rolls in. (The inner
        // defect also meets balls near the edge of the load zone, lightly loaded: those strike.)
        if label == "outer edge" {
            assert_eq!(r.impacts, 0, "{label}: the ball bridges the defect");
        }
        if label == "outer edge 1 mm" {
            assert!(r.impacts > 0, "{label}: balls meet the far edge faster than 0.1 m/s");
        }
    }
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

#[test]
fn ball_defect_in_the_load_zone_strikes_both_races() {
    // Ball 1 starts at 6 o'clock with its defect on the outer race; it meets the inner race half
    // a spin later (1/(4 BSF) = 3.5 ms) and the outer again at 6.9 ms.
    let place = |mut p: ModelParams| {
        p.cage_angle_rad = 1.5 * std::f64::consts::PI;
        p
    };
    let healthy = run(place(uer204()), DT, 0.01, 0.001);
    let faulty = run(place(with_defect(DefectParams::ball(0.3e-3))), DT, 0.01, 0.001);
    assert!(
        rms(&faulty.accel_y) > 10.0 * rms(&healthy.accel_y),
        "{} vs {}",
        rms(&faulty.accel_y),
        rms(&healthy.accel_y)
    );
}

#[test]
fn slip_breaks_the_strict_periodicity_reproducibly() {
    let model = BearingModel::new(uer204()).unwrap();
    let period = 2.0 * std::f64::consts::PI / (8.0 * model.cage_speed_rad_per_s());
    let per = (period / 1e-6).ceil() as usize;
    let dt = period / per as f64;
    let slipping = |seed| ModelParams { slip: Some(SlipParams { fraction: 0.02, seed }), ..uer204() };
    let a = run(slipping(1), dt, 0.05 + 2.0 * period, 0.05);
    let b = run(slipping(1), dt, 0.05 + 2.0 * period, 0.05);
    let c = run(slipping(2), dt, 0.05 + 2.0 * period, 0.05);
    assert_eq!(a.accel_y, b.accel_y, "same seed, same signal bit for bit");
    assert_ne!(a.accel_y, c.accel_y);
    let n = a.accel_x.len();
    let (first, second) = (&a.accel_x[n - 2 * per..n - per], &a.accel_x[n - per..]);
    let repeat = largest_difference(first, second);
    assert!(repeat > 1e-3 * peak_to_peak(first), "with slip the passes differ: {repeat:e}");
    assert!(a.iterations as f64 / (a.steps as f64) < 2.2);
}

/// The ring's equilibrium accelerations M^-1 f at every step of 20 ms of the default case, and
/// the Newton iterations, with the given Newton options.
fn default_case_ring_accelerations(options: NewtonOptions) -> ([Vec<f64>; 2], u64) {
    let model = BearingModel::new(with_defect(DefectParams::outer(0.3e-3))).unwrap();
    let state = model.static_equilibrium().unwrap();
    let mut system = model.system(&state);
    let (u0, v0) = (&state.displacement, &state.initial_velocity());
    let mut stepper = NewmarkStepper::new(&mut system, Scheme::default(), options, 0.0, u0, v0).unwrap();
    let (mut accel, mut iterations) = ([Vec::new(), Vec::new()], 0u64);
    for _ in 0..(0.02 / DT).round() as usize {
        iterations += u64::from(stepper.step(&mut system, DT).unwrap().iterations);
        accel[0].push(stepper.equilibrium_acceleration(RING_X));
        accel[1].push(stepper.equilibrium_acceleration(RING_Y));
    }
    (accel, iterations)
}

#[test]
fn reusing_the_newton_matrix_for_the_confirming_iteration_is_as_accurate_as_full_newton() {
    // Both solve the same implicit equations to the same tolerance; how close each comes to
    // their exact solution is measured against a run converged far past the tolerance.
    let full = NewtonOptions { max_tangent_age_steps: 0, ..NewtonOptions::default() };
    let tight = NewtonOptions { correction_rel_tol: 1e-16, correction_abs_tol_m: 1e-22, residual_tol: 1e-12, ..full };
    let (reference, _) = default_case_ring_accelerations(tight);
    let (newton, newton_iterations) = default_case_ring_accelerations(full);
    let (chord, chord_iterations) = default_case_ring_accelerations(NewtonOptions::default());
    assert!(
        chord_iterations <= newton_iterations + newton_iterations / 100,
        "{chord_iterations} vs {newton_iterations}"
    );
    for (k, channel) in ["x", "y"].iter().enumerate() {
        let scale = peak(&reference[k]);
        let newton_error = largest_difference(&newton[k], &reference[k]) / scale;
        let chord_error = largest_difference(&chord[k], &reference[k]) / scale;
        let between = largest_difference(&chord[k], &newton[k]) / scale;
        // The tolerance (1e-12 of the deflection, 8e-17 m) times the ring stiffness over its
        // mass is ~1e-8 m/s^2, a few 1e-10 of the signal: full Newton's own error.
        assert!(newton_error < 1e-9, "{channel}: full Newton {newton_error:e} off the converged solution");
        assert!(
            chord_error <= 1.5 * newton_error + 1e-12,
            "{channel}: {chord_error:e} vs full Newton {newton_error:e}"
        );
        assert!(between < 1e-9, "{channel}: the two differ by {between:e} of the signal");
    }
}
