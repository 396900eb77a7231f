-- Live walks: a device streams its samples over WebSocket; each acknowledged batch is kept
-- here until the walk ends and becomes the session's upload.

-- 1 for a session that was streamed live (its upload is assembled from the batches at the end).
ALTER TABLE sessions ADD COLUMN live INTEGER NOT NULL DEFAULT 0;

CREATE TABLE live_batches (
    session_id TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    -- The device's batch number: 1, 2, 3, … without gaps.
    seq        INTEGER NOT NULL,
    -- Little-endian f64 septuples (t, ax, ay, az, gx, gy, gz) in the units the start declared.
    samples    BLOB NOT NULL,
    PRIMARY KEY (session_id, seq)
);
