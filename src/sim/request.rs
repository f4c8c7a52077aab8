//! The simulation request of DESIGN.md: every field optional, unknown fields rejected, units in
//! the field names. The same document drives `POST /v1/simulations` and `spall simulate`.
//!
//! A request is normalised (`super::normalize`) into the same shape with every default filled in,
//! which is what the service echoes back, so a user always sees what actually ran.

use crate::bearing::BearingSpec;
use crate::model::{ImpactKind, ProfileKind};
use crate::solver::SchemeKind;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A simulation request. Every field is optional; the defaults reproduce the paper's first case
/// (LDK UER204, 2100 rpm, 12 kN, outer-race defect of 0.3 mm at 6 o'clock, 1 s at 25.6 kHz).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "preset": "zheng2024-outer-2100",
    "output": {"duration_s": 0.5, "channels": ["accel_y"]},
    "seed": 7
}))]
pub struct SimulationRequest {
    /// Start from a named preset (`GET /v1/presets`); fields given here override it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The bearing: a catalog designation or an explicit geometry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bearing: Option<BearingSpec>,
    /// Speed and load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operating: Option<OperatingSpec>,
    /// The local defect and its growth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<FaultSpec>,
    /// Model constants users tune (MODEL.md §8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsSpec>,
    /// Time integration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverSpec>,
    /// Signal length, rate, channels and realism options.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<OutputSpec>,
    /// What an accelerometer on the housing sees (MODEL.md §10): housing, sensor resonances and
    /// the machine's background. Needed by the `accel_sensor` and `accel_housing_*` channels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<SensorSpec>,
    /// Seed of every random process (fault growth, slip, noise): same request + seed = same signal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// Operating conditions.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OperatingSpec {
    /// Shaft (inner ring) speed (rpm); default 2100.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 10.0, maximum = 30000.0, example = 2100.0)]
    pub shaft_speed_rpm: Option<f64>,
    /// Radial load on the shaft (N); default 12000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1e6, example = 12000.0)]
    pub radial_load_n: Option<f64>,
    /// Direction the load presses the shaft (deg, counter-clockwise from +x, y up); default 270
    /// (down, toward 6 o'clock).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -360.0, maximum = 360.0, example = 270.0)]
    pub load_angle_deg: Option<f64>,
    /// How the shaft speed varies over the output (MODEL.md §9); default `constant` at
    /// `shaft_speed_rpm`. With another profile `shaft_speed_rpm` is not given: the profile's speed
    /// at the first output sample is echoed there, and the static start is solved at it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_profile: Option<SpeedProfileSpec>,
}

/// A shaft-speed profile on output time (t = 0 at the first output sample; during settling the
/// speed holds its value at t = 0), tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
#[schema(example = json!({"kind": "ramp", "from_rpm": 1200, "to_rpm": 2400, "start_s": 0, "end_s": 4}))]
pub enum SpeedProfileSpec {
    /// `operating.shaft_speed_rpm` throughout.
    Constant,
    /// `from_rpm` until `start_s`, linear to `to_rpm` at `end_s`, then held.
    Ramp {
        /// Speed before and at `start_s` (rpm).
        from_rpm: f64,
        /// Speed at and after `end_s` (rpm).
        to_rpm: f64,
        /// Start of the ramp (s of output time).
        start_s: f64,
        /// End of the ramp (s of output time), after `start_s`.
        end_s: f64,
    },
    /// mean_rpm + amplitude_rpm sin(2 pi frequency_hz t).
    Sine {
        /// Mean speed (rpm).
        mean_rpm: f64,
        /// Amplitude (rpm), below the mean.
        amplitude_rpm: f64,
        /// Frequency of the wander (Hz).
        frequency_hz: f64,
    },
    /// Points [t_s, rpm], times strictly increasing, linear between them, held beyond the ends.
    Table {
        /// The points [time (s of output time), speed (rpm)].
        points: Vec<[f64; 2]>,
    },
}

/// Where the defect is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultLocation {
    /// A healthy bearing.
    None,
    /// On the fixed outer race, at `angle_deg`.
    Outer,
    /// On the inner race, rotating with the shaft from `angle_deg` at t = 0.
    Inner,
    /// On ball 1, striking both races (the 2 BSF line).
    Ball,
}

/// A local defect.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// `none`, `outer` (default), `inner` or `ball`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location: Option<FaultLocation>,
    /// Defect centre (deg, as the load angle): fixed for `outer`, at t = 0 for `inner`; default 270.
    /// Not used by a ball defect.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -360.0, maximum = 360.0)]
    pub angle_deg: Option<f64>,
    /// Defect depth h_d (mm); default 0.1. The ball sinks at most as far as its curvature allows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10.0)]
    pub depth_mm: Option<f64>,
    /// `ramp` (default), `rect` or `arc`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<ProfileKind>,
    /// Length of each ramp as a fraction of the defect length, in (0, 0.5]; default 0.1 (`ramp` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.5)]
    pub ramp_fraction: Option<f64>,
    /// How the defect length evolves; default constant 0.3 mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<SizeSpec>,
    /// The end-sidewall collision model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impact: Option<ImpactSpec>,
}

/// The fault-size law: how the defect length Delta_l grows (MODEL.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum SizeSpec {
    /// Delta_l held fixed.
    Constant {
        /// Defect length along the raceway (mm); at most half the ball diameter.
        size_mm: f64,
    },
    /// Delta_l held at `from_mm` during settling, then linear to `to_mm` at the end of the output.
    Linear {
        /// Length during settling and at the first output sample (mm).
        from_mm: f64,
        /// Length at the end of the output (mm); not smaller than `from_mm` (faults never heal).
        to_mm: f64,
    },
    /// The paper's three early stages as a seeded monotone gamma process, its life axis mapped
    /// onto the signal.
    Staged {
        /// Stage boundaries [a, b, end] (mm): generation ends at a, slow evolution at b,
        /// accelerated evolution at end.
        stages_mm: [f64; 3],
        /// Stage durations [T1, T2, T3] on the life axis (s); default [1200, 1200, 1200]. Within one
        /// signal only their ratios matter.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stage_durations_s: Option<[f64; 3]>,
        /// Exponent m of the accelerated stage's rate law r = r3 (Delta_l / b)^m; default 3.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        growth_exponent: Option<f64>,
        /// Coefficient of variation of each stage's growth; default 0.3.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cv: Option<f64>,
        /// Length at the start of life (mm); default 2 % of a.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        initial_mm: Option<f64>,
    },
}

/// The collision model and its constants.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ImpactSpec {
    /// `none` (default) or `edge` (experimental).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ImpactKind>,
    /// Coefficient of restitution e in (0, 1] (the paper's R); default 0.6 with `edge`. A parameter
    /// of `edge`: with `none` it is checked, kept in the normalized request, and has no effect.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub restitution: Option<f64>,
    /// Hertz constant of each edge contact (N/m^1.5); default half the raceway's (`edge` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e6, maximum = 1e14)]
    pub edge_stiffness_n_per_m1_5: Option<f64>,
}

/// Model constants not given by the paper (MODEL.md §8).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// Inner ring plus rotor mass m_t (kg); default 1.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub rotor_mass_kg: Option<f64>,
    /// Support damping c_s of the ring (N s/m); default 1850 (about 5 % of the loaded ring mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1e7)]
    pub support_damping_n_s_per_m: Option<f64>,
    /// Kramer contact damping factor c_r (s); default 2.5e-6.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1e-3)]
    pub contact_damping_s: Option<f64>,
    /// Rotor unbalance m_u e (kg m); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub unbalance_kg_m: Option<f64>,
}

/// Time integration settings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// Requested internal step (s); default 1e-6. The step used is 1/(N fs_out), N an integer,
    /// never larger than requested; it is reported back.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1e-9, maximum = 1e-3)]
    pub time_step_s: Option<f64>,
    /// `newmark` (default), `hht` or `generalized_alpha`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheme: Option<SchemeKind>,
    /// Newmark beta; default 0.25 (`newmark` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 0.5)]
    pub beta: Option<f64>,
    /// Newmark gamma; default 0.5 (`newmark` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.5, maximum = 1.0)]
    pub gamma: Option<f64>,
    /// HHT alpha in [-1/3, 0]; default -0.05 (`hht` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -0.3333333333333333, maximum = 0.0)]
    pub alpha: Option<f64>,
    /// Generalised-alpha spectral radius at infinite frequency, in [0, 1]; default 0.9.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub rho_inf: Option<f64>,
}

/// An output channel: ring (inner ring + rotor) motion, or the defect length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Ring acceleration, x (m/s^2).
    AccelX,
    /// Ring acceleration, y (m/s^2).
    AccelY,
    /// Ring velocity, x (m/s).
    VelX,
    /// Ring velocity, y (m/s).
    VelY,
    /// Ring displacement from the outer ring centre, x (m).
    DispX,
    /// Ring displacement from the outer ring centre, y (m).
    DispY,
    /// Defect length Delta_l (mm).
    FaultSizeMm,
    /// Instantaneous shaft speed (rpm).
    ShaftSpeedRpm,
    /// Tachometer: a 0/5 V square wave, high on the first half of each of its
    /// `output.tach_pulses_per_rev` periods per revolution (V).
    TachV,
    /// The housing accelerometer's reading: housing, resonances and background (m/s^2; needs `sensor`).
    AccelSensor,
    /// Housing acceleration, x: no resonance, no background (m/s^2; needs `sensor`).
    AccelHousingX,
    /// Housing acceleration, y: no resonance, no background (m/s^2; needs `sensor`).
    AccelHousingY,
}

impl Channel {
    /// Every channel, in documentation order.
    pub const ALL: [Channel; 12] = [
        Channel::AccelX,
        Channel::AccelY,
        Channel::VelX,
        Channel::VelY,
        Channel::DispX,
        Channel::DispY,
        Channel::FaultSizeMm,
        Channel::ShaftSpeedRpm,
        Channel::TachV,
        Channel::AccelSensor,
        Channel::AccelHousingX,
        Channel::AccelHousingY,
    ];

    /// True for the accelerations (ring, housing, sensor): what envelope analysis reads.
    pub fn is_acceleration(self) -> bool {
        matches!(
            self,
            Channel::AccelX | Channel::AccelY | Channel::AccelSensor | Channel::AccelHousingX | Channel::AccelHousingY
        )
    }

    /// True for the channels of the measurement path, which need a `sensor` section.
    pub fn needs_sensor(self) -> bool {
        matches!(self, Channel::AccelSensor | Channel::AccelHousingX | Channel::AccelHousingY)
    }

    /// The name used in requests, streams and CSV headers.
    pub fn name(self) -> &'static str {
        match self {
            Channel::AccelX => "accel_x",
            Channel::AccelY => "accel_y",
            Channel::VelX => "vel_x",
            Channel::VelY => "vel_y",
            Channel::DispX => "disp_x",
            Channel::DispY => "disp_y",
            Channel::FaultSizeMm => "fault_size_mm",
            Channel::ShaftSpeedRpm => "shaft_speed_rpm",
            Channel::TachV => "tach_v",
            Channel::AccelSensor => "accel_sensor",
            Channel::AccelHousingX => "accel_housing_x",
            Channel::AccelHousingY => "accel_housing_y",
        }
    }

    /// The unit of the channel's samples.
    pub fn unit(self) -> &'static str {
        match self {
            Channel::AccelX
            | Channel::AccelY
            | Channel::AccelSensor
            | Channel::AccelHousingX
            | Channel::AccelHousingY => "m/s^2",
            Channel::VelX | Channel::VelY => "m/s",
            Channel::DispX | Channel::DispY => "m",
            Channel::FaultSizeMm => "mm",
            Channel::ShaftSpeedRpm => "rpm",
            Channel::TachV => "V",
        }
    }

    /// Parses a channel name as used in requests and query strings.
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// What to output.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Length of the output signal (s), after settling; default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub duration_s: Option<f64>,
    /// Simulated but not output, so the start transient dies out (s); default 0.05.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub settle_s: Option<f64>,
    /// Output sample rate (Hz); default 25600. The signal is low-passed at 0.4 of it before decimation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub sample_rate_hz: Option<f64>,
    /// Channels to output, in this order; default `["accel_x", "accel_y"]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channels: Option<Vec<Channel>>,
    /// RMS of white measurement noise added to the acceleration channels (m/s^2); default 0.
    /// `noise_rms` (DESIGN.md's spelling) is read as this field; the normalized request spells it out.
    #[serde(default, alias = "noise_rms", skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1e4)]
    pub noise_rms_m_s2: Option<f64>,
    /// Random jitter of each ball's angle as a fraction of the ball spacing (typically 0.01-0.02); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 0.1)]
    pub slip: Option<f64>,
    /// Rising edges of the `tach_v` channel per shaft revolution; default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 4096)]
    pub tach_pulses_per_rev: Option<u32>,
}

/// The measurement path of MODEL.md §10: the outer race's force into a linear housing, base-excited
/// resonances between the housing and the reading, and a background added after decimation. Every
/// field is optional; the defaults are the fit to the CWRU drive-end records (docs/model.md §10).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "direction_deg": 270.0,
    "housing": {"mass_kg": 7.0, "natural_hz": 1400.0, "damping_ratio": 0.05},
    "resonances": [{"natural_hz": 3400.0, "damping_ratio": 0.025, "gain": 1.0}],
    "background": {"noise_rms_m_s2": 0.7, "shaft_harmonics_m_s2": [0.005], "tones": [{"hz": 120.0, "rms_m_s2": 0.01}]}
}))]
pub struct SensorSpec {
    /// The accelerometer's axis (deg, as the load angle); default the load direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -360.0, maximum = 360.0)]
    pub direction_deg: Option<f64>,
    /// The housing's mass, natural frequency and damping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub housing: Option<HousingSpec>,
    /// 0 to 4 resonances between the housing and the reading; default one at 3.4 kHz. A list given
    /// replaces the default (`[]` for none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 4)]
    pub resonances: Option<Vec<ResonanceSpec>>,
    /// Everything else the machine does: noise, shaft harmonics, tones.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background: Option<BackgroundSpec>,
}

/// The housing: a linear mass on a spring and damper in x and y, driven by the outer race's force.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HousingSpec {
    /// m_p (kg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 10000.0)]
    pub mass_kg: Option<f64>,
    /// f_p (Hz); default 1400.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub natural_hz: Option<f64>,
    /// zeta_p; default 0.05.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 2.0)]
    pub damping_ratio: Option<f64>,
}

/// A base-excited resonance (the sensor's mount, a structural mode): unit gain far below it, about
/// gain / (2 damping_ratio) at it. One above the output's Nyquist frequency still shapes each
/// impact before the anti-alias filter; the plan's notes say so.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResonanceSpec {
    /// f_k (Hz); default 3400.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 100000.0)]
    pub natural_hz: Option<f64>,
    /// zeta_k; default 0.025.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 2.0)]
    pub damping_ratio: Option<f64>,
    /// g_k; default 1 (0: the resonance changes nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub gain: Option<f64>,
}

/// The background, added to `accel_sensor` after decimation, seeded like every random part.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BackgroundSpec {
    /// RMS of white noise (m/s^2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10000.0)]
    pub noise_rms_m_s2: Option<f64>,
    /// Peak amplitudes (m/s^2) of the shaft harmonics 1x, 2x, ..., each at a random phase from the
    /// seed and following the shaft angle (a varying speed carries them along); at most 32.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 32)]
    pub shaft_harmonics_m_s2: Option<Vec<f64>>,
    /// Tones at fixed frequencies (mains, gear mesh), each at a random phase from the seed; at most 32.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 32)]
    pub tones: Option<Vec<ToneSpec>>,
}

/// A tone of the background.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ToneSpec {
    /// Frequency (Hz), below the output's Nyquist frequency.
    #[schema(exclusive_minimum = 0.0)]
    pub hz: f64,
    /// RMS (m/s^2).
    #[schema(minimum = 0.0, maximum = 10000.0)]
    pub rms_m_s2: f64,
}
