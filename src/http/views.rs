//! Response bodies: what the API shows of jobs, bearings and presets.

use super::problem::Problem;
use super::spectrum_params::BandOrigin;
use crate::bearing::{CatalogEntry, ElementKind, FaultFrequencies, GeometrySpec};
use crate::jobs::simulation::ChannelSummary;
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
    /// its instance was lost or given back at a shutdown (it then ran again from its start).
    #[schema(example = 1)]
    pub attempt: u32,
    /// The earlier attempts that did not finish the job, and why each ended (empty unless rescued).
    pub previous_attempts: Vec<AttemptRecord>,
    /// The request with the preset applied and every default filled in: what actually runs.
    #[schema(value_type = SimulationRequest)]
    pub request: serde_json::Value,
    /// The bearing's characteristic frequencies at the request's shaft speed.
    #[schema(value_type = FaultFrequencies)]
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
    /// Related resources.
    pub links: SimulationLinks,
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
