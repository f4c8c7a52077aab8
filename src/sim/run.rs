//! The run: a validated request becomes a stream of chunks of output samples.
//!
//! The solver steps at dt = 1/(N fs_out) from the static state at t = 0. Every internal state
//! goes through the anti-alias decimator, settling included, so the filter is full of real signal
//! when the first output sample (t = settle) comes out; the physics keeps running for the
//! filter's delay past the end, so the last sample is exact too. Memory is bounded by the chunk
//! size and the filter, not by the signal length.

use super::error::SimError;
use super::normalize::Simulation;
use super::prepare::{Prepared, prepare};
use super::request::Channel;
use crate::model::random::{Rng, streams};
use crate::model::sensor::Readings;
use crate::model::{Background, MeasurementPath, RING_X, RING_Y, SpeedSchedule, rpm_to_rad_per_s};
use crate::solver::{Decimator, NewtonOptions};
use std::collections::VecDeque;
use std::f64::consts::TAU;
use std::sync::atomic::{AtomicBool, Ordering};

/// A block of consecutive output samples, one vector per channel in the request's channel order.
#[derive(Debug, Clone, PartialEq)]
pub struct Chunk {
    /// 0 for the first chunk of a run, then 1, 2, ...
    pub index: u64,
    /// Index of the chunk's first sample in the output signal.
    pub start_sample: u64,
    /// Samples per channel, channels in request order, all of the same length.
    pub samples: Vec<Vec<f32>>,
}

impl Chunk {
    /// Samples per channel in this chunk.
    pub fn len(&self) -> usize {
        self.samples.first().map_or(0, Vec::len)
    }

    /// True for a chunk without samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How far a run has come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Internal steps done over the steps planned, 0..1.
    pub fraction: f64,
    /// Simulated time reached (s), settling included.
    pub simulated_s: f64,
    /// Output samples emitted so far.
    pub output_samples: u64,
}

/// What the consumer of the chunks says back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// The consumer went away: stop the run.
    Stop,
}

/// How a finished run went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    /// Output samples per channel.
    pub output_samples: u64,
    /// Internal steps taken, settling and filter flush included.
    pub internal_steps: u64,
    /// Newton iterations over all steps.
    pub newton_iterations: u64,
    /// The most Newton iterations any step needed.
    pub max_iterations_per_step: u32,
    /// The step used (s).
    pub time_step_s: f64,
}

impl RunSummary {
    /// Mean Newton iterations per internal step.
    pub fn mean_iterations_per_step(&self) -> f64 {
        if self.internal_steps == 0 { 0.0 } else { self.newton_iterations as f64 / self.internal_steps as f64 }
    }
}

/// Where an output channel's values come from.
#[derive(Debug, Clone, Copy)]
enum Source {
    /// A filtered ring quantity: index into the decimator's frame.
    Filtered(usize),
    /// The defect length, sampled on the output grid (a monotone path must stay monotone, so it
    /// is not filtered).
    FaultSize,
    /// The shaft speed, exact at the sample's own time.
    ShaftSpeed,
    /// The tach square wave, exact at the sample's own time (a filtered square wave would ring).
    Tach,
    /// The sensor's reading: a filtered quantity (index into the frame) plus the background,
    /// added after decimation (MODEL.md §10).
    Sensor(usize),
}

/// Tach high level (V).
pub const TACH_HIGH_V: f64 = 5.0;

/// The speed and tach channels: exact functions of the profile at each output instant.
struct SpeedChannels {
    schedule: Option<SpeedSchedule>,
    rate_rad_per_s: f64,
    pulses_per_rev: f64,
}

impl SpeedChannels {
    /// (shaft speed in rad/s, shaft angle since the first output sample in rad) at output time `t_o` (s).
    fn rate_and_angle(&mut self, t_o: f64) -> (f64, f64) {
        match &mut self.schedule {
            Some(s) => (s.profile().rate_at(t_o), s.output_angle(t_o)),
            None => (self.rate_rad_per_s, self.rate_rad_per_s * t_o),
        }
    }

    /// (shaft speed in rpm, tach in V) at output time `t_o` (s).
    fn at(&mut self, t_o: f64) -> (f64, f64) {
        // The angle since the first output sample: the tach is high there (Phi = 0).
        let (rate, angle) = self.rate_and_angle(t_o);
        let cycles = self.pulses_per_rev * angle / TAU;
        let tach = if cycles - cycles.floor() < 0.5 { TACH_HIGH_V } else { 0.0 };
        (rate * 60.0 / TAU, tach)
    }
}

/// Ring quantities the decimator filters, in frame order, for the channels requested.
fn filtered_quantities(channels: &[Channel]) -> (Vec<Channel>, Vec<Source>) {
    let mut filtered = Vec::new();
    let mut sources = Vec::with_capacity(channels.len());
    for &c in channels {
        if c == Channel::FaultSizeMm {
            sources.push(Source::FaultSize);
        } else if c == Channel::ShaftSpeedRpm {
            sources.push(Source::ShaftSpeed);
        } else if c == Channel::TachV {
            sources.push(Source::Tach);
        } else if c == Channel::AccelSensor {
            sources.push(Source::Sensor(filtered.len()));
            filtered.push(c);
        } else {
            sources.push(Source::Filtered(filtered.len()));
            filtered.push(c);
        }
    }
    (filtered, sources)
}

/// Largest chunk a run emits (samples per channel), whatever it is asked for.
pub const MAX_CHUNK_SAMPLES: usize = 1 << 20;

/// Runs a normalised simulation, emitting chunks of at most `chunk_samples` samples per channel.
///
/// `progress` is called after every chunk; `cancel` is checked once per output sample (every N
/// internal steps). Same configuration and seed give the same samples, bit for bit.
pub fn run(
    simulation: &Simulation,
    chunk_samples: usize,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(Progress),
    sink: &mut dyn FnMut(Chunk) -> Flow,
) -> Result<RunSummary, SimError> {
    let config = &simulation.config;
    let Prepared { model, state, .. } = prepare(config)?;
    let (mut system, mut stepper) = model.start_at_rest(&state, config.scheme, NewtonOptions::default())?;
    let timing = config.timing;
    let n = timing.steps_per_sample as usize;
    let dt = timing.dt_s;
    let channels = &config.output.channels;
    let (filtered, sources) = filtered_quantities(channels);
    let mut decimator = Decimator::new(n, filtered.len().max(1))?;
    let mut frame = vec![0.0; filtered.len().max(1)];

    let settle_samples = timing.settle_steps / n as u64;
    // Frame k out of the decimator is the filtered signal at input index (k - latency) N; output
    // sample j sits at input index (settle_samples + j) N.
    let skip_frames = settle_samples + decimator.output_latency() as u64;
    let planned_steps = timing.internal_steps + decimator.delay_input_samples() as u64;
    let total = timing.output_samples;
    let chunk_samples = chunk_samples.clamp(1, total.min(MAX_CHUNK_SAMPLES as u64) as usize);

    let mut noise = (config.output.noise_rms_m_s2 > 0.0)
        .then(|| (Rng::stream(config.seed, streams::MEASUREMENT_NOISE), config.output.noise_rms_m_s2));
    // The fault size at grid instants whose filtered frame has not come out yet (bounded by the latency).
    let mut pending_sizes: VecDeque<f64> = VecDeque::with_capacity(decimator.output_latency() + 2);
    let mut speed = SpeedChannels {
        schedule: config.operating.speed_profile.clone().map(|p| SpeedSchedule::new(p, config.output.settle_s)),
        rate_rad_per_s: rpm_to_rad_per_s(config.operating.shaft_speed_rpm),
        pulses_per_rev: f64::from(config.output.tach_pulses_per_rev),
    };
    let wants_speed = sources.iter().any(|s| matches!(s, Source::ShaftSpeed | Source::Tach));
    // The measurement path (MODEL.md §10), only when one of its channels is asked for: it reads
    // the outer race's force of each accepted step, one-way.
    let sensor = config.sensor.as_ref().filter(|_| channels.iter().any(|c| c.needs_sensor()));
    let mut path = match sensor {
        Some(params) => {
            let housing = channels.iter().any(|c| matches!(c, Channel::AccelHousingX | Channel::AccelHousingY));
            let mut path = MeasurementPath::new(params, dt, housing).map_err(SimError::Model)?;
            path.start(system.housing_force_n(stepper.displacement()));
            Some(path)
        }
        None => None,
    };
    let mut background = sensor.map(|p| Background::new(&p.background, config.seed));
    let mut readings = Readings::default();
    let mut chunk = new_chunk(0, 0, channels.len(), chunk_samples);
    let mut frames_out = 0u64;
    let mut emitted = 0u64;
    let mut steps = 0u64;
    let mut iterations = 0u64;
    let mut max_iterations = 0u32;

    let mut input_index = 0u64;
    loop {
        // The state at input_index (input 0 is the static state at t = 0).
        let u = stepper.displacement();
        let v = stepper.velocity();
        for (slot, quantity) in frame.iter_mut().zip(&filtered) {
            *slot = match quantity {
                Channel::AccelX => stepper.equilibrium_acceleration(RING_X),
                Channel::AccelY => stepper.equilibrium_acceleration(RING_Y),
                Channel::VelX => v[RING_X],
                Channel::VelY => v[RING_Y],
                Channel::DispX => u[RING_X],
                Channel::DispY => u[RING_Y],
                Channel::AccelSensor => readings.sensor,
                Channel::AccelHousingX => readings.housing_x,
                Channel::AccelHousingY => readings.housing_y,
                Channel::FaultSizeMm | Channel::ShaftSpeedRpm | Channel::TachV => 0.0,
            };
        }
        if input_index.is_multiple_of(n as u64) && input_index >= settle_samples * n as u64 {
            pending_sizes.push_back(system.fault_size_m() * 1e3);
        }
        if let Some(out) = decimator.push(&frame)? {
            frames_out += 1;
            if frames_out > skip_frames {
                let j = emitted;
                // One size per output sample by construction; were it ever missing, the NaN is
                // caught below as a non-finite output rather than emitted as a 0 mm defect.
                let size_mm = pending_sizes.pop_front().unwrap_or(f64::NAN);
                let (rpm, tach) =
                    if wants_speed { speed.at(j as f64 / config.output.sample_rate_hz) } else { (f64::NAN, f64::NAN) };
                for (c, source) in sources.iter().enumerate() {
                    let mut value = match *source {
                        Source::Filtered(i) => out[i],
                        Source::FaultSize => size_mm,
                        Source::ShaftSpeed => rpm,
                        Source::Tach => tach,
                        Source::Sensor(i) => match background.as_mut() {
                            Some(b) => {
                                let t_o = j as f64 / config.output.sample_rate_hz;
                                let (_, angle) = speed.rate_and_angle(t_o);
                                out[i] + b.sample(t_o, angle)
                            }
                            None => out[i],
                        },
                    };
                    if let Some((rng, rms)) = noise.as_mut()
                        && matches!(channels[c], Channel::AccelX | Channel::AccelY)
                    {
                        value += *rms * rng.standard_normal();
                    }
                    let sample = value as f32;
                    if !sample.is_finite() {
                        return Err(SimError::NonFiniteOutput {
                            sample: j,
                            channel: channels[c].name(),
                            time_s: j as f64 / config.output.sample_rate_hz,
                        });
                    }
                    chunk.samples[c].push(sample);
                }
                emitted += 1;
                if chunk.len() == chunk_samples || emitted == total {
                    let next = new_chunk(chunk.index + 1, emitted, channels.len(), chunk_samples);
                    let full = std::mem::replace(&mut chunk, next);
                    if sink(full) == Flow::Stop {
                        return Err(SimError::ConsumerGone { output_samples: emitted });
                    }
                    progress(Progress {
                        fraction: (steps as f64 / planned_steps as f64).min(1.0),
                        simulated_s: stepper.time_s(),
                        output_samples: emitted,
                    });
                }
                if emitted == total {
                    break;
                }
            }
            if cancel.load(Ordering::Relaxed) {
                return Err(SimError::Cancelled { simulated_s: stepper.time_s() });
            }
        }
        let report = stepper.step(&mut system, dt)?;
        if let Some(p) = path.as_mut() {
            readings = p.step(system.housing_force_n(stepper.displacement()));
        }
        steps += 1;
        iterations += u64::from(report.iterations);
        max_iterations = max_iterations.max(report.iterations);
        input_index += 1;
    }
    Ok(RunSummary {
        output_samples: emitted,
        internal_steps: steps,
        newton_iterations: iterations,
        max_iterations_per_step: max_iterations,
        time_step_s: dt,
    })
}

fn new_chunk(index: u64, start_sample: u64, channels: usize, capacity: usize) -> Chunk {
    Chunk { index, start_sample, samples: (0..channels).map(|_| Vec::with_capacity(capacity)).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Limits, normalize, parse_json};

    /// The whole first channel of a run.
    fn first_channel(sim: &crate::sim::Simulation) -> Vec<f64> {
        let mut values = Vec::new();
        run(sim, 100, &AtomicBool::new(false), &mut |_| {}, &mut |chunk| {
            values.extend(chunk.samples[0].iter().map(|&v| f64::from(v)));
            Flow::Continue
        })
        .unwrap();
        values
    }

    #[test]
    fn the_fault_size_channel_is_the_size_at_each_output_samples_own_time() {
        // 0.3 -> 0.5 mm linearly over the 20 ms signal, after 10 ms of settling.
        let body = br#"{"fault": {"size": {"law": "linear", "from_mm": 0.3, "to_mm": 0.5}},
            "output": {"duration_s": 0.02, "settle_s": 0.01, "channels": ["fault_size_mm", "accel_y"]}}"#;
        let sim = normalize(&parse_json(body).unwrap(), &Limits::default()).unwrap();
        let sizes = first_channel(&sim);
        let fs = sim.config.output.sample_rate_hz;
        assert_eq!(sizes.len() as u64, sim.config.timing.output_samples);
        for (j, size) in sizes.iter().enumerate() {
            let expected = 0.3 + 0.2 * (j as f64 / fs) / 0.02;
            // One sample off would be 0.39 um off: f32 keeps 0.06 nm here.
            assert!((size - expected).abs() < 1e-6, "sample {j}: {size} mm, expected {expected} mm");
        }
    }

    #[test]
    fn the_size_law_replayed_without_the_solver_is_the_fault_size_channel() {
        // A staged (random, seeded) law: replayed on a coarser grid it still lands on the channel.
        let body = br#"{"fault": {"size": {"law": "staged", "stages_mm": [0.1, 0.2, 0.4]}}, "seed": 11,
            "output": {"duration_s": 0.02, "settle_s": 0.005, "channels": ["fault_size_mm"]}}"#;
        let sim = normalize(&parse_json(body).unwrap(), &Limits::default()).unwrap();
        let sizes = first_channel(&sim);
        let fs = sim.config.output.sample_rate_hz;
        let every = 37;
        let times: Vec<f64> = (0..sizes.len()).step_by(every).map(|j| j as f64 / fs).collect();
        let replayed = crate::sim::prepare::fault_size_mm(&sim.config, &times).unwrap().unwrap();
        assert!(replayed.last() > replayed.first(), "the defect grows: {replayed:?}");
        for (k, size) in replayed.iter().enumerate() {
            let recorded = sizes[k * every];
            assert!((size - recorded).abs() < 1e-6 * size.max(1.0), "sample {}: {size} vs {recorded}", k * every);
        }
        let healthy =
            normalize(&parse_json(br#"{"fault": {"location": "none"}}"#).unwrap(), &Limits::default()).unwrap();
        assert_eq!(crate::sim::prepare::fault_size_mm(&healthy.config, &times).unwrap(), None);
    }

    /// Every channel of a run, in request order.
    fn all_channels(sim: &crate::sim::Simulation) -> Vec<Vec<f32>> {
        let mut values = vec![Vec::new(); sim.config.output.channels.len()];
        run(sim, 1000, &AtomicBool::new(false), &mut |_| {}, &mut |chunk| {
            for (v, c) in values.iter_mut().zip(&chunk.samples) {
                v.extend_from_slice(c);
            }
            Flow::Continue
        })
        .unwrap();
        values
    }

    #[test]
    fn the_measurement_path_is_one_way_the_ring_channels_do_not_change() {
        let plain = br#"{"preset": "cwru-6205-outer-1797", "output": {"duration_s": 0.02, "settle_s": 0.01,
            "channels": ["accel_x", "accel_y"]}}"#;
        let with = br#"{"preset": "cwru-6205-outer-1797", "output": {"duration_s": 0.02, "settle_s": 0.01,
            "channels": ["accel_x", "accel_y", "accel_sensor", "accel_housing_x", "accel_housing_y"]}}"#;
        let a = all_channels(&normalize(&parse_json(plain).unwrap(), &Limits::default()).unwrap());
        let b = all_channels(&normalize(&parse_json(with).unwrap(), &Limits::default()).unwrap());
        assert_eq!(a[0], b[0]);
        assert_eq!(a[1], b[1]);
        let rms = |x: &[f32]| (x.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
        // The outer race's impacts reach the housing and, lifted by the resonance, the sensor.
        let (sensor, hx, hy) = (rms(&b[2]), rms(&b[3]), rms(&b[4]));
        assert!(sensor > 0.5 && hy > 0.05 && hx > 0.0, "{sensor} {hx} {hy}");
    }

    #[test]
    fn the_same_seed_gives_the_same_sensor_signal_and_another_seed_another() {
        let body = |seed: u64| {
            format!(
                r#"{{"preset": "cwru-6205-healthy-1797", "seed": {seed},
                "output": {{"duration_s": 0.01, "settle_s": 0.005, "channels": ["accel_sensor"]}}}}"#
            )
        };
        let sim = |seed| normalize(&parse_json(body(seed).as_bytes()).unwrap(), &Limits::default()).unwrap();
        let (a, b, c) = (all_channels(&sim(4)), all_channels(&sim(4)), all_channels(&sim(5)));
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
