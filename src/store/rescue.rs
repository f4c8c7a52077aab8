//! What becomes of a job whose attempt ended without finishing it: the one rule every backend applies,
//! whether the attempt's instance was lost or gave the job back at shutdown.

use super::record::attempts_exhausted;
use super::{AttemptEnd, AttemptRecord, JobFailure};
use chrono::{DateTime, Utc};

/// The job's next state.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Next {
    /// Back in the queue: another attempt runs it from its start.
    Requeued,
    /// Its cancellation had been asked for: it ends cancelled instead.
    Cancelled,
    /// It lost `jobs.max_attempts` attempts: it ends failed with this.
    Failed(JobFailure),
}

/// An attempt that ended unfinished.
#[derive(Debug, Clone)]
pub(crate) struct EndedAttempt {
    /// Its number.
    pub attempt: u32,
    /// The instance's name.
    pub instance: String,
    /// When it was claimed.
    pub claimed_at: Option<DateTime<Utc>>,
    /// Why it ended.
    pub ended: AttemptEnd,
}

/// Records `attempt` in `history` and decides the job's next state. `lost` counts the attempts lost so
/// far including this one; `max_attempts` bounds it.
pub(crate) fn after_attempt(
    history: &mut Vec<AttemptRecord>,
    attempt: EndedAttempt,
    lost: u32,
    max_attempts: u32,
    cancel_requested: bool,
    now: DateTime<Utc>,
) -> Next {
    let ended = attempt.ended;
    history.push(AttemptRecord {
        attempt: attempt.attempt,
        instance: attempt.instance,
        started_at: attempt.claimed_at,
        ended_at: now,
        ended,
    });
    if cancel_requested {
        Next::Cancelled
    } else if ended.is_lost() && lost >= max_attempts {
        Next::Failed(attempts_exhausted(attempt.attempt, history))
    } else {
        Next::Requeued
    }
}

/// Lost attempts after this one ended.
pub(crate) fn lost_after(lost_before: u32, ended: AttemptEnd) -> u32 {
    lost_before + u32::from(ended.is_lost())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lost(attempt: u32) -> EndedAttempt {
        EndedAttempt { attempt, instance: "a:8080".into(), claimed_at: None, ended: AttemptEnd::InstanceLost }
    }

    #[test]
    fn a_job_is_requeued_until_its_attempts_are_lost_then_fails_naming_them() {
        let now = Utc::now();
        let mut history = Vec::new();
        assert_eq!(after_attempt(&mut history, lost(1), 1, 3, false, now), Next::Requeued);
        let released = EndedAttempt { ended: AttemptEnd::ReleasedAtShutdown, ..lost(2) };
        assert_eq!(
            after_attempt(&mut history, released, lost_after(1, AttemptEnd::ReleasedAtShutdown), 3, false, now),
            Next::Requeued
        );
        assert_eq!(after_attempt(&mut history, lost(3), 2, 3, false, now), Next::Requeued);
        match after_attempt(&mut history, lost(4), 3, 3, false, now) {
            Next::Failed(JobFailure::AttemptsExhausted { attempts, message }) => {
                assert_eq!(attempts, 4);
                for n in 1..=4 {
                    assert!(message.contains(&format!("attempt {n} on a:8080")), "{message}");
                }
                assert!(message.contains("released at shutdown"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(history.len(), 4);
        assert_eq!(after_attempt(&mut history, lost(5), 9, 3, true, now), Next::Cancelled, "a cancel wins");
    }

    #[test]
    fn every_end_but_a_clean_shutdown_counts_against_the_attempts_and_is_named() {
        for (ended, lost, name) in [
            (AttemptEnd::InstanceLost, 1, "instance_lost"),
            (AttemptEnd::LeaseLost, 1, "lease_lost"),
            (AttemptEnd::StoreUnavailable, 1, "store_unavailable"),
            (AttemptEnd::ReleasedAtShutdown, 0, "released_at_shutdown"),
        ] {
            assert_eq!(lost_after(2, ended), 2 + lost, "{ended:?}");
            assert_eq!(serde_json::to_value(ended).unwrap(), name);
        }
        let now = Utc::now();
        let mut history = Vec::new();
        let unavailable = EndedAttempt { ended: AttemptEnd::StoreUnavailable, ..lost(1) };
        match after_attempt(&mut history, unavailable, 1, 1, false, now) {
            Next::Failed(JobFailure::AttemptsExhausted { message, .. }) => {
                assert!(message.contains("the store was unavailable"), "{message}")
            }
            other => panic!("{other:?}"),
        }
    }
}
