//! `spall serve` and the composition root: load the configuration, open the store it names, register
//! this instance's runner with the job kinds it runs, build the HTTP state, serve until SIGTERM or
//! Ctrl-C.

use crate::config::{Config, LogFormat, StoreBackend};
use crate::http::{AppState, serve};
use crate::jobs::{Admission, JobMetrics, JobQueue, Registry, Runner, RunnerConfig, SimulationJob, WorkFactory};
use crate::store::{MemoryStore, OpenError, PostgresStore, Retention, SqliteStore, Store, StoreError};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Arguments of `spall serve`.
#[derive(Debug, Default, clap::Args)]
pub struct ServeArgs {
    /// A TOML file layered over the embedded config/default.toml.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Address to listen on (overrides server.bind); `127.0.0.1:0` picks a free port and logs it.
    #[arg(long, value_name = "ADDR")]
    pub bind: Option<SocketAddr>,
}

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
        StoreBackend::Sqlite => Arc::new(SqliteStore::open(&s.path, s.pool_size).await?),
        StoreBackend::Postgres => Arc::new(PostgresStore::open(&s.url, s.pool_size).await?),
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

/// Logs to stderr in `log.format` at `log.level` (`RUST_LOG` wins), for `serve` and `keys`.
pub(crate) fn init_logging(config: &Config) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(&config.log.level))
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi);
    let result = match config.log.format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).with_current_span(true).try_init(),
    };
    if let Err(e) = result {
        eprintln!("spall serve: logging not set up: {e}");
    }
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

/// Runs `spall serve`.
pub fn run(args: ServeArgs) -> ExitCode {
    let mut config = match Config::load(args.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("spall serve: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(bind) = args.bind {
        config.server.bind = bind;
    }
    if let Some(why) = start_refusal(&config) {
        eprintln!("spall serve: {why}");
        return ExitCode::from(2);
    }
    init_logging(&config);
    let runtime = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            tracing::error!(error = %e, "cannot start the runtime");
            return ExitCode::FAILURE;
        }
    };
    runtime.block_on(async move {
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
    })
}
