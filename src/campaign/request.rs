//! The campaign request: a `sweep` over axes of a base simulation request, or the `life` of one
//! bearing run to failure. Unknown fields are refused, like in simulation requests.

use crate::sim::SimulationRequest;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A campaign: many simulations from one request, each an ordinary simulation job (a record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields, try_from = "CampaignWire")]
#[schema(example = json!({
    "kind": "sweep",
    "base": {"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.5}},
    "axes": [{"pointer": "/fault/size/size_mm", "values": [0.1, 0.3]},
             {"pointer": "/operating/shaft_speed_rpm", "range": {"from": 1200, "to": 2400, "count": 3}}],
    "design": {"kind": "grid"},
    "seed": 7
}))]
pub enum CampaignRequest {
    /// A parameter sweep: the base request with the axes' values put in, one record per design point.
    Sweep {
        /// Any simulation request, a preset allowed (default `{}`: the paper's first case); the axes'
        /// pointers point into it once its defaults are filled in (as `GET /v1/simulations/{id}`
        /// shows a request).
        #[serde(default)]
        base: SimulationRequest,
        /// The parameters that vary, 1 to 8.
        #[schema(min_items = 1, max_items = 8)]
        axes: Vec<Axis>,
        /// How the axes' values are combined; default `grid`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        design: Option<Design>,
        /// Seed of the campaign: every record's seed and the random designs derive from it; default 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
    /// One bearing's run to failure: the defect grows by the base request's staged law on the life
    /// axis (hours), and a snapshot is simulated every `interval_s` at the size the law gives then.
    Life {
        /// A simulation request whose fault grows by the `staged` law (a preset allowed); its
        /// output gives every snapshot's channels and sample rate.
        #[serde(default)]
        base: SimulationRequest,
        /// The life's time scale and snapshots.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        life: Option<LifeSpec>,
        /// Seed of the campaign: the growth path and every snapshot's seed derive from it; default 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
}

/// The request as read: one struct, so that an error anywhere in it keeps its JSON Pointer (serde
/// buffers an internally tagged enum's content, and the pointer of an error inside it is lost).
/// `preset` names a campaign preset (`GET /v1/campaign-presets`); the fields given beside it replace
/// the preset's.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignWire {
    preset: Option<String>,
    kind: Option<CampaignKind>,
    base: Option<SimulationRequest>,
    axes: Option<Vec<Axis>>,
    design: Option<Design>,
    life: Option<LifeSpec>,
    seed: Option<u64>,
}

/// The two kinds of campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum CampaignKind {
    Sweep,
    Life,
}

impl TryFrom<CampaignWire> for CampaignRequest {
    type Error = String;

    fn try_from(mut w: CampaignWire) -> Result<Self, String> {
        if let Some(name) = &w.preset {
            let preset = super::presets::get(name).ok_or_else(|| {
                format!("unknown campaign preset {name:?}; known: {}", super::presets::names().join(", "))
            })?;
            let (kind, base, axes, design, life, seed) = match preset.request {
                Self::Sweep { base, axes, design, seed } => (CampaignKind::Sweep, base, Some(axes), design, None, seed),
                Self::Life { base, life, seed } => (CampaignKind::Life, base, None, None, life, seed),
            };
            if w.kind.is_some_and(|k| k != kind) {
                return Err(format!("preset {name:?} is a campaign of the other kind; leave `kind` out"));
            }
            w.kind = Some(kind);
            w.base = w.base.or(Some(base));
            w.axes = w.axes.or(axes);
            w.design = w.design.or(design);
            w.life = w.life.or(life);
            w.seed = w.seed.or(seed);
        }
        let base = w.base.unwrap_or_default();
        match w.kind.ok_or("a campaign needs `kind` (sweep or life) or a `preset`")? {
            CampaignKind::Sweep => {
                if w.life.is_some() {
                    return Err("`life` belongs to a campaign of kind life; a sweep varies `axes`".into());
                }
                let axes = w.axes.ok_or("a sweep needs `axes`: the parameters it varies")?;
                Ok(Self::Sweep { base, axes, design: w.design, seed: w.seed })
            }
            CampaignKind::Life => {
                if w.axes.is_some() || w.design.is_some() {
                    return Err("`axes` and `design` belong to a sweep; a life's snapshots follow `life`".into());
                }
                Ok(Self::Life { base, life: w.life, seed: w.seed })
            }
        }
    }
}

/// One varying parameter: a JSON Pointer into the base request and its values, listed or as a range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Where the value goes, e.g. `/operating/shaft_speed_rpm` (RFC 6901). `/seed` sets the records'
    /// seeds instead of deriving them.
    #[schema(example = "/operating/shaft_speed_rpm")]
    pub pointer: String,
    /// The values (any JSON: numbers, strings, whole objects such as a `/fault`); 1 to 1000.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_items = 1, max_items = 1000)]
    pub values: Option<Vec<serde_json::Value>>,
    /// Numbers from `from` to `to` (give this or `values`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<AxisRange>,
}

/// An interval of numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AxisRange {
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Points from `from` to `to` inclusive (2 to 1000; 1 gives `from`): the grid's levels, or the
    /// levels random designs pick from. Without it a random design draws from the whole interval
    /// (a grid needs it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 1000)]
    pub count: Option<u32>,
    /// `linear` (default) or `log` (evenly spaced logarithms; `from` and `to` positive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Scale>,
}

/// How a range is spaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Evenly spaced values.
    Linear,
    /// Evenly spaced logarithms.
    Log,
}

/// How the axes' values are combined into records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Design {
    /// Every combination (the product of the axes), the last axis varying fastest.
    Grid,
    /// `count` points, each axis drawn independently and uniformly.
    Random {
        /// Records (1 to the campaign limit).
        #[schema(minimum = 1)]
        count: u32,
        /// Seed of the draw; default the campaign's seed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
    /// `count` points, each axis split into `count` equal strata with one point in each, the strata
    /// paired across axes at random (McKay, Beckman & Conover 1979).
    LatinHypercube {
        /// Records (1 to the campaign limit).
        #[schema(minimum = 1)]
        count: u32,
        /// Seed of the draw; default the campaign's seed.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
}

/// The time scale of a life and its snapshots.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LifeSpec {
    /// Length of each snapshot (s); default 1.28 (XJTU-SY records 1.28 s every minute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = 1.28)]
    pub snapshot_s: Option<f64>,
    /// Life time between snapshots (s); default 60.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = 60.0)]
    pub interval_s: Option<f64>,
    /// Durations of the three stages on the life axis [T1, T2, T3] (h); default [2, 1.5, 0.5].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = json!([2.0, 1.5, 0.5]))]
    pub stage_hours: Option<[f64; 3]>,
    /// The life ends here at the latest (h); default 1.5 x the stages' sum.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = 6.0)]
    pub max_duration_h: Option<f64>,
    /// Defect length at which the bearing counts as failed (mm); default the end of the accelerated
    /// stage (the law's third boundary).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_mm: Option<f64>,
}
