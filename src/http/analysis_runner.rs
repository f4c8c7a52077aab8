//! Analyses on the blocking pool: a bounded number at once, each with an FFT planner from a small pool.
//!
//! `SpectrumPlanner` is not `Sync` and planning is costly (a 2^20-point plan costs ~3 transforms), so
//! planners are lent to one analysis at a time and kept for the next.

use super::error::ApiError;
use crate::signal::SpectrumPlanner;
use std::sync::{Arc, Mutex};
use tokio::sync::Semaphore;

/// Runs analyses off the reactor, at most `concurrency` at once.
pub struct AnalysisRunner {
    permits: Arc<Semaphore>,
    planners: Mutex<Vec<SpectrumPlanner>>,
    keep: usize,
}

impl AnalysisRunner {
    /// A runner of `concurrency` analyses at once (at least one), keeping as many planners.
    pub fn new(concurrency: usize) -> Self {
        let concurrency = concurrency.max(1);
        Self { permits: Arc::new(Semaphore::new(concurrency)), planners: Mutex::new(Vec::new()), keep: concurrency }
    }

    fn take(&self) -> SpectrumPlanner {
        self.planners.lock().unwrap_or_else(|e| e.into_inner()).pop().unwrap_or_default()
    }

    fn give_back(&self, planner: SpectrumPlanner) {
        let mut pool = self.planners.lock().unwrap_or_else(|e| e.into_inner());
        if pool.len() < self.keep {
            pool.push(planner);
        }
    }

    /// Runs `analysis` on the blocking pool with a planner, once a permit is free.
    pub async fn run<R, F>(self: &Arc<Self>, analysis: F) -> Result<R, ApiError>
    where
        R: Send + 'static,
        F: FnOnce(&mut SpectrumPlanner) -> R + Send + 'static,
    {
        self.run_on(async { Ok(()) }, move |(), planner| analysis(planner)).await
    }

    /// Once a permit is free, awaits `load` (e.g. a channel read from the store, so that at most the
    /// concurrency's worth of signals is in memory at once), then runs `analysis` of what it loaded on
    /// the blocking pool with a planner.
    pub async fn run_on<I, L, R, F>(self: &Arc<Self>, load: L, analysis: F) -> Result<R, ApiError>
    where
        I: Send + 'static,
        L: Future<Output = Result<I, ApiError>>,
        R: Send + 'static,
        F: FnOnce(I, &mut SpectrumPlanner) -> R + Send + 'static,
    {
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| ApiError::Internal("the analysis semaphore is closed".into()))?;
        let input = load.await?;
        let runner = Arc::clone(self);
        let joined = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let mut planner = runner.take();
            let result = analysis(input, &mut planner);
            runner.give_back(planner);
            result
        })
        .await;
        joined.map_err(|e| ApiError::Internal(format!("an analysis task failed: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[tokio::test]
    async fn at_most_the_concurrency_runs_at_once_and_results_come_back() {
        let runner = Arc::new(AnalysisRunner::new(2));
        let now = Arc::new(AtomicUsize::new(0));
        let peak = Arc::new(AtomicUsize::new(0));
        let tasks: Vec<_> = (0..6)
            .map(|i| {
                let (runner, now, peak) = (Arc::clone(&runner), Arc::clone(&now), Arc::clone(&peak));
                tokio::spawn(async move {
                    runner
                        .run(move |_planner| {
                            let n = now.fetch_add(1, Ordering::SeqCst) + 1;
                            peak.fetch_max(n, Ordering::SeqCst);
                            std::thread::sleep(std::time::Duration::from_millis(20));
                            now.fetch_sub(1, Ordering::SeqCst);
                            i * 10
                        })
                        .await
                })
            })
            .collect();
        let mut results = Vec::new();
        for t in tasks {
            results.push(t.await.unwrap().unwrap());
        }
        assert_eq!(results, vec![0, 10, 20, 30, 40, 50]);
        assert_eq!(peak.load(Ordering::SeqCst), 2);
        assert!(runner.planners.lock().unwrap().len() <= 2);
    }
}
