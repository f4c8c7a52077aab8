//! Named campaigns: a CWRU-like classification sweep and an XJTU-SY-like run to failure. A preset
//! is an ordinary campaign request; the fields a request gives beside `preset` replace the preset's.

use super::request::CampaignRequest;
use serde::Serialize;
use utoipa::ToSchema;

/// A named campaign with a description and the source of its figures.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CampaignPreset {
    /// The name to put in `preset`.
    pub name: &'static str,
    /// One line on what it makes.
    pub title: &'static str,
    /// Where its figures come from, and what was assumed.
    pub source: &'static str,
    /// The campaign request the preset stands for.
    pub request: CampaignRequest,
}

fn request(json: serde_json::Value) -> CampaignRequest {
    // The presets are written here and checked by a test; a typo is a bug caught there.
    serde_json::from_value(json).unwrap_or_else(|e| panic!("a campaign preset does not read: {e}"))
}

/// Every campaign preset, in a stable order.
pub fn all() -> Vec<CampaignPreset> {
    vec![
        CampaignPreset {
            name: "cwru-6205-classification",
            title: "A CWRU-like classification set: 6205-2RS JEM, none/outer/inner/ball x 0.18/0.36/0.53 mm x \
                    1797/1772/1750/1730 rpm x 3 seeds (144 records of 1 s at 12 kHz: the ring's accel_y and the \
                    housing accelerometer's accel_sensor)",
            source: "CWRU Bearing Data Center: SKF 6205-2RS JEM, EDM faults of 0.007/0.014/0.021 in, motor loads 0-3 HP \
                     at 1797/1772/1750/1730 rpm, 12 kHz. The radial load is not published (500 N assumed; the preload and \
                     the measurement path of the cwru-6205-outer-1797 preset, MODEL.md §10); the motor load changes only the speed here. Records of `none` \
                     repeat the healthy bearing for each size (more healthy examples, as in the CWRU normal baseline).",
            request: request(serde_json::json!({
                "kind": "sweep",
                "base": {"preset": "cwru-6205-outer-1797",
                         "output": {"duration_s": 1.0, "channels": ["accel_y", "accel_sensor"]}},
                "axes": [
                    {"pointer": "/fault/location", "values": ["none", "outer", "inner", "ball"]},
                    {"pointer": "/fault/size/size_mm", "values": [0.1778, 0.3556, 0.5334]},
                    {"pointer": "/operating/shaft_speed_rpm", "values": [1797, 1772, 1750, 1730]},
                    {"pointer": "/seed", "values": [1, 2, 3]}
                ],
                "design": {"kind": "grid"},
                "seed": 0
            })),
        },
        CampaignPreset {
            name: "xjtu-sy-uer204-life",
            title: "An XJTU-SY-like run to failure: UER204 at 2100 rpm and 12 kN, an outer-race defect through \
                    0.3 / 0.5 / 0.8 mm over [2, 1.5, 0.5] h, 1.28 s at 25.6 kHz every minute with 5 m/s^2 of noise",
            source: "Operating condition 1 of XJTU-SY (Wang et al. 2020: 35 Hz, 12 kN, 25.6 kHz, 1.28 s every \
                     minute); stage boundaries of Zheng, Xiang & Luo (2024). The stage durations are chosen here \
                     (a few hours, like the condition's shortest lives), not taken from the dataset, and so is the \
                     5 m/s^2 RMS of white measurement noise on both axes (without noise a simulation is strictly \
                     periodic and the diagnosis names the fault from the first micrometre).",
            request: request(serde_json::json!({
                "kind": "life",
                "base": {"preset": "zheng2024-outer-2100",
                         "output": {"channels": ["accel_x", "accel_y"], "noise_rms_m_s2": 5.0}},
                "life": {"snapshot_s": 1.28, "interval_s": 60, "stage_hours": [2, 1.5, 0.5], "max_duration_h": 6},
                "seed": 1
            })),
        },
    ]
}

/// The preset of this name.
pub fn get(name: &str) -> Option<CampaignPreset> {
    all().into_iter().find(|p| p.name == name)
}

/// The presets' names, for an error message.
pub fn names() -> Vec<&'static str> {
    all().iter().map(|p| p.name).collect()
}
