-- The readiness probe's write (`Store::writable`, behind `/healthz`): one row it rewrites once a
-- second. It lives in a table of its own so that the probe's commit touches that table's one
-- page and never page 1 (the header): a probe rewriting page 1 (`PRAGMA user_version`, before)
-- kept a fresh copy of it in the WAL, and the next checkpoint wrote it back over a damaged file
-- header, hiding the damage from the header check.
CREATE TABLE health_probe (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    writes INTEGER NOT NULL
);
INSERT INTO health_probe (id, writes) VALUES (1, 0);
