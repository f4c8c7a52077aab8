//! Service configuration: config/default.toml embedded, overridden by a file and SPALL_* variables.

use figment::Figment;
use figment::providers::{Env, Format, Toml};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::Path;

/// The longest `server.stream_keepalive_s` allowed (s): the API promises a live stream is never
/// silent for longer (docs/api.md), below the common 15-30 s client and proxy idle timeouts.
pub const MAX_STREAM_KEEPALIVE_S: f64 = 10.0;

/// The configuration embedded in the binary: `cargo run` needs no file.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

/// Sections an environment variable may address; anything else named SPALL_* (e.g. SPALL_DATA_DIR) is not config.
const SECTIONS: [&str; 6] = ["server", "log", "jobs", "store", "limits", "auth"];

/// Every setting of the service; config/default.toml documents each one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Listening and HTTP settings.
    pub server: ServerConfig,
    /// Logging.
    pub log: LogConfig,
    /// The job queue and its workers.
    pub jobs: JobsConfig,
    /// Retention of jobs and signals.
    pub store: StoreConfig,
    /// Limits on what one request may cost.
    pub limits: LimitsConfig,
    /// Who may do what: API keys, tenants and their quotas.
    pub auth: AuthConfig,
}

/// Whether requests must carry an API key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AuthMode {
    /// No keys: every request acts as an admin of the `default` tenant (loopback only, unless allowed).
    None,
    /// `Authorization: Bearer <key>` on every request but the open ones.
    ApiKey,
}

/// Access control settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthConfig {
    /// `none` or `api_key`.
    pub mode: AuthMode,
    /// With `mode = "none"`, serve on a non-loopback address anyway.
    pub allow_anonymous_on_network: bool,
    /// `/metrics` without a key.
    pub open_metrics: bool,
    /// `/docs` and `/openapi.json` without a key.
    pub open_docs: bool,
    /// Per-tenant quotas, unless a key overrides them.
    pub quotas: QuotasConfig,
}

/// Per-tenant quotas (each key may override them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuotasConfig {
    /// Jobs of one tenant waiting at most.
    pub max_queued_jobs: u64,
    /// Jobs of one tenant running at once at most, over every replica.
    pub max_running_jobs: u64,
    /// Sustained requests per second per tenant and replica (token bucket refill).
    pub requests_per_s: f64,
    /// Requests per tenant allowed in a burst (token bucket size).
    pub burst: u64,
}

/// Listening and HTTP settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServerConfig {
    /// Address to listen on.
    pub bind: SocketAddr,
    /// Largest request body (bytes).
    pub body_limit_bytes: usize,
    /// Longest time a request body may take to arrive whole (s); then 408.
    pub body_read_timeout_s: f64,
    /// Grace period for running jobs at shutdown (s).
    pub shutdown_grace_s: f64,
    /// Longest silence of a live stream (s): SSE keep-alive comments on `/events` and NDJSON
    /// `progress` lines on `/series` while no chunk is ready.
    pub stream_keepalive_s: f64,
    /// Origins browsers may call the API from (`["*"]`: any); empty: no CORS headers at all.
    pub cors_allow_origins: Vec<String>,
}

/// How logs are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// Logging settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// Text or JSON.
    pub format: LogFormat,
    /// tracing-subscriber filter directive.
    pub level: String,
}

/// Job queue settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobsConfig {
    /// Jobs waiting for a worker at most (in the shared queue, across replicas).
    pub queue_capacity: usize,
    /// Concurrent simulations on this instance; 0 = number of cores.
    pub workers: usize,
    /// Retry-After seconds when the queue is full.
    pub retry_after_s: u64,
    /// Samples per channel in each chunk a job emits (and streams carry).
    pub chunk_samples: usize,
    /// Attempts a job may lose (its instance died) before it fails.
    pub max_attempts: u32,
}

impl JobsConfig {
    /// The number of concurrent workers, with 0 resolved to the number of cores.
    pub fn effective_workers(&self) -> usize {
        if self.workers > 0 { self.workers } else { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) }
    }
}

/// Which store backend holds the jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StoreBackend {
    /// One SQLite file (the default; one process).
    Sqlite,
    /// A PostgreSQL database (any number of replicas).
    Postgres,
    /// In memory: everything is lost with the process.
    Memory,
}

/// The store: backend, connection, instance liveness and retention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoreConfig {
    /// `sqlite`, `postgres` or `memory`.
    pub backend: StoreBackend,
    /// The SQLite file (created with its folder on first run).
    pub path: std::path::PathBuf,
    /// The PostgreSQL URL.
    pub url: String,
    /// Database connections per instance (readers on SQLite).
    pub pool_size: u32,
    /// Longest wait for a database connection (PostgreSQL) or a lock (SQLite) before a request
    /// answers 503 `store-unavailable` (s).
    pub acquire_timeout_s: f64,
    /// Longest one statement may run (s); every store operation as a whole is given
    /// `acquire_timeout_s + statement_timeout_s`, so a black-holed connection cannot hang it.
    pub statement_timeout_s: f64,
    /// Heartbeat interval of an instance (s).
    pub heartbeat_s: f64,
    /// An instance silent for this long is dead and its jobs are rescued (s).
    pub lease_s: f64,
    /// The name that finds this instance's previous lives; empty: host:port.
    pub instance_name: String,
    /// Finished jobs kept at most.
    pub max_jobs: usize,
    /// Signal bytes kept at most.
    pub max_bytes: u64,
    /// Finished jobs older than this are deleted (hours); 0: no age limit.
    pub max_age_h: f64,
    /// How often the retention policy is applied (s).
    pub retention_interval_s: f64,
    /// Cached spectra kept at most.
    pub spectrum_cache_entries: usize,
    /// Bytes of cached spectrum documents kept at most.
    pub spectrum_cache_bytes: usize,
}

impl StoreConfig {
    /// The store's timeouts.
    pub fn timeouts(&self) -> crate::store::Timeouts {
        crate::store::Timeouts {
            acquire: std::time::Duration::from_secs_f64(self.acquire_timeout_s),
            statement: std::time::Duration::from_secs_f64(self.statement_timeout_s),
        }
    }
}

/// Limits on one request's cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Longest output duration (s).
    pub max_duration_s: f64,
    /// Longest settling time (s).
    pub max_settle_s: f64,
    /// Most internal steps per job.
    pub max_steps_per_job: u64,
    /// Lowest output sample rate (Hz).
    pub min_sample_rate_hz: f64,
    /// Highest output sample rate (Hz).
    pub max_sample_rate_hz: f64,
    /// Most output channels.
    pub max_channels: usize,
    /// Most samples in an uploaded recording.
    pub max_upload_samples: usize,
    /// Most records (simulations) in one campaign.
    pub max_campaign_records: u32,
    /// Most internal steps of all of one campaign's records together.
    pub max_campaign_steps: u64,
}

/// Why the configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A file, a variable or the merged result does not parse or fails a check.
    #[error("configuration: {0}")]
    Invalid(String),
}

impl LimitsConfig {
    /// The limits in the form a campaign's planning takes.
    pub fn campaign_limits(&self) -> crate::campaign::CampaignLimits {
        crate::campaign::CampaignLimits {
            max_records: self.max_campaign_records,
            max_total_steps: self.max_campaign_steps,
            simulation: self.simulation_limits(),
        }
    }

    /// The limits in the form the simulation's validation takes.
    pub fn simulation_limits(&self) -> crate::sim::Limits {
        crate::sim::Limits {
            max_duration_s: self.max_duration_s,
            max_settle_s: self.max_settle_s,
            max_steps_per_job: self.max_steps_per_job,
            min_sample_rate_hz: self.min_sample_rate_hz,
            max_sample_rate_hz: self.max_sample_rate_hz,
            max_channels: self.max_channels,
        }
    }
}

impl Config {
    /// The embedded defaults, with SPALL_* variables applied.
    pub fn load(file: Option<&Path>) -> Result<Self, ConfigError> {
        Self::load_with(file, true)
    }

    /// The embedded defaults only: what tests start from.
    pub fn embedded_default() -> Self {
        // The embedded file is part of the binary and covered by a test, so this cannot fail at run time.
        Self::load_with(None, false).unwrap_or_else(|e| panic!("embedded config/default.toml is invalid: {e}"))
    }

    fn load_with(file: Option<&Path>, environment: bool) -> Result<Self, ConfigError> {
        let mut figment = Figment::new().merge(Toml::string(DEFAULT_TOML));
        if let Some(path) = file {
            if !path.is_file() {
                return Err(ConfigError::Invalid(format!("config file {} does not exist", path.display())));
            }
            figment = figment.merge(Toml::file(path));
        }
        if environment {
            let env = Env::prefixed("SPALL_")
                .split("__")
                .filter(|key| SECTIONS.iter().any(|s| key.as_str().to_ascii_lowercase().starts_with(&format!("{s}."))));
            figment = figment.merge(env);
        }
        let config: Config = figment.extract().map_err(|e| ConfigError::Invalid(e.to_string()))?;
        config.check()?;
        Ok(config)
    }

    /// Refuses settings that would make the service unusable, naming the setting.
    pub fn check(&self) -> Result<(), ConfigError> {
        let bad = |name: &str, why: &str| Err(ConfigError::Invalid(format!("{name}: {why}")));
        if self.server.body_limit_bytes < 1024 {
            return bad("server.body_limit_bytes", "must be at least 1024");
        }
        if !(self.server.body_read_timeout_s.is_finite() && self.server.body_read_timeout_s > 0.0) {
            return bad("server.body_read_timeout_s", "must be a positive number");
        }
        if !(self.server.shutdown_grace_s.is_finite() && self.server.shutdown_grace_s >= 0.0) {
            return bad("server.shutdown_grace_s", "must be a non-negative number");
        }
        let keepalive = self.server.stream_keepalive_s;
        if !(keepalive.is_finite() && keepalive > 0.0 && keepalive <= MAX_STREAM_KEEPALIVE_S) {
            return bad(
                "server.stream_keepalive_s",
                &format!(
                    "must be a positive number of at most {MAX_STREAM_KEEPALIVE_S} s (clients time out on longer silences)"
                ),
            );
        }
        let origins = &self.server.cors_allow_origins;
        if origins.len() > 1 && origins.iter().any(|o| o == "*") {
            return bad("server.cors_allow_origins", "\"*\" allows every origin and must stand alone");
        }
        for origin in origins.iter().filter(|o| o.as_str() != "*") {
            let scheme_ok = origin.starts_with("http://") || origin.starts_with("https://");
            if !scheme_ok || origin.ends_with('/') || axum::http::HeaderValue::from_str(origin).is_err() {
                return bad(
                    "server.cors_allow_origins",
                    &format!(
                        "{origin:?} is not an origin (scheme://host[:port], no path), e.g. \"https://dash.example.com\""
                    ),
                );
            }
        }
        if self.jobs.queue_capacity == 0 {
            return bad("jobs.queue_capacity", "must be at least 1");
        }
        if !(1..=crate::sim::run::MAX_CHUNK_SAMPLES).contains(&self.jobs.chunk_samples) {
            return bad("jobs.chunk_samples", "must be in 1..=1048576");
        }
        if self.jobs.max_attempts == 0 {
            return bad("jobs.max_attempts", "must be at least 1");
        }
        let st = &self.store;
        if st.max_jobs == 0 || st.max_bytes == 0 {
            return bad("store.max_jobs / store.max_bytes", "must be at least 1");
        }
        if st.backend == StoreBackend::Postgres && st.url.trim().is_empty() {
            return bad(
                "store.url",
                "is needed with store.backend = \"postgres\", e.g. postgres://spall@db.example.com/spall",
            );
        }
        if st.backend == StoreBackend::Sqlite && st.path.as_os_str().is_empty() {
            return bad("store.path", "is needed with store.backend = \"sqlite\"");
        }
        if st.pool_size == 0 {
            return bad("store.pool_size", "must be at least 1");
        }
        if !(st.acquire_timeout_s.is_finite() && st.acquire_timeout_s >= 0.05 && st.acquire_timeout_s <= 3600.0) {
            return bad("store.acquire_timeout_s", "must be a number of seconds from 0.05 to 3600");
        }
        if !(st.statement_timeout_s.is_finite() && st.statement_timeout_s >= 0.05 && st.statement_timeout_s <= 86400.0)
        {
            return bad("store.statement_timeout_s", "must be a number of seconds from 0.05 to 86400");
        }
        if !(st.heartbeat_s.is_finite() && st.heartbeat_s > 0.0) {
            return bad("store.heartbeat_s", "must be a positive number");
        }
        if !(st.lease_s.is_finite() && st.lease_s >= 2.0 * st.heartbeat_s) {
            return bad(
                "store.lease_s",
                "must be at least twice store.heartbeat_s (one missed beat must not kill an instance)",
            );
        }
        if !(st.max_age_h.is_finite() && st.max_age_h >= 0.0) {
            return bad("store.max_age_h", "must be a non-negative number (0: no age limit)");
        }
        if !(st.retention_interval_s.is_finite() && st.retention_interval_s > 0.0) {
            return bad("store.retention_interval_s", "must be a positive number");
        }
        let l = &self.limits;
        if !(l.max_duration_s.is_finite() && l.max_duration_s > 0.0) {
            return bad("limits.max_duration_s", "must be a positive number");
        }
        if !(l.max_settle_s.is_finite() && l.max_settle_s >= 0.0) {
            return bad("limits.max_settle_s", "must be a non-negative number");
        }
        if !(l.min_sample_rate_hz.is_finite() && l.min_sample_rate_hz > 0.0) {
            return bad("limits.min_sample_rate_hz", "must be a positive number");
        }
        if !(l.max_sample_rate_hz.is_finite() && l.max_sample_rate_hz >= l.min_sample_rate_hz) {
            return bad("limits.max_sample_rate_hz", "must be a number at least limits.min_sample_rate_hz");
        }
        if l.max_steps_per_job == 0 || l.max_channels == 0 || l.max_upload_samples == 0 {
            return bad("limits", "max_steps_per_job, max_channels and max_upload_samples must be at least 1");
        }
        if l.max_upload_samples > crate::signal::analysis::MAX_ANALYSIS_SAMPLES {
            return bad("limits.max_upload_samples", "must be at most 16777216 (what one analysis accepts)");
        }
        let q = &self.auth.quotas;
        if q.max_queued_jobs == 0 || q.max_running_jobs == 0 || q.burst == 0 {
            return bad("auth.quotas", "max_queued_jobs, max_running_jobs and burst must be at least 1");
        }
        if !(q.requests_per_s.is_finite() && q.requests_per_s > 0.0) {
            return bad("auth.quotas.requests_per_s", "must be a positive number");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulation_layers_default_limits_are_the_embedded_configs() {
        // The CLI's `sim::Limits::default()` and the service's `[limits]` must refuse the same requests.
        assert_eq!(Config::embedded_default().limits.simulation_limits(), crate::sim::Limits::default());
    }

    #[test]
    fn embedded_default_parses_and_serves_on_8080() {
        let c = Config::embedded_default();
        assert_eq!(c.server.bind, "127.0.0.1:8080".parse().unwrap());
        assert_eq!(c.log.format, LogFormat::Text);
        assert!(c.jobs.effective_workers() >= 1);
    }

    #[test]
    fn a_file_overrides_the_defaults_and_typos_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "[jobs]\nqueue_capacity = 3\n").unwrap();
        let c = Config::load_with(Some(&path), false).unwrap();
        assert_eq!(c.jobs.queue_capacity, 3);
        assert_eq!(c.store.max_jobs, Config::embedded_default().store.max_jobs);

        std::fs::write(&path, "[jobs]\nqueue_capacty = 3\n").unwrap();
        let err = Config::load_with(Some(&path), false).unwrap_err().to_string();
        assert!(err.contains("queue_capacty"), "{err}");

        std::fs::write(&path, "[jobs]\nqueue_capacity = 0\n").unwrap();
        let err = Config::load_with(Some(&path), false).unwrap_err().to_string();
        assert!(err.contains("jobs.queue_capacity"), "{err}");

        assert!(Config::load_with(Some(&dir.path().join("missing.toml")), false).is_err());

        for (origins, ok) in [
            ("[\"*\"]", true),
            ("[\"https://dash.example.com\", \"http://localhost:3000\"]", true),
            ("[\"*\", \"https://dash.example.com\"]", false),
            ("[\"https://dash.example.com/\"]", false),
            ("[\"dash.example.com\"]", false),
        ] {
            std::fs::write(&path, format!("[server]\ncors_allow_origins = {origins}\n")).unwrap();
            let loaded = Config::load_with(Some(&path), false);
            assert_eq!(loaded.is_ok(), ok, "{origins}: {loaded:?}");
            if let Err(e) = loaded {
                assert!(e.to_string().contains("server.cors_allow_origins"), "{e}");
            }
        }
    }

    #[test]
    #[allow(clippy::result_large_err)] // figment::Jail fixes the closure's error type
    fn environment_overrides_with_double_underscore() {
        figment::Jail::expect_with(|jail| {
            jail.set_env("SPALL_JOBS__WORKERS", "3");
            jail.set_env("SPALL_SERVER__BIND", "0.0.0.0:9000");
            jail.set_env("SPALL_DATA_DIR", "/somewhere");
            let c = Config::load(None).map_err(|e| e.to_string())?;
            assert_eq!(c.jobs.workers, 3);
            assert_eq!(c.server.bind, "0.0.0.0:9000".parse().unwrap());
            Ok(())
        });
    }
}
