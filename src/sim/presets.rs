//! Named requests: the paper's four cases and a CWRU-like case. A preset is an ordinary partial
//! request; fields the user gives override it.

use super::request::{
    Channel, FaultLocation, FaultSpec, OperatingSpec, OutputSpec, SimulationRequest, SizeSpec, SpeedProfileSpec,
};
use crate::bearing::BearingSpec;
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
        Preset {
            name: "cwru-6205-outer-1797",
            title: "CWRU drive-end SKF 6205-2RS JEM with a 0.007 in (0.178 mm) outer-race fault at 6 o'clock, 1797 rpm",
            source: "CWRU Bearing Data Center (0.007 in EDM fault, 0.011 in deep, 0 HP, 1797 rpm). The rig's radial \
                     load is not published: 500 N is assumed. Output at the rig's 12 kHz.",
            request: SimulationRequest {
                bearing: Some(BearingSpec { designation: Some("6205-2RS JEM".into()), geometry: None }),
                operating: Some(OperatingSpec {
                    shaft_speed_rpm: Some(1797.0),
                    radial_load_n: Some(500.0),
                    load_angle_deg: Some(270.0),
                    speed_profile: None,
                }),
                fault: Some(FaultSpec {
                    location: Some(FaultLocation::Outer),
                    angle_deg: Some(270.0),
                    depth_mm: Some(0.2794),
                    size: Some(SizeSpec::Constant { size_mm: 0.1778 }),
                    ..FaultSpec::default()
                }),
                output: Some(OutputSpec { sample_rate_hz: Some(12000.0), ..OutputSpec::default() }),
                ..SimulationRequest::default()
            },
        },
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
