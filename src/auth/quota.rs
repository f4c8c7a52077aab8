//! Request-rate quotas: one token bucket per tenant on each replica. A bucket holds at most `burst`
//! tokens and refills at `requests_per_s`; a request takes one token or is refused with the time until
//! the next token. Rates are per replica (a load balancer spreading a tenant over N replicas gives it
//! up to N times the rate); the queued and running job quotas, which guard the expensive work, are
//! counted in the shared store instead.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

/// Where a limiter reads the time: the system's monotonic clock, or one a test holds still.
pub type Clock = Arc<dyn Fn() -> Instant + Send + Sync>;

/// A tenant's effective quotas (config defaults with the key's overrides).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quotas {
    /// Jobs waiting at most.
    pub max_queued_jobs: u64,
    /// Jobs running at once at most.
    pub max_running_jobs: u64,
    /// Sustained requests per second.
    pub requests_per_s: f64,
    /// Burst size.
    pub burst: u64,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// Buckets kept at most; beyond it, full buckets (idle tenants) are forgotten, which changes nothing.
const MAX_BUCKETS: usize = 10_000;

/// Token buckets by tenant.
pub struct RateLimiter {
    buckets: Mutex<HashMap<String, Bucket>>,
    clock: RwLock<Clock>,
}

impl Default for RateLimiter {
    fn default() -> Self {
        Self { buckets: Mutex::default(), clock: RwLock::new(Arc::new(Instant::now)) }
    }
}

impl std::fmt::Debug for RateLimiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RateLimiter").finish_non_exhaustive()
    }
}

impl RateLimiter {
    /// Reads the time from `clock` from now on (a test's frozen clock makes refusals exact,
    /// whatever the machine's speed).
    pub fn use_clock(&self, clock: Clock) {
        *self.clock.write().unwrap_or_else(|e| e.into_inner()) = clock;
    }

    /// [`take`](Self::take) at the limiter's clock's time.
    pub fn take_now(&self, tenant: &str, rate: f64, burst: u64) -> Result<(), Duration> {
        let now = (self.clock.read().unwrap_or_else(|e| e.into_inner()))();
        self.take(tenant, rate, burst, now)
    }

    /// Takes one token from `tenant`'s bucket at time `now`, or says how long until one is there.
    pub fn take(&self, tenant: &str, rate: f64, burst: u64, now: Instant) -> Result<(), Duration> {
        let mut buckets = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        let capacity = burst.max(1) as f64;
        if buckets.len() >= MAX_BUCKETS && !buckets.contains_key(tenant) {
            buckets.retain(|_, b| b.tokens + now.saturating_duration_since(b.at).as_secs_f64() * rate < capacity);
        }
        let bucket = buckets.entry(tenant.to_string()).or_insert(Bucket { tokens: capacity, at: now });
        let elapsed = now.saturating_duration_since(bucket.at).as_secs_f64();
        bucket.tokens = (bucket.tokens + elapsed * rate).min(capacity);
        bucket.at = bucket.at.max(now);
        if bucket.tokens >= 1.0 {
            bucket.tokens -= 1.0;
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - bucket.tokens) / rate))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bucket_allows_its_burst_then_its_rate() {
        let limiter = RateLimiter::default();
        let t0 = Instant::now();
        let (rate, burst) = (4.0, 10);
        let allowed = (0..25).filter(|_| limiter.take("a", rate, burst, t0).is_ok()).count();
        assert_eq!(allowed, 10, "a full bucket gives exactly its burst at once");
        let wait = limiter.take("a", rate, burst, t0).unwrap_err();
        assert!((wait.as_secs_f64() - 0.25).abs() < 1e-9, "one token takes 1/rate: {wait:?}");
        // Over 3 s at 4/s, 12 more requests pass, one every 0.25 s (the last may fall just past 3 s:
        // the tokens are summed from 5 ms steps in floating point).
        let mut passed = Vec::new();
        for ms in (1..=3010).step_by(5) {
            if limiter.take("a", rate, burst, t0 + Duration::from_millis(ms)).is_ok() {
                passed.push(ms);
            }
        }
        assert_eq!(passed.len(), 12, "{passed:?}");
        for (k, ms) in passed.iter().enumerate() {
            let due = 250 * (k as u64 + 1);
            assert!((due..=due + 10).contains(ms), "request {k} passed at {ms} ms, due at {due} ms");
        }
        assert!(limiter.take("b", rate, burst, t0).is_ok(), "another tenant has its own bucket");
    }

    #[test]
    fn an_idle_bucket_refills_to_its_burst_and_no_more() {
        let limiter = RateLimiter::default();
        let t0 = Instant::now();
        for _ in 0..3 {
            limiter.take("a", 1.0, 3, t0).unwrap();
        }
        assert!(limiter.take("a", 1.0, 3, t0).is_err());
        let later = t0 + Duration::from_secs(3600);
        let allowed = (0..10).filter(|_| limiter.take("a", 1.0, 3, later).is_ok()).count();
        assert_eq!(allowed, 3);
    }
}
