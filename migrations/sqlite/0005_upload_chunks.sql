-- Uploads stored in pieces (issue 14): an upload is written a chunk at a time as it arrives
-- and `/raw` reads it back a chunk at a time, so that neither holds the whole file in memory
-- nor one connection for the whole of it. Uploads stored before this keep their body in
-- `uploads.body` (read whole, as before); new ones leave it empty and name their blob.

CREATE TABLE blobs (
    id         INTEGER PRIMARY KEY,
    -- Unix ms the upload began.
    created_ms INTEGER NOT NULL,
    -- Bytes in all its chunks, set when it is complete.
    size       INTEGER NOT NULL DEFAULT 0
);

CREATE TABLE blob_chunks (
    blob_id INTEGER NOT NULL REFERENCES blobs (id) ON DELETE CASCADE,
    -- 0, 1, 2, … in the order of the bytes.
    n       INTEGER NOT NULL,
    data    BLOB NOT NULL,
    PRIMARY KEY (blob_id, n)
);

-- The blob that holds the upload's body; NULL for an upload stored whole in `body`. A blob no
-- upload names is an upload cut off before its session was stored: the server deletes those
-- when it starts.
ALTER TABLE uploads ADD COLUMN body_blob INTEGER REFERENCES blobs (id);

-- A session deleted takes its upload with it (`ON DELETE CASCADE`), and the upload its blob.
CREATE TRIGGER uploads_blob_gone AFTER DELETE ON uploads
WHEN OLD.body_blob IS NOT NULL
BEGIN
    DELETE FROM blobs WHERE id = OLD.body_blob;
END;
