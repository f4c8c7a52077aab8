//! What the two SQL stores share: the row a job is stored as and its decoding, the chunk blob format,
//! and the mapping of database errors.

use super::{
    AttemptRecord, CampaignId, CampaignLink, CampaignRecord, CampaignTally, IdempotencyTag, JobFailure, JobId,
    JobRecord, JobStatus, KeyRecord, QuotaOverrides, Role, SeriesEnd, SeriesPlan, SolverTotals, StoreError,
    StoredChunk,
};
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};

/// The columns of a job row every read returns, in the order [`JobRow`] expects (a macro, so that
/// queries stay `&'static str`).
macro_rules! job_columns {
    () => {
        "id, kind, tenant, campaign_id, campaign_index, status, created_at, started_at, finished_at, progress, eta_s, \
         cancel_requested, attempt, view, summary, error, solver, previous_attempts, idempotency_key, \
         idempotency_sha256"
    };
}
pub(crate) use job_columns;

/// The columns of an API key row, in the order both backends' decoders read them.
macro_rules! key_columns {
    () => {
        "id, tenant, role, name, secret_sha256, created_at, revoked_at, max_queued, max_running, requests_per_s, burst"
    };
}
pub(crate) use key_columns;

/// An API key row's columns but its two times, which each backend stores in its own way; `times`
/// decodes those (created, revoked).
pub(crate) fn key_record<'r, R, T>(row: &'r R, times: T) -> Result<KeyRecord, StoreError>
where
    R: sqlx::Row,
    &'static str: sqlx::ColumnIndex<R>,
    String: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    Option<i64>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    Option<f64>: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    T: FnOnce(&'r R) -> Result<(DateTime<Utc>, Option<DateTime<Utc>>), StoreError>,
{
    let text = |c: &'static str| row.try_get::<String, _>(c).map_err(unavailable);
    let count =
        |c: &'static str| row.try_get::<Option<i64>, _>(c).map(|v| v.map(|n| n.max(0) as u64)).map_err(unavailable);
    let role = text("role")?;
    let (created_at, revoked_at) = times(row)?;
    Ok(KeyRecord {
        id: text("id")?,
        tenant: text("tenant")?,
        role: Role::parse(&role).ok_or_else(|| StoreError::Corrupt(format!("key role {role:?}")))?,
        name: text("name")?,
        secret_sha256: text("secret_sha256")?,
        created_at,
        revoked_at,
        quotas: QuotaOverrides {
            max_queued_jobs: count("max_queued")?,
            max_running_jobs: count("max_running")?,
            requests_per_s: row.try_get::<Option<f64>, _>("requests_per_s").map_err(unavailable)?,
            burst: count("burst")?,
        },
    })
}

/// The parts of a record that never change after insert, stored as one JSON document.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct View {
    pub request: serde_json::Value,
    pub fault_frequencies: serde_json::Value,
    pub plan: SeriesPlan,
    pub run: serde_json::Value,
}

impl View {
    /// The immutable parts of `record`.
    pub fn json(record: &JobRecord) -> Result<String, StoreError> {
        to_json(&View {
            request: record.request.clone(),
            fault_frequencies: record.fault_frequencies.clone(),
            plan: record.plan.clone(),
            run: record.run.clone(),
        })
    }
}

/// A job row as read, whatever the backend's column types.
#[derive(Debug)]
pub(crate) struct JobRow {
    pub id: JobId,
    pub kind: String,
    pub tenant: String,
    pub campaign_id: Option<uuid::Uuid>,
    pub campaign_index: Option<i64>,
    pub status: String,
    pub created_at: DateTime<Utc>,
    pub started_at: Option<DateTime<Utc>>,
    pub finished_at: Option<DateTime<Utc>>,
    pub progress: f64,
    pub eta_s: Option<f64>,
    pub cancel_requested: bool,
    pub attempt: i64,
    pub view: String,
    pub summary: Option<String>,
    pub error: Option<String>,
    pub solver: String,
    pub previous_attempts: String,
    pub idempotency_key: Option<String>,
    pub idempotency_sha256: Option<String>,
}

impl JobRow {
    /// The record this row stores.
    pub fn into_record(self) -> Result<JobRecord, StoreError> {
        let view: View = from_json(&self.view)?;
        let idempotency = match (self.idempotency_key, self.idempotency_sha256) {
            (Some(key), Some(body_sha256)) => Some(IdempotencyTag { key, body_sha256 }),
            _ => None,
        };
        let campaign = match (self.campaign_id, self.campaign_index) {
            (Some(id), Some(index)) => Some(CampaignLink { id, index: to_u32(index, "campaign_index")? }),
            _ => None,
        };
        Ok(JobRecord {
            id: self.id,
            kind: self.kind,
            tenant: self.tenant,
            campaign,
            status: parse_status(&self.status)?,
            created_at: self.created_at,
            started_at: self.started_at,
            finished_at: self.finished_at,
            progress: self.progress,
            eta_s: self.eta_s,
            cancel_requested: self.cancel_requested,
            attempt: to_u32(self.attempt, "attempt")?,
            previous_attempts: from_json::<Vec<AttemptRecord>>(&self.previous_attempts)?,
            request: view.request,
            fault_frequencies: view.fault_frequencies,
            plan: view.plan,
            run: view.run,
            summary: self.summary.as_deref().map(from_json).transpose()?,
            error: self.error.as_deref().map(from_json::<JobFailure>).transpose()?,
            solver: from_json::<SolverTotals>(&self.solver)?,
            idempotency,
        })
    }
}

/// The columns a rescue or release reads to decide a job's next state.
#[derive(Debug)]
pub(crate) struct AttemptRow {
    pub attempt: i64,
    pub lost_attempts: i64,
    pub max_attempts: i64,
    pub cancel_requested: bool,
    pub previous_attempts: String,
    pub claimed_at: Option<DateTime<Utc>>,
    pub owner_name: Option<String>,
    pub owner: Option<uuid::Uuid>,
}

/// The columns a rescue or release writes.
#[derive(Debug)]
pub(crate) struct AttemptOutcome {
    pub status: JobStatus,
    pub lost_attempts: i64,
    pub previous_attempts: String,
    pub error: Option<String>,
    pub series_end: Option<String>,
    pub finished: bool,
}

impl AttemptRow {
    /// Applies the rule of [`super::rescue::after_attempt`] to this row's attempt.
    pub fn end(
        self,
        ended: super::AttemptEnd,
        now: DateTime<Utc>,
    ) -> Result<(super::rescue::Next, AttemptOutcome), StoreError> {
        use super::rescue::{EndedAttempt, Next, after_attempt, lost_after};
        let mut history: Vec<AttemptRecord> = from_json(&self.previous_attempts)?;
        let lost = lost_after(to_u32(self.lost_attempts, "lost_attempts")?, ended);
        let instance = self.owner_name.or(self.owner.map(|o| o.to_string())).unwrap_or_default();
        let attempt =
            EndedAttempt { attempt: to_u32(self.attempt, "attempt")?, instance, claimed_at: self.claimed_at, ended };
        let max = to_u32(self.max_attempts, "max_attempts")?;
        let next = after_attempt(&mut history, attempt, lost, max, self.cancel_requested, now);
        let (status, error, end) = match &next {
            Next::Requeued => (JobStatus::Queued, None, None),
            Next::Cancelled => (JobStatus::Cancelled, None, Some(SeriesEnd::Cancelled { samples: 0 })),
            Next::Failed(f) => {
                (JobStatus::Failed, Some(to_json(f)?), Some(SeriesEnd::Failed { samples: 0, failure: f.clone() }))
            }
        };
        let outcome = AttemptOutcome {
            status,
            lost_attempts: i64::from(lost),
            previous_attempts: to_json(&history)?,
            error,
            series_end: end.as_ref().map(to_json).transpose()?,
            finished: status.is_terminal(),
        };
        Ok((next, outcome))
    }
}

/// The blob of a chunk: its channels one after another, each f32 little-endian.
pub(crate) fn chunk_blob(chunk: &StoredChunk) -> Vec<u8> {
    let mut out = Vec::with_capacity(chunk.bytes() as usize);
    for column in &chunk.samples {
        for v in column {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// A chunk back from its row.
pub(crate) fn chunk_from_blob(
    index: i64,
    start_sample: i64,
    samples: i64,
    channels: i64,
    data: &[u8],
) -> Result<StoredChunk, StoreError> {
    let bad = |what: &str| StoreError::Corrupt(format!("chunk {index}: {what}"));
    let (samples, channels) = (
        usize::try_from(samples).map_err(|_| bad("negative sample count"))?,
        usize::try_from(channels).map_err(|_| bad("negative channel count"))?,
    );
    if samples.checked_mul(channels).and_then(|n| n.checked_mul(4)) != Some(data.len()) {
        return Err(bad("blob length does not match its samples and channels"));
    }
    let columns = (0..channels)
        .map(|c| {
            data[c * samples * 4..(c + 1) * samples * 4]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        })
        .collect();
    Ok(StoredChunk {
        index: u64::try_from(index).map_err(|_| bad("negative index"))?,
        start_sample: u64::try_from(start_sample).map_err(|_| bad("negative start"))?,
        samples: columns,
    })
}

/// A status from its column.
pub(crate) fn parse_status(text: &str) -> Result<JobStatus, StoreError> {
    JobStatus::ALL
        .into_iter()
        .find(|s| s.as_str() == text)
        .ok_or_else(|| StoreError::Corrupt(format!("unknown job status {text:?}")))
}

/// A value as the JSON text a column stores.
pub(crate) fn to_json<T: Serialize>(value: &T) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|e| StoreError::Corrupt(format!("does not serialise: {e}")))
}

/// A value from a JSON column.
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(e.to_string()))
}

fn to_u32(value: i64, column: &str) -> Result<u32, StoreError> {
    u32::try_from(value).map_err(|_| StoreError::Corrupt(format!("{column} {value} is out of range")))
}

/// A count or size as the signed integer SQL stores.
pub(crate) fn to_i64(value: u64) -> i64 {
    i64::try_from(value).unwrap_or(i64::MAX)
}

/// A database error as the store reports it.
pub(crate) fn unavailable(e: sqlx::Error) -> StoreError {
    match e {
        sqlx::Error::ColumnDecode { .. } | sqlx::Error::Decode(_) | sqlx::Error::ColumnNotFound(_) => {
            StoreError::Corrupt(e.to_string())
        }
        other => StoreError::Unavailable(other.to_string()),
    }
}

/// True when `e` is a unique-constraint violation (a racing insert of the same idempotency key).
pub(crate) fn is_unique_violation(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(db) if db.is_unique_violation())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chunk_survives_its_blob_bit_for_bit() {
        let chunk = StoredChunk {
            index: 3,
            start_sample: 3072,
            samples: vec![vec![1.5, -0.0, f32::MIN_POSITIVE], vec![f32::MAX, 2.0e-38, -7.25]],
        };
        let blob = chunk_blob(&chunk);
        assert_eq!(blob.len(), 24);
        let back = chunk_from_blob(3, 3072, 3, 2, &blob).unwrap();
        assert_eq!(back.samples.len(), 2);
        for (a, b) in chunk.samples.iter().flatten().zip(back.samples.iter().flatten()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!((back.index, back.start_sample), (3, 3072));
        assert!(matches!(chunk_from_blob(3, 3072, 4, 2, &blob), Err(StoreError::Corrupt(_))));
    }
}

/// One status group of a campaign's records, as both SQL stores count them
/// (`SELECT status, count(*), sum(progress), min(started_at), max(finished_at) ... GROUP BY status`).
#[derive(Debug)]
pub(crate) struct TallyGroup {
    pub status: String,
    pub count: i64,
    pub progress: f64,
    pub first_started_at: Option<DateTime<Utc>>,
    pub last_finished_at: Option<DateTime<Utc>>,
}

/// The campaign's tally from its status groups (a finished record counts as done, whatever its progress).
pub(crate) fn tally(groups: Vec<TallyGroup>) -> Result<CampaignTally, StoreError> {
    let mut tally = CampaignTally::default();
    for group in groups {
        let status = parse_status(&group.status)?;
        tally.add_group(
            status,
            group.count.max(0) as u64,
            group.progress,
            group.first_started_at,
            group.last_finished_at,
        );
    }
    Ok(tally)
}

/// The columns of a campaign row, in the order [`CampaignRow`] expects.
macro_rules! campaign_columns {
    () => {
        "id, tenant, kind, created_at, records, cancel_requested, document"
    };
}
pub(crate) use campaign_columns;

/// A campaign row as read, whatever the backend's column types.
#[derive(Debug)]
pub(crate) struct CampaignRow {
    pub id: CampaignId,
    pub tenant: String,
    pub kind: String,
    pub created_at: DateTime<Utc>,
    pub records: i64,
    pub cancel_requested: bool,
    pub document: String,
}

impl CampaignRow {
    /// The record this row stores.
    pub fn into_record(self) -> Result<CampaignRecord, StoreError> {
        Ok(CampaignRecord {
            id: self.id,
            tenant: self.tenant,
            kind: self.kind,
            created_at: self.created_at,
            records: to_u32(self.records, "records")?,
            cancel_requested: self.cancel_requested,
            document: from_json(&self.document)?,
        })
    }
}
