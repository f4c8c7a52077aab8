//! Jobs: admission into the store's queue, the worker side of an instance (claims, heartbeats,
//! rescue, retention, cancellation), one attempt's run, and the job kinds.
//!
//! The queue knows nothing of physics: a job is typed data ([`Job`]) that the store keeps as JSON,
//! and a worker turns it back into work through the [`Registry`]. `simulation` is the one kind today.

mod context;
mod job;
mod metrics;
mod queue;
mod runner;
pub mod simulation;
mod worker;

pub use context::{RunContext, RunError, RunOutcome, StopFlag, StopReason, Work};
pub use job::{Job, Registry};
pub use metrics::{DURATION_BUCKETS_S, JobMetrics, JobMetricsSnapshot};
pub use queue::{Admission, JobQueue, NewJob, SubmitError, Submitted, TenantQuota};
pub use runner::{DrainReport, Runner, RunnerConfig};
pub use simulation::{SimulationJob, WorkFactory};
pub use worker::run_in_place;

pub use crate::store::CancelOutcome;
