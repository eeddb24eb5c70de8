-- The PostgreSQL job store: the same tables as the SQLite migrations of `migrations/`
-- (0001 to 0003 together), in PostgreSQL's types. JSON columns stay TEXT, as in SQLite,
-- so that both stores read and write them with the same code. Never edit this file once
-- it has landed: add a new migration instead (to both folders, where both need it).

CREATE TABLE jobs (
    -- `seq` orders jobs (newest first in lists) and is what a list cursor encodes.
    seq              BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    id               TEXT    NOT NULL UNIQUE,
    status           TEXT    NOT NULL
        CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    spec             TEXT    NOT NULL,
    progress         TEXT,
    -- Unix milliseconds.
    created_at       BIGINT  NOT NULL,
    started_at       BIGINT,
    finished_at      BIGINT,
    error            TEXT,
    summary          TEXT,
    cancel_requested BOOLEAN NOT NULL DEFAULT FALSE,
    attempts         BIGINT  NOT NULL DEFAULT 0,
    -- The lease: which worker instance runs the job, and until when (unix ms) unless
    -- renewed. A worker on another host takes over a running job whose lease expired.
    lease_owner      TEXT,
    lease_expires_at BIGINT,
    owner            TEXT,
    crashes          BIGINT  NOT NULL DEFAULT 0
);

CREATE INDEX jobs_status_seq ON jobs (status, seq);
CREATE INDEX jobs_owner_status ON jobs (owner, status);

CREATE TABLE diagnostics (
    job_id TEXT    NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    step   BIGINT  NOT NULL,
    t      DOUBLE PRECISION NOT NULL,
    "row"  TEXT    NOT NULL,
    PRIMARY KEY (job_id, step)
);

CREATE TABLE snapshots (
    job_id TEXT    NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    idx    BIGINT  NOT NULL,
    -- The exact f64 time, as its bits.
    t_bits BIGINT  NOT NULL,
    path   TEXT    NOT NULL,
    bytes  BIGINT  NOT NULL,
    sha256 TEXT    NOT NULL,
    PRIMARY KEY (job_id, idx)
);

CREATE TABLE tokens (
    name       TEXT    PRIMARY KEY,
    -- SHA-256 of the token, hex: the token itself is printed once and never stored.
    hash       TEXT    NOT NULL UNIQUE,
    admin      BOOLEAN NOT NULL DEFAULT FALSE,
    created_at BIGINT  NOT NULL
);

CREATE TABLE uploads (
    id         TEXT    PRIMARY KEY,
    owner      TEXT,
    bytes      BIGINT  NOT NULL,
    sha256     TEXT    NOT NULL,
    summary    TEXT    NOT NULL,
    created_at BIGINT  NOT NULL
);
