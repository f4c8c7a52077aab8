//! The durability boundary: one async, fallible trait for jobs, their signals and the instances that
//! run them, with three backends: `memory` (ephemeral, for tests), `sqlite` (the default: one file,
//! one process) and `postgres` (any number of replicas on one database).
//!
//! The database is the coordinator between replicas. A job is a row; a worker claims it only when it
//! has a free slot (`FOR UPDATE SKIP LOCKED` on PostgreSQL, `BEGIN IMMEDIATE` on SQLite) and owns it
//! through a [`Lease`] (job id + attempt + instance): every write of a worker is fenced by that lease,
//! so a stale attempt changes nothing. Instances beat a heartbeat row; the jobs of an instance whose
//! lease expired are requeued by whichever instance sweeps first, up to `jobs.max_attempts`.
//! Chunks are insert-only rows per attempt, so a retried attempt never mixes with a dead one's.

mod campaign;
mod guard;
mod hub;
mod keys;
mod memory;
mod postgres;
mod record;
mod rescue;
mod sql;
mod sqlite;

pub use campaign::{CampaignCancel, CampaignId, CampaignPage, CampaignQuery, CampaignRecord, CampaignTally};
pub use guard::{Backoff, HealthState, StoreHealth, Watched, readiness};
pub use hub::{Hub, JobWatch, POLL_INTERVAL};
pub use keys::{KeyRecord, QuotaOverrides, Role};
pub use memory::MemoryStore;
pub use postgres::PostgresStore;
pub use record::{
    AttemptEnd, AttemptRecord, CampaignLink, ChunkRead, DEFAULT_TENANT, IdempotencyTag, JobFailure, JobId, JobRecord,
    JobStatus, SeriesEnd, SeriesPlan, SolverTotals, StoredChunk, sha256_hex,
};
pub use sqlite::SqliteStore;

use chrono::{DateTime, Utc};
use std::sync::Arc;
use std::time::Duration;
use uuid::Uuid;

/// An instance (one running `spall serve`) as the store knows it.
pub type InstanceId = Uuid;

/// Why a store operation could not be done.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StoreError {
    /// No job with this id was ever stored (or its tombstone has been forgotten).
    #[error("no job {0}")]
    NotFound(JobId),
    /// The job existed but was deleted or expired by the retention policy.
    #[error("job {0} was deleted or expired")]
    Gone(JobId),
    /// A job with this id already exists.
    #[error("job {0} already exists")]
    Duplicate(JobId),
    /// No campaign with this id was ever stored (or its tombstone has been forgotten).
    #[error("no campaign {0}")]
    NoCampaign(CampaignId),
    /// The campaign existed but was deleted.
    #[error("campaign {0} was deleted")]
    CampaignGone(CampaignId),
    /// A write under a lease that no longer holds: the job was rescued, cancelled or finished by
    /// someone else. The attempt that made it must stop.
    #[error("attempt {attempt} of job {job} no longer owns it; the write was refused")]
    Fenced {
        /// The job.
        job: JobId,
        /// The stale attempt.
        attempt: u32,
    },
    /// The database could not be reached or refused the operation.
    #[error("the job store is unavailable: {0}")]
    Unavailable(String),
    /// A stored row does not decode (a bug or a foreign write).
    #[error("a stored row does not decode: {0}")]
    Corrupt(String),
}

/// Why a store could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Another process has the SQLite file open (SQLite serves one process; use PostgreSQL for more).
    #[error(
        "{path} is in use by another spall process{holder}; one process serves an SQLite store \
         (run several replicas on PostgreSQL: store.backend = \"postgres\")"
    )]
    Locked {
        /// The database file.
        path: String,
        /// What the lock file says of its holder, e.g. " (pid 4242)".
        holder: String,
    },
    /// The file or its folder cannot be created or opened.
    #[error("cannot open {path}: {reason}")]
    Io {
        /// The path.
        path: String,
        /// Why.
        reason: String,
    },
    /// The database refused the connection or a migration.
    #[error("the {backend} store: {reason}")]
    Database {
        /// `sqlite` or `postgres`.
        backend: &'static str,
        /// Why.
        reason: String,
    },
}

/// The job data a worker needs to rebuild the work: the job's typed data as JSON, made by
/// [`JobPayload::encode`] at the storage boundary and decoded by the job's kind.
#[derive(Debug, Clone, PartialEq)]
pub struct JobPayload(serde_json::Value);

impl JobPayload {
    /// The stored form of a job's typed data.
    pub fn encode<T: serde::Serialize>(data: &T) -> Result<Self, StoreError> {
        serde_json::to_value(data).map(Self).map_err(|e| StoreError::Corrupt(format!("job data: {e}")))
    }

    /// The typed data back.
    pub fn decode<T: serde::de::DeserializeOwned>(&self) -> Result<T, StoreError> {
        serde_json::from_value(self.0.clone()).map_err(|e| StoreError::Corrupt(format!("job data: {e}")))
    }

    /// The JSON, for a backend to store.
    pub(crate) fn json(&self) -> &serde_json::Value {
        &self.0
    }

    /// From what a backend read.
    pub(crate) fn from_json(value: serde_json::Value) -> Self {
        Self(value)
    }
}

/// A job to insert: its record (queued, attempt 0) and its data.
#[derive(Debug, Clone)]
pub struct NewJobRow {
    /// The record as the API shows it.
    pub record: JobRecord,
    /// What the worker needs.
    pub payload: JobPayload,
    /// Lost attempts after which the job fails instead of being requeued.
    pub max_attempts: u32,
    /// Jobs of its tenant that may run at once (the submitting key's quota): a claim passes over a
    /// tenant at its cap.
    pub max_running: u64,
}

/// The bounds `insert` checks in the same transaction as the insert.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admit {
    /// Jobs the shared queue may hold.
    pub queue_capacity: u64,
    /// Queued jobs the job's tenant may have.
    pub tenant_max_queued: u64,
}

/// What `insert` did.
#[derive(Debug, Clone, PartialEq)]
pub enum Inserted {
    /// The record is new and committed.
    New,
    /// A job of the same tenant with the same idempotency key exists; nothing was inserted.
    Existing(Box<JobRecord>),
    /// The shared queue holds `queued` jobs already, at or over the capacity asked for.
    QueueFull {
        /// Jobs waiting now.
        queued: u64,
    },
    /// The job's tenant has `queued` jobs waiting already, at or over its quota.
    TenantQuotaFull {
        /// The tenant's jobs waiting now.
        queued: u64,
    },
}

/// One page of a newest-first listing.
#[derive(Debug, Clone, PartialEq)]
pub struct Page {
    /// The records, newest first.
    pub records: Vec<JobRecord>,
    /// The cursor for the next page, when there is one.
    pub next_cursor: Option<JobId>,
}

/// A listing request: at most `limit` records strictly older than `cursor`, optionally of one status
/// and one tenant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ListQuery {
    /// Page size.
    pub limit: usize,
    /// Start after this id (exclusive).
    pub cursor: Option<JobId>,
    /// Only this status.
    pub status: Option<JobStatus>,
    /// Only this tenant's jobs (`None`: every tenant's, for admins).
    pub tenant: Option<String>,
}

/// What `cancel` did.
#[derive(Debug, Clone, PartialEq)]
pub enum CancelOutcome {
    /// The job was queued and is now cancelled.
    Cancelled(JobRecord),
    /// The job is running; its owner was asked to stop it (it does within about a second).
    Stopping(JobRecord),
    /// The job had finished; it is deleted.
    Deleted,
}

/// The right of one attempt to write a job: job id + attempt + owning instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lease {
    /// The job.
    pub job: JobId,
    /// The attempt (1 for the first).
    pub attempt: u32,
    /// The instance running it.
    pub owner: InstanceId,
}

/// A job a worker claimed: its lease, its kind and data, and its record.
#[derive(Debug, Clone)]
pub struct Claimed {
    /// The right to write it.
    pub lease: Lease,
    /// The record after the claim (status running).
    pub record: JobRecord,
    /// The data its kind decodes.
    pub payload: JobPayload,
}

/// A running attempt's progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgressUpdate {
    /// Simulated fraction 0..1.
    pub fraction: f64,
    /// Estimated seconds to completion.
    pub eta_s: Option<f64>,
}

/// How an attempt ended its job.
#[derive(Debug, Clone, PartialEq)]
pub struct Finish {
    /// `succeeded`, `failed` or `cancelled`.
    pub status: JobStatus,
    /// How its signal ended.
    pub end: SeriesEnd,
    /// The solver's work.
    pub solver: SolverTotals,
    /// Per-channel indicators (succeeded).
    pub summary: Option<serde_json::Value>,
    /// Why it failed.
    pub error: Option<JobFailure>,
}

/// One instance of the service, as registered in the store.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// A fresh id per process life.
    pub id: InstanceId,
    /// A stable name (`store.instance_name`, default host:port): a restarted process finds its previous
    /// life's jobs by it and rescues them at once.
    pub name: String,
    /// Worker slots it runs.
    pub slots: u32,
}

/// What a heartbeat found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beat {
    /// The instance's row was refreshed.
    Alive,
    /// The instance's row is gone: another instance declared it dead and rescued its jobs.
    Forgotten,
}

/// What a rescue sweep did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RescueReport {
    /// Jobs of dead instances put back in the queue.
    pub requeued: Vec<JobId>,
    /// Jobs that had used all their attempts, now failed.
    pub failed: Vec<JobId>,
    /// Jobs of dead instances whose cancellation was asked for, now cancelled.
    pub cancelled: Vec<JobId>,
    /// Dead instances removed.
    pub instances_removed: u64,
}

impl RescueReport {
    /// True when the sweep changed nothing.
    pub fn is_empty(&self) -> bool {
        self.requeued.is_empty() && self.failed.is_empty() && self.cancelled.is_empty() && self.instances_removed == 0
    }
}

/// The retention policy: finished jobs beyond any of these bounds are deleted, oldest first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Retention {
    /// Jobs kept at most (finished ones are deleted first; active ones never).
    pub max_jobs: u64,
    /// Bytes of signal kept at most.
    pub max_bytes: u64,
    /// Finished jobs older than this are deleted.
    pub max_age: Option<Duration>,
    /// Jobs deleted per transaction.
    pub batch: u32,
}

/// What the store holds, for `/metrics`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StoreStats {
    /// Jobs by status.
    pub jobs_by_status: Vec<(JobStatus, u64)>,
    /// Jobs by tenant and status.
    pub jobs_by_tenant: Vec<(String, JobStatus, u64)>,
    /// Chunk rows held.
    pub chunk_rows: u64,
    /// Bytes of signal held (f32 samples).
    pub signal_bytes: u64,
    /// Tombstones of deleted jobs remembered (so their ids answer 410).
    pub tombstones: u64,
    /// Instances registered.
    pub instances: u64,
}

/// How long the store waits for the database before it answers `Unavailable`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timeouts {
    /// Waiting for a connection (PostgreSQL) or a lock (SQLite's busy timeout) at most.
    pub acquire: Duration,
    /// One statement at most (PostgreSQL's `statement_timeout`); every operation as a whole is given
    /// `acquire + statement` by [`Watched`], so a black-holed connection cannot hang it.
    pub statement: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self { acquire: Duration::from_secs(2), statement: Duration::from_secs(10) }
    }
}

impl Timeouts {
    /// The deadline of one store operation as a whole.
    pub fn operation(&self) -> Duration {
        self.acquire + self.statement
    }
}

/// Tombstones remembered at most (16-byte ids; the oldest is forgotten first).
pub const MAX_TOMBSTONES: u64 = 100_000;

/// Storage of jobs, their signals and the instances that run them. Every method commits before it
/// returns; every change to a job wakes its followers through [`Store::hub`].
#[async_trait::async_trait]
pub trait Store: Send + Sync + 'static {
    /// Which backend this is: `memory`, `sqlite` or `postgres`.
    fn backend(&self) -> &'static str;

    /// The notification hub of this process: job changes, new jobs, cancellations.
    fn hub(&self) -> &Arc<Hub>;

    /// The reachability every operation observed, when this store records it ([`Watched`] does).
    fn health(&self) -> Option<&Arc<StoreHealth>> {
        None
    }

    /// Commits a new job unless its tenant's idempotency key is taken (then returns the holder), the
    /// shared queue already holds `admit.queue_capacity` jobs or its tenant `admit.tenant_max_queued`.
    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError>;

    /// The current record.
    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError>;

    /// Newest first, cursor-paginated.
    async fn list(&self, query: &ListQuery) -> Result<Page, StoreError>;

    /// The job a tenant created with this idempotency key, if it is still stored.
    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError>;

    /// Cancels a queued job, asks a running one's owner to stop it, or deletes a finished one.
    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError>;

    /// Deletes a job whatever its status (a running one's owner is fenced out); its id answers `Gone`.
    async fn delete(&self, id: JobId) -> Result<(), StoreError>;

    /// Chunk `index` of the job's current attempt, or why there is none.
    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError>;

    /// Chunks the job's current attempt has stored.
    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError>;

    /// Jobs waiting in the shared queue.
    async fn queued_count(&self) -> Result<u64, StoreError>;

    /// Rows and bytes held.
    async fn stats(&self) -> Result<StoreStats, StoreError>;

    /// Registers this instance and rescues its previous life's jobs at once (same name; on a
    /// single-process backend, every other instance's).
    async fn register(&self, me: &Instance) -> Result<RescueReport, StoreError>;

    /// Refreshes this instance's heartbeat.
    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError>;

    /// Removes this instance at a clean shutdown (its jobs were finished or released).
    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError>;

    /// Requeues (or fails, past their attempts) the running jobs of instances that did not beat
    /// within `lease`, and removes those instances.
    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError>;

    /// The tenant a deleted job belonged to, while its tombstone is remembered.
    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError>;

    /// Takes a queued job of one of `kinds` for `me` (status running, attempt + 1), round-robin across
    /// tenants: of the tenants with queued work below their running cap, the one a worker served longest
    /// ago, and its oldest job.
    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError>;

    /// Jobs `me` runs whose cancellation was asked for (by any replica).
    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError>;

    /// The leases of the running jobs the store says `me` owns: after a claim whose answer was lost
    /// (the claim may have committed), the runner gives back those it does not run.
    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError>;

    /// One cheap round trip to the database: `Ok` when it answers (readiness).
    async fn ping(&self) -> Result<(), StoreError>;

    /// Appends chunks and records progress under `lease`, in one transaction; `Fenced` when the lease
    /// no longer holds (nothing is written then).
    async fn write(
        &self,
        lease: &Lease,
        chunks: &[StoredChunk],
        progress: Option<ProgressUpdate>,
    ) -> Result<(), StoreError>;

    /// Ends the job under `lease`; `Fenced` when the lease no longer holds.
    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError>;

    /// Gives the job back to the queue (shutdown before it finished): it runs again from its start.
    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError>;

    /// Deletes finished jobs beyond the retention policy, oldest first, in batches; returns how many.
    async fn expire(&self, retention: &Retention) -> Result<u64, StoreError>;

    /// Stores a new API key; `Duplicate`-free by construction (random ids), so a clash is `Corrupt`.
    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError>;

    /// The key with this id, revoked or not.
    async fn key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError>;

    /// Every key, oldest first.
    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError>;

    /// Revokes a key (from the next request on, on every replica); `None` when there is no such key,
    /// else the key as it now is (revoking twice keeps the first time).
    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError>;

    /// Commits a campaign and every one of its records (queued jobs linked to it) in one transaction;
    /// the records pass the shared queue's capacity and the tenant's queued quota (the campaign's own
    /// limits bound them). `Duplicate` when the campaign id or a record id is taken.
    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError>;

    /// The campaign and how its records stand.
    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError>;

    /// Campaigns newest first, cursor-paginated.
    async fn list_campaigns(&self, query: &CampaignQuery) -> Result<CampaignPage, StoreError>;

    /// At most `limit` of the campaign's records from index `from` on, in index order.
    async fn campaign_records(&self, id: CampaignId, from: u32, limit: u32) -> Result<Vec<JobRecord>, StoreError>;

    /// Cancels the campaign's queued records and asks its running ones to stop; a campaign none of
    /// whose records is active is deleted with its records (their ids, and its own, answer `Gone`; the
    /// campaign's tombstone keeps its tenant for [`Store::deleted_tenant`]).
    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError>;
}

/// One channel of a job's signal as stored so far, widened to f64, in order; `samples` sizes the buffer.
///
/// For whole-signal computations (indicators, spectra): the caller bounds `samples` (the store's
/// byte budget bounds what exists), and reads one channel at a time.
pub async fn read_channel(
    store: &dyn Store,
    id: JobId,
    channel: usize,
    samples: usize,
) -> Result<Vec<f64>, StoreError> {
    let mut out = Vec::with_capacity(samples);
    let mut index = 0u64;
    while let ChunkRead::Chunk(chunk) = store.read_chunk(id, index).await? {
        if let Some(column) = chunk.samples.get(channel) {
            out.extend(column.iter().map(|&v| f64::from(v)));
        }
        index += 1;
    }
    Ok(out)
}

/// Now, to the microsecond (the resolution both SQL backends keep).
pub(crate) fn now_micros() -> DateTime<Utc> {
    let now = Utc::now();
    DateTime::from_timestamp_micros(now.timestamp_micros()).unwrap_or(now)
}
