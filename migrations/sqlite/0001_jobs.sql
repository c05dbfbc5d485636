-- Jobs and their data. The blobs live in job_data so that listing jobs never
-- reads them.

-- The insertion counter behind jobs.seq: one row, only ever incremented, so a
-- seq is never reused, not even after the newest job is deleted.
CREATE TABLE job_seq (
    id   INTEGER PRIMARY KEY CHECK (id = 1),
    last INTEGER NOT NULL
);
INSERT INTO job_seq (id, last) VALUES (1, 0);

CREATE TABLE jobs (
    id               TEXT PRIMARY KEY NOT NULL,
    seq              INTEGER NOT NULL,
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    spec             TEXT NOT NULL,            -- JSON
    created_at_ms    INTEGER NOT NULL,         -- ms since the Unix epoch
    started_at_ms    INTEGER,
    finished_at_ms   INTEGER,
    progress         TEXT,                     -- JSON of IterationInfo
    error_kind       TEXT,
    error_message    TEXT,
    attempts         INTEGER NOT NULL DEFAULT 0,
    cancel_requested INTEGER NOT NULL DEFAULT 0 CHECK (cancel_requested IN (0, 1)),
    worker           TEXT
);

-- Listing, newest first.
CREATE UNIQUE INDEX jobs_seq ON jobs (seq);
-- Claiming the oldest queued job, and listing one status.
CREATE INDEX jobs_status_seq ON jobs (status, seq);

CREATE TABLE job_data (
    job_id TEXT PRIMARY KEY NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    input  BLOB NOT NULL,
    result BLOB,
    report BLOB
);
