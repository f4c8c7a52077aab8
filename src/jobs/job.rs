//! The job trait and the registry of job kinds: a job's typed data becomes JSON only at the store
//! ([`JobPayload`]), and a worker turns it back into work through the kind it was stored with.

use super::context::Work;
use crate::store::{JobFailure, JobPayload};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A kind of background job: its data, stored with the job, and how that data becomes work.
pub trait Job: Serialize + DeserializeOwned + Send + 'static {
    /// The name the store keeps in the job's `kind`, e.g. `simulation`. Never rename a kind that has
    /// stored jobs: workers find the decoder by it.
    const KIND: &'static str;
    /// What every job of the kind shares (e.g. the function that builds a simulation's work).
    type Context: Send + Sync + 'static;
    /// The work of this job; cheap (the work itself runs later, on the blocking pool).
    fn into_work(self, context: &Arc<Self::Context>) -> Work;
}

type Decoder = Box<dyn Fn(&JobPayload) -> Result<Work, JobFailure> + Send + Sync>;

/// The job kinds a runner can run, each with its context.
#[derive(Default)]
pub struct Registry {
    decoders: BTreeMap<&'static str, Decoder>,
}

impl Registry {
    /// A registry of no kinds.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds kind `J`, run with `context`.
    pub fn register<J: Job>(mut self, context: Arc<J::Context>) -> Self {
        let decode = move |payload: &JobPayload| -> Result<Work, JobFailure> {
            match payload.decode::<J>() {
                Ok(job) => Ok(job.into_work(&context)),
                Err(e) => {
                    // A payload this build cannot read: written by another version, or a bug.
                    tracing::error!(kind = J::KIND, error = %e, "a stored job does not decode");
                    Err(JobFailure::Internal)
                }
            }
        };
        self.decoders.insert(J::KIND, Box::new(decode));
        self
    }

    /// The kinds registered, for claims.
    pub fn kinds(&self) -> Vec<&'static str> {
        self.decoders.keys().copied().collect()
    }

    /// The work of a stored job of `kind`.
    pub fn work(&self, kind: &str, payload: &JobPayload) -> Result<Work, JobFailure> {
        match self.decoders.get(kind) {
            Some(decode) => decode(payload),
            None => {
                tracing::error!(kind, "a claimed job of a kind this runner does not know");
                Err(JobFailure::Internal)
            }
        }
    }
}
