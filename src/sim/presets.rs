//! Named requests: the paper's four cases and a CWRU-like case. A preset is an ordinary partial
//! request; fields the user gives override it.

use super::request::{
    BackgroundSpec, Channel, FaultLocation, FaultSpec, HousingSpec, OperatingSpec, OutputSpec, ResonanceSpec,
    SensorSpec, SimulationRequest, SizeSpec, SpeedProfileSpec,
};
use crate::bearing::{BearingSpec, GeometrySpec, catalog};
use crate::validation::{FieldError, quote};
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

/// A named request with a description and the source of its figures.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Preset {
    /// The name to put in `preset`.
    pub name: &'static str,
    /// One line on what it simulates.
    pub title: &'static str,
    /// Where the operating point and stage boundaries come from.
    pub source: &'static str,
    /// The partial request the preset stands for.
    pub request: SimulationRequest,
}

const PAPER: &str = "Zheng, Xiang & Luo, Sci. Rep. 14, 23687 (2024); XJTU-SY operating conditions";

fn paper_case(rpm: f64, load_n: f64, location: FaultLocation, stages_mm: [f64; 3]) -> SimulationRequest {
    SimulationRequest {
        bearing: Some(BearingSpec { designation: Some("UER204".into()), geometry: None }),
        operating: Some(OperatingSpec {
            shaft_speed_rpm: Some(rpm),
            radial_load_n: Some(load_n),
            load_angle_deg: Some(270.0),
            speed_profile: None,
        }),
        fault: Some(FaultSpec {
            location: Some(location),
            angle_deg: Some(270.0),
            size: Some(SizeSpec::Staged {
                stages_mm,
                stage_durations_s: None,
                growth_exponent: None,
                cv: None,
                initial_mm: None,
            }),
            ..FaultSpec::default()
        }),
        ..SimulationRequest::default()
    }
}

/// The CWRU presets' source: the rig, what was assumed, and the fit of the measurement path.
const CWRU_SOURCE: &str = "CWRU Bearing Data Center (0.007 in EDM faults, 0.011 in deep, 0 HP, 1797 rpm). The rig's \
     radial load is not published: 500 N is assumed. The preload (a negative clearance), the housing, the sensor \
     resonance and the background are MODEL.md §10's, fitted once to the 12 kHz drive-end records 130 (outer race), \
     105 (inner race) and 97 (healthy) and shared by the four classes (docs/model.md §10). Output at the rig's 12 kHz.";

/// The CWRU drive-end bearing's total diametral clearance in the presets (um): negative, a preload
/// fitted to record 105's modulation (MODEL.md §10 [extension]).
pub const CWRU_CLEARANCE_UM: f64 = -7.0;

/// The measurement path shared by the CWRU presets (MODEL.md §10's defaults, fitted once).
pub fn cwru_sensor() -> SensorSpec {
    use crate::model::sensor::defaults as d;
    SensorSpec {
        direction_deg: Some(270.0),
        housing: Some(HousingSpec {
            mass_kg: Some(d::HOUSING_MASS_KG),
            natural_hz: Some(d::HOUSING_HZ),
            damping_ratio: Some(d::HOUSING_DAMPING),
        }),
        resonances: Some(vec![ResonanceSpec {
            natural_hz: Some(d::RESONANCE_HZ),
            damping_ratio: Some(d::RESONANCE_DAMPING),
            gain: Some(d::RESONANCE_GAIN),
        }]),
        background: Some(BackgroundSpec {
            noise_rms_m_s2: Some(d::NOISE_RMS_M_S2),
            shaft_harmonics_m_s2: Some(d::SHAFT_HARMONICS_M_S2.to_vec()),
            tones: Some(Vec::new()),
        }),
    }
}

/// One CWRU class at 0 HP: the 6205 with its fitted preload, 500 N, the 0.007 in fault (none for
/// `healthy`), 1 % slip, the sensor of [`cwru_sensor`], `accel_sensor` first among the channels.
fn cwru_preset(name: &'static str, title: &'static str, location: FaultLocation) -> Preset {
    // The catalog's geometry with the preload (a test checks the designation resolves).
    let geometry = catalog::lookup("6205-2RS JEM")
        .map(|e| GeometrySpec { clearance_um: CWRU_CLEARANCE_UM, ..GeometrySpec::from_geometry(&e.geometry) });
    let fault = match location {
        FaultLocation::None => FaultSpec { location: Some(FaultLocation::None), ..FaultSpec::default() },
        FaultLocation::Ball => FaultSpec {
            location: Some(FaultLocation::Ball),
            depth_mm: Some(0.2794),
            size: Some(SizeSpec::Constant { size_mm: 0.1778 }),
            ..FaultSpec::default()
        },
        _ => FaultSpec {
            location: Some(location),
            angle_deg: Some(270.0),
            depth_mm: Some(0.2794),
            size: Some(SizeSpec::Constant { size_mm: 0.1778 }),
            ..FaultSpec::default()
        },
    };
    Preset {
        name,
        title,
        source: CWRU_SOURCE,
        request: SimulationRequest {
            bearing: Some(BearingSpec { designation: Some("6205-2RS JEM".into()), geometry }),
            operating: Some(OperatingSpec {
                shaft_speed_rpm: Some(1797.0),
                radial_load_n: Some(500.0),
                load_angle_deg: Some(270.0),
                speed_profile: None,
            }),
            fault: Some(fault),
            output: Some(OutputSpec {
                sample_rate_hz: Some(12000.0),
                channels: Some(vec![Channel::AccelSensor, Channel::AccelX, Channel::AccelY]),
                slip: Some(0.01),
                ..OutputSpec::default()
            }),
            sensor: Some(cwru_sensor()),
            ..SimulationRequest::default()
        },
    }
}

/// Every preset, in a stable order.
pub fn all() -> Vec<Preset> {
    vec![
        Preset {
            name: "zheng2024-outer-2100",
            title: "Outer-race fault evolving through 0.3 / 0.5 / 0.8 mm, UER204 at 2100 rpm and 12 kN",
            source: PAPER,
            request: paper_case(2100.0, 12000.0, FaultLocation::Outer, [0.3, 0.5, 0.8]),
        },
        Preset {
            name: "zheng2024-outer-2250",
            title: "Outer-race fault evolving through 0.05 / 0.1 / 0.67 mm, UER204 at 2250 rpm and 11 kN \
                    (the paper's \"2500 rpm\" case, whose lines fit 2250 rpm)",
            source: PAPER,
            request: paper_case(2250.0, 11000.0, FaultLocation::Outer, [0.05, 0.1, 0.67]),
        },
        Preset {
            name: "zheng2024-inner-2250",
            title: "Inner-race fault evolving through 0.15 / 0.45 / 0.67 mm, UER204 at 2250 rpm and 11 kN",
            source: PAPER,
            request: paper_case(2250.0, 11000.0, FaultLocation::Inner, [0.15, 0.45, 0.67]),
        },
        Preset {
            name: "zheng2024-inner-2400",
            title: "Inner-race fault evolving through 0.14 / 0.43 / 0.71 mm, UER204 at 2400 rpm and 10 kN",
            source: PAPER,
            request: paper_case(2400.0, 10000.0, FaultLocation::Inner, [0.14, 0.43, 0.71]),
        },
        cwru_preset(
            "cwru-6205-outer-1797",
            "CWRU drive-end SKF 6205-2RS JEM with a 0.007 in (0.178 mm) outer-race fault at 6 o'clock, 1797 rpm, \
             as its housing accelerometer sees it",
            FaultLocation::Outer,
        ),
        cwru_preset(
            "cwru-6205-inner-1797",
            "CWRU drive-end SKF 6205-2RS JEM with a 0.007 in (0.178 mm) inner-race fault, 1797 rpm, as its \
             housing accelerometer sees it",
            FaultLocation::Inner,
        ),
        cwru_preset(
            "cwru-6205-ball-1797",
            "CWRU drive-end SKF 6205-2RS JEM with a 0.007 in (0.178 mm) ball fault, 1797 rpm, as its housing \
             accelerometer sees it",
            FaultLocation::Ball,
        ),
        cwru_preset(
            "cwru-6205-healthy-1797",
            "CWRU drive-end SKF 6205-2RS JEM, healthy, 1797 rpm, as its housing accelerometer sees it",
            FaultLocation::None,
        ),
        Preset {
            name: "uer204-runup-outer",
            title: "UER204 run-up from 1200 to 2400 rpm over 4 s at 12 kN with a 0.3 mm outer-race fault \
                    (MODEL.md §9's check: BPFO sweeps 62-123 Hz, a fixed line at 3.0831 orders)",
            source: "MODEL.md §9 (extension beyond the paper); bearing and load of the paper's first case",
            request: SimulationRequest {
                bearing: Some(BearingSpec { designation: Some("UER204".into()), geometry: None }),
                operating: Some(OperatingSpec {
                    shaft_speed_rpm: None,
                    radial_load_n: Some(12000.0),
                    load_angle_deg: Some(270.0),
                    speed_profile: Some(SpeedProfileSpec::Ramp {
                        from_rpm: 1200.0,
                        to_rpm: 2400.0,
                        start_s: 0.0,
                        end_s: 4.0,
                    }),
                }),
                fault: Some(FaultSpec {
                    location: Some(FaultLocation::Outer),
                    angle_deg: Some(270.0),
                    size: Some(SizeSpec::Constant { size_mm: 0.3 }),
                    ..FaultSpec::default()
                }),
                output: Some(OutputSpec {
                    duration_s: Some(4.0),
                    channels: Some(vec![Channel::AccelY, Channel::ShaftSpeedRpm, Channel::TachV]),
                    ..OutputSpec::default()
                }),
                ..SimulationRequest::default()
            },
        },
        Preset {
            name: "cwru-6205-outer-coastdown",
            title: "CWRU-like drive-end 6205-2RS JEM with the 0.007 in outer-race fault, coasting down from 1797 \
                    to 900 rpm over 4 s",
            source: "CWRU Bearing Data Center geometry and fault (as cwru-6205-outer-1797); the coast-down is \
                     synthetic (MODEL.md §9), 500 N assumed, output at the rig's 12 kHz.",
            request: SimulationRequest {
                bearing: Some(BearingSpec { designation: Some("6205-2RS JEM".into()), geometry: None }),
                operating: Some(OperatingSpec {
                    shaft_speed_rpm: None,
                    radial_load_n: Some(500.0),
                    load_angle_deg: Some(270.0),
                    speed_profile: Some(SpeedProfileSpec::Table {
                        points: vec![[0.0, 1797.0], [1.0, 1500.0], [2.0, 1250.0], [3.0, 1050.0], [4.0, 900.0]],
                    }),
                }),
                fault: Some(FaultSpec {
                    location: Some(FaultLocation::Outer),
                    angle_deg: Some(270.0),
                    depth_mm: Some(0.2794),
                    size: Some(SizeSpec::Constant { size_mm: 0.1778 }),
                    ..FaultSpec::default()
                }),
                output: Some(OutputSpec {
                    duration_s: Some(4.0),
                    sample_rate_hz: Some(12000.0),
                    channels: Some(vec![Channel::AccelY, Channel::ShaftSpeedRpm, Channel::TachV]),
                    ..OutputSpec::default()
                }),
                ..SimulationRequest::default()
            },
        },
    ]
}

/// The preset of that name, if any.
pub fn get(name: &str) -> Option<Preset> {
    all().into_iter().find(|p| p.name == name)
}

/// The names of every preset, for error messages.
pub fn names() -> Vec<&'static str> {
    all().iter().map(|p| p.name).collect()
}

/// The preset's request, if the request names one, overlaid with the request's fields. `bearing`,
/// `fault.size` and `operating.speed_profile` are replaced whole (a designation must not merge with a
/// geometry, nor one size law or profile with another).
pub fn apply_preset(request: &SimulationRequest) -> Result<SimulationRequest, Vec<FieldError>> {
    let Some(name) = &request.preset else { return Ok(request.clone()) };
    let Some(preset) = get(name) else {
        return Err(vec![FieldError::new(
            "/preset".into(),
            format!("unknown preset {}; known: {}", quote(name), names().join(", ")),
        )]);
    };
    let internal =
        |what: &str| vec![FieldError::new(String::new(), format!("internal error merging the preset ({what})"))];
    let mut base = serde_json::to_value(&preset.request).map_err(|_| internal("preset"))?;
    let over = serde_json::to_value(request).map_err(|_| internal("request"))?;
    merge(&mut base, over, "");
    serde_json::from_value(base).map_err(|_| internal("result"))
}

fn merge(base: &mut Value, over: Value, path: &str) {
    const REPLACED_WHOLE: [&str; 3] = ["/bearing", "/fault/size", "/operating/speed_profile"];
    match (base, over) {
        (Value::Object(b), Value::Object(o)) if !REPLACED_WHOLE.contains(&path) => {
            for (k, v) in o {
                let child = format!("{path}/{k}");
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v, &child),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}
