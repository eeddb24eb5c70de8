-- Bearer tokens, per-token ownership of jobs, and the crash count that keeps a job from
-- putting the service in a crash loop. Never edit this file once it has landed.

CREATE TABLE tokens (
    -- The name users and `spmhd token revoke` know it by; jobs record it as `owner`.
    name       TEXT    PRIMARY KEY,
    -- SHA-256 of the token, hex: the token itself is printed once and never stored.
    hash       TEXT    NOT NULL UNIQUE,
    admin      INTEGER NOT NULL DEFAULT 0,
    created_at INTEGER NOT NULL
);

-- Times the process running this job died (or lost its lease) while it ran: at the
-- second, the job is failed with code `crashed` instead of being requeued again.
ALTER TABLE jobs ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0;

-- Quotas count a token's queued and running jobs.
CREATE INDEX jobs_owner_status ON jobs (owner, status);
