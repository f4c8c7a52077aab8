//! What every handler shares: configuration, the queue and the store, the runner (for the drain),
//! metrics, caches.

use super::analysis_runner::AnalysisRunner;
use super::metrics::HttpMetrics;
use super::spectrum_params::SpectrumCache;
use crate::config::Config;
use crate::jobs::{JobQueue, Runner};
use crate::store::Store;
use std::sync::Arc;

/// The state behind every handler; cheap to clone.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Inner>,
}

struct Inner {
    config: Config,
    queue: JobQueue,
    runner: Runner,
    http_metrics: HttpMetrics,
    spectra: SpectrumCache,
    analyses: Arc<AnalysisRunner>,
    closing: tokio::sync::watch::Sender<bool>,
    rate_limiter: crate::auth::RateLimiter,
}

impl AppState {
    /// State for `config` around a queue and the runner of this instance (see `service::start`).
    pub fn new(config: Config, queue: JobQueue, runner: Runner) -> Self {
        let spectra = SpectrumCache::new(config.store.spectrum_cache_entries, config.store.spectrum_cache_bytes);
        // Analyses share the cores with the simulations; as many at once as there are workers.
        let analyses = Arc::new(AnalysisRunner::new(config.jobs.effective_workers()));
        let closing = tokio::sync::watch::channel(false).0;
        let http_metrics = HttpMetrics::default();
        let rate_limiter = crate::auth::RateLimiter::default();
        Self {
            inner: Arc::new(Inner { config, queue, runner, http_metrics, spectra, analyses, closing, rate_limiter }),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The job queue.
    pub fn queue(&self) -> &JobQueue {
        &self.inner.queue
    }

    /// This instance's worker side.
    pub fn runner(&self) -> &Runner {
        &self.inner.runner
    }

    /// The store.
    pub fn store(&self) -> &Arc<dyn Store> {
        self.inner.queue.store()
    }

    /// HTTP counters.
    pub fn http_metrics(&self) -> &HttpMetrics {
        &self.inner.http_metrics
    }

    /// The cache of computed spectra.
    pub fn spectra(&self) -> &SpectrumCache {
        &self.inner.spectra
    }

    /// Turns true once the drain is over: open streams of unfinished jobs end (their jobs went back to the
    /// queue and finish elsewhere) instead of holding the shutdown.
    pub fn closing(&self) -> tokio::sync::watch::Receiver<bool> {
        self.inner.closing.subscribe()
    }

    /// Ends the open streams of unfinished jobs (see [`Self::closing`]).
    pub fn close_streams(&self) {
        self.inner.closing.send_replace(true);
    }

    /// The per-tenant request-rate buckets of this replica.
    pub fn rate_limiter(&self) -> &crate::auth::RateLimiter {
        &self.inner.rate_limiter
    }

    /// Where analyses run (blocking pool, bounded, with reused FFT planners).
    pub fn analyses(&self) -> &Arc<AnalysisRunner> {
        &self.inner.analyses
    }
}
