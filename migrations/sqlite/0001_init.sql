-- The service's schema: API keys, sessions (one uploaded walk each), their uploads and
-- results, and the durable job queue. Times are UTC: RFC 3339 text for people, Unix
-- milliseconds where the queue compares them.

CREATE TABLE api_keys (
    id          INTEGER PRIMARY KEY,
    name        TEXT NOT NULL,
    -- SHA-256 of the key, lower-case hex; the key itself is never stored.
    key_hash    TEXT NOT NULL UNIQUE,
    created_at  TEXT NOT NULL,
    revoked_at  TEXT
);

CREATE TABLE sessions (
    -- Time-ordered: 12 hex digits of Unix milliseconds, then 16 random hex digits.
    id           TEXT PRIMARY KEY,
    owner_key_id INTEGER NOT NULL REFERENCES api_keys (id),
    name         TEXT,
    device       TEXT,
    -- The upload's query parameters as given (JSON object of strings), and the start point
    -- on the globe for GeoJSON.
    settings     TEXT NOT NULL,
    latitude_deg  REAL NOT NULL,
    longitude_deg REAL NOT NULL,
    height_m      REAL NOT NULL,
    status       TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed')),
    error        TEXT,
    created_at   TEXT NOT NULL,
    started_at   TEXT,
    finished_at  TEXT,
    -- `pednav process --json` for this upload.
    metrics      TEXT
);

CREATE INDEX sessions_owner_newest ON sessions (owner_key_id, id DESC);

CREATE TABLE uploads (
    session_id TEXT PRIMARY KEY REFERENCES sessions (id) ON DELETE CASCADE,
    body       BLOB NOT NULL
);

-- Results of a done session. `points`: little-endian f64 quadruples (t, north, east, down)
-- at every sample; `footfalls`: JSON array of {index, t, position}.
CREATE TABLE results (
    session_id TEXT PRIMARY KEY REFERENCES sessions (id) ON DELETE CASCADE,
    points     BLOB NOT NULL,
    footfalls  TEXT NOT NULL
);

CREATE TABLE jobs (
    id          INTEGER PRIMARY KEY,
    session_id  TEXT NOT NULL UNIQUE REFERENCES sessions (id) ON DELETE CASCADE,
    state       TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed')),
    attempts    INTEGER NOT NULL DEFAULT 0,
    -- Unix ms: not before.
    run_after   INTEGER NOT NULL,
    -- Unix ms: a running job whose lease has passed belongs to a dead worker.
    lease_until INTEGER,
    last_error  TEXT
);

CREATE INDEX jobs_ready ON jobs (state, run_after);
