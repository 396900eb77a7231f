-- Live walks across nodes (issue 16). A walk is its node's while that node holds its lease:
-- the node's id and the URL it is reached at (watch tickets point there), and until when
-- (Unix ms), heartbeated while the walk is there. `epoch` grows by one at each takeover;
-- a batch is stored only by the holder of the current epoch, checked in the transaction
-- that stores it, so two nodes never both store batches of one walk.
CREATE TABLE live_leases (
    session_id TEXT PRIMARY KEY REFERENCES sessions (id) ON DELETE CASCADE,
    node       TEXT NOT NULL,
    url        TEXT NOT NULL,
    epoch      INTEGER NOT NULL,
    expires_at INTEGER NOT NULL
);

-- One-use watch tickets, redeemable on any node: the SHA-256 of the ticket (lower-case hex;
-- the ticket itself is never stored), whose key and session, and until when (Unix ms).
CREATE TABLE live_tickets (
    ticket_hash  TEXT PRIMARY KEY,
    owner_key_id INTEGER NOT NULL REFERENCES api_keys (id) ON DELETE CASCADE,
    session_id   TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    expires_at   INTEGER NOT NULL
);

CREATE INDEX live_tickets_owner ON live_tickets (owner_key_id, expires_at);
CREATE INDEX live_tickets_expiry ON live_tickets (expires_at);
