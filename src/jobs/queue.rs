//! Admission: a job is checked (draining, byte budget), committed to the store (idempotency key, shared
//! queue capacity) and only then acknowledged; workers anywhere pick it up from the store.

use super::job::Job;
use crate::store::{
    Admit, CampaignCancel, CampaignId, CampaignLink, CampaignRecord, CancelOutcome, IdempotencyTag, Inserted, JobId,
    JobPayload, JobRecord, NewJobRow, SeriesPlan, Store, StoreError,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A job to submit: its typed data and what the status endpoint shows of it.
#[derive(Debug, Clone)]
pub struct NewJob<J> {
    /// What the worker needs.
    pub data: J,
    /// The normalized request, as shown.
    pub request: serde_json::Value,
    /// The bearing's characteristic frequencies.
    pub fault_frequencies: serde_json::Value,
    /// What it will stream.
    pub plan: SeriesPlan,
    /// What the run will do (the simulation's plan), for the status.
    pub run: serde_json::Value,
    /// The client's idempotency key and body hash.
    pub idempotency: Option<IdempotencyTag>,
    /// The tenant it belongs to.
    pub tenant: String,
    /// The tenant's quotas, as the submitting key has them.
    pub quota: TenantQuota,
    /// The campaign it is a record of.
    pub campaign: Option<CampaignLink>,
}

/// A tenant's job quotas (from `[auth.quotas]`, with the submitting key's overrides).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TenantQuota {
    /// Jobs of the tenant waiting at most.
    pub max_queued: u64,
    /// Jobs of the tenant running at once at most (over every replica).
    pub max_running: u64,
}

impl TenantQuota {
    /// No per-tenant bound beyond the shared queue (internal submitters such as the benches).
    pub const UNBOUNDED: Self = Self { max_queued: u64::MAX, max_running: 1_000_000 };
}

/// A job accepted by `submit`.
#[derive(Debug, Clone, PartialEq)]
pub enum Submitted {
    /// A new job, committed and queued.
    Created(JobRecord),
    /// The job an earlier request with the same idempotency key and body created.
    Existing(JobRecord),
}

/// Why a job was not accepted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SubmitError {
    /// The shared queue holds `capacity` jobs already.
    #[error("the queue is full ({capacity} jobs waiting); retry in {retry_after_s} s")]
    QueueFull {
        /// The configured capacity.
        capacity: usize,
        /// Seconds to suggest in Retry-After.
        retry_after_s: u64,
    },
    /// The tenant has `limit` jobs waiting already (its quota).
    #[error("tenant {tenant:?} has {limit} jobs waiting, its quota; retry in {retry_after_s} s")]
    TenantQuotaFull {
        /// The tenant.
        tenant: String,
        /// The quota (`auth.quotas.max_queued_jobs` or the key's override).
        limit: u64,
        /// Seconds to suggest in Retry-After.
        retry_after_s: u64,
    },
    /// The service is shutting down.
    #[error("the service is shutting down and accepts no new jobs")]
    Draining,
    /// The key was used before with a different body.
    #[error("Idempotency-Key {key:?} was already used with a different request body")]
    IdempotencyConflict {
        /// The key.
        key: String,
    },
    /// The signal would not fit in the store's byte budget.
    #[error("the signal would take {bytes} bytes, over the store's budget of {limit} bytes")]
    OverBudget {
        /// Bytes the job needs.
        bytes: u64,
        /// The budget.
        limit: u64,
    },
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// The admission settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admission {
    /// Jobs the shared queue may hold.
    pub queue_capacity: usize,
    /// Retry-After seconds when it is full.
    pub retry_after_s: u64,
    /// The store's byte budget: a job whose whole signal exceeds it is refused.
    pub max_bytes: u64,
    /// Lost attempts after which a job fails.
    pub max_attempts: u32,
}

/// The job queue: submit and cancel. Cheap to clone.
#[derive(Clone)]
pub struct JobQueue {
    store: Arc<dyn Store>,
    admission: Admission,
    draining: Arc<AtomicBool>,
}

impl JobQueue {
    /// A queue on `store`; `draining` is shared with the runner (shutdown turns it on).
    pub fn new(store: Arc<dyn Store>, admission: Admission, draining: Arc<AtomicBool>) -> Self {
        Self { store, admission, draining }
    }

    /// The store the queue writes to.
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// The configured queue capacity.
    pub fn capacity(&self) -> usize {
        self.admission.queue_capacity
    }

    /// True once shutdown began: new jobs are refused.
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    /// Refuses new jobs from now on (readiness turns 503).
    pub fn start_draining(&self) {
        self.draining.store(true, Ordering::Release);
    }

    /// Commits a job (or finds the one its idempotency key made); returns once its row is committed.
    pub async fn submit<J: Job>(&self, job: NewJob<J>) -> Result<Submitted, SubmitError> {
        let a = &self.admission;
        if self.is_draining() {
            return Err(SubmitError::Draining);
        }
        let bytes = job.plan.total_bytes();
        if bytes > a.max_bytes {
            return Err(SubmitError::OverBudget { bytes, limit: a.max_bytes });
        }
        let mut record = JobRecord::queued(J::KIND, job.plan);
        record.tenant = job.tenant.clone();
        record.campaign = job.campaign;
        record.request = job.request;
        record.fault_frequencies = job.fault_frequencies;
        record.run = job.run;
        record.idempotency = job.idempotency.clone();
        let row = NewJobRow {
            record: record.clone(),
            payload: JobPayload::encode(&job.data)?,
            max_attempts: a.max_attempts,
            max_running: job.quota.max_running,
        };
        let admit = Admit { queue_capacity: a.queue_capacity as u64, tenant_max_queued: job.quota.max_queued };
        match self.store.insert(row, admit).await? {
            Inserted::New => {
                tracing::info!(job = %record.id, kind = J::KIND, samples = record.plan.total_samples, "job queued");
                Ok(Submitted::Created(record))
            }
            Inserted::Existing(existing) => Self::match_idempotent(*existing, job.idempotency.as_ref()),
            Inserted::QueueFull { .. } => {
                Err(SubmitError::QueueFull { capacity: a.queue_capacity, retry_after_s: a.retry_after_s })
            }
            Inserted::TenantQuotaFull { .. } => Err(SubmitError::TenantQuotaFull {
                tenant: job.tenant,
                limit: job.quota.max_queued,
                retry_after_s: a.retry_after_s,
            }),
        }
    }

    /// Commits a campaign and all its records' jobs in one transaction (record `i` of `jobs` gets
    /// index `i`); returns once they are committed. The whole campaign's signal must fit the store's
    /// byte budget; the records pass the shared queue's capacity (the campaign's limits bound them).
    pub async fn submit_campaign<J: Job>(
        &self,
        campaign: &CampaignRecord,
        jobs: Vec<NewJob<J>>,
    ) -> Result<Vec<JobId>, SubmitError> {
        let a = &self.admission;
        if self.is_draining() {
            return Err(SubmitError::Draining);
        }
        let bytes = jobs.iter().fold(0u64, |n, j| n.saturating_add(j.plan.total_bytes()));
        if bytes > a.max_bytes {
            return Err(SubmitError::OverBudget { bytes, limit: a.max_bytes });
        }
        let mut rows = Vec::with_capacity(jobs.len());
        for (index, job) in jobs.into_iter().enumerate() {
            let mut record = JobRecord::queued(J::KIND, job.plan);
            record.tenant = campaign.tenant.clone();
            record.campaign = Some(CampaignLink { id: campaign.id, index: index as u32 });
            record.request = job.request;
            record.fault_frequencies = job.fault_frequencies;
            record.run = job.run;
            rows.push(NewJobRow {
                record,
                payload: JobPayload::encode(&job.data)?,
                max_attempts: a.max_attempts,
                max_running: job.quota.max_running,
            });
        }
        let ids: Vec<JobId> = rows.iter().map(|r| r.record.id).collect();
        self.store.insert_campaign(campaign, rows).await?;
        tracing::info!(campaign = %campaign.id, kind = %campaign.kind, records = ids.len(), "campaign queued");
        Ok(ids)
    }

    /// Cancels a campaign's unfinished records, or deletes a finished campaign with its records.
    pub async fn cancel_campaign(&self, id: CampaignId) -> Result<CampaignCancel, StoreError> {
        let outcome = self.store.cancel_campaign(id).await?;
        match &outcome {
            CampaignCancel::Stopping { cancelled, stopping } => {
                tracing::info!(campaign = %id, cancelled, stopping, "campaign cancellation requested")
            }
            CampaignCancel::Deleted => tracing::info!(campaign = %id, "campaign deleted"),
        }
        Ok(outcome)
    }

    fn match_idempotent(existing: JobRecord, tag: Option<&IdempotencyTag>) -> Result<Submitted, SubmitError> {
        match (existing.idempotency.as_ref(), tag) {
            (Some(held), Some(asked)) if held.body_sha256 == asked.body_sha256 => Ok(Submitted::Existing(existing)),
            (_, Some(asked)) => Err(SubmitError::IdempotencyConflict { key: asked.key.clone() }),
            (_, None) => Ok(Submitted::Existing(existing)),
        }
    }

    /// Cancels a queued job, stops a running one (on whichever replica runs it), or deletes a finished one.
    pub async fn cancel(&self, id: JobId) -> Result<CancelOutcome, StoreError> {
        let outcome = self.store.cancel(id).await?;
        match &outcome {
            CancelOutcome::Cancelled(_) => tracing::info!(job = %id, "queued job cancelled"),
            CancelOutcome::Stopping(_) => tracing::info!(job = %id, "cancellation requested"),
            CancelOutcome::Deleted => tracing::info!(job = %id, "job deleted"),
        }
        Ok(outcome)
    }
}
