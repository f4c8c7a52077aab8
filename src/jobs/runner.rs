//! The worker side of one instance: it registers in the store, claims a job whenever a worker slot is
//! free, beats its heartbeat from the async runtime, rescues the jobs of instances that stopped
//! beating, enforces retention, relays cancellations asked on any replica to its running attempts, and
//! at shutdown finishes or gives back what it runs.

use super::context::{StopFlag, StopReason};
use super::job::Registry;
use super::metrics::JobMetrics;
use super::worker::{AttemptOutcome, run_attempt};
use crate::store::{Beat, Instance, InstanceId, JobId, Lease, POLL_INTERVAL, Retention, Store, StoreError};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{Notify, Semaphore};
use tracing::Instrument;

/// How often the runner asks the store for cancellations of its jobs (besides notifications).
const CANCEL_POLL: Duration = Duration::from_millis(500);

/// How the runner works.
#[derive(Debug, Clone, PartialEq)]
pub struct RunnerConfig {
    /// Jobs run at once.
    pub workers: usize,
    /// The name that finds this instance's previous lives (default host:port).
    pub instance_name: String,
    /// Heartbeat interval.
    pub heartbeat: Duration,
    /// An instance that has not beaten for this long is dead; its jobs are rescued.
    pub lease: Duration,
    /// How often finished jobs beyond the retention policy are deleted.
    pub retention_interval: Duration,
    /// The retention policy.
    pub retention: Retention,
}

/// How the drain at shutdown went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DrainReport {
    /// Jobs still running when the grace period ended: stopped and given back to the queue, where another
    /// instance (or this one's next life) runs them.
    pub released: usize,
    /// Every attempt had returned when the drain finished.
    pub clean: bool,
}

struct Running {
    lease: Lease,
    stop: Arc<StopFlag>,
}

struct Shared {
    store: Arc<dyn Store>,
    registry: Registry,
    kinds: Vec<&'static str>,
    config: RunnerConfig,
    me: Instance,
    metrics: Arc<JobMetrics>,
    semaphore: Arc<Semaphore>,
    running: Mutex<HashMap<JobId, Running>>,
    active: AtomicUsize,
    idle: Notify,
    draining: Arc<AtomicBool>,
    stopping: Notify,
    lease_held: AtomicBool,
}

/// The worker side of this instance. Cheap to clone.
#[derive(Clone)]
pub struct Runner {
    shared: Arc<Shared>,
    tasks: Arc<Mutex<Vec<tokio::task::JoinHandle<()>>>>,
}

impl Shared {
    fn running(&self) -> std::sync::MutexGuard<'_, HashMap<JobId, Running>> {
        self.running.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn stop_all(&self, reason: StopReason) -> usize {
        let running = self.running();
        for attempt in running.values() {
            attempt.stop.stop(reason);
        }
        running.len()
    }

    fn stop_job(&self, id: JobId, reason: StopReason) {
        if let Some(attempt) = self.running().get(&id) {
            attempt.stop.stop(reason);
        }
    }
}

impl Runner {
    /// Registers this instance (rescuing its previous life's jobs at once) and starts its loops. Must run
    /// inside tokio. `draining` is shared with the queue.
    pub async fn start(
        store: Arc<dyn Store>,
        registry: Registry,
        config: RunnerConfig,
        metrics: Arc<JobMetrics>,
        draining: Arc<AtomicBool>,
    ) -> Result<Self, StoreError> {
        let workers = config.workers.max(1);
        let me = Instance {
            id: InstanceId::now_v7(),
            name: config.instance_name.clone(),
            slots: u32::try_from(workers).unwrap_or(u32::MAX),
        };
        let report = store.register(&me).await?;
        if !report.is_empty() {
            tracing::warn!(
                requeued = report.requeued.len(),
                failed = report.failed.len(),
                cancelled = report.cancelled.len(),
                "rescued the jobs of this instance's previous life"
            );
        }
        tracing::info!(instance = %me.id, name = %me.name, backend = store.backend(), workers, "worker instance registered");
        let kinds = registry.kinds();
        let shared = Arc::new(Shared {
            store,
            registry,
            kinds,
            config,
            me,
            metrics,
            semaphore: Arc::new(Semaphore::new(workers)),
            running: Mutex::new(HashMap::new()),
            active: AtomicUsize::new(0),
            idle: Notify::new(),
            draining,
            stopping: Notify::new(),
            lease_held: AtomicBool::new(true),
        });
        let tasks = vec![
            tokio::spawn(dispatch(Arc::clone(&shared))),
            tokio::spawn(heartbeat(Arc::clone(&shared))),
            tokio::spawn(sweep(Arc::clone(&shared))),
            tokio::spawn(relay_cancellations(Arc::clone(&shared))),
        ];
        Ok(Self { shared, tasks: Arc::new(Mutex::new(tasks)) })
    }

    /// This instance's id in the store.
    pub fn instance(&self) -> &Instance {
        &self.shared.me
    }

    /// The worker counters.
    pub fn metrics(&self) -> &Arc<JobMetrics> {
        &self.shared.metrics
    }

    /// Attempts running on this instance now.
    pub fn running_jobs(&self) -> usize {
        self.shared.running().len()
    }

    /// Shutdown: claim nothing more, let the running attempts finish within `grace`, then stop the rest
    /// and give their jobs back to the queue; leave the store's instance list.
    pub async fn drain(&self, grace: Duration) -> DrainReport {
        let s = &self.shared;
        s.draining.store(true, Ordering::Release);
        s.stopping.notify_waiters();
        let mut released = 0;
        let mut clean = self.wait_idle(grace).await;
        if !clean {
            released = s.stop_all(StopReason::Shutdown);
            tracing::warn!(jobs = released, "grace period over: giving the running jobs back to the queue");
            // A run checks its flag every step batch, so this is a formality unless a run is stuck.
            clean = self.wait_idle(Duration::from_secs(30)).await;
        }
        for task in self.tasks.lock().unwrap_or_else(|e| e.into_inner()).drain(..) {
            task.abort();
        }
        if clean && let Err(e) = s.store.deregister(s.me.id).await {
            tracing::warn!(error = %e, "could not deregister this instance; its row expires with its lease");
        }
        DrainReport { released, clean }
    }

    async fn wait_idle(&self, within: Duration) -> bool {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let notified = self.shared.idle.notified();
            if self.shared.active.load(Ordering::Acquire) == 0 {
                return true;
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                return self.shared.active.load(Ordering::Acquire) == 0;
            }
        }
    }
}

/// Decrements the active count when an attempt's task ends, however it ends.
struct ActiveGuard(Arc<Shared>, JobId);

impl Drop for ActiveGuard {
    fn drop(&mut self) {
        self.0.running().remove(&self.1);
        if self.0.active.fetch_sub(1, Ordering::AcqRel) == 1 {
            self.0.idle.notify_waiters();
        }
    }
}

/// Claims a job whenever a worker slot is free, until shutdown.
async fn dispatch(s: Arc<Shared>) {
    let mut queued = s.store.hub().queued();
    loop {
        let permit = tokio::select! {
            permit = Arc::clone(&s.semaphore).acquire_owned() => match permit {
                Ok(p) => p,
                Err(_) => return,
            },
            () = s.stopping.notified() => return,
        };
        if s.draining.load(Ordering::Acquire) {
            return;
        }
        queued.borrow_and_update();
        let claimed =
            if s.lease_held.load(Ordering::Acquire) { s.store.claim(s.me.id, &s.kinds).await } else { Ok(None) };
        match claimed {
            Ok(Some(claimed)) => {
                let id = claimed.lease.job;
                let stop = Arc::new(StopFlag::default());
                s.running().insert(id, Running { lease: claimed.lease, stop: Arc::clone(&stop) });
                s.active.fetch_add(1, Ordering::AcqRel);
                let guard = ActiveGuard(Arc::clone(&s), id);
                let work = s.registry.work(&claimed.record.kind, &claimed.payload);
                let span = tracing::info_span!("job", id = %id, attempt = claimed.lease.attempt);
                let shared = Arc::clone(&s);
                tokio::spawn(
                    async move {
                        tracing::info!("job started");
                        let (outcome, solver, elapsed_s) =
                            run_attempt(Arc::clone(&shared.store), claimed.lease, claimed.record.plan, work, stop)
                                .await;
                        drop(permit);
                        shared.metrics.add_solver_work(solver.steps, solver.newton_iterations);
                        match outcome {
                            AttemptOutcome::Finished(status) => shared.metrics.job_finished(status, elapsed_s),
                            AttemptOutcome::Released | AttemptOutcome::Abandoned => {}
                        }
                        drop(guard);
                    }
                    .instrument(span),
                );
            }
            Ok(None) => {
                drop(permit);
                tokio::select! {
                    _ = queued.changed() => {}
                    () = tokio::time::sleep(POLL_INTERVAL) => {}
                    () = s.stopping.notified() => return,
                }
            }
            Err(e) => {
                drop(permit);
                tracing::warn!(error = %e, "cannot claim a job; retrying");
                tokio::time::sleep(POLL_INTERVAL).await;
            }
        }
    }
}

/// Beats this instance's heartbeat; stops its attempts when it cannot beat within its lease.
async fn heartbeat(s: Arc<Shared>) {
    let mut last_beat = Instant::now();
    let mut ticks = tokio::time::interval(s.config.heartbeat);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        match s.store.heartbeat(s.me.id).await {
            Ok(Beat::Alive) => {
                last_beat = Instant::now();
                if !s.lease_held.swap(true, Ordering::AcqRel) {
                    tracing::info!("heartbeat restored: claiming jobs again");
                }
            }
            Ok(Beat::Forgotten) => {
                // Another instance found this one silent past its lease and rescued its jobs: the running
                // attempts are fenced out already. Stop them and rejoin under the same id.
                let stopped = s.stop_all(StopReason::LeaseLost);
                tracing::error!(stopped, "this instance was declared dead by another; rejoining");
                match s.store.register(&s.me).await {
                    Ok(_) => last_beat = Instant::now(),
                    Err(e) => tracing::error!(error = %e, "cannot rejoin the store"),
                }
            }
            Err(e) => {
                let silent = last_beat.elapsed();
                tracing::warn!(error = %e, silent_s = silent.as_secs_f64(), "heartbeat failed");
                if silent >= s.config.lease && s.lease_held.swap(false, Ordering::AcqRel) {
                    let stopped = s.stop_all(StopReason::LeaseLost);
                    tracing::error!(stopped, "no heartbeat within the lease: stopped this instance's jobs");
                }
            }
        }
    }
}

/// Rescues the jobs of silent instances every heartbeat, and enforces retention.
async fn sweep(s: Arc<Shared>) {
    let mut ticks = tokio::time::interval(s.config.heartbeat);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_retention: Option<Instant> = None;
    loop {
        ticks.tick().await;
        match s.store.rescue(s.config.lease).await {
            Ok(report) if !report.is_empty() => tracing::warn!(
                requeued = report.requeued.len(),
                failed = report.failed.len(),
                cancelled = report.cancelled.len(),
                instances = report.instances_removed,
                "rescued the jobs of silent instances"
            ),
            Ok(_) => {}
            Err(e) => tracing::warn!(error = %e, "rescue sweep failed"),
        }
        if last_retention.is_none_or(|t| t.elapsed() >= s.config.retention_interval) {
            last_retention = Some(Instant::now());
            match s.store.expire(&s.config.retention).await {
                Ok(0) => {}
                Ok(n) => tracing::info!(deleted = n, "expired finished jobs beyond the retention policy"),
                Err(e) => tracing::warn!(error = %e, "retention sweep failed"),
            }
        }
    }
}

/// Stops this instance's attempts whose cancellation was asked for on any replica: at once on a
/// notification, and within [`CANCEL_POLL`] from the store otherwise.
async fn relay_cancellations(s: Arc<Shared>) {
    let mut notices = s.store.hub().cancels();
    loop {
        tokio::select! {
            notice = notices.recv() => match notice {
                Ok(id) => s.stop_job(id, StopReason::Cancelled),
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            },
            () = tokio::time::sleep(CANCEL_POLL) => {
                if s.running().is_empty() {
                    continue;
                }
                match s.store.cancel_requests(s.me.id).await {
                    Ok(ids) => {
                        for id in ids {
                            s.stop_job(id, StopReason::Cancelled);
                        }
                    }
                    Err(e) => tracing::warn!(error = %e, "cannot read cancellation requests"),
                }
            }
        }
    }
}

impl Runner {
    /// The lease of a job running here (tests that forge stale writes).
    pub fn lease_of(&self, id: JobId) -> Option<Lease> {
        self.shared.running().get(&id).map(|r| r.lease)
    }
}
