//! The in-memory store: everything under one lock, gone with the process. For tests and for
//! `store.backend = "memory"`; it keeps the same protocol as the SQL stores (leases, fencing,
//! rescue, retention), which the conformance suite checks against all three.

use super::rescue::{EndedAttempt, Next, after_attempt, lost_after};
use super::{
    Admit, AttemptEnd, Beat, CampaignCancel, CampaignId, CampaignPage, CampaignQuery, CampaignRecord, CampaignTally,
    CancelOutcome, ChunkRead, Claimed, Finish, Hub, Inserted, Instance, InstanceId, JobId, JobPayload, JobRecord,
    JobStatus, KeyRecord, Lease, ListQuery, MAX_TOMBSTONES, NewJobRow, Page, ProgressUpdate, RescueReport, Retention,
    SeriesEnd, Store, StoreError, StoreStats, StoredChunk, now_micros,
};
use chrono::{DateTime, Utc};
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use uuid::Uuid;

struct Entry {
    record: JobRecord,
    payload: JobPayload,
    max_attempts: u32,
    lost_attempts: u32,
    owner: Option<InstanceId>,
    claimed_at: Option<DateTime<Utc>>,
    chunks: Vec<Arc<StoredChunk>>,
    end: Option<SeriesEnd>,
    bytes: u64,
    max_running: u64,
}

impl Entry {
    /// A job as inserted: queued, unowned, no signal yet.
    fn queued(row: NewJobRow) -> Self {
        Self {
            record: row.record,
            payload: row.payload,
            max_attempts: row.max_attempts,
            lost_attempts: 0,
            owner: None,
            claimed_at: None,
            chunks: Vec::new(),
            end: None,
            bytes: 0,
            max_running: row.max_running,
        }
    }

    fn holds(&self, lease: &Lease) -> bool {
        self.record.status == JobStatus::Running
            && self.record.attempt == lease.attempt
            && self.owner == Some(lease.owner)
    }
}

struct Registered {
    name: String,
    beat: Instant,
}

#[derive(Default)]
struct Inner {
    jobs: BTreeMap<JobId, Entry>,
    keys: HashMap<(String, String), JobId>,
    // The tenant of each deleted job, so another tenant's request for it is a 404.
    tombstones: HashMap<JobId, String>,
    tombstone_order: VecDeque<JobId>,
    instances: HashMap<InstanceId, Registered>,
    turns: HashMap<String, DateTime<Utc>>,
    api_keys: BTreeMap<(DateTime<Utc>, String), KeyRecord>,
    campaigns: BTreeMap<CampaignId, CampaignRecord>,
}

impl Inner {
    fn missing(&self, id: JobId) -> StoreError {
        if self.tombstones.contains_key(&id) { StoreError::Gone(id) } else { StoreError::NotFound(id) }
    }

    fn tombstone(&mut self, id: Uuid, tenant: String) {
        if self.tombstones.insert(id, tenant).is_none() {
            self.tombstone_order.push_back(id);
            if self.tombstone_order.len() as u64 > MAX_TOMBSTONES
                && let Some(old) = self.tombstone_order.pop_front()
            {
                self.tombstones.remove(&old);
            }
        }
    }

    fn campaign(&self, id: CampaignId) -> Result<&CampaignRecord, StoreError> {
        self.campaigns.get(&id).ok_or_else(|| {
            if self.tombstones.contains_key(&id) { StoreError::CampaignGone(id) } else { StoreError::NoCampaign(id) }
        })
    }

    /// The campaign's records, in index order.
    fn campaign_records(&self, id: CampaignId) -> Vec<&Entry> {
        let mut records: Vec<&Entry> =
            self.jobs.values().filter(|e| e.record.campaign.as_ref().is_some_and(|c| c.id == id)).collect();
        records.sort_by_key(|e| e.record.campaign.as_ref().map(|c| c.index));
        records
    }

    fn tally(&self, id: CampaignId) -> CampaignTally {
        let mut tally = CampaignTally::default();
        for entry in self.campaign_records(id) {
            tally.add(&entry.record);
        }
        tally
    }

    fn entry(&mut self, id: JobId) -> Result<&mut Entry, StoreError> {
        if !self.jobs.contains_key(&id) {
            return Err(self.missing(id));
        }
        self.jobs.get_mut(&id).ok_or(StoreError::NotFound(id))
    }

    fn leased(&mut self, lease: &Lease) -> Result<&mut Entry, StoreError> {
        let fenced = StoreError::Fenced { job: lease.job, attempt: lease.attempt };
        match self.jobs.get_mut(&lease.job) {
            Some(entry) if entry.holds(lease) => Ok(entry),
            _ => Err(fenced),
        }
    }

    fn drop_job(&mut self, id: JobId) {
        let Some(entry) = self.jobs.remove(&id) else { return };
        if let Some(tag) = &entry.record.idempotency {
            self.keys.remove(&(entry.record.tenant.clone(), tag.key.clone()));
        }
        self.tombstone(id, entry.record.tenant);
    }

    /// Ends the attempt of job `id` (its owner is gone or gave it back) and applies the rule of
    /// [`after_attempt`]; returns the job's next state.
    fn end_attempt(&mut self, id: JobId, ended: AttemptEnd) -> Option<Next> {
        let instance = |owner: Option<InstanceId>, instances: &HashMap<InstanceId, Registered>| {
            owner.map(|o| instances.get(&o).map_or_else(|| o.to_string(), |r| r.name.clone())).unwrap_or_default()
        };
        let name = instance(self.jobs.get(&id)?.owner, &self.instances);
        let entry = self.jobs.get_mut(&id)?;
        let now = now_micros();
        entry.lost_attempts = lost_after(entry.lost_attempts, ended);
        let attempt =
            EndedAttempt { attempt: entry.record.attempt, instance: name, claimed_at: entry.claimed_at, ended };
        let r = &mut entry.record;
        let next = after_attempt(
            &mut r.previous_attempts,
            attempt,
            entry.lost_attempts,
            entry.max_attempts,
            r.cancel_requested,
            now,
        );
        entry.owner = None;
        entry.chunks.clear();
        entry.bytes = 0;
        r.progress = 0.0;
        r.eta_s = None;
        match &next {
            Next::Requeued => r.status = JobStatus::Queued,
            Next::Cancelled => {
                r.status = JobStatus::Cancelled;
                r.finished_at = Some(now);
                entry.end = Some(SeriesEnd::Cancelled { samples: 0 });
            }
            Next::Failed(failure) => {
                r.status = JobStatus::Failed;
                r.finished_at = Some(now);
                r.error = Some(failure.clone());
                entry.end = Some(SeriesEnd::Failed { samples: 0, failure: failure.clone() });
            }
        }
        Some(next)
    }

    /// Ends the attempts of every running job owned by `dead`; removes those instances.
    fn rescue_owned_by(&mut self, dead: &HashSet<InstanceId>, report: &mut RescueReport) {
        let lost: Vec<JobId> = self
            .jobs
            .iter()
            .filter(|(_, e)| e.record.status == JobStatus::Running && e.owner.is_some_and(|o| dead.contains(&o)))
            .map(|(id, _)| *id)
            .collect();
        for id in lost {
            match self.end_attempt(id, AttemptEnd::InstanceLost) {
                Some(Next::Requeued) => report.requeued.push(id),
                Some(Next::Cancelled) => report.cancelled.push(id),
                Some(Next::Failed(_)) => report.failed.push(id),
                None => {}
            }
        }
        for id in dead {
            if self.instances.remove(id).is_some() {
                report.instances_removed += 1;
            }
        }
    }
}

/// Jobs, signals and instances in memory.
#[derive(Default)]
pub struct MemoryStore {
    inner: Mutex<Inner>,
    hub: Arc<Hub>,
}

impl MemoryStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock cannot leave the maps half-updated in a way that matters more
        // than refusing service would, so a poisoned lock is used as is.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn wake(&self, ids: impl IntoIterator<Item = JobId>) {
        for id in ids {
            self.hub.job_changed(id);
        }
    }
}

#[async_trait::async_trait]
impl Store for MemoryStore {
    fn backend(&self) -> &'static str {
        "memory"
    }

    fn hub(&self) -> &Arc<Hub> {
        &self.hub
    }

    async fn insert(&self, job: NewJobRow, admit: Admit) -> Result<Inserted, StoreError> {
        let mut inner = self.lock();
        let record = job.record;
        if inner.jobs.contains_key(&record.id) || inner.tombstones.contains_key(&record.id) {
            return Err(StoreError::Duplicate(record.id));
        }
        let key = record.idempotency.as_ref().map(|t| (record.tenant.clone(), t.key.clone()));
        if let Some(key) = &key
            && let Some(existing) = inner.keys.get(key).and_then(|id| inner.jobs.get(id))
        {
            return Ok(Inserted::Existing(Box::new(existing.record.clone())));
        }
        // Campaign records are bounded by their campaign's limits, not by the shared queue.
        let waiting = |e: &&Entry| e.record.status == JobStatus::Queued && e.record.campaign.is_none();
        let queued = inner.jobs.values().filter(waiting).count() as u64;
        if queued >= admit.queue_capacity {
            return Ok(Inserted::QueueFull { queued });
        }
        let tenant_queued =
            inner.jobs.values().filter(|e| waiting(e) && e.record.tenant == record.tenant).count() as u64;
        if tenant_queued >= admit.tenant_max_queued {
            return Ok(Inserted::TenantQuotaFull { queued: tenant_queued });
        }
        if let Some(key) = key {
            inner.keys.insert(key, record.id);
        }
        inner.jobs.insert(record.id, Entry::queued(NewJobRow { record, ..job }));
        drop(inner);
        self.hub.job_queued();
        Ok(Inserted::New)
    }

    async fn get(&self, id: JobId) -> Result<JobRecord, StoreError> {
        let inner = self.lock();
        inner.jobs.get(&id).map(|e| e.record.clone()).ok_or_else(|| inner.missing(id))
    }

    async fn list(&self, query: &ListQuery) -> Result<Page, StoreError> {
        let inner = self.lock();
        let upper = match query.cursor {
            Some(c) => std::ops::Bound::Excluded(c),
            None => std::ops::Bound::Unbounded,
        };
        let mut matching = inner
            .jobs
            .range((std::ops::Bound::Unbounded, upper))
            .rev()
            .map(|(_, e)| &e.record)
            .filter(|r| query.status.is_none_or(|s| r.status == s))
            .filter(|r| query.tenant.as_ref().is_none_or(|t| r.tenant == *t));
        let records: Vec<JobRecord> = matching.by_ref().take(query.limit).cloned().collect();
        let more = matching.next().is_some();
        let next_cursor = if more { records.last().map(|r| r.id) } else { None };
        Ok(Page { records, next_cursor })
    }

    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<JobRecord>, StoreError> {
        let inner = self.lock();
        let id = inner.keys.get(&(tenant.to_string(), key.to_string()));
        Ok(id.and_then(|id| inner.jobs.get(id)).map(|e| e.record.clone()))
    }

    async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let mut inner = self.lock();
        let entry = inner.entry(id)?;
        let outcome = match entry.record.status {
            JobStatus::Queued => {
                entry.record.status = JobStatus::Cancelled;
                entry.record.cancel_requested = true;
                entry.record.finished_at = Some(now_micros());
                entry.end = Some(SeriesEnd::Cancelled { samples: 0 });
                CancelOutcome::Cancelled(entry.record.clone())
            }
            JobStatus::Running => {
                entry.record.cancel_requested = true;
                CancelOutcome::Stopping(entry.record.clone())
            }
            _ => {
                inner.drop_job(id);
                CancelOutcome::Deleted
            }
        };
        drop(inner);
        if matches!(outcome, CancelOutcome::Stopping(_)) {
            self.hub.cancel_requested(id);
        }
        self.wake([id]);
        Ok(outcome)
    }

    async fn delete(&self, id: JobId) -> Result<(), StoreError> {
        let mut inner = self.lock();
        inner.entry(id)?;
        inner.drop_job(id);
        drop(inner);
        self.wake([id]);
        Ok(())
    }

    async fn read_chunk(&self, id: JobId, index: u64) -> Result<ChunkRead, StoreError> {
        let inner = self.lock();
        let Some(entry) = inner.jobs.get(&id) else {
            return Err(inner.missing(id));
        };
        let found = usize::try_from(index).ok().and_then(|i| entry.chunks.get(i));
        Ok(match (found, &entry.end) {
            (Some(chunk), _) => ChunkRead::Chunk(Arc::clone(chunk)),
            (None, Some(end)) => ChunkRead::Ended(end.clone()),
            (None, None) => ChunkRead::Pending,
        })
    }

    async fn chunk_count(&self, id: JobId) -> Result<u64, StoreError> {
        let inner = self.lock();
        inner.jobs.get(&id).map(|e| e.chunks.len() as u64).ok_or_else(|| inner.missing(id))
    }

    async fn queued_count(&self) -> Result<u64, StoreError> {
        Ok(self.lock().jobs.values().filter(|e| e.record.status == JobStatus::Queued).count() as u64)
    }

    async fn stats(&self) -> Result<StoreStats, StoreError> {
        let inner = self.lock();
        Ok(StoreStats {
            jobs_by_status: JobStatus::ALL
                .iter()
                .map(|s| (*s, inner.jobs.values().filter(|e| e.record.status == *s).count() as u64))
                .collect(),
            jobs_by_tenant: {
                let mut counts: BTreeMap<(String, &'static str), (JobStatus, u64)> = BTreeMap::new();
                for e in inner.jobs.values() {
                    let slot = counts
                        .entry((e.record.tenant.clone(), e.record.status.as_str()))
                        .or_insert((e.record.status, 0));
                    slot.1 += 1;
                }
                counts.into_iter().map(|((tenant, _), (status, n))| (tenant, status, n)).collect()
            },
            chunk_rows: inner.jobs.values().map(|e| e.chunks.len() as u64).sum(),
            signal_bytes: inner.jobs.values().map(|e| e.bytes).sum(),
            tombstones: inner.tombstones.len() as u64,
            instances: inner.instances.len() as u64,
        })
    }

    async fn register(&self, me: &Instance) -> Result<RescueReport, StoreError> {
        let mut inner = self.lock();
        // One process holds a memory store: every other instance in it is a previous life.
        let dead: HashSet<InstanceId> = inner.instances.keys().copied().filter(|id| *id != me.id).collect();
        let mut report = RescueReport::default();
        inner.rescue_owned_by(&dead, &mut report);
        inner.instances.insert(me.id, Registered { name: me.name.clone(), beat: Instant::now() });
        drop(inner);
        self.wake(report.requeued.iter().chain(&report.failed).chain(&report.cancelled).copied());
        if !report.requeued.is_empty() {
            self.hub.job_queued();
        }
        Ok(report)
    }

    async fn heartbeat(&self, me: InstanceId) -> Result<Beat, StoreError> {
        Ok(match self.lock().instances.get_mut(&me) {
            Some(r) => {
                r.beat = Instant::now();
                Beat::Alive
            }
            None => Beat::Forgotten,
        })
    }

    async fn deregister(&self, me: InstanceId) -> Result<(), StoreError> {
        let mut inner = self.lock();
        let mut report = RescueReport::default();
        inner.rescue_owned_by(&HashSet::from([me]), &mut report);
        drop(inner);
        self.wake(report.requeued.iter().chain(&report.failed).chain(&report.cancelled).copied());
        Ok(())
    }

    async fn rescue(&self, lease: Duration) -> Result<RescueReport, StoreError> {
        let mut inner = self.lock();
        let now = Instant::now();
        let mut dead: HashSet<InstanceId> =
            inner.instances.iter().filter(|(_, r)| now.duration_since(r.beat) > lease).map(|(id, _)| *id).collect();
        // A running job whose owner is not registered at all has lost it too.
        for entry in inner.jobs.values() {
            if let Some(owner) = entry.owner
                && entry.record.status == JobStatus::Running
                && !inner.instances.contains_key(&owner)
            {
                dead.insert(owner);
            }
        }
        let mut report = RescueReport::default();
        if !dead.is_empty() {
            inner.rescue_owned_by(&dead, &mut report);
        }
        drop(inner);
        self.wake(report.requeued.iter().chain(&report.failed).chain(&report.cancelled).copied());
        if !report.requeued.is_empty() {
            self.hub.job_queued();
        }
        Ok(report)
    }

    async fn claim(&self, me: InstanceId, kinds: &[&str]) -> Result<Option<Claimed>, StoreError> {
        let mut inner = self.lock();
        let mut running: HashMap<&str, u64> = HashMap::new();
        // The oldest eligible job of each tenant (the map iterates in id order, oldest first).
        let mut oldest: HashMap<&str, (JobId, u64)> = HashMap::new();
        for (id, e) in &inner.jobs {
            match e.record.status {
                JobStatus::Running => *running.entry(&e.record.tenant).or_default() += 1,
                JobStatus::Queued if kinds.contains(&e.record.kind.as_str()) => {
                    oldest.entry(&e.record.tenant).or_insert((*id, e.max_running));
                }
                _ => {}
            }
        }
        let pick = oldest
            .iter()
            .filter(|(tenant, (_, cap))| running.get(*tenant).copied().unwrap_or(0) < *cap)
            .min_by_key(|(tenant, (id, _))| (inner.turns.get(**tenant).copied(), *id))
            .map(|(_, (id, _))| *id);
        let Some(id) = pick else { return Ok(None) };
        let now = now_micros();
        let entry = inner.entry(id)?;
        let tenant = entry.record.tenant.clone();
        entry.record.status = JobStatus::Running;
        entry.record.attempt += 1;
        entry.record.started_at.get_or_insert(now);
        entry.owner = Some(me);
        entry.claimed_at = Some(now);
        let claimed = Claimed {
            lease: Lease { job: id, attempt: entry.record.attempt, owner: me },
            record: entry.record.clone(),
            payload: entry.payload.clone(),
        };
        inner.turns.insert(tenant, now);
        drop(inner);
        self.wake([id]);
        Ok(Some(claimed))
    }

    async fn cancel_requests(&self, me: InstanceId) -> Result<Vec<JobId>, StoreError> {
        let inner = self.lock();
        Ok(inner
            .jobs
            .iter()
            .filter(|(_, e)| e.owner == Some(me) && e.record.status == JobStatus::Running && e.record.cancel_requested)
            .map(|(id, _)| *id)
            .collect())
    }

    async fn owned(&self, me: InstanceId) -> Result<Vec<Lease>, StoreError> {
        let inner = self.lock();
        Ok(inner
            .jobs
            .iter()
            .filter(|(_, e)| e.owner == Some(me) && e.record.status == JobStatus::Running)
            .map(|(id, e)| Lease { job: *id, attempt: e.record.attempt, owner: me })
            .collect())
    }

    async fn ping(&self) -> Result<(), StoreError> {
        Ok(())
    }

    async fn write(
        &self,
        lease: &Lease,
        chunks: &[StoredChunk],
        progress: Option<ProgressUpdate>,
    ) -> Result<(), StoreError> {
        let mut inner = self.lock();
        let entry = inner.leased(lease)?;
        for chunk in chunks {
            if chunk.index != entry.chunks.len() as u64 {
                return Err(StoreError::Corrupt(format!(
                    "chunk {} of job {} written out of order (next is {})",
                    chunk.index,
                    lease.job,
                    entry.chunks.len()
                )));
            }
            entry.bytes += chunk.bytes();
            entry.chunks.push(Arc::new(chunk.clone()));
        }
        if let Some(p) = progress
            && p.fraction > entry.record.progress
        {
            entry.record.progress = p.fraction;
            entry.record.eta_s = p.eta_s;
        }
        drop(inner);
        self.wake([lease.job]);
        Ok(())
    }

    async fn finish(&self, lease: &Lease, finish: Finish) -> Result<JobRecord, StoreError> {
        let mut inner = self.lock();
        let entry = inner.leased(lease)?;
        let r = &mut entry.record;
        r.status = finish.status;
        r.finished_at = Some(now_micros());
        r.eta_s = None;
        r.solver = finish.solver;
        if finish.status == JobStatus::Succeeded {
            r.progress = 1.0;
        }
        r.summary = finish.summary;
        r.error = finish.error;
        entry.end = Some(finish.end);
        entry.owner = None;
        let record = entry.record.clone();
        drop(inner);
        self.wake([lease.job]);
        Ok(record)
    }

    async fn release(&self, lease: &Lease, why: AttemptEnd) -> Result<(), StoreError> {
        let mut inner = self.lock();
        inner.leased(lease)?;
        let next = inner.end_attempt(lease.job, why);
        drop(inner);
        self.wake([lease.job]);
        if next == Some(Next::Requeued) {
            self.hub.job_queued();
        }
        Ok(())
    }

    async fn expire(&self, retention: &Retention) -> Result<u64, StoreError> {
        let mut inner = self.lock();
        let now = Utc::now();
        let mut finished: Vec<(DateTime<Utc>, JobId, u64)> = inner
            .jobs
            .iter()
            .filter(|(_, e)| e.record.status.is_terminal() && e.record.campaign.is_none())
            .map(|(id, e)| (e.record.finished_at.unwrap_or(e.record.created_at), *id, e.bytes))
            .collect();
        finished.sort();
        // Campaign records go with their campaign: retention neither counts nor deletes them.
        let standalone = || inner.jobs.values().filter(|e| e.record.campaign.is_none());
        let mut jobs = standalone().count() as u64;
        let mut bytes: u64 = standalone().map(|e| e.bytes).sum();
        let mut doomed = Vec::new();
        for (finished_at, id, job_bytes) in finished {
            let too_old = retention
                .max_age
                .is_some_and(|age| now.signed_duration_since(finished_at).to_std().is_ok_and(|elapsed| elapsed > age));
            if !(too_old || jobs > retention.max_jobs || bytes > retention.max_bytes) {
                break;
            }
            doomed.push(id);
            jobs -= 1;
            bytes -= job_bytes;
        }
        for id in &doomed {
            inner.drop_job(*id);
        }
        drop(inner);
        self.wake(doomed.iter().copied());
        Ok(doomed.len() as u64)
    }

    async fn deleted_tenant(&self, id: JobId) -> Result<Option<String>, StoreError> {
        Ok(self.lock().tombstones.get(&id).cloned())
    }

    async fn create_key(&self, key: &KeyRecord) -> Result<(), StoreError> {
        let mut inner = self.lock();
        if inner.api_keys.values().any(|k| k.id == key.id) {
            return Err(StoreError::Corrupt(format!("key id {} exists", key.id)));
        }
        inner.api_keys.insert((key.created_at, key.id.clone()), key.clone());
        Ok(())
    }

    async fn key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        Ok(self.lock().api_keys.values().find(|k| k.id == id).cloned())
    }

    async fn keys(&self) -> Result<Vec<KeyRecord>, StoreError> {
        Ok(self.lock().api_keys.values().cloned().collect())
    }

    async fn revoke_key(&self, id: &str) -> Result<Option<KeyRecord>, StoreError> {
        let mut inner = self.lock();
        let Some(key) = inner.api_keys.values_mut().find(|k| k.id == id) else { return Ok(None) };
        key.revoked_at.get_or_insert_with(now_micros);
        Ok(Some(key.clone()))
    }

    async fn insert_campaign(&self, campaign: &CampaignRecord, records: Vec<NewJobRow>) -> Result<(), StoreError> {
        let mut inner = self.lock();
        let taken = |id: &Uuid| inner.jobs.contains_key(id) || inner.tombstones.contains_key(id);
        if inner.campaigns.contains_key(&campaign.id) || taken(&campaign.id) {
            return Err(StoreError::Duplicate(campaign.id));
        }
        if let Some(row) = records.iter().find(|row| taken(&row.record.id)) {
            return Err(StoreError::Duplicate(row.record.id));
        }
        inner.campaigns.insert(campaign.id, campaign.clone());
        for row in records {
            inner.jobs.insert(row.record.id, Entry::queued(row));
        }
        drop(inner);
        self.hub.job_queued();
        Ok(())
    }

    async fn campaign(&self, id: CampaignId) -> Result<(CampaignRecord, CampaignTally), StoreError> {
        let inner = self.lock();
        let campaign = inner.campaign(id)?.clone();
        Ok((campaign, inner.tally(id)))
    }

    async fn list_campaigns(&self, query: &CampaignQuery) -> Result<CampaignPage, StoreError> {
        let inner = self.lock();
        let upper = match query.cursor {
            Some(c) => std::ops::Bound::Excluded(c),
            None => std::ops::Bound::Unbounded,
        };
        let mut matching = inner
            .campaigns
            .range((std::ops::Bound::Unbounded, upper))
            .rev()
            .map(|(_, c)| c)
            .filter(|c| query.tenant.as_ref().is_none_or(|t| c.tenant == *t));
        let campaigns: Vec<(CampaignRecord, CampaignTally)> =
            matching.by_ref().take(query.limit).map(|c| (c.clone(), inner.tally(c.id))).collect();
        let more = matching.next().is_some();
        let next_cursor = if more { campaigns.last().map(|(c, _)| c.id) } else { None };
        Ok(CampaignPage { campaigns, next_cursor })
    }

    async fn campaign_records(&self, id: CampaignId, from: u32, limit: u32) -> Result<Vec<JobRecord>, StoreError> {
        let inner = self.lock();
        inner.campaign(id)?;
        Ok(inner
            .campaign_records(id)
            .into_iter()
            .filter(|e| e.record.campaign.as_ref().is_some_and(|c| c.index >= from))
            .take(limit as usize)
            .map(|e| e.record.clone())
            .collect())
    }

    async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        let mut inner = self.lock();
        let tenant = inner.campaign(id)?.tenant.clone();
        let ids: Vec<JobId> = inner.campaign_records(id).iter().map(|e| e.record.id).collect();
        let active = ids.iter().any(|job| inner.jobs.get(job).is_some_and(|e| !e.record.status.is_terminal()));
        if !active {
            for job in &ids {
                inner.drop_job(*job);
            }
            inner.campaigns.remove(&id);
            inner.tombstone(id, tenant);
            drop(inner);
            self.wake(ids);
            return Ok(CampaignCancel::Deleted);
        }
        if let Some(campaign) = inner.campaigns.get_mut(&id) {
            campaign.cancel_requested = true;
        }
        let (mut cancelled, mut stopping) = (Vec::new(), Vec::new());
        let now = now_micros();
        for job in &ids {
            let Some(entry) = inner.jobs.get_mut(job) else { continue };
            match entry.record.status {
                JobStatus::Queued => {
                    entry.record.status = JobStatus::Cancelled;
                    entry.record.cancel_requested = true;
                    entry.record.finished_at = Some(now);
                    entry.end = Some(SeriesEnd::Cancelled { samples: 0 });
                    cancelled.push(*job);
                }
                JobStatus::Running if !entry.record.cancel_requested => {
                    entry.record.cancel_requested = true;
                    stopping.push(*job);
                }
                _ => {}
            }
        }
        drop(inner);
        for job in &stopping {
            self.hub.cancel_requested(*job);
        }
        let outcome = CampaignCancel::Stopping { cancelled: cancelled.len() as u64, stopping: stopping.len() as u64 };
        self.wake(cancelled.into_iter().chain(stopping));
        Ok(outcome)
    }
}
