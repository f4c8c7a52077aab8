//! The service assembled: the store its configuration names, the job queue, this instance's
//! runner with the job kinds it runs, the HTTP state; and serving it until SIGTERM or Ctrl-C.
//!
//! The composition root: the one module that knows every layer of the shell (`config`, `store`,
//! `jobs`, `http`). `spall serve` runs it; the tests and benches start it on their own store.

use crate::config::{Config, StoreBackend};
use crate::http::{AppState, serve};
use crate::jobs::{Admission, JobMetrics, JobQueue, Registry, Runner, RunnerConfig, SimulationJob, WorkFactory};
use crate::store::{MemoryStore, OpenError, PostgresStore, Retention, SqliteStore, Store, StoreError, Watched};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// The OpenAPI document the service serves at `/openapi.json` (what `spall openapi` prints).
pub use crate::http::openapi_json_text;

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The store could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// The store refused this instance's registration.
    #[error("cannot register this instance in the store: {0}")]
    Register(#[from] StoreError),
}

/// Why `config` must not start: serving without keys on a non-loopback address, unless allowed.
pub fn start_refusal(config: &Config) -> Option<String> {
    let auth = &config.auth;
    let open = auth.mode == crate::config::AuthMode::None && !auth.allow_anonymous_on_network;
    (open && !config.server.bind.ip().is_loopback()).then(|| {
        format!(
            "refusing to serve on {} without access control: anyone who reaches the port could submit, read and \
             delete every job. Set auth.mode = \"api_key\" (SPALL_AUTH__MODE=api_key) and make keys with \
             `spall keys create`, or bind to 127.0.0.1, or set auth.allow_anonymous_on_network = true to accept \
             the risk (see docs/security.md)",
            config.server.bind
        )
    })
}

/// Opens the store `config` names (creating the SQLite file and applying migrations on first use).
pub async fn open_store(config: &Config) -> Result<Arc<dyn Store>, OpenError> {
    let s = &config.store;
    Ok(match s.backend {
        StoreBackend::Memory => Arc::new(MemoryStore::new()),
        StoreBackend::Sqlite => Arc::new(SqliteStore::open_timed(&s.path, s.pool_size, s.timeouts()).await?),
        StoreBackend::Postgres => Arc::new(PostgresStore::open_with(&s.url, s.pool_size, s.timeouts()).await?),
    })
}

/// The name a restarted instance finds its previous life by: `store.instance_name`, or host:port.
fn instance_name(config: &Config, port: u16) -> String {
    if !config.store.instance_name.trim().is_empty() {
        return config.store.instance_name.trim().to_string();
    }
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into());
    format!("{host}:{port}")
}

/// The runner's settings from the configuration.
pub fn runner_config(config: &Config, port: u16) -> RunnerConfig {
    let s = &config.store;
    RunnerConfig {
        workers: config.jobs.effective_workers(),
        instance_name: instance_name(config, port),
        heartbeat: Duration::from_secs_f64(s.heartbeat_s),
        lease: Duration::from_secs_f64(s.lease_s),
        retention_interval: Duration::from_secs_f64(s.retention_interval_s),
        retention: Retention {
            max_jobs: s.max_jobs as u64,
            max_bytes: s.max_bytes,
            max_age: (s.max_age_h > 0.0).then(|| Duration::from_secs_f64(s.max_age_h * 3600.0)),
            batch: 100,
        },
    }
}

/// Composes the service on `store`: the queue, this instance's runner running simulations with `work`
/// (the real solver in the service, a stand-in in tests), and the HTTP state. Must run inside tokio;
/// `port` names the instance.
pub async fn start_on(
    config: Config,
    store: Arc<dyn Store>,
    work: WorkFactory,
    port: u16,
) -> Result<AppState, StartError> {
    // Every operation bounded and observed: fast 503s while the database is away, readiness, one log
    // line per loss and recovery.
    let store: Arc<dyn Store> = Arc::new(Watched::new(store, config.store.timeouts()));
    let draining = Arc::new(AtomicBool::new(false));
    let admission = Admission {
        queue_capacity: config.jobs.queue_capacity,
        retry_after_s: config.jobs.retry_after_s,
        max_bytes: config.store.max_bytes,
        max_attempts: config.jobs.max_attempts,
    };
    let queue = JobQueue::new(Arc::clone(&store), admission, Arc::clone(&draining));
    let registry = Registry::new().register::<SimulationJob>(Arc::new(work));
    let runner =
        Runner::start(store, registry, runner_config(&config, port), Arc::new(JobMetrics::default()), draining).await?;
    Ok(AppState::new(config, queue, runner))
}

/// [`start_on`] the store `config` names.
pub async fn start(config: Config, work: WorkFactory, port: u16) -> Result<AppState, StartError> {
    let store = open_store(&config).await?;
    start_on(config, store, work, port).await
}

/// Resolves on SIGTERM or Ctrl-C.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => tracing::info!("Ctrl-C received"),
        _ = terminate => tracing::info!("SIGTERM received"),
    }
}

/// Binds `config.server.bind`, starts the service on the store it names with the real solver,
/// and serves until SIGTERM or Ctrl-C, then drains. Must run inside tokio.
pub async fn serve_until_signal(config: Config) -> ExitCode {
    let listener = match tokio::net::TcpListener::bind(config.server.bind).await {
        Ok(l) => l,
        Err(e) => {
            tracing::error!(addr = %config.server.bind, error = %e, "cannot bind");
            return ExitCode::FAILURE;
        }
    };
    let local = listener.local_addr().unwrap_or(config.server.bind);
    let backend = config.store.backend;
    let state = match start(config.clone(), crate::jobs::simulation::real_work(), local.port()).await {
        Ok(state) => state,
        Err(e) => {
            eprintln!("spall serve: {e}");
            tracing::error!(error = %e, "cannot start");
            return ExitCode::from(2);
        }
    };
    tracing::info!(
        addr = %local,
        store = ?backend,
        workers = config.jobs.effective_workers(),
        queue_capacity = config.jobs.queue_capacity,
        "listening on http://{local}"
    );
    match serve(listener, state, shutdown_signal()).await {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!(error = %e, "server failed");
            ExitCode::FAILURE
        }
    }
}
