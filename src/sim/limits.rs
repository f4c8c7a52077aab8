//! What a simulation request may ask for: the configured cost and size limits (`[limits]` of the
//! service's configuration) and the fixed bounds the model itself sets.

/// Cost and size limits a request must respect (the service loads them from its config).
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Longest output signal (s).
    pub max_duration_s: f64,
    /// Longest settling time (s).
    pub max_settle_s: f64,
    /// Most internal solver steps per job (settling included).
    pub max_steps_per_job: u64,
    /// Lowest output sample rate (Hz).
    pub min_sample_rate_hz: f64,
    /// Highest output sample rate (Hz).
    pub max_sample_rate_hz: f64,
    /// Most channels per job.
    pub max_channels: usize,
}

impl Limits {
    /// Limits that refuse nothing, for a request read back from the store: it was checked against
    /// the limits when it was accepted, and a later configuration does not take back what was accepted.
    pub fn accepted() -> Self {
        Self {
            max_duration_s: f64::INFINITY,
            max_settle_s: f64::INFINITY,
            max_steps_per_job: u64::MAX,
            min_sample_rate_hz: 0.0,
            max_sample_rate_hz: f64::INFINITY,
            max_channels: usize::MAX,
        }
    }
}

/// The service's default limits, the `[limits]` of `config/default.toml` (a test there holds the two
/// equal), so that the CLI and the service refuse the same requests.
impl Default for Limits {
    fn default() -> Self {
        Self {
            max_duration_s: 20.0,
            max_settle_s: 2.0,
            max_steps_per_job: 50_000_000,
            min_sample_rate_hz: 1000.0,
            max_sample_rate_hz: 204_800.0,
            max_channels: 7,
        }
    }
}

/// Slowest speed a run may start at (rpm): the static start needs the balls held out.
pub const MIN_START_RPM: f64 = 10.0;
/// Fastest shaft speed (rpm): beyond it the balls' centrifugal load dominates the contact model.
pub const MAX_SHAFT_RPM: f64 = 30000.0;
/// Steepest speed change a profile may ask for (rpm/s).
pub const MAX_SPEED_SLOPE_RPM_PER_S: f64 = 1e5;
/// Most points of a `table` speed profile.
pub const MAX_SPEED_TABLE_POINTS: usize = 10_000;
/// Highest wander frequency of a `sine` speed profile (Hz).
pub const MAX_SPEED_WANDER_HZ: f64 = 100.0;
/// Most tach pulses per revolution.
pub const MAX_TACH_PULSES_PER_REV: u32 = 4096;
