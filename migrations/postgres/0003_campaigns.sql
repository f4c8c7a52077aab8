-- Campaigns: one row each; their records are jobs with campaign_id set (jobs_campaign indexes them).
-- document: the campaign's normalized request and what each record stands for (JSON text).
CREATE TABLE campaigns (
    id               uuid PRIMARY KEY,
    tenant           text NOT NULL,
    kind             text NOT NULL,
    created_at       timestamptz NOT NULL,
    records          bigint NOT NULL,
    cancel_requested boolean NOT NULL DEFAULT false,
    document         text NOT NULL
);
CREATE INDEX campaigns_tenant ON campaigns (tenant, id);
