-- Access control: API keys (stored only as a SHA-256 of their secret), per-tenant fair sharing, and
-- the tenant of a deleted job (so another tenant gets 404, not 410, for its id).
CREATE TABLE api_keys (
    id             text PRIMARY KEY,
    tenant         text NOT NULL,
    role           text NOT NULL,
    name           text NOT NULL,
    secret_sha256  text NOT NULL,
    created_at     timestamptz NOT NULL,
    revoked_at     timestamptz,
    max_queued     bigint,
    max_running    bigint,
    requests_per_s double precision,
    burst          bigint
);

-- When a worker last took a job of each tenant: the claim serves the tenant served longest ago.
CREATE TABLE tenant_turns (
    tenant        text PRIMARY KEY,
    last_claim_at timestamptz NOT NULL
);

-- The running cap of the key that submitted the job (a claim leaves a tenant at its cap waiting).
ALTER TABLE jobs ADD COLUMN max_running bigint NOT NULL DEFAULT 1000000;
CREATE INDEX jobs_tenant_status ON jobs (tenant, status);

ALTER TABLE tombstones ADD COLUMN tenant text NOT NULL DEFAULT 'default';
