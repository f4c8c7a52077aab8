//! One attempt of one job: the work on the blocking pool, its writer on the async runtime, and the end
//! written under the attempt's lease (or nothing written, when the lease no longer holds).

use super::context::{RunContext, RunError, RunOutcome, StopFlag, StopReason, Work, WriterMessage};
use crate::store::{
    AttemptEnd, Finish, JobFailure, JobStatus, Lease, ProgressUpdate, SeriesEnd, SeriesPlan, SolverTotals, Store,
    StoreError, StoredChunk,
};
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::{mpsc, watch};

/// Chunks the work may run ahead of the database.
const WRITE_QUEUE: usize = 16;
/// Chunks written in one transaction at most.
const WRITE_BATCH: usize = 32;

/// How an attempt ended, as the runner counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum AttemptOutcome {
    /// The job ended with this status.
    Finished(JobStatus),
    /// The job went back to the queue (shutdown).
    Released,
    /// The attempt lost its lease; another instance rescues the job.
    Abandoned,
}

/// Writes an attempt's chunks and progress in batches until the work hangs up; stops the work on a
/// fenced write. Returns the error that stopped it, if any.
pub(crate) async fn write_loop(
    store: Arc<dyn Store>,
    lease: Lease,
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
        let written =
            if chunks.is_empty() && update.is_none() { Ok(()) } else { store.write(&lease, &chunks, update).await };
        chunks.clear();
        for done in flushes.drain(..) {
            let _ = done.send(written.clone());
        }
        if let Err(e) = written {
            if matches!(e, StoreError::Fenced { .. }) {
                stop.stop(StopReason::Fenced);
                tracing::warn!(job = %lease.job, attempt = lease.attempt, "this attempt no longer owns the job: stopping it");
            } else {
                // The database is unreachable: keep the run's chunks in order by stopping it; the lease
                // runs out and another attempt starts from the beginning.
                stop.stop(StopReason::LeaseLost);
                tracing::error!(job = %lease.job, error = %e, "cannot store the job's chunks: stopping this attempt");
            }
            return Err(e);
        }
    }
    Ok(())
}

/// Runs `work` for the claimed job of `lease` to its end and records that end. Must run inside tokio;
/// the work runs on the blocking pool.
pub(crate) async fn run_attempt(
    store: Arc<dyn Store>,
    lease: Lease,
    plan: SeriesPlan,
    work: Result<Work, JobFailure>,
    stop: Arc<StopFlag>,
) -> (AttemptOutcome, SolverTotals, f64) {
    let began = Instant::now();
    let (tx, rx) = mpsc::channel(WRITE_QUEUE);
    let runtime = tokio::runtime::Handle::current();
    let (ctx, progress) = RunContext::new(lease.job, plan, Arc::clone(&store), Arc::clone(&stop), tx, runtime);
    let writer = tokio::spawn(write_loop(Arc::clone(&store), lease, rx, progress, Arc::clone(&stop)));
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
    let reason = stop.reason();
    if matches!(reason, StopReason::Fenced | StopReason::LeaseLost) || written.is_err() {
        tracing::warn!(job = %lease.job, attempt = lease.attempt, ?reason, "attempt abandoned; its job is rescued elsewhere");
        return (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s);
    }
    if reason == StopReason::Shutdown && result.is_err() {
        return match store.release(&lease, AttemptEnd::ReleasedAtShutdown).await {
            Ok(()) => {
                tracing::info!(job = %lease.job, samples, "job given back to the queue at shutdown");
                (AttemptOutcome::Released, SolverTotals::default(), elapsed_s)
            }
            Err(e) => {
                tracing::warn!(job = %lease.job, error = %e, "could not give the job back; it is rescued when its lease expires");
                (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s)
            }
        };
    }
    let finish = finish_of(samples, &result);
    let solver = finish.solver;
    let status = finish.status;
    match store.finish(&lease, finish).await {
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
        Err(e) => {
            tracing::warn!(job = %lease.job, error = %e, "could not record the job's end");
            (AttemptOutcome::Abandoned, SolverTotals::default(), elapsed_s)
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
        let writer = tokio::spawn(write_loop(Arc::clone(&store), lease, rx, progress, stop));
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
