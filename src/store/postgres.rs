//! The PostgreSQL store: any number of replicas on one database, which is their only coordinator.
//! Claims take the oldest queued row with `FOR UPDATE SKIP LOCKED`, so replicas never wait on each
//! other's claims; leases are judged by the database's clock (`now()`), so replica clocks may differ.
//! Every committed change sends `NOTIFY` with the job id only (payloads cap at 8000 bytes); one
//! `LISTEN` connection per replica feeds its in-process [`Hub`], and followers poll as a fallback.

use super::guard::Backoff;
use super::rescue::Next;
use super::sql::{
    AttemptRow, CampaignRow, JobRow, TallyGroup, View, campaign_columns, chunk_blob, chunk_from_blob, from_json,
    is_unique_violation, job_columns, key_columns, parse_status, tally, to_i64, to_json, unavailable,
};
use super::{
    Admit, AttemptEnd, Beat, CampaignCancel, CampaignId, CampaignPage, CampaignQuery, CampaignRecord, CampaignTally,
    CancelOutcome, ChunkRead, Claimed, Finish, Hub, Inserted, Instance, InstanceId, JobId, JobPayload, JobRecord,
    JobStatus, KeyRecord, Lease, ListQuery, MAX_TOMBSTONES, NewJobRow, OpenError, Page, ProgressUpdate, RescueReport,
    Retention, SeriesEnd, Store, StoreError, StoreStats, StoredChunk, Timeouts, now_micros,
};
use sqlx::postgres::{PgConnectOptions, PgListener, PgPoolOptions, PgRow};
use sqlx::{PgConnection, PgPool, Row};
use std::str::FromStr;
use std::sync::{Arc, Weak};
use std::time::Duration;

/// NOTIFY channels: a job changed (payload: its id), a job was queued, a cancellation was asked (id).
const JOB_CHANNEL: &str = "spall_job";
const QUEUE_CHANNEL: &str = "spall_queue";
const CANCEL_CHANNEL: &str = "spall_cancel";

/// The store on a PostgreSQL database.
pub struct PostgresStore {
    pool: PgPool,
    hub: Arc<Hub>,
    listener: tokio::task::JoinHandle<()>,
}

impl Drop for PostgresStore {
    fn drop(&mut self) {
        self.listener.abort();
    }
}

fn job_row(row: &PgRow) -> Result<JobRow, StoreError> {
    Ok(JobRow {
        id: row.try_get("id").map_err(unavailable)?,
        kind: row.try_get("kind").map_err(unavailable)?,
        tenant: row.try_get("tenant").map_err(unavailable)?,
        campaign_id: row.try_get("campaign_id").map_err(unavailable)?,
        campaign_index: row.try_get("campaign_index").map_err(unavailable)?,
        status: row.try_get("status").map_err(unavailable)?,
        created_at: row.try_get("created_at").map_err(unavailable)?,
        started_at: row.try_get("started_at").map_err(unavailable)?,
        finished_at: row.try_get("finished_at").map_err(unavailable)?,
        progress: row.try_get("progress").map_err(unavailable)?,
        eta_s: row.try_get("eta_s").map_err(unavailable)?,
        cancel_requested: row.try_get("cancel_requested").map_err(unavailable)?,
        attempt: row.try_get("attempt").map_err(unavailable)?,
        view: row.try_get("view").map_err(unavailable)?,
        summary: row.try_get("summary").map_err(unavailable)?,
        error: row.try_get("error").map_err(unavailable)?,
        solver: row.try_get("solver").map_err(unavailable)?,
        previous_attempts: row.try_get("previous_attempts").map_err(unavailable)?,
        idempotency_key: row.try_get("idempotency_key").map_err(unavailable)?,
        idempotency_sha256: row.try_get("idempotency_sha256").map_err(unavailable)?,
    })
}

fn record(row: &PgRow) -> Result<JobRecord, StoreError> {
    job_row(row)?.into_record()
}

async fn notify(tx: &mut PgConnection, channel: &'static str, payload: String) -> Result<(), StoreError> {
    sqlx::query("SELECT pg_notify($1, $2)").bind(channel).bind(payload).execute(&mut *tx).await.map_err(unavailable)?;
    Ok(())
}

/// How long the notification connection may stay quiet before it is checked with a round trip (a
/// black-holed connection sends no error; without the check it would wait for notifications forever).
const LISTEN_CHECK: Duration = Duration::from_secs(5);

/// Feeds `hub` from this replica's one LISTEN connection until the store is dropped; reconnects on loss
/// with capped exponential backoff (notifications sent meanwhile are lost: followers poll), logging
/// once when it is lost and once when it is back.
async fn listen(pool: PgPool, hub: Weak<Hub>, deadline: Duration) {
    let mut backoff = Backoff::new(Duration::from_millis(200), Duration::from_secs(5));
    let mut lost_since: Option<std::time::Instant> = None;
    loop {
        let connect = async {
            let mut listener = PgListener::connect_with(&pool).await?;
            listener.listen_all([JOB_CHANNEL, QUEUE_CHANNEL, CANCEL_CHANNEL]).await?;
            Ok::<_, sqlx::Error>(listener)
        };
        let why = match tokio::time::timeout(deadline, connect).await {
            Ok(Ok(mut listener)) => {
                if let Some(since) = lost_since.take() {
                    tracing::info!(lost_s = since.elapsed().as_secs_f64(), "notifications restored");
                }
                backoff.reset();
                loop {
                    tokio::select! {
                        notification = listener.recv() => {
                            let notification = match notification {
                                Ok(n) => n,
                                Err(e) => break e.to_string(),
                            };
                            let Some(hub) = hub.upgrade() else { return };
                            let id = JobId::parse_str(notification.payload()).ok();
                            match (notification.channel(), id) {
                                (JOB_CHANNEL, Some(id)) => hub.job_changed(id),
                                (CANCEL_CHANNEL, Some(id)) => hub.cancel_requested(id),
                                (QUEUE_CHANNEL, _) => hub.job_queued(),
                                _ => {}
                            }
                        }
                        () = tokio::time::sleep(LISTEN_CHECK) => {
                            if hub.strong_count() == 0 {
                                return;
                            }
                            let check = sqlx::query("SELECT 1").execute(&mut listener);
                            match tokio::time::timeout(deadline, check).await {
                                Ok(Ok(_)) => {}
                                Ok(Err(e)) => break e.to_string(),
                                Err(_) => break format!("no answer within {:.1} s", deadline.as_secs_f64()),
                            }
                        }
                    }
                }
            }
            Ok(Err(e)) => e.to_string(),
            Err(_) => format!("no connection within {:.1} s", deadline.as_secs_f64()),
        };
        if hub.strong_count() == 0 {
            return;
        }
        if lost_since.is_none() {
            lost_since = Some(std::time::Instant::now());
            tracing::warn!(error = %why, "the notification connection is lost; reconnecting (followers poll meanwhile)");
        } else {
            tracing::debug!(error = %why, "the notification connection is still lost");
        }
        tokio::time::sleep(backoff.next_delay()).await;
    }
}

/// Which running jobs have lost their instance.
enum Lost<'a> {
    /// The jobs of earlier lives of the instance named so (other ids).
    PreviousLivesOf(&'a str, InstanceId),
    /// Every job of this instance (it is leaving).
    OwnedBy(InstanceId),
    /// Every job whose instance has not beaten within this many seconds, or is not registered.
    SilentFor(f64),
}

async fn lost_jobs(tx: &mut PgConnection, lost: Lost<'_>) -> Result<Vec<JobId>, StoreError> {
    let query = match lost {
        Lost::PreviousLivesOf(name, me) => sqlx::query(
            "SELECT j.id FROM jobs j JOIN instances i ON i.id = j.owner WHERE j.status = 'running' AND i.name = $1 \
             AND i.id <> $2 FOR UPDATE OF j",
        )
        .bind(name)
        .bind(me),
        Lost::OwnedBy(me) => {
            sqlx::query("SELECT id FROM jobs WHERE status = 'running' AND owner = $1 FOR UPDATE").bind(me)
        }
        Lost::SilentFor(lease_s) => sqlx::query(
            "SELECT id FROM jobs WHERE status = 'running' AND (owner IS NULL OR owner NOT IN \
             (SELECT id FROM instances WHERE beat_at >= now() - make_interval(secs => $1))) FOR UPDATE SKIP LOCKED",
        )
        .bind(lease_s),
    };
    let rows = query.fetch_all(&mut *tx).await.map_err(unavailable)?;
    rows.iter().map(|r| r.try_get::<JobId, _>("id").map_err(unavailable)).collect()
}

/// Ends the attempts of the running jobs `jobs`, inside `tx`, recording each in `report`.
async fn end_attempts(
    tx: &mut PgConnection,
    jobs: &[JobId],
    ended: AttemptEnd,
    report: &mut RescueReport,
) -> Result<(), StoreError> {
    let now = now_micros();
    for id in jobs {
        let row = sqlx::query(
            "SELECT j.attempt, j.lost_attempts, j.max_attempts, j.cancel_requested, j.previous_attempts, j.claimed_at, \
             j.owner, i.name FROM jobs j LEFT JOIN instances i ON i.id = j.owner WHERE j.id = $1 AND j.status = 'running'",
        )
        .bind(id)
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
            claimed_at: row.try_get("claimed_at").map_err(unavailable)?,
            owner: row.try_get("owner").map_err(unavailable)?,
            owner_name: row.try_get("name").map_err(unavailable)?,
        };
        let (next, out) = attempt.end(ended, now)?;
        sqlx::query(
            "UPDATE jobs SET status = $1, lost_attempts = $2, previous_attempts = $3, error = COALESCE($4, error), \
             series_end = $5, finished_at = CASE WHEN $6 THEN $7 ELSE finished_at END, owner = NULL, progress = 0, \
             eta_s = NULL, chunks = 0, bytes = 0 WHERE id = $8",
        )
        .bind(out.status.as_str())
        .bind(out.lost_attempts)
        .bind(&out.previous_attempts)
        .bind(&out.error)
        .bind(&out.series_end)
        .bind(out.finished)
        .bind(now)
        .bind(id)
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?;
        sqlx::query("DELETE FROM chunks WHERE job_id = $1").bind(id).execute(&mut *tx).await.map_err(unavailable)?;
        notify(tx, JOB_CHANNEL, id.to_string()).await?;
        match next {
            Next::Requeued => report.requeued.push(*id),
            Next::Cancelled => report.cancelled.push(*id),
            Next::Failed(_) => report.failed.push(*id),
        }
    }
    if !report.requeued.is_empty() {
        notify(tx, QUEUE_CHANNEL, String::new()).await?;
    }
    Ok(())
}

/// Inserts a queued job row inside `tx`; the database's answer as is (a unique violation means the id
/// or the tenant's idempotency key is taken), after the row's JSON encoded.
async fn insert_job(
    tx: &mut PgConnection,
    job: &NewJobRow,
) -> Result<Result<sqlx::postgres::PgQueryResult, sqlx::Error>, StoreError> {
    let r = &job.record;
    Ok(sqlx::query(
        "INSERT INTO jobs (id, kind, tenant, campaign_id, campaign_index, status, created_at, progress, \
         cancel_requested, attempt, max_attempts, payload, view, solver, previous_attempts, idempotency_key, \
         idempotency_sha256, max_running) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18)",
    )
    .bind(r.id)
    .bind(&r.kind)
    .bind(&r.tenant)
    .bind(r.campaign.as_ref().map(|c| c.id))
    .bind(r.campaign.as_ref().map(|c| i64::from(c.index)))
    .bind(r.status.as_str())
    .bind(r.created_at)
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
    .await)
}

fn campaign_record(row: &PgRow) -> Result<CampaignRecord, StoreError> {
    CampaignRow {
        id: row.try_get("id").map_err(unavailable)?,
        tenant: row.try_get("tenant").map_err(unavailable)?,
        kind: row.try_get("kind").map_err(unavailable)?,
        created_at: row.try_get("created_at").map_err(unavailable)?,
        records: row.try_get("records").map_err(unavailable)?,
        cancel_requested: row.try_get("cancel_requested").map_err(unavailable)?,
        document: row.try_get("document").map_err(unavailable)?,
    }
    .into_record()
}

/// How the campaign's records stand.
async fn campaign_tally(conn: &mut PgConnection, id: CampaignId) -> Result<CampaignTally, StoreError> {
    let rows = sqlx::query(
        "SELECT status, count(*) AS n, COALESCE(sum(progress), 0)::float8 AS progress, min(started_at) AS first_started, \
         max(finished_at) AS last_finished FROM jobs WHERE campaign_id = $1 GROUP BY status",
    )
    .bind(id)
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
                first_started_at: row.try_get("first_started").map_err(unavailable)?,
                last_finished_at: row.try_get("last_finished").map_err(unavailable)?,
            })
        })
        .collect::<Result<Vec<_>, StoreError>>()?;
    tally(groups)
}

/// Deletes a job, its chunks and records its tombstone, inside `tx`.
async fn drop_job(tx: &mut PgConnection, id: JobId) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM chunks WHERE job_id = $1").bind(id).execute(&mut *tx).await.map_err(unavailable)?;
    sqlx::query(
        "INSERT INTO tombstones (id, deleted_at, tenant) SELECT id, $2, tenant FROM jobs WHERE id = $1 \
         ON CONFLICT (id) DO NOTHING",
    )
    .bind(id)
    .bind(now_micros())
    .execute(&mut *tx)
    .await
    .map_err(unavailable)?;
    sqlx::query("DELETE FROM jobs WHERE id = $1").bind(id).execute(&mut *tx).await.map_err(unavailable)?;
    notify(tx, JOB_CHANNEL, id.to_string()).await
}

impl PostgresStore {
    /// Connects to `url` (a `postgres://` URL; `?options=-c%20search_path%3Dname` picks a schema) with a
    /// pool of `pool_size` connections plus the listener's, and applies the migrations; the default
    /// [`Timeouts`].
    pub async fn open(url: &str, pool_size: u32) -> Result<Self, OpenError> {
        Self::open_with(url, pool_size, Timeouts::default()).await
    }

    /// [`Self::open`] with `timeouts`: a connection is waited for `timeouts.acquire` at most, a
    /// statement runs `timeouts.statement` at most (the server cancels it then).
    pub async fn open_with(url: &str, pool_size: u32, timeouts: Timeouts) -> Result<Self, OpenError> {
        let db = |e: sqlx::Error| OpenError::Database { backend: "postgres", reason: e.to_string() };
        let statement_ms = timeouts.statement.as_millis().max(1).to_string();
        let options = PgConnectOptions::from_str(url).map_err(db)?.options([("statement_timeout", statement_ms)]);
        let pool = PgPoolOptions::new()
            .max_connections(pool_size.max(1) + 1)
            .acquire_timeout(timeouts.acquire)
            .connect_with(options)
            .await
            .map_err(db)?;
        sqlx::migrate!("migrations/postgres")
            .run(&pool)
            .await
            .map_err(|e| OpenError::Database { backend: "postgres", reason: format!("migration: {e}") })?;
        let hub = Arc::new(Hub::default());
        let listener = tokio::spawn(listen(pool.clone(), Arc::downgrade(&hub), timeouts.operation()));
        Ok(Self { pool, hub, listener })
    }

    async fn begin(&self) -> Result<sqlx::Transaction<'static, sqlx::Postgres>, StoreError> {
        self.pool.begin().await.map_err(unavailable)
    }

    async fn missing(&self, id: JobId) -> StoreError {
        match sqlx::query("SELECT 1 FROM tombstones WHERE id = $1").bind(id).fetch_optional(&self.pool).await {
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

#[async_trait::async_trait]
impl Store for PostgresStore {
    fn backend(&self) -> &'static str {
        "postgres"
    }

    fn hub(&self) -> &Arc<Hub> {
        &self.hub
    }

    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError> {
        let r = &job.record;
        let find_existing = async |conn: &mut PgConnection| -> Result<Option<JobRecord>, StoreError> {
            let Some(tag) = &r.idempotency else { return Ok(None) };
            let row = sqlx::query(concat!(
                "SELECT ",
                job_columns!(),
                " FROM jobs WHERE tenant = $1 AND idempotency_key = $2"
            ))
            .bind(&r.tenant)
            .bind(&tag.key)
            .fetch_optional(&mut *conn)
            .await
            .map_err(unavailable)?;
            row.as_ref().map(record).transpose()
        };
        let mut tx = self.begin().await?;
        if let Some(existing) = find_existing(&mut tx).await? {
            return Ok(Inserted::Existing(Box::new(existing)));
        }
        // Concurrent inserts on other replicas may overshoot the capacity by their number: the queue bound
        // is a guard against runaway submission, not an exact count.
        // Campaign records are bounded by their campaign's limits, not by the shared queue.
        let queued: i64 =
            sqlx::query_scalar("SELECT count(*) FROM jobs WHERE status = 'queued' AND campaign_id IS NULL")
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
        if queued.max(0) as u64 >= admit.queue_capacity {
            return Ok(Inserted::QueueFull { queued: queued.max(0) as u64 });
        }
        let tenant_queued: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM jobs WHERE tenant = $1 AND status = 'queued' AND campaign_id IS NULL",
        )
        .bind(&r.tenant)
        .fetch_one(&mut *tx)
        .await
        .map_err(unavailable)?;
        if tenant_queued.max(0) as u64 >= admit.tenant_max_queued {
            return Ok(Inserted::TenantQuotaFull { queued: tenant_queued.max(0) as u64 });
        }
        let taken: Option<i32> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = $1")
            .bind(r.id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if taken.is_some() {
            return Err(StoreError::Duplicate(r.id));
        }
        let inserted = insert_job(&mut tx, &job).await?;
        match inserted {
            Ok(_) => {}
            Err(e) if is_unique_violation(&e) => {
                // Another replica inserted the same key meanwhile: the job is theirs.
                drop(tx);
                let mut conn = self.pool.acquire().await.map_err(unavailable)?;
                return match find_existing(&mut conn).await? {
                    Some(existing) => Ok(Inserted::Existing(Box::new(existing))),
                    None => Err(StoreError::Duplicate(r.id)),
                };
            }
            Err(e) => return Err(unavailable(e)),
        }
        notify(&mut tx, QUEUE_CHANNEL, String::new()).await?;
        tx.commit().await.map_err(unavailable)?;
        self.hub.job_queued();
        Ok(Inserted::New)
    }

    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError> {
        let row = sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE id = $1"))
            .bind(id)
            .fetch_optional(&self.pool)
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
            " FROM jobs WHERE ($1::uuid IS NULL OR id < $1) AND ($2::text IS NULL OR status = $2) \
             AND ($4::text IS NULL OR tenant = $4) ORDER BY id DESC LIMIT $3"
        ))
        .bind(query.cursor)
        .bind(query.status.map(|s| s.as_str()))
        .bind(limit as i64 + 1)
        .bind(query.tenant.as_deref())
        .fetch_all(&self.pool)
        .await
        .map_err(unavailable)?;
        let more = rows.len() > limit;
        let records = rows.iter().take(limit).map(record).collect::<Result<Vec<_>, _>>()?;
        let next_cursor = if more { records.last().map(|r| r.id) } else { None };
        Ok(Page { records, next_cursor })
    }

    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError> {
        let row =
            sqlx::query(concat!("SELECT ", job_columns!(), " FROM jobs WHERE tenant = $1 AND idempotency_key = $2"))
                .bind(tenant)
                .bind(key)
                .fetch_optional(&self.pool)
                .await
                .map_err(unavailable)?;
        row.as_ref().map(record).transpose()
    }

    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.begin().await?;
        let status: Option<String> = sqlx::query_scalar("SELECT status FROM jobs WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        let Some(status) = status else {
            drop(tx);
            return Err(self.missing(id).await);
        };
        let outcome = match parse_status(&status)? {
            JobStatus::Queued => {
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET status = 'cancelled', cancel_requested = true, finished_at = $1, series_end = $2 \
                     WHERE id = $3 RETURNING ",
                    job_columns!()
                ))
                .bind(now_micros())
                .bind(to_json(&SeriesEnd::Cancelled { samples: 0 })?)
                .bind(id)
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
                notify(&mut tx, JOB_CHANNEL, id.to_string()).await?;
                CancelOutcome::Cancelled(record(&row)?)
            }
            JobStatus::Running => {
                let row = sqlx::query(concat!(
                    "UPDATE jobs SET cancel_requested = true WHERE id = $1 RETURNING ",
                    job_columns!()
                ))
                .bind(id)
                .fetch_one(&mut *tx)
                .await
                .map_err(unavailable)?;
                notify(&mut tx, CANCEL_CHANNEL, id.to_string()).await?;
                notify(&mut tx, JOB_CHANNEL, id.to_string()).await?;
                CancelOutcome::Stopping(record(&row)?)
            }
            _ => {
                drop_job(&mut tx, id).await?;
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
        let exists: Option<i32> = sqlx::query_scalar("SELECT 1 FROM jobs WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if exists.is_none() {
            drop(tx);
            return Err(self.missing(id).await);
        }
        drop_job(&mut tx, id).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([id]);
        Ok(())
    }

    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError> {
        let row = sqlx::query(
            "SELECT j.series_end, c.idx, c.start_sample, c.samples, c.channels, c.data FROM jobs j LEFT JOIN chunks c \
             ON c.job_id = j.id AND c.attempt = j.attempt AND c.idx = $1 WHERE j.id = $2",
        )
        .bind(to_i64(index))
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Err(self.missing(id).await) };
        if let Some(data) = row.try_get::<Option<Vec<u8>>, _>("data").map_err(unavailable)? {
            let get = |c: &str| row.try_get::<i64, _>(c).map_err(unavailable);
            let chunk = chunk_from_blob(get("idx")?, get("start_sample")?, get("samples")?, get("channels")?, &data)?;
            return Ok(ChunkRead::Chunk(Arc::new(chunk)));
        }
        Ok(match row.try_get::<Option<String>, _>("series_end").map_err(unavailable)? {
            Some(end) => ChunkRead::Ended(from_json(&end)?),
            None => ChunkRead::Pending,
        })
    }

    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError> {
        let count: Option<i64> = sqlx::query_scalar("SELECT chunks FROM jobs WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(unavailable)?;
        match count {
            Some(n) => Ok(n.max(0) as u64),
            None => Err(self.missing(id).await),
        }
    }

    async fn queued_count(&self) -> Result<u64, StoreError> {
        let n: i64 = sqlx::query_scalar("SELECT count(*) FROM jobs WHERE status = 'queued'")
            .fetch_one(&self.pool)
            .await
            .map_err(unavailable)?;
        Ok(n.max(0) as u64)
    }

    async fn stats(&self) -> Result<StoreStats, StoreError> {
        let rows = sqlx::query("SELECT status, count(*) AS n FROM jobs GROUP BY status")
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
        let mut jobs_by_status: Vec<(JobStatus, u64)> = JobStatus::ALL.iter().map(|s| (*s, 0)).collect();
        for row in rows {
            let status = parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let n: i64 = row.try_get("n").map_err(unavailable)?;
            if let Some(slot) = jobs_by_status.iter_mut().find(|(s, _)| *s == status) {
                slot.1 = n.max(0) as u64;
            }
        }
        let by_tenant = sqlx::query("SELECT tenant, status, count(*) AS n FROM jobs GROUP BY tenant, status")
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
        let mut jobs_by_tenant = Vec::with_capacity(by_tenant.len());
        for row in by_tenant {
            let status = parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let n: i64 = row.try_get("n").map_err(unavailable)?;
            jobs_by_tenant.push((row.try_get::<String, _>("tenant").map_err(unavailable)?, status, n.max(0) as u64));
        }
        let totals = sqlx::query(
            "SELECT (SELECT count(*) FROM chunks) AS chunk_rows, (SELECT COALESCE(sum(bytes), 0)::bigint FROM jobs) \
             AS bytes, (SELECT count(*) FROM tombstones) AS tombstones, (SELECT count(*) FROM instances) AS instances",
        )
        .fetch_one(&self.pool)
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
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::PreviousLivesOf(&me.name, me.id)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        report.instances_removed = sqlx::query("DELETE FROM instances WHERE name = $1 AND id <> $2")
            .bind(&me.name)
            .bind(me.id)
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?
            .rows_affected();
        sqlx::query(
            "INSERT INTO instances (id, name, slots, started_at, beat_at) VALUES ($1, $2, $3, now(), now()) \
             ON CONFLICT (id) DO UPDATE SET beat_at = now()",
        )
        .bind(me.id)
        .bind(&me.name)
        .bind(i64::from(me.slots))
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(report)
    }

    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError> {
        let done = sqlx::query("UPDATE instances SET beat_at = now() WHERE id = $1")
            .bind(me)
            .execute(&self.pool)
            .await
            .map_err(unavailable)?;
        Ok(if done.rows_affected() == 1 { Beat::Alive } else { Beat::Forgotten })
    }

    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::OwnedBy(me)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        sqlx::query("DELETE FROM instances WHERE id = $1").bind(me).execute(&mut *tx).await.map_err(unavailable)?;
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(())
    }

    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError> {
        let lease_s = lease.as_secs_f64();
        let mut tx = self.begin().await?;
        let mut report = RescueReport::default();
        let lost = lost_jobs(&mut tx, Lost::SilentFor(lease_s)).await?;
        end_attempts(&mut tx, &lost, AttemptEnd::InstanceLost, &mut report).await?;
        report.instances_removed = sqlx::query(
            "DELETE FROM instances WHERE id IN (SELECT id FROM instances WHERE beat_at < now() - \
             make_interval(secs => $1) FOR UPDATE SKIP LOCKED)",
        )
        .bind(lease_s)
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?
        .rows_affected();
        tx.commit().await.map_err(unavailable)?;
        self.wake_report(&report);
        Ok(report)
    }

    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError> {
        let kinds: Vec<String> = kinds.iter().map(|k| k.to_string()).collect();
        let mut tx = self.begin().await?;
        let now = now_micros();
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = 'running', attempt = attempt + 1, started_at = COALESCE(started_at, $1), \
             claimed_at = $1, owner = $2, chunks = 0, bytes = 0, progress = 0 \
             WHERE id = (SELECT j.id FROM jobs j \
               LEFT JOIN (SELECT tenant, count(*) AS n FROM jobs WHERE status = 'running' GROUP BY tenant) r \
                 ON r.tenant = j.tenant \
               LEFT JOIN tenant_turns t ON t.tenant = j.tenant \
               WHERE j.status = 'queued' AND j.kind = ANY($3) AND COALESCE(r.n, 0) < j.max_running \
               ORDER BY t.last_claim_at NULLS FIRST, j.id LIMIT 1 FOR UPDATE OF j SKIP LOCKED) RETURNING payload, ",
            job_columns!()
        ))
        .bind(now)
        .bind(me)
        .bind(&kinds)
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Ok(None) };
        let payload: String = row.try_get("payload").map_err(unavailable)?;
        let record = record(&row)?;
        sqlx::query(
            "INSERT INTO tenant_turns (tenant, last_claim_at) VALUES ($1, $2) \
             ON CONFLICT (tenant) DO UPDATE SET last_claim_at = GREATEST(tenant_turns.last_claim_at, excluded.last_claim_at)",
        )
        .bind(&record.tenant)
        .bind(now)
        .execute(&mut *tx)
        .await
        .map_err(unavailable)?;
        notify(&mut tx, JOB_CHANNEL, record.id.to_string()).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([record.id]);
        Ok(Some(Claimed {
            lease: Lease { job: record.id, attempt: record.attempt, owner: me },
            payload: JobPayload::from_json(from_json(&payload)?),
            record,
        }))
    }

    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError> {
        let rows = sqlx::query("SELECT id FROM jobs WHERE owner = $1 AND status = 'running' AND cancel_requested")
            .bind(me)
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
        rows.iter().map(|r| r.try_get::<JobId, _>("id").map_err(unavailable)).collect()
    }

    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError> {
        let rows = sqlx::query("SELECT id, attempt FROM jobs WHERE owner = $1 AND status = 'running'")
            .bind(me)
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
        rows.iter()
            .map(|r| {
                let attempt: i64 = r.try_get("attempt").map_err(unavailable)?;
                Ok(Lease {
                    job: r.try_get("id").map_err(unavailable)?,
                    attempt: u32::try_from(attempt).map_err(|_| StoreError::Corrupt(format!("attempt {attempt}")))?,
                    owner: me,
                })
            })
            .collect()
    }

    async fn ping(&self) -> Result<(), StoreError> {
        sqlx::query("SELECT 1").execute(&self.pool).await.map_err(unavailable)?;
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
        let (fraction, eta) = progress.map_or((None, None), |p| (Some(p.fraction), p.eta_s));
        let mut tx = self.begin().await?;
        let stored: Option<i64> = sqlx::query_scalar(
            "UPDATE jobs SET chunks = chunks + $1, bytes = bytes + $2, \
             eta_s = CASE WHEN $3::float8 IS NOT NULL AND $3 > progress THEN $4 ELSE eta_s END, \
             progress = CASE WHEN $3::float8 IS NOT NULL AND $3 > progress THEN $3 ELSE progress END \
             WHERE id = $5 AND attempt = $6 AND owner = $7 AND status = 'running' RETURNING chunks",
        )
        .bind(chunks.len() as i64)
        .bind(to_i64(bytes))
        .bind(fraction)
        .bind(eta)
        .bind(lease.job)
        .bind(i64::from(lease.attempt))
        .bind(lease.owner)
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
                "INSERT INTO chunks (job_id, attempt, idx, start_sample, samples, channels, data) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7)",
            )
            .bind(lease.job)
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
        notify(&mut tx, JOB_CHANNEL, lease.job.to_string()).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([lease.job]);
        Ok(())
    }

    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError> {
        let mut tx = self.begin().await?;
        let row = sqlx::query(concat!(
            "UPDATE jobs SET status = $1, finished_at = $2, eta_s = NULL, solver = $3, summary = $4, error = $5, \
             series_end = $6, owner = NULL, progress = CASE WHEN $1 = 'succeeded' THEN 1.0 ELSE progress END \
             WHERE id = $7 AND attempt = $8 AND owner = $9 AND status = 'running' RETURNING ",
            job_columns!()
        ))
        .bind(finish.status.as_str())
        .bind(now_micros())
        .bind(to_json(&finish.solver)?)
        .bind(finish.summary.as_ref().map(to_json).transpose()?)
        .bind(finish.error.as_ref().map(to_json).transpose()?)
        .bind(to_json(&finish.end)?)
        .bind(lease.job)
        .bind(i64::from(lease.attempt))
        .bind(lease.owner)
        .fetch_optional(&mut *tx)
        .await
        .map_err(unavailable)?;
        let Some(row) = row else { return Err(StoreError::Fenced { job: lease.job, attempt: lease.attempt }) };
        let record = record(&row)?;
        notify(&mut tx, JOB_CHANNEL, lease.job.to_string()).await?;
        tx.commit().await.map_err(unavailable)?;
        self.wake([lease.job]);
        Ok(record)
    }

    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let held: Option<i32> = sqlx::query_scalar(
            "SELECT 1 FROM jobs WHERE id = $1 AND attempt = $2 AND owner = $3 AND status = 'running' FOR UPDATE",
        )
        .bind(lease.job)
        .bind(i64::from(lease.attempt))
        .bind(lease.owner)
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
                "SELECT count(*) AS jobs, COALESCE(sum(bytes), 0)::bigint AS bytes FROM jobs WHERE campaign_id IS NULL",
            )
            .fetch_one(&self.pool)
            .await
            .map_err(unavailable)?;
            let (mut jobs, mut bytes) = (
                totals.try_get::<i64, _>("jobs").map_err(unavailable)?.max(0) as u64,
                totals.try_get::<i64, _>("bytes").map_err(unavailable)?.max(0) as u64,
            );
            let oldest = sqlx::query(
                "SELECT id, ($1::float8 IS NOT NULL AND finished_at < now() - make_interval(secs => $1)) AS too_old, \
                 bytes FROM jobs WHERE finished_at IS NOT NULL AND campaign_id IS NULL AND \
                 status IN ('succeeded', 'failed', 'cancelled') ORDER BY finished_at, id LIMIT $2",
            )
            .bind(retention.max_age.map(|a| a.as_secs_f64()))
            .bind(i64::from(retention.batch.max(1)))
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
            let mut doomed = Vec::new();
            for row in &oldest {
                let too_old: bool = row.try_get("too_old").map_err(unavailable)?;
                let job_bytes = row.try_get::<i64, _>("bytes").map_err(unavailable)?.max(0) as u64;
                if !(too_old || jobs > retention.max_jobs || bytes > retention.max_bytes) {
                    break;
                }
                doomed.push(row.try_get::<JobId, _>("id").map_err(unavailable)?);
                jobs -= 1;
                bytes = bytes.saturating_sub(job_bytes);
            }
            if doomed.is_empty() {
                break;
            }
            let mut tx = self.begin().await?;
            for id in &doomed {
                drop_job(&mut tx, *id).await?;
            }
            tx.commit().await.map_err(unavailable)?;
            deleted += doomed.len() as u64;
            self.wake(doomed.iter().copied());
            if doomed.len() < oldest.len() || (oldest.len() as u32) < retention.batch.max(1) {
                break;
            }
        }
        sqlx::query(
            "DELETE FROM tombstones WHERE id IN (SELECT id FROM tombstones ORDER BY deleted_at DESC OFFSET $1)",
        )
        .bind(to_i64(MAX_TOMBSTONES))
        .execute(&self.pool)
        .await
        .map_err(unavailable)?;
        Ok(deleted)
    }

    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError> {
        sqlx::query_scalar("SELECT tenant FROM tombstones WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(unavailable)
    }

    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError> {
        let q = &key.quotas;
        sqlx::query(
            "INSERT INTO api_keys (id, tenant, role, name, secret_sha256, created_at, revoked_at, max_queued, \
             max_running, requests_per_s, burst) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)",
        )
        .bind(&key.id)
        .bind(&key.tenant)
        .bind(key.role.as_str())
        .bind(&key.name)
        .bind(&key.secret_sha256)
        .bind(key.created_at)
        .bind(key.revoked_at)
        .bind(q.max_queued_jobs.map(to_i64))
        .bind(q.max_running_jobs.map(to_i64))
        .bind(q.requests_per_s)
        .bind(q.burst.map(to_i64))
        .execute(&self.pool)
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
        let row = sqlx::query(concat!("SELECT ", key_columns!(), " FROM api_keys WHERE id = $1"))
            .bind(id)
            .fetch_optional(&self.pool)
            .await
            .map_err(unavailable)?;
        row.as_ref().map(key_record).transpose()
    }

    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        let rows = sqlx::query(concat!("SELECT ", key_columns!(), " FROM api_keys ORDER BY created_at, id"))
            .fetch_all(&self.pool)
            .await
            .map_err(unavailable)?;
        rows.iter().map(key_record).collect()
    }

    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        let row = sqlx::query(concat!(
            "UPDATE api_keys SET revoked_at = COALESCE(revoked_at, $1) WHERE id = $2 RETURNING ",
            key_columns!()
        ))
        .bind(now_micros())
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(unavailable)?;
        row.as_ref().map(key_record).transpose()
    }

    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError> {
        let mut tx = self.begin().await?;
        let taken: Option<i32> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = $1")
            .bind(campaign.id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if taken.is_some() {
            return Err(StoreError::Duplicate(campaign.id));
        }
        let inserted = sqlx::query(concat!(
            "INSERT INTO campaigns (",
            campaign_columns!(),
            ") VALUES ($1, $2, $3, $4, $5, $6, $7)"
        ))
        .bind(campaign.id)
        .bind(&campaign.tenant)
        .bind(&campaign.kind)
        .bind(campaign.created_at)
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
            match insert_job(&mut tx, row).await? {
                Ok(_) => {}
                Err(e) if is_unique_violation(&e) => return Err(StoreError::Duplicate(row.record.id)),
                Err(e) => return Err(unavailable(e)),
            }
        }
        notify(&mut tx, QUEUE_CHANNEL, String::new()).await?;
        tx.commit().await.map_err(unavailable)?;
        self.hub.job_queued();
        Ok(())
    }

    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError> {
        let mut conn = self.pool.acquire().await.map_err(unavailable)?;
        let row = sqlx::query(concat!("SELECT ", campaign_columns!(), " FROM campaigns WHERE id = $1"))
            .bind(id)
            .fetch_optional(&mut *conn)
            .await
            .map_err(unavailable)?;
        let Some(row) = row else {
            let gone: Option<i32> = sqlx::query_scalar("SELECT 1 FROM tombstones WHERE id = $1")
                .bind(id)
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
        let mut conn = self.pool.acquire().await.map_err(unavailable)?;
        let rows = sqlx::query(concat!(
            "SELECT ",
            campaign_columns!(),
            " FROM campaigns WHERE ($1::uuid IS NULL OR id < $1) AND ($3::text IS NULL OR tenant = $3) \
             ORDER BY id DESC LIMIT $2"
        ))
        .bind(query.cursor)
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
            " FROM jobs WHERE campaign_id = $1 AND campaign_index >= $2 ORDER BY campaign_index LIMIT $3"
        ))
        .bind(id)
        .bind(i64::from(from))
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await
        .map_err(unavailable)?;
        rows.iter().map(record).collect()
    }

    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        let mut tx = self.begin().await?;
        // The campaign row locked: two cancellations (or a cancellation and a delete) take turns.
        let tenant: Option<String> = sqlx::query_scalar("SELECT tenant FROM campaigns WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await
            .map_err(unavailable)?;
        if tenant.is_none() {
            drop(tx);
            return Err(self.campaign(id).await.err().unwrap_or(StoreError::NoCampaign(id)));
        }
        let rows = sqlx::query("SELECT id, status, cancel_requested FROM jobs WHERE campaign_id = $1 FOR UPDATE")
            .bind(id)
            .fetch_all(&mut *tx)
            .await
            .map_err(unavailable)?;
        let mut records = Vec::with_capacity(rows.len());
        for row in &rows {
            let job: JobId = row.try_get("id").map_err(unavailable)?;
            let status = parse_status(&row.try_get::<String, _>("status").map_err(unavailable)?)?;
            let asked: bool = row.try_get("cancel_requested").map_err(unavailable)?;
            records.push((job, status, asked));
        }
        if records.iter().all(|(_, status, _)| status.is_terminal()) {
            for (job, _, _) in &records {
                drop_job(&mut tx, *job).await?;
            }
            sqlx::query(
                "INSERT INTO tombstones (id, deleted_at, tenant) SELECT id, $2, tenant FROM campaigns WHERE id = $1 \
                 ON CONFLICT (id) DO NOTHING",
            )
            .bind(id)
            .bind(now_micros())
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
            sqlx::query("DELETE FROM campaigns WHERE id = $1").bind(id).execute(&mut *tx).await.map_err(unavailable)?;
            tx.commit().await.map_err(unavailable)?;
            self.wake(records.iter().map(|(job, _, _)| *job));
            return Ok(CampaignCancel::Deleted);
        }
        sqlx::query("UPDATE campaigns SET cancel_requested = true WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await
            .map_err(unavailable)?;
        let end = to_json(&SeriesEnd::Cancelled { samples: 0 })?;
        let cancelled: Vec<JobId> = sqlx::query_scalar(
            "UPDATE jobs SET status = 'cancelled', cancel_requested = true, finished_at = $2, series_end = $3 \
             WHERE campaign_id = $1 AND status = 'queued' RETURNING id",
        )
        .bind(id)
        .bind(now_micros())
        .bind(end)
        .fetch_all(&mut *tx)
        .await
        .map_err(unavailable)?;
        let stopping: Vec<JobId> = sqlx::query_scalar(
            "UPDATE jobs SET cancel_requested = true WHERE campaign_id = $1 AND status = 'running' \
             AND NOT cancel_requested RETURNING id",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await
        .map_err(unavailable)?;
        for job in &stopping {
            notify(&mut tx, CANCEL_CHANNEL, job.to_string()).await?;
        }
        for job in cancelled.iter().chain(&stopping) {
            notify(&mut tx, JOB_CHANNEL, job.to_string()).await?;
        }
        tx.commit().await.map_err(unavailable)?;
        for job in &stopping {
            self.hub.cancel_requested(*job);
        }
        self.wake(cancelled.iter().chain(&stopping).copied());
        Ok(CampaignCancel::Stopping { cancelled: cancelled.len() as u64, stopping: stopping.len() as u64 })
    }
}

fn key_record(row: &PgRow) -> Result<KeyRecord, StoreError> {
    super::sql::key_record(row, |row| {
        Ok((row.try_get("created_at").map_err(unavailable)?, row.try_get("revoked_at").map_err(unavailable)?))
    })
}
