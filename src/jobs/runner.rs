//! The worker side of one instance: it registers in the store, claims a job whenever a worker slot is
//! free, beats its heartbeat from the async runtime, rescues the jobs of instances that stopped
//! beating, enforces retention, relays cancellations asked on any replica to its running attempts, and
//! at shutdown finishes or gives back what it runs.

use super::context::{StopFlag, StopReason};
use super::job::Registry;
use super::metrics::JobMetrics;
use super::worker::{AttemptOutcome, LeaseClock, OwedEnd, PendingEnd, run_attempt};
use crate::store::{
    AttemptEnd, Backoff, Beat, Instance, InstanceId, JobId, Lease, POLL_INTERVAL, Retention, Store, StoreError,
};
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
    clock: Arc<LeaseClock>,
    /// Ends owed to the store (it did not answer when they were due), by job: settled with backoff.
    owed: Mutex<HashMap<JobId, PendingEnd>>,
    owed_added: Notify,
    /// A claim failed without an answer: it may have committed, leaving a job this instance owns in
    /// the store but does not run. The dispatcher looks before its next claim.
    claim_unsure: AtomicBool,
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

    fn owed(&self) -> std::sync::MutexGuard<'_, HashMap<JobId, PendingEnd>> {
        self.owed.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn owe(&self, pending: PendingEnd) {
        tracing::info!(job = %pending.lease.job, attempt = pending.lease.attempt, end = ?pending.end, "the job's end is owed to the store; settled once it answers");
        self.owed().insert(pending.lease.job, pending);
        self.owed_added.notify_one();
    }

    /// The lease lapsed: the owed ends of finished attempts become give-backs (past its lease an
    /// attempt writes nothing of its own, its end included).
    fn lapse(&self) {
        self.clock.lapse();
        for pending in self.owed().values_mut() {
            if matches!(pending.end, OwedEnd::Finish(_)) {
                pending.end = OwedEnd::GiveBack(AttemptEnd::LeaseLost);
            }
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
        let config_lease = config.lease;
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
            clock: Arc::new(LeaseClock::new(config_lease)),
            owed: Mutex::new(HashMap::new()),
            owed_added: Notify::new(),
            claim_unsure: AtomicBool::new(false),
        });
        let tasks = vec![
            tokio::spawn(dispatch(Arc::clone(&shared))),
            tokio::spawn(heartbeat(Arc::clone(&shared))),
            tokio::spawn(sweep(Arc::clone(&shared))),
            tokio::spawn(relay_cancellations(Arc::clone(&shared))),
            tokio::spawn(settle(Arc::clone(&shared))),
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

    /// Ends of attempts owed to the store now (it did not answer when they were due).
    pub fn owed_ends(&self) -> usize {
        self.shared.owed().len()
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
        // One last try at the ends still owed; what is left is rescued with this instance's row.
        if !s.owed().is_empty() {
            let _ = tokio::time::timeout(Duration::from_secs(5), settle_owed(s)).await;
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

/// Claims a job whenever a worker slot is free, until shutdown; backs off while the store is away.
async fn dispatch(s: Arc<Shared>) {
    let mut queued = s.store.hub().queued();
    let mut backoff = Backoff::new(Duration::from_millis(100), Duration::from_secs(2));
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
        let claimed = if !s.lease_held.load(Ordering::Acquire) {
            Ok(None)
        } else {
            // After a claim that got no answer: claims are made here only, so what the store says this
            // instance owns and the running map lacks is a claim whose answer was lost; give it back.
            let checked = if s.claim_unsure.load(Ordering::Acquire) { find_lost_claims(&s).await } else { Ok(()) };
            match checked {
                Ok(()) => s.store.claim(s.me.id, &s.kinds).await,
                Err(e) => Err(e),
            }
        };
        match claimed {
            Ok(Some(claimed)) => {
                backoff.reset();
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
                        let (outcome, solver, elapsed_s) = run_attempt(
                            Arc::clone(&shared.store),
                            claimed.lease,
                            Arc::clone(&shared.clock),
                            claimed.record.plan,
                            work,
                            stop,
                        )
                        .await;
                        drop(permit);
                        shared.metrics.add_solver_work(solver.steps, solver.newton_iterations);
                        match outcome {
                            AttemptOutcome::Finished(status) => shared.metrics.job_finished(status, elapsed_s),
                            // Owed before the attempt leaves the running map, so that the search for
                            // lost claims never takes it for one.
                            AttemptOutcome::Owed(pending) => shared.owe(pending),
                            AttemptOutcome::Released | AttemptOutcome::Abandoned => {}
                        }
                        drop(guard);
                    }
                    .instrument(span),
                );
            }
            Ok(None) => {
                backoff.reset();
                drop(permit);
                tokio::select! {
                    _ = queued.changed() => {}
                    () = tokio::time::sleep(POLL_INTERVAL) => {}
                    () = s.stopping.notified() => return,
                }
            }
            Err(e) => {
                drop(permit);
                if matches!(e, StoreError::Unavailable(_)) {
                    s.claim_unsure.store(true, Ordering::Release);
                }
                tracing::debug!(error = %e, "cannot claim a job; retrying");
                tokio::select! {
                    () = tokio::time::sleep(backoff.next_delay()) => {}
                    () = s.stopping.notified() => return,
                }
            }
        }
    }
}

/// Gives back the jobs the store says this instance runs and it does not (a claim committed whose
/// answer was lost); clears the doubt once the store answered.
async fn find_lost_claims(s: &Arc<Shared>) -> Result<(), StoreError> {
    let owned = s.store.owned(s.me.id).await?;
    for lease in owned {
        let known = s.running().contains_key(&lease.job) || s.owed().contains_key(&lease.job);
        if !known {
            tracing::warn!(job = %lease.job, attempt = lease.attempt, "a claim committed without its answer: giving the job back");
            s.owe(PendingEnd { lease, end: OwedEnd::GiveBack(AttemptEnd::StoreUnavailable), ran_s: 0.0 });
        }
    }
    s.claim_unsure.store(false, Ordering::Release);
    Ok(())
}

/// Settles the owed ends whenever one is added and, while the store is away, with backoff.
async fn settle(s: Arc<Shared>) {
    let mut backoff = Backoff::new(Duration::from_millis(100), Duration::from_secs(2));
    loop {
        if s.owed().is_empty() {
            s.owed_added.notified().await;
        }
        if settle_owed(&s).await {
            backoff.reset();
        } else {
            tokio::select! {
                () = tokio::time::sleep(backoff.next_delay()) => {}
                () = s.owed_added.notified() => {}
            }
        }
    }
}

/// Tries every owed end once; true when none is left.
async fn settle_owed(s: &Arc<Shared>) -> bool {
    let owed: Vec<PendingEnd> = s.owed().values().cloned().collect();
    for pending in owed {
        let lease = pending.lease;
        let settled = match &pending.end {
            OwedEnd::Finish(finish) => match s.store.finish(&lease, (**finish).clone()).await {
                Ok(record) => {
                    tracing::info!(job = %lease.job, status = record.status.as_str(), "the job's owed end is recorded");
                    s.metrics.job_finished(record.status, pending.ran_s);
                    true
                }
                Err(StoreError::Fenced { .. }) => {
                    // Refused: either an earlier try committed without its answer, or the job is another's.
                    if let Ok(record) = s.store.get(lease.job).await
                        && record.attempt == lease.attempt
                        && record.status == finish.status
                    {
                        s.metrics.job_finished(record.status, pending.ran_s);
                    }
                    true
                }
                Err(StoreError::Unavailable(_)) => false,
                Err(e) => {
                    tracing::error!(job = %lease.job, error = %e, "the job's end cannot be recorded: giving the job back");
                    if let Some(p) = s.owed().get_mut(&lease.job) {
                        p.end = OwedEnd::GiveBack(AttemptEnd::StoreUnavailable);
                    }
                    false
                }
            },
            OwedEnd::GiveBack(why) => match s.store.release(&lease, *why).await {
                Ok(()) => {
                    tracing::info!(job = %lease.job, attempt = lease.attempt, ended = ?why, "job given back to the queue");
                    true
                }
                Err(StoreError::Unavailable(_)) => false,
                // Fenced, gone: the job is not this attempt's any more; nothing is owed.
                Err(_) => true,
            },
        };
        if settled {
            s.owed().remove(&lease.job);
        }
    }
    s.owed().is_empty()
}

/// Beats this instance's heartbeat; stops its attempts when it cannot beat within its lease.
async fn heartbeat(s: Arc<Shared>) {
    let mut last_beat = Instant::now();
    let mut ticks = tokio::time::interval(s.config.heartbeat);
    ticks.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        ticks.tick().await;
        let sent = Instant::now();
        // A beat that hangs must not hide the lease running out: wait for it until then at most.
        let left = (last_beat + s.config.lease).saturating_duration_since(sent).max(Duration::from_millis(50));
        let beat = match tokio::time::timeout(left, s.store.heartbeat(s.me.id)).await {
            Ok(beat) => beat,
            Err(_) => Err(StoreError::Unavailable("the heartbeat got no answer".into())),
        };
        match beat {
            Ok(Beat::Alive) => {
                last_beat = sent;
                s.clock.renew(sent);
                if !s.lease_held.swap(true, Ordering::AcqRel) {
                    tracing::info!("heartbeat restored: claiming jobs again");
                }
            }
            Ok(Beat::Forgotten) => {
                // Another instance found this one silent past its lease and rescued its jobs: the running
                // attempts are fenced out already. Stop them and rejoin under the same id.
                s.lapse();
                let stopped = s.stop_all(StopReason::LeaseLost);
                tracing::error!(stopped, "this instance was declared dead by another; rejoining");
                match s.store.register(&s.me).await {
                    Ok(_) => {
                        last_beat = sent;
                        s.clock.renew(sent);
                        s.lease_held.store(true, Ordering::Release);
                    }
                    Err(e) => tracing::error!(error = %e, "cannot rejoin the store"),
                }
            }
            Err(e) => {
                let silent = last_beat.elapsed();
                tracing::debug!(error = %e, silent_s = silent.as_secs_f64(), "heartbeat failed");
                if silent >= s.config.lease && s.lease_held.swap(false, Ordering::AcqRel) {
                    s.lapse();
                    let stopped = s.stop_all(StopReason::LeaseLost);
                    tracing::error!(
                        stopped,
                        "no heartbeat within the lease: stopped this instance's jobs (given back once the store answers)"
                    );
                }
            }
        }
    }
}

/// Rescues the jobs of silent instances every heartbeat, and enforces retention; backs off while the
/// store is away.
async fn sweep(s: Arc<Shared>) {
    let mut backoff = Backoff::new(s.config.heartbeat, s.config.lease.max(s.config.heartbeat));
    let mut last_retention: Option<Instant> = None;
    loop {
        let mut failed = false;
        match s.store.rescue(s.config.lease).await {
            Ok(report) if !report.is_empty() => tracing::warn!(
                requeued = report.requeued.len(),
                failed = report.failed.len(),
                cancelled = report.cancelled.len(),
                instances = report.instances_removed,
                "rescued the jobs of silent instances"
            ),
            Ok(_) => {}
            Err(e) => {
                failed = true;
                tracing::debug!(error = %e, "rescue sweep failed");
            }
        }
        if !failed && last_retention.is_none_or(|t| t.elapsed() >= s.config.retention_interval) {
            match s.store.expire(&s.config.retention).await {
                Ok(0) => last_retention = Some(Instant::now()),
                Ok(n) => {
                    last_retention = Some(Instant::now());
                    tracing::info!(deleted = n, "expired finished jobs beyond the retention policy");
                }
                Err(e) => {
                    failed = true;
                    tracing::debug!(error = %e, "retention sweep failed");
                }
            }
        }
        let delay = if failed {
            backoff.next_delay()
        } else {
            backoff.reset();
            s.config.heartbeat
        };
        tokio::time::sleep(delay).await;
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
                    Err(e) => tracing::debug!(error = %e, "cannot read cancellation requests"),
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
