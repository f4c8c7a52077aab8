//! The run configuration: a validated request in SI units with its derived timing, what the model
//! and the solver are built from (`prepare`) and what a job reports.

use super::request::{Channel, FaultLocation};
use crate::bearing::{FaultFrequencies, FaultFrequencyRanges, ResolvedBearing};
use crate::model::SpeedProfile;
use crate::model::sensor::SensorParams;
use crate::model::{DefectProfile, ImpactModel};
use crate::solver::Scheme;
use serde_json::Value;

/// Operating point in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Operating {
    /// Shaft speed (rpm); with a varying profile, its speed at the first output sample.
    pub shaft_speed_rpm: f64,
    /// A varying speed (rad/s on output time); `None` for a constant speed.
    pub speed_profile: Option<SpeedProfile>,
    /// Radial load magnitude F_r (N).
    pub radial_load_n: f64,
    /// Load direction (rad).
    pub load_angle_rad: f64,
}

/// The defect-length law in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SizeConfig {
    /// Fixed length (m).
    Constant {
        /// Delta_l (m).
        size_m: f64,
    },
    /// Linear from `from_m` at the end of settling to `to_m` at the end of the output.
    Linear {
        /// Start length (m).
        from_m: f64,
        /// End length (m).
        to_m: f64,
    },
    /// The staged gamma process of MODEL.md §4.
    Staged {
        /// Stage boundaries a, b, end (m).
        stages_m: [f64; 3],
        /// Stage durations T1, T2, T3 on the life axis (s).
        durations_s: [f64; 3],
        /// Exponent m of the accelerated stage.
        exponent: f64,
        /// Coefficient of variation of each stage's growth.
        cv: f64,
        /// Length at the start of life (m).
        initial_m: f64,
    },
}

impl SizeConfig {
    /// The largest length the law can reach (m).
    pub fn max_size_m(&self) -> f64 {
        match *self {
            SizeConfig::Constant { size_m } => size_m,
            SizeConfig::Linear { from_m, to_m } => from_m.max(to_m),
            SizeConfig::Staged { stages_m, .. } => stages_m[2],
        }
    }
}

/// A defect in SI units (absent for a healthy bearing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Outer, inner or ball (never `none`: a healthy bearing has no `Fault`).
    pub location: FaultLocation,
    /// Defect centre (rad): fixed for outer, at t = 0 for inner; unused for ball.
    pub angle_rad: f64,
    /// Depth h_d (m).
    pub depth_m: f64,
    /// Depth profile, with its ramp length for `ramp`.
    pub profile: DefectProfile,
    /// How the length evolves.
    pub size: SizeConfig,
    /// The collision model, with its restitution and edge stiffness for `edge`.
    pub impact: ImpactModel,
}

/// Model constants in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// m_t (kg).
    pub rotor_mass_kg: f64,
    /// c_s (N s/m).
    pub support_damping_n_s_per_m: f64,
    /// c_r (s).
    pub contact_damping_s: f64,
    /// m_u e (kg m).
    pub unbalance_kg_m: f64,
}

/// What to output.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Output length (s).
    pub duration_s: f64,
    /// Settling time (s).
    pub settle_s: f64,
    /// Output rate (Hz).
    pub sample_rate_hz: f64,
    /// Channels in output order.
    pub channels: Vec<Channel>,
    /// White noise RMS on acceleration channels (m/s^2).
    pub noise_rms_m_s2: f64,
    /// Ball angle jitter as a fraction of the ball spacing.
    pub slip: f64,
    /// Rising edges of the tach channel per revolution.
    pub tach_pulses_per_rev: u32,
}

/// The step and sample counts a run will take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Internal steps per output sample N.
    pub steps_per_sample: u32,
    /// Internal step actually used, 1/(N fs_out) (s).
    pub dt_s: f64,
    /// Output samples, duration x rate (rounded).
    pub output_samples: u64,
    /// Internal steps of settling.
    pub settle_steps: u64,
    /// Internal steps in all (settling and output).
    pub internal_steps: u64,
}

/// A validated request in SI units: what `run` executes.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// The bearing.
    pub bearing: ResolvedBearing,
    /// Speed and load.
    pub operating: Operating,
    /// The defect, if any.
    pub fault: Option<Fault>,
    /// Model constants.
    pub dynamics: Dynamics,
    /// The time-integration scheme with its parameters.
    pub scheme: Scheme,
    /// Requested internal step (s).
    pub time_step_requested_s: f64,
    /// What to output.
    pub output: Output,
    /// Seed of every random process.
    pub seed: u64,
    /// Step and sample counts.
    pub timing: Timing,
    /// The bearing's characteristic frequencies at this speed (at the first output sample when
    /// the speed varies).
    pub fault_frequencies: FaultFrequencies,
    /// With a varying speed, the frequencies' ranges over the output.
    pub fault_frequency_ranges: Option<FaultFrequencyRanges>,
    /// The measurement path of MODEL.md §10, when the request has a `sensor` section.
    pub sensor: Option<SensorParams>,
}

impl RunConfig {
    /// The smallest and largest shaft speed over the output (rpm).
    pub fn speed_range_rpm(&self) -> (f64, f64) {
        match &self.operating.speed_profile {
            Some(p) => {
                let (lo, hi) = p.range_over(self.output.duration_s);
                (lo * 60.0 / std::f64::consts::TAU, hi * 60.0 / std::f64::consts::TAU)
            }
            None => (self.operating.shaft_speed_rpm, self.operating.shaft_speed_rpm),
        }
    }

    /// The status document's fault frequencies: ranges when the speed varies.
    pub fn fault_frequencies_json(&self) -> serde_json::Result<Value> {
        match &self.fault_frequency_ranges {
            Some(r) => serde_json::to_value(r),
            None => serde_json::to_value(self.fault_frequencies),
        }
    }
}
