//! API keys as the store keeps them: never the secret, only its SHA-256, so a stolen database
//! (or backup) does not hand out working keys, and a revocation is one row every replica reads.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};

/// What a key may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// GET only, within its tenant.
    Read,
    /// Read, plus create and cancel its tenant's work.
    Submit,
    /// Every tenant, and key management.
    Admin,
}

impl Role {
    /// The stored and shown name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Read => "read",
            Self::Submit => "submit",
            Self::Admin => "admin",
        }
    }

    /// The role of a stored name.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "read" => Some(Self::Read),
            "submit" => Some(Self::Submit),
            "admin" => Some(Self::Admin),
            _ => None,
        }
    }
}

/// Per-key quota overrides; `None` takes the tenant default of `[auth.quotas]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct QuotaOverrides {
    /// Jobs of the tenant waiting in the queue at most.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_queued_jobs: Option<u64>,
    /// Jobs of the tenant running at once at most.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_running_jobs: Option<u64>,
    /// Sustained requests per second (token bucket refill rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub requests_per_s: Option<f64>,
    /// Requests allowed in a burst (token bucket size).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub burst: Option<u64>,
}

/// One API key as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyRecord {
    /// The public part of the key (it appears in the key itself and in logs).
    pub id: String,
    /// The tenant whose work the key acts on.
    pub tenant: String,
    /// What it may do.
    pub role: Role,
    /// A label for people (`--name`).
    pub name: String,
    /// SHA-256 of the secret part, lower-case hex.
    pub secret_sha256: String,
    /// When it was made.
    pub created_at: DateTime<Utc>,
    /// When it was revoked; a revoked key is refused.
    pub revoked_at: Option<DateTime<Utc>>,
    /// Its quota overrides.
    pub quotas: QuotaOverrides,
}
