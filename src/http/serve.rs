//! Serving with one graceful-shutdown future, the Kubernetes way: on the signal the service turns
//! unready and refuses new jobs (503) but keeps serving reads and open streams while the jobs drain
//! within the grace period; what still runs at the deadline is stopped and given back to the queue
//! (another replica, or this one's next life, runs it); only then does the HTTP server stop.

use super::state::AppState;
use crate::jobs::DrainReport;
use std::future::{Future, IntoFuture};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::oneshot;

/// How long open responses may take to finish once every job has ended.
const STREAMS_GRACE: Duration = Duration::from_secs(10);

/// Why serving stopped abnormally.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The listener failed.
    #[error("server I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The server task panicked or was aborted.
    #[error("the server task ended abnormally: {0}")]
    Task(String),
    /// The server stopped before shutdown was asked for.
    #[error("the server stopped before the shutdown signal")]
    StoppedEarly,
}

/// Serves `state` on `listener` until `shutdown` resolves, then drains; returns how the drain went.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<DrainReport, ServeError> {
    let queue = state.queue().clone();
    let runner = state.runner().clone();
    let streams = state.clone();
    let grace = Duration::from_secs_f64(state.config().server.shutdown_grace_s);
    let (report_tx, report_rx) = oneshot::channel::<DrainReport>();
    // The one graceful-shutdown future: it resolves, and so closes the listener, only after the drain.
    let drained = async move {
        shutdown.await;
        queue.start_draining();
        tracing::info!(grace_s = grace.as_secs_f64(), running = runner.running_jobs(), "shutting down: draining jobs");
        let report = runner.drain(grace).await;
        tracing::info!(released = report.released, clean = report.clean, "jobs drained; stopping the server");
        streams.close_streams();
        let _ = report_tx.send(report);
    };
    let server = axum::serve(listener, super::app(state)).with_graceful_shutdown(drained).into_future();
    let mut server = tokio::spawn(server);
    let report = tokio::select! {
        biased;
        report = report_rx => report.map_err(|_| ServeError::StoppedEarly)?,
        ended = &mut server => {
            ended.map_err(|e| ServeError::Task(e.to_string()))??;
            return Err(ServeError::StoppedEarly);
        }
    };
    match tokio::time::timeout(STREAMS_GRACE, server).await {
        Ok(Ok(result)) => result?,
        Ok(Err(join)) => tracing::error!(error = %join, "the server task failed"),
        Err(_) => tracing::warn!("open connections did not close in time; exiting anyway"),
    }
    tracing::info!("shutdown complete");
    Ok(report)
}
