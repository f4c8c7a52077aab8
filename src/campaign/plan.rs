//! From a campaign request to its records: the base request normalised, the design's points put in
//! (or the life's snapshots), every record normalised as a simulation of its own (so a campaign is
//! accepted only when every record would be), and the campaign's limits checked on the whole.

use super::design::{self, Levels};
use super::life::{self, Schedule};
use super::pointer;
use super::request::{Axis, CampaignRequest, Design, LifeSpec, Scale};
use crate::model::evolution::StagedParams;
use crate::model::random::SplitMix64;
use crate::sim::config::SizeConfig;
use crate::sim::{Limits, Simulation, SimulationRequest, SizeSpec, normalize};
use crate::validation::{FieldError, Limit, number};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Most axes of a sweep.
pub const MAX_AXES: usize = 8;
/// Most values (or range points) of one axis.
pub const MAX_AXIS_VALUES: usize = 1000;
/// Failing records reported at most (the campaign is refused at the first few).
const MAX_REPORTED_RECORDS: usize = 10;
/// Default length of a life's snapshot (s): XJTU-SY's 1.28 s.
pub const DEFAULT_SNAPSHOT_S: f64 = 1.28;
/// Default life time between snapshots (s): XJTU-SY's one minute.
pub const DEFAULT_INTERVAL_S: f64 = 60.0;
/// Default stage durations of a life (h).
pub const DEFAULT_STAGE_HOURS: [f64; 3] = [2.0, 1.5, 0.5];
/// Default longest life, as a multiple of the stages' sum (room for a slow path).
pub const DEFAULT_MAX_LIFE_FACTOR: f64 = 1.5;

/// What a campaign may ask for at most (the service loads them from `[limits]`).
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignLimits {
    /// Records per campaign (`limits.max_campaign_records`).
    pub max_records: u32,
    /// Internal solver steps of all records together (`limits.max_campaign_steps`).
    pub max_total_steps: u64,
    /// What each record may ask for, as a simulation.
    pub simulation: Limits,
}

/// The campaign as stored beside its records: the request with its defaults filled in, the columns
/// its records vary in, and what each record stands for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignDocument {
    /// The request, with the design, seed and life defaults filled in.
    pub request: CampaignRequest,
    /// The pointers whose values the records vary in (a life's: `/fault/size/size_mm`).
    pub axes: Vec<String>,
    /// Record by record, in index order.
    pub records: Vec<RecordEntry>,
    /// A life: when the defect reached the failure size (h); `None` when censored or for a sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_h: Option<f64>,
    /// A life: the failure size (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_mm: Option<f64>,
    /// Internal solver steps of all records.
    pub internal_steps: u64,
    /// Output samples per channel of all records.
    pub output_samples: u64,
}

/// What one record stands for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordEntry {
    /// Its values of the campaign's axes, in axis order.
    pub values: Vec<Value>,
    /// Its seed.
    pub seed: u64,
    /// A life's snapshot: its life time (h).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_h: Option<f64>,
    /// A life's snapshot: life left until the failure size (h); `None` when the life is censored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rul_h: Option<f64>,
}

/// A campaign ready to store: its document and its records' simulations, in index order.
#[derive(Debug, Clone)]
pub struct CampaignPlan {
    /// What is stored as the campaign.
    pub document: CampaignDocument,
    /// One normalised simulation per record.
    pub records: Vec<Simulation>,
}

/// Why a campaign was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanError {
    /// Fields of the campaign request are invalid (pointers into the campaign request).
    Invalid(Vec<FieldError>),
    /// The base request, or records made from it, do not normalise: `errors` point into the campaign
    /// request and name each record's axis values; `causes` are the first failing simulation's own
    /// errors (pointers into a simulation request), from which a caller can tell a limit.
    Simulations {
        /// What to report.
        errors: Vec<FieldError>,
        /// The first failing simulation's errors as `normalize` gave them.
        causes: Vec<FieldError>,
    },
    /// The campaign as a whole exceeds a limit.
    OverLimit {
        /// What is over, pointing into the campaign request.
        errors: Vec<FieldError>,
        /// The limit (its config key and value).
        limit: Limit,
    },
}

/// A record's seed: its own, from the campaign's seed and its index (53 bits, so that JSON readers
/// with doubles read it exactly).
pub fn record_seed(campaign_seed: u64, index: u64) -> u64 {
    let mut mix = SplitMix64::new(campaign_seed ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    mix.next_u64() >> 11
}

/// The seed of a life's growth path (apart from every snapshot's).
fn growth_seed(campaign_seed: u64) -> u64 {
    record_seed(campaign_seed, u64::from(u32::MAX) + 1)
}

fn invalid(pointer: impl Into<String>, message: impl Into<String>) -> PlanError {
    PlanError::Invalid(vec![FieldError::new(pointer.into(), message.into())])
}

fn prefixed(prefix: &str, errors: &[FieldError], what: &str) -> Vec<FieldError> {
    errors
        .iter()
        .map(|e| {
            FieldError::new(
                format!("{prefix}{}", e.pointer),
                if what.is_empty() { e.message.clone() } else { format!("{what}: {}", e.message) },
            )
        })
        .collect()
}

/// Checks the whole campaign and makes its records.
pub fn plan(request: &CampaignRequest, limits: &CampaignLimits) -> Result<CampaignPlan, PlanError> {
    match request {
        CampaignRequest::Sweep { base, axes, design, seed } => {
            sweep(base, axes, design.clone().unwrap_or(Design::Grid), seed.unwrap_or(0), limits)
        }
        CampaignRequest::Life { base, life, seed } => {
            life_campaign(base, life.clone().unwrap_or_default(), seed.unwrap_or(0), limits)
        }
    }
}

/// The base request normalised, as JSON the axes point into.
fn normalized_base(base: &SimulationRequest, limits: &Limits) -> Result<(Simulation, Value), PlanError> {
    let simulation = normalize(base, limits)
        .map_err(|causes| PlanError::Simulations { errors: prefixed("/base", &causes, ""), causes: causes.clone() })?;
    let mut json = serde_json::to_value(&simulation.request)
        .map_err(|e| invalid("/base", format!("the normalised base does not serialise: {e}")))?;
    // The normalised request holds every field already: applying its preset again would bring back
    // what an axis took out (a ball defect's angle). The campaign's own request keeps the name.
    if let Some(fields) = json.as_object_mut() {
        fields.remove("preset");
    }
    Ok((simulation, json))
}

/// An axis's levels, checked.
fn levels(i: usize, axis: &Axis, base: &Value) -> Result<Levels, Vec<FieldError>> {
    let at = |field: &str| format!("/axes/{i}/{field}");
    let mut errors = Vec::new();
    let mut refuse = |pointer: String, message: String| errors.push(FieldError::new(pointer, message));
    if axis.pointer == "/preset" {
        refuse(at("pointer"), "a preset is applied once, to the base; vary its fields instead".into());
    } else if let Err(message) = pointer::set(&mut base.clone(), &axis.pointer, Value::Null) {
        refuse(at("pointer"), message);
    }
    let levels = match (&axis.values, &axis.range) {
        (Some(values), None) => {
            if values.is_empty() || values.len() > MAX_AXIS_VALUES {
                refuse(at("values"), format!("an axis has 1 to {MAX_AXIS_VALUES} values; got {}", values.len()));
            }
            Levels::Listed(values.clone())
        }
        (None, Some(range)) => {
            let log = range.scale == Some(Scale::Log);
            if !(range.from.is_finite() && range.to.is_finite()) {
                refuse(at("range"), "from and to must be finite numbers".into());
            } else if log && !(range.from > 0.0 && range.to > 0.0) {
                refuse(
                    at("range/scale"),
                    format!("a log range needs positive ends; got {} to {}", number(range.from), number(range.to)),
                );
            }
            match range.count {
                Some(count) if count == 0 || count as usize > MAX_AXIS_VALUES => {
                    refuse(at("range/count"), format!("count must be 1 to {MAX_AXIS_VALUES}; got {count}"));
                    Levels::Listed(Vec::new())
                }
                Some(count) => Levels::Listed(
                    design::range_points(range.from, range.to, count, log).into_iter().map(Value::from).collect(),
                ),
                None => Levels::Interval { from: range.from, to: range.to, log },
            }
        }
        (Some(_), Some(_)) => {
            refuse(at("range"), "give values or a range, not both".into());
            Levels::Listed(Vec::new())
        }
        (None, None) => {
            refuse(format!("/axes/{i}"), "an axis needs values or a range".into());
            Levels::Listed(Vec::new())
        }
    };
    if errors.is_empty() { Ok(levels) } else { Err(errors) }
}

/// Puts an axis value into a record's request. `/fault/size/size_mm` exists only in the constant law,
/// so it holds the defect at that length whatever law the base had; a ball defect has no fixed
/// angle, so `/fault/location` = `ball` drops the base's `angle_deg`.
fn put(doc: &mut Value, axis_pointer: &str, value: Value) -> Result<(), String> {
    if axis_pointer == "/fault/location"
        && value == "ball"
        && let Some(fault) = doc.get_mut("fault").and_then(Value::as_object_mut)
    {
        fault.remove("angle_deg");
    }
    if axis_pointer == "/fault/size/size_mm"
        && let Some(size) = doc.pointer_mut("/fault/size")
        && size.get("law").and_then(Value::as_str) != Some("constant")
    {
        *size = serde_json::json!({"law": "constant", "size_mm": value});
        return Ok(());
    }
    pointer::set(doc, axis_pointer, value)
}

/// What the values of a record are, for a message: `/a = 1, /b = "x"`.
fn describe(axes: &[String], values: &[Value]) -> String {
    axes.iter().zip(values).map(|(p, v)| format!("{p} = {v}")).collect::<Vec<_>>().join(", ")
}

/// Normalises every record's request; refuses the campaign at the first few that fail, naming them.
fn normalize_records(
    requests: Vec<(Result<SimulationRequest, String>, String)>,
    limits: &CampaignLimits,
) -> Result<Vec<Simulation>, PlanError> {
    let mut simulations = Vec::with_capacity(requests.len());
    let mut errors = Vec::new();
    let mut causes = Vec::new();
    let mut failing = 0;
    for (index, (request, what)) in requests.into_iter().enumerate() {
        let what = format!("record {index} ({what})");
        match request.map(|r| normalize(&r, &limits.simulation)) {
            Ok(Ok(simulation)) => simulations.push(simulation),
            Ok(Err(record_errors)) => {
                errors.extend(prefixed("/base", &record_errors, &what));
                if causes.is_empty() {
                    causes = record_errors;
                }
                failing += 1;
            }
            Err(message) => {
                errors.push(FieldError::new("/axes".into(), format!("{what}: {message}")));
                failing += 1;
            }
        }
        if failing >= MAX_REPORTED_RECORDS {
            break;
        }
    }
    if errors.is_empty() { Ok(simulations) } else { Err(PlanError::Simulations { errors, causes }) }
}

fn over_records(pointer: &str, records: u64, limits: &CampaignLimits) -> PlanError {
    PlanError::OverLimit {
        errors: vec![FieldError::over(
            pointer.into(),
            format!(
                "the campaign would have {records} records, over limits.max_campaign_records = {}",
                limits.max_records
            ),
            Limit::MaxCampaignRecords(limits.max_records),
        )],
        limit: Limit::MaxCampaignRecords(limits.max_records),
    }
}

/// The document and records, once the total work is within the limit.
fn finish(
    request: CampaignRequest,
    axes: Vec<String>,
    entries: Vec<RecordEntry>,
    records: Vec<Simulation>,
    life: Option<(Option<f64>, f64)>,
    limits: &CampaignLimits,
) -> Result<CampaignPlan, PlanError> {
    let internal_steps = records.iter().fold(0u64, |n, s| n.saturating_add(s.config.timing.internal_steps));
    let output_samples = records.iter().fold(0u64, |n, s| n.saturating_add(s.config.timing.output_samples));
    if internal_steps > limits.max_total_steps {
        return Err(PlanError::OverLimit {
            errors: vec![FieldError::over(
                if life.is_some() { "/life".into() } else { "/axes".into() },
                format!(
                    "the campaign's {} records need {internal_steps} solver steps in all, over \
                     limits.max_campaign_steps = {} (fewer records, shorter or slower-sampled signals)",
                    records.len(),
                    limits.max_total_steps
                ),
                Limit::MaxCampaignSteps(limits.max_total_steps),
            )],
            limit: Limit::MaxCampaignSteps(limits.max_total_steps),
        });
    }
    let (failure_h, failure_mm) = match life {
        Some((h, mm)) => (h, Some(mm)),
        None => (None, None),
    };
    let document =
        CampaignDocument { request, axes, records: entries, failure_h, failure_mm, internal_steps, output_samples };
    Ok(CampaignPlan { document, records })
}

fn sweep(
    base: &SimulationRequest,
    axes: &[Axis],
    design: Design,
    seed: u64,
    limits: &CampaignLimits,
) -> Result<CampaignPlan, PlanError> {
    if axes.is_empty() || axes.len() > MAX_AXES {
        return Err(invalid("/axes", format!("a sweep has 1 to {MAX_AXES} axes; got {}", axes.len())));
    }
    let (_, base_json) = normalized_base(base, &limits.simulation)?;
    let mut errors = Vec::new();
    let mut all_levels = Vec::new();
    for (i, axis) in axes.iter().enumerate() {
        if axes[..i].iter().any(|a| a.pointer == axis.pointer) {
            errors.push(FieldError::new(
                format!("/axes/{i}/pointer"),
                format!("{} is varied by an earlier axis already", axis.pointer),
            ));
        }
        match levels(i, axis, &base_json) {
            Ok(l) => all_levels.push(l),
            Err(e) => errors.extend(e),
        }
    }
    if !errors.is_empty() {
        return Err(PlanError::Invalid(errors));
    }
    let max = limits.max_records;
    let points = match &design {
        Design::Grid => {
            let Some(size) = design::grid_size(&all_levels) else {
                let i = all_levels.iter().position(|l| matches!(l, Levels::Interval { .. })).unwrap_or(0);
                return Err(invalid(
                    format!("/axes/{i}/range/count"),
                    "a grid needs each range's count (the random designs can draw from the whole interval)",
                ));
            };
            if size > u64::from(max) {
                return Err(over_records("/axes", size, limits));
            }
            let listed: Vec<Vec<Value>> = all_levels
                .into_iter()
                .map(|l| match l {
                    Levels::Listed(v) => v,
                    Levels::Interval { .. } => Vec::new(),
                })
                .collect();
            design::grid(&listed)
        }
        Design::Random { count, seed: draw } | Design::LatinHypercube { count, seed: draw } => {
            if *count == 0 {
                return Err(invalid("/design/count", "count must be at least 1"));
            }
            if *count > max {
                return Err(over_records("/design/count", u64::from(*count), limits));
            }
            let draw = draw.unwrap_or(seed);
            if matches!(design, Design::Random { .. }) {
                design::random(&all_levels, *count, draw)
            } else {
                design::latin_hypercube(&all_levels, *count, draw)
            }
        }
    };
    let pointers: Vec<String> = axes.iter().map(|a| a.pointer.clone()).collect();
    let seeds_given = pointers.iter().any(|p| p == "/seed");
    let mut entries = Vec::with_capacity(points.len());
    let mut requests = Vec::with_capacity(points.len());
    for (index, values) in points.into_iter().enumerate() {
        let mut doc = base_json.clone();
        let mut put_all = || -> Result<SimulationRequest, String> {
            if !seeds_given {
                doc["seed"] = Value::from(record_seed(seed, index as u64));
            }
            for (p, v) in pointers.iter().zip(&values) {
                put(&mut doc, p, v.clone())?;
            }
            serde_json::from_value(doc.clone()).map_err(|e| format!("the request does not read: {e}"))
        };
        let request = put_all();
        let record_seed = doc.get("seed").and_then(Value::as_u64).unwrap_or(0);
        requests.push((request, describe(&pointers, &values)));
        entries.push(RecordEntry { values, seed: record_seed, time_h: None, rul_h: None });
    }
    let records = normalize_records(requests, limits)?;
    let request =
        CampaignRequest::Sweep { base: base.clone(), axes: axes.to_vec(), design: Some(design), seed: Some(seed) };
    finish(request, pointers, entries, records, None, limits)
}

fn positive(value: f64) -> bool {
    value.is_finite() && value > 0.0
}

fn life_campaign(
    base: &SimulationRequest,
    spec: LifeSpec,
    seed: u64,
    limits: &CampaignLimits,
) -> Result<CampaignPlan, PlanError> {
    let mut errors = Vec::new();
    let mut refuse = |pointer: &str, message: String| errors.push(FieldError::new(pointer.into(), message));
    if base.output.as_ref().is_some_and(|o| o.duration_s.is_some()) {
        refuse(
            "/base/output/duration_s",
            "a life's snapshots last life.snapshot_s; leave the base's duration out".into(),
        );
    }
    if let Some(SizeSpec::Staged { stage_durations_s: Some(_), .. }) = base.fault.as_ref().and_then(|f| f.size.as_ref())
    {
        refuse(
            "/base/fault/size/stage_durations_s",
            "a life's stage durations are life.stage_hours; leave them out of the base".into(),
        );
    }
    let snapshot_s = spec.snapshot_s.unwrap_or(DEFAULT_SNAPSHOT_S);
    let interval_s = spec.interval_s.unwrap_or(DEFAULT_INTERVAL_S);
    let stage_hours = spec.stage_hours.unwrap_or(DEFAULT_STAGE_HOURS);
    let max_h = spec.max_duration_h.unwrap_or(DEFAULT_MAX_LIFE_FACTOR * stage_hours.iter().sum::<f64>());
    if !positive(snapshot_s) {
        refuse("/life/snapshot_s", format!("must be a positive number of seconds; got {}", number(snapshot_s)));
    }
    if !positive(interval_s) {
        refuse("/life/interval_s", format!("must be a positive number of seconds; got {}", number(interval_s)));
    }
    if !stage_hours.iter().all(|&h| positive(h)) {
        refuse("/life/stage_hours", "every stage lasts a positive number of hours".into());
    }
    if !positive(max_h) {
        refuse("/life/max_duration_h", format!("must be a positive number of hours; got {}", number(max_h)));
    }
    if !errors.is_empty() {
        return Err(PlanError::Invalid(errors));
    }
    let mut with_duration = base.clone();
    with_duration.output.get_or_insert_with(Default::default).duration_s = Some(snapshot_s);
    let (simulation, base_json) = normalized_base(&with_duration, &limits.simulation)?;
    let law = simulation.config.fault.as_ref().map(|f| f.size);
    let Some(SizeConfig::Staged { stages_m, exponent, cv, initial_m, .. }) = law else {
        return Err(invalid(
            "/base/fault/size",
            "a life grows its defect by the staged law: give the base a fault with \"size\": {\"law\": \"staged\", ...} \
             (the zheng2024 presets have one)",
        ));
    };
    let snapshots = (max_h * 3600.0 / interval_s).floor() + 1.0;
    if snapshots > f64::from(limits.max_records) {
        return Err(over_records("/life/interval_s", snapshots as u64, limits));
    }
    let failure_mm = spec.failure_mm.unwrap_or(stages_m[2] * 1e3);
    if !(failure_mm > initial_m * 1e3 && failure_mm <= stages_m[2] * 1e3 * (1.0 + 1e-12)) {
        return Err(invalid(
            "/life/failure_mm",
            format!(
                "the failure size must lie above the initial {} mm and at most the law's end {} mm; got {}",
                number(initial_m * 1e3),
                number(stages_m[2] * 1e3),
                number(failure_mm)
            ),
        ));
    }
    let mut params =
        StagedParams::new(stages_m[0], stages_m[1], stages_m[2], stage_hours.map(|h| h * 3600.0), growth_seed(seed));
    params.exponent = exponent;
    params.cv = cv;
    params.initial_m = initial_m;
    let Schedule { snapshots, failure_h } =
        life::schedule(params, interval_s, max_h * 3600.0, failure_mm * 1e-3, snapshots as usize)
            .map_err(|e| invalid("/life", e.to_string()))?;
    let axis = "/fault/size/size_mm".to_string();
    let mut entries = Vec::with_capacity(snapshots.len());
    let mut requests = Vec::with_capacity(snapshots.len());
    for (index, snapshot) in snapshots.iter().enumerate() {
        let record_seed = record_seed(seed, index as u64);
        let size = Value::from(snapshot.size_mm);
        let mut doc = base_json.clone();
        doc["seed"] = Value::from(record_seed);
        let request = put(&mut doc, &axis, size.clone())
            .and_then(|()| serde_json::from_value(doc).map_err(|e| format!("the request does not read: {e}")));
        requests.push((request, format!("{axis} = {size} at {} h", number(snapshot.time_h))));
        entries.push(RecordEntry {
            values: vec![size],
            seed: record_seed,
            time_h: Some(snapshot.time_h),
            rul_h: failure_h.map(|f| (f - snapshot.time_h).max(0.0)),
        });
    }
    let records = normalize_records(requests, limits)?;
    let life = LifeSpec {
        snapshot_s: Some(snapshot_s),
        interval_s: Some(interval_s),
        stage_hours: Some(stage_hours),
        max_duration_h: Some(max_h),
        failure_mm: Some(failure_mm),
    };
    let request = CampaignRequest::Life { base: base.clone(), life: Some(life), seed: Some(seed) };
    finish(request, vec![axis], entries, records, Some((failure_h, failure_mm)), limits)
}
