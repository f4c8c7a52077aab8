//! Accepted work survives the process, against the real binary: `kill -9` mid-job on SQLite and a
//! restart on the same file; two replicas on one PostgreSQL (a job posted to A streamed live from B, A
//! killed mid-job and B finishing it, a cancel through B stopping a job on A); 200 short jobs through two
//! replicas, each run exactly once; a campaign killed mid-way on SQLite that finishes after the restart
//! with every record once. The PostgreSQL tests need `SPALL_TEST_DATABASE_URL` (see
//! `tests/integration/common/stores.rs`).

use crate::common::binary::Binary;
use crate::common::stores::{fresh_schema, postgres_url};
use crate::common::{LineReader, ndjson_columns};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// A job of `duration_s` of signal (one channel, so a kill lands mid-job on any machine).
fn request(duration_s: f64, seed: u64) -> Value {
    json!({"preset": "zheng2024-outer-2100", "output": {"duration_s": duration_s, "channels": ["accel_y"]}, "seed": seed})
}

async fn post(client: &reqwest::Client, server: &Binary, body: &Value) -> String {
    let r = client.post(server.url("/v1/simulations")).json(body).send().await.unwrap();
    assert_eq!(r.status(), 202, "{:?}", r.text().await);
    r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string()
}

async fn status(client: &reqwest::Client, server: &Binary, id: &str) -> Value {
    client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap().json().await.unwrap()
}

/// Polls until `pred` holds (up to `within`), returning the last status.
async fn wait_for(
    client: &reqwest::Client,
    server: &Binary,
    id: &str,
    within: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + within;
    loop {
        let s = status(client, server, id).await;
        if pred(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "{id} never got there: {s}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The whole NDJSON series of a job (following it live to its end), checked for framing: consecutive
/// chunk indices and start times, an `end` line whose count is the samples received.
async fn series(client: &reqwest::Client, server: &Binary, id: &str) -> (Vec<f32>, Value) {
    let r = client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    let lines = LineReader::new(r).rest().await;
    let (_, columns, end) = ndjson_columns(&lines);
    (columns.into_iter().next().unwrap_or_default(), end)
}

fn planned_samples(status: &Value) -> u64 {
    status["plan"]["output_samples"].as_u64().expect("the plan says how many samples")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_on_sqlite_loses_nothing_accepted_and_the_running_job_finishes_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let env = vec![
        ("SPALL_STORE__PATH", dir.path().join("spall.db").display().to_string()),
        ("SPALL_JOBS__WORKERS", "1".to_string()),
        ("SPALL_STORE__INSTANCE_NAME", "durability-sqlite".to_string()),
    ];
    let client = reqwest::Client::new();
    let first = Binary::start(&env);
    // One finished job, one running when the process dies, two still queued behind it.
    let done = post(&client, &first, &request(0.1, 1)).await;
    let done_before = wait_for(&client, &first, &done, Duration::from_secs(60), |s| s["status"] == "succeeded").await;
    let (done_samples, _) = series(&client, &first, &done).await;
    let running = post(&client, &first, &request(3.0, 2)).await;
    let queued: Vec<String> =
        vec![post(&client, &first, &request(0.2, 3)).await, post(&client, &first, &request(0.2, 4)).await];
    wait_for(&client, &first, &running, Duration::from_secs(60), |s| s["progress"].as_f64().unwrap_or(0.0) > 0.2).await;
    first.kill9();

    let second = Binary::start(&env);
    let rescued = second.log_lines_with("previous life");
    assert!(!rescued.is_empty(), "the restarted process rescues its previous life's job at once");
    let after = wait_for(&client, &second, &running, Duration::from_secs(120), |s| s["status"] == "succeeded").await;
    assert_eq!(after["attempt"], 2, "{after}");
    assert_eq!(after["previous_attempts"][0]["ended"], "instance_lost", "{after}");
    assert_eq!(after["previous_attempts"][0]["instance"], "durability-sqlite");
    for id in &queued {
        let s = wait_for(&client, &second, id, Duration::from_secs(60), |s| s["status"] == "succeeded").await;
        assert_eq!(s["attempt"], 1, "a job that never ran before the kill runs once: {s}");
    }
    // The finished job is exactly as it was.
    let done_after = status(&client, &second, &done).await;
    assert_eq!(done_after, done_before);
    assert_eq!(series(&client, &second, &done).await.0, done_samples);
    // The rescued job's series: complete, in order (checked by the framing), and the very signal a run
    // that was never interrupted gives (same request, same seed).
    let (samples, end) = series(&client, &second, &running).await;
    assert_eq!(samples.len() as u64, planned_samples(&after), "no sample missing or repeated");
    assert_eq!((end["type"].as_str(), end["samples"].as_u64()), (Some("end"), Some(samples.len() as u64)));
    let reference = post(&client, &second, &request(3.0, 2)).await;
    wait_for(&client, &second, &reference, Duration::from_secs(120), |s| s["status"] == "succeeded").await;
    let (expected, _) = series(&client, &second, &reference).await;
    assert!(samples.iter().zip(&expected).all(|(a, b)| a.to_bits() == b.to_bits()) && samples.len() == expected.len());
    assert!(second.terminate(), "a clean exit after the restart");
    eprintln!(
        "kill -9 on SQLite: 4 jobs accepted before the kill, 4 finished after the restart; the running one in 2 \
         attempts; {} samples, 0 lost or repeated",
        samples.len()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_campaign_killed_mid_way_finishes_after_the_restart_with_every_record_once() {
    let dir = tempfile::tempdir().unwrap();
    let env = vec![
        ("SPALL_STORE__PATH", dir.path().join("spall.db").display().to_string()),
        ("SPALL_JOBS__WORKERS", "1".to_string()),
        ("SPALL_STORE__INSTANCE_NAME", "durability-campaign".to_string()),
    ];
    let client = reqwest::Client::new();
    let first = Binary::start(&env);
    let body = json!({"kind": "sweep",
        "base": {"preset": "zheng2024-outer-2100", "output": {"duration_s": 2.0, "channels": ["accel_y"]}},
        "axes": [{"pointer": "/operating/shaft_speed_rpm", "values": [1500, 1800, 2100, 2400]}],
        "seed": 5});
    let r = client.post(first.url("/v1/campaigns")).json(&body).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let campaign = r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let manifest = |server: &Binary| {
        let url = server.url(&format!("/v1/campaigns/{campaign}/manifest"));
        let client = client.clone();
        async move { client.get(url).send().await.unwrap().json::<Value>().await.unwrap() }
    };
    let ids: Vec<String> = manifest(&first).await["records"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_str().unwrap().to_string())
        .collect();
    // One worker takes the records in order: kill while the second one runs.
    wait_for(&client, &first, &ids[0], Duration::from_secs(120), |s| s["status"] == "succeeded").await;
    wait_for(&client, &first, &ids[1], Duration::from_secs(60), |s| s["progress"].as_f64().unwrap_or(0.0) > 0.2).await;
    first.kill9();

    let second = Binary::start(&env);
    let deadline = Instant::now() + Duration::from_secs(240);
    let done = loop {
        let s: Value =
            client.get(second.url(&format!("/v1/campaigns/{campaign}"))).send().await.unwrap().json().await.unwrap();
        if s["status"] != "running" && s["status"] != "queued" {
            break s;
        }
        assert!(Instant::now() < deadline, "the campaign never finished: {s}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!((done["status"].as_str(), done["counts"]["succeeded"].as_u64()), (Some("succeeded"), Some(4)), "{done}");
    let rows = manifest(&second).await["records"].as_array().unwrap().clone();
    assert_eq!(rows.iter().map(|r| r["id"].as_str().unwrap().to_string()).collect::<Vec<_>>(), ids, "the same records");
    for (i, id) in ids.iter().enumerate() {
        let s = status(&client, &second, id).await;
        // Only the record the kill interrupted ran twice; its first attempt is named as lost.
        let attempts = if i == 1 { 2 } else { 1 };
        assert_eq!(s["attempt"], attempts, "record {i}: {s}");
        if i == 1 {
            assert_eq!(s["previous_attempts"][0]["ended"], "instance_lost");
        }
        let (samples, end) = series(&client, &second, id).await;
        assert_eq!(samples.len() as u64, planned_samples(&s), "record {i}: no sample missing or repeated");
        assert_eq!(end["samples"].as_u64(), Some(samples.len() as u64));
    }
    assert!(second.terminate(), "a clean exit after the restart");
}

/// Replica environment on one PostgreSQL schema, with a short lease so that rescue is quick to test.
fn replica_env(url: &str, name: &str) -> Vec<(&'static str, String)> {
    vec![
        ("SPALL_STORE__BACKEND", "postgres".into()),
        ("SPALL_STORE__URL", url.into()),
        ("SPALL_STORE__HEARTBEAT_S", "0.5".into()),
        ("SPALL_STORE__LEASE_S", "2".into()),
        ("SPALL_STORE__INSTANCE_NAME", name.into()),
        ("SPALL_JOBS__WORKERS", "1".into()),
        ("SPALL_SERVER__SHUTDOWN_GRACE_S", "1".into()),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_replicas_on_postgres_stream_rescue_and_cancel_each_others_jobs() {
    let Some(base) = postgres_url("two_replicas_on_postgres_stream_rescue_and_cancel_each_others_jobs") else { return };
    let (_schema, url) = fresh_schema(&base).await;
    let client = reqwest::Client::new();

    // A job posted to A, running on A, followed live from B, cancelled through B.
    let a = Binary::start(&replica_env(&url, "replica-a"));
    let j1 = post(&client, &a, &request(6.0, 11)).await;
    wait_for(&client, &a, &j1, Duration::from_secs(60), |s| s["status"] == "running").await;
    let b = Binary::start(&replica_env(&url, "replica-b"));
    let follow = client.get(b.url(&format!("/v1/simulations/{j1}/series"))).send().await.unwrap();
    let mut lines = LineReader::new(follow);
    let header: Value = serde_json::from_str(&lines.next_line().await.unwrap()).unwrap();
    assert_eq!(header["type"], "header");
    let chunk: Value = serde_json::from_str(&lines.next_line().await.unwrap()).unwrap();
    assert_eq!(chunk["type"], "chunk", "B streams the chunks A computes, live");
    assert_ne!(status(&client, &b, &j1).await["status"], "succeeded");
    let asked = Instant::now();
    let r = client.delete(b.url(&format!("/v1/simulations/{j1}"))).send().await.unwrap();
    assert_eq!(r.status(), 202, "B asks A to stop it");
    wait_for(&client, &b, &j1, Duration::from_secs(10), |s| s["status"] == "cancelled").await;
    let stopped_in = asked.elapsed();
    assert!(
        stopped_in < Duration::from_secs(3),
        "a cancel through B stops the job on A in about a second: {stopped_in:?}"
    );
    let rest = lines.rest().await;
    let end: Value = serde_json::from_str(rest.last().unwrap()).unwrap();
    assert_eq!((end["type"].as_str(), end["status"].as_str()), (Some("end"), Some("cancelled")), "{end}");

    // B leaves cleanly, a job starts on A, B comes back and follows it; A is killed mid-job; B finishes it.
    assert!(b.terminate());
    let j2 = post(&client, &a, &request(4.0, 12)).await;
    wait_for(&client, &a, &j2, Duration::from_secs(60), |s| s["progress"].as_f64().unwrap_or(0.0) > 0.1).await;
    let b = Binary::start(&replica_env(&url, "replica-b"));
    let follower = tokio::spawn({
        let client = client.clone();
        let url = b.url(&format!("/v1/simulations/{j2}/series"));
        async move { LineReader::new(client.get(url).send().await.unwrap()).rest().await }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let killed = Instant::now();
    a.kill9();
    let finished = wait_for(&client, &b, &j2, Duration::from_secs(120), |s| s["status"] == "succeeded").await;
    let rescue_s = killed.elapsed().as_secs_f64();
    assert_eq!(finished["attempt"], 2, "{finished}");
    assert_eq!(finished["previous_attempts"][0]["instance"], "replica-a");
    let lines = follower.await.unwrap();
    let (_, columns, end) = ndjson_columns(&lines);
    assert_eq!(columns[0].len() as u64, planned_samples(&finished), "the stream on B lost and repeated nothing");
    assert_eq!(end["status"], "succeeded");
    eprintln!(
        "PostgreSQL: cancel through B stopped A's job in {stopped_in:?}; A killed, B finished its job {rescue_s:.1} s later (lease 2 s)"
    );
    assert!(b.terminate());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_hundred_short_jobs_through_two_replicas_each_run_exactly_once() {
    let Some(base) = postgres_url("two_hundred_short_jobs_through_two_replicas_each_run_exactly_once") else { return };
    let (_schema, url) = fresh_schema(&base).await;
    let client = reqwest::Client::new();
    let mut env_a = replica_env(&url, "many-a");
    let mut env_b = replica_env(&url, "many-b");
    for env in [&mut env_a, &mut env_b] {
        env.push(("SPALL_JOBS__QUEUE_CAPACITY", "500".into()));
        env.push(("SPALL_JOBS__WORKERS", "2".into()));
    }
    let replicas = [Binary::start(&env_a), Binary::start(&env_b)];
    let short = json!({"output": {"duration_s": 0.01, "settle_s": 0.0, "channels": ["accel_y"]}});
    let mut ids = Vec::new();
    for k in 0..200 {
        ids.push(post(&client, &replicas[k % 2], &short).await);
    }
    for (k, id) in ids.iter().enumerate() {
        let s = wait_for(&client, &replicas[(k + 1) % 2], id, Duration::from_secs(300), |s| s["status"] == "succeeded")
            .await;
        assert_eq!(s["attempt"], 1, "{s}");
        assert!(s["previous_attempts"].as_array().unwrap().is_empty());
    }
    let mut finished = 0u64;
    for r in &replicas {
        let text = client.get(r.url("/metrics")).send().await.unwrap().text().await.unwrap();
        let line = text.lines().find(|l| l.starts_with("spall_jobs_finished_total{status=\"succeeded\"}"));
        finished += line.and_then(|l| l.rsplit(' ').next()).and_then(|n| n.parse::<u64>().ok()).unwrap_or(0);
    }
    assert_eq!(finished, 200, "the replicas' own counts add up to one run per job");
    for r in replicas {
        assert!(r.terminate());
    }
}
