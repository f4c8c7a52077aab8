-- Jobs, their signals, the instances that run them, and the ids of deleted jobs (for 410 Gone).
-- Times are microseconds since the Unix epoch; ids are UUID text (v7 ids sort by creation time).
CREATE TABLE jobs (
    id                 TEXT PRIMARY KEY,
    kind               TEXT NOT NULL,
    tenant             TEXT NOT NULL,
    campaign_id        TEXT,
    campaign_index     INTEGER,
    status             TEXT NOT NULL,
    created_at         INTEGER NOT NULL,
    started_at         INTEGER,
    finished_at        INTEGER,
    claimed_at         INTEGER,
    progress           REAL NOT NULL DEFAULT 0,
    eta_s              REAL,
    cancel_requested   INTEGER NOT NULL DEFAULT 0,
    attempt            INTEGER NOT NULL DEFAULT 0,
    lost_attempts      INTEGER NOT NULL DEFAULT 0,
    max_attempts       INTEGER NOT NULL,
    owner              TEXT,
    payload            TEXT NOT NULL,
    view               TEXT NOT NULL,
    summary            TEXT,
    error              TEXT,
    solver             TEXT NOT NULL,
    previous_attempts  TEXT NOT NULL DEFAULT '[]',
    series_end         TEXT,
    idempotency_key    TEXT,
    idempotency_sha256 TEXT,
    bytes              INTEGER NOT NULL DEFAULT 0,
    chunks             INTEGER NOT NULL DEFAULT 0
) STRICT;

CREATE UNIQUE INDEX jobs_idempotency ON jobs (tenant, idempotency_key) WHERE idempotency_key IS NOT NULL;
CREATE INDEX jobs_status ON jobs (status, id);
CREATE INDEX jobs_owner ON jobs (owner) WHERE owner IS NOT NULL;
CREATE INDEX jobs_finished ON jobs (finished_at) WHERE finished_at IS NOT NULL;
CREATE INDEX jobs_campaign ON jobs (campaign_id, campaign_index) WHERE campaign_id IS NOT NULL;

-- Insert-only, per attempt: a retried attempt never mixes with a dead one's chunks.
-- data: the chunk's `channels` channels one after another, each `samples` f32 little-endian.
CREATE TABLE chunks (
    job_id       TEXT NOT NULL,
    attempt      INTEGER NOT NULL,
    idx          INTEGER NOT NULL,
    start_sample INTEGER NOT NULL,
    samples      INTEGER NOT NULL,
    channels     INTEGER NOT NULL,
    data         BLOB NOT NULL,
    PRIMARY KEY (job_id, attempt, idx)
) STRICT;

CREATE TABLE instances (
    id         TEXT PRIMARY KEY,
    name       TEXT NOT NULL,
    slots      INTEGER NOT NULL,
    started_at INTEGER NOT NULL,
    beat_at    INTEGER NOT NULL
) STRICT;

CREATE TABLE tombstones (
    id         TEXT PRIMARY KEY,
    deleted_at INTEGER NOT NULL
) STRICT;
CREATE INDEX tombstones_age ON tombstones (deleted_at);
