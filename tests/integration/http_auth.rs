//! Access control through HTTP, on the memory, SQLite and PostgreSQL stores: tenants cannot list,
//! read, stream, cancel or delete each other's work (404 on every path, deleted jobs included); the
//! role matrix holds for every route of the router (a route without a rule fails here); a revoked key
//! is refused on the next request on every replica; one tenant's flood gets 429 while another tenant's
//! job still starts; `spall keys` works beside a running server; no keys on a network address is
//! refused at start.

use crate::common::stores::{Backend, TestStore};
use crate::common::{TestServer, sine_work, start_on, test_config};
use crate::per_backend;
use serde_json::{Value, json};
use spall::auth::{Access, NewKey, ROUTE_RULES, issue_key, required_access};
use spall::config::{AuthMode, Config};
use spall::jobs::{RunContext, RunOutcome, Work, WorkFactory};
use spall::store::{QuotaOverrides, Role, Store};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn keyed_config() -> Config {
    let mut c = test_config();
    c.auth.mode = AuthMode::ApiKey;
    c
}

async fn key(store: &dyn Store, tenant: &str, role: Role) -> String {
    key_with(store, tenant, role, QuotaOverrides::default()).await
}

async fn key_with(store: &dyn Store, tenant: &str, role: Role, quotas: QuotaOverrides) -> String {
    let new = NewKey { tenant: tenant.into(), role, name: format!("{tenant} {role:?}"), quotas };
    issue_key(store, new).await.unwrap().0.reveal()
}

async fn call(server: &TestServer, method: &str, path: &str, key: Option<&str>, body: Option<&Value>) -> (u16, Value) {
    let method = reqwest::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
    let mut request = server.client.request(method, server.url(path));
    if let Some(key) = key {
        request = request.bearer_auth(key);
    }
    if let Some(body) = body {
        request = request.json(body);
    }
    let response = request.send().await.unwrap();
    let status = response.status().as_u16();
    let text = response.text().await.unwrap();
    (status, serde_json::from_str(&text).unwrap_or(Value::String(text)))
}

async fn wait_done(server: &TestServer, id: &str, key: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (_, status) = call(server, "GET", &format!("/v1/simulations/{id}"), Some(key), None).await;
        if status["status"] == "succeeded" || Instant::now() > deadline {
            return status;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

per_backend!(
    a_tenant_cannot_see_or_touch_another_tenants_work,
    a_revoked_key_is_refused_on_the_next_request_on_every_replica,
    a_flood_from_one_tenant_is_refused_while_another_tenants_job_starts,
);

const SHORT: fn() -> Value = || json!({"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.05}});

async fn a_tenant_cannot_see_or_touch_another_tenants_work(t: TestStore) -> TestStore {
    let server = start_on(keyed_config(), Arc::clone(&t.store), sine_work(256, None)).await;
    let s = t.store.as_ref();
    let (a, b, admin) =
        (key(s, "a", Role::Submit).await, key(s, "b", Role::Submit).await, key(s, "ops", Role::Admin).await);

    let post_once = async |key: &str| {
        let request = server.client.post(server.url("/v1/simulations")).bearer_auth(key);
        request.header("idempotency-key", "same-key").json(&SHORT()).send().await.unwrap()
    };
    let response = post_once(&a).await;
    assert_eq!(response.status(), 202);
    let id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    assert_eq!(wait_done(&server, &id, &a).await["status"], "succeeded");

    // Every path of B's to A's job is a 404, as for a job that never existed.
    for (method, path) in [
        ("GET", format!("/v1/simulations/{id}")),
        ("GET", format!("/v1/simulations/{id}/series")),
        ("GET", format!("/v1/simulations/{id}/series?format=csv")),
        ("GET", format!("/v1/simulations/{id}/events")),
        ("GET", format!("/v1/simulations/{id}/spectrum")),
        ("DELETE", format!("/v1/simulations/{id}")),
    ] {
        let (status, body) = call(&server, method, &path, Some(&b), None).await;
        assert_eq!(status, 404, "{method} {path} as tenant b: {body}");
        assert_eq!(body["type"], "https://spall.dev/problems/not-found", "{body}");
    }
    let (_, list) = call(&server, "GET", "/v1/simulations", Some(&b), None).await;
    assert_eq!(list["items"], json!([]), "b lists none of a's jobs");
    // B's DELETE changed nothing: A still reads its job and its signal.
    assert_eq!(call(&server, "GET", &format!("/v1/simulations/{id}"), Some(&a), None).await.0, 200);
    assert_eq!(call(&server, "GET", &format!("/v1/simulations/{id}/series?format=json"), Some(&a), None).await.0, 200);

    // The same Idempotency-Key and body from B is B's own, new job.
    let response = post_once(&b).await;
    assert_eq!(response.status(), 202);
    assert!(response.headers().get("idempotent-replayed").is_none());
    let b_id = response.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    assert_ne!(b_id, id);
    wait_done(&server, &b_id, &b).await;

    // An admin sees every tenant's work.
    let (_, all) = call(&server, "GET", "/v1/simulations", Some(&admin), None).await;
    let ids: Vec<&str> = all["items"].as_array().unwrap().iter().map(|j| j["id"].as_str().unwrap()).collect();
    assert_eq!(ids, vec![b_id.as_str(), id.as_str()]);
    let (_, only_a) = call(&server, "GET", "/v1/simulations", Some(&a), None).await;
    assert_eq!(only_a["items"].as_array().unwrap().len(), 1);

    // Deleted, the job is 410 to its tenant and still 404 to another.
    assert_eq!(call(&server, "DELETE", &format!("/v1/simulations/{id}"), Some(&a), None).await.0, 204);
    assert_eq!(call(&server, "GET", &format!("/v1/simulations/{id}"), Some(&a), None).await.0, 410);
    assert_eq!(call(&server, "GET", &format!("/v1/simulations/{id}"), Some(&b), None).await.0, 404);
    assert_eq!(call(&server, "GET", &format!("/v1/simulations/{id}"), Some(&admin), None).await.0, 410);

    // Missing, malformed and unknown keys: 401 problems with WWW-Authenticate.
    let unknown = spall::auth::ApiKey::generate().unwrap().reveal();
    for header in [None, Some("Basic YTpi".to_string()), Some(format!("Bearer {unknown}"))] {
        let mut request = server.client.get(server.url("/v1/simulations"));
        if let Some(h) = &header {
            request = request.header("authorization", h);
        }
        let response = request.send().await.unwrap();
        assert_eq!(response.status(), 401, "{header:?}");
        assert!(response.headers()["www-authenticate"].to_str().unwrap().starts_with("Bearer"));
        assert_eq!(response.headers()["content-type"], "application/problem+json");
        let body: Value = response.json().await.unwrap();
        assert_eq!(body["type"], "https://spall.dev/problems/unauthorized", "{body}");
    }

    // /metrics counts by tenant.
    let (_, metrics) = call(&server, "GET", "/metrics", None, None).await;
    let text = metrics.as_str().unwrap();
    assert!(text.contains("spall_tenant_requests_total{tenant=\"b\",status=\"404\"} 7"), "{text}");
    assert!(text.contains("spall_tenant_jobs{tenant=\"b\",status=\"succeeded\"} 1"), "{text}");
    server.shutdown().await;
    t
}

async fn a_revoked_key_is_refused_on_the_next_request_on_every_replica(t: TestStore) -> TestStore {
    let replica_a = start_on(keyed_config(), Arc::clone(&t.store), sine_work(256, None)).await;
    // On PostgreSQL a second replica with its own connections; on the single-process stores, the same store.
    let second_store = match t.backend {
        Backend::Postgres => t.reopen().await.unwrap(),
        _ => Arc::clone(&t.store),
    };
    let replica_b = start_on(keyed_config(), second_store, sine_work(256, None)).await;
    let s = t.store.as_ref();
    let admin = key(s, "ops", Role::Admin).await;
    let (status, created) =
        call(&replica_a, "POST", "/v1/keys", Some(&admin), Some(&json!({"tenant": "plant-a", "role": "read"}))).await;
    assert_eq!(status, 201, "{created}");
    let reader = created["key"].as_str().unwrap().to_string();
    let id = created["id"].as_str().unwrap().to_string();
    assert!(reader.starts_with(&format!("spall_{id}_")));
    for replica in [&replica_a, &replica_b] {
        assert_eq!(call(replica, "GET", "/v1/simulations", Some(&reader), None).await.0, 200);
    }
    // Listed without its secret.
    let (_, keys) = call(&replica_b, "GET", "/v1/keys", Some(&admin), None).await;
    assert!(!keys.to_string().contains(reader.rsplit('_').next().unwrap()), "{keys}");
    let listed = keys["items"].as_array().unwrap().iter().find(|k| k["id"] == id.as_str()).unwrap();
    assert_eq!((listed["tenant"].as_str(), listed["role"].as_str()), (Some("plant-a"), Some("read")));

    let (status, revoked) = call(&replica_a, "DELETE", &format!("/v1/keys/{id}"), Some(&admin), None).await;
    assert_eq!(status, 200, "{revoked}");
    assert!(revoked["revoked_at"].is_string());
    for replica in [&replica_b, &replica_a] {
        let (status, body) = call(replica, "GET", "/v1/simulations", Some(&reader), None).await;
        assert_eq!(status, 401, "{body}");
        assert!(body["detail"].as_str().unwrap().contains("revoked"), "{body}");
    }
    assert_eq!(call(&replica_a, "DELETE", "/v1/keys/000000000000", Some(&admin), None).await.0, 404);
    replica_b.shutdown().await;
    replica_a.shutdown().await;
    t
}

/// Work that takes `per_job` of wall time and emits one short chunk.
fn slow_work(per_job: Duration) -> WorkFactory {
    Arc::new(move |sim: &spall::sim::Simulation, _| -> Work {
        let channels = sim.config.output.channels.len();
        Box::new(move |ctx: &RunContext| {
            let until = Instant::now() + per_job;
            while Instant::now() < until && !ctx.is_cancelled() {
                std::thread::sleep(Duration::from_millis(5));
            }
            ctx.emit(vec![vec![0.0; 4]; channels])?;
            Ok(RunOutcome::default())
        })
    })
}

async fn a_flood_from_one_tenant_is_refused_while_another_tenants_job_starts(t: TestStore) -> TestStore {
    let mut config = keyed_config();
    config.jobs.workers = 1;
    config.jobs.queue_capacity = 1000;
    config.auth.quotas.max_queued_jobs = 8;
    let server = start_on(config, Arc::clone(&t.store), slow_work(Duration::from_millis(400))).await;
    // The request-rate buckets see no time pass during the flood, however slow this machine is:
    // the 30-token burst, then exactly 10 refusals.
    let frozen = Instant::now();
    server.state.rate_limiter().use_clock(Arc::new(move || frozen));
    let s = t.store.as_ref();
    let flood_rate = QuotaOverrides { requests_per_s: Some(2.0), burst: Some(30), ..QuotaOverrides::default() };
    let flooder = key_with(s, "flooder", Role::Submit, flood_rate).await;
    let patient = key(s, "patient", Role::Submit).await;

    let body = json!({"output": {"duration_s": 0.01, "channels": ["accel_y"]}});
    let mut refusals = std::collections::BTreeMap::<String, u64>::new();
    let mut accepted = 0;
    for _ in 0..40 {
        let response =
            server.client.post(server.url("/v1/simulations")).bearer_auth(&flooder).json(&body).send().await.unwrap();
        match response.status().as_u16() {
            202 => accepted += 1,
            429 => {
                let retry_after: u64 = response.headers()["retry-after"].to_str().unwrap().parse().unwrap();
                assert!(retry_after >= 1);
                let problem: Value = response.json().await.unwrap();
                let name = problem["limit_name"].as_str().unwrap().to_string();
                assert!(problem["limit"].is_number(), "{problem}");
                *refusals.entry(name).or_default() += 1;
            }
            other => panic!("flood got {other}: {:?}", response.text().await),
        }
    }
    // 8 queued at most, plus the one a worker took; the burst (30) runs out before the 40th request.
    assert!((8..=10).contains(&accepted), "{accepted} accepted, refusals {refusals:?}");
    assert_eq!(refusals.get("auth.quotas.max_queued_jobs").copied().unwrap_or(0) + accepted, 30, "{refusals:?}");
    assert_eq!(refusals.get("auth.quotas.requests_per_s"), Some(&10), "{refusals:?}");

    // The other tenant is neither rate-limited nor queued behind the flood: its job starts next.
    let posted = Instant::now();
    let (status, job) = call(&server, "POST", "/v1/simulations", Some(&patient), Some(&body)).await;
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().unwrap();
    loop {
        let (_, status) = call(&server, "GET", &format!("/v1/simulations/{id}"), Some(&patient), None).await;
        if status["status"] != "queued" {
            break;
        }
        assert!(posted.elapsed() < Duration::from_secs(5), "the patient tenant's job waited behind the flood");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let waited = posted.elapsed();
    let (_, flood) = call(&server, "GET", "/v1/simulations?status=queued&limit=100", Some(&patient), None).await;
    assert_eq!(flood["items"], json!([]), "the patient tenant sees none of the flood");
    let queued = t.store.stats().await.unwrap().jobs_by_tenant;
    assert!(
        queued
            .iter()
            .any(|(tenant, status, n)| tenant == "flooder" && *status == spall::store::JobStatus::Queued && *n >= 5),
        "the flood still waits while the patient tenant's job started after {waited:?}: {queued:?}"
    );
    server.shutdown().await;
    t
}

#[tokio::test]
async fn every_route_has_a_rule_and_the_role_matrix_holds() {
    let store: Arc<dyn Store> = Arc::new(spall::store::MemoryStore::new());
    let mut config = keyed_config();
    config.auth.open_metrics = false;
    config.auth.open_docs = false;
    let server = start_on(config, Arc::clone(&store), sine_work(256, None)).await;
    let keys = [
        (Role::Read, key(store.as_ref(), "t", Role::Read).await),
        (Role::Submit, key(store.as_ref(), "t", Role::Submit).await),
        (Role::Admin, key(store.as_ref(), "t", Role::Admin).await),
    ];
    let doc = serde_json::to_value(spall::http::openapi()).unwrap();
    let mut checked = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in ["get", "post", "delete", "put", "patch"] {
            let Some(operation) = item.get(method) else { continue };
            let http_method = axum::http::Method::from_bytes(method.to_uppercase().as_bytes()).unwrap();
            let access = required_access(&http_method, path)
                .unwrap_or_else(|| panic!("{method} {path} has no rule in spall::auth::ROUTE_RULES"));
            let concrete =
                path.replace("{id}", "0190f0f0-0000-7000-8000-000000000000").replace("{designation}", "UER204");
            let body = (method == "post").then(|| json!({}));
            let needed = match access {
                Access::Open => None,
                Access::Role(role) => Some(role),
                Access::Metrics => Some(Role::Admin),
                Access::Docs => Some(Role::Read),
            };
            let (anonymous, anonymous_body) = call(&server, method, &concrete, None, body.as_ref()).await;
            let responses = operation["responses"].as_object().unwrap();
            match needed {
                None => {
                    assert_ne!(anonymous, 401, "{method} {path} is open");
                    assert!(operation.get("security").is_none(), "{method} {path}: an open route declares no security");
                }
                Some(needed) => {
                    assert_eq!(anonymous, 401, "{method} {path} without a key: {anonymous_body}");
                    assert!(responses.contains_key("401"), "{method} {path} documents 401");
                    assert!(operation["security"].to_string().contains("api_key"), "{method} {path} names the scheme");
                    if needed > Role::Read {
                        assert!(responses.contains_key("403"), "{method} {path} documents 403");
                    }
                    for (role, key) in &keys {
                        let (status, body) = call(&server, method, &concrete, Some(key), body.as_ref()).await;
                        if *role >= needed {
                            assert!(![401, 403].contains(&status), "{method} {path} as {role:?}: {status} {body}");
                        } else {
                            assert_eq!(status, 403, "{method} {path} as {role:?}: {body}");
                            assert_eq!(body["type"], "https://spall.dev/problems/forbidden");
                        }
                    }
                }
            }
            checked += 1;
        }
    }
    // The docs page and the page at / (its script and style) are the routes outside the spec.
    let outside_spec = |path: &str| path.starts_with("/docs") || ["/", "/page.js", "/page.css"].contains(&path);
    let rules_in_spec = ROUTE_RULES.iter().filter(|(_, path, _)| !outside_spec(path)).count();
    assert_eq!(checked, rules_in_spec, "every documented operation was checked, and only those");
    // Every rule names a route that exists.
    for (method, path, _) in ROUTE_RULES {
        let documented = doc["paths"].get(*path).and_then(|item| item.get(method.as_str().to_lowercase())).is_some();
        assert!(documented || outside_spec(path), "{method} {path} has a rule but no route");
    }
    // The page holds no data: it is served without a key (and asks for one on its first 401).
    for path in ["/", "/page.js", "/page.css"] {
        assert_eq!(call(&server, "GET", path, None, None).await.0, 200, "{path}");
    }
    // A method a route does not have is a 405, with or without a key, never served.
    assert_eq!(call(&server, "POST", "/healthz", None, None).await.0, 405);
    assert_eq!(call(&server, "PUT", "/v1/simulations", Some(&keys[2].1), None).await.0, 405);
    // The docs page needs a key when open_docs is off, and is served with one.
    assert_eq!(call(&server, "GET", "/docs/", None, None).await.0, 401);
    assert_eq!(call(&server, "GET", "/docs/", Some(&keys[0].1), None).await.0, 200);
    assert_eq!(doc["components"]["securitySchemes"]["api_key"]["scheme"], "bearer");
    server.shutdown().await;
}

#[test]
fn serving_without_keys_on_a_network_address_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(["serve", "--bind", "0.0.0.0:0"])
        .env("SPALL_STORE__PATH", dir.path().join("s.db"))
        .env_remove("SPALL_AUTH__MODE")
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("auth.mode = \"api_key\"") && stderr.contains("0.0.0.0:0"), "{stderr}");
    assert!(!dir.path().join("s.db").exists(), "refused before opening the store");

    let mut config = Config::embedded_default();
    assert_eq!(spall::service::start_refusal(&config), None, "the loopback default starts");
    config.server.bind = "[::]:8080".parse().unwrap();
    assert!(spall::service::start_refusal(&config).is_some());
    config.auth.allow_anonymous_on_network = true;
    assert_eq!(spall::service::start_refusal(&config), None, "explicitly allowed");
    config.auth.allow_anonymous_on_network = false;
    config.auth.mode = AuthMode::ApiKey;
    assert_eq!(spall::service::start_refusal(&config), None, "with keys");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn spall_keys_create_list_and_revoke_beside_a_running_server() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("spall.db");
    let env = [("SPALL_STORE__PATH", db.display().to_string()), ("SPALL_AUTH__MODE", "api_key".to_string())];
    let server = crate::common::binary::Binary::start(&env);
    let keys = |args: &[&str]| {
        let output = std::process::Command::new(env!("CARGO_BIN_EXE_spall"))
            .arg("keys")
            .args(args)
            .envs(env.iter().map(|(k, v)| (k.to_string(), v.clone())))
            .output()
            .unwrap();
        assert!(output.status.success(), "spall keys {args:?}: {}", String::from_utf8_lossy(&output.stderr));
        String::from_utf8(output.stdout).unwrap()
    };
    let key = keys(&["create", "--tenant", "plant-a", "--role", "submit", "--name", "line 3"]).trim().to_string();
    let id = spall::auth::ApiKey::parse(&key).expect("the printed key parses").id;
    let listed = keys(&["list"]);
    let row = listed.lines().find(|l| l.starts_with(&id)).unwrap_or_else(|| panic!("{listed}"));
    assert!(row.contains("plant-a\tsubmit") && row.ends_with("line 3") && !listed.contains(&key), "{listed}");

    let client = reqwest::Client::new();
    let get = async |key: &str| {
        client.get(server.url("/v1/simulations")).bearer_auth(key).send().await.unwrap().status().as_u16()
    };
    assert_eq!(get(&key).await, 200, "the running server accepts a key made beside it");
    assert!(keys(&["revoke", &id]).starts_with(&id));
    // Each key change leaves an audit line naming the key, never the key itself.
    let audit = std::process::Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(["keys", "revoke", &id])
        .envs(env.iter().map(|(k, v)| (k.to_string(), v.clone())))
        .env("SPALL_LOG__FORMAT", "json")
        .output()
        .unwrap();
    let line = String::from_utf8_lossy(&audit.stderr).lines().find(|l| l.contains("\"audit\"")).map(str::to_owned);
    let line: Value = serde_json::from_str(&line.expect("an audit line on stderr")).unwrap();
    assert_eq!((line["action"].as_str(), line["revoked_key"].as_str()), (Some("key_revoke"), Some(id.as_str())));
    assert!(!line.to_string().contains(&key[key.len() - 64..]), "{line}");
    assert_eq!(get(&key).await, 401, "and refuses it once revoked");

    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(["keys", "create", "--tenant", "Bad Name", "--role", "read"])
        .envs(env.iter().map(|(k, v)| (k.to_string(), v.clone())))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/tenant"), "{}", String::from_utf8_lossy(&bad.stderr));
    assert!(server.terminate());
}
