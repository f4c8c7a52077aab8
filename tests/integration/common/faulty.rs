//! A store that fails on command, around a real one: the whole database away, the next writes or
//! finishes refused before they reach it, or a claim or a finish committed whose answer is lost.
#![allow(dead_code)]

use spall::store::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;

/// The faults armed now. Counters are consumed one per call.
#[derive(Default)]
pub struct Faults {
    /// Every operation answers `Unavailable` without reaching the database.
    pub down: AtomicBool,
    /// The next writes (chunks, progress) fail before reaching the database.
    pub fail_writes: AtomicU32,
    /// The next finishes fail before reaching the database.
    pub fail_finishes: AtomicU32,
    /// The next finishes commit, then their answer is lost.
    pub lose_finish_answers: AtomicU32,
    /// The next claims commit, then their answer is lost.
    pub lose_claim_answers: AtomicU32,
}

fn take(counter: &AtomicU32) -> bool {
    counter.fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| n.checked_sub(1)).is_ok()
}

fn injected<T>(what: &str) -> Result<T, StoreError> {
    Err(StoreError::Unavailable(format!("injected: {what}")))
}

/// `inner` with `faults`.
pub struct Faulty {
    pub inner: Arc<dyn Store>,
    pub faults: Arc<Faults>,
}

impl Faulty {
    pub fn new(inner: Arc<dyn Store>) -> (Arc<Self>, Arc<Faults>) {
        let faults = Arc::new(Faults::default());
        (Arc::new(Self { inner, faults: Arc::clone(&faults) }), faults)
    }

    fn up(&self) -> Result<(), StoreError> {
        if self.faults.down.load(Ordering::Acquire) { injected("the database is down") } else { Ok(()) }
    }
}

#[async_trait::async_trait]
impl Store for Faulty {
    fn backend(&self) -> &'static str {
        self.inner.backend()
    }
    fn hub(&self) -> &Arc<Hub> {
        self.inner.hub()
    }
    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError> {
        self.up()?;
        self.inner.insert(job, admit).await
    }
    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError> {
        self.up()?;
        self.inner.get(id).await
    }
    async fn list(&self, query: &ListQuery) -> Result<Page, StoreError> {
        self.up()?;
        self.inner.list(query).await
    }
    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError> {
        self.up()?;
        self.inner.find_by_idempotency_key(tenant, key).await
    }
    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        self.up()?;
        self.inner.cancel(id).await
    }
    async fn delete(&self, id: JobId) -> Result<(), StoreError> {
        self.up()?;
        self.inner.delete(id).await
    }
    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError> {
        self.up()?;
        self.inner.read_chunk(id, index).await
    }
    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError> {
        self.up()?;
        self.inner.chunk_count(id).await
    }
    async fn queued_count(&self) -> Result<u64, StoreError> {
        self.up()?;
        self.inner.queued_count().await
    }
    async fn stats(&self) -> Result<StoreStats, StoreError> {
        self.up()?;
        self.inner.stats().await
    }
    async fn register(&self, me: &Instance) -> Result<RescueReport, StoreError> {
        self.up()?;
        self.inner.register(me).await
    }
    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError> {
        self.up()?;
        self.inner.heartbeat(me).await
    }
    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError> {
        self.up()?;
        self.inner.deregister(me).await
    }
    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError> {
        self.up()?;
        self.inner.rescue(lease).await
    }
    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError> {
        self.up()?;
        self.inner.deleted_tenant(id).await
    }
    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError> {
        self.up()?;
        let claimed = self.inner.claim(me, kinds).await?;
        if claimed.is_some() && take(&self.faults.lose_claim_answers) {
            return injected("the claim's answer was lost");
        }
        Ok(claimed)
    }
    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError> {
        self.up()?;
        self.inner.cancel_requests(me).await
    }
    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError> {
        self.up()?;
        self.inner.owned(me).await
    }
    async fn ping(&self) -> Result<(), StoreError> {
        self.up()?;
        self.inner.ping().await
    }
    async fn write(
        &self,
        lease: &Lease,
        chunks: &[StoredChunk],
        progress: Option<ProgressUpdate>,
    ) -> Result<(), StoreError> {
        self.up()?;
        if take(&self.faults.fail_writes) {
            return injected("the write was refused");
        }
        self.inner.write(lease, chunks, progress).await
    }
    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError> {
        self.up()?;
        if take(&self.faults.fail_finishes) {
            return injected("the finish was refused");
        }
        let record = self.inner.finish(lease, finish).await?;
        if take(&self.faults.lose_finish_answers) {
            return injected("the finish's answer was lost");
        }
        Ok(record)
    }
    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError> {
        self.up()?;
        self.inner.release(lease, why).await
    }
    async fn expire(&self, retention: &Retention) -> Result<u64, StoreError> {
        self.up()?;
        self.inner.expire(retention).await
    }
    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError> {
        self.up()?;
        self.inner.create_key(key).await
    }
    async fn key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        self.up()?;
        self.inner.key(id).await
    }
    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        self.up()?;
        self.inner.keys().await
    }
    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        self.up()?;
        self.inner.revoke_key(id).await
    }
    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError> {
        self.up()?;
        self.inner.insert_campaign(campaign, records).await
    }
    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError> {
        self.up()?;
        self.inner.campaign(id).await
    }
    async fn list_campaigns(&self, query: &CampaignQuery) -> Result<CampaignPage, StoreError> {
        self.up()?;
        self.inner.list_campaigns(query).await
    }
    async fn campaign_records(&self, id: CampaignId, from: u32, limit: u32) -> Result<Vec<JobRecord>, StoreError> {
        self.up()?;
        self.inner.campaign_records(id, from, limit).await
    }
    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        self.up()?;
        self.inner.cancel_campaign(id).await
    }
}
