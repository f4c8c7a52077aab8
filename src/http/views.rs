//! Response bodies: what the API shows of jobs, bearings and presets.

use super::spectrum_params::BandOrigin;
use crate::bearing::{CatalogEntry, ElementKind, FaultFrequencies, GeometrySpec, JobFaultFrequencies};
use crate::jobs::simulation::ChannelSummary;
use crate::problem::Problem;
use crate::signal::Analysis;
use crate::sim::{Plan, SimulationRequest};
use crate::store::{AttemptRecord, JobId, JobRecord, JobStatus, SolverTotals};
use chrono::{DateTime, Utc};
use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

/// Links to a simulation's resources.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SimulationLinks {
    /// This status document.
    #[serde(rename = "self")]
    pub self_: String,
    /// The signal (`?format=ndjson|csv|json|wav`).
    pub series: String,
    /// Server-Sent Events of progress and chunks.
    pub events: String,
    /// Envelope or FFT spectrum with fault markers and a diagnosis.
    pub spectrum: String,
    /// Pictures (SVG): `?kind=envelope|spectrum|waveform|fault_size`.
    pub plot: String,
}

impl SimulationLinks {
    /// The links of job `id`.
    pub fn of(id: JobId) -> Self {
        let base = format!("/v1/simulations/{id}");
        Self {
            series: format!("{base}/series"),
            events: format!("{base}/events"),
            spectrum: format!("{base}/spectrum"),
            plot: format!("{base}/plot"),
            self_: base,
        }
    }
}

/// The solver's work on a job: final once the job ended (zero while it waits; a cancelled job
/// counts the steps it took, a failed one nothing).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SolverReport {
    /// Internal time steps taken (settling and the anti-alias filter's flush included).
    pub steps: u64,
    /// Newton iterations over all steps.
    pub newton_iterations: u64,
    /// Newton iterations per step on average (about 2 is normal).
    pub mean_iterations_per_step: f64,
    /// The most Newton iterations one step needed.
    pub max_iterations_per_step: u32,
}

impl SolverReport {
    /// The view of a job's solver totals.
    pub fn of(totals: &SolverTotals) -> Self {
        Self {
            steps: totals.steps,
            newton_iterations: totals.newton_iterations,
            mean_iterations_per_step: if totals.steps == 0 {
                0.0
            } else {
                totals.newton_iterations as f64 / totals.steps as f64
            },
            max_iterations_per_step: totals.max_iterations_per_step,
        }
    }
}

/// A simulation job: its status, progress, timestamps, the request as normalized, what it runs, and its outcome.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SimulationStatus {
    /// Job id (UUID v7: sorts by creation time).
    pub id: Uuid,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub status: JobStatus,
    /// Simulated fraction of the run (internal steps done over planned), 0..1.
    #[schema(example = 0.42)]
    pub progress: f64,
    /// Estimated seconds until the job finishes, while it runs.
    pub eta_s: Option<f64>,
    /// A DELETE asked the running job to stop.
    pub cancel_requested: bool,
    /// When the job was accepted.
    pub created_at: DateTime<Utc>,
    /// When a worker started it.
    pub started_at: Option<DateTime<Utc>>,
    /// When it ended.
    pub finished_at: Option<DateTime<Utc>>,
    /// Attempts begun: 0 while first queued, 1 for a job that ran once; more when it was rescued after
    /// its instance was lost, or given back at a shutdown or when the store could not be reached (it
    /// then ran again from its start).
    #[schema(example = 1)]
    pub attempt: u32,
    /// The earlier attempts that did not finish the job, and why each ended (empty unless rescued).
    pub previous_attempts: Vec<AttemptRecord>,
    /// The request with the preset applied and every default filled in: what actually runs.
    #[schema(value_type = SimulationRequest)]
    pub request: serde_json::Value,
    /// The bearing's characteristic frequencies: numbers at the request's constant shaft speed,
    /// `{min, max}` ranges over the output when `operating.speed_profile` varies it.
    #[schema(value_type = JobFaultFrequencies)]
    pub fault_frequencies: serde_json::Value,
    /// What the run does, from the model's static state: the internal step actually used, step and
    /// sample counts, the ball and ring modes, the envelope band, the impact model.
    #[schema(value_type = Plan)]
    pub plan: serde_json::Value,
    /// The solver's work: steps and Newton iterations.
    pub solver: SolverReport,
    /// Per-channel statistics once succeeded (rms, peak, kurtosis, crest factor, ...), keyed by channel.
    #[schema(value_type = Option<HashMap<String, ChannelSummary>>)]
    pub summary: Option<serde_json::Value>,
    /// Why the job failed: a problem document with the solver's numbers.
    pub error: Option<Problem>,
    /// The campaign this simulation is a record of, if any.
    pub campaign: Option<CampaignRef>,
    /// Related resources.
    pub links: SimulationLinks,
}

/// A record's place in its campaign.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CampaignRef {
    /// The campaign's id.
    pub id: Uuid,
    /// The record's index in it (0-based; its row in the manifest).
    pub index: u32,
    /// The campaign's status URL.
    pub href: String,
}

impl SimulationStatus {
    /// The view of a stored record.
    pub fn of(record: &JobRecord) -> Self {
        Self {
            id: record.id,
            status: record.status,
            progress: record.progress,
            eta_s: record.eta_s,
            cancel_requested: record.cancel_requested,
            created_at: record.created_at,
            started_at: record.started_at,
            finished_at: record.finished_at,
            attempt: record.attempt,
            previous_attempts: record.previous_attempts.clone(),
            request: record.request.clone(),
            fault_frequencies: record.fault_frequencies.clone(),
            plan: record.run.clone(),
            solver: SolverReport::of(&record.solver),
            summary: record.summary.clone(),
            error: record.error.as_ref().map(Problem::from_failure),
            campaign: record.campaign.as_ref().map(|c| CampaignRef {
                id: c.id,
                index: c.index,
                href: format!("/v1/campaigns/{}", c.id),
            }),
            links: SimulationLinks::of(record.id),
        }
    }
}

/// The spectrum of a simulation's channel: the analysis of `POST /v1/analyses`, with which channel
/// was analysed and where its envelope band came from.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SimulationSpectrum {
    /// The simulation analysed.
    pub simulation_id: Uuid,
    /// The channel analysed.
    pub channel: String,
    /// Where `envelope_band` came from: the query, the job's `plan.envelope_band_hz`, or the kurtogram.
    pub band_origin: BandOrigin,
    /// Indicators, the spectrum asked for, fault markers, strongest lines and the diagnosis.
    #[serde(flatten)]
    pub analysis: Analysis,
}

/// One page of simulations, newest first.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SimulationList {
    /// The simulations on this page.
    pub items: Vec<SimulationStatus>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    pub next_cursor: Option<Uuid>,
}

/// A catalog bearing with the source of its figures.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(example = json!({
    "designation": "UER204", "manufacturer": "LDK", "aliases": ["XJTU-SY"],
    "kind": "ball", "simulatable": true,
    "geometry": {"kind": "ball", "balls": 8, "ball_diameter_mm": 7.92, "pitch_diameter_mm": 34.55,
                 "contact_angle_deg": 0.0, "inner_groove_conformity": 0.52, "outer_groove_conformity": 0.52,
                 "clearance_um": 1.0},
    "used_by": "XJTU-SY run-to-failure dataset", "source": "Wang et al. (2020)", "notes": ""
}))]
pub struct BearingView {
    /// Canonical designation.
    pub designation: String,
    /// Manufacturer.
    pub manufacturer: String,
    /// Other names it is found by.
    pub aliases: Vec<String>,
    /// `ball` or `roller`.
    pub kind: ElementKind,
    /// Whether the model can simulate it (ball bearings only).
    pub simulatable: bool,
    /// Geometry in engineering units.
    pub geometry: GeometrySpec,
    /// The dataset or rig that uses it.
    pub used_by: String,
    /// Citation for the figures.
    pub source: String,
    /// What the figures leave out or what was assumed.
    pub notes: String,
}

impl BearingView {
    /// The view of a catalog entry.
    pub fn of(entry: &CatalogEntry) -> Self {
        Self {
            designation: entry.designation.into(),
            manufacturer: entry.manufacturer.into(),
            aliases: entry.aliases.iter().map(|a| a.to_string()).collect(),
            kind: entry.geometry.kind,
            simulatable: entry.geometry.kind == ElementKind::Ball,
            geometry: GeometrySpec::from_geometry(&entry.geometry),
            used_by: entry.used_by.into(),
            source: entry.source.into(),
            notes: entry.notes.into(),
        }
    }
}

/// The bearing catalog.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct BearingList {
    /// Every entry, in a stable order.
    pub items: Vec<BearingView>,
}

/// A bearing's characteristic frequencies at one speed.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct BearingFrequencies {
    /// Canonical designation.
    pub designation: String,
    /// The frequencies in Hz and in orders of the shaft frequency.
    pub frequencies: FaultFrequencies,
}

/// The named presets.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PresetList {
    /// Every preset.
    pub items: Vec<crate::sim::Preset>,
}

/// A liveness or readiness answer.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Health {
    /// `ok` or `ready`.
    #[schema(example = "ok")]
    pub status: String,
}

/// How many of a campaign's records are in each status.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RecordCounts {
    /// Waiting for a worker.
    pub queued: u64,
    /// Being simulated.
    pub running: u64,
    /// Finished whole.
    pub succeeded: u64,
    /// Stopped by an error.
    pub failed: u64,
    /// Cancelled.
    pub cancelled: u64,
}

/// Links to a campaign's resources.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CampaignLinks {
    /// This status document.
    #[serde(rename = "self")]
    pub self_: String,
    /// One row per record: ids, axis values, labels, fault frequencies, indicators (`?format=json|csv`).
    pub manifest: String,
    /// The signals and labels as a NumPy `.npz`, streamed as records finish.
    pub dataset: String,
    /// A life's trend (`?format=json|csv`); absent for a sweep.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trend: Option<String>,
}

/// A campaign: its status, record counts, progress, the request with its defaults filled in, and links.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CampaignStatus {
    /// Campaign id (UUID v7).
    pub id: Uuid,
    /// `sweep` or `life`.
    #[schema(example = "sweep")]
    pub kind: String,
    /// `queued` (no record started), `running`, then `succeeded` (every record did), `failed` (some
    /// record failed) or `cancelled` (cancelled with records unfinished).
    pub status: JobStatus,
    /// Records in all.
    #[schema(example = 6)]
    pub records: u32,
    /// Records per status.
    pub counts: RecordCounts,
    /// Finished records plus the running ones' progress, over all records, 0..1.
    #[schema(example = 0.5)]
    pub progress: f64,
    /// Estimated seconds until the last record finishes, from the pace so far.
    pub eta_s: Option<f64>,
    /// A DELETE asked the unfinished records to stop.
    pub cancel_requested: bool,
    /// When the campaign was accepted.
    pub created_at: DateTime<Utc>,
    /// When its first record started.
    pub started_at: Option<DateTime<Utc>>,
    /// When its last record finished (once none is queued or running).
    pub finished_at: Option<DateTime<Utc>>,
    /// The campaign request with the design, seed and life defaults filled in.
    #[schema(value_type = crate::campaign::CampaignRequest)]
    pub request: serde_json::Value,
    /// The pointers the records vary in: the manifest's axis columns.
    pub axes: Vec<String>,
    /// Internal solver steps of all records.
    pub internal_steps: u64,
    /// Output samples per channel of all records.
    pub output_samples: u64,
    /// A life: when the defect reached the failure size (h); absent when the life is censored (it
    /// did not within `max_duration_h`) and for sweeps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure_h: Option<f64>,
    /// Related resources.
    pub links: CampaignLinks,
}

impl CampaignStatus {
    /// The view of a stored campaign and its tally.
    pub fn of(
        campaign: &crate::store::CampaignRecord,
        document: &crate::campaign::CampaignDocument,
        tally: &crate::store::CampaignTally,
    ) -> Self {
        let records = campaign.records;
        let progress = if records == 0 { 1.0 } else { (tally.progress_sum / f64::from(records)).clamp(0.0, 1.0) };
        let status = if tally.active() > 0 {
            if tally.running > 0 || tally.total() > tally.queued { JobStatus::Running } else { JobStatus::Queued }
        } else if campaign.cancel_requested {
            JobStatus::Cancelled
        } else if tally.failed > 0 {
            JobStatus::Failed
        } else if tally.cancelled > 0 {
            JobStatus::Cancelled
        } else {
            JobStatus::Succeeded
        };
        let eta_s = match (status, tally.first_started_at) {
            (JobStatus::Running, Some(started)) if progress > 0.0 => {
                let elapsed = (Utc::now() - started).num_milliseconds().max(0) as f64 / 1e3;
                Some(elapsed * (1.0 - progress) / progress)
            }
            _ => None,
        };
        let base = format!("/v1/campaigns/{}", campaign.id);
        Self {
            id: campaign.id,
            kind: campaign.kind.clone(),
            status,
            records,
            counts: RecordCounts {
                queued: tally.queued,
                running: tally.running,
                succeeded: tally.succeeded,
                failed: tally.failed,
                cancelled: tally.cancelled,
            },
            progress,
            eta_s,
            cancel_requested: campaign.cancel_requested,
            created_at: campaign.created_at,
            started_at: tally.first_started_at,
            finished_at: if status.is_terminal() { tally.last_finished_at } else { None },
            request: serde_json::to_value(&document.request).unwrap_or_default(),
            axes: document.axes.clone(),
            internal_steps: document.internal_steps,
            output_samples: document.output_samples,
            failure_h: document.failure_h,
            links: CampaignLinks {
                manifest: format!("{base}/manifest"),
                dataset: format!("{base}/dataset"),
                trend: matches!(document.request, crate::campaign::CampaignRequest::Life { .. })
                    .then(|| format!("{base}/trend")),
                self_: base,
            },
        }
    }
}

/// One page of campaigns, newest first.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CampaignList {
    /// The campaigns on this page.
    pub items: Vec<CampaignStatus>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    pub next_cursor: Option<Uuid>,
}

/// The manifest as JSON: its columns (name and meaning) and one object per record keyed by column.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ManifestDocument {
    /// The campaign.
    pub campaign_id: Uuid,
    /// The columns, in CSV order.
    pub columns: Vec<crate::campaign::manifest::Column>,
    /// One object per record, in record order.
    #[schema(value_type = Vec<Object>)]
    pub records: Vec<serde_json::Value>,
}
