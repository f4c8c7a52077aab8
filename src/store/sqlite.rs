//! The SQLite store, the default: one file, one process. WAL with `synchronous=FULL` (a committed job
//! survives power loss), a busy timeout, one writer connection (every write transaction is `BEGIN
//! IMMEDIATE`, so a claim or a fenced write never upgrades a read lock) and a pool of readers. A lock
//! file beside the database makes a second process fail at start with a clear error instead of two
//! processes sharing one queue they cannot coordinate on.

use super::rescue::Next;
use super::sql::{
    AttemptRow, CampaignRow, JobRow, TallyGroup, View, campaign_columns, chunk_blob, chunk_from_blob,
    is_unique_violation, job_columns, key_columns, tally, to_i64, to_json, unavailable,
};
use super::{
    Admit, AttemptEnd, Beat, CampaignCancel, CampaignId, CampaignPage, CampaignQuery, CampaignRecord, CampaignTally,
    CancelOutcome, ChunkRead, Claimed, Finish, Hub, Inserted, Instance, InstanceId, JobId, JobPayload, JobRecord,
    JobStatus, KeyRecord, Lease, ListQuery, MAX_TOMBSTONES, NewJobRow, OpenError, Page, ProgressUpdate, RescueReport,
    Retention, Store, StoreError, StoreStats, StoredChunk, Timeouts, now_micros,
};
use chrono::{DateTime, Utc};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous};
use sqlx::{Row, SqliteConnection, SqlitePool};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The store on one SQLite file.
pub struct SqliteStore {
    writer: SqlitePool,
    reader: SqlitePool,
    hub: Arc<Hub>,
    path: PathBuf,
    // Held for the store's life: the OS releases it when the process dies, however it dies.
    // (None for the administration commands, which run beside the server.)
    _lock: Option<std::fs::File>,
}

fn micros(t: DateTime<Utc>) -> i64 {
    t.timestamp_micros()
}

fn from_micros(us: i64) -> Result<DateTime<Utc>, StoreError> {
    DateTime::from_timestamp_micros(us).ok_or_else(|| StoreError::Corrupt(format!("time {us} us is out of range")))
}

fn opt_time(row: &SqliteRow, column: &str) -> Result<Option<DateTime<Utc>>, StoreError> {
    row.try_get::<Option<i64>, _>(column).map_err(unavailable)?.map(from_micros).transpose()
}

fn uuid(text: &str) -> Result<uuid::Uuid, StoreError> {
    uuid::Uuid::parse_str(text).map_err(|e| StoreError::Corrupt(format!("id {text:?}: {e}")))
}

fn job_row(row: &SqliteRow) -> Result<JobRow, StoreError> {
    let get_text = |c: &str| row.try_get::<String, _>(c).map_err(unavailable);
    let get_opt = |c: &str| row.try_get::<Option<String>, _>(c).map_err(unavailable);
    Ok(JobRow {
        id: uuid(&get_text("id")?)?,
        kind: get_text("kind")?,
        tenant: get_text("tenant")?,
        campaign_id: get_opt("campaign_id")?.as_deref().map(uuid).transpose()?,
        campaign_index: row.try_get("campaign_index").map_err(unavailable)?,
        status: get_text("status")?,
        created_at: from_micros(row.try_get("created_at").map_err(unavailable)?)?,
        started_at: opt_time(row, "started_at")?,
        finished_at: opt_time(row, "finished_at")?,
        progress: row.try_get("progress").map_err(unavailable)?,
        eta_s: row.try_get("eta_s").map_err(unavailable)?,
        cancel_requested: row.try_get("cancel_requested").map_err(unavailable)?,
        attempt: row.try_get("attempt").map_err(unavailable)?,
        view: get_text("view")?,
        summary: get_opt("summary")?,
        error: get_opt("error")?,
        solver: get_text("solver")?,
        previous_attempts: get_text("previous_attempts")?,
        idempotency_key: get_opt("idempotency_key")?,
        idempotency_sha256: get_opt("idempotency_sha256")?,
    })
}

fn record(row: &SqliteRow) -> Result<JobRecord, StoreError> {
    job_row(row)?.into_record()
}

/// Takes the lock file beside the database, or says who holds it.
fn lock_file(path: &Path) -> Result<std::fs::File, OpenError> {
    let lock_path = PathBuf::from(format!("{}.lock", path.display()));
    let io = |e: std::io::Error| OpenError::Io { path: lock_path.display().to_string(), reason: e.to_string() };
    let mut file =
        std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&lock_path).map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let holder = std::fs::read_to_string(&lock_path).unwrap_or_default();
            let holder = holder.trim();
            return Err(OpenError::Locked {
                path: path.display().to_string(),
                holder: if holder.is_empty() { String::new() } else { format!(" ({holder})") },
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    file.set_len(0).map_err(io)?;
    write!(file, "pid {}", std::process::id()).map_err(io)?;
    Ok(file)
}

impl SqliteStore {
    /// Opens (creating it and its folder on first use) the store at `path`, applies the migrations,
    /// and takes its lock; `readers` connections serve reads.
    pub async fn open(path: &Path, readers: u32) -> Result<Self, OpenError> {
        Self::open_with(path, readers, true, Timeouts::default()).await
    }

    /// [`Self::open`] with `timeouts`: a lock held by another process is waited for `timeouts.acquire`
    /// at most (the busy timeout), then the operation answers `Unavailable`.
    pub async fn open_timed(path: &Path, readers: u32, timeouts: Timeouts) -> Result<Self, OpenError> {
        Self::open_with(path, readers, true, timeouts).await
    }

    /// Opens the store without its process lock, beside a running server: for administration commands
    /// (`spall keys`) that write a few rows, never claim jobs, and rely on SQLite's own locking.
    pub async fn open_for_tools(path: &Path) -> Result<Self, OpenError> {
        Self::open_with(path, 1, false, Timeouts::default()).await
    }

    async fn open_with(path: &Path, readers: u32, exclusive: bool, timeouts: Timeouts) -> Result<Self, OpenError> {
        if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(folder)
                .map_err(|e| OpenError::Io { path: folder.display().to_string(), reason: e.to_string() })?;
        }
        let lock = if exclusive { Some(lock_file(path)?) } else { None };
        let db = |e: sqlx::Error| OpenError::Database { backend: "sqlite", reason: e.to_string() };
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(timeouts.acquire);
        // One writer: in-process writers queue for it, so its wait is the whole operation's deadline,
        // not the acquire timeout (a burst of chunk writes must not fail for waiting its turn).
        let writer = SqlitePoolOptions::new()
            .max_connections(1)
            .acquire_timeout(timeouts.operation())
            .connect_with(options.clone())
            .await
            .map_err(db)?;
        sqlx::migrate!("migrations/sqlite")
            .run(&writer)
            .await
            .map_err(|e| OpenError::Database { backend: "sqlite", reason: format!("migration: {e}") })?;
        let reader = SqlitePoolOptions::new()
            .max_connections(readers.max(1))
            .acquire_timeout(timeouts.acquire)
            .connect_with(options.read_only(true))
            .await
            .map_err(db)?;
        Ok(Self { writer, reader, hub: Arc::new(Hub::default()), path: path.to_path_buf(), _lock: lock })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    async fn begin(&self) -> Result<sqlx::Transaction<'static, sqlx::Sqlite>, StoreError> {
        self.writer.begin_with("BEGIN IMMEDIATE").await.map_err(unavailable)
    }

    async fn missing(&self, id: JobId) -> StoreError {
        let tomb = sqlx::query("SELECT 1 FROM tombstones WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&self.reader)
            .await;
        match tomb {
            Ok(Some(_)) => StoreError::Gone(id),
            Ok(None) => StoreError::NotFound(id),
            Err(e) => unavailable(e),
        }
    }

    fn wake(&self, ids: impl IntoIterator<Item = JobId>) {
        for id in ids {
            self.hub.job_changed(id);
        }
    }

    fn wake_report(&self, report: &RescueReport) {
        self.wake(report.requeued.iter().chain(&report.failed).chain(&report.cancelled).copied());
        if !report.requeued.is_empty() {
            self.hub.job_queued();
        }
    }
}

/// Inserts a queued job row inside `tx`; `Duplicate` when its id is taken.
async fn insert_job(tx: &mut SqliteConnection, job: &NewJobRow) -> Result<(), StoreError> {
    let r = &job.record;
    let inserted = sqlx::query(
        "INSERT INTO jobs (id, kind, tenant, campaign_id, campaign_index, status, created_at, progress, \
         cancel_requested, attempt, max_attempts, payload, view, solver, previous_attempts, idempotency_key, \
         idempotency_sha256, max_running) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(r.id.to_string())
    .bind(&r.kind)
    .bind(&r.tenant)
    .bind(r.campaign.as_ref().map(|c| c.id.to_string()))
    .bind(r.campaign.as_ref().map(|c| i64::from(c.index)))
    .bind(r.status.as_str())
    .bind(micros(r.created_at))
    .bind(r.progress)
    .bind(r.cancel_requested)
    .bind(i64::from(r.attempt))
    .bind(i64::from(job.max_attempts))
    .bind(to_json(job.payload.json())?)
    .bind(View::json(r)?)
    .bind(to_json(&r.solver)?)
    .bind(to_json(&r.previous_attempts)?)
    .bind(r.idempotency.as_ref().map(|t| t.key.clone()))
    .bind(r.idempotency.as_ref().map(|t| t.body_sha256.clone()))
    .bind(to_i64(job.max_running))
    .execute(&mut *tx)
    .await;
    match inserted {
        Ok(_) => Ok(()),
        Err(e) if is_unique_violation(&e) => Err(StoreError::Duplicate(r.id)),
        Err(e) => Err(unavailable(e)),
    }
}

fn campaign_record(row: &SqliteRow) -> Result<CampaignRecord, StoreError> {
    CampaignRow {
        id: uuid(&row.try_get::<String, _>("id").map_err(unavailable)?)?,
        tenant: row.try_get("tenant").map_err(unavailable)?,
        kind: row.try_get("kind").map_err(unavailable)?,
        created_at: from_micros(row.try_get("created_at").map_err(unavailable)?)?,
        records: row.try_get("records").map_err(unavailable)?,
        cancel_requested: row.try_get("cancel_requested").map_err(unavailable)?,
        document: row.try_get("document").map_err(unavailable)?,
    }
    .into_record()
}

/// How the campaign's records stand (`conn`: a reader or the open transaction).
async fn campaign_tally(conn: &mut SqliteConnection, id: CampaignId) -> Result<CampaignTally, StoreError> {
    let rows = sqlx::query(
        "SELECT status, count(*) AS n, COALESCE(sum(progress), 0.0) AS progress, min(started_at) AS first_started, \
         max(finished_at) AS last_finished FROM jobs WHERE campaign_id = ? GROUP BY status",
    )
    .bind(id.to_string())
    .fetch_all(&mut *conn)
    .await
    .map_err(unavailable)?;
    let groups = rows
        .iter()
        .map(|row| {
            Ok(TallyGroup {
                status: row.try_get("status").map_err(unavailable)?,
                count: row.try_get("n").map_err(unavailable)?,
                progress: row.try_get("progress").map_err(unavailable)?,
                first_started_at: opt_time(row, "first_started")?,
                last_finished_at: opt_time(row, "last_finished")?,
            })
        })
        .collect::<Result<Vec<_>, StoreError>>()?;
    tally(groups)
}

/// Deletes a job, its chunks and records its tombstone, inside `tx`.
async fn drop_job(tx: &mut SqliteConnection, id: JobId, now: i64) -> Result<(), StoreError> {
    let text = id.to_string();
    sqlx::query("DELETE FROM chunks WHERE job_id = ?").bind(&text).execute(&mut *tx).await.map_err(unavailable)?;
    sqlx::query(
        "INSERT OR REPLACE INTO tombstones (id, deleted_at, tenant) SELECT id, ?, tenant FROM jobs WHERE id = ?",
    )
    .bind(now)
    .bind(&text)
    .execute(&mut *tx)
    .await
    .map_err(unavailable)?;
    sqlx::query("DELETE FROM jobs WHERE id = ?").bind(&text).execute(&mut *tx).await.map_err(unavailable)?;
    Ok(())
}

/// Ends the attempts of the running jobs `jobs` (whose owners are dead, or which are being released),
/// inside `tx`, recording each in `report`.
async fn end_attempts(
    tx: &mut SqliteConnection,
    jobs: &[JobId],
    ended: AttemptEnd,
    report: &mut RescueReport,
) -> Result<(), StoreError> {
    let now = now_micros();
    for id in jobs {
        let row = sqlx::query(
            "SELECT j.attempt, j.lost_attempts, j.max_attempts, j.cancel_requested, j.previous_attempts, j.claimed_at, \
             j.owner, i.name FROM jobs j LEFT JOIN instances i ON i.id = j.owner WHERE j.id = ? AND j.status = 'running'",
        )
        .bind(id.to_string())
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { continue };
        let attempt = AttemptRow {
            attempt: row.try_get("attempt").map_err(unavailable)?,
            lost_attempts: row.try_get("lost_attempts").map_err(unavailable)?,
            max_attempts: row.try_get("max_attempts").map_err(unavailable)?,
            cancel_requested: row.try_get("cancel_requested").map_err(unavailable)?,
            previous_attempts: row.try_get("previous_attempts").map_err(unavailable)?,
            claimed_at: opt_time(&row, "claimed_at")?,
            owner: row.try_get::<Option<String>, _>("owner").map_err(unavailable)?.as_deref().map(uuid).transpose()?,
            owner_name: row.try_get("name").map_err(unavailable)?,
        };
        let (next, out) = attempt.end(ended, now)?;
        sqlx::query(
            "UPDATE jobs SET status = ?, lost_attempts = ?, previous_attempts = ?, error = COALESCE(?, error), \
             series_end = ?, finished_at = CASE WHEN ? THEN ? ELSE finished_at END, owner = NULL, progress = 0, \
             eta_s = NULL, chunks = 0, bytes = 0 WHERE id = ?",
        )
        .bind(out.status.as_str())
        .bind(out.lost_attempts)
        .bind(&out.previous_attempts)
        .bind(&out.error)
        .bind(&out.series_end)
        .bind(out.finished)
        .bind(micros(now))
        .bind(id.to_string())
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?;
        sqlx::query("DELETE FROM chunks WHERE job_id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        match next {
            Next::Requeued => report.requeued.push(*id),
            Next::Cancelled => report.cancelled.push(*id),
            Next::Failed(_) => report.failed.push(*id),
        }
    }
    Ok(())
}

/// Which running jobs have lost their instance.
enum Lost {
    /// Every job not run by this instance (the lock file proves every other instance is dead).
    NotOwnedBy(InstanceId),
    /// Every job of this instance (it is leaving).
    OwnedBy(InstanceId),
    /// Every job whose instance has not beaten since this time (us), or is not registered.
    SilentSince(i64),
}

/// The running jobs that lost their instance, inside `tx`.
async fn lost_jobs(tx: &mut SqliteConnection, lost: Lost) -> Result<Vec<JobId>, StoreError> {
    let query = match lost {
        Lost::NotOwnedBy(me) => {
            sqlx::query("SELECT id FROM jobs WHERE status = 'running' AND (owner IS NULL OR owner <> ?)")
                .bind(me.to_string())
        }
        Lost::OwnedBy(me) => {
            sqlx::query("SELECT id FROM jobs WHERE status = 'running' AND owner = ?").bind(me.to_string())
        }
        Lost::SilentSince(deadline) => sqlx::query(
            "SELECT id FROM jobs WHERE status = 'running' AND (owner IS NULL OR owner NOT IN \
             (SELECT id FROM instances WHERE beat_at >= ?))",
        )
        .bind(deadline),
    };
    let rows = query.fetch_all(&mut *tx).await.map_err(unavailable)?;
    rows.iter().map(|r| uuid(&r.try_get::<String, _>("id").map_err(unavailable)?)).collect()
}

#[async_trait::async_trait]
impl Store for SqliteStore {
    fn backend(&self) -> &'static str {
        "sqlite"
    }

    fn hub(&self) -> &Arc<Hub> {
        &self.hub
    }

    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError> {
        let r = &job.record;
        let mut tx = self.begin().await?;
        if let Some(tag) = &r.idempotency {
            let existing =
                sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE tenant = ? AND idempotency_key = ?"))
                    .bind(&r.tenant)
                    .bind(&tag.key)
                    .fetch_optional(&mut *tx)
                    .await
                    .map_err(unavailable)?;
            if let Some(row) = existing {
                return Ok(Inserted::Existing(Box::new(record(&row)?)));
            }
        }
        // Campaign records are bounded by their campaign's limits, not by the shared queue.
        let queued: i64 =
            sqlx::query_scalar("SELECT count(*) FROM jobs WHERE status = 'queued' AND campaign_id IS NULL")
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
        if queued as u64 >= admit.queue_capacity {
            return Ok(Inserted::QueueFull { queued: queued as u64 });
        }
        let tenant_queued: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM jobs WHERE tenant = ? AND status = 'queued' AND campaign_id IS NULL",
        )
        .bind(&r.tenant)
        .fetch_one(&mut *tx)
        .await
        .map_err(unavailable)?;
        if tenant_queued.max(0) as u64 >= admit.tenant_max_queued {
            return Ok(Inserted::TenantQuotaFull { queued: tenant_queued.max(0) as u64 });
        }
        let taken: Option<i64> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = ?")
            .bind(r.id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if taken.is_some() {
            return Err(StoreError::Duplicate(r.id));
        }
        insert_job(&mut tx, &job).await?;
        tx.commit().await.map_err(unavailable)?;
        self.hub.job_queued();
        Ok(Inserted::New)
    }

    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError> {
        let row = sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE id = ?"))
            .bind(id.to_string())
            .fetch_optional(&self.reader)
            .await
            .map_err(unavailable)?;
        match row {
            Some(row) => record(&row),
            None => Err(self.missing(id).await),
        }
    }

    async fn list(&self, query: &ListQuery) -> Result<Page, StoreError> {
        let limit = query.limit.min(10_000);
        let rows = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE (?1 IS NULL OR id < ?1) AND (?2 IS NULL OR status = ?2) AND (?4 IS NULL OR tenant = ?4) \
             ORDER BY id DESC LIMIT ?3"
        ))
        .bind(query.cursor.map(|c| c.to_string()))
        .bind(query.status.map(|s| s.as_str()))
        .bind(limit as i64 + 1)
        .bind(query.tenant.as_deref())
        .fetch_all(&self.reader)
        .await
        .map_err(unavailable)?;
        let more = rows.len() > limit;
        let records = rows.iter().take(limit).map(record).collect::<Result<Vec<_>, _>>()?;
        let next_cursor = if more { records.last().map(|r| r.id) } else { None };
        Ok(Page { records, next_cursor })
    }

    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError> {
        let row =
            sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE tenant = ? AND idempotency_key = ?"))
                .bind(tenant)
                .bind(key)
                .fetch_optional(&self.reader)
                .await
                .map_err(unavailable)?;
        row.as_ref().map(record).transpose()
    }

    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<String> = sqlx::query_scalar("SELECT status FROM jobs WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        let Some(status) = status else {
            drop(tx);
            return Err(self.missing(id).await);
        };
        let now = micros(now_micros());
        let outcome = match super::sql::parse_status(&status)? {
            JobStatus::Queued => {
                let end = to_json(&super::SeriesEnd::Cancelled { samples: 0 })?;
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, finished_at = ?, series_end = ? \
                     WHERE id = ? RETURNING ",
                    job_columns!()
                ))
                .bind(now)
                .bind(end)
                .bind(id.to_string())
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
                CancelOutcome::Cancelled(record(&row)?)
            }
            JobStatus::Running => {
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET cancel_requested = 1 WHERE id = ? RETURNING ",
                    job_columns!()
                ))
                .bind(id.to_string())
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
                CancelOutcome::Stopping(record(&row)?)
            }
            _ => {
                drop_job(&mut tx, id, now).await?;
                CancelOutcome::Deleted
            }
        };
        tx.commit().await.map_err(unavailable)?;
        if matches!(outcome, CancelOutcome::Stopping(_)) {
            self.hub.cancel_requested(id);
        }
        self.wake([id]);
        Ok(outcome)
    }

    async fn delete(&self, id: JobId) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let exists: Option<i64> = sqlx::query_scalar("SELECT 1 FROM jobs WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if exists.is_none() {
            drop(tx);
            return Err(self.missing(id).await);
        }
        drop_job(&mut tx, id, micros(now_micros())).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([id]);
        Ok(())
    }

    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError> {
        let row = sqlx::query(
            "SELECT j.series_end, c.idx, c.start_sample, c.samples, c.channels, c.data FROM jobs j LEFT JOIN chunks c \
             ON c.job_id = j.id AND c.attempt = j.attempt AND c.idx = ? WHERE j.id = ?",
        )
        .bind(to_i64(index))
        .bind(id.to_string())
        .fetch_optional(&self.reader)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Err(self.missing(id).await) };
        if let Some(data) = row.try_get::<Option<Vec<u8>>, _>("data").map_err(unavailable)? {
            let get = |c: &str| row.try_get::<i64, _>(c).map_err(unavailable);
            let chunk = chunk_from_blob(get("idx")?, get("start_sample")?, get("samples")?, get("channels")?, &data)?;
            return Ok(ChunkRead::Chunk(Arc::new(chunk)));
        }
        Ok(match row.try_get::<Option<String>, _>("series_end").map_err(unavailable)? {
            Some(end) => ChunkRead::Ended(super::sql::from_json(&end)?),
            None => ChunkRead::Pending,
        })
    }

    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError> {
        let count: Option<i64> = sqlx::query_scalar("SELECT chunks FROM jobs WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&self.reader)
            .await
            .map_err(unavailable)?;
        match count {
            Some(n) => Ok(n.max(0) as u64),
            None => Err(self.missing(id).await),
        }
    }

    async fn queued_count(&self) -> Result<u64, StoreError> {
        let n: i64 = sqlx::query_scalar("SELECT count(*) FROM jobs WHERE status = 'queued'")
            .fetch_one(&self.reader)
            .await
            .map_err(unavailable)?;
        Ok(n.max(0) as u64)
    }

    async fn stats(&self) -> Result<StoreStats, StoreError> {
        let rows = sqlx::query("SELECT status, count(*) AS n FROM jobs GROUP BY status")
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
        let mut jobs_by_status: Vec<(JobStatus, u64)> = JobStatus::ALL.iter().map(|s| (*s, 0)).collect();
        for row in rows {
            let status = super::sql::parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let n: i64 = row.try_get("n").map_err(unavailable)?;
            if let Some(slot) = jobs_by_status.iter_mut().find(|(s, _)| *s == status) {
                slot.1 = n.max(0) as u64;
            }
        }
        let by_tenant = sqlx::query("SELECT tenant, status, count(*) AS n FROM jobs GROUP BY tenant, status")
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
        let mut jobs_by_tenant = Vec::with_capacity(by_tenant.len());
        for row in by_tenant {
            let status = super::sql::parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let n: i64 = row.try_get("n").map_err(unavailable)?;
            jobs_by_tenant.push((row.try_get::<String, _>("tenant").map_err(unavailable)?, status, n.max(0) as u64));
        }
        let totals = sqlx::query(
            "SELECT (SELECT count(*) FROM chunks) AS chunk_rows, (SELECT COALESCE(sum(bytes), 0) FROM jobs) AS bytes, \
             (SELECT count(*) FROM tombstones) AS tombstones, (SELECT count(*) FROM instances) AS instances",
        )
        .fetch_one(&self.reader)
        .await
        .map_err(unavailable)?;
        let get = |c: &str| totals.try_get::<i64, _>(c).map(|n| n.max(0) as u64).map_err(unavailable);
        Ok(StoreStats {
            jobs_by_status,
            jobs_by_tenant,
            chunk_rows: get("chunk_rows")?,
            signal_bytes: get("bytes")?,
            tombstones: get("tombstones")?,
            instances: get("instances")?,
        })
    }

    async fn register(&self, me: &Instance) -> Result<RescueReport, StoreError> {
        let mut tx = self.begin().await?;
        // The lock file proves no other process has this database open: every other instance is dead,
        // and every running job an orphan of a previous life.
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::NotOwnedBy(me.id)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        report.instances_removed = sqlx::query("DELETE FROM instances WHERE id <> ?")
            .bind(me.id.to_string())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?
            .rows_affected();
        let now = micros(now_micros());
        sqlx::query("INSERT OR REPLACE INTO instances (id, name, slots, started_at, beat_at) VALUES (?, ?, ?, ?, ?)")
            .bind(me.id.to_string())
            .bind(&me.name)
            .bind(i64::from(me.slots))
            .bind(now)
            .bind(now)
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(report)
    }

    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError> {
        let done = sqlx::query("UPDATE instances SET beat_at = ? WHERE id = ?")
            .bind(micros(now_micros()))
            .bind(me.to_string())
            .execute(&self.writer)
            .await
            .map_err(unavailable)?;
        Ok(if done.rows_affected() == 1 { Beat::Alive } else { Beat::Forgotten })
    }

    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::OwnedBy(me)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        sqlx::query("DELETE FROM instances WHERE id = ?")
            .bind(me.to_string())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(())
    }

    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError> {
        let mut tx = self.begin().await?;
        let deadline = micros(now_micros()) - i64::try_from(lease.as_micros()).unwrap_or(i64::MAX);
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::SilentSince(deadline)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        report.instances_removed = sqlx::query("DELETE FROM instances WHERE beat_at < ?")
            .bind(deadline)
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?
            .rows_affected();
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(report)
    }

    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError> {
        let kinds = to_json(&kinds)?;
        let mut tx = self.begin().await?;
        let now = micros(now_micros());
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', attempt = attempt + 1, started_at = COALESCE(started_at, ?1), \
             claimed_at = ?1, owner = ?2, chunks = 0, bytes = 0, progress = 0 \
             WHERE id = (SELECT c.id FROM \
               (SELECT tenant, min(id) AS id, max_running FROM jobs \
                WHERE status = 'queued' AND kind IN (SELECT value FROM json_each(?3)) GROUP BY tenant) c \
               LEFT JOIN (SELECT tenant, count(*) AS n FROM jobs WHERE status = 'running' GROUP BY tenant) r \
                 ON r.tenant = c.tenant \
               LEFT JOIN tenant_turns t ON t.tenant = c.tenant \
               WHERE COALESCE(r.n, 0) < c.max_running \
               ORDER BY COALESCE(t.last_claim_at, 0), c.id LIMIT 1) RETURNING payload, ",
            job_columns!()
        ))
        .bind(now)
        .bind(me.to_string())
        .bind(kinds)
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Ok(None) };
        let payload: String = row.try_get("payload").map_err(unavailable)?;
        let record = record(&row)?;
        sqlx::query(
            "INSERT INTO tenant_turns (tenant, last_claim_at) VALUES (?, ?) \
             ON CONFLICT (tenant) DO UPDATE SET last_claim_at = excluded.last_claim_at",
        )
        .bind(&record.tenant)
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([record.id]);
        Ok(Some(Claimed {
            lease: Lease { job: record.id, attempt: record.attempt, owner: me },
            payload: JobPayload::from_json(super::sql::from_json(&payload)?),
            record,
        }))
    }

    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError> {
        let rows = sqlx::query("SELECT id FROM jobs WHERE owner = ? AND status = 'running' AND cancel_requested = 1")
            .bind(me.to_string())
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
        rows.iter().map(|r| uuid(&r.try_get::<String, _>("id").map_err(unavailable)?)).collect()
    }

    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError> {
        let rows = sqlx::query("SELECT id, attempt FROM jobs WHERE owner = ? AND status = 'running'")
            .bind(me.to_string())
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
        rows.iter()
            .map(|r| {
                let attempt: i64 = r.try_get("attempt").map_err(unavailable)?;
                Ok(Lease {
                    job: uuid(&r.try_get::<String, _>("id").map_err(unavailable)?)?,
                    attempt: u32::try_from(attempt).map_err(|_| StoreError::Corrupt(format!("attempt {attempt}")))?,
                    owner: me,
                })
            })
            .collect()
    }

    async fn ping(&self) -> Result<(), StoreError> {
        // The writer's connection: a file locked by another process past the busy timeout, or a
        // full disk, shows on writes; a read says the file is there and readable.
        sqlx::query("SELECT 1").execute(&self.writer).await.map_err(unavailable)?;
        Ok(())
    }

    async fn write(
        &self,
        lease: &Lease,
        chunks: &[StoredChunk],
        progress: Option<ProgressUpdate>,
    ) -> Result<(), StoreError> {
        let fenced = StoreError::Fenced { job: lease.job, attempt: lease.attempt };
        let bytes: u64 = chunks.iter().map(StoredChunk::bytes).sum();
        let mut tx = self.begin().await?;
        let (fraction, eta) = progress.map_or((None, None), |p| (Some(p.fraction), p.eta_s));
        let stored: Option<i64> = sqlx::query_scalar(
            "UPDATE jobs SET chunks = chunks + ?1, bytes = bytes + ?2, \
             eta_s = CASE WHEN ?3 IS NOT NULL AND ?3 > progress THEN ?4 ELSE eta_s END, \
             progress = CASE WHEN ?3 IS NOT NULL AND ?3 > progress THEN ?3 ELSE progress END \
             WHERE id = ?5 AND attempt = ?6 AND owner = ?7 AND status = 'running' RETURNING chunks",
        )
        .bind(chunks.len() as i64)
        .bind(to_i64(bytes))
        .bind(fraction)
        .bind(eta)
        .bind(lease.job.to_string())
        .bind(i64::from(lease.attempt))
        .bind(lease.owner.to_string())
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(stored) = stored else { return Err(fenced) };
        let first = stored - chunks.len() as i64;
        for (k, chunk) in chunks.iter().enumerate() {
            if chunk.index != (first + k as i64) as u64 {
                return Err(StoreError::Corrupt(format!(
                    "chunk {} of job {} written out of order (next is {})",
                    chunk.index,
                    lease.job,
                    first + k as i64
                )));
            }
            sqlx::query(
                "INSERT INTO chunks (job_id, attempt, idx, start_sample, samples, channels, data) VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(lease.job.to_string())
            .bind(i64::from(lease.attempt))
            .bind(to_i64(chunk.index))
            .bind(to_i64(chunk.start_sample))
            .bind(chunk.len() as i64)
            .bind(chunk.samples.len() as i64)
            .bind(chunk_blob(chunk))
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        }
        tx.commit().await.map_err(unavailable)?;
        self.wake([lease.job]);
        Ok(())
    }

    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError> {
        let mut tx = self.begin().await?;
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = ?1, finished_at = ?2, eta_s = NULL, solver = ?3, summary = ?4, error = ?5, \
             series_end = ?6, owner = NULL, progress = CASE WHEN ?1 = 'succeeded' THEN 1.0 ELSE progress END \
             WHERE id = ?7 AND attempt = ?8 AND owner = ?9 AND status = 'running' RETURNING ",
            job_columns!()
        ))
        .bind(finish.status.as_str())
        .bind(micros(now_micros()))
        .bind(to_json(&finish.solver)?)
        .bind(finish.summary.as_ref().map(to_json).transpose()?)
        .bind(finish.error.as_ref().map(to_json).transpose()?)
        .bind(to_json(&finish.end)?)
        .bind(lease.job.to_string())
        .bind(i64::from(lease.attempt))
        .bind(lease.owner.to_string())
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Err(StoreError::Fenced { job: lease.job, attempt: lease.attempt }) };
        let record = record(&row)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([lease.job]);
        Ok(record)
    }

    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let held: Option<i64> =
            sqlx::query_scalar("SELECT 1 FROM jobs WHERE id = ? AND attempt = ? AND owner = ? AND status = 'running'")
                .bind(lease.job.to_string())
                .bind(i64::from(lease.attempt))
                .bind(lease.owner.to_string())
                .fetch_optional(&mut *tx)
                .await
                .map_err(unavailable)?;
        if held.is_none() {
            return Err(StoreError::Fenced { job: lease.job, attempt: lease.attempt });
        }
        let mut report = RescueReport::default();
        end_attempts(&mut tx, &[lease.job], why, &mut report).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(())
    }

    async fn expire(&self, retention: &Retention) -> Result<u64, StoreError> {
        let mut deleted = 0u64;
        loop {
            // Campaign records go with their campaign: retention neither counts nor deletes them.
            let totals = sqlx::query(
                "SELECT count(*) AS jobs, COALESCE(sum(bytes), 0) AS bytes FROM jobs WHERE campaign_id IS NULL",
            )
            .fetch_one(&self.reader)
            .await
            .map_err(unavailable)?;
            let (mut jobs, mut bytes) = (
                totals.try_get::<i64, _>("jobs").map_err(unavailable)?.max(0) as u64,
                totals.try_get::<i64, _>("bytes").map_err(unavailable)?.max(0) as u64,
            );
            let oldest = sqlx::query(
                "SELECT id, finished_at, bytes FROM jobs WHERE finished_at IS NOT NULL AND campaign_id IS NULL AND \
                 status IN ('succeeded', 'failed', 'cancelled') ORDER BY finished_at, id LIMIT ?",
            )
            .bind(i64::from(retention.batch.max(1)))
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
            let cutoff =
                retention.max_age.map(|age| micros(now_micros()) - i64::try_from(age.as_micros()).unwrap_or(i64::MAX));
            let mut doomed = Vec::new();
            for row in &oldest {
                let finished_at: i64 = row.try_get("finished_at").map_err(unavailable)?;
                let job_bytes = row.try_get::<i64, _>("bytes").map_err(unavailable)?.max(0) as u64;
                let too_old = cutoff.is_some_and(|c| finished_at < c);
                if !(too_old || jobs > retention.max_jobs || bytes > retention.max_bytes) {
                    break;
                }
                doomed.push(uuid(&row.try_get::<String, _>("id").map_err(unavailable)?)?);
                jobs -= 1;
                bytes = bytes.saturating_sub(job_bytes);
            }
            if doomed.is_empty() {
                break;
            }
            let mut tx = self.begin().await?;
            let now = micros(now_micros());
            for id in &doomed {
                drop_job(&mut tx, *id, now).await?;
            }
            tx.commit().await.map_err(unavailable)?;
            deleted += doomed.len() as u64;
            self.wake(doomed.iter().copied());
            if doomed.len() < oldest.len() || (oldest.len() as u32) < retention.batch.max(1) {
                break;
            }
        }
        sqlx::query(
            "DELETE FROM tombstones WHERE id IN (SELECT id FROM tombstones ORDER BY deleted_at DESC LIMIT -1 OFFSET ?)",
        )
        .bind(to_i64(MAX_TOMBSTONES))
        .execute(&self.writer)
        .await
        .map_err(unavailable)?;
        Ok(deleted)
    }

    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError> {
        sqlx::query_scalar("SELECT tenant FROM tombstones WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&self.reader)
            .await
            .map_err(unavailable)
    }

    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError> {
        let q = &key.quotas;
        sqlx::query(
            "INSERT INTO api_keys (id, tenant, role, name, secret_sha256, created_at, revoked_at, max_queued, \
             max_running, requests_per_s, burst) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&key.id)
        .bind(&key.tenant)
        .bind(key.role.as_str())
        .bind(&key.name)
        .bind(&key.secret_sha256)
        .bind(micros(key.created_at))
        .bind(key.revoked_at.map(micros))
        .bind(q.max_queued_jobs.map(to_i64))
        .bind(q.max_running_jobs.map(to_i64))
        .bind(q.requests_per_s)
        .bind(q.burst.map(to_i64))
        .execute(&self.writer)
        .await
        .map_err(|e| {
            if is_unique_violation(&e) {
                StoreError::Corrupt(format!("key id {} exists", key.id))
            } else {
                unavailable(e)
            }
        })?;
        Ok(())
    }

    async fn key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        let row = sqlx::query(concat!("SELECT ", key_columns!(), " FROM api_keys WHERE id = ?"))
            .bind(id)
            .fetch_optional(&self.reader)
            .await
            .map_err(unavailable)?;
        row.as_ref().map(key_record).transpose()
    }

    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        let rows = sqlx::query(concat!("SELECT ", key_columns!(), " FROM api_keys ORDER BY created_at, id"))
            .fetch_all(&self.reader)
            .await
            .map_err(unavailable)?;
        rows.iter().map(key_record).collect()
    }

    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        let row = sqlx::query(concat!(
            "UPDATE api_keys SET revoked_at = COALESCE(revoked_at, ?) WHERE id = ? RETURNING ",
            key_columns!()
        ))
        .bind(micros(now_micros()))
        .bind(id)
        .fetch_optional(&self.writer)
        .await
        .map_err(unavailable)?;
        row.as_ref().map(key_record).transpose()
    }

    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let taken: Option<i64> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = ?")
            .bind(campaign.id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if taken.is_some() {
            return Err(StoreError::Duplicate(campaign.id));
        }
        let inserted =
            sqlx::query(concat!("INSERT INTO campaigns (", campaign_columns!(), ") VALUES (?, ?, ?, ?, ?, ?, ?)"))
                .bind(campaign.id.to_string())
                .bind(&campaign.tenant)
                .bind(&campaign.kind)
                .bind(micros(campaign.created_at))
                .bind(i64::from(campaign.records))
                .bind(campaign.cancel_requested)
                .bind(to_json(&campaign.document)?)
                .execute(&mut *tx)
                .await;
        match inserted {
            Ok(_) => {}
            Err(e) if is_unique_violation(&e) => return Err(StoreError::Duplicate(campaign.id)),
            Err(e) => return Err(unavailable(e)),
        }
        for row in &records {
            insert_job(&mut tx, row).await?;
        }
        tx.commit().await.map_err(unavailable)?;
        self.hub.job_queued();
        Ok(())
    }

    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError> {
        let mut conn = self.reader.acquire().await.map_err(unavailable)?;
        let row = sqlx::query(concat!("SELECT ", campaign_columns!(), " FROM campaigns WHERE id = ?"))
            .bind(id.to_string())
            .fetch_optional(&mut *conn)
            .await
            .map_err(unavailable)?;
        let Some(row) = row else {
            let gone: Option<i64> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = ?")
                .bind(id.to_string())
                .fetch_optional(&mut *conn)
                .await
                .map_err(unavailable)?;
            return Err(if gone.is_some() { StoreError::CampaignGone(id) } else { StoreError::NoCampaign(id) });
        };
        let campaign = campaign_record(&row)?;
        Ok((campaign, campaign_tally(&mut conn, id).await?))
    }

    async fn list_campaigns(&self, query: &CampaignQuery) -> Result<CampaignPage, StoreError> {
        let limit = query.limit.min(10_000);
        let mut conn = self.reader.acquire().await.map_err(unavailable)?;
        let rows = sqlx::query(concat!(
            "SELECT ",
            campaign_columns!(),
            " FROM campaigns WHERE (?1 IS NULL OR id < ?1) AND (?3 IS NULL OR tenant = ?3) ORDER BY id DESC LIMIT ?2"
        ))
        .bind(query.cursor.map(|c| c.to_string()))
        .bind(limit as i64 + 1)
        .bind(query.tenant.as_deref())
        .fetch_all(&mut *conn)
        .await
        .map_err(unavailable)?;
        let more = rows.len() > limit;
        let mut campaigns = Vec::new();
        for row in rows.iter().take(limit) {
            let campaign = campaign_record(row)?;
            let tally = campaign_tally(&mut conn, campaign.id).await?;
            campaigns.push((campaign, tally));
        }
        let next_cursor = if more { campaigns.last().map(|(c, _)| c.id) } else { None };
        Ok(CampaignPage { campaigns, next_cursor })
    }

    async fn campaign_records(&self, id: CampaignId, from: u32, limit: u32) -> Result<Vec<JobRecord>, StoreError> {
        self.campaign(id).await?;
        let rows = sqlx::query(concat!(
            "SELECT ",
            job_columns!(),
            " FROM jobs WHERE campaign_id = ? AND campaign_index >= ? ORDER BY campaign_index LIMIT ?"
        ))
        .bind(id.to_string())
        .bind(i64::from(from))
        .bind(i64::from(limit))
        .fetch_all(&self.reader)
        .await
        .map_err(unavailable)?;
        rows.iter().map(record).collect()
    }

    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        let mut tx = self.begin().await?;
        let tenant: Option<String> = sqlx::query_scalar("SELECT tenant FROM campaigns WHERE id = ?")
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if tenant.is_none() {
            drop(tx);
            return Err(self.campaign(id).await.err().unwrap_or(StoreError::NoCampaign(id)));
        }
        let rows = sqlx::query("SELECT id, status, cancel_requested FROM jobs WHERE campaign_id = ?")
            .bind(id.to_string())
            .fetch_all(&mut *tx)
            .await
            .map_err(unavailable)?;
        let mut records = Vec::with_capacity(rows.len());
        for row in &rows {
            let job = uuid(&row.try_get::<String, _>("id").map_err(unavailable)?)?;
            let status = super::sql::parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let asked: bool = row.try_get("cancel_requested").map_err(unavailable)?;
            records.push((job, status, asked));
        }
        let now = micros(now_micros());
        if records.iter().all(|(_, status, _)| status.is_terminal()) {
            for (job, _, _) in &records {
                drop_job(&mut tx, *job, now).await?;
            }
            sqlx::query("INSERT OR REPLACE INTO tombstones (id, deleted_at, tenant) SELECT id, ?, tenant FROM campaigns WHERE id = ?")
                .bind(now)
                .bind(id.to_string())
                .execute(&mut *tx)
                .await
                .map_err(unavailable)?;
            sqlx::query("DELETE FROM campaigns WHERE id = ?")
                .bind(id.to_string())
                .execute(&mut *tx)
                .await
                .map_err(unavailable)?;
            tx.commit().await.map_err(unavailable)?;
            self.wake(records.iter().map(|(job, _, _)| *job));
            return Ok(CampaignCancel::Deleted);
        }
        sqlx::query("UPDATE campaigns SET cancel_requested = 1 WHERE id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        let end = to_json(&super::SeriesEnd::Cancelled { samples: 0 })?;
        let cancelled = sqlx::query(
            "UPDATE jobs SET status = 'cancelled', cancel_requested = 1, finished_at = ?, series_end = ? \
             WHERE campaign_id = ? AND status = 'queued'",
        )
        .bind(now)
        .bind(end)
        .bind(id.to_string())
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?
        .rows_affected();
        let stopping: Vec<JobId> = records
            .iter()
            .filter(|(_, status, asked)| *status == JobStatus::Running && !asked)
            .map(|(job, _, _)| *job)
            .collect();
        sqlx::query("UPDATE jobs SET cancel_requested = 1 WHERE campaign_id = ? AND status = 'running'")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        for job in &stopping {
            self.hub.cancel_requested(*job);
        }
        self.wake(records.iter().map(|(job, _, _)| *job));
        Ok(CampaignCancel::Stopping { cancelled, stopping: stopping.len() as u64 })
    }
}

fn key_record(row: &SqliteRow) -> Result<KeyRecord, StoreError> {
    super::sql::key_record(row, |row| {
        Ok((from_micros(row.try_get("created_at").map_err(unavailable)?)?, opt_time(row, "revoked_at")?))
    })
}
