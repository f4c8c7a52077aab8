//! No accepted job is orphaned when the store fails under it, on each backend: a refused chunk write,
//! a claim or a finish whose answer is lost, a refused finish, the database away for less and for more
//! than the lease. After each, the job succeeds exactly once with its whole series, and its status names
//! why an earlier attempt ended. Faults are injected in-process (`common::faulty`); the real database
//! cut between real binaries is `store_outage`.

use crate::common::faulty::{Faults, Faulty};
use crate::common::stores::TestStore;
use crate::common::{LineReader, TestServer, ndjson_columns, sine_work, start_on, test_config};
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const CHUNK: usize = 256;

fn request() -> Value {
    json!({"output": {"duration_s": 0.1, "settle_s": 0.0, "channels": ["accel_y"]}})
}

/// A server on `t`'s store behind faults, with a short lease (0.6 s) so that lease loss is quick.
async fn server(t: &TestStore, gate: Option<Arc<AtomicBool>>) -> (TestServer, Arc<Faults>) {
    let (faulty, faults) = Faulty::new(Arc::clone(&t.store));
    let mut config = test_config();
    config.store.heartbeat_s = 0.1;
    config.store.lease_s = 0.6;
    config.jobs.workers = 1;
    (start_on(config, faulty, sine_work(CHUNK, gate)).await, faults)
}

async fn submit(server: &TestServer) -> String {
    let r = server.client.post(server.url("/v1/simulations")).json(&request()).send().await.unwrap();
    assert_eq!(r.status(), 202);
    r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string()
}

/// Waits (bounded) for the job to end; every status read that fails (503 while the store is away) is retried.
async fn ended(server: &TestServer, id: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let r = server.client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
        if r.status() == 200 {
            let s: Value = r.json().await.unwrap();
            if s["status"] != "queued" && s["status"] != "running" {
                return s;
            }
        }
        assert!(Instant::now() < deadline, "job {id} never ended");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// The job succeeded with every planned sample once, and its previous attempts ended as `ends` says.
async fn succeeded_once(server: &TestServer, id: &str, ends: &[&[&str]]) -> Value {
    let s = ended(server, id).await;
    assert_eq!(s["status"], "succeeded", "{s}");
    let previous = s["previous_attempts"].as_array().unwrap();
    assert_eq!(previous.len(), ends.len(), "{s}");
    for (attempt, allowed) in previous.iter().zip(ends) {
        assert!(
            allowed.contains(&attempt["ended"].as_str().unwrap()),
            "ended {} not in {allowed:?}: {s}",
            attempt["ended"]
        );
    }
    assert_eq!(s["attempt"], ends.len() as u64 + 1, "{s}");
    let r = server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    let lines = LineReader::new(r).rest().await;
    let (_, columns, end) = ndjson_columns(&lines);
    let planned = s["plan"]["output_samples"].as_u64().unwrap();
    assert_eq!(columns[0].len() as u64, planned, "every sample once");
    assert_eq!(end["samples"].as_u64(), Some(planned));
    s
}

async fn finished_count(server: &TestServer) -> u64 {
    let text = server.client.get(server.url("/metrics")).send().await.unwrap().text().await.unwrap();
    let line = text.lines().find(|l| l.starts_with("spall_jobs_finished_total{status=\"succeeded\"}"));
    line.and_then(|l| l.rsplit(' ').next()).and_then(|n| n.parse().ok()).unwrap_or(0)
}

async fn a_refused_chunk_write_gives_the_job_back_and_its_next_attempt_finishes_it(t: TestStore) -> TestStore {
    let (server, faults) = server(&t, None).await;
    faults.fail_writes.store(1, Ordering::Release);
    let id = submit(&server).await;
    succeeded_once(&server, &id, &[&["store_unavailable"]]).await;
    assert_eq!(server.state.runner().owed_ends(), 0);
    server.shutdown().await;
    t
}

async fn a_claim_whose_answer_was_lost_is_found_and_given_back(t: TestStore) -> TestStore {
    let (server, faults) = server(&t, None).await;
    faults.lose_claim_answers.store(1, Ordering::Release);
    let id = submit(&server).await;
    succeeded_once(&server, &id, &[&["store_unavailable"]]).await;
    server.shutdown().await;
    t
}

async fn a_refused_finish_is_recorded_once_the_store_answers(t: TestStore) -> TestStore {
    let (server, faults) = server(&t, None).await;
    faults.fail_finishes.store(2, Ordering::Release);
    let id = submit(&server).await;
    succeeded_once(&server, &id, &[]).await;
    assert_eq!(finished_count(&server).await, 1);
    server.shutdown().await;
    t
}

async fn a_finish_whose_answer_was_lost_counts_once(t: TestStore) -> TestStore {
    let (server, faults) = server(&t, None).await;
    faults.lose_finish_answers.store(1, Ordering::Release);
    let id = submit(&server).await;
    succeeded_once(&server, &id, &[]).await;
    // The retried finish is refused (the first one committed); it is counted once all the same.
    let deadline = Instant::now() + Duration::from_secs(10);
    while finished_count(&server).await != 1 {
        assert!(Instant::now() < deadline, "the finish was never counted");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    server.shutdown().await;
    t
}

/// Holds a job after its first chunk, takes the database away for `outage`, lets the job go on, brings
/// the database back; checks the answers meanwhile and that the job then succeeds.
async fn outage_under_a_running_job(t: TestStore, outage: Duration, ends: &[&str]) -> TestStore {
    let gate = Arc::new(AtomicBool::new(false));
    let (server, faults) = server(&t, Some(Arc::clone(&gate))).await;
    let id = submit(&server).await;
    let deadline = Instant::now() + Duration::from_secs(30);
    while !progressed(&server, &id).await {
        assert!(Instant::now() < deadline, "the job never stored its first chunk");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    faults.down.store(true, Ordering::Release);
    gate.store(true, Ordering::Release);
    let began = Instant::now();
    let mut answers = 0;
    while began.elapsed() < outage {
        let r = server.client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
        assert_eq!(r.status(), 503, "a status read while the store is away");
        assert!(r.headers().contains_key("retry-after"));
        let body: Value = r.json().await.unwrap();
        assert!(body["type"].as_str().unwrap().ends_with("store-unavailable"), "{body}");
        let ready = server.client.get(server.url("/readyz")).send().await.unwrap();
        assert_eq!(ready.status(), 503, "not ready while the store is away");
        let alive = server.client.get(server.url("/healthz")).send().await.unwrap();
        assert_eq!(alive.status(), 200, "alive all the same");
        answers += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(answers > 0);
    faults.down.store(false, Ordering::Release);
    succeeded_once(&server, &id, &[ends]).await;
    let ready = server.client.get(server.url("/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), 200, "ready again");
    server.shutdown().await;
    t
}

/// True once the job stored some progress (its first chunk went with it or before it).
async fn progressed(server: &TestServer, id: &str) -> bool {
    let r = server.client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
    let s: Value = r.json().await.unwrap_or_default();
    s["progress"].as_f64().is_some_and(|p| p > 0.0)
}

async fn an_outage_shorter_than_the_lease_gives_the_job_back_once_the_store_answers(t: TestStore) -> TestStore {
    outage_under_a_running_job(t, Duration::from_millis(300), &["store_unavailable"]).await
}

async fn an_outage_longer_than_the_lease_fences_the_attempt_and_the_job_runs_again(t: TestStore) -> TestStore {
    // Whichever comes first once the store is back: this instance gives the job back (its lease lost),
    // or its own sweep finds it silent past its lease and rescues it.
    outage_under_a_running_job(t, Duration::from_millis(1500), &["store_unavailable", "lease_lost", "instance_lost"])
        .await
}

crate::per_backend!(
    a_refused_chunk_write_gives_the_job_back_and_its_next_attempt_finishes_it,
    a_claim_whose_answer_was_lost_is_found_and_given_back,
    a_refused_finish_is_recorded_once_the_store_answers,
    a_finish_whose_answer_was_lost_counts_once,
    an_outage_shorter_than_the_lease_gives_the_job_back_once_the_store_answers,
    an_outage_longer_than_the_lease_fences_the_attempt_and_the_job_runs_again,
);

/// SQLite: the file write-locked by another connection (as another process would) past the busy
/// timeout. Writes answer 503 and the running attempt is given back; reads are still served; once the
/// lock goes, the job succeeds with its whole series.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_locked_past_its_busy_timeout_gives_the_attempt_back_and_serves_reads() {
    use sqlx::Connection;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("spall.db");
    let timeouts = spall::store::Timeouts { acquire: Duration::from_millis(300), statement: Duration::from_secs(2) };
    let store = spall::store::SqliteStore::open_timed(&path, 2, timeouts).await.unwrap();
    let gate = Arc::new(AtomicBool::new(false));
    let mut config = test_config();
    config.store.heartbeat_s = 0.2;
    config.store.lease_s = 5.0;
    config.store.acquire_timeout_s = 0.3;
    config.jobs.workers = 1;
    let server = start_on(config, Arc::new(store), sine_work(CHUNK, Some(Arc::clone(&gate)))).await;
    let id = submit(&server).await;
    let deadline = Instant::now() + Duration::from_secs(30);
    while !progressed(&server, &id).await {
        assert!(Instant::now() < deadline, "the job never stored its first chunk");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    // Another writer takes the file's write lock and holds it.
    let mut other = sqlx::SqliteConnection::connect(&format!("sqlite://{}", path.display())).await.unwrap();
    sqlx::query("BEGIN IMMEDIATE").execute(&mut other).await.unwrap();
    gate.store(true, Ordering::Release);
    let locked = Instant::now();
    let mut refused = 0;
    while locked.elapsed() < Duration::from_millis(1500) {
        let began = Instant::now();
        let r = server.client.post(server.url("/v1/simulations")).json(&request()).send().await.unwrap();
        assert_eq!(r.status(), 503, "a write while the file is locked");
        assert!(began.elapsed() < Duration::from_secs(3), "refused within the busy timeout, generously");
        refused += 1;
        let read = server.client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap();
        assert_eq!(read.status(), 200, "reads are still served");
    }
    assert!(refused > 0);
    sqlx::query("ROLLBACK").execute(&mut other).await.unwrap();
    other.close().await.unwrap();
    succeeded_once(&server, &id, &[&["store_unavailable"]]).await;
    server.shutdown().await;
}
