//! The cost of computed order tracking (MODEL.md §9): a 10 s record at 200 kHz (the University of
//! Ottawa variable-speed set's format: 2 M samples, a 1024-pulse encoder, 12 -> 28 Hz) resampled
//! in shaft angle, from a speed table and from the tach's edges; target under 100 ms. Also the
//! whole order analysis (kurtogram, envelope, resampling, spectrum, markers, diagnosis).
//! Timings are the best of a few repetitions of wall time, as the machine is shared.

use spall::bearing::catalog;
use spall::signal::{AnalysisOptions, AngleCurve, SpectrumKind, SpectrumPlanner, analyze_orders, tach_edges};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Instant;

const FS: f64 = 200_000.0;
const SECONDS: f64 = 10.0;
const PULSES: u32 = 1024;
const REPEATS: usize = 3;

/// Best of `REPEATS` wall times of `work` (ms).
fn best_ms(mut work: impl FnMut()) -> f64 {
    (0..REPEATS)
        .map(|_| {
            let start = Instant::now();
            work();
            start.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let n = (FS * SECONDS) as usize;
    // Speed 12 -> 28 Hz linearly: phi = 2 pi (12 t + 0.8 t^2).
    let phi = |t: f64| TAU * (12.0 * t + 0.8 * t * t);
    let signal: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / FS;
            // A line at 3.57 orders on a 6 kHz carrier, and some broadband content.
            (1.0 + 0.5 * (3.57 * phi(t)).cos()) * (TAU * 6000.0 * t).sin() + 0.1 * (TAU * 31_000.0 * t).sin()
        })
        .collect();
    let tach: Vec<f64> = (0..n)
        .map(|i| {
            let c = f64::from(PULSES) * phi(i as f64 / FS) / TAU;
            if c - c.floor() < 0.5 { 5.0 } else { 0.0 }
        })
        .collect();
    let table = [(0.0, 720.0), (SECONDS, 1680.0)];
    let mut planner = SpectrumPlanner::new();
    println!("order tracking, {SECONDS} s at {FS} Hz ({n} samples), best of {REPEATS}:");

    let edges_ms = best_ms(|| {
        black_box(tach_edges(black_box(&tach), FS).unwrap());
    });
    println!("  tach edges ({PULSES} per revolution)                 {edges_ms:>8.1} ms");
    let mut curve = None;
    let from_tach_ms = best_ms(|| {
        curve = Some(AngleCurve::from_tach(black_box(&tach), FS, PULSES).unwrap().0);
    });
    println!("  angle curve from the tach (edges + checks)          {from_tach_ms:>8.1} ms");
    let curve = curve.unwrap();
    let table_curve = AngleCurve::from_speed_table(&table, SECONDS).unwrap();
    for (name, c) in [("speed table", &table_curve), ("tach", &curve)] {
        for max_order in [20.0, 200.0] {
            let mut samples = 0;
            let ms = best_ms(|| {
                let a = c.resample(black_box(&signal), FS, max_order, &mut planner).unwrap();
                samples = a.samples.len();
                black_box(a);
            });
            println!(
                "  resample to order {max_order:>5} from the {name:<12} {ms:>8.1} ms  ({samples} angle samples) {}",
                if ms < 100.0 { "within the 100 ms target" } else { "ABOVE the 100 ms target" }
            );
        }
    }
    let g = catalog::lookup("6205-2RS JEM").unwrap().geometry;
    let options = AnalysisOptions { kind: SpectrumKind::OrderEnvelope, ..AnalysisOptions::default() };
    let ms = best_ms(|| {
        black_box(analyze_orders(black_box(&signal), FS, &g, &curve, &options, &mut planner).unwrap());
    });
    println!("  whole order-envelope analysis (kurtogram included)  {ms:>8.1} ms");
}
