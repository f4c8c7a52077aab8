//! In-process fan-out of store notifications: a job changed, a job was queued, a cancellation was
//! asked for. SQLite and memory stores feed it on each commit; the PostgreSQL store also feeds it from
//! its one LISTEN connection, so a write on another replica wakes this one's followers. Followers never
//! rely on it alone: [`JobWatch::changed`] returns after [`POLL_INTERVAL`] at the latest, so a lost
//! notification delays a stream by at most that.

use super::JobId;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Duration;
use tokio::sync::{broadcast, watch};

/// The longest a follower waits without a notification before it reads the store again.
pub const POLL_INTERVAL: Duration = Duration::from_millis(1000);

/// Cancellation requests kept for slow receivers; a receiver that lags re-reads the store.
const CANCEL_BACKLOG: usize = 256;

/// The notification hub of one process.
#[derive(Debug)]
pub struct Hub {
    jobs: Mutex<HashMap<JobId, watch::Sender<u64>>>,
    queued: watch::Sender<u64>,
    cancels: broadcast::Sender<JobId>,
}

impl Default for Hub {
    fn default() -> Self {
        Self {
            jobs: Mutex::new(HashMap::new()),
            queued: watch::channel(0).0,
            cancels: broadcast::channel(CANCEL_BACKLOG).0,
        }
    }
}

impl Hub {
    /// Wakes the followers of job `id`.
    pub fn job_changed(&self, id: JobId) {
        let mut jobs = self.jobs.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(sender) = jobs.get(&id) {
            if sender.receiver_count() == 0 {
                jobs.remove(&id);
            } else {
                sender.send_modify(|v| *v = v.wrapping_add(1));
            }
        }
    }

    /// A watch on job `id`'s changes.
    pub fn watch(&self, id: JobId) -> JobWatch {
        let mut jobs = self.jobs.lock().unwrap_or_else(|e| e.into_inner());
        // Forget the senders nobody listens to any more, so the map stays as small as the followers.
        if jobs.len() > 64 {
            jobs.retain(|_, s| s.receiver_count() > 0);
        }
        let receiver = jobs.entry(id).or_insert_with(|| watch::channel(0).0).subscribe();
        JobWatch { receiver }
    }

    /// Wakes the workers waiting for a job to claim.
    pub fn job_queued(&self) {
        self.queued.send_modify(|v| *v = v.wrapping_add(1));
    }

    /// A receiver that changes when a job is queued (by this process, or by another replica's NOTIFY).
    pub fn queued(&self) -> watch::Receiver<u64> {
        self.queued.subscribe()
    }

    /// Tells this process's runner that job `id`'s cancellation was asked for.
    pub fn cancel_requested(&self, id: JobId) {
        // No receiver (no runner in this process) is fine: the runner polls too.
        let _ = self.cancels.send(id);
    }

    /// Cancellation requests as they arrive.
    pub fn cancels(&self) -> broadcast::Receiver<JobId> {
        self.cancels.subscribe()
    }

    /// Jobs with a follower now (for tests of the map's bound).
    pub fn followed_jobs(&self) -> usize {
        self.jobs.lock().unwrap_or_else(|e| e.into_inner()).values().filter(|s| s.receiver_count() > 0).count()
    }
}

/// A follower's wake-up: a notification about its job, or the poll interval passing.
#[derive(Debug)]
pub struct JobWatch {
    receiver: watch::Receiver<u64>,
}

impl JobWatch {
    /// Marks what was seen so far as seen.
    pub fn mark_seen(&mut self) {
        self.receiver.mark_unchanged();
    }

    /// Returns after the next notification about the job, or after [`POLL_INTERVAL`]: either way the
    /// caller reads the store again.
    pub async fn changed(&mut self) {
        let _ = tokio::time::timeout(POLL_INTERVAL, self.receiver.changed()).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_watch_wakes_on_its_job_and_at_the_poll_interval_otherwise() {
        let hub = Hub::default();
        let (a, b) = (JobId::now_v7(), JobId::now_v7());
        let mut watch = hub.watch(a);
        watch.mark_seen();
        hub.job_changed(a);
        tokio::time::timeout(Duration::from_millis(100), watch.changed()).await.expect("woken by its job");
        watch.mark_seen();
        hub.job_changed(b);
        let waited = std::time::Instant::now();
        watch.changed().await;
        let waited = waited.elapsed();
        assert!(waited >= POLL_INTERVAL - Duration::from_millis(50), "another job's change woke it: {waited:?}");
        assert_eq!(hub.followed_jobs(), 1);
        drop(watch);
        hub.job_changed(a);
        assert_eq!(hub.followed_jobs(), 0, "a job nobody follows is forgotten");
    }
}
