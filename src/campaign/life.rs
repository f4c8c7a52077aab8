//! A life's snapshots: the staged gamma process of MODEL.md §4 on the life axis (hours), sampled
//! every `interval_s`, and the time it first reaches the failure size (the remaining useful life of
//! every snapshot counts down to it).

use crate::model::evolution::{GrowthError, StagedGrowth, StagedParams};

/// One snapshot of a life.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Life time of the snapshot (h).
    pub time_h: f64,
    /// Defect length then (mm).
    pub size_mm: f64,
}

/// The snapshots and the failure time.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Snapshots, every `interval_s` from life 0, up to the first at or past the failure size (or
    /// the last within the longest life).
    pub snapshots: Vec<Snapshot>,
    /// When the defect reached the failure size (h), to the law's time resolution; `None` when it did
    /// not within the longest life (the life is censored).
    pub failure_h: Option<f64>,
}

/// How long the bisection for the failure time refines (life seconds).
const FAILURE_TIME_RESOLUTION_S: f64 = 0.01;

/// Snapshots of the path of `params` every `interval_s` life seconds until the size reaches
/// `failure_m` or the life reaches `max_life_s`; `max_snapshots` bounds the work (the caller has
/// checked the count against its limit).
pub fn schedule(
    params: StagedParams,
    interval_s: f64,
    max_life_s: f64,
    failure_m: f64,
    max_snapshots: usize,
) -> Result<Schedule, GrowthError> {
    let mut growth = StagedGrowth::new(params)?;
    // The process is capped at its last boundary, which it may reach only to rounding.
    let failed = |size_m: f64| size_m >= failure_m * (1.0 - 1e-12);
    let mut snapshots = Vec::new();
    let mut failure_h = None;
    for k in 0..max_snapshots {
        let life_s = k as f64 * interval_s;
        if life_s > max_life_s * (1.0 + 1e-12) {
            break;
        }
        let size_m = growth.at_life(life_s).size_m;
        snapshots.push(Snapshot { time_h: life_s / 3600.0, size_mm: size_m * 1e3 });
        if failed(size_m) {
            // The crossing lies in the last interval: bisect it (the path is monotone and seeded, so
            // sampling it again at earlier times gives the same sizes).
            let (mut below, mut above) = ((life_s - interval_s).max(0.0), life_s);
            if k == 0 {
                above = 0.0;
            }
            while above - below > FAILURE_TIME_RESOLUTION_S {
                let middle = 0.5 * (below + above);
                if failed(growth.at_life(middle).size_m) {
                    above = middle;
                } else {
                    below = middle;
                }
            }
            failure_h = Some(above / 3600.0);
            break;
        }
    }
    Ok(Schedule { snapshots, failure_h })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(seed: u64) -> StagedParams {
        StagedParams::new(0.3e-3, 0.5e-3, 0.8e-3, [2.0 * 3600.0, 1.5 * 3600.0, 0.5 * 3600.0], seed)
    }

    #[test]
    fn snapshots_grow_monotonically_to_the_failure_size_and_stop_there() {
        let s = schedule(params(1), 60.0, 6.0 * 3600.0, 0.8e-3, 10_000).unwrap();
        let last = s.snapshots.last().unwrap();
        assert!(last.size_mm >= 0.8 * (1.0 - 1e-9), "{last:?}");
        assert!(s.snapshots.windows(2).all(|w| w[1].size_mm >= w[0].size_mm && w[1].time_h > w[0].time_h));
        assert!(s.snapshots[..s.snapshots.len() - 1].iter().all(|p| p.size_mm < 0.8));
        let failure_h = s.failure_h.unwrap();
        // The failure lies within the last interval, and the stages' mean life is 4 h (cv 0.3 per stage).
        assert!(failure_h <= last.time_h && failure_h > last.time_h - 60.0 / 3600.0, "{failure_h} vs {last:?}");
        assert!((2.0..6.0).contains(&failure_h), "{failure_h} h");
        assert_eq!(s, schedule(params(1), 60.0, 6.0 * 3600.0, 0.8e-3, 10_000).unwrap(), "seeded");
        assert_ne!(s.failure_h, schedule(params(2), 60.0, 6.0 * 3600.0, 0.8e-3, 10_000).unwrap().failure_h);
    }

    #[test]
    fn a_life_cut_short_is_censored() {
        let s = schedule(params(1), 60.0, 1.0 * 3600.0, 0.8e-3, 10_000).unwrap();
        assert_eq!(s.failure_h, None);
        assert_eq!(s.snapshots.len(), 61, "0 to 60 min inclusive");
        assert!((s.snapshots[60].time_h - 1.0).abs() < 1e-12);
    }
}
