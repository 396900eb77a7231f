-- Upload bodies in files beside the database (issue 17). A 15 MB upload stored as chunk rows
-- went through SQLite's write-ahead log, was copied again into the file by the checkpoint,
-- and every 4 KiB page of it was checksummed twice: under a queue of uploads SQLite's writing
-- thread was half the server's CPU. New uploads are written once, to a file of their own in
-- the directory `<db>-uploads` (`store::sqlite::files`), and synced before the session that
-- names them commits. Blobs stored before this keep their chunks in `blob_chunks`.

-- The file's name in that directory (random, never reused); NULL for a blob in chunk rows.
ALTER TABLE blobs ADD COLUMN file TEXT;

-- Files whose blob is gone, to be removed. A blob deleted by any path (the session's delete,
-- through `uploads_blob_gone`; an upload refused or cut off; the sweep at start) names its
-- file here in the same transaction, and the store removes the files once that commits, so
-- that a crash between the two leaves the name for the next start, never a file nobody owns.
CREATE TABLE blob_files_gone (
    file TEXT PRIMARY KEY
) WITHOUT ROWID;

CREATE TRIGGER blobs_file_gone AFTER DELETE ON blobs
WHEN OLD.file IS NOT NULL
BEGIN
    INSERT OR IGNORE INTO blob_files_gone (file) VALUES (OLD.file);
END;
