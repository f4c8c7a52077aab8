//! From a request to a run configuration: preset merge, defaults, and validation that reports
//! every bad field at once with its JSON Pointer and the limit it broke. The configuration's types
//! are in `config`, the limits in `limits`, the step counts in `timing`.

use super::config::{Dynamics, Fault, Operating, Output, RunConfig, SizeConfig};
use super::error::SimError;
use super::limits::{
    Limits, MAX_SHAFT_RPM, MAX_SPEED_SLOPE_RPM_PER_S, MAX_SPEED_TABLE_POINTS, MAX_SPEED_WANDER_HZ,
    MAX_TACH_PULSES_PER_REV, MIN_START_RPM,
};
use super::prepare::{Plan, prepare};
use super::presets::apply_preset;
use super::request::{
    BackgroundSpec, Channel, DynamicsSpec, FaultLocation, FaultSpec, HousingSpec, ImpactSpec, OperatingSpec,
    OutputSpec, ResonanceSpec, SensorSpec, SimulationRequest, SizeSpec, SolverSpec, SpeedProfileSpec, ToneSpec,
};
use super::timing::timing_for;
use crate::bearing::{BearingSpec, ElementKind, FaultFrequencies, FaultFrequencyRanges, GeometrySpec};
use crate::model::sensor::{
    BackgroundParams, HousingParams, MAX_RESONANCES, ResonanceParams, SensorParams, ToneParams,
    defaults as sensor_defaults,
};
use crate::model::{DefectProfile, ImpactKind, ImpactModel, ModelError, ProfileKind, SpeedProfile, rpm_to_rad_per_s};
use crate::solver::{Scheme, SchemeKind};
use crate::validation::{FieldError, FieldErrors, Limit, number};

/// A request after normalisation: the filled-in request users see, the run configuration, and
/// the plan computed from the model's static state.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    /// The request with the preset applied and every default filled in.
    pub request: SimulationRequest,
    /// The same in SI units, with derived timing.
    pub config: RunConfig,
    /// The step used and the static figures (ball and ring modes, deflection, envelope band).
    pub plan: Plan,
}

/// The request's defaults in its own units: MODEL.md §8's model constants come from the model and
/// the solver (one definition each); the operating point and output are the paper's first case.
mod defaults {
    use crate::model::evolution::StagedParams;
    use crate::model::params::{
        DEFAULT_CONTACT_DAMPING_S, DEFAULT_DEFECT_DEPTH_M, DEFAULT_RAMP_FRACTION, DEFAULT_RESTITUTION,
        DEFAULT_RING_MASS_KG, DEFAULT_SUPPORT_DAMPING_N_S_PER_M,
    };
    use crate::solver::Scheme;

    pub const SHAFT_SPEED_RPM: f64 = 2100.0;
    pub const RADIAL_LOAD_N: f64 = 12000.0;
    pub const ANGLE_DEG: f64 = 270.0;
    pub const DEPTH_MM: f64 = DEFAULT_DEFECT_DEPTH_M * 1e3;
    pub const RAMP_FRACTION: f64 = DEFAULT_RAMP_FRACTION;
    pub const SIZE_MM: f64 = 0.3;
    pub const STAGE_DURATIONS_S: [f64; 3] = [1200.0, 1200.0, 1200.0];
    pub const GROWTH_EXPONENT: f64 = StagedParams::DEFAULT_EXPONENT;
    pub const CV: f64 = StagedParams::DEFAULT_CV;
    pub const INITIAL_FRACTION_OF_A: f64 = StagedParams::DEFAULT_INITIAL_FRACTION;
    pub const RESTITUTION: f64 = DEFAULT_RESTITUTION;
    pub const ROTOR_MASS_KG: f64 = DEFAULT_RING_MASS_KG;
    pub const SUPPORT_DAMPING: f64 = DEFAULT_SUPPORT_DAMPING_N_S_PER_M;
    pub const CONTACT_DAMPING_S: f64 = DEFAULT_CONTACT_DAMPING_S;
    pub const TIME_STEP_S: f64 = 1e-6;
    pub const BETA: f64 = Scheme::DEFAULT_BETA;
    pub const GAMMA: f64 = Scheme::DEFAULT_GAMMA;
    pub const HHT_ALPHA: f64 = Scheme::DEFAULT_HHT_ALPHA;
    pub const RHO_INF: f64 = Scheme::DEFAULT_RHO_INF;
    pub const DURATION_S: f64 = 1.0;
    pub const SETTLE_S: f64 = 0.05;
    pub const SAMPLE_RATE_HZ: f64 = 25600.0;
}

/// Applies the preset, fills every default and validates; all problems are reported together.
pub fn normalize(request: &SimulationRequest, limits: &Limits) -> Result<Simulation, Vec<FieldError>> {
    let mut errors = FieldErrors::new();
    // An oversized list is refused before anything walks or copies it (the preset merge would
    // copy it into a JSON tree); the rest of the request is still checked.
    let bounded;
    let request = match request.output.as_ref().and_then(|o| o.channels.as_ref()) {
        Some(channels) if channels.len() > limits.max_channels => {
            errors.push_over(
                "/output/channels",
                too_many_channels(channels.len(), limits),
                Limit::MaxChannels(limits.max_channels),
            );
            bounded = without_channels(request);
            &bounded
        }
        _ => request,
    };
    let merged = match apply_preset(request) {
        Ok(merged) => merged,
        Err(preset_errors) => {
            for e in preset_errors {
                errors.push(e.pointer, e.message);
            }
            return Err(errors.into_vec());
        }
    };
    let mut filled = SimulationRequest { preset: merged.preset.clone(), ..SimulationRequest::default() };

    let bearing_spec = merged.bearing.clone().unwrap_or_default();
    let bearing = match bearing_spec.resolve() {
        Ok(b) => {
            if b.geometry.kind == ElementKind::Roller {
                let pointer =
                    if bearing_spec.designation.is_some() { "/bearing/designation" } else { "/bearing/geometry/kind" };
                errors.push(
                    pointer,
                    format!(
                        "{} is a roller bearing: the model has Hertz point contacts (balls) only; \
                         its fault frequencies are at GET /v1/bearings/{{designation}}/frequencies",
                        b.designation.unwrap_or("this geometry")
                    ),
                );
            }
            Some(b)
        }
        Err(errs) => {
            for e in errs {
                errors.push(format!("/bearing{}", e.pointer), e.message);
            }
            None
        }
    };
    filled.bearing = Some(match &bearing {
        Some(b) => BearingSpec {
            designation: b.designation.map(str::to_owned),
            geometry: Some(match &bearing_spec.geometry {
                // Keep the user's overrides; show every other field with its default.
                Some(given) => GeometrySpec {
                    ball_mass_kg: given.ball_mass_kg,
                    inner_stiffness_n_per_m1_5: given.inner_stiffness_n_per_m1_5,
                    outer_stiffness_n_per_m1_5: given.outer_stiffness_n_per_m1_5,
                    ..b.to_spec()
                },
                None => b.to_spec(),
            }),
        },
        None => bearing_spec.clone(),
    });

    let (operating, operating_spec) = fill_operating(merged.operating.clone().unwrap_or_default(), &mut errors);
    filled.operating = Some(operating_spec);

    let ball_diameter_m = bearing.as_ref().map(|b| b.geometry.ball_diameter_m);
    let (fault, fault_spec) = fill_fault(merged.fault.clone().unwrap_or_default(), ball_diameter_m, &mut errors);
    filled.fault = Some(fault_spec);

    let (dynamics, dynamics_spec) = fill_dynamics(merged.dynamics.clone().unwrap_or_default(), &mut errors);
    filled.dynamics = Some(dynamics_spec);

    let (scheme, dt_requested, solver_spec) = fill_solver(merged.solver.clone().unwrap_or_default(), &mut errors);
    filled.solver = Some(solver_spec);

    let (output, output_spec) = fill_output(merged.output.clone().unwrap_or_default(), limits, &mut errors);
    filled.output = Some(output_spec);

    let sensor = merged.sensor.as_ref().map(|spec| {
        let load_angle_deg = filled.operating.as_ref().and_then(|o| o.load_angle_deg).unwrap_or(defaults::ANGLE_DEG);
        let (params, spec) = fill_sensor(spec, load_angle_deg, &output, &mut errors);
        filled.sensor = Some(spec);
        params
    });
    check_sensor_channels(&output, sensor.is_some(), &mut errors);

    let seed = merged.seed.unwrap_or(0);
    filled.seed = Some(seed);

    if errors.is_empty() {
        check_tach(&operating, &output, &mut errors);
    }
    let timing = if errors.is_empty() { timing_for(&output, dt_requested, limits, &mut errors) } else { None };

    match (bearing, timing, errors.is_empty()) {
        (Some(bearing), Some(timing), true) => {
            let fault_frequencies = FaultFrequencies::at_rpm(&bearing.geometry, operating.shaft_speed_rpm);
            let geometry = bearing.geometry;
            let mut config = RunConfig {
                bearing,
                operating,
                fault,
                dynamics,
                scheme,
                time_step_requested_s: dt_requested,
                output,
                seed,
                timing,
                fault_frequencies,
                fault_frequency_ranges: None,
                sensor,
            };
            if config.operating.speed_profile.is_some() {
                let (lo, hi) = config.speed_range_rpm();
                config.fault_frequency_ranges = Some(FaultFrequencyRanges::between_rpm(&geometry, lo, hi));
            }
            let plan = prepare(&config).map_err(|e| vec![model_error_to_field(&e)])?.plan;
            Ok(Simulation { request: filled, config, plan })
        }
        _ => Err(errors.into_vec()),
    }
}

fn too_many_channels(count: usize, limits: &Limits) -> String {
    format!("{count} channels exceed the limit of {} (limits.max_channels)", limits.max_channels)
}

/// The request without its output channels (the defaults stand in while the rest is checked),
/// built field by field so the oversized list is never copied.
fn without_channels(request: &SimulationRequest) -> SimulationRequest {
    let output = request.output.as_ref().map(|o| OutputSpec {
        duration_s: o.duration_s,
        settle_s: o.settle_s,
        sample_rate_hz: o.sample_rate_hz,
        channels: None,
        noise_rms_m_s2: o.noise_rms_m_s2,
        slip: o.slip,
        tach_pulses_per_rev: o.tach_pulses_per_rev,
    });
    SimulationRequest {
        preset: request.preset.clone(),
        bearing: request.bearing.clone(),
        operating: request.operating.clone(),
        fault: request.fault.clone(),
        dynamics: request.dynamics.clone(),
        solver: request.solver.clone(),
        output,
        seed: request.seed,
        sensor: request.sensor.clone(),
    }
}

/// Where in the request a model-level refusal points (the model knows SI names, not pointers).
fn model_error_to_field(e: &SimError) -> FieldError {
    let pointer = match e {
        SimError::Model(ModelError::TimeStepTooLarge { .. }) => "/solver/time_step_s".to_owned(),
        SimError::Model(ModelError::DefectTooLarge { .. }) | SimError::Growth(_) => "/fault/size".to_owned(),
        SimError::Model(ModelError::EdgeModelOnBallDefect) => "/fault/impact/model".to_owned(),
        SimError::Model(ModelError::Geometry(g)) => format!("/bearing/geometry/{}", g.field),
        SimError::Model(ModelError::Stiffness(_)) => "/bearing".to_owned(),
        _ => String::new(),
    };
    let message = match e {
        SimError::Model(
            ModelError::StaticNotConverged { .. }
            | ModelError::StaticNonFinite { .. }
            | ModelError::StaticSingular { .. },
        ) => format!("no static equilibrium for this bearing and load: {e}"),
        _ => e.to_string(),
    };
    FieldError::new(pointer, message)
}

fn fill_operating(spec: OperatingSpec, errors: &mut FieldErrors) -> (Operating, OperatingSpec) {
    let profile_spec = spec.speed_profile.clone().unwrap_or(SpeedProfileSpec::Constant);
    let speed_profile = fill_speed_profile(&profile_spec, errors);
    let rpm = match &speed_profile {
        // The profile decides the speed; shaft_speed_rpm echoes its value at t = 0.
        Some(p) => p.rate_at(0.0) * 60.0 / std::f64::consts::TAU,
        None => {
            let rpm = spec.shaft_speed_rpm.unwrap_or(defaults::SHAFT_SPEED_RPM);
            errors.check_range("/operating/shaft_speed_rpm", rpm, MIN_START_RPM, MAX_SHAFT_RPM, "rpm");
            rpm
        }
    };
    let load = spec.radial_load_n.unwrap_or(defaults::RADIAL_LOAD_N);
    errors.check_positive("/operating/radial_load_n", load, 1e6, "N");
    let angle = spec.load_angle_deg.unwrap_or(defaults::ANGLE_DEG);
    errors.check_range("/operating/load_angle_deg", angle, -360.0, 360.0, "deg");
    (
        Operating { shaft_speed_rpm: rpm, speed_profile, radial_load_n: load, load_angle_rad: angle.to_radians() },
        OperatingSpec {
            shaft_speed_rpm: Some(rpm),
            radial_load_n: Some(load),
            load_angle_deg: Some(angle),
            speed_profile: Some(profile_spec),
        },
    )
}

/// Checks one profile speed (rpm): not negative, not above the centrifugal limit.
fn check_profile_rpm(errors: &mut FieldErrors, pointer: &str, rpm: f64) -> bool {
    if !rpm.is_finite() {
        errors.push(pointer, format!("must be a finite number, got {}", number(rpm)));
        false
    } else if rpm < 0.0 {
        errors
            .push(pointer, format!("{} rpm is negative: a profile gives the shaft speed, which is >= 0", number(rpm)));
        false
    } else if rpm > MAX_SHAFT_RPM {
        errors.push(
            pointer,
            format!(
                "{} rpm exceeds {} rpm: the balls' centrifugal load there is beyond what the contact model serves",
                number(rpm),
                number(MAX_SHAFT_RPM)
            ),
        );
        false
    } else {
        true
    }
}

/// Checks the speed a run starts at (the static state is solved there).
fn check_start_rpm(errors: &mut FieldErrors, pointer: &str, rpm: f64) {
    if rpm.is_finite() && rpm < MIN_START_RPM {
        errors.push(
            pointer,
            format!(
                "{} rpm at the first output sample is below {} rpm: the static start needs the shaft turning",
                number(rpm),
                number(MIN_START_RPM)
            ),
        );
    }
}

/// Checks a profile's steepest speed change (rpm/s).
fn check_slope(errors: &mut FieldErrors, pointer: &str, slope_rpm_per_s: f64) {
    if slope_rpm_per_s.is_finite() && slope_rpm_per_s > MAX_SPEED_SLOPE_RPM_PER_S {
        errors.push(
            pointer,
            format!(
                "the speed changes by {} rpm/s, above the limit of {} rpm/s (a speed step is not a profile the \
                 rigid-cage model can follow)",
                number(slope_rpm_per_s),
                number(MAX_SPEED_SLOPE_RPM_PER_S)
            ),
        );
    }
}

/// A profile in rad/s on output time, `None` for `constant`; every problem recorded with its pointer.
fn fill_speed_profile(spec: &SpeedProfileSpec, errors: &mut FieldErrors) -> Option<SpeedProfile> {
    const P: &str = "/operating/speed_profile";
    let count = errors.count();
    let w = rpm_to_rad_per_s;
    let profile = match spec {
        SpeedProfileSpec::Constant => return None,
        &SpeedProfileSpec::Ramp { from_rpm, to_rpm, start_s, end_s } => {
            if check_profile_rpm(errors, &format!("{P}/from_rpm"), from_rpm) {
                check_start_rpm(errors, &format!("{P}/from_rpm"), from_rpm);
            }
            check_profile_rpm(errors, &format!("{P}/to_rpm"), to_rpm);
            errors.check_range(&format!("{P}/start_s"), start_s, 0.0, 1e6, "s");
            if errors.check_range(&format!("{P}/end_s"), end_s, 0.0, 1e6, "s") && end_s <= start_s {
                errors.push(
                    format!("{P}/end_s"),
                    format!("{} s is not after start_s {} s", number(end_s), number(start_s)),
                );
            }
            if end_s > start_s {
                check_slope(errors, &format!("{P}/end_s"), (to_rpm - from_rpm).abs() / (end_s - start_s));
            }
            SpeedProfile::ramp(w(from_rpm), w(to_rpm), start_s, end_s)
        }
        &SpeedProfileSpec::Sine { mean_rpm, amplitude_rpm, frequency_hz } => {
            if check_profile_rpm(errors, &format!("{P}/mean_rpm"), mean_rpm) {
                check_start_rpm(errors, &format!("{P}/mean_rpm"), mean_rpm);
            }
            if !amplitude_rpm.is_finite() || amplitude_rpm < 0.0 || amplitude_rpm >= mean_rpm {
                errors.push(
                    format!("{P}/amplitude_rpm"),
                    format!(
                        "{} rpm must be >= 0 and below mean_rpm {} rpm: the shaft would turn backwards",
                        number(amplitude_rpm),
                        number(mean_rpm)
                    ),
                );
            } else {
                check_profile_rpm(errors, &format!("{P}/amplitude_rpm"), mean_rpm + amplitude_rpm);
            }
            if errors.check_positive(&format!("{P}/frequency_hz"), frequency_hz, MAX_SPEED_WANDER_HZ, "Hz") {
                check_slope(errors, &format!("{P}/frequency_hz"), amplitude_rpm * std::f64::consts::TAU * frequency_hz);
            }
            SpeedProfile::Sine { mean_rad_per_s: w(mean_rpm), amplitude_rad_per_s: w(amplitude_rpm), frequency_hz }
        }
        SpeedProfileSpec::Table { points } => {
            if points.len() < 2 || points.len() > MAX_SPEED_TABLE_POINTS {
                errors.push(
                    format!("{P}/points"),
                    format!("{} points: a table needs 2 to {MAX_SPEED_TABLE_POINTS}", points.len()),
                );
                return None;
            }
            for (i, &[t, rpm]) in points.iter().enumerate() {
                let here = format!("{P}/points/{i}");
                if errors.check_range(&format!("{here}/0"), t, 0.0, 1e6, "s")
                    && i > 0
                    && points[i - 1][0].is_finite()
                    && t <= points[i - 1][0]
                {
                    errors.push(
                        format!("{here}/0"),
                        format!(
                            "{} s is not after the previous point's {} s: times must increase strictly",
                            number(t),
                            number(points[i - 1][0])
                        ),
                    );
                }
                if check_profile_rpm(errors, &format!("{here}/1"), rpm) && i == 0 {
                    check_start_rpm(errors, &format!("{here}/1"), rpm);
                }
                if i > 0 && t > points[i - 1][0] {
                    check_slope(errors, &format!("{here}/1"), (rpm - points[i - 1][1]).abs() / (t - points[i - 1][0]));
                }
            }
            SpeedProfile::Table { knots: points.iter().map(|&[t, rpm]| (t, w(rpm))).collect() }
        }
    };
    (errors.count() == count).then_some(profile)
}

/// A request's speed profile in SI units (`None` for `constant`), or its problems.
pub fn speed_profile(spec: &SpeedProfileSpec) -> Result<Option<SpeedProfile>, Vec<FieldError>> {
    let mut errors = FieldErrors::new();
    let profile = fill_speed_profile(spec, &mut errors);
    errors.finish(profile)
}

/// The tach must have at least four samples per period at the highest speed, or edges are lost.
fn check_tach(operating: &Operating, output: &Output, errors: &mut FieldErrors) {
    if !output.channels.contains(&Channel::TachV) {
        return;
    }
    let max_rpm = match &operating.speed_profile {
        Some(p) => p.range_over(output.duration_s).1 * 60.0 / std::f64::consts::TAU,
        None => operating.shaft_speed_rpm,
    };
    let pulse_hz = f64::from(output.tach_pulses_per_rev) * max_rpm / 60.0;
    if pulse_hz > 0.25 * output.sample_rate_hz {
        errors.push(
            "/output/tach_pulses_per_rev",
            format!(
                "{} pulses per revolution at {} rpm are {} Hz, above a quarter of the sample rate ({} Hz): \
                 edges would be lost",
                output.tach_pulses_per_rev,
                number(max_rpm),
                number(pulse_hz),
                number(0.25 * output.sample_rate_hz)
            ),
        );
    }
}

fn fill_fault(spec: FaultSpec, ball_diameter_m: Option<f64>, errors: &mut FieldErrors) -> (Option<Fault>, FaultSpec) {
    let location = spec.location.unwrap_or(FaultLocation::Outer);
    if location == FaultLocation::None {
        // A healthy bearing: the other fault fields (often inherited from a preset) do not apply.
        return (None, FaultSpec { location: Some(FaultLocation::None), ..FaultSpec::default() });
    }
    let angle = match (location, spec.angle_deg) {
        (FaultLocation::Ball, Some(_)) => {
            errors.push("/fault/angle_deg", "does not apply to a ball defect: its position follows the ball's spin");
            None
        }
        (FaultLocation::Ball, None) => None,
        (_, given) => {
            let a = given.unwrap_or(defaults::ANGLE_DEG);
            errors.check_range("/fault/angle_deg", a, -360.0, 360.0, "deg");
            Some(a)
        }
    };
    let depth = spec.depth_mm.unwrap_or(defaults::DEPTH_MM);
    if errors.check_positive("/fault/depth_mm", depth, 10.0, "mm")
        && let Some(diameter_m) = ball_diameter_m
        && depth * 1e-3 >= diameter_m
    {
        errors.push(
            "/fault/depth_mm",
            format!(
                "{} mm is not below the ball diameter {} mm: no ball reaches the bottom of a defect that deep",
                number(depth),
                number(diameter_m * 1e3)
            ),
        );
    }
    let impact_spec = spec.impact.unwrap_or_default();
    let model = impact_spec.model.unwrap_or(ImpactKind::None);
    if location == FaultLocation::Ball && model == ImpactKind::Edge {
        errors.push("/fault/impact/model", "`edge` applies to race defects only: a ball defect uses the depth profile");
    }
    let profile = spec.profile.unwrap_or(ProfileKind::Ramp);
    let ramp_fraction = match (profile, spec.ramp_fraction) {
        (ProfileKind::Ramp, given) => {
            let r = given.unwrap_or(defaults::RAMP_FRACTION);
            if r.is_finite() && r <= 0.0 {
                errors.push(
                    "/fault/ramp_fraction",
                    format!("{} must be greater than 0 (use profile `rect` for square edges)", number(r)),
                );
            } else {
                errors.check_range("/fault/ramp_fraction", r, 0.0, 0.5, "");
            }
            Some(r)
        }
        (_, Some(_)) => {
            errors.push("/fault/ramp_fraction", "applies to profile `ramp` only");
            None
        }
        (_, None) => None,
    };

    let size_spec = spec.size.unwrap_or(SizeSpec::Constant { size_mm: defaults::SIZE_MM });
    let (size, size_spec) = fill_size(size_spec, ball_diameter_m, errors);

    let (restitution, edge_k) = match model {
        ImpactKind::Edge => {
            let e = impact_spec.restitution.unwrap_or(defaults::RESTITUTION);
            check_restitution(errors, e);
            if let Some(k) = impact_spec.edge_stiffness_n_per_m1_5 {
                errors.check_range("/fault/impact/edge_stiffness_n_per_m1_5", k, 1e6, 1e14, "N/m^1.5");
            }
            (Some(e), impact_spec.edge_stiffness_n_per_m1_5)
        }
        ImpactKind::None => {
            // DESIGN.md's own example gives `restitution` with `none`: a parameter of `edge`,
            // checked and carried (so switching the model keeps it) but without effect here.
            if let Some(e) = impact_spec.restitution {
                check_restitution(errors, e);
            }
            if impact_spec.edge_stiffness_n_per_m1_5.is_some() {
                errors.push("/fault/impact/edge_stiffness_n_per_m1_5", "applies to impact model `edge` only");
            }
            (impact_spec.restitution, None)
        }
    };

    let fault = Fault {
        location,
        angle_rad: angle.unwrap_or(0.0).to_radians(),
        depth_m: depth * 1e-3,
        profile: match profile {
            ProfileKind::Ramp => DefectProfile::Ramp { ramp_fraction: ramp_fraction.unwrap_or(0.0) },
            ProfileKind::Rect => DefectProfile::Rect,
            ProfileKind::Arc => DefectProfile::Arc,
        },
        size,
        impact: match model {
            // A restitution given with `none` is carried in the request, but the run has no use for it.
            ImpactKind::None => ImpactModel::None,
            ImpactKind::Edge => {
                ImpactModel::Edge { restitution: restitution.unwrap_or(0.0), stiffness_n_per_m1_5: edge_k }
            }
        },
    };
    let filled = FaultSpec {
        location: Some(location),
        angle_deg: angle,
        depth_mm: Some(depth),
        profile: Some(profile),
        ramp_fraction,
        size: Some(size_spec),
        impact: Some(ImpactSpec { model: Some(model), restitution, edge_stiffness_n_per_m1_5: edge_k }),
    };
    (Some(fault), filled)
}

/// Checks a coefficient of restitution against (0, 1].
fn check_restitution(errors: &mut FieldErrors, e: f64) {
    if e.is_finite() && e <= 0.0 {
        errors.push("/fault/impact/restitution", format!("{} must be greater than 0", number(e)));
    } else {
        errors.check_range("/fault/impact/restitution", e, 0.0, 1.0, "");
    }
}

/// Checks one defect length (mm) against (0, 0.5 D].
fn check_size_mm(errors: &mut FieldErrors, pointer: &str, size_mm: f64, ball_diameter_m: Option<f64>) {
    let limit_mm = ball_diameter_m.map(|d| 0.5 * d * 1e3).unwrap_or(f64::INFINITY);
    if !size_mm.is_finite() {
        errors.push(pointer, format!("must be a finite number, got {}", number(size_mm)));
    } else if size_mm <= 0.0 {
        errors.push(
            pointer,
            format!("{} mm must be greater than 0 (a healthy bearing is fault.location `none`)", number(size_mm)),
        );
    } else if size_mm > limit_mm {
        errors.push(
            pointer,
            format!(
                "{} mm exceeds half the ball diameter ({limit_mm:.3} mm): no longer an early fault, \
                 and the ball's sink depth is undefined past D",
                number(size_mm)
            ),
        );
    }
}

fn fill_size(spec: SizeSpec, ball_diameter_m: Option<f64>, errors: &mut FieldErrors) -> (SizeConfig, SizeSpec) {
    match spec {
        SizeSpec::Constant { size_mm } => {
            check_size_mm(errors, "/fault/size/size_mm", size_mm, ball_diameter_m);
            (SizeConfig::Constant { size_m: size_mm * 1e-3 }, SizeSpec::Constant { size_mm })
        }
        SizeSpec::Linear { from_mm, to_mm } => {
            check_size_mm(errors, "/fault/size/from_mm", from_mm, ball_diameter_m);
            check_size_mm(errors, "/fault/size/to_mm", to_mm, ball_diameter_m);
            if to_mm < from_mm {
                errors.push(
                    "/fault/size/to_mm",
                    format!(
                        "{} mm is smaller than from_mm {} mm: a fault never shrinks",
                        number(to_mm),
                        number(from_mm)
                    ),
                );
            }
            (SizeConfig::Linear { from_m: from_mm * 1e-3, to_m: to_mm * 1e-3 }, SizeSpec::Linear { from_mm, to_mm })
        }
        SizeSpec::Staged { stages_mm, stage_durations_s, growth_exponent, cv, initial_mm } => {
            for (i, s) in stages_mm.iter().enumerate() {
                check_size_mm(errors, &format!("/fault/size/stages_mm/{i}"), *s, ball_diameter_m);
            }
            if !(stages_mm[0] < stages_mm[1] && stages_mm[1] < stages_mm[2]) {
                errors.push(
                    "/fault/size/stages_mm",
                    format!("boundaries [{}] mm must increase strictly: a < b < end", stages_mm.map(number).join(", ")),
                );
            }
            let durations = stage_durations_s.unwrap_or(defaults::STAGE_DURATIONS_S);
            for (i, t) in durations.iter().enumerate() {
                errors.check_positive(&format!("/fault/size/stage_durations_s/{i}"), *t, 1e9, "s");
            }
            let exponent = growth_exponent.unwrap_or(defaults::GROWTH_EXPONENT);
            if exponent.is_finite() && exponent <= 1.0 {
                errors.push("/fault/size/growth_exponent", format!("{} must be greater than 1", number(exponent)));
            } else {
                errors.check_range("/fault/size/growth_exponent", exponent, 1.0, 10.0, "");
            }
            let cv_value = cv.unwrap_or(defaults::CV);
            errors.check_positive("/fault/size/cv", cv_value, 2.0, "");
            let initial = initial_mm.unwrap_or(defaults::INITIAL_FRACTION_OF_A * stages_mm[0]);
            if !(initial.is_finite() && initial > 0.0 && initial < stages_mm[0]) {
                errors.push(
                    "/fault/size/initial_mm",
                    format!("{} mm must lie in (0, a) with a = {} mm", number(initial), number(stages_mm[0])),
                );
            }
            (
                SizeConfig::Staged {
                    stages_m: stages_mm.map(|s| s * 1e-3),
                    durations_s: durations,
                    exponent,
                    cv: cv_value,
                    initial_m: initial * 1e-3,
                },
                SizeSpec::Staged {
                    stages_mm,
                    stage_durations_s: Some(durations),
                    growth_exponent: Some(exponent),
                    cv: Some(cv_value),
                    initial_mm: Some(initial),
                },
            )
        }
    }
}

fn fill_dynamics(spec: DynamicsSpec, errors: &mut FieldErrors) -> (Dynamics, DynamicsSpec) {
    let m = spec.rotor_mass_kg.unwrap_or(defaults::ROTOR_MASS_KG);
    errors.check_positive("/dynamics/rotor_mass_kg", m, 1000.0, "kg");
    let cs = spec.support_damping_n_s_per_m.unwrap_or(defaults::SUPPORT_DAMPING);
    errors.check_range("/dynamics/support_damping_n_s_per_m", cs, 0.0, 1e7, "N s/m");
    let cr = spec.contact_damping_s.unwrap_or(defaults::CONTACT_DAMPING_S);
    errors.check_range("/dynamics/contact_damping_s", cr, 0.0, 1e-3, "s");
    let mu = spec.unbalance_kg_m.unwrap_or(0.0);
    errors.check_range("/dynamics/unbalance_kg_m", mu, 0.0, 1.0, "kg m");
    (
        Dynamics { rotor_mass_kg: m, support_damping_n_s_per_m: cs, contact_damping_s: cr, unbalance_kg_m: mu },
        DynamicsSpec {
            rotor_mass_kg: Some(m),
            support_damping_n_s_per_m: Some(cs),
            contact_damping_s: Some(cr),
            unbalance_kg_m: Some(mu),
        },
    )
}

fn fill_solver(spec: SolverSpec, errors: &mut FieldErrors) -> (Scheme, f64, SolverSpec) {
    let dt = spec.time_step_s.unwrap_or(defaults::TIME_STEP_S);
    errors.check_range("/solver/time_step_s", dt, 1e-9, 1e-3, "s");
    let kind = spec.scheme.unwrap_or(SchemeKind::Newmark);
    let mut filled = SolverSpec { time_step_s: Some(dt), scheme: Some(kind), ..SolverSpec::default() };
    let not_for = |errors: &mut FieldErrors, given: Option<f64>, field: &str, owner: &str| {
        if given.is_some() {
            errors.push(format!("/solver/{field}"), format!("applies to scheme `{owner}` only"));
        }
    };
    let scheme = match kind {
        SchemeKind::Newmark => {
            let beta = spec.beta.unwrap_or(defaults::BETA);
            let gamma = spec.gamma.unwrap_or(defaults::GAMMA);
            if errors.check_range("/solver/gamma", gamma, 0.5, 1.0, "") {
                // Unconditional stability needs beta >= (gamma + 1/2)^2 / 4 (and <= 1/2 for accuracy sense).
                let beta_min = 0.25 * (gamma + 0.5).powi(2);
                if beta.is_finite() && beta < beta_min - 1e-15 {
                    errors.push(
                        "/solver/beta",
                        format!(
                            "{} is below {} = (gamma + 1/2)^2 / 4: the scheme would not be unconditionally stable",
                            number(beta),
                            number(beta_min)
                        ),
                    );
                } else {
                    errors.check_range("/solver/beta", beta, beta_min, 0.5, "");
                }
            } else {
                // Without a valid gamma, beta is still held to the widest range any gamma allows.
                errors.check_range("/solver/beta", beta, 0.25, 0.5, "");
            }
            not_for(errors, spec.alpha, "alpha", "hht");
            not_for(errors, spec.rho_inf, "rho_inf", "generalized_alpha");
            filled.beta = Some(beta);
            filled.gamma = Some(gamma);
            Scheme::NewmarkBeta { beta, gamma }
        }
        SchemeKind::Hht => {
            let alpha = spec.alpha.unwrap_or(defaults::HHT_ALPHA);
            errors.check_range("/solver/alpha", alpha, -1.0 / 3.0, 0.0, "");
            not_for(errors, spec.beta, "beta", "newmark");
            not_for(errors, spec.gamma, "gamma", "newmark");
            not_for(errors, spec.rho_inf, "rho_inf", "generalized_alpha");
            filled.alpha = Some(alpha);
            Scheme::HhtAlpha { alpha }
        }
        SchemeKind::GeneralizedAlpha => {
            let rho = spec.rho_inf.unwrap_or(defaults::RHO_INF);
            errors.check_range("/solver/rho_inf", rho, 0.0, 1.0, "");
            not_for(errors, spec.beta, "beta", "newmark");
            not_for(errors, spec.gamma, "gamma", "newmark");
            not_for(errors, spec.alpha, "alpha", "hht");
            filled.rho_inf = Some(rho);
            Scheme::GeneralizedAlpha { rho_inf: rho }
        }
    };
    (scheme, dt, filled)
}

/// Most shaft harmonics and most tones a background may have.
pub const MAX_BACKGROUND_LINES: usize = 32;

/// The sensor section (MODEL.md §10) with its defaults, checked field by field.
fn fill_sensor(
    spec: &SensorSpec,
    load_angle_deg: f64,
    output: &Output,
    errors: &mut FieldErrors,
) -> (SensorParams, SensorSpec) {
    let direction = spec.direction_deg.unwrap_or(load_angle_deg);
    errors.check_range("/sensor/direction_deg", direction, -360.0, 360.0, "deg");
    let h = spec.housing.clone().unwrap_or_default();
    let housing = HousingParams {
        mass_kg: h.mass_kg.unwrap_or(sensor_defaults::HOUSING_MASS_KG),
        natural_hz: h.natural_hz.unwrap_or(sensor_defaults::HOUSING_HZ),
        damping_ratio: h.damping_ratio.unwrap_or(sensor_defaults::HOUSING_DAMPING),
    };
    errors.check_positive("/sensor/housing/mass_kg", housing.mass_kg, 1e4, "kg");
    errors.check_positive("/sensor/housing/natural_hz", housing.natural_hz, 1e5, "Hz");
    errors.check_positive("/sensor/housing/damping_ratio", housing.damping_ratio, 2.0, "");
    let resonance_specs = spec.resonances.clone().unwrap_or_else(|| {
        vec![ResonanceSpec {
            natural_hz: Some(sensor_defaults::RESONANCE_HZ),
            damping_ratio: Some(sensor_defaults::RESONANCE_DAMPING),
            gain: Some(sensor_defaults::RESONANCE_GAIN),
        }]
    });
    if resonance_specs.len() > MAX_RESONANCES {
        errors.push(
            "/sensor/resonances",
            format!("{} resonances exceed the limit of {MAX_RESONANCES}", resonance_specs.len()),
        );
    }
    let mut resonances = Vec::with_capacity(resonance_specs.len().min(MAX_RESONANCES));
    let mut filled_resonances = Vec::with_capacity(resonances.capacity());
    for (i, r) in resonance_specs.iter().enumerate().take(MAX_RESONANCES) {
        let p = ResonanceParams {
            natural_hz: r.natural_hz.unwrap_or(sensor_defaults::RESONANCE_HZ),
            damping_ratio: r.damping_ratio.unwrap_or(sensor_defaults::RESONANCE_DAMPING),
            gain: r.gain.unwrap_or(sensor_defaults::RESONANCE_GAIN),
        };
        errors.check_positive(&format!("/sensor/resonances/{i}/natural_hz"), p.natural_hz, 1e5, "Hz");
        errors.check_positive(&format!("/sensor/resonances/{i}/damping_ratio"), p.damping_ratio, 2.0, "");
        errors.check_range(&format!("/sensor/resonances/{i}/gain"), p.gain, 0.0, 10.0, "");
        resonances.push(p);
        filled_resonances.push(ResonanceSpec {
            natural_hz: Some(p.natural_hz),
            damping_ratio: Some(p.damping_ratio),
            gain: Some(p.gain),
        });
    }
    let b = spec.background.clone().unwrap_or_default();
    let noise = b.noise_rms_m_s2.unwrap_or(sensor_defaults::NOISE_RMS_M_S2);
    errors.check_range("/sensor/background/noise_rms_m_s2", noise, 0.0, 1e4, "m/s^2");
    let harmonics = b.shaft_harmonics_m_s2.clone().unwrap_or_else(|| sensor_defaults::SHAFT_HARMONICS_M_S2.to_vec());
    if harmonics.len() > MAX_BACKGROUND_LINES {
        errors.push(
            "/sensor/background/shaft_harmonics_m_s2",
            format!("{} harmonics exceed the limit of {MAX_BACKGROUND_LINES}", harmonics.len()),
        );
    }
    for (i, &a) in harmonics.iter().enumerate().take(MAX_BACKGROUND_LINES) {
        errors.check_range(&format!("/sensor/background/shaft_harmonics_m_s2/{i}"), a, 0.0, 1e4, "m/s^2");
    }
    let tone_specs = b.tones.clone().unwrap_or_default();
    if tone_specs.len() > MAX_BACKGROUND_LINES {
        errors.push(
            "/sensor/background/tones",
            format!("{} tones exceed the limit of {MAX_BACKGROUND_LINES}", tone_specs.len()),
        );
    }
    let nyquist = 0.5 * output.sample_rate_hz;
    for (i, t) in tone_specs.iter().enumerate().take(MAX_BACKGROUND_LINES) {
        // Added after decimation: a tone at or above Nyquist would alias.
        errors.check_positive(&format!("/sensor/background/tones/{i}/hz"), t.hz, nyquist * (1.0 - 1e-12), "Hz");
        errors.check_range(&format!("/sensor/background/tones/{i}/rms_m_s2"), t.rms_m_s2, 0.0, 1e4, "m/s^2");
    }
    let harmonics: Vec<f64> = harmonics.into_iter().take(MAX_BACKGROUND_LINES).collect();
    let tone_specs: Vec<ToneSpec> = tone_specs.into_iter().take(MAX_BACKGROUND_LINES).collect();
    let params = SensorParams {
        direction_rad: direction.to_radians(),
        housing,
        resonances,
        background: BackgroundParams {
            noise_rms_m_s2: noise,
            shaft_harmonics_m_s2: harmonics.clone(),
            tones: tone_specs.iter().map(|t| ToneParams { hz: t.hz, rms_m_s2: t.rms_m_s2 }).collect(),
        },
    };
    let filled = SensorSpec {
        direction_deg: Some(direction),
        housing: Some(HousingSpec {
            mass_kg: Some(housing.mass_kg),
            natural_hz: Some(housing.natural_hz),
            damping_ratio: Some(housing.damping_ratio),
        }),
        resonances: Some(filled_resonances),
        background: Some(BackgroundSpec {
            noise_rms_m_s2: Some(noise),
            shaft_harmonics_m_s2: Some(harmonics),
            tones: Some(tone_specs),
        }),
    };
    (params, filled)
}

/// The measurement path's channels need the path: a clear refusal, at the channel, without it.
fn check_sensor_channels(output: &Output, has_sensor: bool, errors: &mut FieldErrors) {
    if has_sensor {
        return;
    }
    for (i, c) in output.channels.iter().enumerate() {
        if c.needs_sensor() {
            errors.push(
                format!("/output/channels/{i}"),
                format!(
                    "{} is read through the measurement path (MODEL.md §10): give a `sensor` section \
                     (`{{}}` for its defaults) or a preset that has one",
                    c.name()
                ),
            );
        }
    }
}

fn fill_output(spec: OutputSpec, limits: &Limits, errors: &mut FieldErrors) -> (Output, OutputSpec) {
    let duration = spec.duration_s.unwrap_or(defaults::DURATION_S);
    errors.check_positive("/output/duration_s", duration, Limit::MaxDurationS(limits.max_duration_s), "s");
    let settle = spec.settle_s.unwrap_or(defaults::SETTLE_S);
    errors.check_range("/output/settle_s", settle, 0.0, Limit::MaxSettleS(limits.max_settle_s), "s");
    let rate = spec.sample_rate_hz.unwrap_or(defaults::SAMPLE_RATE_HZ);
    // A rate is positive whatever the configuration; then the configured range.
    if errors.check_positive("/output/sample_rate_hz", rate, f64::INFINITY, "Hz") {
        errors.check_range(
            "/output/sample_rate_hz",
            rate,
            Limit::MinSampleRateHz(limits.min_sample_rate_hz),
            Limit::MaxSampleRateHz(limits.max_sample_rate_hz),
            "Hz",
        );
    }
    let channels = spec.channels.clone().unwrap_or_else(|| vec![Channel::AccelX, Channel::AccelY]);
    if channels.is_empty() {
        errors.push("/output/channels", "at least one channel is needed");
    } else if channels.len() > limits.max_channels {
        errors.push_over(
            "/output/channels",
            too_many_channels(channels.len(), limits),
            Limit::MaxChannels(limits.max_channels),
        );
    } else {
        for (i, c) in channels.iter().enumerate() {
            if channels[..i].contains(c) {
                errors.push(format!("/output/channels/{i}"), format!("{} is listed twice", c.name()));
            }
        }
    }
    let noise = spec.noise_rms_m_s2.unwrap_or(0.0);
    errors.check_range("/output/noise_rms_m_s2", noise, 0.0, 1e4, "m/s^2");
    let slip = spec.slip.unwrap_or(0.0);
    errors.check_range("/output/slip", slip, 0.0, 0.1, "");
    let tach = spec.tach_pulses_per_rev.unwrap_or(1);
    errors.check_range("/output/tach_pulses_per_rev", f64::from(tach), 1.0, f64::from(MAX_TACH_PULSES_PER_REV), "");
    (
        Output {
            duration_s: duration,
            settle_s: settle,
            sample_rate_hz: rate,
            channels: channels.clone(),
            noise_rms_m_s2: noise,
            slip,
            tach_pulses_per_rev: tach,
        },
        OutputSpec {
            duration_s: Some(duration),
            settle_s: Some(settle),
            sample_rate_hz: Some(rate),
            channels: Some(channels),
            noise_rms_m_s2: Some(noise),
            slip: Some(slip),
            tach_pulses_per_rev: Some(tach),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{parse_json, presets};

    fn norm(body: &str) -> Result<Simulation, Vec<FieldError>> {
        let req: SimulationRequest = parse_json(body.as_bytes()).expect("parses");
        normalize(&req, &Limits::default())
    }

    fn pointers(body: &str) -> Vec<String> {
        norm(body).unwrap_err().into_iter().map(|e| e.pointer).collect()
    }

    #[test]
    fn the_empty_request_is_the_papers_first_case() {
        let sim = norm("{}").unwrap();
        let c = &sim.config;
        assert_eq!(c.bearing.designation, Some("UER204"));
        assert_eq!(c.operating.shaft_speed_rpm, 2100.0);
        assert_eq!(c.operating.radial_load_n, 12000.0);
        let fault = c.fault.unwrap();
        assert_eq!(fault.location, FaultLocation::Outer);
        assert_eq!(fault.size, SizeConfig::Constant { size_m: 0.3e-3 });
        assert!((fault.angle_rad - 270f64.to_radians()).abs() < 1e-15);
        assert_eq!(c.timing.steps_per_sample, 40);
        assert!((c.timing.dt_s - 0.9765625e-6).abs() < 1e-18);
        assert_eq!(c.timing.output_samples, 25600);
        assert_eq!(c.timing.settle_steps, 1280 * 40);
        assert_eq!(c.timing.internal_steps, (25600 + 1280) * 40);
        assert!((c.fault_frequencies.bpfo_hz - 107.91).abs() < 0.01);
        assert_eq!(c.output.channels, vec![Channel::AccelX, Channel::AccelY]);
    }

    #[test]
    fn the_normalized_request_shows_every_default_and_is_a_fixed_point() {
        let sim = norm("{}").unwrap();
        let json = serde_json::to_value(&sim.request).unwrap();
        for pointer in [
            "/bearing/designation",
            "/bearing/geometry/balls",
            "/bearing/geometry/clearance_um",
            "/operating/load_angle_deg",
            "/fault/depth_mm",
            "/fault/ramp_fraction",
            "/fault/size/size_mm",
            "/fault/impact/model",
            "/dynamics/support_damping_n_s_per_m",
            "/solver/beta",
            "/output/sample_rate_hz",
            "/seed",
        ] {
            assert!(json.pointer(pointer).is_some(), "{pointer} missing from {json}");
        }
        // Normalising the normalised request changes nothing.
        let again = normalize(&sim.request, &Limits::default()).unwrap();
        assert_eq!(again.request, sim.request);
        assert_eq!(again.config, sim.config);
    }

    #[test]
    fn beta_and_gamma_are_both_reported_and_a_defect_deeper_than_the_ball_is_refused() {
        assert_eq!(pointers(r#"{"solver": {"beta": 0, "gamma": 0}}"#), ["/solver/gamma", "/solver/beta"]);
        assert!(norm(r#"{"solver": {"beta": 0.3, "gamma": 0.5}}"#).is_ok());
        // The UER204's balls are 7.92 mm.
        let e = norm(r#"{"fault": {"depth_mm": 8}}"#).unwrap_err();
        assert_eq!(e[0].pointer, "/fault/depth_mm");
        assert!(e[0].message.contains("ball diameter 7.92 mm"), "{}", e[0].message);
        assert!(norm(r#"{"fault": {"depth_mm": 7.9}}"#).is_ok());
    }

    #[test]
    fn a_step_the_decimator_cannot_serve_is_refused_at_normalisation() {
        // 1e-9 s at 1 kHz: a million steps per sample (the decimator takes at most 65536).
        let e = norm(r#"{"solver": {"time_step_s": 1e-9}, "output": {"duration_s": 0.002, "settle_s": 0, "sample_rate_hz": 1000}}"#)
            .unwrap_err();
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].pointer, "/solver/time_step_s");
        assert!(e[0].message.contains("1e6 internal steps") && e[0].message.contains("65536"), "{}", e[0].message);
        // N = 6007 (a prime): one sharp stage of 314011 taps, above the cascade's limit.
        let dt = 1.0 / (25600.0 * 6007.0);
        let e =
            norm(&format!(r#"{{"solver": {{"time_step_s": {dt:e}}}, "output": {{"duration_s": 0.01}}}}"#)).unwrap_err();
        assert_eq!(e[0].pointer, "/solver/time_step_s");
        assert!(e[0].message.contains("N = 6007") && e[0].message.contains("1/(6075 x 25600 Hz)"), "{}", e[0].message);
        // The suggested step is accepted.
        let dt = 1.0 / (25600.0 * 6075.0);
        let ok =
            norm(&format!(r#"{{"solver": {{"time_step_s": {dt:e}}}, "output": {{"duration_s": 0.001}}}}"#)).unwrap();
        assert_eq!(ok.plan.steps_per_sample, 6075);
    }

    #[test]
    fn a_preset_is_overridden_field_by_field() {
        let sim = norm(r#"{"preset": "zheng2024-inner-2400", "output": {"duration_s": 0.2}, "seed": 9}"#).unwrap();
        let c = &sim.config;
        assert_eq!(c.operating.shaft_speed_rpm, 2400.0);
        assert_eq!(c.operating.radial_load_n, 10000.0);
        assert_eq!(c.output.duration_s, 0.2);
        assert_eq!(c.seed, 9);
        let fault = c.fault.unwrap();
        assert_eq!(fault.location, FaultLocation::Inner);
        assert!(matches!(fault.size, SizeConfig::Staged { stages_m, .. } if (stages_m[2] - 0.71e-3).abs() < 1e-15));
        assert_eq!(sim.request.preset.as_deref(), Some("zheng2024-inner-2400"));
        // The bearing and the size law are replaced whole, never merged.
        let sim = norm(
            r#"{"preset": "zheng2024-outer-2100", "bearing": {"geometry": {"balls": 9, "ball_diameter_mm": 7.94, "pitch_diameter_mm": 39.04}},
                "fault": {"size": {"law": "constant", "size_mm": 0.2}}}"#,
        )
        .unwrap();
        assert_eq!(sim.config.bearing.geometry.balls, 9);
        assert_eq!(sim.config.fault.unwrap().size, SizeConfig::Constant { size_m: 0.2e-3 });
    }

    #[test]
    fn speed_profiles_are_checked_with_pointers() {
        let profile = |p: &str| pointers(&format!(r#"{{"operating": {{"speed_profile": {p}}}}}"#));
        assert_eq!(
            profile(r#"{"kind": "ramp", "from_rpm": -5, "to_rpm": 2400, "start_s": 0, "end_s": 4}"#),
            ["/operating/speed_profile/from_rpm"]
        );
        assert_eq!(
            profile(r#"{"kind": "ramp", "from_rpm": 1200, "to_rpm": 40000, "start_s": 0, "end_s": 4}"#),
            ["/operating/speed_profile/to_rpm"]
        );
        assert_eq!(
            profile(r#"{"kind": "ramp", "from_rpm": 1200, "to_rpm": 2400, "start_s": 3, "end_s": 2}"#),
            ["/operating/speed_profile/end_s"]
        );
        assert_eq!(
            profile(r#"{"kind": "table", "points": [[0, 1000], [0.5, 1200], [0.5, 1300]]}"#),
            ["/operating/speed_profile/points/2/0"]
        );
        assert_eq!(
            profile(r#"{"kind": "table", "points": [[0, 1000], [0.5, -3]]}"#),
            ["/operating/speed_profile/points/1/1"]
        );
        // A step: 2000 rpm in a millisecond.
        let e = norm(r#"{"operating": {"speed_profile": {"kind": "table", "points": [[0, 1000], [0.001, 3000]]}}}"#)
            .unwrap_err();
        assert_eq!(e[0].pointer, "/operating/speed_profile/points/1/1");
        assert!(e[0].message.contains("rpm/s"), "{}", e[0].message);
        assert_eq!(
            profile(r#"{"kind": "sine", "mean_rpm": 1000, "amplitude_rpm": 1000, "frequency_hz": 1}"#),
            ["/operating/speed_profile/amplitude_rpm"]
        );
        assert_eq!(
            profile(r#"{"kind": "table", "points": [[0, 5], [1, 1000]]}"#),
            ["/operating/speed_profile/points/0/1"]
        );
        let many: Vec<[f64; 2]> = (0..20_000).map(|i| [i as f64, 1000.0]).collect();
        let e = norm(&format!(
            r#"{{"operating": {{"speed_profile": {{"kind": "table", "points": {}}}}}}}"#,
            serde_json::to_string(&many).unwrap()
        ))
        .unwrap_err();
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].pointer, "/operating/speed_profile/points");
        // Too many tach pulses for the sample rate.
        assert_eq!(
            pointers(r#"{"output": {"tach_pulses_per_rev": 4096, "channels": ["tach_v"]}}"#),
            ["/output/tach_pulses_per_rev"]
        );
        assert_eq!(pointers(r#"{"output": {"tach_pulses_per_rev": 0}}"#), ["/output/tach_pulses_per_rev"]);
    }

    #[test]
    fn a_ramp_runs_from_its_first_speed_and_reports_ranges() {
        let sim = norm(r#"{"operating": {"speed_profile": {"kind": "ramp", "from_rpm": 1200, "to_rpm": 2400, "start_s": 0, "end_s": 4}},
            "output": {"duration_s": 2}}"#)
            .unwrap();
        let c = &sim.config;
        assert_eq!(c.operating.shaft_speed_rpm, 1200.0);
        assert_eq!(c.speed_range_rpm(), (1200.0, 1800.0));
        let r = c.fault_frequency_ranges.unwrap();
        assert!((r.bpfo_hz.min - 3.0831 * 20.0).abs() < 0.01 && (r.bpfo_hz.max - 3.0831 * 30.0).abs() < 0.01);
        let json = c.fault_frequencies_json().unwrap();
        assert!(json.pointer("/bpfo_hz/min").is_some() && json.pointer("/orders/bpfo").is_some(), "{json}");
        // The echo is a fixed point, with shaft_speed_rpm at the profile's start.
        assert_eq!(sim.request.operating.as_ref().unwrap().shaft_speed_rpm, Some(1200.0));
        let again = normalize(&sim.request, &Limits::default()).unwrap();
        assert_eq!(again.config, sim.config);
        // A constant speed keeps the single frequencies.
        assert!(norm("{}").unwrap().config.fault_frequency_ranges.is_none());
    }

    #[test]
    fn every_preset_is_valid() {
        for p in presets::all() {
            let req = SimulationRequest { preset: Some(p.name.into()), ..SimulationRequest::default() };
            let sim = normalize(&req, &Limits::default()).unwrap_or_else(|e| panic!("{}: {e:?}", p.name));
            // Only the healthy reference has no defect.
            assert_eq!(sim.config.fault.is_none(), p.name.contains("healthy"), "{}", p.name);
        }
        assert_eq!(pointers(r#"{"preset": "zheng2099"}"#), ["/preset"]);
    }

    #[test]
    fn every_bad_field_is_reported_at_once() {
        let got = pointers(
            r#"{"operating": {"shaft_speed_rpm": 0, "radial_load_n": -5},
                "fault": {"depth_mm": 0, "size": {"law": "constant", "size_mm": 9}},
                "dynamics": {"rotor_mass_kg": 0, "contact_damping_s": 1},
                "solver": {"time_step_s": 0, "beta": 0.1},
                "output": {"duration_s": 1000, "sample_rate_hz": 10, "channels": [], "slip": 0.5}}"#,
        );
        let want = [
            "/operating/shaft_speed_rpm",
            "/operating/radial_load_n",
            "/fault/depth_mm",
            "/fault/size/size_mm",
            "/dynamics/rotor_mass_kg",
            "/dynamics/contact_damping_s",
            "/solver/beta",
            "/solver/time_step_s",
            "/output/duration_s",
            "/output/sample_rate_hz",
            "/output/channels",
            "/output/slip",
        ];
        for w in want {
            assert!(got.iter().any(|g| g == w), "{w} not reported in {got:?}");
        }
    }

    #[test]
    fn messages_name_the_value_and_the_limit() {
        let errs = norm(r#"{"fault": {"size": {"law": "constant", "size_mm": 4.5}}}"#).unwrap_err();
        assert_eq!(errs[0].pointer, "/fault/size/size_mm");
        assert!(errs[0].message.contains("4.5 mm") && errs[0].message.contains("3.960 mm"), "{}", errs[0].message);
        let errs = norm(r#"{"output": {"duration_s": 20}, "solver": {"time_step_s": 1e-8}}"#).unwrap_err();
        assert!(errs[0].message.contains("exceed the limit of 50000000 steps"), "{}", errs[0].message);
    }

    /// The limit each refusal carries under the default limits, if any.
    fn limit_named(body: &str) -> Option<Limit> {
        crate::validation::limit_of(&norm(body).unwrap_err())
    }

    #[test]
    fn every_configured_limit_is_carried_by_its_refusal_and_other_refusals_carry_none() {
        let named = |body| limit_named(body).map(Limit::name);
        assert_eq!(named(r#"{"output": {"duration_s": 21}}"#), Some("limits.max_duration_s"));
        assert_eq!(limit_named(r#"{"output": {"duration_s": 21}}"#), Some(Limit::MaxDurationS(20.0)));
        assert_eq!(
            limit_named(r#"{"output": {"duration_s": 20}, "solver": {"time_step_s": 1e-8}}"#),
            Some(Limit::MaxStepsPerJob(50_000_000))
        );
        assert_eq!(limit_named(r#"{"output": {"sample_rate_hz": 1e7}}"#), Some(Limit::MaxSampleRateHz(204_800.0)));
        assert_eq!(limit_named(r#"{"output": {"sample_rate_hz": 10}}"#), Some(Limit::MinSampleRateHz(1000.0)));
        assert_eq!(limit_named(r#"{"output": {"settle_s": 3}}"#), Some(Limit::MaxSettleS(2.0)));
        let eight = r#"{"output": {"channels": ["accel_x", "accel_y", "vel_x", "vel_y", "disp_x", "disp_y",
            "fault_size_mm", "accel_x"]}}"#;
        assert_eq!(limit_named(eight), Some(Limit::MaxChannels(7)));
        // Refusals that are no limit of the configuration.
        assert_eq!(named(r#"{"output": {"duration_s": 0}}"#), None);
        assert_eq!(named(r#"{"output": {"settle_s": -1}}"#), None);
        assert_eq!(named(r#"{"output": {"duration_s": 1e-6}}"#), None);
        assert_eq!(named(r#"{"operating": {"shaft_speed_rpm": 0}}"#), None);
    }

    #[test]
    fn fault_fields_are_checked_against_the_location_and_model() {
        assert_eq!(pointers(r#"{"fault": {"location": "ball", "angle_deg": 90}}"#), ["/fault/angle_deg"]);
        assert_eq!(
            pointers(r#"{"fault": {"location": "ball", "impact": {"model": "edge"}}}"#),
            ["/fault/impact/model"]
        );
        assert_eq!(pointers(r#"{"fault": {"impact": {"restitution": 1.5}}}"#), ["/fault/impact/restitution"]);
        assert_eq!(
            pointers(r#"{"fault": {"impact": {"edge_stiffness_n_per_m1_5": 1e9}}}"#),
            ["/fault/impact/edge_stiffness_n_per_m1_5"]
        );
        assert_eq!(pointers(r#"{"fault": {"profile": "rect", "ramp_fraction": 0.2}}"#), ["/fault/ramp_fraction"]);
        assert_eq!(
            pointers(r#"{"fault": {"size": {"law": "linear", "from_mm": 0.5, "to_mm": 0.3}}}"#),
            ["/fault/size/to_mm"]
        );
        assert_eq!(
            pointers(r#"{"fault": {"size": {"law": "staged", "stages_mm": [0.3, 0.2, 0.8], "cv": 0}}}"#),
            ["/fault/size/stages_mm", "/fault/size/cv"]
        );
        assert_eq!(pointers(r#"{"solver": {"scheme": "hht", "beta": 0.3}}"#), ["/solver/beta"]);
        assert_eq!(pointers(r#"{"output": {"channels": ["accel_y", "accel_y"]}}"#), ["/output/channels/1"]);
    }

    /// DESIGN.md's "The simulation request" example, copied verbatim (one copy for every test).
    const DESIGN_MD_EXAMPLE: &str = include_str!("../../tests/integration/fixtures/design_md_request.json");

    #[test]
    fn design_md_example_is_accepted_and_is_the_default_case() {
        let sim = norm(DESIGN_MD_EXAMPLE).unwrap();
        // It spells out the defaults, so it runs what the empty request runs.
        assert_eq!(sim.config, norm("{}").unwrap().config);
        let json = serde_json::to_value(&sim.request).unwrap();
        // `noise_rms` is read as, and echoed as, `noise_rms_m_s2`; restitution is carried with `none`.
        assert_eq!(json.pointer("/output/noise_rms_m_s2"), Some(&serde_json::json!(0.0)));
        assert!(json.pointer("/output/noise_rms").is_none(), "{json}");
        assert_eq!(json.pointer("/fault/impact/restitution"), Some(&serde_json::json!(0.6)));
        assert_eq!(json.pointer("/fault/impact/model"), Some(&serde_json::json!("none")));
        let again = normalize(&sim.request, &Limits::default()).unwrap();
        assert_eq!(again.request, sim.request);
        let noisy = norm(r#"{"output": {"noise_rms": 0.5}}"#).unwrap();
        assert_eq!(noisy.config.output.noise_rms_m_s2, 0.5);
    }

    #[test]
    fn an_oversized_channel_list_is_one_error_naming_the_limit() {
        let channels = vec![Channel::AccelX; 2_000_000];
        for preset in [None, Some("zheng2024-inner-2400".to_string())] {
            let req = SimulationRequest {
                preset,
                output: Some(OutputSpec { channels: Some(channels.clone()), ..OutputSpec::default() }),
                operating: Some(OperatingSpec { shaft_speed_rpm: Some(0.0), ..OperatingSpec::default() }),
                ..SimulationRequest::default()
            };
            let errs = normalize(&req, &Limits::default()).unwrap_err();
            let at_channels: Vec<&FieldError> =
                errs.iter().filter(|e| e.pointer.starts_with("/output/channels")).collect();
            assert_eq!(at_channels.len(), 1, "{:?}", &errs[..errs.len().min(3)]);
            assert_eq!(at_channels[0].pointer, "/output/channels");
            assert!(
                at_channels[0].message.contains("2000000 channels")
                    && at_channels[0].message.contains("limits.max_channels")
            );
            // The rest of the request is still checked.
            assert!(errs.iter().any(|e| e.pointer == "/operating/shaft_speed_rpm"), "{errs:?}");
        }
        // Within the limit, each repeat is still named.
        assert_eq!(
            pointers(r#"{"output": {"channels": ["accel_x", "accel_x", "accel_x"]}}"#),
            ["/output/channels/1", "/output/channels/2"]
        );
    }

    #[test]
    fn a_healthy_bearing_drops_inherited_fault_fields() {
        let sim = norm(r#"{"preset": "zheng2024-outer-2100", "fault": {"location": "none"}}"#).unwrap();
        assert!(sim.config.fault.is_none());
        assert_eq!(sim.request.fault, Some(FaultSpec { location: Some(FaultLocation::None), ..FaultSpec::default() }));
    }

    #[test]
    fn bearings_are_resolved_or_refused_with_a_pointer() {
        assert_eq!(pointers(r#"{"bearing": {"designation": "6999"}}"#), ["/bearing/designation"]);
        let errs = norm(r#"{"bearing": {"designation": "ZA-2115"}}"#).unwrap_err();
        assert_eq!(errs[0].pointer, "/bearing/designation");
        assert!(errs[0].message.contains("roller"), "{}", errs[0].message);
        assert_eq!(
            pointers(r#"{"bearing": {"geometry": {"balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 5}}}"#),
            ["/bearing/geometry/ball_diameter_mm"]
        );
        let sim = norm(r#"{"bearing": {"designation": "skf 6205 2rs jem"}}"#).unwrap();
        assert_eq!(sim.request.bearing.unwrap().designation.as_deref(), Some("6205-2RS JEM"));
    }

    #[test]
    fn a_sensor_channel_needs_a_sensor_section_or_a_preset_with_one() {
        let errs = norm(r#"{"output": {"channels": ["accel_y", "accel_sensor"]}}"#).unwrap_err();
        assert_eq!(errs.len(), 1, "{errs:?}");
        assert_eq!(errs[0].pointer, "/output/channels/1");
        assert!(errs[0].message.contains("sensor"), "{}", errs[0].message);
        assert_eq!(pointers(r#"{"output": {"channels": ["accel_housing_x"]}}"#), ["/output/channels/0"]);
        let ok = norm(r#"{"sensor": {}, "output": {"channels": ["accel_sensor"]}}"#).unwrap();
        assert!(ok.config.sensor.is_some());
        let ok = norm(r#"{"preset": "cwru-6205-healthy-1797", "output": {"channels": ["accel_sensor"]}}"#).unwrap();
        assert!(ok.config.sensor.is_some());
    }

    #[test]
    fn the_sensor_section_shows_its_defaults_and_is_a_fixed_point() {
        let sim = norm(r#"{"operating": {"load_angle_deg": 250}, "sensor": {}}"#).unwrap();
        let json = serde_json::to_value(&sim.request).unwrap();
        let s = &json["sensor"];
        assert_eq!(s["direction_deg"], 250.0, "the load direction by default: {s}");
        assert_eq!(s["housing"]["natural_hz"], 1400.0);
        assert_eq!(s["resonances"][0]["natural_hz"], 3400.0);
        assert!(s["background"]["noise_rms_m_s2"].as_f64().is_some(), "{s}");
        let again = normalize(&sim.request, &Limits::default()).unwrap();
        assert_eq!(again.request, sim.request);
        assert_eq!(again.config, sim.config);
        // Without the section nothing appears.
        let plain = serde_json::to_value(&norm("{}").unwrap().request).unwrap();
        assert!(plain.get("sensor").is_none());
    }

    #[test]
    fn sensor_fields_are_checked_with_pointers() {
        let mut got = pointers(
            r#"{"sensor": {"direction_deg": 400, "housing": {"mass_kg": 0, "damping_ratio": -1},
                "resonances": [{"natural_hz": -5}, {"gain": 11}],
                "background": {"noise_rms_m_s2": -1, "shaft_harmonics_m_s2": [0.1, -0.2],
                    "tones": [{"hz": 30000, "rms_m_s2": 0.1}]}}}"#,
        );
        got.sort();
        assert_eq!(
            got,
            [
                "/sensor/background/noise_rms_m_s2",
                "/sensor/background/shaft_harmonics_m_s2/1",
                "/sensor/background/tones/0/hz",
                "/sensor/direction_deg",
                "/sensor/housing/damping_ratio",
                "/sensor/housing/mass_kg",
                "/sensor/resonances/0/natural_hz",
                "/sensor/resonances/1/gain",
            ]
        );
        let five = r#"{"sensor": {"resonances": [{}, {}, {}, {}, {}]}}"#;
        assert_eq!(pointers(five), ["/sensor/resonances"]);
        assert!(norm(r#"{"sensor": {"resonances": []}}"#).unwrap().config.sensor.unwrap().resonances.is_empty());
    }

    #[test]
    fn a_resonance_above_the_output_nyquist_is_allowed_and_noted_in_the_plan() {
        let sim = norm(
            r#"{"sensor": {"resonances": [{"natural_hz": 3400}, {"natural_hz": 20000}]},
                "output": {"sample_rate_hz": 25600}}"#,
        )
        .unwrap();
        assert_eq!(sim.plan.notes.len(), 1, "{:?}", sim.plan.notes);
        let text = serde_json::to_value(&sim.plan).unwrap()["notes"][0].as_str().unwrap().to_owned();
        assert!(text.contains("resonances[1]") && text.contains("12800"), "{text}");
        assert!(norm("{}").unwrap().plan.notes.is_empty());
    }

    #[test]
    fn a_preload_keeps_every_contact_closed_at_the_static_start() {
        for clearance in [presets::CWRU_CLEARANCE_UM, -20.0] {
            let mut request = presets::get("cwru-6205-healthy-1797").unwrap().request;
            if let Some(g) = request.bearing.as_mut().and_then(|b| b.geometry.as_mut()) {
                g.clearance_um = clearance;
            }
            let sim = normalize(&request, &Limits::default()).unwrap();
            assert_eq!(sim.config.bearing.geometry.clearance_m, clearance * 1e-6);
            let prepared = prepare(&sim.config).unwrap();
            let state = &prepared.state;
            assert!(state.inner_loads_n.iter().all(|&q| q > 0.0), "{clearance} um: {:?}", state.inner_loads_n);
            assert!(state.outer_loads_n.iter().all(|&q| q > 0.0), "{clearance} um: {:?}", state.outer_loads_n);
        }
        assert_eq!(
            pointers(
                r#"{"bearing": {"geometry": {"balls": 9, "ball_diameter_mm": 7.94, "pitch_diameter_mm": 39.04, "clearance_um": -21}}}"#
            ),
            ["/bearing/geometry/clearance_um"]
        );
    }
}
