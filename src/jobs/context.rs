//! What a running job sees: where to put its chunks, where to report progress, when to stop.
//!
//! The work runs on a blocking thread and never touches the database itself: chunks and progress go
//! through a bounded channel to the attempt's writer task on the async runtime, which writes them in
//! batches, fenced by the attempt's lease. A full channel blocks the work (backpressure); a fenced
//! write stops it.

use crate::store::{
    JobFailure, JobId, ProgressUpdate, SeriesPlan, SolverTotals, Store, StoreError, StoredChunk, read_channel,
};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot, watch};

/// The work of one job: runs on the blocking pool, returns how it went.
pub type Work = Box<dyn FnOnce(&RunContext) -> Result<RunOutcome, RunError> + Send + 'static>;

/// A job that ran to its end.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunOutcome {
    /// The solver's work: steps and Newton iterations.
    pub solver: SolverTotals,
    /// Per-channel indicators, shown in the job's status.
    pub summary: Option<serde_json::Value>,
}

/// A job that did not run to its end.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// It saw the stop flag and stopped (the flag's [`StopReason`] says who asked).
    #[error("stopped after {steps} steps")]
    Cancelled {
        /// Internal steps taken before the stop (estimated from the simulated time when the run does not count them).
        steps: u64,
    },
    /// It failed; the failure carries the numbers.
    #[error(transparent)]
    Failed(#[from] JobFailure),
}

/// Why a running attempt was asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum StopReason {
    /// Not asked.
    None = 0,
    /// A client cancelled the job: it ends `cancelled`.
    Cancelled = 1,
    /// This instance is shutting down: the job goes back to the queue.
    Shutdown = 2,
    /// This instance could not beat within its lease: another instance rescues the job; write nothing.
    LeaseLost = 3,
    /// A write was fenced: the attempt no longer owns the job; write nothing.
    Fenced = 4,
    /// A write could not reach the store: the attempt stops and its job is given back once the store
    /// answers again.
    StoreUnavailable = 5,
}

/// The flag a run checks between step batches, with the reason of the first stop asked.
#[derive(Debug, Default)]
pub struct StopFlag {
    flag: AtomicBool,
    reason: AtomicU8,
}

impl StopFlag {
    /// Asks the run to stop for `reason`; the first reason asked is kept.
    pub fn stop(&self, reason: StopReason) {
        let _ = self.reason.compare_exchange(StopReason::None as u8, reason as u8, Ordering::AcqRel, Ordering::Acquire);
        self.flag.store(true, Ordering::Release);
    }

    /// Why the run was asked to stop.
    pub fn reason(&self) -> StopReason {
        match self.reason.load(Ordering::Acquire) {
            1 => StopReason::Cancelled,
            2 => StopReason::Shutdown,
            3 => StopReason::LeaseLost,
            4 => StopReason::Fenced,
            5 => StopReason::StoreUnavailable,
            _ => StopReason::None,
        }
    }

    /// The flag itself, for `sim::run`.
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }
}

/// What the work sends its writer.
#[derive(Debug)]
pub(crate) enum WriterMessage {
    /// The next chunk.
    Chunk(StoredChunk),
    /// Answer once everything sent before is written.
    Flush(oneshot::Sender<Result<(), StoreError>>),
}

/// Progress is recorded at most this often (each write wakes every follower).
const PROGRESS_INTERVAL: Duration = Duration::from_millis(200);

struct ProgressState {
    last_sent: Option<Instant>,
    last_fraction: f64,
}

/// The job's handle on the outside world while it runs on a blocking thread.
pub struct RunContext {
    id: JobId,
    plan: SeriesPlan,
    store: Arc<dyn Store>,
    stop: Arc<StopFlag>,
    writer: mpsc::Sender<WriterMessage>,
    progress_tx: watch::Sender<Option<ProgressUpdate>>,
    runtime: tokio::runtime::Handle,
    next_index: AtomicU64,
    samples_emitted: AtomicU64,
    started: Instant,
    progress: Mutex<ProgressState>,
}

impl RunContext {
    /// A context writing through `writer`; returns it with the receiver of its progress.
    pub(crate) fn new(
        id: JobId,
        plan: SeriesPlan,
        store: Arc<dyn Store>,
        stop: Arc<StopFlag>,
        writer: mpsc::Sender<WriterMessage>,
        runtime: tokio::runtime::Handle,
    ) -> (Self, watch::Receiver<Option<ProgressUpdate>>) {
        let (progress_tx, progress_rx) = watch::channel(None);
        let ctx = Self {
            id,
            plan,
            store,
            stop,
            writer,
            progress_tx,
            runtime,
            next_index: AtomicU64::new(0),
            samples_emitted: AtomicU64::new(0),
            started: Instant::now(),
            progress: Mutex::new(ProgressState { last_sent: None, last_fraction: 0.0 }),
        };
        (ctx, progress_rx)
    }

    /// The job's id (for logs).
    pub fn job_id(&self) -> JobId {
        self.id
    }

    /// The flag the run must check between step batches; set by DELETE, shutdown or a lost lease.
    pub fn cancel_flag(&self) -> &AtomicBool {
        self.stop.flag()
    }

    /// True once a stop was asked for.
    pub fn is_cancelled(&self) -> bool {
        self.cancel_flag().load(Ordering::Relaxed)
    }

    /// Samples per channel emitted so far.
    pub fn samples_emitted(&self) -> u64 {
        self.samples_emitted.load(Ordering::Relaxed)
    }

    /// Hands the next chunk to the writer: one vector per planned channel, all of one length. Blocks while
    /// the writer is behind; fails when the attempt was stopped (its writes are no longer wanted).
    pub fn emit(&self, samples: Vec<Vec<f32>>) -> Result<(), RunError> {
        let len = samples.first().map_or(0, Vec::len);
        if samples.len() != self.plan.channels.len() || samples.iter().any(|c| c.len() != len) {
            tracing::error!(
                job = %self.id,
                channels = samples.len(),
                planned = self.plan.channels.len(),
                "a chunk does not match the job's plan"
            );
            return Err(RunError::Failed(JobFailure::Internal));
        }
        let start_sample = self.samples_emitted.fetch_add(len as u64, Ordering::Relaxed);
        let index = self.next_index.fetch_add(1, Ordering::Relaxed);
        let chunk = StoredChunk { index, start_sample, samples };
        if self.writer.blocking_send(WriterMessage::Chunk(chunk)).is_err() {
            // The writer stopped: a fenced write or a stop set the flag, and the worker decides by its reason.
            return Err(RunError::Cancelled { steps: 0 });
        }
        Ok(())
    }

    /// One channel of everything emitted so far, widened to f64 (for indicators once the run is over).
    pub fn read_channel(&self, channel: usize) -> Result<Vec<f64>, RunError> {
        if channel >= self.plan.channels.len() {
            tracing::error!(job = %self.id, channel, "read of a channel the job does not have");
            return Err(RunError::Failed(JobFailure::Internal));
        }
        let (done_tx, done_rx) = oneshot::channel();
        if self.writer.blocking_send(WriterMessage::Flush(done_tx)).is_err() {
            return Err(RunError::Cancelled { steps: 0 });
        }
        match done_rx.blocking_recv() {
            Ok(Ok(())) => {}
            _ => return Err(RunError::Cancelled { steps: 0 }),
        }
        // The plan was checked against the store's byte budget before the job was accepted.
        let samples = usize::try_from(self.samples_emitted()).unwrap_or(0);
        self.runtime.block_on(read_channel(&*self.store, self.id, channel, samples)).map_err(|e| {
            tracing::error!(job = %self.id, error = %e, "the job's signal cannot be read back");
            RunError::Failed(JobFailure::Internal)
        })
    }

    /// Records the simulated fraction (0..1) and the ETA it implies; handed to the writer at a bounded rate.
    pub fn report_progress(&self, fraction: f64) {
        if !fraction.is_finite() {
            return;
        }
        let fraction = fraction.clamp(0.0, 1.0);
        let now = Instant::now();
        {
            let mut state = self.progress.lock().unwrap_or_else(|e| e.into_inner());
            let due = state.last_sent.is_none_or(|t| now.duration_since(t) >= PROGRESS_INTERVAL);
            if !due || fraction <= state.last_fraction {
                return;
            }
            state.last_sent = Some(now);
            state.last_fraction = fraction;
        }
        let elapsed = now.duration_since(self.started).as_secs_f64();
        let eta_s = (fraction > 0.0).then(|| elapsed * (1.0 - fraction) / fraction);
        self.progress_tx.send_replace(Some(ProgressUpdate { fraction, eta_s }));
    }
}
