//! Which channels and samples of a job's output a series carries.

use crate::store::{JobRecord, StoredChunk};
use crate::validation::FieldError;

/// Which channels and samples a stream carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Indices into the job's channels.
    pub channels: Vec<usize>,
    /// Their names.
    pub names: Vec<String>,
    /// Their units.
    pub units: Vec<String>,
    /// First sample (inclusive).
    pub first: u64,
    /// Last sample (exclusive).
    pub end: u64,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Samples per channel of the whole signal when it succeeds.
    pub total: u64,
}

impl Selection {
    /// Validates `channels`, `start_s` and `end_s` (query values) against the job's plan; each
    /// refusal points at its parameter (`/channels`, `/start_s`, `/end_s`).
    pub fn of(
        record: &JobRecord,
        channels: Option<&str>,
        start_s: Option<f64>,
        end_s: Option<f64>,
    ) -> Result<Self, Vec<FieldError>> {
        let plan = &record.plan;
        let mut errors = Vec::new();
        let mut indices = Vec::new();
        match channels {
            None => indices.extend(0..plan.channels.len()),
            Some(list) => {
                for name in list.split(',').map(str::trim) {
                    match plan.channels.iter().position(|c| c == name) {
                        Some(i) if indices.contains(&i) => {
                            errors.push(FieldError::new("/channels".into(), format!("{name} is listed twice")))
                        }
                        Some(i) => indices.push(i),
                        None => errors.push(FieldError::new(
                            "/channels".into(),
                            format!(
                                "{name:?} is not a channel of this simulation; it has {}",
                                plan.channels.join(", ")
                            ),
                        )),
                    }
                }
            }
        }
        let fs = plan.sample_rate_hz;
        let duration = plan.total_samples as f64 / fs;
        let mut check_time = |name: &str, v: Option<f64>| -> Option<f64> {
            let v = v?;
            if !v.is_finite() || v < 0.0 || v > duration {
                errors.push(FieldError::new(
                    format!("/{name}"),
                    format!("{v} s is outside the signal, [0, {duration}] s"),
                ));
                return None;
            }
            Some(v)
        };
        let start = check_time("start_s", start_s);
        let stop = check_time("end_s", end_s);
        if let (Some(a), Some(b)) = (start, stop)
            && b <= a
        {
            errors.push(FieldError::new("/end_s".into(), format!("{b} s is not after start_s {a} s")));
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        let to_sample = |t: f64| ((t * fs).ceil() as u64).min(plan.total_samples);
        Ok(Self {
            names: indices.iter().map(|&i| plan.channels[i].clone()).collect(),
            units: indices.iter().map(|&i| plan.units[i].clone()).collect(),
            channels: indices,
            first: start.map_or(0, to_sample),
            end: stop.map_or(plan.total_samples, to_sample),
            sample_rate_hz: fs,
            total: plan.total_samples,
        })
    }

    /// The part of `chunk` inside the selection: (first sample, one slice per selected channel).
    pub fn cut<'a>(&self, chunk: &'a StoredChunk) -> Option<(u64, Vec<&'a [f32]>)> {
        let c0 = chunk.start_sample;
        let c1 = c0 + chunk.len() as u64;
        let (a, b) = (c0.max(self.first), c1.min(self.end));
        if a >= b {
            return None;
        }
        let (lo, hi) = ((a - c0) as usize, (b - c0) as usize);
        Some((a, self.channels.iter().map(|&i| &chunk.samples[i][lo..hi]).collect()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_keeps_only_the_selected_window() {
        let s = Selection {
            channels: vec![1],
            names: vec!["b".into()],
            units: vec!["m/s^2".into()],
            first: 3,
            end: 6,
            sample_rate_hz: 4.0,
            total: 6,
        };
        let chunk =
            StoredChunk { index: 0, start_sample: 2, samples: vec![vec![0.0; 5], vec![2.0, 3.0, 4.0, 5.0, 6.0]] };
        let (first, cols) = s.cut(&chunk).unwrap();
        assert_eq!(first, 3);
        assert_eq!(cols, vec![&[3.0f32, 4.0, 5.0][..]]);
        let before = StoredChunk { index: 0, start_sample: 0, samples: vec![vec![0.0; 3], vec![0.0; 3]] };
        assert!(s.cut(&before).is_none());
    }
}
