//! Campaign benchmark (prints figures; asserts nothing):
//! 1. throughput: a sweep of 8 real simulations (0.2 s each) through `POST /v1/campaigns` on the
//!    memory store, run on 1 worker and then on 2: records per second and solver steps per second,
//!    and the ratio of the two;
//! 2. memory while streaming a 1 GB dataset: 32 records x 2 channels x 4 M samples (20 s at
//!    200 kHz, written by a stand-in work of sines, not the solver), and a quarter of it (8 records)
//!    to show the peak does not follow the size, on an SQLite store in a temporary
//!    folder, then `GET /v1/campaigns/{id}/dataset` read through HTTP and dropped as it comes; the
//!    process's peak RSS while streaming (Linux VmHWM, reset before) against its RSS before, beside
//!    the chunk size.
//!
//! `cargo bench --bench campaign` (release profile). Targets: 2 workers >= 1.8x one on 2 cores; the
//! streaming peak bounded by a few chunks (MBs), independent of the dataset's size.

use futures_util::StreamExt;
use serde_json::{Value, json};
use spall::config::{Config, StoreBackend};
use spall::http::serve;
use spall::jobs::{RunContext, RunError, RunOutcome, Work, WorkFactory};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map_or_else(|_| "?".into(), |l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

/// A field of /proc/self/status in kB (VmRSS, VmHWM); NaN elsewhere.
fn status_kb(field: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(field))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        })
        .unwrap_or(f64::NAN)
}

/// Resets the peak RSS to the current RSS (Linux >= 4.0); false where that is not possible.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

struct Server {
    base: String,
    client: reqwest::Client,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<Result<spall::jobs::DrainReport, spall::http::ServeError>>,
}

async fn start(config: Config, work: WorkFactory) -> Server {
    let store = spall::service::open_store(&config).await.expect("the store opens");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let state = spall::service::start_on(config, store, work, addr.port()).await.expect("the service starts");
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(serve(listener, state, async move {
        let _ = rx.await;
    }));
    Server { base: format!("http://{addr}"), client: reqwest::Client::new(), stop, task }
}

impl Server {
    async fn post_campaign(&self, body: &Value) -> Value {
        let r = self.client.post(format!("{}/v1/campaigns", self.base)).json(body).send().await.unwrap();
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
        r.json().await.unwrap()
    }

    async fn wait(&self, id: &str) -> Value {
        loop {
            let s: Value =
                self.client.get(format!("{}/v1/campaigns/{id}", self.base)).send().await.unwrap().json().await.unwrap();
            if ["succeeded", "failed", "cancelled"].contains(&s["status"].as_str().unwrap_or("")) {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn stop(self) {
        let _ = self.stop.send(());
        let _ = self.task.await;
    }
}

fn config(workers: usize) -> Config {
    let mut c = Config::embedded_default();
    c.server.bind = "127.0.0.1:0".parse().unwrap();
    c.store.backend = StoreBackend::Memory;
    c.jobs.workers = workers;
    c
}

async fn throughput(workers: usize) -> (f64, f64, u64) {
    let server = start(config(workers), spall::jobs::simulation::real_work()).await;
    let body = json!({
        "kind": "sweep",
        "base": {"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.2, "channels": ["accel_y"]}},
        "axes": [{"pointer": "/operating/shaft_speed_rpm", "range": {"from": 1500, "to": 2400, "count": 8}}],
        "seed": 1
    });
    let started = Instant::now();
    let accepted = server.post_campaign(&body).await;
    let done = server.wait(accepted["id"].as_str().unwrap()).await;
    let wall = started.elapsed().as_secs_f64();
    assert_eq!(done["status"], "succeeded", "{done}");
    let records = done["records"].as_u64().unwrap();
    let steps = done["internal_steps"].as_u64().unwrap();
    server.stop().await;
    (records as f64 / wall, steps as f64 / wall, steps)
}

/// A stand-in for the solver: each channel a sine, emitted in the job's chunks as fast as they go.
fn sines() -> WorkFactory {
    Arc::new(|sim: &spall::sim::Simulation, chunk_samples: usize| -> Work {
        let channels = sim.config.output.channels.len();
        let total = sim.config.timing.output_samples as usize;
        Box::new(move |ctx: &RunContext| -> Result<RunOutcome, RunError> {
            let mut start = 0;
            while start < total {
                let n = chunk_samples.min(total - start);
                let samples = (0..channels)
                    .map(|k| (start..start + n).map(|i| ((k + 1) as f32) * (i as f32 * 0.001).sin()).collect())
                    .collect();
                ctx.emit(samples)?;
                start += n;
                ctx.report_progress(start as f64 / total as f64);
            }
            Ok(RunOutcome {
                solver: spall::store::SolverTotals { steps: total as u64, ..Default::default() },
                summary: None,
            })
        })
    })
}

async fn streaming(records: u64) {
    let folder = tempfile::tempdir().expect("a temporary folder");
    let mut c = config(2);
    c.store.backend = StoreBackend::Sqlite;
    c.store.path = folder.path().join("bench.db");
    c.store.max_bytes = 4 << 30;
    let chunk_samples = c.jobs.chunk_samples;
    let server = start(c, sines()).await;
    let body = json!({
        "kind": "sweep",
        "base": {"output": {"duration_s": 20.0, "settle_s": 0.0, "sample_rate_hz": 200000,
                            "channels": ["accel_x", "accel_y"]}},
        "axes": [{"pointer": "/seed", "values": (1..=records).collect::<Vec<u64>>()}],
        "seed": 1
    });
    let started = Instant::now();
    let accepted = server.post_campaign(&body).await;
    let id = accepted["id"].as_str().unwrap().to_string();
    let done = server.wait(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    println!(
        "  wrote {} records x 2 channels x {} samples into SQLite in {:.1} s",
        done["records"],
        done["output_samples"].as_u64().unwrap_or(0) / done["records"].as_u64().unwrap_or(1),
        started.elapsed().as_secs_f64()
    );
    let rss_before = status_kb("VmRSS:");
    let reset = reset_peak();
    let started = Instant::now();
    let r = server.client.get(format!("{}/v1/campaigns/{id}/dataset", server.base)).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let mut stream = r.bytes_stream();
    let mut bytes = 0u64;
    while let Some(piece) = stream.next().await {
        bytes += piece.expect("the dataset streams").len() as u64;
    }
    let wall = started.elapsed().as_secs_f64();
    let peak = status_kb("VmHWM:");
    println!(
        "  streamed {:.3} GB in {wall:.1} s ({:.0} MB/s); RSS before {:.1} MB, peak while streaming {:.1} MB \
         (+{:.1} MB{}); a chunk is {} samples x 2 channels = {:.0} kB as f32",
        bytes as f64 / 1e9,
        bytes as f64 / 1e6 / wall,
        rss_before / 1024.0,
        peak / 1024.0,
        (peak - rss_before) / 1024.0,
        if reset { "" } else { "; the peak could not be reset, so it includes the writing phase" },
        chunk_samples,
        chunk_samples as f64 * 2.0 * 4.0 / 1024.0,
    );
    server.stop().await;
}

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("a runtime");
    runtime.block_on(async {
        println!("campaign bench (load average {})", load_average());
        println!("1. throughput of a sweep of 8 records of 0.2 s (real solver, memory store)");
        let (r1, s1, steps) = throughput(1).await;
        let (r2, s2, _) = throughput(2).await;
        println!("  1 worker:  {r1:.2} records/s, {:.2} M steps/s ({steps} steps in all)", s1 / 1e6);
        println!("  2 workers: {r2:.2} records/s, {:.2} M steps/s", s2 / 1e6);
        println!("  2 workers / 1: {:.2}x (target >= 1.8x on 2 free cores)", r2 / r1);
        println!("2. memory while streaming a 0.26 GB and a 1 GB dataset (stand-in sines, SQLite store)");
        streaming(8).await;
        streaming(32).await;
        println!("(load average after: {})", load_average());
    });
}
