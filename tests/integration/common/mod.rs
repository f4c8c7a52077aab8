//! Shared helpers of the HTTP tests: a real server on an ephemeral port, synthetic work, stream readers.
#![allow(dead_code)]

pub mod binary;
pub mod faulty;
pub mod npz;
pub mod proxy;
pub mod skip;
pub mod stores;
pub mod svg;

use futures_util::StreamExt;
use spall::config::{Config, StoreBackend};
use spall::http::{AppState, serve};
use spall::jobs::{RunContext, RunError, RunOutcome, Work, WorkFactory};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::sync::oneshot;

/// A server running in this process; dropping `stop` (or sending on it) begins the graceful shutdown.
pub struct TestServer {
    pub addr: SocketAddr,
    pub state: AppState,
    pub stop: Option<oneshot::Sender<()>>,
    pub task: tokio::task::JoinHandle<Result<spall::jobs::DrainReport, spall::http::ServeError>>,
    pub client: reqwest::Client,
}

impl TestServer {
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    pub async fn shutdown(mut self) -> spall::jobs::DrainReport {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        self.task.await.expect("server task").expect("server result")
    }
}

/// The embedded defaults on the memory store, suitable for tests (the durable stores have their own).
pub fn test_config() -> Config {
    let mut c = Config::embedded_default();
    c.server.bind = "127.0.0.1:0".parse().unwrap();
    c.server.shutdown_grace_s = 5.0;
    c.store.backend = StoreBackend::Memory;
    c
}

/// A server on `config`'s store running simulations with `work`.
pub async fn start(config: Config, work: WorkFactory) -> TestServer {
    let store = spall::service::open_store(&config).await.expect("the store opens");
    start_on(config, store, work).await
}

/// A server on `store` (e.g. a second replica on one database) running simulations with `work`.
pub async fn start_on(config: Config, store: Arc<dyn spall::store::Store>, work: WorkFactory) -> TestServer {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let state = spall::service::start_on(config, store, work, addr.port()).await.expect("the service starts");
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(serve(listener, state.clone(), async move {
        let _ = rx.await;
    }));
    TestServer { addr, state, stop: Some(tx), task, client: reqwest::Client::new() }
}

/// The real work: `sim::run` with the physics, chunked as each job says.
pub fn real_work() -> WorkFactory {
    spall::jobs::simulation::real_work()
}

/// A server running real simulations.
pub async fn start_real(config: Config) -> TestServer {
    start(config, real_work()).await
}

/// GETs a path and parses its JSON body.
pub async fn get_json(server: &TestServer, path: &str) -> (u16, serde_json::Value) {
    let r = server.client.get(server.url(path)).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap())
}

/// Samples per channel from NDJSON lines, checking the header/chunk/end framing and that each line
/// reads as its documented type (`spall::series`): (header, columns, end line).
pub fn ndjson_columns(lines: &[String]) -> (serde_json::Value, Vec<Vec<f32>>, serde_json::Value) {
    let parsed: Vec<serde_json::Value> = lines.iter().map(|l| serde_json::from_str(l).unwrap()).collect();
    let header = parsed.first().unwrap().clone();
    assert_eq!(header["type"], "header");
    serde_json::from_value::<spall::series::HeaderLine>(header.clone()).expect("the header line is a HeaderLine");
    let end = parsed.last().unwrap();
    if end["type"] == "end" {
        serde_json::from_value::<spall::series::EndLine>(end.clone()).expect("the end line is an EndLine");
    }
    let channels: Vec<String> =
        header["channels"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    let fs = header["sample_rate_hz"].as_f64().unwrap();
    let mut columns = vec![Vec::new(); channels.len()];
    for (i, chunk) in parsed[1..parsed.len() - 1].iter().enumerate() {
        assert_eq!(chunk["type"], "chunk");
        serde_json::from_value::<spall::series::ChunkLine>(chunk.clone()).expect("a chunk line is a ChunkLine");
        assert_eq!(chunk["index"], i as u64);
        let expected_start = columns[0].len() as f64 / fs + header["start_s"].as_f64().unwrap();
        assert!((chunk["start_s"].as_f64().unwrap() - expected_start).abs() < 1e-9);
        for (k, name) in channels.iter().enumerate() {
            columns[k].extend(chunk["samples"][name].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32));
        }
    }
    (header, columns, parsed.last().unwrap().clone())
}

/// Work that emits `chunks` chunks of `chunk_len` samples of a 100 Hz sine per channel (channel k has
/// amplitude k + 1), checking the cancel flag before each, and pausing while `gate` is closed after the first.
pub fn sine_work(chunk_len: usize, gate: Option<Arc<AtomicBool>>) -> WorkFactory {
    Arc::new(move |sim: &spall::sim::Simulation, _chunk_samples: usize| -> Work {
        let channels = sim.config.output.channels.len();
        let fs = sim.config.output.sample_rate_hz;
        let total = sim.config.timing.output_samples as usize;
        let gate = gate.clone();
        Box::new(move |ctx: &RunContext| {
            let mut start = 0usize;
            while start < total {
                if start > 0 {
                    while gate.as_ref().is_some_and(|g| !g.load(Ordering::Relaxed)) && !ctx.is_cancelled() {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
                if ctx.is_cancelled() {
                    return Err(RunError::Cancelled { steps: start as u64 });
                }
                let n = chunk_len.min(total - start);
                let samples: Vec<Vec<f32>> = (0..channels)
                    .map(|k| {
                        (start..start + n)
                            .map(|i| {
                                ((k + 1) as f64 * (2.0 * std::f64::consts::PI * 100.0 * i as f64 / fs).sin()) as f32
                            })
                            .collect()
                    })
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

/// Reads a streaming body line by line as it arrives.
pub struct LineReader {
    stream: std::pin::Pin<Box<dyn futures_util::Stream<Item = reqwest::Result<bytes::Bytes>> + Send>>,
    pending: Vec<u8>,
    done: bool,
}

impl LineReader {
    pub fn new(response: reqwest::Response) -> Self {
        Self { stream: Box::pin(response.bytes_stream()), pending: Vec::new(), done: false }
    }

    /// The next complete line (without its newline), or `None` at the end of the body.
    pub async fn next_line(&mut self) -> Option<String> {
        loop {
            if let Some(pos) = self.pending.iter().position(|b| *b == b'\n') {
                let line: Vec<u8> = self.pending.drain(..=pos).collect();
                return Some(String::from_utf8(line[..line.len() - 1].to_vec()).expect("utf-8"));
            }
            if self.done {
                if self.pending.is_empty() {
                    return None;
                }
                return Some(String::from_utf8(std::mem::take(&mut self.pending)).expect("utf-8"));
            }
            match self.stream.next().await {
                Some(piece) => self.pending.extend_from_slice(&piece.expect("body")),
                None => self.done = true,
            }
        }
    }

    /// Every remaining line.
    pub async fn rest(&mut self) -> Vec<String> {
        let mut out = Vec::new();
        while let Some(line) = self.next_line().await {
            out.push(line);
        }
        out
    }
}

/// Polls the status until `pred` holds (bounded), returning the last status document.
pub async fn wait_status(
    server: &TestServer,
    id: &str,
    pred: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    for _ in 0..6000 {
        let s: serde_json::Value =
            server.client.get(server.url(&format!("/v1/simulations/{id}"))).send().await.unwrap().json().await.unwrap();
        if pred(&s) {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("status of {id} never satisfied the condition");
}

/// POSTs a simulation request and returns (status code, body).
pub async fn post(server: &TestServer, body: &serde_json::Value) -> (u16, serde_json::Value) {
    let r = server.client.post(server.url("/v1/simulations")).json(body).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap())
}

/// A campaign of six records: two sizes x three speeds, 50 ms each of one channel.
pub fn six_record_sweep(seed: u64) -> serde_json::Value {
    serde_json::json!({
        "kind": "sweep",
        "base": {"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.05, "settle_s": 0.02, "channels": ["accel_y"]}},
        "axes": [{"pointer": "/fault/size/size_mm", "values": [0.1, 0.3]},
                 {"pointer": "/operating/shaft_speed_rpm", "range": {"from": 1200, "to": 2400, "count": 3}}],
        "design": {"kind": "grid"},
        "seed": seed
    })
}
