//! The solver's budget: ns per internal step and real-time factor of whole runs (`sim::run`, the
//! anti-alias filter included), the pieces one step is made of, and the heap a run holds.
//!
//! Whole runs: the default request (UER204, 10 DOF, outer 0.3 mm, dt = 0.977 us), a healthy
//! 6205 (11 DOF, the CWRU presets' operating point), the CWRU outer race with and without the
//! measurement path of MODEL.md §10 and a 0.5 s staged-evolution run. Pieces, on
//! the default case: one Newton iteration (force + tangent + arrowhead solve), one Newmark step,
//! one decimator push. A constant 1800 rpm run against a ramp and a sine profile of the same
//! case gives the cost of a varying speed (MODEL.md §9). Memory: a counting global allocator gives the peak heap and the number of
//! allocations of a 0.5 s and a 2 s run. Timings are the thread's CPU time (wall time too for
//! whole runs), the best of a few repetitions, as the machine is shared; the load average is
//! printed with the figures.

use spall::model::{BearingSystem, RING_X, RING_Y};
use spall::sim::prepare::prepare;
use spall::sim::{Flow, Limits, Simulation, SimulationRequest, normalize, parse_json, run};
use spall::solver::{Decimator, NewmarkStepper, NewtonOptions, NewtonWeights, SecondOrderSystem};
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// The system allocator, counting allocations and tracking live and peak bytes.
struct CountingAllocator;

static LIVE_BYTES: AtomicU64 = AtomicU64::new(0);
static PEAK_BYTES: AtomicU64 = AtomicU64::new(0);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

impl CountingAllocator {
    fn grew(size: usize) {
        let live = LIVE_BYTES.fetch_add(size as u64, Ordering::Relaxed) + size as u64;
        PEAK_BYTES.fetch_max(live, Ordering::Relaxed);
    }
}

// SAFETY: every call is forwarded to the system allocator unchanged; only counters are added.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        Self::grew(layout.size());
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE_BYTES.fetch_sub(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        LIVE_BYTES.fetch_sub(layout.size() as u64, Ordering::Relaxed);
        Self::grew(new_size);
        // SAFETY: `ptr` came from `System.alloc` with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// `struct timespec` of the C library, for the thread's CPU clock.
#[repr(C)]
struct Timespec {
    seconds: i64,
    nanoseconds: i64,
}

unsafe extern "C" {
    fn clock_gettime(clock: i32, time: *mut Timespec) -> i32;
}

/// Linux's CLOCK_THREAD_CPUTIME_ID: the time this thread spent on a CPU.
const CLOCK_THREAD_CPUTIME_ID: i32 = 3;

/// CPU time of this thread (s): on a shared machine it leaves out the time other processes had
/// the core, which wall time does not.
fn thread_cpu_s() -> f64 {
    let mut t = Timespec { seconds: 0, nanoseconds: 0 };
    // SAFETY: `t` is a valid, writable timespec; the call only writes it.
    let ok = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut t) } == 0;
    if ok { t.seconds as f64 + t.nanoseconds as f64 * 1e-9 } else { f64::NAN }
}

/// Repetitions of each whole run (best kept).
const RUN_REPEATS: usize = 3;
/// Samples per chunk, as `spall simulate` uses by default.
const CHUNK_SAMPLES: usize = 4096;

fn simulation(body: &str) -> Simulation {
    let request: SimulationRequest = parse_json(body.as_bytes()).expect("the bench request parses");
    normalize(&request, &Limits::default()).expect("the bench request is valid")
}

/// What one whole run cost.
struct RunFigures {
    wall_s: f64,
    cpu_s: f64,
    steps: u64,
    iterations_per_step: f64,
    simulated_s: f64,
}

/// One `sim::run` with a sink that only looks at the chunks.
fn run_once(sim: &Simulation) -> RunFigures {
    let cancel = AtomicBool::new(false);
    let mut checksum = 0.0f64;
    let start = Instant::now();
    let cpu_start = thread_cpu_s();
    let summary = run(sim, CHUNK_SAMPLES, &cancel, &mut |_| {}, &mut |chunk| {
        checksum += chunk.samples.iter().map(|c| c.last().copied().unwrap_or(0.0) as f64).sum::<f64>();
        Flow::Continue
    })
    .expect("the bench run succeeds");
    let cpu_s = thread_cpu_s() - cpu_start;
    let wall_s = start.elapsed().as_secs_f64();
    black_box(checksum);
    RunFigures {
        wall_s,
        cpu_s,
        steps: summary.internal_steps,
        iterations_per_step: summary.mean_iterations_per_step(),
        simulated_s: summary.internal_steps as f64 * summary.time_step_s,
    }
}

fn bench_run(name: &str, body: &str) {
    let sim = simulation(body);
    let best = (0..RUN_REPEATS)
        .map(|_| run_once(&sim))
        .min_by(|a, b| a.cpu_s.total_cmp(&b.cpu_s))
        .expect("at least one repetition");
    let dofs = sim.config.bearing.geometry.balls + 2;
    println!(
        "{name:<44} {dofs:>3} DOF  dt {dt:.4} us  {steps:>8} steps  {it:.2} Newton it/step\n    \
         CPU {ns:>5.0} ns/step, real-time factor {rtf:.2} ({cpu:.3} s for {sim_s:.3} s simulated);  \
         wall {wall_ns:>5.0} ns/step, real-time factor {wall_rtf:.2}",
        dt = sim.config.timing.dt_s * 1e6,
        steps = best.steps,
        it = best.iterations_per_step,
        ns = best.cpu_s * 1e9 / best.steps as f64,
        rtf = best.simulated_s / best.cpu_s,
        cpu = best.cpu_s,
        sim_s = best.simulated_s,
        wall_ns = best.wall_s * 1e9 / best.steps as f64,
        wall_rtf = best.simulated_s / best.wall_s,
    );
}

/// The default case's system at its static state and a state a little into the run.
fn default_system() -> (Simulation, BearingSystem, NewmarkStepper) {
    let sim = simulation("{}");
    let prepared = prepare(&sim.config).expect("the default case prepares");
    let (system, stepper) = prepared
        .model
        .start_at_rest(&prepared.state, sim.config.scheme, NewtonOptions::default())
        .expect("the stepper starts");
    (sim, system, stepper)
}

/// Best of `repeats` timings of `work(iterations)`, in CPU ns per iteration.
fn best_ns(repeats: usize, iterations: u64, mut work: impl FnMut(u64)) -> f64 {
    (0..repeats)
        .map(|_| {
            let start = thread_cpu_s();
            work(iterations);
            (thread_cpu_s() - start) * 1e9 / iterations as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// The pieces of one step of the default case, and what the run loop adds on top of them.
fn bench_pieces() {
    let (sim, mut system, mut stepper) = default_system();
    let dt = sim.config.timing.dt_s;
    // Into the run, past the start, so the state is a moving one.
    for _ in 0..20_000 {
        stepper.step(&mut system, dt).expect("a step");
    }
    let t0 = stepper.time_s();
    let u = stepper.displacement().to_vec();
    let v = stepper.velocity().to_vec();
    let weights = NewtonWeights { mass: 1.0, damping: 0.5 * dt, stiffness: 0.25 * dt * dt };
    let n = u.len();
    let mut force = vec![0.0; n];
    let mut rhs = vec![0.0; n];
    let mut probe = system.clone();
    let same_t = best_ns(5, 200_000, |count| {
        for _ in 0..count {
            probe.force_and_tangent(black_box(t0), black_box(&u), black_box(&v), weights, &mut force).unwrap();
            rhs.copy_from_slice(&force);
            probe.solve_in_place(&mut rhs).unwrap();
            black_box(&rhs);
        }
    });
    // The chord iteration: the force at the same t, solved with the matrix the system holds.
    let chord = best_ns(5, 200_000, |count| {
        for _ in 0..count {
            probe.force(black_box(t0), black_box(&u), black_box(&v), &mut force).unwrap();
            rhs.copy_from_slice(&force);
            probe.solve_in_place(&mut rhs).unwrap();
            black_box(&rhs);
        }
    });
    let mut k = 0u64;
    let new_t = best_ns(5, 200_000, |count| {
        for _ in 0..count {
            k += 1;
            let t = t0 + k as f64 * dt;
            probe.force_and_tangent(black_box(t), black_box(&u), black_box(&v), weights, &mut force).unwrap();
            rhs.copy_from_slice(&force);
            probe.solve_in_place(&mut rhs).unwrap();
            black_box(&rhs);
        }
    });

    let mut iterations = 0u64;
    let mut steps = 0u64;
    let step = best_ns(5, 100_000, |count| {
        for _ in 0..count {
            iterations += u64::from(stepper.step(&mut system, dt).expect("a step").iterations);
            steps += 1;
        }
    });
    let per_step = iterations as f64 / steps as f64;
    // With the default options the first iteration of a step builds the Newton matrix at the new
    // t, the second reuses it (a chord iteration) and any further one rebuilds it at the same t.
    let chord_iterations = (per_step - 1.0).clamp(0.0, 1.0);
    let rebuilt_iterations = (per_step - 2.0).max(0.0);
    let newton = new_t + chord_iterations * chord + rebuilt_iterations * same_t;

    let channels = sim.config.output.channels.len();
    let mut decimator = Decimator::new(sim.config.timing.steps_per_sample as usize, channels).expect("a decimator");
    let frames: Vec<f64> = (0..40 * 4096 * channels).map(|i| (i as f64 * 1e-3).sin()).collect();
    let decimate = best_ns(20, (frames.len() / channels) as u64, |_| {
        let mut sum = 0.0;
        for frame in frames.chunks_exact(channels) {
            if let Ok(Some(out)) = decimator.push(frame) {
                sum += out[0];
            }
        }
        black_box(sum);
    });
    // The outputs read per step (the run loop's frame).
    let read = best_ns(5, 1_000_000, |count| {
        let mut sum = 0.0;
        for _ in 0..count {
            sum += stepper.equilibrium_acceleration(black_box(RING_X)) + stepper.equilibrium_acceleration(RING_Y);
        }
        black_box(sum);
    });

    let run_ns = (0..RUN_REPEATS)
        .map(|_| {
            let run = run_once(&sim);
            run.cpu_s * 1e9 / run.steps as f64
        })
        .fold(f64::INFINITY, f64::min);
    println!();
    println!(
        "pieces of one step, default case, CPU time ({} SIMD ball loop):",
        if system.uses_wide_simd() { "AVX2" } else { "portable" }
    );
    println!("  Newton iteration, force + tangent + solve, same t   {same_t:>6.1} ns");
    println!("  Newton iteration, force + tangent + solve, new t    {new_t:>6.1} ns");
    println!("  chord iteration, force + solve (held matrix), same t {chord:>5.1} ns");
    println!("  Newmark step (stepper)                              {step:>6.1} ns  ({per_step:.2} iterations)");
    println!("    of which Newton iterations                        {newton:>6.1} ns");
    println!("    of which the stepper's own work                   {:>6.1} ns", (step - newton).max(0.0));
    println!(
        "  decimator push ({channels} channels, N = {})             {decimate:>6.1} ns",
        sim.config.timing.steps_per_sample
    );
    println!("  reading the output channels                         {read:>6.1} ns");
    println!("  sim::run, whole step                                {run_ns:>6.1} ns");
    let overhead = run_ns - step - decimate;
    if overhead >= 0.0 {
        println!("    run loop overhead (run - step - decimator)        {overhead:>6.1} ns");
    } else {
        // The pieces are timed apart; their sum can exceed the whole by the timing noise.
        println!("    run loop overhead (run - step - decimator)        below the noise ({overhead:.1} ns)");
    }
}

/// Peak heap and allocations of one default-case run of `duration_s`.
fn bench_memory(duration_s: f64) {
    let sim = simulation(&format!(r#"{{"output": {{"duration_s": {duration_s}}}}}"#));
    let live_before = LIVE_BYTES.load(Ordering::Relaxed);
    PEAK_BYTES.store(live_before, Ordering::Relaxed);
    let allocations_before = ALLOCATIONS.load(Ordering::Relaxed);
    let figures = run_once(&sim);
    let peak = PEAK_BYTES.load(Ordering::Relaxed) - live_before;
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - allocations_before;
    let chunks = sim.config.timing.output_samples.div_ceil(CHUNK_SAMPLES as u64);
    println!(
        "  {duration_s:>4} s signal ({:>7} samples x 2 channels, {:>8} steps, {chunks:>3} chunks): \
         peak heap during the run {:>6.1} KiB, {allocations} allocations",
        sim.config.timing.output_samples,
        figures.steps,
        peak as f64 / 1024.0,
    );
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is not supported by this plain binary.
    let started = Instant::now();
    println!(
        "spall solver benchmark: best of {RUN_REPEATS} runs; load average (1, 5, 15 min) at start {}",
        load_average()
    );
    println!();
    bench_run("default (UER204 outer 0.3 mm, 1 s, 25.6 kHz)", "{}");
    bench_run(
        "healthy 6205 (1797 rpm, 500 N, 1 s, 12 kHz)",
        r#"{"preset": "cwru-6205-healthy-1797", "output": {"channels": ["accel_x", "accel_y"]}}"#,
    );
    // The measurement path's cost (MODEL.md §10: at most 5 % of a step): the CWRU outer-race
    // preset with the ring's channels only, then with the sensor's reading, then with the housing's too.
    bench_run(
        "cwru-6205-outer-1797 without the path (accel_x, accel_y)",
        r#"{"preset": "cwru-6205-outer-1797", "output": {"channels": ["accel_x", "accel_y"]}}"#,
    );
    bench_run(
        "cwru-6205-outer-1797 with the path (+ accel_sensor)",
        r#"{"preset": "cwru-6205-outer-1797", "output": {"channels": ["accel_x", "accel_y", "accel_sensor"]}}"#,
    );
    bench_run(
        "cwru-6205-outer-1797 with the path (+ accel_sensor, accel_housing_x/y)",
        r#"{"preset": "cwru-6205-outer-1797",
            "output": {"channels": ["accel_x", "accel_y", "accel_sensor", "accel_housing_x", "accel_housing_y"]}}"#,
    );
    bench_run(
        "staged zheng2024-outer-2100, 0.5 s",
        r#"{"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.5}}"#,
    );
    // The step cost with and without a varying speed (MODEL.md §9): the same bearing, load, fault
    // and length, at a constant 1800 rpm and on a ramp 1200 -> 2400 rpm.
    bench_run(
        "constant 1800 rpm (UER204 outer 0.3 mm, 1 s)",
        r#"{"operating": {"shaft_speed_rpm": 1800}, "output": {"channels": ["accel_y"]}}"#,
    );
    bench_run(
        "ramp 1200 -> 2400 rpm (UER204 outer 0.3 mm, 1 s)",
        r#"{"operating": {"speed_profile": {"kind": "ramp", "from_rpm": 1200, "to_rpm": 2400, "start_s": 0, "end_s": 1}},
            "output": {"channels": ["accel_y"]}}"#,
    );
    bench_run(
        "sine 1800 +/- 300 rpm at 2 Hz (UER204 outer 0.3 mm, 1 s)",
        r#"{"operating": {"speed_profile": {"kind": "sine", "mean_rpm": 1800, "amplitude_rpm": 300, "frequency_hz": 2}},
            "output": {"channels": ["accel_y"]}}"#,
    );
    bench_pieces();
    println!();
    println!("memory (default case, chunks of {CHUNK_SAMPLES} samples dropped by the sink):");
    bench_memory(0.5);
    bench_memory(2.0);
    println!();
    println!("load average at end {}; bench took {:.1} s", load_average(), started.elapsed().as_secs_f64());
}
