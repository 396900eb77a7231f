-- Multipart uploads with a reference track, idempotent retries, and reprocessing.

-- The upload's settings as given (JSON object of strings, named like the query parameters),
-- so a reprocess can change some and keep the rest. `settings` stays what the job runs with.
ALTER TABLE sessions ADD COLUMN params TEXT NOT NULL DEFAULT '{}';
-- `Idempotency-Key` of the upload, and SHA-256 (hex) of what was uploaded with it: a retry
-- with the same key and the same request gets the same session; with another request, 422.
ALTER TABLE sessions ADD COLUMN idempotency_key TEXT;
ALTER TABLE sessions ADD COLUMN request_hash TEXT;
-- How many times the session has been (re)queued: 1 for the upload, +1 per reprocess.
ALTER TABLE sessions ADD COLUMN runs INTEGER NOT NULL DEFAULT 1;

CREATE UNIQUE INDEX sessions_idempotency ON sessions (owner_key_id, idempotency_key)
    WHERE idempotency_key IS NOT NULL;

-- A reference track (CSV `t,north,east[,down]`) uploaded beside the walk, byte for byte.
ALTER TABLE uploads ADD COLUMN reference BLOB;
