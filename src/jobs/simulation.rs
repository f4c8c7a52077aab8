//! The work of a simulation job: `sim::run` on the blocking pool, its chunks into the store, its
//! errors as job failures that carry the solver's numbers, and the per-channel summary of the signal.

use super::{Job, RunContext, RunError, RunOutcome, Work};
use super::{NewJob, TenantQuota};
use crate::bearing::FaultFrequencies;
use crate::bearing::Geometry;
use crate::signal::{
    AnalysisOptions, Band, MarkerSettings, Preprocess, SignalError, SpectrumPlanner, Verdict, Window, analyze,
    marker_specs, measure_markers, squared_envelope_spectrum, time_indicators,
};
use crate::sim::{Flow, Limits, SimError, Simulation, SimulationRequest, normalize, run};
use crate::solver::{SolverError, SystemError};
use crate::store::{JobFailure, SeriesPlan, SolverTotals};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use utoipa::ToSchema;

use crate::sim::run::MAX_CHUNK_SAMPLES;

/// Builds the work of a validated simulation emitting chunks of the given size: `sim::run` in the
/// service, a stand-in in tests.
pub type WorkFactory = Arc<dyn Fn(&Simulation, usize) -> Work + Send + Sync>;

/// A simulation job as stored: the normalized request (every default filled in, so it means the same
/// to any replica and any later version) and the chunk size its attempts all use, so that a retried
/// attempt produces the same chunks as the one it replaces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationJob {
    /// The normalized request.
    pub request: SimulationRequest,
    /// Samples per channel in each chunk.
    pub chunk_samples: usize,
}

impl SimulationJob {
    /// The job of a normalised simulation for `tenant` (no idempotency key, no campaign), chunked by
    /// `chunk_samples`.
    pub fn new_job(
        simulation: Simulation,
        chunk_samples: usize,
        tenant: &str,
        quota: TenantQuota,
    ) -> serde_json::Result<NewJob<SimulationJob>> {
        let config = &simulation.config;
        let plan = SeriesPlan {
            channels: config.output.channels.iter().map(|c| c.name().to_string()).collect(),
            units: config.output.channels.iter().map(|c| c.unit().to_string()).collect(),
            sample_rate_hz: config.output.sample_rate_hz,
            total_samples: config.timing.output_samples,
        };
        Ok(NewJob {
            request: serde_json::to_value(&simulation.request)?,
            fault_frequencies: config.fault_frequencies_json()?,
            plan,
            run: serde_json::to_value(&simulation.plan)?,
            idempotency: None,
            tenant: tenant.to_string(),
            quota,
            campaign: None,
            data: SimulationJob { request: simulation.request, chunk_samples },
        })
    }
}

impl Job for SimulationJob {
    const KIND: &'static str = "simulation";
    type Context = WorkFactory;

    fn into_work(self, factory: &Arc<WorkFactory>) -> Work {
        let factory = Arc::clone(factory);
        Box::new(move |ctx: &RunContext| {
            // Normalising again rebuilds the model and its static state: solver work, done here on the
            // blocking pool. It accepted this request once, so a refusal now is a bug.
            let simulation = normalize(&self.request, &Limits::accepted()).map_err(|errors| {
                tracing::error!(?errors, "a stored simulation request no longer normalises");
                RunError::Failed(JobFailure::Refused {
                    message: errors.first().map_or_else(String::new, |e| format!("{}: {}", e.pointer, e.message)),
                })
            })?;
            let work = factory(&simulation, self.chunk_samples);
            work(ctx)
        })
    }
}

/// The factory the service uses for every simulation job: `sim::run`, chunked as the job says.
pub fn real_work() -> WorkFactory {
    Arc::new(|simulation: &Simulation, chunk_samples: usize| simulation_work(simulation.clone(), chunk_samples))
}

/// The work of one simulation: runs it, stores its chunks as they come, and summarises each channel at the end.
pub fn simulation_work(simulation: Simulation, chunk_samples: usize) -> Work {
    Box::new(move |ctx: &RunContext| {
        let chunk_samples = chunk_samples.clamp(1, MAX_CHUNK_SAMPLES);
        // The sink can only say "stop"; the reason is kept here for the job's failure.
        let mut emit_error = None;
        let result = run(
            &simulation,
            chunk_samples,
            ctx.cancel_flag(),
            &mut |progress| ctx.report_progress(progress.fraction),
            &mut |chunk| match ctx.emit(chunk.samples) {
                Ok(()) => Flow::Continue,
                Err(e) => {
                    emit_error = Some(e);
                    Flow::Stop
                }
            },
        );
        let summary = match result {
            Ok(summary) => summary,
            Err(SimError::ConsumerGone { output_samples }) => {
                tracing::error!(output_samples, "the run stopped because its chunks could not be stored");
                return Err(emit_error.unwrap_or(RunError::Failed(JobFailure::Internal)));
            }
            Err(e) => return Err(run_error(&e, simulation.config.timing.dt_s)),
        };
        tracing::info!(
            steps = summary.internal_steps,
            newton_iterations = summary.newton_iterations,
            mean_iterations_per_step = summary.mean_iterations_per_step(),
            max_iterations_per_step = summary.max_iterations_per_step,
            "simulation finished"
        );
        let mut channels = serde_json::Map::new();
        // The plain envelope's lines at the nominal fault frequencies mean something at a constant speed only.
        let config = &simulation.config;
        let constant_speed = config.fault_frequency_ranges.is_none();
        let mut planner = SpectrumPlanner::new();
        for (index, channel) in config.output.channels.iter().enumerate() {
            let samples = ctx.read_channel(index)?;
            if let Some(mut s) = channel_summary(&samples, channel.unit()) {
                if channel.is_acceleration() && constant_speed {
                    let fs = config.output.sample_rate_hz;
                    let band = simulation.plan.envelope_band_hz;
                    s.envelope = envelope_lines(&samples, fs, band, &config.fault_frequencies, &mut planner);
                    s.diagnosis = diagnosis_summary(
                        &samples,
                        fs,
                        &config.bearing.geometry,
                        config.operating.shaft_speed_rpm,
                        band,
                        &mut planner,
                    );
                }
                let value = serde_json::to_value(s).map_err(|e| {
                    tracing::error!(error = %e, "a channel summary does not serialise");
                    RunError::Failed(JobFailure::Internal)
                })?;
                channels.insert(channel.name().to_string(), value);
            }
        }
        Ok(RunOutcome {
            solver: SolverTotals {
                steps: summary.internal_steps,
                newton_iterations: summary.newton_iterations,
                max_iterations_per_step: summary.max_iterations_per_step,
            },
            summary: Some(serde_json::Value::Object(channels)),
        })
    })
}

/// The job's end for a run that stopped early: cancelled, or failed with the numbers of the failure.
pub fn run_error(error: &SimError, time_step_s: f64) -> RunError {
    let message = error.to_string();
    let failure = match error {
        SimError::Cancelled { simulated_s } => {
            // The run reports the time it reached; the step is fixed, so that is the step count.
            let steps = if time_step_s > 0.0 { (simulated_s / time_step_s).round().max(0.0) as u64 } else { 0 };
            return RunError::Cancelled { steps };
        }
        // The message keeps the last correction and the tolerance it had to meet.
        SimError::Solver(SolverError::NewtonNotConverged { time_s, iterations, scaled_residual, .. }) => {
            JobFailure::Solver {
                message,
                time_s: Some(*time_s),
                iterations: Some(*iterations),
                residual: Some(*scaled_residual),
            }
        }
        SimError::Solver(
            SolverError::NonFinite { time_s, dof }
            | SolverError::System(SystemError::NonFinite { time_s, dof } | SystemError::Singular { time_s, dof, .. }),
        ) => JobFailure::NonFinite { message, time_s: *time_s, dof: *dof },
        SimError::Solver(_) => JobFailure::Solver { message, time_s: None, iterations: None, residual: None },
        SimError::NonFiniteOutput { sample, channel, time_s } => {
            JobFailure::NonFiniteOutput { message, sample: *sample, channel: channel.to_string(), time_s: *time_s }
        }
        // Normalisation already built this model and this growth law; these only happen if that changes.
        SimError::Model(_) | SimError::Growth(_) => JobFailure::Refused { message },
        SimError::ConsumerGone { .. } => JobFailure::Internal,
    };
    RunError::Failed(failure)
}

/// What the status shows of one channel of a finished signal: statistics about its mean, in the channel's unit.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[schema(example = json!({"unit": "m/s^2", "mean": 0.0012, "rms": 41.3, "peak": 187.0, "peak_to_peak": 352.6,
    "crest_factor": 4.53, "kurtosis": 4.1, "skewness": 0.08}))]
pub struct ChannelSummary {
    /// The unit of `mean`, `rms`, `peak` and `peak_to_peak` (the channel's unit, e.g. `m/s^2`).
    pub unit: String,
    /// Mean, removed before the other statistics.
    pub mean: f64,
    /// Root mean square about the mean.
    pub rms: f64,
    /// Largest absolute deviation from the mean.
    pub peak: f64,
    /// Maximum minus minimum.
    pub peak_to_peak: f64,
    /// Peak over RMS; absent for a constant channel.
    pub crest_factor: Option<f64>,
    /// Fourth standardised moment (3 for Gaussian noise, not excess); absent for a constant channel.
    pub kurtosis: Option<f64>,
    /// Third standardised moment; absent for a constant channel.
    pub skewness: Option<f64>,
    /// Acceleration channels at a constant speed: the squared-envelope spectrum's lines at the
    /// fault frequencies, in the plan's envelope band.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub envelope: Option<EnvelopeLines>,
    /// Acceleration channels at a constant speed: the service's diagnosis of the signal, as
    /// `GET /v1/simulations/{id}/spectrum` makes it with its defaults (the plan's envelope band).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<DiagnosisSummary>,
}

/// The verdict of the service's diagnosis and its score; the spectrum endpoint gives the evidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct DiagnosisSummary {
    /// `outer_race`, `inner_race`, `ball`, `cage` or `none`.
    pub verdict: Verdict,
    /// The verdict family's score (dB of its fundamental above the support threshold, plus its
    /// harmonics' and sidebands' shares); 0 for `none`.
    pub score_db: f64,
}

/// The squared-envelope spectrum (Hann window, in the plan's band) at each fault family's fundamental:
/// the largest bin within 2 % of it, as the spectrum endpoint's markers measure them. In (m/s^2)^2.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct EnvelopeLines {
    /// The band demodulated (Hz).
    pub band_hz: [f64; 2],
    /// At 1 x BPFO ((m/s^2)^2).
    pub bpfo_m2_s4: Option<f64>,
    /// At 1 x BPFI ((m/s^2)^2).
    pub bpfi_m2_s4: Option<f64>,
    /// At 2 x BSF, a ball defect's strike rate ((m/s^2)^2).
    pub two_bsf_m2_s4: Option<f64>,
}

/// The envelope lines of an acceleration channel; `None` when the record is too short for the band.
pub fn envelope_lines(
    samples: &[f64],
    sample_rate_hz: f64,
    band_hz: [f64; 2],
    frequencies: &FaultFrequencies,
    planner: &mut SpectrumPlanner,
) -> Option<EnvelopeLines> {
    let band = Band::new(band_hz[0], band_hz[1]);
    let envelope = squared_envelope_spectrum(samples, sample_rate_hz, band, Window::Hann, None, planner).ok()?;
    let markers = measure_markers(&envelope.spectrum, &marker_specs(frequencies, 1, 0), &MarkerSettings::default());
    let line = |label: &str| markers.iter().find(|m| m.label == label).and_then(|m| m.amplitude);
    Some(EnvelopeLines {
        band_hz,
        bpfo_m2_s4: line("1xBPFO"),
        bpfi_m2_s4: line("1xBPFI"),
        two_bsf_m2_s4: line("1x2BSF"),
    })
}

/// The service's diagnosis of an acceleration signal at a constant speed: the analysis the spectrum
/// endpoint runs by default, in the plan's envelope band (the fast kurtogram's when that band does
/// not fit below Nyquist). `None` when the signal is too short to analyse.
pub fn diagnosis_summary(
    samples: &[f64],
    sample_rate_hz: f64,
    bearing: &Geometry,
    shaft_speed_rpm: f64,
    plan_band_hz: [f64; 2],
    planner: &mut SpectrumPlanner,
) -> Option<DiagnosisSummary> {
    let [low, high] = plan_band_hz;
    let fits = low > 0.0 && low < high && high <= sample_rate_hz / 2.0;
    let options = AnalysisOptions {
        band_low_hz: fits.then_some(low),
        band_high_hz: fits.then_some(high),
        // The model's own signal in its planned resonance band holds no foreign discrete lines to
        // whiten away, and the summary stays comparable with the jobs summarised before.
        preprocess: Preprocess::None,
        ..AnalysisOptions::default()
    };
    let analysis = analyze(samples, sample_rate_hz, bearing, shaft_speed_rpm, &options, planner).ok()?;
    let diagnosis = &analysis.diagnosis;
    let score_db = match diagnosis.verdict {
        Verdict::OuterRace => diagnosis.scores.outer_race,
        Verdict::InnerRace => diagnosis.scores.inner_race,
        Verdict::Ball => diagnosis.scores.ball,
        Verdict::Cage => diagnosis.scores.cage,
        Verdict::None | Verdict::Inconclusive => 0.0,
    };
    Some(DiagnosisSummary { verdict: diagnosis.verdict, score_db })
}

/// The summary of one channel from `signal`'s time-domain indicators; `None` for an empty channel.
pub fn channel_summary(samples: &[f64], unit: &str) -> Option<ChannelSummary> {
    match time_indicators(samples) {
        Ok(t) => Some(ChannelSummary {
            unit: unit.to_string(),
            mean: t.mean_m_s2,
            rms: t.rms_m_s2,
            peak: t.peak_m_s2,
            peak_to_peak: t.peak_to_peak_m_s2,
            crest_factor: Some(t.crest_factor),
            kurtosis: Some(t.kurtosis),
            skewness: Some(t.skewness),
            envelope: None,
            diagnosis: None,
        }),
        // A constant channel (e.g. the fault size under the constant law) has no shape statistics.
        Err(SignalError::ConstantSignal { value }) => Some(ChannelSummary {
            unit: unit.to_string(),
            mean: value,
            rms: 0.0,
            peak: 0.0,
            peak_to_peak: 0.0,
            crest_factor: None,
            kurtosis: None,
            skewness: None,
            envelope: None,
            diagnosis: None,
        }),
        Err(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelError;

    #[test]
    fn newton_failures_keep_their_numbers_and_cancellation_counts_steps() {
        let e = SimError::Solver(SolverError::NewtonNotConverged {
            time_s: 0.0123,
            iterations: 50,
            scaled_residual: 2.5e-3,
            correction_m: 1e-9,
            tolerance_m: 1e-16,
        });
        match run_error(&e, 1e-6) {
            RunError::Failed(JobFailure::Solver { message, time_s, iterations, residual }) => {
                assert!(message.contains("0.0123") && message.contains("50"), "{message}");
                assert!(message.contains("tolerance"), "the correction and tolerance stay in the message: {message}");
                assert_eq!((time_s, iterations, residual), (Some(0.0123), Some(50), Some(2.5e-3)));
            }
            other => panic!("{other:?}"),
        }
        let e = SimError::Solver(SolverError::System(SystemError::Singular { time_s: 0.5, dof: 3, pivot: 0.0 }));
        assert!(matches!(run_error(&e, 1e-6), RunError::Failed(JobFailure::NonFinite { time_s: 0.5, dof: 3, .. })));
        let e = SimError::Cancelled { simulated_s: 0.0125 };
        assert_eq!(run_error(&e, 0.9765625e-6), RunError::Cancelled { steps: 12800 });
        let e = SimError::NonFiniteOutput { sample: 7, channel: "accel_y", time_s: 7.0 / 25600.0 };
        match run_error(&e, 1e-6) {
            RunError::Failed(JobFailure::NonFiniteOutput { sample, channel, .. }) => {
                assert_eq!((sample, channel.as_str()), (7, "accel_y"));
            }
            other => panic!("{other:?}"),
        }
        let e = SimError::Model(ModelError::DefectTooLarge { size_m: 5e-3, limit_m: 3.96e-3 });
        assert!(matches!(run_error(&e, 1e-6), RunError::Failed(JobFailure::Refused { .. })));
    }

    #[test]
    fn the_work_stores_every_sample_in_chunks_and_reports_the_solver_and_a_summary() {
        use crate::sim::{SimulationRequest, normalize, parse_json};
        use crate::store::SeriesPlan;
        let request: SimulationRequest = parse_json(br#"{"output": {"duration_s": 0.02}}"#).unwrap();
        let sim = normalize(&request, &crate::sim::Limits::default()).unwrap();
        let plan = SeriesPlan {
            channels: sim.config.output.channels.iter().map(|c| c.name().to_string()).collect(),
            units: sim.config.output.channels.iter().map(|c| c.unit().to_string()).collect(),
            sample_rate_hz: sim.config.output.sample_rate_hz,
            total_samples: sim.config.timing.output_samples,
        };
        let (samples, result, chunks) = super::super::run_in_place(simulation_work(sim.clone(), 100), plan);
        assert_eq!(chunks.iter().map(|c| c.len() as u64).sum::<u64>(), 512, "every sample is stored");
        assert_eq!(samples, 512, "0.02 s at 25.6 kHz");
        let outcome = result.unwrap();
        // Every planned step (settling and output, N = 40 per sample) and the filter's flush.
        assert!(outcome.solver.steps >= sim.plan.internal_steps, "{:?}", outcome.solver);
        assert!(outcome.solver.newton_iterations >= outcome.solver.steps);
        let summary = outcome.summary.unwrap();
        for channel in ["accel_x", "accel_y"] {
            let c = &summary[channel];
            assert_eq!(c["unit"], "m/s^2");
            assert!(c["rms"].as_f64().unwrap() > 0.0 && c["crest_factor"].as_f64().unwrap() >= 1.0, "{c}");
        }
    }

    #[test]
    fn envelope_lines_read_the_modulation_of_an_am_carrier_at_bpfo_and_nothing_at_bpfi() {
        // a (1 + m cos 2 pi BPFO t) sin 2 pi 3 kHz t: its squared envelope reads 2 m a^2 at BPFO.
        let bearing = crate::bearing::catalog::lookup("UER204").unwrap().geometry;
        let f = FaultFrequencies::at_rpm(&bearing, 2100.0);
        let (fs, a, m) = (25600.0, 2.0, 0.5);
        let x: Vec<f64> = (0..25600)
            .map(|i| {
                let t = i as f64 / fs;
                a * (1.0 + m * (2.0 * std::f64::consts::PI * f.bpfo_hz * t).cos())
                    * (2.0 * std::f64::consts::PI * 3000.0 * t).sin()
            })
            .collect();
        let mut planner = SpectrumPlanner::new();
        let lines = envelope_lines(&x, fs, [2000.0, 4000.0], &f, &mut planner).unwrap();
        let bpfo = lines.bpfo_m2_s4.unwrap();
        assert!((bpfo - 2.0 * m * a * a).abs() < 0.05 * 2.0 * m * a * a, "{lines:?}");
        assert!(lines.bpfi_m2_s4.unwrap() < 1e-3 * bpfo && lines.two_bsf_m2_s4.unwrap() < 1e-3 * bpfo, "{lines:?}");
        assert!(envelope_lines(&x[..8], fs, [2000.0, 4000.0], &f, &mut planner).is_none(), "too short for the band");
    }

    #[test]
    fn the_diagnosis_names_a_carrier_modulated_at_bpfo_outer_race_and_calls_plain_noise_none() {
        use crate::signal::synthetic::{Noise, amplitude_modulated};
        let bearing = crate::bearing::catalog::lookup("UER204").unwrap().geometry;
        let f = FaultFrequencies::at_rpm(&bearing, 2100.0);
        let (fs, n) = (25600.0, 32768);
        let noise = Noise::new(7).gaussian(n, 1.0);
        let carrier = amplitude_modulated(n, fs, 3000.0, f.bpfo_hz, 0.8, 2.0);
        let faulty: Vec<f64> = carrier.iter().zip(&noise).map(|(c, w)| c + w).collect();
        let mut planner = SpectrumPlanner::new();
        let band = [2000.0, 4000.0];
        let d = diagnosis_summary(&faulty, fs, &bearing, 2100.0, band, &mut planner).unwrap();
        assert_eq!(d.verdict, Verdict::OuterRace, "{d:?}");
        assert!(d.score_db > 0.0, "{d:?}");
        let healthy = diagnosis_summary(&noise, fs, &bearing, 2100.0, band, &mut planner).unwrap();
        assert_eq!(healthy, DiagnosisSummary { verdict: Verdict::None, score_db: 0.0 });
        // A plan band above Nyquist leaves the choice to the kurtogram, which finds an impulsive band:
        // decaying 4 kHz resonances struck at BPFO.
        let strikes = crate::signal::synthetic::ImpulseTrain::new(f.bpfo_hz, 4000.0, 0.05, 5.0).samples(n, fs);
        let impacts: Vec<f64> = strikes.iter().zip(&noise).map(|(s, w)| s + w).collect();
        let d = diagnosis_summary(&impacts, fs, &bearing, 2100.0, [20000.0, 40000.0], &mut planner).unwrap();
        assert_eq!(d.verdict, Verdict::OuterRace, "{d:?}");
        assert!(diagnosis_summary(&faulty[..16], fs, &bearing, 2100.0, band, &mut planner).is_none());
    }

    #[test]
    fn a_summary_is_the_time_indicators_and_a_constant_channel_has_no_shape() {
        // A sinusoid: RMS a / sqrt 2, crest factor sqrt 2, kurtosis 1.5.
        let x: Vec<f64> = (0..4000).map(|i| 3.0 * (2.0 * std::f64::consts::PI * i as f64 / 100.0).sin()).collect();
        let s = channel_summary(&x, "m/s^2").unwrap();
        assert!((s.rms - 3.0 / 2f64.sqrt()).abs() < 1e-9, "{s:?}");
        assert!((s.crest_factor.unwrap() - 2f64.sqrt()).abs() < 1e-6, "{s:?}");
        assert!((s.kurtosis.unwrap() - 1.5).abs() < 1e-9, "{s:?}");
        let c = channel_summary(&[0.3; 10], "mm").unwrap();
        assert!((c.mean - 0.3).abs() < 1e-15, "{c:?}");
        assert_eq!((c.rms, c.kurtosis, c.crest_factor), (0.0, None, None));
        assert!(channel_summary(&[], "mm").is_none());
    }
}
