-- Jobs and their data, as in the SQLite schema. The blobs live in job_data so
-- that listing jobs never reads them.

-- The insertion counter behind jobs.seq: a sequence never hands out a value
-- twice, not even after the newest job is deleted.
CREATE SEQUENCE job_seq AS BIGINT;

CREATE TABLE jobs (
    id               TEXT PRIMARY KEY,
    seq              BIGINT NOT NULL,
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    spec             TEXT NOT NULL,            -- JSON
    created_at_ms    BIGINT NOT NULL,          -- ms since the Unix epoch
    started_at_ms    BIGINT,
    finished_at_ms   BIGINT,
    progress         TEXT,                     -- JSON of IterationInfo
    error_kind       TEXT,
    error_message    TEXT,
    attempts         BIGINT NOT NULL DEFAULT 0,
    cancel_requested BOOLEAN NOT NULL DEFAULT FALSE,
    worker           TEXT
);

-- Listing, newest first.
CREATE UNIQUE INDEX jobs_seq ON jobs (seq);
-- Claiming the oldest queued job, and listing one status.
CREATE INDEX jobs_status_seq ON jobs (status, seq);

CREATE TABLE job_data (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id) ON DELETE CASCADE,
    input  BYTEA NOT NULL,
    result BYTEA,
    report BYTEA
);
