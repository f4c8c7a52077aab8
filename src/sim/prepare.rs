//! From a validated run configuration to a ready model: the model parameters, the static
//! equilibrium, and the checks that need them (the step bound, the defect's size limit).

use super::config::{Fault, RunConfig, SizeConfig};
use super::error::SimError;
use super::request::FaultLocation;
use crate::model::evolution::{StagedLaw, StagedParams};
use crate::model::{
    BearingModel, DefectLocation, DefectParams, ImpactKind, ModelError, ModelParams, SizeLaw, SlipParams,
    SpeedSchedule, StaticState, rpm_to_rad_per_s,
};
use serde::Serialize;
use utoipa::ToSchema;

/// What the run will do, computed before it starts: the step used and the figures of the static state.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Plan {
    /// Internal step actually used, 1/(N fs_out) (s).
    pub time_step_s: f64,
    /// N: internal steps per output sample.
    pub steps_per_sample: u32,
    /// Internal steps in all, settling included.
    pub internal_steps: u64,
    /// Output samples per channel.
    pub output_samples: u64,
    /// The largest step that resolves the ball-between-races mode, 1/(2 pi f_ball) (s).
    pub max_time_step_s: f64,
    /// The ball-between-races mode f_ball of the static tangent (Hz).
    pub ball_mode_hz: f64,
    /// The two ring modes of the static tangent, lower first (Hz).
    pub ring_modes_hz: [f64; 2],
    /// The envelope band MODEL.md §7 tests use, [0.5 f_ring,min, 2.5 f_ring,max] (Hz).
    pub envelope_band_hz: [f64; 2],
    /// Ring centre deflection at static equilibrium (um).
    pub static_ring_deflection_um: f64,
    /// Largest static ball load (N).
    pub static_max_ball_load_n: f64,
    /// The impact model used: `edge` only when asked for on a raceway defect.
    pub impact_model: ImpactKind,
    /// What the run does that its figures do not say (e.g. a sensor resonance above the output's
    /// Nyquist frequency), one sentence each.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    #[schema(value_type = Vec<String>)]
    pub notes: Vec<PlanNote>,
}

/// One note of a plan, typed where it is made and rendered to text in one place.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanNote {
    /// A sensor resonance lies above the output's Nyquist frequency: it is integrated at the
    /// solver's step, before the anti-alias filter, so it still shapes every impact, but its own
    /// ringing is filtered out of the output.
    ResonanceAboveNyquist {
        /// Its index in `sensor.resonances`.
        index: usize,
        /// Its frequency (Hz).
        natural_hz: f64,
        /// Half the output rate (Hz).
        nyquist_hz: f64,
    },
}

impl std::fmt::Display for PlanNote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanNote::ResonanceAboveNyquist { index, natural_hz, nyquist_hz } => write!(
                f,
                "sensor.resonances[{index}] at {} Hz is above the output's Nyquist frequency ({} Hz): it is \
                 integrated at the solver's step before the anti-alias filter, so it shapes every impact, \
                 but its ringing itself is filtered out of the output",
                crate::validation::number(*natural_hz),
                crate::validation::number(*nyquist_hz)
            ),
        }
    }
}

impl Serialize for PlanNote {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

/// The plan's notes on a run configuration.
fn plan_notes(config: &RunConfig) -> Vec<PlanNote> {
    let nyquist_hz = 0.5 * config.output.sample_rate_hz;
    let Some(sensor) = &config.sensor else { return Vec::new() };
    sensor
        .resonances
        .iter()
        .enumerate()
        .filter(|(_, r)| r.natural_hz >= nyquist_hz)
        .map(|(index, r)| PlanNote::ResonanceAboveNyquist { index, natural_hz: r.natural_hz, nyquist_hz })
        .collect()
}

/// The model parameters of a run configuration.
pub fn model_params(config: &RunConfig) -> Result<ModelParams, SimError> {
    let bearing = &config.bearing;
    let mut params = ModelParams::new(bearing.geometry);
    params.inner_stiffness_n_per_m1_5 = bearing.inner_stiffness_n_per_m1_5;
    params.outer_stiffness_n_per_m1_5 = bearing.outer_stiffness_n_per_m1_5;
    params.ball_mass_kg = bearing.ball_mass_kg;
    params.ring_mass_kg = config.dynamics.rotor_mass_kg;
    params.support_damping_n_s_per_m = config.dynamics.support_damping_n_s_per_m;
    params.contact_damping_s = config.dynamics.contact_damping_s;
    params.unbalance_kg_m = config.dynamics.unbalance_kg_m;
    params.shaft_speed_rad_per_s = rpm_to_rad_per_s(config.operating.shaft_speed_rpm);
    params.radial_load_n = config.operating.radial_load_n;
    params.load_angle_rad = config.operating.load_angle_rad;
    params.defect = config.fault.as_ref().map(|f| defect_params(f, config)).transpose()?;
    params.variable_speed =
        config.operating.speed_profile.clone().map(|p| SpeedSchedule::new(p, config.output.settle_s));
    params.slip = (config.output.slip > 0.0).then_some(SlipParams { fraction: config.output.slip, seed: config.seed });
    Ok(params)
}

fn defect_params(fault: &Fault, config: &RunConfig) -> Result<DefectParams, SimError> {
    let location = match fault.location {
        FaultLocation::Outer => DefectLocation::Outer { angle_rad: fault.angle_rad },
        FaultLocation::Inner => DefectLocation::Inner { angle_rad: fault.angle_rad },
        FaultLocation::Ball => DefectLocation::Ball,
        // Normalisation never builds a `Fault` for a healthy bearing.
        FaultLocation::None => {
            return Err(SimError::Model(ModelError::InvalidParameter {
                name: "fault.location",
                value: 0.0,
                expected: "outer, inner or ball for a defect (a healthy bearing has no defect)",
            }));
        }
    };
    let output = &config.output;
    let size = match fault.size {
        SizeConfig::Constant { size_m } => SizeLaw::Constant { size_m },
        SizeConfig::Linear { from_m, to_m } => {
            SizeLaw::Linear { from_m, to_m, start_s: output.settle_s, end_s: output.settle_s + output.duration_s }
        }
        SizeConfig::Staged { stages_m, durations_s, exponent, cv, initial_m } => {
            let mut staged = StagedParams::new(stages_m[0], stages_m[1], stages_m[2], durations_s, config.seed);
            staged.exponent = exponent;
            staged.cv = cv;
            staged.initial_m = initial_m;
            let law = StagedLaw::over_signal(staged, output.settle_s, output.duration_s)?;
            SizeLaw::Staged(Box::new(law))
        }
    };
    Ok(DefectParams { location, depth_m: fault.depth_m, profile: fault.profile, size, impact: fault.impact })
}

/// The defect length (mm) the run's size law gives at each time of `output_times_s` (s from the
/// first output sample), or `None` for a healthy bearing. The law is the one the solver follows,
/// seeded alike (a staged law's path does not depend on where it is sampled), so this is the
/// `fault_size_mm` channel at those times without running the solver.
pub fn fault_size_mm(config: &RunConfig, output_times_s: &[f64]) -> Result<Option<Vec<f64>>, SimError> {
    let Some(fault) = &config.fault else { return Ok(None) };
    let mut law = defect_params(fault, config)?.size;
    let settle_s = config.output.settle_s;
    Ok(Some(output_times_s.iter().map(|&t| law.sample(settle_s + t).size_m * 1e3).collect()))
}

/// A model at its static equilibrium, with the step checked against the ball mode.
pub struct Prepared {
    /// The bearing model.
    pub model: BearingModel,
    /// Its static equilibrium, where every run starts.
    pub state: StaticState,
    /// What the run will do.
    pub plan: Plan,
}

/// Builds the model, solves the static state and refuses a step that does not resolve the ball mode.
pub fn prepare(config: &RunConfig) -> Result<Prepared, SimError> {
    let model = BearingModel::new(model_params(config)?)?;
    let state = model.static_equilibrium()?;
    // The request is judged: a step asked for above the bound is refused even where rounding
    // to a whole number of steps per sample would bring the step used below it.
    state.check_time_step(config.time_step_requested_s.max(config.timing.dt_s))?;
    let (band_low, band_high) = state.envelope_band_hz();
    let plan = Plan {
        time_step_s: config.timing.dt_s,
        steps_per_sample: config.timing.steps_per_sample,
        internal_steps: config.timing.internal_steps,
        output_samples: config.timing.output_samples,
        max_time_step_s: state.max_time_step_s(),
        ball_mode_hz: state.ball_mode_hz,
        ring_modes_hz: state.ring_modes_hz,
        envelope_band_hz: [band_low, band_high],
        static_ring_deflection_um: state.ring_deflection_m * 1e6,
        static_max_ball_load_n: state.most_loaded_ball_n(),
        impact_model: if model.has_edge_contacts() { ImpactKind::Edge } else { ImpactKind::None },
        notes: plan_notes(config),
    };
    Ok(Prepared { model, state, plan })
}
