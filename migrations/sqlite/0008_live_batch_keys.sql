-- Live batches stored in the order they arrive, their index by walk made in bulk (issue 17).
--
-- Keyed by (session_id, seq), every batch went into its walk's place in the key's B-tree: a
-- group commit of 150 walks' batches wrote 150 index pages (4 KiB each) to the WAL besides
-- the data, and at 1,000 devices the commits took 13 ms at the median and could not keep up
-- with 10,000 batches a second. Now a batch is appended to `live_batch_log` under an integer
-- key in arrival order (a group commit writes a few consecutive pages), and the batch writer
-- enters each part's batches since its `live_batch_mark.indexed` into `live_batch_keys`
-- about once a second, sorted, so that each walk's key page is written once per pass, not
-- once per batch. The walks are split into parts (by a hash of their id, `part`), indexed in
-- turn, so that a pass, during which no batch commits, writes an eighth of the walks' pages.
-- Until its pass a walk's newest batches are found by a scan of that short tail
-- (`live_batch_rows`, below, reads both).

CREATE TABLE live_batch_log (
    -- Arrival order: an insert appends. Never reused (AUTOINCREMENT), so that a batch
    -- stored after the last ones were deleted cannot fall behind a part's mark.
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id TEXT NOT NULL,
    -- The device's batch number: 1, 2, 3, … without gaps.
    seq        INTEGER NOT NULL,
    -- Which part of the walks it is indexed with: a hash of session_id (the server's
    -- `part_of`) modulo the rows of `live_batch_mark`.
    part       INTEGER NOT NULL,
    -- Little-endian f64 septuples (t, ax, ay, az, gx, gy, gz) in the units the start declared.
    samples    BLOB NOT NULL
);

-- Where each walk's batches are, for every batch up to `live_batch_mark.indexed`. A session
-- deleted takes its keys and batches with it (the triggers below). No foreign key: it would
-- look the session up again for each key a pass enters.
CREATE TABLE live_batch_keys (
    session_id TEXT NOT NULL,
    seq        INTEGER NOT NULL,
    batch_id   INTEGER NOT NULL,
    PRIMARY KEY (session_id, seq)
) WITHOUT ROWID;

-- One row a part: the last batch id that `live_batch_keys` covers for the walks of that part.
-- Its number of rows is the number of parts.
CREATE TABLE live_batch_mark (
    part    INTEGER PRIMARY KEY,
    indexed INTEGER NOT NULL
);

-- The batches stored before this migration, walk by walk, all indexed (their part is
-- immaterial: every part's mark is past them).
INSERT INTO live_batch_log (session_id, seq, part, samples)
SELECT session_id, seq, 0, samples FROM live_batches ORDER BY session_id, seq;
INSERT INTO live_batch_keys (session_id, seq, batch_id)
SELECT session_id, seq, id FROM live_batch_log;
WITH RECURSIVE parts (n) AS (SELECT 0 UNION ALL SELECT n + 1 FROM parts WHERE n < 7)
INSERT INTO live_batch_mark (part, indexed)
SELECT n, COALESCE((SELECT MAX(id) FROM live_batch_log), 0) FROM parts;
DROP TABLE live_batches;

CREATE TRIGGER live_batch_keys_gone AFTER DELETE ON live_batch_keys
BEGIN
    DELETE FROM live_batch_log WHERE id = OLD.batch_id;
END;

-- A session deleted takes its batches: the indexed ones through their keys (above), the tail's
-- by a scan of the tail.
CREATE TRIGGER live_batches_of_session_gone AFTER DELETE ON sessions
BEGIN
    DELETE FROM live_batch_keys WHERE session_id = OLD.id;
    DELETE FROM live_batch_log
    WHERE id > (SELECT MIN(indexed) FROM live_batch_mark) AND session_id = OLD.id;
END;

-- Every stored batch of every walk: the indexed ones through their keys, and the tail past
-- their part's mark. A `WHERE session_id = ?` on it reaches into both arms (a key search, and
-- a rowid range scan of the tail since the oldest mark).
CREATE VIEW live_batch_rows (session_id, seq, samples) AS
SELECT k.session_id, k.seq, b.samples
FROM live_batch_keys k JOIN live_batch_log b ON b.id = k.batch_id
UNION ALL
SELECT l.session_id, l.seq, l.samples FROM live_batch_log l
WHERE l.id > (SELECT MIN(indexed) FROM live_batch_mark)
AND l.id > (SELECT m.indexed FROM live_batch_mark m WHERE m.part = l.part);
