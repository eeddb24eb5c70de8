-- Initial-conditions files uploaded for jobs of scene `custom` (`POST /v1/uploads`).
-- The file is `<data>/uploads/<id>.h5`. Never edit this file once it has landed.

CREATE TABLE uploads (
    id         TEXT    PRIMARY KEY,
    -- The token that uploaded it (NULL on a server without tokens), as jobs record it.
    owner      TEXT,
    bytes      INTEGER NOT NULL,
    -- SHA-256 of the file, hex, computed while it streamed in.
    sha256     TEXT    NOT NULL,
    -- What the file holds (`ic::IcSummary`, JSON): particles, dimension, fields, box.
    summary    TEXT    NOT NULL,
    created_at INTEGER NOT NULL
);
