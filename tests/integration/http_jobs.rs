//! The job machinery over HTTP with synthetic work (no physics, so each test controls exactly when a
//! job runs): queue limits, idempotency, listing, events and their resumption, failures and panics,
//! shutdown and draining. The real simulation is exercised end to end in `http_simulation.rs`.

use crate::common::*;
use serde_json::{Value, json};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// 0.1 s at 25.6 kHz, two channels: 2560 samples.
fn short_request() -> Value {
    json!({"output": {"duration_s": 0.1, "channels": ["accel_x", "accel_y"]}})
}

#[tokio::test]
async fn a_full_queue_answers_429_with_retry_after_and_queued_jobs_cancel_at_once() {
    let mut config = test_config();
    config.jobs.queue_capacity = 2;
    config.jobs.workers = 1;
    let gate = Arc::new(AtomicBool::new(false));
    let server = start(config, sine_work(256, Some(Arc::clone(&gate)))).await;
    let (_, running) = post(&server, &short_request()).await;
    let running = running["id"].as_str().unwrap().to_string();
    wait_status(&server, &running, |s| s["status"] == "running").await;
    let (a, queued) = post(&server, &short_request()).await;
    let (b, _) = post(&server, &short_request()).await;
    assert_eq!((a, b), (202, 202));
    assert_eq!(queued["status"], "queued");
    let r = server.client.post(server.url("/v1/simulations")).json(&short_request()).send().await.unwrap();
    assert_eq!(r.status(), 429);
    assert_eq!(r.headers()["retry-after"], "5");
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["type"], "https://spall.dev/problems/queue-full");
    assert_eq!(p["limit_name"], "jobs.queue_capacity");
    // Cancelling a queued job frees its place at once.
    let queued = queued["id"].as_str().unwrap();
    let r = server.client.delete(server.url(&format!("/v1/simulations/{queued}"))).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json::<Value>().await.unwrap()["status"], "cancelled");
    let (c, _) = post(&server, &short_request()).await;
    assert_eq!(c, 202);
    let metrics = server.client.get(server.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert!(metrics.contains("spall_queue_depth 2"), "{metrics}");
    assert!(metrics.contains(r#"spall_http_requests_total{method="POST",route="/v1/simulations",status="429"} 1"#));
    gate.store(true, Ordering::Relaxed);
    server.shutdown().await;
}

#[tokio::test]
async fn idempotency_key_same_body_same_job_other_body_422() {
    let server = start(test_config(), sine_work(512, None)).await;
    let send = |body: Value| {
        server.client.post(server.url("/v1/simulations")).header("Idempotency-Key", "nightly-42").json(&body).send()
    };
    let first: Value = send(short_request()).await.unwrap().json().await.unwrap();
    // Same content, other formatting and key order: the same job.
    let again = send(json!({"output": {"channels": ["accel_x", "accel_y"], "duration_s": 0.1}})).await.unwrap();
    assert_eq!(again.status(), 202);
    assert_eq!(again.headers()["idempotent-replayed"], "true");
    assert_eq!(again.json::<Value>().await.unwrap()["id"], first["id"]);
    let other = send(json!({"output": {"duration_s": 0.2}})).await.unwrap();
    assert_eq!(other.status(), 422);
    assert_eq!(other.json::<Value>().await.unwrap()["type"], "https://spall.dev/problems/idempotency-conflict");
    server.shutdown().await;
}

#[tokio::test]
async fn listing_is_newest_first_with_cursor_and_status_filter() {
    let server = start(test_config(), sine_work(512, None)).await;
    let mut ids = Vec::new();
    for _ in 0..5 {
        let (_, s) = post(&server, &short_request()).await;
        ids.push(s["id"].as_str().unwrap().to_string());
    }
    for id in &ids {
        wait_status(&server, id, |s| s["status"] == "succeeded").await;
    }
    let page: Value =
        server.client.get(server.url("/v1/simulations?limit=3")).send().await.unwrap().json().await.unwrap();
    let got: Vec<&str> = page["items"].as_array().unwrap().iter().map(|i| i["id"].as_str().unwrap()).collect();
    assert_eq!(got, vec![ids[4].as_str(), ids[3].as_str(), ids[2].as_str()]);
    let cursor = page["next_cursor"].as_str().unwrap();
    let next: Value = server
        .client
        .get(server.url(&format!("/v1/simulations?limit=3&cursor={cursor}&status=succeeded")))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let got: Vec<&str> = next["items"].as_array().unwrap().iter().map(|i| i["id"].as_str().unwrap()).collect();
    assert_eq!(got, vec![ids[1].as_str(), ids[0].as_str()]);
    assert!(next["next_cursor"].is_null());
    let none: Value =
        server.client.get(server.url("/v1/simulations?status=failed")).send().await.unwrap().json().await.unwrap();
    assert_eq!(none["items"], json!([]));
    server.shutdown().await;
}

#[tokio::test]
async fn events_carry_ids_chunks_progress_and_done_and_resume_from_last_event_id() {
    let server = start(test_config(), sine_work(512, None)).await;
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    let events = server.client.get(server.url(&format!("/v1/simulations/{id}/events"))).send().await.unwrap();
    assert_eq!(events.headers()["content-type"], "text/event-stream");
    let text = LineReader::new(events).rest().await.join("\n");
    let mut chunk_ids = Vec::new();
    let mut kinds = Vec::new();
    for block in text.split("\n\n").filter(|b| !b.trim().is_empty()) {
        let field =
            |name: &str| block.lines().find_map(|l| l.strip_prefix(&format!("{name}:")).map(|v| v.trim().to_string()));
        let (Some(kind), Some(event_id)) = (field("event"), field("id")) else { continue };
        if kind == "chunk" {
            chunk_ids.push(event_id.parse::<u64>().unwrap());
        }
        kinds.push(kind);
    }
    assert_eq!(chunk_ids, vec![1, 2, 3, 4, 5], "2560 samples in chunks of 512");
    assert_eq!(kinds.last().map(String::as_str), Some("done"));
    assert!(kinds.iter().any(|k| k == "progress"));

    let resumed = server
        .client
        .get(server.url(&format!("/v1/simulations/{id}/events")))
        .header("Last-Event-ID", "3")
        .send()
        .await
        .unwrap();
    let text = LineReader::new(resumed).rest().await.join("\n");
    let ids: Vec<&str> = text
        .split("\n\n")
        .filter(|b| b.contains("event:chunk") || b.contains("event: chunk"))
        .filter_map(|b| b.lines().find_map(|l| l.strip_prefix("id:")))
        .map(str::trim)
        .collect();
    assert_eq!(ids, vec!["4", "5"]);
    server.shutdown().await;
}

/// Opens the event stream of `id` with an optional `Last-Event-ID` and query; returns (status, body text).
async fn events_with(server: &TestServer, id: &str, last_event_id: Option<&str>, query: &str) -> (u16, String) {
    let mut request = server.client.get(server.url(&format!("/v1/simulations/{id}/events{query}")));
    if let Some(last) = last_event_id {
        request = request.header("Last-Event-ID", last);
    }
    let response = request.send().await.unwrap();
    let status = response.status().as_u16();
    (status, LineReader::new(response).rest().await.join("\n"))
}

/// The `(event, id, data)` of each event block of an SSE body.
fn sse_events(text: &str) -> Vec<(String, u64, Value)> {
    text.split("\n\n")
        .filter_map(|block| {
            let field = |name: &str| {
                block.lines().find_map(|l| l.strip_prefix(&format!("{name}:")).map(|v| v.trim().to_string()))
            };
            Some((field("event")?, field("id")?.parse().ok()?, serde_json::from_str(&field("data")?).ok()?))
        })
        .collect()
}

#[tokio::test]
async fn a_last_event_id_the_stream_never_sent_is_refused_and_done_counts_the_real_chunks() {
    let gate = Arc::new(AtomicBool::new(false));
    let server = start(test_config(), sine_work(512, Some(gate.clone()))).await;
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    // Running and held after its first chunk: ids up to 1 can have been sent, 2 cannot.
    wait_status(&server, &id, |s| s["status"] == "running" && s["progress"].as_f64().unwrap() > 0.0).await;
    let (code, text) = events_with(&server, &id, Some("2"), "").await;
    assert_eq!(code, 400, "{text}");
    gate.store(true, Ordering::Relaxed);
    wait_status(&server, &id, |s| s["status"] == "succeeded").await;

    // Finished with 5 chunks: `done` has id 6 and says 5 chunks, however the stream is resumed.
    for last in [None, Some("3"), Some("5"), Some("6")] {
        let (code, text) = events_with(&server, &id, last, "").await;
        assert_eq!(code, 200, "{last:?}: {text}");
        let events = sse_events(&text);
        let (kind, event_id, data) = events.last().unwrap();
        assert_eq!((kind.as_str(), *event_id), ("done", 6), "{last:?}: {text}");
        assert_eq!(data["chunks"], 5, "{last:?}: {text}");
        assert_eq!(data["samples"], 2560, "{last:?}: {text}");
        assert!(events.iter().all(|(_, i, _)| *i <= 6), "{last:?}: {text}");
    }
    for last in ["7", "99999"] {
        let (code, text) = events_with(&server, &id, Some(last), "").await;
        assert_eq!(code, 400, "{last}: {text}");
        let problem: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(problem["type"], "https://spall.dev/problems/invalid-parameter");
        assert_eq!(problem["errors"][0]["pointer"], "/Last-Event-ID");
        let message = problem["errors"][0]["message"].as_str().unwrap();
        assert!(message.contains("must be an event id this stream sent") && message.contains("(6)"), "{message}");
    }

    // The stream takes no query parameters: an unknown one is refused like on the other endpoints.
    let (code, text) = events_with(&server, &id, None, "?since=3").await;
    assert_eq!(code, 400, "{text}");
    let problem: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(problem["type"], "https://spall.dev/problems/invalid-parameter");
    assert!(problem["errors"][0]["message"].as_str().unwrap().contains("since"), "{problem}");
    server.shutdown().await;
}

#[tokio::test]
async fn a_failing_or_panicking_job_is_a_failed_job_with_a_problem_and_the_server_keeps_serving() {
    let factory: spall::jobs::WorkFactory = Arc::new(|_sim: &spall::sim::Simulation, _| -> spall::jobs::Work {
        Box::new(|ctx: &spall::jobs::RunContext| {
            ctx.emit(vec![vec![0.5; 100], vec![0.25; 100]])?;
            Err(spall::jobs::RunError::Failed(spall::store::JobFailure::Solver {
                message: "Newton did not converge at t = 0.0123 s".into(),
                time_s: Some(0.0123),
                iterations: Some(50),
                residual: Some(2.5e-3),
            }))
        })
    });
    let server = start(test_config(), factory).await;
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    let failed = wait_status(&server, &id, |s| s["status"] == "failed").await;
    let error = &failed["error"];
    assert_eq!(error["type"], "https://spall.dev/problems/solver-failure");
    assert_eq!((error["time_s"].as_f64(), error["iterations"].as_u64()), (Some(0.0123), Some(50)));
    assert_eq!(error["residual"], 2.5e-3);
    let lines =
        LineReader::new(server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap())
            .rest()
            .await;
    let last: Value = serde_json::from_str(lines.last().unwrap()).unwrap();
    assert_eq!(last["type"], "error");
    assert_eq!(last["problem_type"], "https://spall.dev/problems/solver-failure");
    assert_eq!(last["samples"], 100);
    assert_eq!(server.client.get(server.url("/healthz")).send().await.unwrap().status(), 200);
    server.shutdown().await;
}

#[tokio::test]
async fn shutdown_gives_back_what_the_grace_period_leaves_and_ends_open_streams_saying_so() {
    let mut config = test_config();
    config.server.shutdown_grace_s = 0.2;
    let gate = Arc::new(AtomicBool::new(false));
    let server = start(config, sine_work(256, Some(gate))).await;
    assert_eq!(server.client.get(server.url("/readyz")).send().await.unwrap().status(), 200);
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    wait_status(&server, &id, |s| s["status"] == "running").await;
    let follower = server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    let state = server.state.clone();
    let report = tokio::spawn(server.shutdown());
    let report = report.await.unwrap();
    assert_eq!(report.released, 1);
    assert!(report.clean);
    assert!(state.queue().is_draining());
    // The job is not lost: it waits in the queue for another instance (or this one's next life).
    let job = state.store().get(id.parse().unwrap()).await.unwrap();
    assert_eq!((job.status, job.attempt), (spall::store::JobStatus::Queued, 1));
    assert_eq!(job.previous_attempts[0].ended, spall::store::AttemptEnd::ReleasedAtShutdown);
    // The open stream ends, telling the client to ask again elsewhere, instead of holding the shutdown.
    let lines = LineReader::new(follower).rest().await;
    let end: Value = serde_json::from_str(lines.last().unwrap()).unwrap();
    assert_eq!((end["type"].as_str(), end["status"].as_u64()), (Some("error"), Some(503)), "{end}");
    assert_eq!(end["problem_type"], "https://spall.dev/problems/unavailable");
    assert!(end["detail"].as_str().unwrap().contains("went back to the queue"), "{end}");
}

#[tokio::test]
async fn on_shutdown_the_service_drains_unready_refusing_new_jobs_while_running_streams_complete() {
    let mut config = test_config();
    config.server.shutdown_grace_s = 30.0;
    let gate = Arc::new(AtomicBool::new(false));
    let mut server = start(config, sine_work(256, Some(gate.clone()))).await;
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    wait_status(&server, &id, |s| s["status"] == "running").await;
    let follower = server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    let events = server.client.get(server.url(&format!("/v1/simulations/{id}/events"))).send().await.unwrap();

    let _ = server.stop.take().unwrap().send(());
    // Draining: still listening, unready, refusing new jobs with a problem and Retry-After, serving reads.
    let mut ready = None;
    for _ in 0..500 {
        let r = server.client.get(server.url("/readyz")).send().await.expect("still listening while draining");
        if r.status() == 503 {
            ready = Some(r);
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    let ready = ready.expect("readyz turns 503 on shutdown");
    assert_eq!(ready.headers()["content-type"], "application/problem+json");
    let r = server.client.post(server.url("/v1/simulations")).json(&short_request()).send().await.unwrap();
    assert_eq!(r.status(), 503);
    assert_eq!(r.headers()["retry-after"], "5");
    let p: Value = r.json().await.unwrap();
    assert_eq!(p["type"], "https://spall.dev/problems/unavailable");
    assert_eq!((p["status"].as_u64(), p["retry_after_s"].as_u64()), (Some(503), Some(5)), "{p}");
    let (code, status) = get_json(&server, &format!("/v1/simulations/{id}")).await;
    assert_eq!((code, status["status"].as_str()), (200, Some("running")));
    assert!(!server.task.is_finished(), "the server waits for the running job");

    // The job finishes within the grace period; its open streams complete, then the server stops.
    gate.store(true, Ordering::Relaxed);
    let lines = LineReader::new(follower).rest().await;
    let end: Value = serde_json::from_str(lines.last().unwrap()).unwrap();
    assert_eq!((end["type"].as_str(), end["status"].as_str()), (Some("end"), Some("succeeded")), "{end}");
    assert_eq!(end["samples"], 2560);
    let text = LineReader::new(events).rest().await.join("\n");
    let last = sse_events(&text).pop().unwrap();
    assert_eq!((last.0.as_str(), last.2["status"].as_str()), ("done", Some("succeeded")), "{text}");
    let report = tokio::time::timeout(std::time::Duration::from_secs(20), server.task)
        .await
        .expect("the serve future ends after the drain")
        .unwrap()
        .unwrap();
    assert_eq!(report, spall::jobs::DrainReport { released: 0, clean: true });
}

#[tokio::test]
async fn while_draining_readiness_is_503_and_new_jobs_are_refused() {
    let server = start(test_config(), sine_work(256, None)).await;
    server.state.queue().start_draining();
    let r = server.client.get(server.url("/readyz")).send().await.unwrap();
    assert_eq!(r.status(), 503);
    assert_eq!(r.headers()["content-type"], "application/problem+json");
    let (code, p) = post(&server, &short_request()).await;
    assert_eq!(code, 503);
    assert_eq!(p["type"], "https://spall.dev/problems/unavailable");
    assert_eq!(server.client.get(server.url("/healthz")).send().await.unwrap().status(), 200);
    server.shutdown().await;
}

#[tokio::test]
async fn a_live_ndjson_stream_says_progress_while_the_job_has_no_new_chunk() {
    let mut config = test_config();
    config.server.stream_keepalive_s = 0.2;
    let gate = Arc::new(AtomicBool::new(false));
    let server = start(config, sine_work(512, Some(gate.clone()))).await;
    let (_, s) = post(&server, &short_request()).await;
    let id = s["id"].as_str().unwrap().to_string();
    let response = server.client.get(server.url(&format!("/v1/simulations/{id}/series"))).send().await.unwrap();
    assert_eq!(response.status(), 200);
    let mut lines = LineReader::new(response);
    let kind = |line: &str| serde_json::from_str::<Value>(line).unwrap()["type"].as_str().unwrap().to_owned();
    // The job is held after its first chunk: the stream must go on saying how far it is.
    let mut seen = Vec::new();
    let held = tokio::time::timeout(std::time::Duration::from_secs(60), async {
        while let Some(line) = lines.next_line().await {
            let progress_lines = seen.iter().filter(|l: &&String| kind(l) == "progress").count();
            let after_chunk = seen.iter().any(|l: &String| kind(l) == "chunk");
            seen.push(line);
            if after_chunk && progress_lines >= 2 {
                return;
            }
        }
    })
    .await;
    assert!(held.is_ok(), "no keep-alive line while the job was held: {seen:?}");
    let progress: Vec<spall::series::ProgressLine> = seen
        .iter()
        .filter(|l| kind(l) == "progress")
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("type");
            serde_json::from_value(v).expect("a progress line is a ProgressLine and nothing more")
        })
        .collect();
    let last = progress.last().unwrap();
    assert_eq!((last.status.as_str(), last.samples), ("running", 512), "{seen:?}");
    assert!(last.progress > 0.0 && last.progress < 1.0, "{seen:?}");
    gate.store(true, Ordering::Relaxed);
    seen.extend(lines.rest().await);
    // Between the keep-alives the signal is whole: the progress lines left out, the stream reads as usual.
    let signal: Vec<String> = seen.iter().filter(|l| kind(l) != "progress").cloned().collect();
    let (_, columns, end) = ndjson_columns(&signal);
    assert_eq!(columns[0].len(), 2560);
    assert_eq!((end["type"].as_str(), end["samples"].as_u64()), (Some("end"), Some(2560)));
    server.shutdown().await;
}
