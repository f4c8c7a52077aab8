//! The database really cut under two real replicas with jobs in flight: a TCP proxy
//! (`common::proxy`) between the `spall` binaries and PostgreSQL refuses every connection for less
//! than the lease, for more than the lease, or black-holes them (nothing forwarded, no reset). During
//! each outage the answers that need the store are 503 `store-unavailable` within the configured
//! bound, the ones that do not are 200, and `/readyz` goes 503; after it every job that got a 202
//! (before, during or after) succeeds exactly once with its whole series, both replicas still up and
//! ready. Needs `SPALL_TEST_DATABASE_URL` (see `common/stores.rs`).

use crate::common::binary::Binary;
use crate::common::proxy::{Mode, Proxy, through};
use crate::common::stores::{fresh_schema, postgres_url};
use crate::common::{LineReader, ndjson_columns};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// What the replicas are configured with: a short lease so that an outage "longer than the lease"
/// stays short, and the acquire timeout the 503s are held to.
const HEARTBEAT_S: f64 = 0.3;
const LEASE_S: f64 = 1.5;
const ACQUIRE_TIMEOUT_S: f64 = 1.0;
const STATEMENT_TIMEOUT_S: f64 = 2.0;

fn replica_env(url: &str, name: &str) -> Vec<(&'static str, String)> {
    vec![
        ("SPALL_STORE__BACKEND", "postgres".into()),
        ("SPALL_STORE__URL", url.into()),
        ("SPALL_STORE__HEARTBEAT_S", HEARTBEAT_S.to_string()),
        ("SPALL_STORE__LEASE_S", LEASE_S.to_string()),
        ("SPALL_STORE__ACQUIRE_TIMEOUT_S", ACQUIRE_TIMEOUT_S.to_string()),
        ("SPALL_STORE__STATEMENT_TIMEOUT_S", STATEMENT_TIMEOUT_S.to_string()),
        ("SPALL_STORE__INSTANCE_NAME", name.into()),
        ("SPALL_JOBS__WORKERS", "1".into()),
        ("SPALL_SERVER__SHUTDOWN_GRACE_S", "1".into()),
    ]
}

/// A short real simulation (one channel), several chunks long.
fn request(seed: u64) -> Value {
    json!({"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.4, "settle_s": 0.02, "channels": ["accel_y"]}, "seed": seed})
}

fn client() -> reqwest::Client {
    // A client timeout well past the bound: a hang shows as a slow answer, not as a client error.
    reqwest::Client::builder().timeout(Duration::from_secs(30)).build().unwrap()
}

/// One answer during the outage: its status and how long it took.
struct Answer {
    route: &'static str,
    status: u16,
    took: Duration,
    retry_after: bool,
    problem_type: String,
    /// The job's id, for a 202.
    id: Option<String>,
}

async fn ask(route: &'static str, request: reqwest::RequestBuilder) -> Answer {
    let began = Instant::now();
    let r = request.send().await.unwrap_or_else(|e| panic!("{route}: {e}"));
    let took = began.elapsed();
    let status = r.status().as_u16();
    let retry_after = r.headers().contains_key("retry-after");
    let body: Value = r.json().await.unwrap_or_default();
    let problem_type = body["type"].as_str().unwrap_or_default().to_string();
    let id = if status == 202 { body["id"].as_str().map(str::to_owned) } else { None };
    Answer { route, status, took, retry_after, problem_type, id }
}

/// Posts until a 202 (a 503 while the store is away is retried), returning the job's id.
async fn submit(client: &reqwest::Client, server: &Binary, seed: u64) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let r = client.post(server.url("/v1/simulations")).json(&request(seed)).send().await.unwrap();
        if r.status() == 202 {
            return r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
        }
        assert_eq!(r.status(), 503, "a submission is accepted or refused for the store: {:?}", r.text().await);
        assert!(Instant::now() < deadline, "no submission accepted");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn status(client: &reqwest::Client, server: &Binary, id: &str) -> Option<Value> {
    let r = client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.ok()?;
    if r.status() != 200 {
        return None;
    }
    r.json().await.ok()
}

/// How the outage is made.
#[derive(Debug, Clone, Copy)]
enum Outage {
    /// Every connection refused and reset for this long.
    Refused(Duration),
    /// Nothing forwarded for this long.
    BlackHole(Duration),
}

async fn two_replicas_through(outage: Outage, test: &str) {
    let Some(base) = postgres_url(test) else { return };
    let (_schema, direct) = fresh_schema(&base).await;
    let (_, upstream) = through(&direct, "127.0.0.1:1".parse().unwrap());
    let proxy = Proxy::start(upstream).await;
    let (url, _) = through(&direct, proxy.addr);
    let client = client();
    let a = Binary::start(&replica_env(&url, "outage-a"));
    let b = Binary::start(&replica_env(&url, "outage-b"));
    let replicas = [&a, &b];

    // Jobs in flight: two running (one per replica), two queued behind them.
    let mut jobs: Vec<String> = Vec::new();
    for k in 0..4 {
        jobs.push(submit(&client, replicas[k % 2], k as u64).await);
    }
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mut running = 0;
        for id in &jobs {
            if status(&client, &a, id).await.is_some_and(|s| s["status"] == "running") {
                running += 1;
            }
        }
        if running >= 1 {
            break;
        }
        assert!(Instant::now() < deadline, "no job started");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    // The outage, with requests to both replicas all along.
    let (mode, length) = match outage {
        Outage::Refused(d) => (Mode::Refuse, d),
        Outage::BlackHole(d) => (Mode::BlackHole, d),
    };
    proxy.set(mode);
    let began = Instant::now();
    let mut answers: Vec<Answer> = Vec::new();
    let mut k = 0usize;
    while began.elapsed() < length {
        let server = replicas[k % 2];
        let id = &jobs[k % jobs.len()];
        let late = began.elapsed() > Duration::from_secs_f64(ACQUIRE_TIMEOUT_S + 1.0);
        answers.push(ask("status", client.get(server.url(&format!("/v1/simulations/{id}")))).await);
        answers.push(ask("submit", client.post(server.url("/v1/simulations")).json(&request(99))).await);
        for route in ["/healthz", "/v1/bearings", "/v1/presets", "/openapi.json", "/"] {
            let a = ask("store-free", client.get(server.url(route))).await;
            assert_eq!(a.status, 200, "{route} needs no database and answers during the outage");
        }
        let ready = ask("readyz", client.get(server.url("/readyz"))).await;
        if late {
            // The cached observation is at most a second old: past the first failures it says so.
            assert_eq!(ready.status, 503, "readyz while the store is away");
        }
        answers.push(ready);
        k += 1;
    }
    proxy.set(Mode::Pass);
    let returned = Instant::now();

    let store_answers: Vec<&Answer> = answers.iter().filter(|a| a.route != "readyz").collect();
    for answer in &store_answers {
        if answer.status == 202 {
            continue;
        }
        assert_eq!(answer.status, 503, "{}: a request that needs the store", answer.route);
        assert!(answer.retry_after, "{}: 503 with Retry-After", answer.route);
        assert!(answer.problem_type.ends_with("store-unavailable"), "{}: {}", answer.route, answer.problem_type);
    }
    let mut latencies: Vec<f64> =
        store_answers.iter().filter(|a| a.status == 503).map(|a| a.took.as_secs_f64()).collect();
    latencies.sort_by(f64::total_cmp);
    assert!(!latencies.is_empty(), "some requests were refused during the outage");
    let (p50, max) = (latencies[latencies.len() / 2], latencies[latencies.len() - 1]);
    // Generous: the acquire timeout is the bound a request waits for the database; the slack is for
    // a loaded machine, not for another wait.
    let bound = ACQUIRE_TIMEOUT_S + 1.5;
    assert!(max <= bound, "a 503 took {max:.2} s, over {bound} s (acquire timeout {ACQUIRE_TIMEOUT_S} s)");
    assert!(answers.iter().any(|a| a.route == "readyz" && a.status == 503), "readyz went 503");
    // Jobs accepted during the outage (a 202 is possible before the first failure) are followed too.
    let accepted: Vec<String> = store_answers.iter().filter_map(|a| a.id.clone()).collect();
    let accepted_during = accepted.len();
    jobs.extend(accepted);

    // After: two more jobs, then every accepted job succeeds exactly once with its whole series.
    for k in 0..2 {
        jobs.push(submit(&client, replicas[k % 2], 10 + k as u64).await);
    }
    for server in replicas {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let r = client.get(server.url("/readyz")).send().await.unwrap();
            if r.status() == 200 {
                break;
            }
            assert!(Instant::now() < deadline, "{} never ready again", server.addr);
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    let mut last_finished = returned;
    for (k, id) in jobs.iter().enumerate() {
        let server = replicas[(k + 1) % 2];
        let deadline = Instant::now() + Duration::from_secs(180);
        let s = loop {
            if let Some(s) = status(&client, server, id).await
                && s["status"] != "queued"
                && s["status"] != "running"
            {
                break s;
            }
            assert!(Instant::now() < deadline, "job {id} never finished after the outage ({outage:?})");
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        last_finished = last_finished.max(Instant::now());
        assert_eq!(s["status"], "succeeded", "{s}");
        for earlier in s["previous_attempts"].as_array().unwrap() {
            let ended = earlier["ended"].as_str().unwrap();
            assert!(["store_unavailable", "lease_lost", "instance_lost"].contains(&ended), "{s}");
        }
        let r = client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
        let lines = LineReader::new(r).rest().await;
        let (_, columns, end) = ndjson_columns(&lines);
        let planned = s["plan"]["output_samples"].as_u64().unwrap();
        assert_eq!(columns[0].len() as u64, planned, "job {id}: every sample once");
        assert_eq!(end["status"], "succeeded");
    }
    // Exactly once: the replicas' own counts of succeeded jobs add up to one per job.
    let wanted = jobs.len() as u64;
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let mut finished = 0u64;
        for r in replicas {
            let text = client.get(r.url("/metrics")).send().await.unwrap().text().await.unwrap();
            let line = text.lines().find(|l| l.starts_with("spall_jobs_finished_total{status=\"succeeded\"}"));
            finished += line.and_then(|l| l.rsplit(' ').next()).and_then(|n| n.parse::<u64>().ok()).unwrap_or(0);
        }
        if finished == wanted {
            break;
        }
        assert!(finished < wanted, "{finished} successes counted for {wanted} jobs");
        assert!(Instant::now() < deadline, "{finished} successes counted for {wanted} jobs");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let recovered_s = (last_finished - returned).as_secs_f64();
    let lost =
        a.log_lines_with("the job store is unreachable").len() + b.log_lines_with("the job store is unreachable").len();
    let back =
        a.log_lines_with("the job store answers again").len() + b.log_lines_with("the job store answers again").len();
    assert!(lost >= 2 && back >= 2, "each replica logs the loss and the return: {lost} lost, {back} back");
    assert!(lost <= 6, "one line per state change, not one per retry: {lost}");
    eprintln!(
        "outage {outage:?}: {} answers needing the store refused, 503 p50 {p50:.3} s, max {max:.3} s (bound {bound} s); \
         {} jobs, the last finished {recovered_s:.1} s after the database returned; {accepted_during} accepted during",
        latencies.len(),
        wanted
    );
    assert!(a.terminate() && b.terminate(), "both replicas up to the end and exit cleanly");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_outage_shorter_than_the_lease_orphans_nothing() {
    two_replicas_through(
        Outage::Refused(Duration::from_millis(1000)),
        "an_outage_shorter_than_the_lease_orphans_nothing",
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_outage_longer_than_the_lease_orphans_nothing() {
    two_replicas_through(Outage::Refused(Duration::from_secs(4)), "an_outage_longer_than_the_lease_orphans_nothing")
        .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_black_holed_database_orphans_nothing() {
    two_replicas_through(Outage::BlackHole(Duration::from_secs(4)), "a_black_holed_database_orphans_nothing").await;
}
