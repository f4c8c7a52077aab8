//! Names the configured limit behind a refusal of `sim::normalize`, so every limit refusal carries
//! `limit_name` and `limit` like the 413 and 429 do.
//!
//! The simulation layer reports a limit as a field error (pointer and message); until it names the
//! limit itself, the pointer and the wording of its message say which one it was. The end-to-end
//! tests pin each case, so a change of wording there shows up as a failing test here.

use crate::config::LimitsConfig;
use crate::validation::FieldError;

/// A configured limit a request went beyond: its config key and value.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitHit {
    /// The config key, e.g. `limits.max_duration_s`.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

/// The limit behind the first field error that is a limit refusal, if any.
pub fn limit_behind(errors: &[FieldError], limits: &LimitsConfig) -> Option<LimitHit> {
    errors.iter().find_map(|e| limit_of(e, limits))
}

fn limit_of(error: &FieldError, limits: &LimitsConfig) -> Option<LimitHit> {
    let message = error.message.as_str();
    let exceeds = message.contains("exceed");
    let out_of_range = message.contains("outside the allowed range");
    let hit = |name, value| Some(LimitHit { name, value });
    match error.pointer.as_str() {
        "/output/duration_s" if message.contains("steps per job") => {
            hit("limits.max_steps_per_job", limits.max_steps_per_job as f64)
        }
        "/output/duration_s" if exceeds => hit("limits.max_duration_s", limits.max_duration_s),
        "/output/channels" if exceeds => hit("limits.max_channels", limits.max_channels as f64),
        "/output/settle_s" if out_of_range && leading_number(message)? > limits.max_settle_s => {
            hit("limits.max_settle_s", limits.max_settle_s)
        }
        "/output/sample_rate_hz" if out_of_range => {
            let asked = leading_number(message)?;
            if asked < limits.min_sample_rate_hz {
                hit("limits.min_sample_rate_hz", limits.min_sample_rate_hz)
            } else {
                hit("limits.max_sample_rate_hz", limits.max_sample_rate_hz)
            }
        }
        _ => None,
    }
}

/// The value a range message starts with (`"1e7 Hz is outside ..."`).
fn leading_number(message: &str) -> Option<f64> {
    message.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::sim::{SimulationRequest, normalize};

    /// The limit `sim::normalize` names for `request` under the default limits.
    fn named(request: serde_json::Value) -> Option<LimitHit> {
        let limits = Config::embedded_default().limits;
        let request: SimulationRequest = serde_json::from_value(request).unwrap();
        let errors = normalize(&request, &limits.simulation_limits()).err()?;
        limit_behind(&errors, &limits)
    }

    #[test]
    fn every_limit_of_normalize_is_named_and_other_refusals_are_not() {
        use serde_json::json;
        let name = |r| named(r).map(|h| h.name);
        assert_eq!(name(json!({"output": {"duration_s": 21}})), Some("limits.max_duration_s"));
        assert_eq!(
            name(json!({"output": {"duration_s": 20}, "solver": {"time_step_s": 1e-8}})),
            Some("limits.max_steps_per_job")
        );
        assert_eq!(name(json!({"output": {"sample_rate_hz": 1e7}})), Some("limits.max_sample_rate_hz"));
        assert_eq!(name(json!({"output": {"sample_rate_hz": 10}})), Some("limits.min_sample_rate_hz"));
        assert_eq!(name(json!({"output": {"settle_s": 3}})), Some("limits.max_settle_s"));
        let eight = ["accel_x", "accel_y", "vel_x", "vel_y", "disp_x", "disp_y", "fault_size_mm", "accel_x"];
        assert_eq!(name(json!({"output": {"channels": eight}})), Some("limits.max_channels"));
        assert_eq!(named(json!({"output": {"duration_s": 21}})).map(|h| h.value), Some(20.0));
        // Faults that are no limit of the configuration.
        assert_eq!(name(json!({"output": {"duration_s": 0}})), None);
        assert_eq!(name(json!({"output": {"settle_s": -1}})), None);
        assert_eq!(name(json!({"operating": {"shaft_speed_rpm": 0}})), None);
    }
}
