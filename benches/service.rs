//! Service benchmark (prints figures; asserts nothing), for each store backend (memory, SQLite, and
//! PostgreSQL when `SPALL_TEST_DATABASE_URL` is set):
//! 1. overhead: POST + the full NDJSON stream of a 1 s default job, against `sim::run` of the same
//!    request in-process (normalisation included, chunks dropped as they come);
//! 2. time from POST to the first chunk line;
//! 3. throughput of 8 concurrent jobs on 2 workers against one job;
//! 4. queue overhead per short job: submit -> claimed -> finished with no simulation work;
//! 5. (PostgreSQL) a chunk committed through one store object to a follower of another (two replicas'
//!    stores on one database): the NOTIFY path.
//!
//! `cargo bench --bench service` (release profile). Targets: overhead <= 1.10x with memory and SQLite,
//! <= 1.15x with PostgreSQL; 8-job throughput >= 1.8x; queue overhead <= 5 ms; chunk A -> B <= 100 ms.
//!
//! The machine is shared, so wall times move with the load of others: the in-process and HTTP runs
//! are interleaved, the process's CPU time (server, client and solver together, from /proc) is
//! reported beside the wall time, and the load average is printed before and after.

use futures_util::StreamExt;
use spall::config::{Config, StoreBackend};
use spall::http::serve;
use spall::jobs::{NewJob, RunOutcome, SimulationJob, TenantQuota, WorkFactory};
use spall::sim::{Flow, SimulationRequest, normalize, run};
use spall::store::{
    Admit, DEFAULT_TENANT, Instance, JobPayload, JobRecord, NewJobRow, PostgresStore, SeriesPlan, Store, StoredChunk,
};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

const REPEATS: usize = 9;

/// CPU seconds this process has used, all threads (Linux /proc; USER_HZ = 100); NaN elsewhere.
fn cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return f64::NAN };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some((_, rest)) = stat.rsplit_once(')') else { return f64::NAN };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    match (fields.get(11).and_then(|v| v.parse::<f64>().ok()), fields.get(12).and_then(|v| v.parse::<f64>().ok())) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map_or_else(|_| "?".into(), |l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    xs[xs.len() / 2]
}

/// The fastest run: the least disturbed by the other processes of a shared machine.
fn best(xs: &[f64]) -> f64 {
    xs.iter().copied().fold(f64::INFINITY, f64::min)
}

/// `sim::run` of the request on this thread: (wall s, CPU s).
fn in_process(config: &Config, request: &SimulationRequest) -> (f64, f64) {
    let (t, cpu) = (Instant::now(), cpu_s());
    let sim = normalize(request, &config.limits.simulation_limits()).expect("the default request is valid");
    let cancel = AtomicBool::new(false);
    let mut samples = 0u64;
    let summary = run(&sim, config.jobs.chunk_samples, &cancel, &mut |_| {}, &mut |chunk| {
        samples += chunk.len() as u64;
        Flow::Continue
    })
    .unwrap_or_else(|e| panic!("the in-process run failed: {e}"));
    let elapsed = (t.elapsed().as_secs_f64(), cpu_s() - cpu);
    assert_eq!((samples, summary.output_samples), (sim.config.timing.output_samples, samples));
    elapsed
}

/// POSTs `body` and reads the whole NDJSON stream; returns (time to first chunk, total time, samples).
async fn over_http(client: &reqwest::Client, base: &str, body: &serde_json::Value) -> (f64, f64, u64) {
    let t = Instant::now();
    let created: serde_json::Value =
        client.post(format!("{base}/v1/simulations")).json(body).send().await.unwrap().json().await.unwrap();
    let id = created["id"].as_str().expect("accepted").to_string();
    let response = client.get(format!("{base}/v1/simulations/{id}/series")).send().await.unwrap();
    let mut stream = response.bytes_stream();
    let mut pending = Vec::new();
    let mut first_chunk = None;
    let mut samples = 0;
    while let Some(piece) = stream.next().await {
        pending.extend_from_slice(&piece.unwrap());
        while let Some(pos) = pending.iter().position(|b| *b == b'\n') {
            let line: Vec<u8> = pending.drain(..=pos).collect();
            if line.starts_with(br#"{"type":"chunk""#) {
                first_chunk.get_or_insert_with(|| t.elapsed().as_secs_f64());
                continue;
            }
            // The header and the last line are small: parse them.
            let v: serde_json::Value = serde_json::from_slice(&line).unwrap();
            match v["type"].as_str() {
                Some("end") => samples = v["samples"].as_u64().unwrap(),
                Some("error") => panic!("the job failed: {v}"),
                _ => {}
            }
        }
    }
    (first_chunk.unwrap_or(f64::NAN), t.elapsed().as_secs_f64(), samples)
}

async fn start(config: Config) -> (String, tokio::sync::oneshot::Sender<()>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let state = spall::service::start(config, spall::jobs::simulation::real_work(), addr.port()).await.unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(serve(listener, state, async move {
        let _ = rx.await;
    }));
    (format!("http://{addr}"), tx)
}

/// A new schema in the database at `base`, and the URL of it.
async fn fresh_schema(base: &str) -> String {
    let schema = format!("spall_bench_{}", uuid::Uuid::now_v7().simple());
    let pool = sqlx::PgPool::connect(base).await.expect("the bench database accepts connections");
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE SCHEMA {schema}"))).execute(&pool).await.unwrap();
    let separator = if base.contains('?') { '&' } else { '?' };
    format!("{base}{separator}options=-c%20search_path%3D{schema}")
}

/// The backends to measure: memory, SQLite in a temporary folder, PostgreSQL if configured.
fn backends(runtime: &tokio::runtime::Runtime, dir: &std::path::Path) -> Vec<(&'static str, Config)> {
    let mut out = Vec::new();
    for (name, backend) in [("memory", StoreBackend::Memory), ("sqlite", StoreBackend::Sqlite)] {
        let mut config = Config::embedded_default();
        config.jobs.workers = 2;
        config.store.backend = backend;
        config.store.path = dir.join(format!("{name}.db"));
        out.push((name, config));
    }
    match std::env::var("SPALL_TEST_DATABASE_URL") {
        Ok(base) if !base.is_empty() => {
            let mut config = Config::embedded_default();
            config.jobs.workers = 2;
            config.store.backend = StoreBackend::Postgres;
            config.store.url = runtime.block_on(fresh_schema(&base));
            out.push(("postgres", config));
        }
        _ => println!("(no SPALL_TEST_DATABASE_URL: PostgreSQL is not measured)"),
    }
    out
}

/// Submit -> claimed -> finished of `n` jobs whose work does nothing, one after another: (median, best) ms.
async fn queue_overhead(config: Config, n: usize) -> (f64, f64) {
    let nothing: WorkFactory = Arc::new(|_sim: &spall::sim::Simulation, _| -> spall::jobs::Work {
        Box::new(|_ctx: &spall::jobs::RunContext| Ok(RunOutcome::default()))
    });
    let state = spall::service::start(config, nothing, 0).await.unwrap();
    let sim = normalize(&SimulationRequest::default(), &Config::embedded_default().limits.simulation_limits()).unwrap();
    let plan = SeriesPlan { channels: vec![], units: vec![], sample_rate_hz: 25600.0, total_samples: 0 };
    let mut times = Vec::new();
    for _ in 0..n {
        let job = NewJob {
            data: SimulationJob { request: sim.request.clone(), chunk_samples: 1024 },
            request: serde_json::Value::Null,
            fault_frequencies: serde_json::Value::Null,
            plan: plan.clone(),
            run: serde_json::Value::Null,
            idempotency: None,
            tenant: DEFAULT_TENANT.into(),
            quota: TenantQuota::UNBOUNDED,
            campaign: None,
        };
        let t = Instant::now();
        let spall::jobs::Submitted::Created(record) = state.queue().submit(job).await.unwrap() else { panic!() };
        let mut watch = state.store().hub().watch(record.id);
        while !state.store().get(record.id).await.unwrap().status.is_terminal() {
            watch.changed().await;
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    state.runner().drain(Duration::from_secs(5)).await;
    (median(times.clone()), best(&times))
}

/// A chunk written through store A, seen by a follower of store B (both on one PostgreSQL): median and
/// worst of `n`, in ms.
async fn notify_latency(url: &str, n: usize) -> (f64, f64) {
    let a: Arc<dyn Store> = Arc::new(PostgresStore::open(url, 2).await.unwrap());
    let b: Arc<dyn Store> = Arc::new(PostgresStore::open(url, 2).await.unwrap());
    let me = Instance { id: uuid::Uuid::now_v7(), name: "bench-a".into(), slots: 1 };
    a.register(&me).await.unwrap();
    let plan = SeriesPlan {
        channels: vec!["accel_y".into()],
        units: vec!["m/s^2".into()],
        sample_rate_hz: 25600.0,
        total_samples: 0,
    };
    let record = JobRecord::queued("bench", plan);
    let id = record.id;
    let row = NewJobRow { record, payload: JobPayload::encode(&()).unwrap(), max_attempts: 1, max_running: 1 };
    a.insert(row, Admit { queue_capacity: 1_000_000, tenant_max_queued: u64::MAX }).await.unwrap();
    let lease = a.claim(me.id, &["bench"]).await.unwrap().unwrap().lease;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut times = Vec::new();
    for index in 0..n as u64 {
        let mut watch = b.hub().watch(id);
        watch.mark_seen();
        let chunk = StoredChunk { index, start_sample: index * 1024, samples: vec![vec![0.5; 1024]] };
        let t = Instant::now();
        a.write(&lease, &[chunk], None).await.unwrap();
        while !matches!(b.read_chunk(id, index).await.unwrap(), spall::store::ChunkRead::Chunk(_)) {
            watch.changed().await;
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let worst = times.iter().copied().fold(0.0, f64::max);
    (median(times), worst)
}

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (name, config) in backends(&runtime, dir.path()) {
        println!();
        println!("=== store backend: {name}");
        bench_backend(&runtime, config.clone());
        let (queue_median, queue_best) = runtime.block_on(queue_overhead(config.clone(), 200));
        println!(
            "  queue overhead per short job        {queue_median:8.2} ms median (best {queue_best:.2} ms; target <= 5)"
        );
        if name == "postgres" {
            let (median, worst) = runtime.block_on(notify_latency(&config.store.url, 100));
            println!(
                "  chunk on A -> follower on B         {median:8.2} ms median (worst {worst:.2} ms; target <= 100)"
            );
        }
    }
}

fn bench_backend(runtime: &tokio::runtime::Runtime, config: Config) {
    let request = SimulationRequest::default();
    let body = serde_json::json!({});
    let load_before = load_average();

    let (base, stop) = runtime.block_on(start(config.clone()));
    let client = reqwest::Client::new();
    let (mut direct_wall, mut direct_cpu, mut http_wall, mut http_cpu, mut firsts) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for _ in 0..REPEATS {
        let (wall, cpu) = in_process(&config, &request);
        direct_wall.push(wall);
        direct_cpu.push(cpu);
        let cpu = cpu_s();
        let (first, total, samples) = runtime.block_on(over_http(&client, &base, &body));
        http_cpu.push(cpu_s() - cpu);
        assert_eq!(samples, 25_600, "1 s at 25.6 kHz");
        http_wall.push(total);
        firsts.push(first);
    }
    let (direct_best, single_best) = (best(&direct_wall), best(&http_wall));
    // Each HTTP run follows its in-process run, so the pair saw about the same load.
    let paired: Vec<f64> = http_cpu.iter().zip(&direct_cpu).map(|(h, d)| h / d).collect();
    let paired_wall: Vec<f64> = http_wall.iter().zip(&direct_wall).map(|(h, d)| h / d).collect();
    let (direct, direct_cpu, single, single_cpu) =
        (median(direct_wall), median(direct_cpu), median(http_wall), median(http_cpu));
    let cpu = cpu_s();
    let t = Instant::now();
    runtime.block_on(async {
        let jobs: Vec<_> = (0..8)
            .map(|_| {
                let (client, base, body) = (client.clone(), base.clone(), body.clone());
                tokio::spawn(async move { over_http(&client, &base, &body).await })
            })
            .collect();
        for job in jobs {
            assert_eq!(job.await.unwrap().2, 25_600);
        }
    });
    let (eight, eight_cpu) = (t.elapsed().as_secs_f64(), cpu_s() - cpu);
    let _ = stop.send(());
    runtime.block_on(async { tokio::time::sleep(Duration::from_millis(300)).await });

    println!(
        "service benchmark (1 s default job: UER204, 2100 rpm, 25.6 kHz, 2 channels; {REPEATS} interleaved repeats, medians)"
    );
    println!("  load average before / after         {load_before} / {}", load_average());
    println!("  in-process sim::run                 {direct:8.3} s wall {direct_cpu:8.3} s CPU");
    println!("  POST + full NDJSON stream           {single:8.3} s wall {single_cpu:8.3} s CPU");
    println!(
        "  service overhead                    {:8.3} x wall {:8.3} x CPU   (target <= 1.10)",
        single / direct,
        single_cpu / direct_cpu
    );
    println!("  median of paired ratios             {:8.3} x wall {:8.3} x CPU", median(paired_wall), median(paired));
    println!(
        "  best of {REPEATS}: in-process / HTTP      {direct_best:8.3} s / {single_best:.3} s = {:.3} x",
        single_best / direct_best
    );
    println!(
        "  POST to first chunk                 {:8.1} ms (best {:.1} ms)",
        median(firsts.clone()) * 1e3,
        best(&firsts) * 1e3
    );
    println!("  8 concurrent jobs, 2 workers        {eight:8.3} s wall {eight_cpu:8.3} s CPU");
    println!(
        "  throughput vs one job               {:8.2} x   (target >= 1.8; 2 cores at most 2x)",
        8.0 * single / eight
    );
    // On a shared machine the wall-clock throughput is bounded by the cores the others leave us.
    println!(
        "  cores this process got meanwhile    {:8.2}     CPU per job {:.3} s (alone {single_cpu:.3} s)",
        eight_cpu / eight,
        eight_cpu / 8.0
    );
}
