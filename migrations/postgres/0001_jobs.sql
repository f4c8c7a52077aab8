-- Jobs, their signals, the instances that run them, and the ids of deleted jobs (for 410 Gone).
-- JSON documents are stored as text: nothing queries inside them, and they come back exactly as written.
CREATE TABLE jobs (
    id                 uuid PRIMARY KEY,
    kind               text NOT NULL,
    tenant             text NOT NULL,
    campaign_id        uuid,
    campaign_index     bigint,
    status             text NOT NULL,
    created_at         timestamptz NOT NULL,
    started_at         timestamptz,
    finished_at        timestamptz,
    claimed_at         timestamptz,
    progress           double precision NOT NULL DEFAULT 0,
    eta_s              double precision,
    cancel_requested   boolean NOT NULL DEFAULT false,
    attempt            bigint NOT NULL DEFAULT 0,
    lost_attempts      bigint NOT NULL DEFAULT 0,
    max_attempts       bigint NOT NULL,
    owner              uuid,
    payload            text NOT NULL,
    view               text NOT NULL,
    summary            text,
    error              text,
    solver             text NOT NULL,
    previous_attempts  text NOT NULL DEFAULT '[]',
    series_end         text,
    idempotency_key    text,
    idempotency_sha256 text,
    bytes              bigint NOT NULL DEFAULT 0,
    chunks             bigint NOT NULL DEFAULT 0
);

CREATE UNIQUE INDEX jobs_idempotency ON jobs (tenant, idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_status ON jobs (status, id);
CREATE INDEX jobs_owner ON jobs (owner) WHERE owner IS NOT NULL;
CREATE INDEX jobs_finished ON jobs (finished_at) WHERE finished_at IS NOT NULL;
CREATE INDEX jobs_campaign ON jobs (campaign_id, campaign_index) WHERE campaign_id IS NOT NULL;

-- Insert-only, per attempt: a retried attempt never mixes with a dead one's chunks.
-- data: the chunk's `channels` channels one after another, each `samples` f32 little-endian.
CREATE TABLE chunks (
    job_id       uuid NOT NULL,
    attempt      bigint NOT NULL,
    idx          bigint NOT NULL,
    start_sample bigint NOT NULL,
    samples      bigint NOT NULL,
    channels     bigint NOT NULL,
    data         bytea NOT NULL,
    PRIMARY KEY (job_id, attempt, idx)
);

CREATE TABLE instances (
    id         uuid PRIMARY KEY,
    name       text NOT NULL,
    slots      bigint NOT NULL,
    started_at timestamptz NOT NULL,
    beat_at    timestamptz NOT NULL
);

CREATE TABLE tombstones (
    id         uuid PRIMARY KEY,
    deleted_at timestamptz NOT NULL
);
CREATE INDEX tombstones_age ON tombstones (deleted_at);
