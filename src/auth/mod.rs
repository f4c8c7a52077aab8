//! Who may do what: API keys (stored as hashes), the principal a request acts as, the role each route
//! needs, and per-tenant quotas. The HTTP layer calls [`authenticate`] and [`rules::required_access`];
//! `spall keys` and `/v1/keys` call [`issue_key`] and [`revoke_key`].

pub mod keys;
pub mod quota;
pub mod rules;

pub use keys::{ApiKey, KeyRejection, parse_bearer};
pub use quota::{Quotas, RateLimiter};
pub use rules::{Access, ROUTE_RULES, required_access};

use crate::config::{AuthConfig, AuthMode, QuotasConfig};
use crate::jobs::TenantQuota;
use crate::store::{DEFAULT_TENANT, KeyRecord, QuotaOverrides, Role, Store, StoreError};

/// Longest tenant name.
pub const MAX_TENANT_LEN: usize = 64;
/// Longest key label.
pub const MAX_KEY_NAME_LEN: usize = 200;

/// Who a request acts as.
#[derive(Debug, Clone, PartialEq)]
pub struct Principal {
    /// The key's public id; `None` without access control (`auth.mode = "none"`).
    pub key_id: Option<String>,
    /// The tenant whose work it acts on (and to which what it creates belongs).
    pub tenant: String,
    /// What it may do.
    pub role: Role,
    /// Its quotas; `None` without access control (one tenant has nobody to share with).
    pub quotas: Option<Quotas>,
}

impl Principal {
    /// The principal of every request when `auth.mode = "none"`: an admin of the default tenant.
    pub fn anonymous() -> Self {
        Self { key_id: None, tenant: DEFAULT_TENANT.into(), role: Role::Admin, quotas: None }
    }

    /// True when this principal may see and act on `tenant`'s work (its own, or any for an admin).
    pub fn sees(&self, tenant: &str) -> bool {
        self.role == Role::Admin || self.tenant == tenant
    }

    /// The tenant filter of a listing: its own tenant, or none for an admin.
    pub fn tenant_filter(&self) -> Option<String> {
        (self.role != Role::Admin).then(|| self.tenant.clone())
    }

    /// The job quotas of what it submits.
    pub fn job_quota(&self) -> TenantQuota {
        match self.quotas {
            Some(q) => TenantQuota { max_queued: q.max_queued_jobs, max_running: q.max_running_jobs },
            None => TenantQuota::UNBOUNDED,
        }
    }

    /// The key id for logs (`-` without one).
    pub fn key_label(&self) -> &str {
        self.key_id.as_deref().unwrap_or("-")
    }
}

/// The defaults of `[auth.quotas]` with a key's overrides.
pub fn effective_quotas(defaults: &QuotasConfig, overrides: &QuotaOverrides) -> Quotas {
    Quotas {
        max_queued_jobs: overrides.max_queued_jobs.unwrap_or(defaults.max_queued_jobs),
        max_running_jobs: overrides.max_running_jobs.unwrap_or(defaults.max_running_jobs),
        requests_per_s: overrides.requests_per_s.unwrap_or(defaults.requests_per_s),
        burst: overrides.burst.unwrap_or(defaults.burst),
    }
}

/// Why a request is not authenticated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AuthError {
    /// The credentials are missing or refused (401).
    #[error("{}", .0.explain())]
    Rejected(KeyRejection),
    /// The key store could not be read.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// The principal of a request carrying `authorization` (the header's value), under `config`.
pub async fn authenticate(
    store: &dyn Store,
    config: &AuthConfig,
    authorization: Option<&str>,
) -> Result<Principal, AuthError> {
    if config.mode == AuthMode::None {
        return Ok(Principal::anonymous());
    }
    let key = parse_bearer(authorization).map_err(AuthError::Rejected)?;
    // Read on every request, not cached: a revocation holds from the next request on every replica.
    let record = store.key(&key.id).await?.ok_or(AuthError::Rejected(KeyRejection::Unknown))?;
    if !key.matches(&record) {
        return Err(AuthError::Rejected(KeyRejection::Unknown));
    }
    if record.revoked_at.is_some() {
        return Err(AuthError::Rejected(KeyRejection::Revoked));
    }
    Ok(Principal {
        key_id: Some(record.id),
        tenant: record.tenant,
        role: record.role,
        quotas: Some(effective_quotas(&config.quotas, &record.quotas)),
    })
}

/// What a new key is for.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"tenant": "plant-a", "role": "submit", "name": "line 3 dashboard",
    "quotas": {"max_queued_jobs": 16}}))]
pub struct NewKey {
    /// The tenant: 1 to 64 of `a-z 0-9 . _ -`, starting with a letter or digit.
    #[schema(pattern = "^[a-z0-9][a-z0-9._-]{0,63}$", example = "plant-a")]
    pub tenant: String,
    /// `read`, `submit` or `admin`.
    pub role: Role,
    /// A label for people, e.g. what uses the key (at most 200 characters).
    #[serde(default)]
    #[schema(max_length = 200, example = "line-3 dashboard")]
    pub name: String,
    /// Overrides of `[auth.quotas]` for this key.
    #[serde(default)]
    pub quotas: QuotaOverrides,
}

impl NewKey {
    /// The first field at fault, as (JSON pointer, why).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let t = &self.tenant;
        let valid_tenant = !t.is_empty()
            && t.len() <= MAX_TENANT_LEN
            && t.bytes().all(|b| matches!(b, b'a'..=b'z' | b'0'..=b'9' | b'.' | b'_' | b'-'))
            && t.as_bytes()[0].is_ascii_alphanumeric();
        if !valid_tenant {
            return Err((
                "/tenant",
                format!(
                    "{t:?} is not a tenant name: 1 to {MAX_TENANT_LEN} of a-z 0-9 . _ -, starting with a letter or digit"
                ),
            ));
        }
        if self.name.chars().count() > MAX_KEY_NAME_LEN || self.name.chars().any(char::is_control) {
            return Err(("/name", format!("at most {MAX_KEY_NAME_LEN} characters, no control characters")));
        }
        let q = &self.quotas;
        for (pointer, value) in [
            ("/quotas/max_queued_jobs", q.max_queued_jobs),
            ("/quotas/max_running_jobs", q.max_running_jobs),
            ("/quotas/burst", q.burst),
        ] {
            if value == Some(0) {
                return Err((pointer, "must be at least 1".into()));
            }
        }
        if let Some(rate) = q.requests_per_s
            && !(rate.is_finite() && rate > 0.0)
        {
            return Err(("/quotas/requests_per_s", format!("must be a positive number, got {rate}")));
        }
        Ok(())
    }
}

/// Why a key could not be issued.
#[derive(Debug, thiserror::Error)]
pub enum IssueError {
    /// A field is invalid: (JSON pointer, why).
    #[error("{}: {}", .0.0, .0.1)]
    Invalid((&'static str, String)),
    /// The OS random source failed.
    #[error("no random source: {0}")]
    Random(String),
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Makes a key for `new`, stores its hash, and returns the key (to show once) with its record.
pub async fn issue_key(store: &dyn Store, new: NewKey) -> Result<(ApiKey, KeyRecord), IssueError> {
    new.check().map_err(IssueError::Invalid)?;
    let key = ApiKey::generate().map_err(|e| IssueError::Random(e.to_string()))?;
    let record = KeyRecord {
        id: key.id.clone(),
        tenant: new.tenant,
        role: new.role,
        name: new.name,
        secret_sha256: key.secret_sha256(),
        created_at: chrono::DateTime::from_timestamp_micros(chrono::Utc::now().timestamp_micros())
            .unwrap_or_else(chrono::Utc::now),
        revoked_at: None,
        quotas: new.quotas,
    };
    store.create_key(&record).await?;
    Ok((key, record))
}

/// Revokes key `id`; `None` when there is no such key.
pub async fn revoke_key(store: &dyn Store, id: &str) -> Result<Option<KeyRecord>, StoreError> {
    store.revoke_key(id).await
}
