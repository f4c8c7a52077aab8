//! What the store keeps about a job: its record (status, timestamps, request, outcome) and its signal.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

/// A job's identifier: a UUID v7, so ids sort by creation time (newest-first listing uses this).
pub type JobId = Uuid;

/// Where a job is in its life: queued -> running -> succeeded | failed | cancelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting for a worker.
    Queued,
    /// Being simulated; chunks appear as they are produced.
    Running,
    /// Finished; the whole signal is available.
    Succeeded,
    /// Stopped by an error; `error` says why.
    Failed,
    /// Stopped on request (or at shutdown); the chunks produced so far remain.
    Cancelled,
}

impl JobStatus {
    /// Every status, in life order.
    pub const ALL: [JobStatus; 5] = [Self::Queued, Self::Running, Self::Succeeded, Self::Failed, Self::Cancelled];

    /// True once the job can change no more.
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }

    /// The wire name, e.g. `running`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }
}

/// Why a job failed, with the numbers that explain it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobFailure {
    /// The solver did not converge or met a non-finite value.
    #[error("{message}")]
    Solver {
        /// What happened, in the solver's words.
        message: String,
        /// Simulated time of the failure (s).
        time_s: Option<f64>,
        /// Newton iterations spent on the failing step.
        iterations: Option<u32>,
        /// Scaled residual when the solver gave up.
        residual: Option<f64>,
    },
    /// A force, correction or state value of the solver turned NaN or infinite (or its matrix singular).
    #[error("{message}")]
    NonFinite {
        /// What happened, in the solver's words.
        message: String,
        /// Simulated time of the failure (s).
        time_s: f64,
        /// The degree of freedom at fault (0 = ring x, 1 = ring y, 2.. = balls).
        dof: usize,
    },
    /// An output sample turned non-finite: nothing from it on was emitted.
    #[error("{message}")]
    NonFiniteOutput {
        /// What happened.
        message: String,
        /// Index of the output sample.
        sample: u64,
        /// The channel.
        channel: String,
        /// Signal time of the sample (s from the start of the output).
        time_s: f64,
    },
    /// The run refused the request (a check that needs the model, e.g. the time step against the stiffest mode).
    #[error("{message}")]
    Refused {
        /// What was refused and the limit.
        message: String,
    },
    /// Every attempt the job was allowed ended without finishing it (its instances were lost).
    #[error("{message}")]
    AttemptsExhausted {
        /// What happened.
        message: String,
        /// Attempts made (`jobs.max_attempts`).
        attempts: u32,
    },
    /// A bug: the worker panicked or an invariant broke. The detail is logged, not shown.
    #[error("internal error")]
    Internal,
}

/// The solver's work on a job: steps and Newton iterations.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SolverTotals {
    /// Internal time steps taken (settling and filter flush included).
    pub steps: u64,
    /// Newton iterations over all steps.
    pub newton_iterations: u64,
    /// The most Newton iterations one step needed.
    pub max_iterations_per_step: u32,
}

/// What is streamed of a job: the channels and their rate, known before the first chunk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesPlan {
    /// Channel names in output order, e.g. `accel_x`.
    pub channels: Vec<String>,
    /// The unit of each channel, in the same order, e.g. `m/s^2`.
    pub units: Vec<String>,
    /// Output sample rate (Hz).
    pub sample_rate_hz: f64,
    /// Samples per channel the job will produce when it succeeds.
    pub total_samples: u64,
}

impl SeriesPlan {
    /// Bytes the whole signal takes as f32.
    pub fn total_bytes(&self) -> u64 {
        self.total_samples.saturating_mul(self.channels.len() as u64).saturating_mul(4)
    }
}

/// The idempotency key a job was created with and a hash of the request body it came with.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IdempotencyTag {
    /// The client's `Idempotency-Key`.
    pub key: String,
    /// SHA-256 of the canonical request body, as 64 lowercase hex digits.
    pub body_sha256: String,
}

impl IdempotencyTag {
    /// The tag of `key` for a request whose canonical form is `canonical`.
    pub fn new(key: impl Into<String>, canonical: &[u8]) -> Self {
        Self { key: key.into(), body_sha256: sha256_hex(canonical) }
    }
}

/// SHA-256 of `bytes` as 64 lowercase hex digits (idempotency tags, API key secrets).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().fold(String::with_capacity(64), |mut hex, byte| {
        use std::fmt::Write;
        let _ = write!(hex, "{byte:02x}");
        hex
    })
}

/// Why an attempt ended without finishing its job, so that the job ran again.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AttemptEnd {
    /// The instance running it stopped beating past its lease (crash, kill, network partition).
    InstanceLost,
    /// The instance shut down before the attempt finished and gave the job back to the queue.
    ReleasedAtShutdown,
    /// The instance could not reach the store within its lease: it stopped the attempt (fenced itself
    /// out) and gave the job back once the store answered again.
    LeaseLost,
    /// A write of the attempt (chunks, progress or its end) failed because the store could not be
    /// reached: the attempt stopped and its instance gave the job back once the store answered again.
    StoreUnavailable,
}

impl AttemptEnd {
    /// True when the attempt counts against `jobs.max_attempts`: every end but a clean shutdown's, so
    /// a job that keeps losing its attempts (whatever loses them) fails instead of looping.
    pub fn is_lost(self) -> bool {
        !matches!(self, Self::ReleasedAtShutdown)
    }

    /// How the end reads in a message.
    pub fn describe(self) -> &'static str {
        match self {
            Self::InstanceLost => "its instance was lost",
            Self::ReleasedAtShutdown => "released at shutdown",
            Self::LeaseLost => "its instance lost its lease",
            Self::StoreUnavailable => "the store was unavailable",
        }
    }
}

/// An earlier attempt of a job that did not finish it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct AttemptRecord {
    /// 1 for the first attempt.
    pub attempt: u32,
    /// The instance that ran it (its configured name).
    pub instance: String,
    /// When that instance claimed the job.
    pub started_at: Option<DateTime<Utc>>,
    /// When the attempt was found dead or given back.
    pub ended_at: DateTime<Utc>,
    /// Why it ended.
    pub ended: AttemptEnd,
}

/// Who owns a job: every job belongs to one tenant (`default` without access control).
pub const DEFAULT_TENANT: &str = "default";

/// A record's place in a campaign.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CampaignLink {
    /// The campaign.
    pub id: Uuid,
    /// The record's index in the campaign (0-based).
    pub index: u32,
}

/// Everything known about a job except its signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobRecord {
    /// The id.
    pub id: JobId,
    /// What kind of job (the worker that runs it), e.g. `simulation`.
    pub kind: String,
    /// The tenant it belongs to.
    pub tenant: String,
    /// The campaign it is a record of, if any.
    pub campaign: Option<CampaignLink>,
    /// Current status.
    pub status: JobStatus,
    /// When the job was accepted.
    pub created_at: DateTime<Utc>,
    /// When a worker took it.
    pub started_at: Option<DateTime<Utc>>,
    /// When it reached a terminal status.
    pub finished_at: Option<DateTime<Utc>>,
    /// Simulated fraction 0..1.
    pub progress: f64,
    /// Estimated seconds to completion while running.
    pub eta_s: Option<f64>,
    /// A DELETE asked a running job to stop.
    pub cancel_requested: bool,
    /// Attempts begun so far: 0 while first queued, 1 once a worker took it.
    pub attempt: u32,
    /// Earlier attempts that did not finish the job (empty unless it was rescued).
    pub previous_attempts: Vec<AttemptRecord>,
    /// The normalized request (every default filled in).
    pub request: serde_json::Value,
    /// The bearing's characteristic frequencies at the request's speed.
    pub fault_frequencies: serde_json::Value,
    /// The signal's shape.
    pub plan: SeriesPlan,
    /// What the run will do (the simulation's plan: step used, step counts, modes, envelope band, impact model).
    pub run: serde_json::Value,
    /// Per-channel indicators once succeeded.
    pub summary: Option<serde_json::Value>,
    /// Why it failed.
    pub error: Option<JobFailure>,
    /// The solver's work so far (final once the job ended).
    pub solver: SolverTotals,
    /// The idempotency key it was created with.
    pub idempotency: Option<IdempotencyTag>,
}

impl JobRecord {
    /// A new job of `kind` streaming `plan`: queued, attempt 0, of the default tenant, showing nothing else yet.
    pub fn queued(kind: &str, plan: SeriesPlan) -> Self {
        Self {
            id: JobId::now_v7(),
            kind: kind.to_string(),
            tenant: DEFAULT_TENANT.to_string(),
            campaign: None,
            status: JobStatus::Queued,
            created_at: super::now_micros(),
            started_at: None,
            finished_at: None,
            progress: 0.0,
            eta_s: None,
            cancel_requested: false,
            attempt: 0,
            previous_attempts: Vec::new(),
            request: serde_json::Value::Null,
            fault_frequencies: serde_json::Value::Null,
            plan,
            run: serde_json::Value::Null,
            summary: None,
            error: None,
            solver: SolverTotals::default(),
            idempotency: None,
        }
    }
}

/// One chunk of signal: consecutive samples of every channel, as f32.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredChunk {
    /// 0, 1, 2, ... in production order.
    pub index: u64,
    /// Index of the first sample in the whole signal.
    pub start_sample: u64,
    /// One vector per channel, in the plan's channel order, all of the same length.
    pub samples: Vec<Vec<f32>>,
}

impl StoredChunk {
    /// Samples per channel.
    pub fn len(&self) -> usize {
        self.samples.first().map_or(0, Vec::len)
    }

    /// True when the chunk has no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes the samples take.
    pub fn bytes(&self) -> u64 {
        self.samples.iter().map(|c| c.len() as u64 * 4).sum()
    }
}

/// How a signal ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "end", rename_all = "snake_case")]
pub enum SeriesEnd {
    /// Every planned sample was produced.
    Complete {
        /// Samples per channel.
        samples: u64,
    },
    /// The job was cancelled after this many samples.
    Cancelled {
        /// Samples per channel produced before the stop.
        samples: u64,
    },
    /// The job failed after this many samples.
    Failed {
        /// Samples per channel produced before the failure.
        samples: u64,
        /// Why.
        failure: JobFailure,
    },
}

/// The answer to "give me chunk n of job j".
#[derive(Debug, Clone)]
pub enum ChunkRead {
    /// The chunk exists.
    Chunk(std::sync::Arc<StoredChunk>),
    /// Not produced yet; wait for the job's watch to change.
    Pending,
    /// No chunk n: the signal ended before it.
    Ended(SeriesEnd),
}

/// The failure of a job whose every allowed attempt was lost, naming each attempt and how it ended.
pub(crate) fn attempts_exhausted(attempts: u32, history: &[AttemptRecord]) -> JobFailure {
    let ends: Vec<String> =
        history.iter().map(|a| format!("attempt {} on {}: {}", a.attempt, a.instance, a.ended.describe())).collect();
    JobFailure::AttemptsExhausted {
        message: format!("the job was given up after {attempts} attempts ({})", ends.join("; ")),
        attempts,
    }
}
