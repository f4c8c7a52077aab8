//! The store as the service uses it: every operation bounded by a deadline (so a black-holed
//! connection answers `Unavailable` instead of hanging), its outcome recorded in one [`StoreHealth`]
//! that logs a line when the database is lost and one when it is back (not one per retry), and that
//! readiness reads. [`Backoff`] paces the loops that retry while the database is away.

use super::{
    Admit, AttemptEnd, Beat, CampaignCancel, CampaignId, CampaignPage, CampaignQuery, CampaignRecord, CampaignTally,
    CancelOutcome, ChunkRead, Claimed, Finish, Hub, Inserted, Instance, InstanceId, JobId, JobRecord, KeyRecord, Lease,
    ListQuery, NewJobRow, Page, ProgressUpdate, RescueReport, Retention, Store, StoreError, StoreStats, StoredChunk,
    Timeouts,
};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How old a health observation may be for readiness to answer from it without a probe of its own.
pub(crate) const READINESS_MAX_AGE: Duration = Duration::from_secs(1);

/// Whether the database answers, as last observed.
#[derive(Debug, Clone, PartialEq)]
pub enum HealthState {
    /// The last operation reached the database (whatever it answered).
    Up,
    /// The last operation could not reach it.
    Down {
        /// Why, as the last failure said.
        reason: String,
        /// Seconds since it was first found unreachable.
        for_s: f64,
    },
}

#[derive(Debug)]
struct Observed {
    down_since: Option<Instant>,
    reason: String,
    seen_at: Option<Instant>,
    losses: u64,
}

/// The store's reachability as every operation observed it.
#[derive(Debug)]
pub struct StoreHealth {
    backend: &'static str,
    observed: Mutex<Observed>,
}

impl StoreHealth {
    /// Health of a store of `backend`, up until an operation says otherwise.
    pub fn new(backend: &'static str) -> Self {
        Self {
            backend,
            observed: Mutex::new(Observed { down_since: None, reason: String::new(), seen_at: None, losses: 0 }),
        }
    }

    fn observed(&self) -> std::sync::MutexGuard<'_, Observed> {
        self.observed.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Records an operation's outcome: `Unavailable` means the database was not reached; any other
    /// answer (found, not found, fenced, ...) means it was.
    pub fn note<T>(&self, outcome: &Result<T, StoreError>) {
        let now = Instant::now();
        let mut o = self.observed();
        o.seen_at = Some(now);
        match outcome {
            Err(StoreError::Unavailable(reason)) => {
                o.reason.clone_from(reason);
                if o.down_since.is_none() {
                    o.down_since = Some(now);
                    o.losses += 1;
                    tracing::error!(backend = self.backend, reason = %reason, "the job store is unreachable; retrying with backoff");
                }
            }
            _ => {
                if let Some(since) = o.down_since.take() {
                    tracing::warn!(
                        backend = self.backend,
                        down_s = since.elapsed().as_secs_f64(),
                        "the job store answers again"
                    );
                }
            }
        }
    }

    /// The state as last observed.
    pub fn state(&self) -> HealthState {
        let o = self.observed();
        match o.down_since {
            None => HealthState::Up,
            Some(since) => HealthState::Down { reason: o.reason.clone(), for_s: since.elapsed().as_secs_f64() },
        }
    }

    /// The state, when an operation observed it within `max_age`.
    pub fn fresh(&self, max_age: Duration) -> Option<HealthState> {
        let seen = self.observed().seen_at?;
        (seen.elapsed() <= max_age).then(|| self.state())
    }

    /// Times the database was found unreachable since the start.
    pub fn losses(&self) -> u64 {
        self.observed().losses
    }
}

/// Capped exponential backoff with jitter: the delays a loop sleeps between failed tries.
#[derive(Debug, Clone)]
pub struct Backoff {
    first: Duration,
    cap: Duration,
    next: Duration,
}

impl Backoff {
    /// Delays from `first`, doubling, at most `cap`.
    pub fn new(first: Duration, cap: Duration) -> Self {
        Self { first, cap, next: first }
    }

    /// The delay before the next try: the current step with ±25 % jitter (so the replicas that lost the
    /// database together do not return to it in lockstep); the step then doubles up to the cap.
    pub fn next_delay(&mut self) -> Duration {
        let step = self.next;
        self.next = (self.next * 2).min(self.cap);
        let mut bytes = [0u8; 2];
        let unit =
            if getrandom::fill(&mut bytes).is_ok() { f64::from(u16::from_le_bytes(bytes)) / 65535.0 } else { 0.5 };
        step.mul_f64(0.75 + 0.5 * unit)
    }

    /// Back to the first step (after a success).
    pub fn reset(&mut self) {
        self.next = self.first;
    }
}

/// A store whose every operation is bounded by a deadline and observed by a [`StoreHealth`].
pub struct Watched {
    inner: Arc<dyn Store>,
    health: Arc<StoreHealth>,
    deadline: Duration,
}

impl Watched {
    /// `inner`, each operation given `timeouts.operation()` at most.
    pub fn new(inner: Arc<dyn Store>, timeouts: Timeouts) -> Self {
        let health = Arc::new(StoreHealth::new(inner.backend()));
        Self { inner, health, deadline: timeouts.operation() }
    }

    async fn guard<T>(
        &self,
        op: &'static str,
        f: impl Future<Output = Result<T, StoreError>>,
    ) -> Result<T, StoreError> {
        let outcome = match tokio::time::timeout(self.deadline, f).await {
            Ok(outcome) => outcome,
            Err(_) => Err(StoreError::Unavailable(format!(
                "{op}: no answer from the database within {:.1} s",
                self.deadline.as_secs_f64()
            ))),
        };
        self.health.note(&outcome);
        outcome
    }
}

/// Whether the store answers, from an observation at most [`READINESS_MAX_AGE`] old, or else from a
/// probe now (bounded by the store's deadline when it is [`Watched`]).
pub async fn readiness(store: &dyn Store) -> Result<(), String> {
    if let Some(health) = store.health() {
        match health.fresh(READINESS_MAX_AGE) {
            Some(HealthState::Up) => return Ok(()),
            Some(HealthState::Down { reason, .. }) => return Err(reason),
            None => {}
        }
    }
    store.ping().await.map_err(|e| match e {
        StoreError::Unavailable(reason) => reason,
        other => other.to_string(),
    })
}

#[async_trait::async_trait]
impl Store for Watched {
    fn backend(&self) -> &'static str {
        self.inner.backend()
    }

    fn hub(&self) -> &Arc<Hub> {
        self.inner.hub()
    }

    fn health(&self) -> Option<&Arc<StoreHealth>> {
        Some(&self.health)
    }

    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError> {
        self.guard("insert", self.inner.insert(job, admit)).await
    }

    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError> {
        self.guard("get", self.inner.get(id)).await
    }

    async fn list(&self, query: &ListQuery) -> Result<Page, StoreError> {
        self.guard("list", self.inner.list(query)).await
    }

    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError> {
        self.guard("find_by_idempotency_key", self.inner.find_by_idempotency_key(tenant, key)).await
    }

    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        self.guard("cancel", self.inner.cancel(id)).await
    }

    async fn delete(&self, id: JobId) -> Result<(), StoreError> {
        self.guard("delete", self.inner.delete(id)).await
    }

    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError> {
        self.guard("read_chunk", self.inner.read_chunk(id, index)).await
    }

    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError> {
        self.guard("chunk_count", self.inner.chunk_count(id)).await
    }

    async fn queued_count(&self) -> Result<u64, StoreError> {
        self.guard("queued_count", self.inner.queued_count()).await
    }

    async fn stats(&self) -> Result<StoreStats, StoreError> {
        self.guard("stats", self.inner.stats()).await
    }

    async fn register(&self, me: &Instance) -> Result<RescueReport, StoreError> {
        self.guard("register", self.inner.register(me)).await
    }

    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError> {
        self.guard("heartbeat", self.inner.heartbeat(me)).await
    }

    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError> {
        self.guard("deregister", self.inner.deregister(me)).await
    }

    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError> {
        self.guard("rescue", self.inner.rescue(lease)).await
    }

    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError> {
        self.guard("deleted_tenant", self.inner.deleted_tenant(id)).await
    }

    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError> {
        self.guard("claim", self.inner.claim(me, kinds)).await
    }

    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError> {
        self.guard("cancel_requests", self.inner.cancel_requests(me)).await
    }

    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError> {
        self.guard("owned", self.inner.owned(me)).await
    }

    async fn ping(&self) -> Result<(), StoreError> {
        self.guard("ping", self.inner.ping()).await
    }

    async fn write(
        &self,
        lease: &Lease,
        chunks: &[StoredChunk],
        progress: Option<ProgressUpdate>,
    ) -> Result<(), StoreError> {
        self.guard("write", self.inner.write(lease, chunks, progress)).await
    }

    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError> {
        self.guard("finish", self.inner.finish(lease, finish)).await
    }

    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError> {
        self.guard("release", self.inner.release(lease, why)).await
    }

    async fn expire(&self, retention: &Retention) -> Result<u64, StoreError> {
        self.guard("expire", self.inner.expire(retention)).await
    }

    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError> {
        self.guard("create_key", self.inner.create_key(key)).await
    }

    async fn key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        self.guard("key", self.inner.key(id)).await
    }

    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        self.guard("keys", self.inner.keys()).await
    }

    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        self.guard("revoke_key", self.inner.revoke_key(id)).await
    }

    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError> {
        self.guard("insert_campaign", self.inner.insert_campaign(campaign, records)).await
    }

    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError> {
        self.guard("campaign", self.inner.campaign(id)).await
    }

    async fn list_campaigns(&self, query: &CampaignQuery) -> Result<CampaignPage, StoreError> {
        self.guard("list_campaigns", self.inner.list_campaigns(query)).await
    }

    async fn campaign_records(&self, id: CampaignId, from: u32, limit: u32) -> Result<Vec<JobRecord>, StoreError> {
        self.guard("campaign_records", self.inner.campaign_records(id, from, limit)).await
    }

    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        self.guard("cancel_campaign", self.inner.cancel_campaign(id)).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_its_cap_with_a_quarter_of_jitter_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(800));
        let steps: Vec<f64> = (0..6).map(|_| b.next_delay().as_secs_f64()).collect();
        for (delay, step) in steps.iter().zip([0.1, 0.2, 0.4, 0.8, 0.8, 0.8]) {
            assert!((0.75 * step..=1.25 * step).contains(delay), "{delay} for step {step}: {steps:?}");
        }
        b.reset();
        assert!(b.next_delay() <= Duration::from_millis(125));
    }

    #[test]
    fn health_changes_state_on_unavailable_and_back_on_any_answer() {
        let h = StoreHealth::new("memory");
        assert_eq!(h.state(), HealthState::Up);
        assert_eq!(h.fresh(Duration::from_secs(1)), None, "nothing observed yet");
        h.note::<()>(&Err(StoreError::Unavailable("refused".into())));
        h.note::<()>(&Err(StoreError::Unavailable("refused again".into())));
        match h.state() {
            HealthState::Down { reason, .. } => assert_eq!(reason, "refused again"),
            other => panic!("{other:?}"),
        }
        assert_eq!(h.losses(), 1, "one loss however many failures");
        h.note::<()>(&Err(StoreError::NotFound(JobId::nil())));
        assert_eq!(h.fresh(Duration::from_secs(1)), Some(HealthState::Up), "a not-found is an answer");
    }

    #[tokio::test]
    async fn an_operation_that_hangs_answers_unavailable_at_the_deadline() {
        let store = Watched::new(
            Arc::new(super::super::MemoryStore::new()),
            Timeouts { acquire: Duration::from_millis(50), statement: Duration::from_millis(50) },
        );
        assert!(store.ping().await.is_ok());
        let began = Instant::now();
        let hung = store.guard("ping", std::future::pending::<Result<(), StoreError>>()).await;
        assert!(matches!(hung, Err(StoreError::Unavailable(_))), "{hung:?}");
        assert!(began.elapsed() >= Duration::from_millis(100));
        assert!(matches!(readiness(&store).await, Err(reason) if reason.contains("no answer")));
        assert!(store.ping().await.is_ok());
        assert_eq!(readiness(&store).await, Ok(()));
    }
}
