-- Access control: API keys (stored only as a SHA-256 of their secret), per-tenant fair sharing, and
-- the tenant of a deleted job (so another tenant gets 404, not 410, for its id).
CREATE TABLE api_keys (
    id             TEXT PRIMARY KEY,
    tenant         TEXT NOT NULL,
    role           TEXT NOT NULL,
    name           TEXT NOT NULL,
    secret_sha256  TEXT NOT NULL,
    created_at     INTEGER NOT NULL,
    revoked_at     INTEGER,
    max_queued     INTEGER,
    max_running    INTEGER,
    requests_per_s REAL,
    burst          INTEGER
) STRICT;

-- When a worker last took a job of each tenant: the claim serves the tenant served longest ago.
CREATE TABLE tenant_turns (
    tenant        TEXT PRIMARY KEY,
    last_claim_at INTEGER NOT NULL
) STRICT;

-- The running cap of the key that submitted the job (a claim leaves a tenant at its cap waiting).
ALTER TABLE jobs ADD COLUMN max_running INTEGER NOT NULL DEFAULT 1000000;
CREATE INDEX jobs_tenant_status ON jobs (tenant, status);

ALTER TABLE tombstones ADD COLUMN tenant TEXT NOT NULL DEFAULT 'default';
