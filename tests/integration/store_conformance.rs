//! One conformance suite for the three store backends: every test runs against memory, SQLite and
//! PostgreSQL (the last when `SPALL_TEST_DATABASE_URL` is set; `.ci/run` sets it and requires it).
//! What it pins: records round-trip exactly; idempotency keys per tenant; the shared queue capacity;
//! claims FIFO by kind, each job to one claimer; chunks per attempt, in order; every worker write fenced
//! by its lease; rescue of silent instances up to `max_attempts`; release at shutdown; cancellation;
//! retention by count, bytes and age with tombstones; notifications across replicas; per-tenant
//! queued quotas, round-robin claims across tenants with running caps, tenants in listings and
//! tombstones; API keys stored as hashes and revoked.

use crate::common::stores::{Backend, TestStore, fresh};
use crate::per_backend;
use spall::store::{
    Admit, AttemptEnd, Beat, CampaignCancel, CampaignLink, CampaignQuery, CampaignRecord, CampaignTally, CancelOutcome,
    ChunkRead, Finish, IdempotencyTag, Inserted, Instance, JobFailure, JobId, JobPayload, JobRecord, JobStatus,
    KeyRecord, Lease, ListQuery, NewJobRow, ProgressUpdate, QuotaOverrides, Retention, Role, SeriesEnd, SeriesPlan,
    SolverTotals, Store, StoreError, StoredChunk,
};
use std::sync::Arc;
use std::time::Duration;

per_backend!(
    a_record_round_trips_exactly_and_lists_newest_first,
    idempotency_keys_belong_to_a_tenant,
    the_queue_capacity_is_shared,
    claims_are_fifo_by_kind_and_take_each_job_once,
    chunks_are_stored_in_order_and_the_end_closes_the_signal,
    a_stale_attempts_writes_are_refused_and_change_nothing,
    a_job_fails_once_its_attempts_are_lost_naming_them,
    a_restarted_instance_rescues_its_previous_lifes_jobs_at_once,
    a_released_job_runs_again_and_its_history_says_why,
    cancellation_of_queued_running_and_finished_jobs,
    retention_deletes_the_oldest_finished_jobs_first_and_leaves_tombstones,
    concurrent_claimers_take_each_job_exactly_once,
    a_tenant_at_its_queued_quota_is_refused_and_another_is_not,
    claims_take_turns_across_tenants_and_keep_running_caps,
    listings_and_tombstones_keep_their_tenant,
    keys_are_stored_as_hashes_listed_and_revoked,
    a_campaign_and_its_records_are_committed_together_and_tallied,
    campaign_records_pass_the_queue_bound_and_retention,
    a_campaign_is_cancelled_then_deleted_with_its_records,
);

/// No running cap (the quota tests set their own).
const UNLIMITED: u64 = 1_000_000;

fn admit(queue_capacity: u64) -> Admit {
    Admit { queue_capacity, tenant_max_queued: u64::MAX }
}

fn of_tenant(tenant: &str) -> JobRecord {
    JobRecord { tenant: tenant.into(), ..record("simulation") }
}

/// A queued row of `record`: three attempts, no running cap.
fn row_of(record: JobRecord) -> NewJobRow {
    NewJobRow { record, payload: JobPayload::encode(&0).unwrap(), max_attempts: 3, max_running: UNLIMITED }
}

async fn insert_for(store: &dyn Store, record: &JobRecord, max_running: u64) {
    let row =
        NewJobRow { record: record.clone(), payload: JobPayload::encode(&0).unwrap(), max_attempts: 3, max_running };
    assert_eq!(store.insert(row, admit(1000)).await.unwrap(), Inserted::New);
    // Distinct creation times, so "oldest" is well defined on every backend.
    tokio::time::sleep(Duration::from_millis(2)).await;
}

fn plan(samples: u64) -> SeriesPlan {
    SeriesPlan {
        channels: vec!["accel_x".into(), "accel_y".into()],
        units: vec!["m/s^2".into(), "m/s^2".into()],
        sample_rate_hz: 25600.0,
        total_samples: samples,
    }
}

fn record(kind: &str) -> JobRecord {
    JobRecord {
        request: serde_json::json!({"operating": {"shaft_speed_rpm": 2100.000000001, "radial_load_n": 12000},
            "output": {"duration_s": 0.1}, "z": [1e-300, -0.0, 0.1234567890123]}),
        fault_frequencies: serde_json::json!({"bpfo_hz": 107.9085, "bpfi_hz": 172.0915}),
        run: serde_json::json!({"time_step_s": 9.765625e-7}),
        ..JobRecord::queued(kind, plan(1000))
    }
}

async fn insert(store: &dyn Store, record: &JobRecord, max_attempts: u32) {
    let row = NewJobRow {
        record: record.clone(),
        payload: JobPayload::encode(&"data").unwrap(),
        max_attempts,
        max_running: UNLIMITED,
    };
    assert_eq!(store.insert(row, admit(1000)).await.unwrap(), Inserted::New);
}

async fn instance(store: &dyn Store, name: &str) -> Instance {
    let me = Instance { id: uuid::Uuid::now_v7(), name: name.into(), slots: 2 };
    store.register(&me).await.unwrap();
    me
}

fn chunk(index: u64, n: usize, value: f32) -> StoredChunk {
    StoredChunk { index, start_sample: index * n as u64, samples: vec![vec![value; n], vec![-value; n]] }
}

fn finish_ok(samples: u64) -> Finish {
    Finish {
        status: JobStatus::Succeeded,
        end: SeriesEnd::Complete { samples },
        solver: SolverTotals { steps: 40 * samples, newton_iterations: 80 * samples, max_iterations_per_step: 3 },
        summary: Some(serde_json::json!({"accel_y": {"rms": 1.25}})),
        error: None,
    }
}

/// Makes every registered instance silent past a zero lease and rescues their jobs.
async fn lose_everyone(store: &dyn Store) -> spall::store::RescueReport {
    tokio::time::sleep(Duration::from_millis(5)).await;
    store.rescue(Duration::ZERO).await.unwrap()
}

async fn a_record_round_trips_exactly_and_lists_newest_first(t: TestStore) -> TestStore {
    let s = &*t.store;
    let mut records = Vec::new();
    for i in 0..5 {
        let mut r = record("simulation");
        r.idempotency = (i == 2).then(|| IdempotencyTag::new("key-2", b"{\"a\":1}"));
        insert(s, &r, 3).await;
        records.push(r);
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    for r in &records {
        assert_eq!(&s.get(r.id).await.unwrap(), r, "{:?} round-trips exactly", t.backend);
    }
    let first = s.list(&ListQuery { limit: 2, cursor: None, status: None, tenant: None }).await.unwrap();
    assert_eq!(first.records.iter().map(|r| r.id).collect::<Vec<_>>(), vec![records[4].id, records[3].id]);
    assert_eq!(first.next_cursor, Some(records[3].id));
    let second = s.list(&ListQuery { limit: 2, cursor: first.next_cursor, status: None, tenant: None }).await.unwrap();
    assert_eq!(second.records.iter().map(|r| r.id).collect::<Vec<_>>(), vec![records[2].id, records[1].id]);
    let last = s.list(&ListQuery { limit: 2, cursor: second.next_cursor, status: None, tenant: None }).await.unwrap();
    assert_eq!((last.records.len(), last.next_cursor), (1, None));
    let none =
        s.list(&ListQuery { limit: 9, cursor: None, status: Some(JobStatus::Running), tenant: None }).await.unwrap();
    assert!(none.records.is_empty());
    let unknown = JobId::now_v7();
    assert_eq!(s.get(unknown).await.unwrap_err(), StoreError::NotFound(unknown));
    let stats = s.stats().await.unwrap();
    assert_eq!(stats.jobs_by_status.iter().find(|(st, _)| *st == JobStatus::Queued).unwrap().1, 5);
    t
}

async fn idempotency_keys_belong_to_a_tenant(t: TestStore) -> TestStore {
    let s = &*t.store;
    let mut a = record("simulation");
    a.idempotency = Some(IdempotencyTag::new("nightly", b"body"));
    insert(s, &a, 3).await;
    let mut again = record("simulation");
    again.idempotency = a.idempotency.clone();
    let row = NewJobRow {
        record: again.clone(),
        payload: JobPayload::encode(&1).unwrap(),
        max_attempts: 3,
        max_running: UNLIMITED,
    };
    match s.insert(row, admit(1000)).await.unwrap() {
        Inserted::Existing(held) => assert_eq!(held.id, a.id),
        other => panic!("{other:?}"),
    }
    let mut other_tenant = again.clone();
    other_tenant.id = JobId::now_v7();
    other_tenant.tenant = "acme".into();
    insert(s, &other_tenant, 3).await;
    assert_eq!(s.find_by_idempotency_key("default", "nightly").await.unwrap().unwrap().id, a.id);
    assert_eq!(s.find_by_idempotency_key("acme", "nightly").await.unwrap().unwrap().id, other_tenant.id);
    assert!(s.find_by_idempotency_key("nobody", "nightly").await.unwrap().is_none());
    assert_eq!(a.idempotency.as_ref().unwrap().body_sha256.len(), 64, "SHA-256 in hex");
    t
}

async fn the_queue_capacity_is_shared(t: TestStore) -> TestStore {
    let s = &*t.store;
    for _ in 0..2 {
        let row = row_of(record("simulation"));
        assert_eq!(s.insert(row, admit(2)).await.unwrap(), Inserted::New);
    }
    let row = row_of(record("simulation"));
    assert_eq!(s.insert(row, admit(2)).await.unwrap(), Inserted::QueueFull { queued: 2 });
    assert_eq!(s.queued_count().await.unwrap(), 2);
    // A claimed job no longer waits: its place is free.
    let me = instance(s, "a").await;
    s.claim(me.id, &["simulation"]).await.unwrap().unwrap();
    let row = row_of(record("simulation"));
    assert_eq!(s.insert(row, admit(2)).await.unwrap(), Inserted::New);
    t
}

async fn claims_are_fifo_by_kind_and_take_each_job_once(t: TestStore) -> TestStore {
    let s = &*t.store;
    let (a, b, c) = (record("x"), record("y"), record("x"));
    for r in [&a, &b, &c] {
        insert(s, r, 3).await;
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    let me = instance(s, "worker").await;
    let first = s.claim(me.id, &["x"]).await.unwrap().unwrap();
    assert_eq!(first.lease, Lease { job: a.id, attempt: 1, owner: me.id });
    assert_eq!((first.record.status, first.record.attempt), (JobStatus::Running, 1));
    assert!(first.record.started_at.is_some());
    assert_eq!(first.payload.decode::<String>().unwrap(), "data");
    assert_eq!(s.claim(me.id, &["x"]).await.unwrap().unwrap().lease.job, c.id);
    assert!(s.claim(me.id, &["x"]).await.unwrap().is_none(), "each job is claimed once");
    assert_eq!(s.claim(me.id, &["x", "y"]).await.unwrap().unwrap().lease.job, b.id);
    assert_eq!(s.get(a.id).await.unwrap().status, JobStatus::Running);
    t
}

async fn chunks_are_stored_in_order_and_the_end_closes_the_signal(t: TestStore) -> TestStore {
    let s = &*t.store;
    let r = record("simulation");
    insert(s, &r, 3).await;
    let me = instance(s, "w").await;
    let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    assert!(matches!(s.read_chunk(r.id, 0).await.unwrap(), ChunkRead::Pending));
    let progress = ProgressUpdate { fraction: 0.5, eta_s: Some(1.5) };
    s.write(&lease, &[chunk(0, 300, 1.5), chunk(1, 300, 2.5)], Some(progress)).await.unwrap();
    s.write(&lease, &[chunk(2, 400, f32::MIN_POSITIVE)], None).await.unwrap();
    let out_of_order = s.write(&lease, &[chunk(7, 10, 0.0)], None).await;
    assert!(matches!(out_of_order, Err(StoreError::Corrupt(_))), "{out_of_order:?}");
    assert_eq!(s.chunk_count(r.id).await.unwrap(), 3);
    let ChunkRead::Chunk(c) = s.read_chunk(r.id, 1).await.unwrap() else { panic!("chunk 1") };
    assert_eq!((c.index, c.start_sample, c.len()), (1, 300, 300));
    assert_eq!((c.samples[0][0], c.samples[1][299]), (2.5, -2.5));
    let ChunkRead::Chunk(c) = s.read_chunk(r.id, 2).await.unwrap() else { panic!("chunk 2") };
    assert_eq!(c.samples[0][0].to_bits(), f32::MIN_POSITIVE.to_bits());
    assert!(matches!(s.read_chunk(r.id, 3).await.unwrap(), ChunkRead::Pending));
    let running = s.get(r.id).await.unwrap();
    assert_eq!((running.progress, running.eta_s), (0.5, Some(1.5)));
    let done = s.finish(&lease, finish_ok(1000)).await.unwrap();
    assert_eq!((done.status, done.progress, done.eta_s), (JobStatus::Succeeded, 1.0, None));
    assert_eq!(done.solver.max_iterations_per_step, 3);
    assert_eq!(done.summary, Some(serde_json::json!({"accel_y": {"rms": 1.25}})));
    assert!(matches!(s.read_chunk(r.id, 3).await.unwrap(), ChunkRead::Ended(SeriesEnd::Complete { samples: 1000 })));
    assert_eq!(s.get(r.id).await.unwrap(), done);
    let stats = s.stats().await.unwrap();
    assert_eq!((stats.chunk_rows, stats.signal_bytes), (3, 2 * 4 * 1000));
    t
}

async fn a_stale_attempts_writes_are_refused_and_change_nothing(t: TestStore) -> TestStore {
    let s = &*t.store;
    let r = record("simulation");
    insert(s, &r, 3).await;
    let a = instance(s, "replica-a").await;
    let stale = s.claim(a.id, &["simulation"]).await.unwrap().unwrap().lease;
    s.write(&stale, &[chunk(0, 100, 9.0)], None).await.unwrap();
    // Replica a goes silent; the sweep requeues its job and replica b takes it as attempt 2.
    let report = lose_everyone(s).await;
    assert_eq!(report.requeued, vec![r.id]);
    let b = instance(s, "replica-b").await;
    let fresh = s.claim(b.id, &["simulation"]).await.unwrap().unwrap().lease;
    assert_eq!(fresh.attempt, 2);
    assert!(matches!(s.read_chunk(r.id, 0).await.unwrap(), ChunkRead::Pending), "the dead attempt's chunk is gone");
    // The forged write of the stale attempt: refused, nothing stored, nothing ended.
    let fenced = StoreError::Fenced { job: r.id, attempt: 1 };
    assert_eq!(s.write(&stale, &[chunk(0, 100, 9.0)], None).await.unwrap_err(), fenced);
    let progress = Some(ProgressUpdate { fraction: 0.9, eta_s: None });
    assert_eq!(s.write(&stale, &[], progress).await.unwrap_err(), fenced);
    assert_eq!(s.finish(&stale, finish_ok(100)).await.unwrap_err(), fenced);
    assert_eq!(s.release(&stale, AttemptEnd::ReleasedAtShutdown).await.unwrap_err(), fenced);
    let forged_owner = Lease { owner: a.id, ..fresh };
    assert_eq!(
        s.write(&forged_owner, &[chunk(0, 100, 9.0)], None).await.unwrap_err(),
        StoreError::Fenced { job: r.id, attempt: 2 },
        "the right attempt number from the wrong instance is refused too"
    );
    let now = s.get(r.id).await.unwrap();
    assert_eq!((now.status, now.attempt, now.progress), (JobStatus::Running, 2, 0.0));
    assert_eq!(s.chunk_count(r.id).await.unwrap(), 0);
    // The live attempt writes and finishes.
    s.write(&fresh, &[chunk(0, 100, 1.0)], None).await.unwrap();
    let ChunkRead::Chunk(c) = s.read_chunk(r.id, 0).await.unwrap() else { panic!() };
    assert_eq!(c.samples[0][0], 1.0, "the live attempt's data, not the dead one's");
    s.finish(&fresh, finish_ok(100)).await.unwrap();
    let done = s.get(r.id).await.unwrap();
    assert_eq!(done.previous_attempts.len(), 1);
    assert_eq!(done.previous_attempts[0].ended, AttemptEnd::InstanceLost);
    assert_eq!(done.previous_attempts[0].instance, "replica-a");
    assert_eq!(s.heartbeat(a.id).await.unwrap(), Beat::Forgotten, "the silent instance was removed");
    assert_eq!(s.heartbeat(b.id).await.unwrap(), Beat::Alive);
    t
}

async fn a_job_fails_once_its_attempts_are_lost_naming_them(t: TestStore) -> TestStore {
    let s = &*t.store;
    let r = record("simulation");
    insert(s, &r, 2).await;
    for n in 1..=2 {
        let me = instance(s, &format!("doomed-{n}")).await;
        assert_eq!(s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease.attempt, n);
        let report = lose_everyone(s).await;
        assert_eq!(if n == 1 { &report.requeued } else { &report.failed }, &vec![r.id]);
    }
    let failed = s.get(r.id).await.unwrap();
    assert_eq!(failed.status, JobStatus::Failed);
    match failed.error {
        Some(JobFailure::AttemptsExhausted { attempts, message }) => {
            assert_eq!(attempts, 2);
            assert!(
                message.contains("attempt 1 on doomed-1") && message.contains("attempt 2 on doomed-2"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(s.read_chunk(r.id, 0).await.unwrap(), ChunkRead::Ended(SeriesEnd::Failed { .. })));
    t
}

async fn a_restarted_instance_rescues_its_previous_lifes_jobs_at_once(t: TestStore) -> TestStore {
    let s = &*t.store;
    let r = record("simulation");
    insert(s, &r, 3).await;
    let first_life = instance(s, "host-1:8080").await;
    s.claim(first_life.id, &["simulation"]).await.unwrap().unwrap();
    // The process is killed and starts again under the same name: no lease to wait for.
    let second_life = Instance { id: uuid::Uuid::now_v7(), name: "host-1:8080".into(), slots: 2 };
    let report = s.register(&second_life).await.unwrap();
    assert_eq!(report.requeued, vec![r.id]);
    assert_eq!(s.get(r.id).await.unwrap().status, JobStatus::Queued);
    assert_eq!(s.claim(second_life.id, &["simulation"]).await.unwrap().unwrap().lease.attempt, 2);
    t
}

async fn a_released_job_runs_again_and_its_history_says_why(t: TestStore) -> TestStore {
    let s = &*t.store;
    let r = record("simulation");
    insert(s, &r, 1).await;
    let me = instance(s, "draining").await;
    let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    s.write(&lease, &[chunk(0, 10, 1.0)], Some(ProgressUpdate { fraction: 0.3, eta_s: Some(2.0) })).await.unwrap();
    s.release(&lease, AttemptEnd::ReleasedAtShutdown).await.unwrap();
    let queued = s.get(r.id).await.unwrap();
    assert_eq!((queued.status, queued.progress, queued.attempt), (JobStatus::Queued, 0.0, 1));
    assert_eq!(queued.previous_attempts[0].ended, AttemptEnd::ReleasedAtShutdown);
    assert_eq!(s.chunk_count(r.id).await.unwrap(), 0);
    // A release is not a lost attempt: with max_attempts 1 the job runs again, and its next lost
    // attempt fails it.
    let other = instance(s, "next").await;
    assert_eq!(s.claim(other.id, &["simulation"]).await.unwrap().unwrap().lease.attempt, 2);
    assert_eq!(lose_everyone(s).await.failed, vec![r.id]);
    t
}

async fn cancellation_of_queued_running_and_finished_jobs(t: TestStore) -> TestStore {
    let s = &*t.store;
    // Ids sort by creation, and claims take the oldest: the job made first is the one that runs.
    let running = record("simulation");
    insert(s, &running, 3).await;
    tokio::time::sleep(Duration::from_millis(2)).await;
    let queued = record("simulation");
    insert(s, &queued, 3).await;
    let me = instance(s, "w").await;
    let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    assert_eq!(lease.job, running.id);
    match s.cancel(queued.id).await.unwrap() {
        CancelOutcome::Cancelled(r) => assert_eq!((r.status, r.cancel_requested), (JobStatus::Cancelled, true)),
        other => panic!("{other:?}"),
    }
    assert!(matches!(s.read_chunk(queued.id, 0).await.unwrap(), ChunkRead::Ended(SeriesEnd::Cancelled { samples: 0 })));
    let mut notices = s.hub().cancels();
    assert!(matches!(s.cancel(running.id).await.unwrap(), CancelOutcome::Stopping(_)));
    assert_eq!(notices.recv().await.unwrap(), running.id, "this process's runner hears it at once");
    assert_eq!(s.cancel_requests(me.id).await.unwrap(), vec![running.id]);
    let end = Finish { status: JobStatus::Cancelled, end: SeriesEnd::Cancelled { samples: 0 }, ..finish_ok(0) };
    s.finish(&lease, Finish { summary: None, ..end }).await.unwrap();
    assert!(s.cancel_requests(me.id).await.unwrap().is_empty());
    assert_eq!(s.cancel(running.id).await.unwrap(), CancelOutcome::Deleted);
    assert_eq!(s.get(running.id).await.unwrap_err(), StoreError::Gone(running.id));
    assert_eq!(s.cancel(running.id).await.unwrap_err(), StoreError::Gone(running.id));
    assert_eq!(s.read_chunk(running.id, 0).await.unwrap_err(), StoreError::Gone(running.id));
    t
}

async fn retention_deletes_the_oldest_finished_jobs_first_and_leaves_tombstones(t: TestStore) -> TestStore {
    let s = &*t.store;
    let me = instance(s, "w").await;
    let mut finished = Vec::new();
    for _ in 0..5 {
        let r = record("simulation");
        insert(s, &r, 3).await;
        let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
        s.write(&lease, &[chunk(0, 100, 1.0)], None).await.unwrap();
        s.finish(&lease, finish_ok(100)).await.unwrap();
        finished.push(r.id);
        tokio::time::sleep(Duration::from_millis(3)).await;
    }
    let active = record("simulation");
    insert(s, &active, 3).await;
    let unbounded = Retention { max_jobs: 100, max_bytes: u64::MAX, max_age: None, batch: 2 };
    assert_eq!(s.expire(&unbounded).await.unwrap(), 0);
    // Six jobs, at most four: the two oldest finished ones go (in batches of two).
    assert_eq!(s.expire(&Retention { max_jobs: 4, ..unbounded }).await.unwrap(), 2);
    assert_eq!(s.get(finished[0]).await.unwrap_err(), StoreError::Gone(finished[0]));
    assert_eq!(s.get(finished[1]).await.unwrap_err(), StoreError::Gone(finished[1]));
    assert!(s.get(finished[2]).await.is_ok());
    // 800 bytes a job: a budget of 1700 keeps two finished jobs.
    assert_eq!(s.expire(&Retention { max_bytes: 1700, ..unbounded }).await.unwrap(), 1);
    assert!(s.get(finished[2]).await.is_err() && s.get(finished[3]).await.is_ok());
    tokio::time::sleep(Duration::from_millis(20)).await;
    let aged = Retention { max_age: Some(Duration::from_millis(10)), ..unbounded };
    assert_eq!(s.expire(&aged).await.unwrap(), 2);
    assert_eq!(s.get(active.id).await.unwrap().status, JobStatus::Queued, "active jobs are never expired");
    let stats = s.stats().await.unwrap();
    assert_eq!((stats.chunk_rows, stats.signal_bytes, stats.tombstones), (0, 0, 5));
    // Even under a budget of zero jobs the active one stays.
    assert_eq!(s.expire(&Retention { max_jobs: 0, ..unbounded }).await.unwrap(), 0);
    t
}

async fn concurrent_claimers_take_each_job_exactly_once(t: TestStore) -> TestStore {
    let replicas: Vec<Arc<dyn Store>> = vec![
        Arc::clone(&t.store),
        if t.backend == Backend::Postgres { t.reopen().await.unwrap() } else { Arc::clone(&t.store) },
    ];
    let mut ids = Vec::new();
    for _ in 0..40 {
        let r = record("simulation");
        insert(&*t.store, &r, 3).await;
        ids.push(r.id);
    }
    let mut claimers = Vec::new();
    for k in 0..4 {
        let store = Arc::clone(&replicas[k % 2]);
        claimers.push(tokio::spawn(async move {
            // Claims need no registration (no sweep runs here): four workers, two per replica.
            let me = Instance { id: uuid::Uuid::now_v7(), name: format!("claimer-{k}"), slots: 1 };
            let mut mine = Vec::new();
            while let Some(c) = store.claim(me.id, &["simulation"]).await.unwrap() {
                mine.push(c.lease.job);
            }
            mine
        }));
    }
    let mut claimed = Vec::new();
    for c in claimers {
        claimed.extend(c.await.unwrap());
    }
    claimed.sort();
    assert_eq!(claimed, ids, "every job claimed, none twice");
    t
}

/// A change committed through one replica wakes a follower on another within a notification's delay,
/// well before the poll fallback would (PostgreSQL's LISTEN/NOTIFY across two stores on one database).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_notifications_reach_another_replica() {
    let Some(t) = fresh(Backend::Postgres, "postgres_notifications_reach_another_replica").await else { return };
    let other = t.reopen().await.unwrap();
    let r = record("simulation");
    insert(&*t.store, &r, 3).await;
    let me = instance(&*t.store, "a").await;
    let lease = t.store.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    // Let the other replica's listener connect.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut watch = other.hub().watch(r.id);
    watch.mark_seen();
    let mut cancels = other.hub().cancels();
    let started = std::time::Instant::now();
    t.store.write(&lease, &[chunk(0, 10, 1.0)], None).await.unwrap();
    watch.changed().await;
    let waited = started.elapsed();
    assert!(waited < Duration::from_millis(500), "woken by NOTIFY, not the 1 s poll: {waited:?}");
    assert!(matches!(other.read_chunk(r.id, 0).await.unwrap(), ChunkRead::Chunk(_)));
    t.store.cancel(r.id).await.unwrap();
    let heard = tokio::time::timeout(Duration::from_secs(2), cancels.recv()).await.expect("the cancel is heard");
    assert_eq!(heard.unwrap(), r.id);
    drop(other);
    t.cleanup().await;
}

/// One process serves an SQLite store: a second one opening the same file gets a clear error.
#[tokio::test]
async fn a_second_process_on_one_sqlite_file_is_refused_clearly() {
    let t = fresh(Backend::Sqlite, "sqlite_lock").await.unwrap();
    let Err(e) = t.reopen().await else { panic!("a second store on the same file opened") };
    let text = e.to_string();
    assert!(text.contains("in use by another spall process") && text.contains("pid"), "{text}");
    assert!(text.contains("postgres"), "the error says what to do instead: {text}");
}

async fn a_tenant_at_its_queued_quota_is_refused_and_another_is_not(t: TestStore) -> TestStore {
    let s = &*t.store;
    let quota = Admit { queue_capacity: 100, tenant_max_queued: 2 };
    let row = |tenant: &str| row_of(of_tenant(tenant));
    assert_eq!(s.insert(row("a"), quota).await.unwrap(), Inserted::New);
    assert_eq!(s.insert(row("a"), quota).await.unwrap(), Inserted::New);
    assert_eq!(s.insert(row("a"), quota).await.unwrap(), Inserted::TenantQuotaFull { queued: 2 });
    assert_eq!(s.insert(row("b"), quota).await.unwrap(), Inserted::New, "another tenant has its own quota");
    // The shared capacity still binds first.
    let tight = Admit { queue_capacity: 3, tenant_max_queued: 10 };
    assert_eq!(s.insert(row("c"), tight).await.unwrap(), Inserted::QueueFull { queued: 3 });
    t
}

async fn claims_take_turns_across_tenants_and_keep_running_caps(t: TestStore) -> TestStore {
    let s = &*t.store;
    let busy: Vec<JobRecord> = (0..4).map(|_| of_tenant("busy")).collect();
    for r in &busy {
        insert_for(s, r, UNLIMITED).await;
    }
    let late = of_tenant("late");
    insert_for(s, &late, UNLIMITED).await;
    let me = instance(s, "w").await;
    let mut order = Vec::new();
    for _ in 0..5 {
        order.push(s.claim(me.id, &["simulation"]).await.unwrap().unwrap().record.id);
    }
    // Neither tenant was served before: the older job first; then the tenant served longest ago.
    assert_eq!(order, vec![busy[0].id, late.id, busy[1].id, busy[2].id, busy[3].id]);

    // A tenant at its running cap waits while another's job goes ahead.
    let capped: Vec<JobRecord> = (0..2).map(|_| of_tenant("capped")).collect();
    for r in &capped {
        insert_for(s, r, 1).await;
    }
    let other = of_tenant("other");
    insert_for(s, &other, UNLIMITED).await;
    let first = s.claim(me.id, &["simulation"]).await.unwrap().unwrap();
    assert_eq!(first.record.id, capped[0].id);
    assert_eq!(s.claim(me.id, &["simulation"]).await.unwrap().unwrap().record.id, other.id);
    assert!(s.claim(me.id, &["simulation"]).await.unwrap().is_none(), "capped has one running, its cap");
    s.finish(&first.lease, finish_ok(0)).await.unwrap();
    assert_eq!(s.claim(me.id, &["simulation"]).await.unwrap().unwrap().record.id, capped[1].id);
    t
}

async fn listings_and_tombstones_keep_their_tenant(t: TestStore) -> TestStore {
    let s = &*t.store;
    let (a, b) = (of_tenant("a"), of_tenant("b"));
    insert_for(s, &a, UNLIMITED).await;
    insert_for(s, &b, UNLIMITED).await;
    let only_a = ListQuery { limit: 10, tenant: Some("a".into()), ..ListQuery::default() };
    let ids: Vec<JobId> = s.list(&only_a).await.unwrap().records.iter().map(|r| r.id).collect();
    assert_eq!(ids, vec![a.id]);
    let all = ListQuery { limit: 10, ..ListQuery::default() };
    assert_eq!(s.list(&all).await.unwrap().records.len(), 2);
    assert_eq!(s.get(a.id).await.unwrap().tenant, "a");
    assert_eq!(s.deleted_tenant(a.id).await.unwrap(), None, "not deleted yet");
    s.delete(a.id).await.unwrap();
    assert_eq!(s.get(a.id).await.unwrap_err(), StoreError::Gone(a.id));
    assert_eq!(s.deleted_tenant(a.id).await.unwrap().as_deref(), Some("a"));
    let stats = s.stats().await.unwrap();
    assert!(stats.jobs_by_tenant.contains(&("b".to_string(), JobStatus::Queued, 1)), "{:?}", stats.jobs_by_tenant);
    assert!(!stats.jobs_by_tenant.iter().any(|(tenant, _, _)| tenant == "a"), "{:?}", stats.jobs_by_tenant);
    t
}

async fn keys_are_stored_as_hashes_listed_and_revoked(t: TestStore) -> TestStore {
    let s = &*t.store;
    let created_at = chrono::DateTime::from_timestamp_micros(1_765_000_000_123_456).unwrap();
    let key = KeyRecord {
        id: "k1".into(),
        tenant: "plant-a".into(),
        role: Role::Submit,
        name: "dashboard".into(),
        secret_sha256: "ab".repeat(32),
        created_at,
        revoked_at: None,
        quotas: QuotaOverrides {
            max_queued_jobs: Some(5),
            max_running_jobs: None,
            requests_per_s: Some(2.5),
            burst: Some(10),
        },
    };
    s.create_key(&key).await.unwrap();
    let second = KeyRecord {
        id: "k2".into(),
        role: Role::Admin,
        quotas: QuotaOverrides::default(),
        created_at: created_at + chrono::Duration::seconds(1),
        ..key.clone()
    };
    s.create_key(&second).await.unwrap();
    assert!(s.create_key(&key).await.is_err(), "a key id is unique");
    assert_eq!(s.key("k1").await.unwrap().as_ref(), Some(&key), "a key round-trips exactly");
    assert_eq!(s.key("nope").await.unwrap(), None);
    let ids: Vec<String> = s.keys().await.unwrap().into_iter().map(|k| k.id).collect();
    assert_eq!(ids, vec!["k1", "k2"], "oldest first");
    let revoked = s.revoke_key("k1").await.unwrap().unwrap();
    let at = revoked.revoked_at.expect("revoked");
    assert_eq!(s.key("k1").await.unwrap().unwrap().revoked_at, Some(at));
    // Revoking again keeps the first time.
    tokio::time::sleep(Duration::from_millis(2)).await;
    assert_eq!(s.revoke_key("k1").await.unwrap().unwrap().revoked_at, Some(at));
    assert_eq!(s.revoke_key("nope").await.unwrap(), None);
    assert_eq!(s.key("k2").await.unwrap().unwrap().revoked_at, None);
    t
}

fn campaign(tenant: &str, records: u32) -> CampaignRecord {
    CampaignRecord {
        id: uuid::Uuid::now_v7(),
        tenant: tenant.into(),
        kind: "sweep".into(),
        created_at: spall::store::JobRecord::queued("simulation", plan(1)).created_at,
        records,
        cancel_requested: false,
        document: serde_json::json!({"axes": ["/operating/shaft_speed_rpm"], "records": [{"values": [1200.5], "seed": 9007199254740991u64}]}),
    }
}

/// The campaign's records as rows: record `i` has index `i`.
fn campaign_rows(c: &CampaignRecord) -> Vec<NewJobRow> {
    (0..c.records)
        .map(|index| {
            let mut r = JobRecord { tenant: c.tenant.clone(), ..record("simulation") };
            r.campaign = Some(CampaignLink { id: c.id, index });
            row_of(r)
        })
        .collect()
}

async fn a_campaign_and_its_records_are_committed_together_and_tallied(t: TestStore) -> TestStore {
    let s = &*t.store;
    let c = campaign("acme", 5);
    let rows = campaign_rows(&c);
    let ids: Vec<JobId> = rows.iter().map(|r| r.record.id).collect();
    s.insert_campaign(&c, rows).await.unwrap();
    let (stored, tally) = s.campaign(c.id).await.unwrap();
    assert_eq!(stored, c, "the campaign round-trips exactly (its document's numbers included)");
    assert_eq!(tally, CampaignTally { queued: 5, ..CampaignTally::default() });
    // Its records are jobs like any, each linked to it.
    let first = s.get(ids[0]).await.unwrap();
    assert_eq!(first.campaign, Some(CampaignLink { id: c.id, index: 0 }));
    assert_eq!(first.tenant, "acme");
    let me = instance(s, "w").await;
    let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    s.write(&lease, &[chunk(0, 10, 1.0)], Some(ProgressUpdate { fraction: 0.5, eta_s: Some(1.0) })).await.unwrap();
    let (_, tally) = s.campaign(c.id).await.unwrap();
    assert_eq!((tally.queued, tally.running), (4, 1));
    assert!((tally.progress_sum - 0.5).abs() < 1e-12, "{tally:?}");
    assert!(tally.first_started_at.is_some());
    s.finish(&lease, finish_ok(10)).await.unwrap();
    let (_, tally) = s.campaign(c.id).await.unwrap();
    assert_eq!((tally.queued, tally.running, tally.succeeded), (4, 0, 1));
    assert!((tally.progress_sum - 1.0).abs() < 1e-12);
    // Records come back in index order, paged.
    let page = s.campaign_records(c.id, 1, 3).await.unwrap();
    assert_eq!(page.iter().map(|r| r.id).collect::<Vec<_>>(), ids[1..4].to_vec());
    assert_eq!(s.campaign_records(c.id, 0, 100).await.unwrap().len(), 5);
    // A duplicate record id refuses the whole campaign: nothing of it is stored.
    let other = campaign("acme", 2);
    let mut rows = campaign_rows(&other);
    rows[1].record.id = ids[2];
    assert!(matches!(s.insert_campaign(&other, rows).await, Err(StoreError::Duplicate(_))));
    assert_eq!(s.campaign(other.id).await.unwrap_err(), StoreError::NoCampaign(other.id));
    // Listings: newest first, per tenant, paged.
    tokio::time::sleep(Duration::from_millis(2)).await;
    let newer = campaign("acme", 1);
    s.insert_campaign(&newer, campaign_rows(&newer)).await.unwrap();
    let theirs = campaign("globex", 1);
    s.insert_campaign(&theirs, campaign_rows(&theirs)).await.unwrap();
    let page = s.list_campaigns(&CampaignQuery { limit: 1, cursor: None, tenant: Some("acme".into()) }).await.unwrap();
    assert_eq!(page.campaigns.iter().map(|(c, _)| c.id).collect::<Vec<_>>(), vec![newer.id]);
    assert_eq!(page.campaigns[0].1.queued, 1);
    let rest = s
        .list_campaigns(&CampaignQuery { limit: 10, cursor: page.next_cursor, tenant: Some("acme".into()) })
        .await
        .unwrap();
    assert_eq!(rest.campaigns.iter().map(|(c, _)| c.id).collect::<Vec<_>>(), vec![c.id]);
    assert_eq!(rest.next_cursor, None);
    let all = s.list_campaigns(&CampaignQuery { limit: 10, cursor: None, tenant: None }).await.unwrap();
    assert_eq!(all.campaigns.len(), 3);
    t
}

async fn campaign_records_pass_the_queue_bound_and_retention(t: TestStore) -> TestStore {
    let s = &*t.store;
    let c = campaign("default", 3);
    s.insert_campaign(&c, campaign_rows(&c)).await.unwrap();
    // Three campaign records wait, yet a queue of capacity 1 still takes a job: they are not counted.
    let job = record("simulation");
    assert_eq!(
        s.insert(row_of(job.clone()), Admit { queue_capacity: 1, tenant_max_queued: 1 }).await.unwrap(),
        Inserted::New
    );
    assert_eq!(s.queued_count().await.unwrap(), 4, "the queue depth shows them all");
    // Finished campaign records are neither counted nor deleted by retention.
    let me = instance(s, "w").await;
    for _ in 0..4 {
        let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
        s.write(&lease, &[chunk(0, 100, 1.0)], None).await.unwrap();
        s.finish(&lease, finish_ok(100)).await.unwrap();
    }
    let nothing_kept = Retention { max_jobs: 0, max_bytes: 0, max_age: None, batch: 10 };
    assert_eq!(s.expire(&nothing_kept).await.unwrap(), 1, "only the job outside the campaign goes");
    assert_eq!(s.get(job.id).await.unwrap_err(), StoreError::Gone(job.id));
    let (_, tally) = s.campaign(c.id).await.unwrap();
    assert_eq!(tally.succeeded, 3);
    t
}

async fn a_campaign_is_cancelled_then_deleted_with_its_records(t: TestStore) -> TestStore {
    let s = &*t.store;
    let c = campaign("default", 3);
    let rows = campaign_rows(&c);
    let ids: Vec<JobId> = rows.iter().map(|r| r.record.id).collect();
    s.insert_campaign(&c, rows).await.unwrap();
    let me = instance(s, "w").await;
    let lease = s.claim(me.id, &["simulation"]).await.unwrap().unwrap().lease;
    let mut notices = s.hub().cancels();
    assert_eq!(s.cancel_campaign(c.id).await.unwrap(), CampaignCancel::Stopping { cancelled: 2, stopping: 1 });
    assert_eq!(notices.recv().await.unwrap(), lease.job, "the running record's owner hears it at once");
    assert_eq!(s.cancel_requests(me.id).await.unwrap(), vec![lease.job]);
    let (stored, tally) = s.campaign(c.id).await.unwrap();
    assert!(stored.cancel_requested);
    assert_eq!((tally.running, tally.cancelled), (1, 2));
    // Asked again while the running record stops: nothing new to cancel.
    assert_eq!(s.cancel_campaign(c.id).await.unwrap(), CampaignCancel::Stopping { cancelled: 0, stopping: 0 });
    let end = Finish { status: JobStatus::Cancelled, end: SeriesEnd::Cancelled { samples: 0 }, ..finish_ok(0) };
    s.finish(&lease, Finish { summary: None, ..end }).await.unwrap();
    assert_eq!(s.cancel_campaign(c.id).await.unwrap(), CampaignCancel::Deleted);
    assert_eq!(s.campaign(c.id).await.unwrap_err(), StoreError::CampaignGone(c.id));
    assert_eq!(s.deleted_tenant(c.id).await.unwrap().as_deref(), Some("default"));
    for id in ids {
        assert_eq!(s.get(id).await.unwrap_err(), StoreError::Gone(id));
    }
    assert_eq!(s.cancel_campaign(c.id).await.unwrap_err(), StoreError::CampaignGone(c.id));
    assert!(s.campaign_records(c.id, 0, 10).await.is_err());
    let never = uuid::Uuid::now_v7();
    assert_eq!(s.campaign(never).await.unwrap_err(), StoreError::NoCampaign(never));
    t
}
