-- Campaigns: one row each; their records are jobs with campaign_id set (jobs_campaign indexes them).
-- document: the campaign's normalized request and what each record stands for (JSON text).
CREATE TABLE campaigns (
    id               TEXT PRIMARY KEY,
    tenant           TEXT NOT NULL,
    kind             TEXT NOT NULL,
    created_at       INTEGER NOT NULL,
    records          INTEGER NOT NULL,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    document         TEXT NOT NULL
) STRICT;
CREATE INDEX campaigns_tenant ON campaigns (tenant, id);
