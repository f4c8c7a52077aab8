//! The step counts of a run: N internal steps per output sample (MODEL.md §6), checked against
//! what the decimator can build, and the job's step total against `limits.max_steps_per_job`.

use super::config::{Output, Timing};
use super::limits::Limits;
use crate::solver::decimate::MAX_STEPS_PER_SAMPLE;
use crate::solver::{Decimator, SolverError, choose_steps_per_sample, steps_per_sample};
use crate::validation::{FieldErrors, Limit, number};

/// Why a requested time step cannot be served at an output sample rate.
#[derive(Debug, Clone, PartialEq)]
enum DecimationRefusal {
    /// More internal steps per output sample than the decimator takes.
    TooManySteps { sample_rate_hz: f64, dt_requested_s: f64 },
    /// N has a large prime factor: its anti-alias filter would need too many taps.
    TooManyTaps { sample_rate_hz: f64, dt_requested_s: f64, n: usize, taps: usize, limit: usize, smooth: usize },
    /// Anything else the decimator refuses.
    Decimator { sample_rate_hz: f64, dt_requested_s: f64, error: SolverError },
}

impl std::fmt::Display for DecimationRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::TooManySteps { sample_rate_hz, dt_requested_s } => write!(
                f,
                "{} s at {} Hz is {} internal steps per output sample, above the limit of {MAX_STEPS_PER_SAMPLE}; \
                 use a time step of at least {} s or a higher output.sample_rate_hz",
                number(dt_requested_s),
                number(sample_rate_hz),
                number((1.0 / (sample_rate_hz * dt_requested_s)).ceil()),
                number(1.0 / (MAX_STEPS_PER_SAMPLE as f64 * sample_rate_hz)),
            ),
            Self::TooManyTaps { sample_rate_hz, dt_requested_s, n, taps, limit, smooth } => write!(
                f,
                "{} s at {fs} Hz is N = {n} internal steps per output sample, whose anti-alias filter needs \
                 {taps} taps, above the limit of {limit}; a step giving an N with small prime factors avoids it, \
                 e.g. 1/({smooth} x {fs} Hz) = {} s",
                number(dt_requested_s),
                number(1.0 / (smooth as f64 * sample_rate_hz)),
                fs = number(sample_rate_hz),
            ),
            Self::Decimator { sample_rate_hz, dt_requested_s, ref error } => {
                write!(f, "{} s at {} Hz: {error}", number(dt_requested_s), number(sample_rate_hz))
            }
        }
    }
}

/// N = ceil(1/(fs_out dt_requested)) internal steps per output sample (MODEL.md §6, the solver's
/// own rule), checked here against what the decimator can build so that a run never fails on it.
fn decimation_for(sample_rate_hz: f64, dt_requested_s: f64) -> Result<usize, DecimationRefusal> {
    let n = steps_per_sample(sample_rate_hz, dt_requested_s)
        .map_err(|_| DecimationRefusal::TooManySteps { sample_rate_hz, dt_requested_s })?;
    match Decimator::new(n, 1) {
        Ok(_) => Ok(n),
        Err(SolverError::TooManyTaps { taps, limit, .. }) => {
            // A nearby N with small prime factors gives a cheap cascade (and a smaller step).
            let smooth = choose_steps_per_sample(sample_rate_hz, dt_requested_s).unwrap_or(n);
            Err(DecimationRefusal::TooManyTaps { sample_rate_hz, dt_requested_s, n, taps, limit, smooth })
        }
        Err(error) => Err(DecimationRefusal::Decimator { sample_rate_hz, dt_requested_s, error }),
    }
}

/// The step counts; called only once every field is valid, so the numbers are finite and in range.
pub(super) fn timing_for(
    output: &Output,
    dt_requested: f64,
    limits: &Limits,
    errors: &mut FieldErrors,
) -> Option<Timing> {
    let n = match decimation_for(output.sample_rate_hz, dt_requested) {
        Ok(n) => n as u64,
        Err(refusal) => {
            errors.push("/solver/time_step_s", refusal.to_string());
            return None;
        }
    };
    let dt = 1.0 / (n as f64 * output.sample_rate_hz);
    let output_samples = (output.duration_s * output.sample_rate_hz).round() as u64;
    let settle_samples = (output.settle_s * output.sample_rate_hz).round() as u64;
    let settle_steps = settle_samples * n;
    let internal_steps = settle_steps + output_samples * n;
    if output_samples == 0 {
        errors.push(
            "/output/duration_s",
            format!("{} s at {} Hz is less than one sample", number(output.duration_s), number(output.sample_rate_hz)),
        );
        return None;
    }
    if internal_steps > limits.max_steps_per_job {
        errors.push_over(
            "/output/duration_s",
            format!(
                "{internal_steps} internal steps ({} s + {} s settling at dt = {dt:.4e} s) exceed the limit of {} steps per job; \
                 shorten the signal or raise solver.time_step_s",
                number(output.duration_s),
                number(output.settle_s),
                limits.max_steps_per_job
            ),
            Limit::MaxStepsPerJob(limits.max_steps_per_job),
        );
        return None;
    }
    Some(Timing { steps_per_sample: n as u32, dt_s: dt, output_samples, settle_steps, internal_steps })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_per_sample_follows_model_md() {
        assert_eq!(decimation_for(25600.0, 1e-6), Ok(40));
        assert_eq!(decimation_for(12000.0, 1e-6), Ok(84));
        assert_eq!(decimation_for(25000.0, 2e-6), Ok(20));
        assert_eq!(decimation_for(25600.0, 1e-3), Ok(1));
        assert_eq!(
            decimation_for(1000.0, 1e-9),
            Err(DecimationRefusal::TooManySteps { sample_rate_hz: 1000.0, dt_requested_s: 1e-9 })
        );
    }
}
