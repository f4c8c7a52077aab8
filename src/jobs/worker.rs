//! One attempt of one job: the work on the blocking pool, its writer on the async runtime, and the end
//! written under the attempt's lease (or nothing written, when the lease no longer holds).

use super::context::{RunContext, RunError, RunOutcome, StopFlag, StopReason, Work, WriterMessage};
use crate::store::{
    AttemptEnd, Finish, JobFailure, JobStatus, Lease, ProgressUpdate, SeriesEnd, SeriesPlan, SolverTotals, Store,
    StoreError, StoredChunk,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Chunks the work may run ahead of the database.
const WRITE_QUEUE: usize = 16;
/// Chunks written in one transaction at most.
const WRITE_BATCH: usize = 32;

/// This instance's lease as the instance itself judges it: valid until the lease's length after the
/// last heartbeat the store acknowledged, counted from when that beat was *sent* (the store stamps it
/// later, so the store never thinks the lease holds longer than the instance does). An attempt writes
/// nothing once it has lapsed, even if the store answers again before anyone rescued the job.
#[derive(Debug)]
pub(crate) struct LeaseClock {
    origin: Instant,
    lease: Duration,
    valid_until_us: AtomicU64,
}

impl LeaseClock {
    /// A clock whose lease runs from now (the registration just beat).
    pub fn new(lease: Duration) -> Self {
        let clock = Self { origin: Instant::now(), lease, valid_until_us: AtomicU64::new(0) };
        clock.renew(clock.origin);
        clock
    }

    fn micros(&self, at: Instant) -> u64 {
        u64::try_from(at.saturating_duration_since(self.origin).as_micros()).unwrap_or(u64::MAX)
    }

    /// A beat sent at `sent` was acknowledged.
    pub fn renew(&self, sent: Instant) {
        self.valid_until_us.fetch_max(self.micros(sent + self.lease), Ordering::AcqRel);
    }

    /// The instance gave its lease up (it was declared dead, or found itself silent past it).
    pub fn lapse(&self) {
        self.valid_until_us.store(0, Ordering::Release);
    }

    /// True while the lease holds.
    pub fn holds(&self) -> bool {
        self.micros(Instant::now()) < self.valid_until_us.load(Ordering::Acquire)
    }
}

/// The end an attempt owes the store when the store did not answer: settled by the runner, with
/// backoff, once it answers again.
#[derive(Debug, Clone)]
pub(crate) enum OwedEnd {
    /// The attempt ran to its end (every chunk stored); only its end is to record.
    Finish(Box<Finish>),
    /// The attempt stopped unfinished: its job goes back to the queue, naming why.
    GiveBack(AttemptEnd),
}

/// An end owed under `lease`.
#[derive(Debug, Clone)]
pub(crate) struct PendingEnd {
    /// The attempt's lease (the store refuses the end when it no longer holds).
    pub lease: Lease,
    /// What is owed.
    pub end: OwedEnd,
    /// How long the attempt ran (s), for the job duration metric once a finish is recorded.
    pub ran_s: f64,
}

/// How an attempt ended, as the runner counts it.
#[derive(Debug, Clone)]
pub(crate) enum AttemptOutcome {
    /// The job ended with this status.
    Finished(JobStatus),
    /// The job went back to the queue (shutdown).
    Released,
    /// The attempt was fenced out: another attempt, a rescue or a client owns the job now.
    Abandoned,
    /// The store did not answer: the attempt's end is owed (never forgotten: the runner settles it).
    Owed(PendingEnd),
}

/// Writes an attempt's chunks and progress in batches until the work hangs up; stops the work on a
/// fenced or failed write, or once this instance's lease lapsed. Returns the error that stopped it.
pub(crate) async fn write_loop(
    store: Arc<dyn Store>,
    lease: Lease,
    clock: Arc<LeaseClock>,
    mut messages: mpsc::Receiver<WriterMessage>,
    mut progress: watch::Receiver<Option<ProgressUpdate>>,
    stop: Arc<StopFlag>,
) -> Result<(), StoreError> {
    let mut chunks: Vec<StoredChunk> = Vec::new();
    let mut flushes = Vec::new();
    let mut open = true;
    let mut progress_open = true;
    while open {
        let mut progress_changed = false;
        tokio::select! {
            message = messages.recv() => match message {
                Some(WriterMessage::Chunk(chunk)) => chunks.push(chunk),
                Some(WriterMessage::Flush(done)) => flushes.push(done),
                None => open = false,
            },
            changed = progress.changed(), if progress_open => match changed {
                Ok(()) => progress_changed = true,
                Err(_) => progress_open = false,
            },
        }
        // Take what else is waiting, so a database slower than the solver writes bigger batches.
        while chunks.len() < WRITE_BATCH {
            match messages.try_recv() {
                Ok(WriterMessage::Chunk(chunk)) => chunks.push(chunk),
                Ok(WriterMessage::Flush(done)) => flushes.push(done),
                Err(mpsc::error::TryRecvError::Empty) => break,
                Err(mpsc::error::TryRecvError::Disconnected) => {
                    open = false;
                    break;
                }
            }
        }
        let update = if progress_changed || !chunks.is_empty() { *progress.borrow_and_update() } else { None };
        if chunks.is_empty() && update.is_none() && flushes.is_empty() {
            continue;
        }
        let written = if chunks.is_empty() && update.is_none() {
            Ok(())
        } else if !clock.holds() || stop.reason() == StopReason::LeaseLost {
            // Fencing on this side too: past its lease the instance may have been declared dead and
            // the job rescued; whatever the store would say, this attempt writes no more.
            Err(StoreError::Unavailable("this instance's lease lapsed".into()))
        } else {
            store.write(&lease, &chunks, update).await
        };
        chunks.clear();
        for done in flushes.drain(..) {
            let _ = done.send(written.clone());
        }
        if let Err(e) = written {
            if matches!(e, StoreError::Fenced { .. }) {
                stop.stop(StopReason::Fenced);
                tracing::warn!(job = %lease.job, attempt = lease.attempt, "this attempt no longer owns the job: stopping it");
            } else if !clock.holds() || stop.reason() == StopReason::LeaseLost {
                stop.stop(StopReason::LeaseLost);
                tracing::warn!(job = %lease.job, attempt = lease.attempt, "the lease lapsed: stopping this attempt");
            } else {
                // Keep the run's chunks in order by stopping it: the job is given back once the store
                // answers, and its next attempt starts from the beginning.
                stop.stop(StopReason::StoreUnavailable);
                tracing::warn!(job = %lease.job, error = %e, "cannot store the job's chunks: stopping this attempt");
            }
            return Err(e);
        }
    }
    Ok(())
}

/// Runs `work` for the claimed job of `lease` to its end and records that end (or, when the store does
/// not answer, returns it owed). Must run inside tokio; the work runs on the blocking pool.
pub(crate) async fn run_attempt(
    store: Arc<dyn Store>,
    lease: Lease,
    clock: Arc<LeaseClock>,
    plan: SeriesPlan,
    work: Result<Work, JobFailure>,
    stop: Arc<StopFlag>,
) -> (AttemptOutcome, SolverTotals, f64) {
    let began = Instant::now();
    let (tx, rx) = mpsc::channel(WRITE_QUEUE);
    let runtime = tokio::runtime::Handle::current();
    let (ctx, progress) = RunContext::new(lease.job, plan, Arc::clone(&store), Arc::clone(&stop), tx, runtime);
    let writer =
        tokio::spawn(write_loop(Arc::clone(&store), lease, Arc::clone(&clock), rx, progress, Arc::clone(&stop)));
    let span = tracing::Span::current();
    let joined = tokio::task::spawn_blocking(move || {
        let _entered = span.enter();
        let result = match work {
            Ok(work) => work(&ctx),
            Err(failure) => Err(RunError::Failed(failure)),
        };
        (ctx.samples_emitted(), result)
        // `ctx` drops here, hanging up on the writer, which then writes what is left and returns.
    })
    .await;
    let (samples, result) = match joined {
        Ok(done) => done,
        Err(e) => {
            tracing::error!(error = %e, "the job's worker panicked");
            (0, Err(RunError::Failed(JobFailure::Internal)))
        }
    };
    let written = writer.await.unwrap_or_else(|e| Err(StoreError::Unavailable(format!("writer task: {e}"))));
    let elapsed_s = began.elapsed().as_secs_f64();
    let owed =
        |end| (AttemptOutcome::Owed(PendingEnd { lease, end, ran_s: elapsed_s }), SolverTotals::default(), elapsed_s);
    let reason = stop.reason();
    if reason == StopReason::Fenced || matches!(written, Err(StoreError::Fenced { .. })) {
        tracing::warn!(job = %lease.job, attempt = lease.attempt, "attempt fenced out; the job is another's now");
        return (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s);
    }
    if reason == StopReason::LeaseLost || !clock.holds() {
        return owed(OwedEnd::GiveBack(AttemptEnd::LeaseLost));
    }
    if reason == StopReason::StoreUnavailable || written.is_err() {
        return owed(OwedEnd::GiveBack(AttemptEnd::StoreUnavailable));
    }
    if reason == StopReason::Shutdown && result.is_err() {
        return match store.release(&lease, AttemptEnd::ReleasedAtShutdown).await {
            Ok(()) => {
                tracing::info!(job = %lease.job, samples, "job given back to the queue at shutdown");
                (AttemptOutcome::Released, SolverTotals::default(), elapsed_s)
            }
            Err(StoreError::Fenced { .. }) => (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s),
            Err(_) => owed(OwedEnd::GiveBack(AttemptEnd::ReleasedAtShutdown)),
        };
    }
    let finish = finish_of(samples, &result);
    let solver = finish.solver;
    let status = finish.status;
    match store.finish(&lease, finish.clone()).await {
        Ok(_) => {
            tracing::info!(
                status = status.as_str(),
                samples,
                steps = solver.steps,
                newton_iterations = solver.newton_iterations,
                elapsed_s,
                "job finished"
            );
            (AttemptOutcome::Finished(status), solver, elapsed_s)
        }
        Err(StoreError::Fenced { .. }) => {
            tracing::warn!(job = %lease.job, "the job's end was refused: the attempt no longer owns it");
            (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s)
        }
        Err(e) => {
            tracing::warn!(job = %lease.job, error = %e, "could not record the job's end; it is retried");
            (
                AttemptOutcome::Owed(PendingEnd { lease, end: OwedEnd::Finish(Box::new(finish)), ran_s: elapsed_s }),
                solver,
                elapsed_s,
            )
        }
    }
}

/// The end to record for a run that returned `result` after `samples` samples.
fn finish_of(samples: u64, result: &Result<RunOutcome, RunError>) -> Finish {
    match result {
        Ok(outcome) => Finish {
            status: JobStatus::Succeeded,
            end: SeriesEnd::Complete { samples },
            solver: outcome.solver,
            summary: outcome.summary.clone(),
            error: None,
        },
        Err(RunError::Cancelled { steps }) => Finish {
            status: JobStatus::Cancelled,
            end: SeriesEnd::Cancelled { samples },
            solver: SolverTotals { steps: *steps, ..Default::default() },
            summary: None,
            error: None,
        },
        Err(RunError::Failed(failure)) => Finish {
            status: JobStatus::Failed,
            end: SeriesEnd::Failed { samples, failure: failure.clone() },
            solver: SolverTotals::default(),
            summary: None,
            error: Some(failure.clone()),
        },
    }
}

/// Runs `work` on this thread against a throwaway in-memory store, through the same writer and end as
/// the service: a job's work without the queue (tests, tools). Returns the samples emitted, the result
/// and the chunks stored. Must not be called inside a tokio runtime.
pub fn run_in_place(work: Work, plan: SeriesPlan) -> (u64, Result<RunOutcome, RunError>, Vec<StoredChunk>) {
    let Ok(runtime) = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build() else {
        return (0, Err(RunError::Failed(JobFailure::Internal)), Vec::new());
    };
    runtime.block_on(async move {
        let store: Arc<dyn Store> = Arc::new(crate::store::MemoryStore::new());
        let Ok(lease) = in_place_lease(&store, &plan).await else {
            return (0, Err(RunError::Failed(JobFailure::Internal)), Vec::new());
        };
        let (tx, rx) = mpsc::channel(WRITE_QUEUE);
        let stop = Arc::new(StopFlag::default());
        let (ctx, progress) = RunContext::new(
            lease.job,
            plan,
            Arc::clone(&store),
            Arc::clone(&stop),
            tx,
            tokio::runtime::Handle::current(),
        );
        let clock = Arc::new(LeaseClock::new(Duration::from_secs(3600)));
        let writer = tokio::spawn(write_loop(Arc::clone(&store), lease, clock, rx, progress, stop));
        let (samples, result) = tokio::task::spawn_blocking(move || {
            let result = work(&ctx);
            (ctx.samples_emitted(), result)
        })
        .await
        .unwrap_or((0, Err(RunError::Failed(JobFailure::Internal))));
        let _ = writer.await;
        let mut chunks = Vec::new();
        while let Ok(crate::store::ChunkRead::Chunk(c)) = store.read_chunk(lease.job, chunks.len() as u64).await {
            chunks.push((*c).clone());
        }
        (samples, result, chunks)
    })
}

async fn in_place_lease(store: &Arc<dyn Store>, plan: &SeriesPlan) -> Result<Lease, StoreError> {
    let me = crate::store::Instance { id: uuid::Uuid::now_v7(), name: "in-place".into(), slots: 1 };
    store.register(&me).await?;
    let record = crate::store::JobRecord::queued("in-place", plan.clone());
    let payload = crate::store::JobPayload::encode(&())?;
    let row = crate::store::NewJobRow { record, payload, max_attempts: 1, max_running: 1 };
    store.insert(row, crate::store::Admit { queue_capacity: u64::MAX, tenant_max_queued: u64::MAX }).await?;
    let claimed = store.claim(me.id, &["in-place"]).await?.ok_or(StoreError::Unavailable("no job".into()))?;
    Ok(claimed.lease)
}
