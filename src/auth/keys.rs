//! The API key format and its check: `spall_<id>_<secret>`, a 48-bit public id (it names the key in
//! lists and logs) and a 256-bit secret from the OS random source, of which the store keeps only the
//! SHA-256. The secret is high-entropy, so a fast hash suffices (no password stretching is needed).

use crate::store::{KeyRecord, sha256_hex};
use std::fmt;
use subtle::ConstantTimeEq;

/// The prefix every key starts with (so secret scanners and people recognise one).
pub const KEY_PREFIX: &str = "spall_";
/// Hex digits of the public id.
const ID_HEX: usize = 12;
/// Hex digits of the secret (32 random bytes).
const SECRET_HEX: usize = 64;

/// A whole key, as shown once at creation and sent as `Authorization: Bearer <key>`.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey {
    /// The public id.
    pub id: String,
    secret: String,
}

impl fmt::Debug for ApiKey {
    // Never print the secret, even in a debug log.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ApiKey({KEY_PREFIX}{}_…)", self.id)
    }
}

impl ApiKey {
    /// A fresh key from the OS random source.
    pub fn generate() -> Result<Self, getrandom::Error> {
        let mut bytes = [0u8; ID_HEX / 2 + SECRET_HEX / 2];
        getrandom::fill(&mut bytes)?;
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        Ok(Self { id: hex(&bytes[..ID_HEX / 2]), secret: hex(&bytes[ID_HEX / 2..]) })
    }

    /// The key as the client sends it. Shown once; never stored or logged.
    pub fn reveal(&self) -> String {
        format!("{KEY_PREFIX}{}_{}", self.id, self.secret)
    }

    /// What the store keeps of the secret.
    pub fn secret_sha256(&self) -> String {
        sha256_hex(self.secret.as_bytes())
    }

    /// Parses a key as a client sent it; `None` when it is not of the form `spall_<12 hex>_<64 hex>`.
    pub fn parse(text: &str) -> Option<Self> {
        let rest = text.strip_prefix(KEY_PREFIX)?;
        let (id, secret) = rest.split_once('_')?;
        let hex = |s: &str, n: usize| s.len() == n && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'));
        (hex(id, ID_HEX) && hex(secret, SECRET_HEX)).then(|| Self { id: id.into(), secret: secret.into() })
    }

    /// True when this key's secret is the one `record` was made with, compared in constant time.
    pub fn matches(&self, record: &KeyRecord) -> bool {
        // `subtle` compares in time that depends only on the lengths (both are 64 hex digits).
        record.id == self.id && bool::from(self.secret_sha256().as_bytes().ct_eq(record.secret_sha256.as_bytes()))
    }
}

/// Why a request's credentials are refused (all are `401`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyRejection {
    /// No `Authorization` header.
    Missing,
    /// Not `Bearer <key>` with a key of spall's form.
    Malformed,
    /// No key with this id, or the secret does not match.
    Unknown,
    /// The key was revoked.
    Revoked,
}

impl KeyRejection {
    /// What the problem's detail says (never which part of an unknown key was wrong).
    pub fn explain(self) -> &'static str {
        match self {
            Self::Missing => "this endpoint needs an API key: send `Authorization: Bearer <key>`",
            Self::Malformed => {
                "the Authorization header must be `Bearer spall_<id>_<secret>`, the key as `spall keys create` \
                 printed it"
            }
            Self::Unknown => "the API key is not known to this service",
            Self::Revoked => "the API key was revoked",
        }
    }
}

/// The key of an `Authorization` header value.
pub fn parse_bearer(header: Option<&str>) -> Result<ApiKey, KeyRejection> {
    let value = header.ok_or(KeyRejection::Missing)?.trim();
    let (scheme, token) = value.split_once(' ').ok_or(KeyRejection::Malformed)?;
    if !scheme.eq_ignore_ascii_case("bearer") {
        return Err(KeyRejection::Malformed);
    }
    ApiKey::parse(token.trim()).ok_or(KeyRejection::Malformed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::{QuotaOverrides, Role};

    fn record_of(key: &ApiKey) -> KeyRecord {
        KeyRecord {
            id: key.id.clone(),
            tenant: "t".into(),
            role: Role::Read,
            name: String::new(),
            secret_sha256: key.secret_sha256(),
            created_at: chrono::Utc::now(),
            revoked_at: None,
            quotas: QuotaOverrides::default(),
        }
    }

    #[test]
    fn a_generated_key_round_trips_and_only_its_secret_matches() {
        let key = ApiKey::generate().unwrap();
        let text = key.reveal();
        assert_eq!(text.len(), KEY_PREFIX.len() + ID_HEX + 1 + SECRET_HEX);
        assert_eq!(ApiKey::parse(&text), Some(key.clone()));
        assert_eq!(parse_bearer(Some(&format!("Bearer {text}"))), Ok(key.clone()));
        assert_eq!(parse_bearer(Some(&format!("bearer  {text} "))), Ok(key.clone()));
        let record = record_of(&key);
        assert!(key.matches(&record));
        assert_ne!(record.secret_sha256, key.secret, "the store never holds the secret");
        // One changed digit of the secret is another key.
        let last = text.chars().last().unwrap();
        let flipped = format!("{}{}", &text[..text.len() - 1], if last == '0' { '1' } else { '0' });
        assert!(!ApiKey::parse(&flipped).unwrap().matches(&record));
        assert!(!format!("{key:?}").contains(&key.secret), "Debug hides the secret");
    }

    #[test]
    fn keys_are_distinct_and_malformed_headers_are_told_apart_from_missing_ones() {
        let a = ApiKey::generate().unwrap();
        let b = ApiKey::generate().unwrap();
        assert_ne!(a.reveal(), b.reveal());
        assert_eq!(parse_bearer(None), Err(KeyRejection::Missing));
        for bad in ["Basic dXNlcjpwYXNz", "Bearer", "Bearer spall_xyz_abc", "Token abc", "Bearer SPALL_"] {
            assert_eq!(parse_bearer(Some(bad)), Err(KeyRejection::Malformed), "{bad}");
        }
        let upper = a.reveal().to_uppercase().replace("SPALL_", "spall_");
        assert_eq!(ApiKey::parse(&upper), None, "keys are lower-case hex, as printed");
    }
}
