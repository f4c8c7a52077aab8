//! Campaigns as the store keeps them: one row for the campaign (its tenant, kind, record count and
//! the campaign's own document, typed above the store) and its records as ordinary jobs linked to
//! it by [`super::CampaignLink`]. A campaign and all its records are inserted in one transaction, so a
//! campaign is either wholly queued or not at all, and its records survive restarts like any job.
//!
//! Campaign records are outside the shared queue's capacity and the tenant's queued quota (the
//! campaign limits bound them when the campaign is admitted) and outside retention: they go when
//! their campaign is deleted.

use super::{JobRecord, JobStatus};
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

/// A campaign's id (a v7 UUID, like job ids; the two never collide).
pub type CampaignId = Uuid;

/// A campaign as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignRecord {
    /// The id.
    pub id: CampaignId,
    /// The tenant it belongs to (its records belong to the same).
    pub tenant: String,
    /// `sweep` or `life`.
    pub kind: String,
    /// When it was accepted.
    pub created_at: DateTime<Utc>,
    /// How many records it has.
    pub records: u32,
    /// A DELETE asked its unfinished records to stop.
    pub cancel_requested: bool,
    /// The campaign's document (its normalized request and what each record stands for), typed by
    /// the campaign module and JSON only here.
    pub document: serde_json::Value,
}

/// How a campaign's records stand, counted by the store in one query.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CampaignTally {
    /// Records waiting.
    pub queued: u64,
    /// Records being simulated.
    pub running: u64,
    /// Records finished whole.
    pub succeeded: u64,
    /// Records stopped by an error.
    pub failed: u64,
    /// Records cancelled.
    pub cancelled: u64,
    /// The sum of every record's progress (0..1 each).
    pub progress_sum: f64,
    /// When its first record started.
    pub first_started_at: Option<DateTime<Utc>>,
    /// When its last record finished (meaningful once none is active).
    pub last_finished_at: Option<DateTime<Utc>>,
}

impl CampaignTally {
    /// Adds one record.
    pub fn add(&mut self, record: &JobRecord) {
        self.add_group(record.status, 1, record.progress, record.started_at, record.finished_at);
    }

    /// Adds `count` records of `status` whose progress sums to `progress_sum` (a finished record
    /// counts as done, whatever its progress), started at the earliest at `first_started_at` and
    /// finished at the latest at `last_finished_at`: one status group as a store counts it.
    pub fn add_group(
        &mut self,
        status: JobStatus,
        count: u64,
        progress_sum: f64,
        first_started_at: Option<DateTime<Utc>>,
        last_finished_at: Option<DateTime<Utc>>,
    ) {
        match status {
            JobStatus::Queued => self.queued += count,
            JobStatus::Running => self.running += count,
            JobStatus::Succeeded => self.succeeded += count,
            JobStatus::Failed => self.failed += count,
            JobStatus::Cancelled => self.cancelled += count,
        }
        self.progress_sum += if status.is_terminal() { count as f64 } else { progress_sum };
        self.first_started_at = match (self.first_started_at, first_started_at) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self.last_finished_at = self.last_finished_at.max(last_finished_at);
    }

    /// Records that can still change.
    pub fn active(&self) -> u64 {
        self.queued + self.running
    }

    /// Records counted.
    pub fn total(&self) -> u64 {
        self.queued + self.running + self.succeeded + self.failed + self.cancelled
    }
}

/// One page of a newest-first campaign listing.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignPage {
    /// The campaigns, newest first, with their tallies.
    pub campaigns: Vec<(CampaignRecord, CampaignTally)>,
    /// The cursor for the next page, when there is one.
    pub next_cursor: Option<CampaignId>,
}

/// A campaign listing request: at most `limit` campaigns strictly older than `cursor`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CampaignQuery {
    /// Page size.
    pub limit: usize,
    /// Start after this id (exclusive).
    pub cursor: Option<CampaignId>,
    /// Only this tenant's campaigns (`None`: every tenant's, for admins).
    pub tenant: Option<String>,
}

/// What cancelling a campaign did.
#[derive(Debug, Clone, PartialEq)]
pub enum CampaignCancel {
    /// Its queued records are cancelled and its running ones asked to stop.
    Stopping {
        /// Queued records now cancelled.
        cancelled: u64,
        /// Running records asked to stop (they do within about a second).
        stopping: u64,
    },
    /// Every record had finished: the campaign and its records are deleted.
    Deleted,
}
