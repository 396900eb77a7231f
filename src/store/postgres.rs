//! The PostgreSQL backend: several pednav nodes on one database. The statements are
//! SQLite's (`store::sqlite`) in Postgres' dialect, with the same rules: each state change
//! of a job and of its session in one transaction; a job claimed with a lease, here with
//! `FOR UPDATE SKIP LOCKED` so that the workers of every node share one queue and never take
//! the same job; live batches stored a group per commit. Postgres takes many writers at once,
//! so there is no write lock in the process (SQLite's `writing`): row locks order them.

use super::sessions::{COLUMNS, STATUS, SessionRow, id_prefix, new_id, records};
use super::{
    ApiKey, Backend, BatchSink, ClaimedJob, Created, Fut, Idempotency, JobState, LiveLease,
    NOT_HELD, NewBatch, NewLive, NewSession, Node, Raw, Reprocess, Result, RetryPolicy, Room,
    SessionFilter, SessionRecord, SessionStatus, StoreError, Takeover, Unwritable, Upload, blobs,
    jobs, keys, live, rfc3339,
};
use sqlx::postgres::{PgConnectOptions, PgConnection, PgPool, PgPoolOptions};
use sqlx::{ConnectOptions, Connection, Postgres, QueryBuilder};
use std::future::Future;
use std::pin::Pin;
use std::str::FromStr;
use std::time::Duration;

/// Connections in the main pool of each node.
const MAX_CONNECTIONS: u32 = 8;

/// Connections of the pool that reads upload chunks (as SQLite's: large reads queue there).
const CHUNK_READERS: u32 = 4;

/// How long a request waits for a connection of a pool before it fails.
const ACQUIRE: Duration = Duration::from_secs(10);

/// A blob that no upload names is swept only once it is this old: on a database several
/// nodes share, a blob younger than that may be an upload another node is receiving now
/// (SQLite's sweep, with one process, takes every one at start).
const SWEEP_AGE: Duration = Duration::from_secs(24 * 3600);

/// The channel a node's transaction that queues a job notifies at its commit, and every
/// node's workers listen on ([`Backend::watch_queue`]): a node is woken by another node's
/// upload at once, not at its next poll.
const QUEUE_CHANNEL: &str = "pednav_jobs";

/// Tell every node's workers, at this transaction's commit, that a job is ready (Postgres
/// delivers a notification only if the transaction commits).
async fn queued(tx: &mut sqlx::Transaction<'_, Postgres>) -> Result<()> {
    sqlx::query("SELECT pg_notify($1, '')")
        .bind(QUEUE_CHANNEL)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// A new job for session `id`, ready at `now`, and the other nodes told of it at commit.
async fn enqueue(tx: &mut sqlx::Transaction<'_, Postgres>, id: &str, now: i64) -> Result<()> {
    sqlx::query("INSERT INTO jobs (session_id, state, run_after) VALUES ($1, 'queued', $2)")
        .bind(id)
        .bind(now)
        .execute(&mut **tx)
        .await?;
    queued(tx).await
}

/// Drop epoch `epoch`'s lease of walk `id`, in `tx`: `Conflict` if the walk's lease is not
/// that epoch's (another node took it over); the transaction is then dropped, undone.
async fn release(tx: &mut sqlx::Transaction<'_, Postgres>, id: &str, epoch: i64) -> Result<()> {
    let gone = sqlx::query("DELETE FROM live_leases WHERE session_id = $1 AND epoch = $2")
        .bind(id.to_string())
        .bind(epoch)
        .execute(&mut **tx)
        .await?;
    if gone.rows_affected() == 1 {
        Ok(())
    } else {
        Err(StoreError::Conflict(NOT_HELD.into()))
    }
}

/// The insert of a group of batches, each only if its lease epoch is its walk's: the batches
/// as a `VALUES` list joined with the leases, whose rows the join locks (`FOR KEY SHARE`)
/// until the commit. A takeover (`take_live`, which locks the row `FOR UPDATE`) waits for
/// this commit and so reads every batch stored under the epoch before; an insert that comes
/// after a takeover has begun waits for it and then, the epoch changed, stores nothing. The
/// weakest lock that does this: a heartbeat (`renew_lives`, which updates only `expires_at`)
/// neither waits for it nor holds it up, so a node's heartbeat over all its leases cannot
/// deadlock with its batch writer, which locks the same rows in another order.
fn fenced_insert(batches: &[NewBatch]) -> QueryBuilder<Postgres> {
    let mut q = QueryBuilder::<Postgres>::new("WITH v (session_id, seq, samples, epoch) AS (");
    q.push_values(batches, |mut row, b| {
        row.push_bind(b.session_id.as_str())
            .push_bind(b.seq)
            .push_bind(b.samples.as_slice())
            .push_bind(b.epoch);
    });
    q.push(
        ") INSERT INTO live_batches (session_id, seq, samples) \
         SELECT v.session_id, v.seq, v.samples FROM v JOIN live_leases l \
         ON l.session_id = v.session_id AND l.epoch = v.epoch FOR KEY SHARE OF l \
         RETURNING session_id, seq",
    );
    q
}

/// A PostgreSQL database: connection pools with the schema applied.
#[derive(Debug, Clone)]
pub struct PgStore {
    pool: PgPool,
    /// Connections for reading upload chunks alone (see `SqliteStore::chunk_reads`).
    chunk_reads: PgPool,
    /// How the pools' connections are opened, for the batch writer's own.
    options: PgConnectOptions,
    /// What time it is, for every stamp and expiry this store writes.
    clock: crate::clock::Clock,
}

impl PgStore {
    /// Connect to the database at `url` and apply the migrations. Postgres' migrator holds an
    /// advisory lock while it runs, so nodes starting together apply each migration once.
    pub async fn open(url: &str, clock: crate::clock::Clock) -> Result<Self> {
        let options = PgConnectOptions::from_str(url)?;
        let pool = PgPoolOptions::new()
            .max_connections(MAX_CONNECTIONS)
            .acquire_timeout(ACQUIRE)
            .connect_with(options.clone())
            .await?;
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        let chunk_reads = PgPoolOptions::new()
            .max_connections(CHUNK_READERS)
            .acquire_timeout(ACQUIRE)
            .connect_with(options.clone())
            .await?;
        Ok(Self {
            pool,
            chunk_reads,
            options,
            clock,
        })
    }

    async fn session_by_id(&self, id: &str) -> Result<SessionRecord> {
        let row: SessionRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM sessions WHERE id = $1",
            *COLUMNS
        )))
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await?;
        row.try_into()
    }
}

fn ms(d: Duration) -> i64 {
    jobs::ms(d)
}

impl Backend for PgStore {
    fn clock(&self) -> &crate::clock::Clock {
        &self.clock
    }

    fn create_key<'a>(&'a self, name: &'a str) -> Fut<'a, (ApiKey, String)> {
        Box::pin(async move {
            let key = keys::new_key()?;
            let created_at = rfc3339(self.clock.now_ms());
            let id: i64 = sqlx::query_scalar(
                "INSERT INTO api_keys (name, key_hash, created_at) VALUES ($1, $2, $3) \
                 RETURNING id",
            )
            .bind(name.to_string())
            .bind(keys::hash(&key))
            .bind(created_at.clone())
            .fetch_one(&self.pool)
            .await?;
            let record = ApiKey {
                id,
                name: name.to_string(),
                created_at,
                revoked_at: None,
            };
            Ok((record, key))
        })
    }

    fn list_keys(&self) -> Fut<'_, Vec<ApiKey>> {
        Box::pin(async move {
            let rows: Vec<(i64, String, String, Option<String>)> =
                sqlx::query_as("SELECT id, name, created_at, revoked_at FROM api_keys ORDER BY id")
                    .fetch_all(&self.pool)
                    .await?;
            Ok(rows
                .into_iter()
                .map(|(id, name, created_at, revoked_at)| ApiKey {
                    id,
                    name,
                    created_at,
                    revoked_at,
                })
                .collect())
        })
    }

    fn revoke_key(&self, id: i64) -> Fut<'_, ()> {
        Box::pin(async move {
            // The check is the UPDATE's own condition: of two racing revokes, one wins.
            let changed = sqlx::query(
                "UPDATE api_keys SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL",
            )
            .bind(rfc3339(self.clock.now_ms()))
            .bind(id)
            .execute(&self.pool)
            .await?
            .rows_affected();
            if changed == 1 {
                return Ok(());
            }
            let revoked: Option<Option<String>> =
                sqlx::query_scalar("SELECT revoked_at FROM api_keys WHERE id = $1")
                    .bind(id)
                    .fetch_optional(&self.pool)
                    .await?;
            match revoked {
                None => Err(StoreError::NotFound),
                Some(at) => Err(StoreError::Conflict(format!(
                    "key {id} was revoked at {}",
                    at.unwrap_or_default()
                ))),
            }
        })
    }

    fn revoked_keys(&self) -> Fut<'_, Vec<i64>> {
        Box::pin(async move {
            Ok(sqlx::query_scalar(
                "SELECT id FROM api_keys WHERE revoked_at IS NOT NULL ORDER BY id",
            )
            .fetch_all(&self.pool)
            .await?)
        })
    }

    fn key_is_live(&self, id: i64) -> Fut<'_, bool> {
        Box::pin(async move {
            let n: i64 = sqlx::query_scalar(
                "SELECT count(*) FROM api_keys WHERE id = $1 AND revoked_at IS NULL",
            )
            .bind(id)
            .fetch_one(&self.pool)
            .await?;
            Ok(n == 1)
        })
    }

    fn authenticate<'a>(&'a self, key: &'a str) -> Fut<'a, Option<i64>> {
        Box::pin(async move {
            Ok(sqlx::query_scalar(
                "SELECT id FROM api_keys WHERE key_hash = $1 AND revoked_at IS NULL",
            )
            .bind(keys::hash(key))
            .fetch_optional(&self.pool)
            .await?)
        })
    }

    fn idempotent<'a>(&'a self, owner: i64, i: &'a Idempotency) -> Fut<'a, Option<Created>> {
        Box::pin(async move {
            let earlier: Option<(String, Option<String>)> = sqlx::query_as(
                "SELECT id, request_hash FROM sessions \
                 WHERE owner_key_id = $1 AND idempotency_key = $2",
            )
            .bind(owner)
            .bind(i.key.clone())
            .fetch_optional(&self.pool)
            .await?;
            Ok(match earlier {
                None => None,
                Some((id, hash)) if hash.as_deref() == Some(i.request_hash.as_str()) => {
                    Some(Created::Replayed(self.session_by_id(&id).await?))
                }
                Some((id, _)) => Some(Created::KeyReused { id }),
            })
        })
    }

    fn insert_session<'a>(&'a self, new: &'a NewSession, blob: i64) -> Fut<'a, Created> {
        Box::pin(async move {
            let id = new_id(self.clock.now_ms())?;
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            let (key, hash) = match &new.idempotency {
                Some(i) => (Some(i.key.clone()), Some(i.request_hash.clone())),
                None => (None, None),
            };
            let inserted = sqlx::query(
                "INSERT INTO sessions (id, owner_key_id, name, device, settings, params, \
                 latitude_deg, longitude_deg, height_m, status, created_at, idempotency_key, \
                 request_hash) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, 'queued', $10, $11, \
                 $12)",
            )
            .bind(id.clone())
            .bind(new.owner_key_id)
            .bind(new.name.clone())
            .bind(new.device.clone())
            .bind(new.settings.clone())
            .bind(new.params.clone())
            .bind(new.latitude_deg)
            .bind(new.longitude_deg)
            .bind(new.height_m)
            .bind(rfc3339(now))
            .bind(key)
            .bind(hash)
            .execute(&mut *tx)
            .await;
            if let Err(e) = inserted {
                // The transaction is aborted: gone before the replay reads.
                drop(tx);
                return match (StoreError::from(e), &new.idempotency) {
                    (StoreError::Conflict(_), Some(i)) => {
                        self.idempotent(new.owner_key_id, i).await?.ok_or_else(|| {
                            StoreError::Other("idempotency key conflict vanished".into())
                        })
                    }
                    (e, _) => Err(e),
                };
            }
            sqlx::query(
                "INSERT INTO uploads (session_id, body, reference, body_blob) \
                 VALUES ($1, '\\x', $2, $3)",
            )
            .bind(id.clone())
            .bind(new.reference.clone())
            .bind(blob)
            .execute(&mut *tx)
            .await?;
            enqueue(&mut tx, &id, now).await?;
            tx.commit().await?;
            Ok(Created::New(self.session_by_id(&id).await?))
        })
    }

    fn reprocess<'a>(&'a self, owner: i64, id: &'a str, new: Reprocess) -> Fut<'a, SessionRecord> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            // A live walk that stopped before its first batch has nothing to run again.
            let empty_live: Option<bool> = sqlx::query_scalar(
                "SELECT live = 1 AND status = 'failed' AND NOT EXISTS (SELECT 1 FROM \
                 live_batches b WHERE b.session_id = s.id) FROM sessions s \
                 WHERE id = $1 AND owner_key_id = $2",
            )
            .bind(id.to_string())
            .bind(owner)
            .fetch_optional(&mut *tx)
            .await?;
            if empty_live == Some(true) {
                return Err(StoreError::Conflict(format!(
                    "session {id} is a live walk that stopped before its first batch: it has \
                     no samples to process"
                )));
            }
            let updated = sqlx::query(
                "UPDATE sessions SET name = $1, device = $2, settings = $3, params = $4, \
                 latitude_deg = $5, longitude_deg = $6, height_m = $7, status = 'queued', \
                 error = NULL, metrics = NULL, started_at = NULL, finished_at = NULL, \
                 runs = runs + 1 WHERE id = $8 AND owner_key_id = $9 AND status <> 'running'",
            )
            .bind(new.name)
            .bind(new.device)
            .bind(new.settings)
            .bind(new.params)
            .bind(new.latitude_deg)
            .bind(new.longitude_deg)
            .bind(new.height_m)
            .bind(id.to_string())
            .bind(owner)
            .execute(&mut *tx)
            .await?;
            if updated.rows_affected() == 0 {
                drop(tx);
                let row = self.session(owner, id).await?;
                return Err(StoreError::Conflict(if row.status == SessionStatus::Live {
                    format!(
                        "session {id} is live: its device is still streaming it; reprocess it \
                         once the walk has ended"
                    )
                } else {
                    format!(
                        "session {id} is being processed; reprocess it once its status is done \
                         or failed"
                    )
                }));
            }
            sqlx::query("DELETE FROM results WHERE session_id = $1")
                .bind(id.to_string())
                .execute(&mut *tx)
                .await?;
            // A live walk that failed while it streamed never had a job: it gets one here.
            sqlx::query(
                "INSERT INTO jobs (session_id, state, run_after) VALUES ($1, 'queued', $2) \
                 ON CONFLICT (session_id) DO UPDATE SET state = 'queued', attempts = 0, \
                 run_after = excluded.run_after, lease_until = NULL, last_error = NULL",
            )
            .bind(id.to_string())
            .bind(now)
            .execute(&mut *tx)
            .await?;
            queued(&mut tx).await?;
            tx.commit().await?;
            self.session_by_id(id).await
        })
    }

    fn job_counts(&self) -> Fut<'_, Vec<(JobState, i64)>> {
        Box::pin(async move {
            let rows: Vec<(String, i64)> =
                sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                    .fetch_all(&self.pool)
                    .await?;
            Ok(jobs::counts(&rows))
        })
    }

    fn session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, SessionRecord> {
        Box::pin(async move {
            let row: SessionRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
                "SELECT {} FROM sessions WHERE id = $1 AND owner_key_id = $2",
                *COLUMNS
            )))
            .bind(id.to_string())
            .bind(owner)
            .fetch_one(&self.pool)
            .await?;
            row.try_into()
        })
    }

    fn sessions<'a>(
        &'a self,
        owner: i64,
        filter: &'a SessionFilter,
    ) -> Fut<'a, Vec<SessionRecord>> {
        Box::pin(async move {
            // Each optional parameter is cast: Postgres cannot tell the type of a bare
            // `$n IS NULL`.
            let rows: Vec<SessionRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
                "SELECT {} FROM sessions WHERE owner_key_id = $1 \
                 AND ($2::text IS NULL OR {STATUS} = $2::text) \
                 AND ($3::text IS NULL OR id < $3::text) \
                 AND ($5::text IS NULL OR device = $5::text) \
                 AND ($6::text IS NULL OR name = $6::text) \
                 AND ($7::text IS NULL OR id >= $7::text) \
                 AND ($8::text IS NULL OR id < $8::text) \
                 ORDER BY id DESC LIMIT $4",
                *COLUMNS
            )))
            .bind(owner)
            .bind(filter.status.map(SessionStatus::as_str))
            .bind(filter.before.clone())
            .bind(i64::from(filter.limit))
            .bind(filter.device.clone())
            .bind(filter.name.clone())
            .bind(filter.created_after_ms.map(id_prefix))
            .bind(filter.created_before_ms.map(id_prefix))
            .fetch_all(&self.pool)
            .await?;
            records(rows)
        })
    }

    fn session_settings<'a>(&'a self, id: &'a str) -> Fut<'a, String> {
        Box::pin(async move {
            Ok(
                sqlx::query_scalar("SELECT settings FROM sessions WHERE id = $1")
                    .bind(id.to_string())
                    .fetch_one(&self.pool)
                    .await?,
            )
        })
    }

    fn upload<'a>(&'a self, id: &'a str) -> Fut<'a, Upload> {
        Box::pin(async move {
            // body, reference, body_blob, the blob's size.
            type Row = (Vec<u8>, Option<Vec<u8>>, Option<i64>, Option<i64>);
            let row: Option<Row> = sqlx::query_as(
                "SELECT u.body, u.reference, u.body_blob, b.size FROM uploads u \
                 LEFT JOIN blobs b ON b.id = u.body_blob WHERE u.session_id = $1",
            )
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
            match row {
                Some((_, reference, Some(blob), size)) => {
                    let size = u64::try_from(size.unwrap_or(0)).unwrap_or(0);
                    let body = blobs::whole(self, blob, size).await?;
                    Ok(Upload::File { body, reference })
                }
                Some((body, reference, None, _)) => Ok(Upload::File { body, reference }),
                // A live walk's upload is its batches.
                None => Ok(Upload::Live(live::nonempty(self.batches(id).await?)?)),
            }
        })
    }

    fn has_reference<'a>(&'a self, id: &'a str) -> Fut<'a, bool> {
        Box::pin(async move {
            let n: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM uploads WHERE session_id = $1 AND reference IS NOT NULL",
            )
            .bind(id.to_string())
            .fetch_one(&self.pool)
            .await?;
            Ok(n > 0)
        })
    }

    fn owned_upload<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Raw> {
        Box::pin(async move {
            let row: Option<(Option<i64>, Option<i64>)> = sqlx::query_as(
                "SELECT u.body_blob, b.size FROM uploads u \
                 JOIN sessions s ON s.id = u.session_id \
                 LEFT JOIN blobs b ON b.id = u.body_blob \
                 WHERE s.id = $1 AND s.owner_key_id = $2",
            )
            .bind(id.to_string())
            .bind(owner)
            .fetch_optional(&self.pool)
            .await?;
            match row {
                Some((Some(blob), size)) => {
                    return Ok(Raw::Chunks {
                        blob,
                        size: u64::try_from(size.unwrap_or(0)).unwrap_or(0),
                    });
                }
                Some((None, _)) => {
                    let body: Vec<u8> =
                        sqlx::query_scalar("SELECT body FROM uploads WHERE session_id = $1")
                            .bind(id.to_string())
                            .fetch_one(&self.pool)
                            .await?;
                    return Ok(Raw::Whole(body));
                }
                None => {}
            }
            // A live walk's upload is its batches (the owner checked first).
            self.session(owner, id).await?;
            Ok(Raw::Live(live::nonempty(self.batches(id).await?)?))
        })
    }

    fn delete_session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, ()> {
        Box::pin(async move {
            let done = sqlx::query(sqlx::AssertSqlSafe(format!(
                "DELETE FROM sessions WHERE id = $1 AND owner_key_id = $2 \
                 AND {STATUS} <> 'running'"
            )))
            .bind(id.to_string())
            .bind(owner)
            .execute(&self.pool)
            .await?;
            if done.rows_affected() == 1 {
                return Ok(());
            }
            self.session(owner, id).await?;
            Err(StoreError::Conflict(format!(
                "session {id} is being processed; delete it once its status is done or failed"
            )))
        })
    }

    fn results<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, (Vec<u8>, String)> {
        Box::pin(async move {
            let row: Option<(Vec<u8>, String)> = sqlx::query_as(
                "SELECT r.points, r.footfalls FROM results r \
                 JOIN sessions s ON s.id = r.session_id \
                 WHERE s.id = $1 AND s.owner_key_id = $2",
            )
            .bind(id.to_string())
            .bind(owner)
            .fetch_optional(&self.pool)
            .await?;
            row.ok_or(StoreError::NotFound)
        })
    }

    fn biases<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Option<String>> {
        Box::pin(async move {
            let row: Option<(Option<String>,)> = sqlx::query_as(
                "SELECT r.biases FROM results r JOIN sessions s ON s.id = r.session_id \
                 WHERE s.id = $1 AND s.owner_key_id = $2",
            )
            .bind(id.to_string())
            .bind(owner)
            .fetch_optional(&self.pool)
            .await?;
            row.map(|(b,)| b).ok_or(StoreError::NotFound)
        })
    }

    fn claim_job(&self, lease: Duration) -> Fut<'_, Option<ClaimedJob>> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            // The ready job is locked as it is picked; a job another worker (of this node or
            // another) holds locked is skipped, not waited for, so claims never queue behind
            // each other and no job is taken twice.
            let row: Option<(i64, String, i64)> = sqlx::query_as(
                "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_until = $1 \
                 WHERE id = (SELECT id FROM jobs \
                             WHERE (state = 'queued' AND run_after <= $2) \
                                OR (state = 'running' AND lease_until < $2) \
                             ORDER BY run_after, id LIMIT 1 \
                             FOR UPDATE SKIP LOCKED) \
                 RETURNING id, session_id, attempts",
            )
            .bind(now.saturating_add(ms(lease)))
            .bind(now)
            .fetch_optional(&mut *tx)
            .await?;
            let Some((id, session_id, attempts)) = row else {
                return Ok(None);
            };
            sqlx::query(
                "UPDATE sessions SET status = 'running', started_at = $1, error = NULL \
                 WHERE id = $2",
            )
            .bind(rfc3339(now))
            .bind(session_id.clone())
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            Ok(Some(ClaimedJob {
                id,
                session_id,
                attempts: u32::try_from(attempts).unwrap_or(u32::MAX),
            }))
        })
    }

    fn heartbeat_job<'a>(&'a self, job: &'a ClaimedJob, lease: Duration) -> Fut<'a, ()> {
        Box::pin(async move {
            sqlx::query("UPDATE jobs SET lease_until = $1 WHERE id = $2 AND state = 'running'")
                .bind(self.clock.now_ms().saturating_add(ms(lease)))
                .bind(job.id)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
    }

    fn complete_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        metrics: &'a str,
        points: Vec<u8>,
        footfalls: &'a str,
        biases: &'a str,
    ) -> Fut<'a, ()> {
        Box::pin(async move {
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "INSERT INTO results (session_id, points, footfalls, biases) \
                 VALUES ($1, $2, $3, $4) ON CONFLICT (session_id) DO UPDATE SET \
                 points = excluded.points, footfalls = excluded.footfalls, \
                 biases = excluded.biases",
            )
            .bind(job.session_id.clone())
            .bind(points)
            .bind(footfalls.to_string())
            .bind(biases.to_string())
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "UPDATE sessions SET status = 'done', metrics = $1, error = NULL, \
                 finished_at = $2 WHERE id = $3",
            )
            .bind(metrics.to_string())
            .bind(rfc3339(self.clock.now_ms()))
            .bind(job.session_id.clone())
            .execute(&mut *tx)
            .await?;
            sqlx::query("UPDATE jobs SET state = 'done', lease_until = NULL WHERE id = $1")
                .bind(job.id)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            Ok(())
        })
    }

    fn fail_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        error: &'a str,
        permanent: bool,
        policy: &'a RetryPolicy,
    ) -> Fut<'a, bool> {
        Box::pin(async move {
            let give_up = permanent || job.attempts >= policy.max_attempts;
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            if give_up {
                sqlx::query(
                    "UPDATE jobs SET state = 'failed', lease_until = NULL, last_error = $1 \
                     WHERE id = $2",
                )
                .bind(error.to_string())
                .bind(job.id)
                .execute(&mut *tx)
                .await?;
                sqlx::query(
                    "UPDATE sessions SET status = 'failed', error = $1, finished_at = $2 \
                     WHERE id = $3",
                )
                .bind(error.to_string())
                .bind(rfc3339(now))
                .bind(job.session_id.clone())
                .execute(&mut *tx)
                .await?;
            } else {
                sqlx::query(
                    "UPDATE jobs SET state = 'queued', lease_until = NULL, last_error = $1, \
                     run_after = $2 WHERE id = $3",
                )
                .bind(error.to_string())
                .bind(now.saturating_add(ms(policy.backoff(job.attempts))))
                .bind(job.id)
                .execute(&mut *tx)
                .await?;
                sqlx::query("UPDATE sessions SET status = 'queued' WHERE id = $1")
                    .bind(job.session_id.clone())
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            Ok(give_up)
        })
    }

    fn release_job<'a>(&'a self, job: &'a ClaimedJob) -> Fut<'a, ()> {
        Box::pin(async move {
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "UPDATE jobs SET state = 'queued', lease_until = NULL, \
                 attempts = GREATEST(attempts - 1, 0) WHERE id = $1 AND state = 'running'",
            )
            .bind(job.id)
            .execute(&mut *tx)
            .await?;
            sqlx::query("UPDATE sessions SET status = 'queued', started_at = NULL WHERE id = $1")
                .bind(job.session_id.clone())
                .execute(&mut *tx)
                .await?;
            queued(&mut tx).await?;
            tx.commit().await?;
            Ok(())
        })
    }

    fn create_live(&self, new: NewLive) -> Fut<'_, SessionRecord> {
        Box::pin(async move {
            let now_ms = self.clock.now_ms();
            let id = new_id(now_ms)?;
            let now = rfc3339(now_ms);
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "INSERT INTO sessions (id, owner_key_id, name, device, settings, params, \
                 latitude_deg, longitude_deg, height_m, status, created_at, started_at, live) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, 'running', $10, $10, 1)",
            )
            .bind(id.clone())
            .bind(new.owner_key_id)
            .bind(new.name)
            .bind(new.device)
            .bind(new.settings)
            .bind(new.params)
            .bind(new.latitude_deg)
            .bind(new.longitude_deg)
            .bind(new.height_m)
            .bind(now)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "INSERT INTO live_leases (session_id, node, url, epoch, expires_at) \
                 VALUES ($1, $2, $3, 1, $4)",
            )
            .bind(id.clone())
            .bind(new.holder.id)
            .bind(new.holder.url)
            .bind(now_ms.saturating_add(jobs::ms(new.lease)))
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            self.session(new.owner_key_id, &id).await
        })
    }

    fn take_live<'a>(&'a self, id: &'a str, node: &'a Node, lease: Duration) -> Fut<'a, Takeover> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            // The session's row first, as `end_live` and `fail_live` lock it: a walk ending
            // meanwhile is waited for, and then is not under way.
            let under_way: Option<i32> = sqlx::query_scalar(
                "SELECT 1 FROM sessions s WHERE id = $1 AND live = 1 AND status = 'running' \
                 AND NOT EXISTS (SELECT 1 FROM jobs j WHERE j.session_id = s.id) FOR UPDATE",
            )
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await?;
            if under_way.is_none() {
                return Err(StoreError::NotFound);
            }
            // The lease's row, locked: a batch insert holding it (`FOR KEY SHARE`) is waited for.
            let before: Option<(String, String, i64, i64)> = sqlx::query_as(
                "SELECT node, url, epoch, expires_at FROM live_leases WHERE session_id = $1 \
                 FOR UPDATE",
            )
            .bind(id.to_string())
            .fetch_optional(&mut *tx)
            .await?;
            let epoch = before.as_ref().map_or(1, |b| b.2 + 1);
            sqlx::query(
                "INSERT INTO live_leases (session_id, node, url, epoch, expires_at) \
                 VALUES ($1, $2, $3, $4, $5) ON CONFLICT (session_id) DO UPDATE SET \
                 node = EXCLUDED.node, url = EXCLUDED.url, epoch = EXCLUDED.epoch, \
                 expires_at = EXCLUDED.expires_at",
            )
            .bind(id.to_string())
            .bind(node.id.clone())
            .bind(node.url.clone())
            .bind(epoch)
            .bind(now.saturating_add(jobs::ms(lease)))
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            Ok(Takeover {
                epoch,
                before: before.map(|(id, url, epoch, expires_ms)| LiveLease {
                    node: Node { id, url },
                    epoch,
                    expires_ms,
                }),
            })
        })
    }

    fn renew_live<'a>(&'a self, id: &'a str, epoch: i64, lease: Duration) -> Fut<'a, bool> {
        Box::pin(async move {
            let until = self.clock.now_ms().saturating_add(jobs::ms(lease));
            let done = sqlx::query(
                "UPDATE live_leases SET expires_at = $1 WHERE session_id = $2 AND epoch = $3",
            )
            .bind(until)
            .bind(id.to_string())
            .bind(epoch)
            .execute(&self.pool)
            .await?;
            Ok(done.rows_affected() == 1)
        })
    }

    fn renew_lives<'a>(&'a self, held: &'a [(String, i64)], lease: Duration) -> Fut<'a, Vec<bool>> {
        Box::pin(async move {
            if held.is_empty() {
                return Ok(Vec::new());
            }
            let until = self.clock.now_ms().saturating_add(jobs::ms(lease));
            let (ids, epochs): (Vec<&str>, Vec<i64>) =
                held.iter().map(|(id, e)| (id.as_str(), *e)).unzip();
            // The rows locked in the order of their ids, as every heartbeat (of any node)
            // locks them: two never wait for each other in a circle.
            let renewed: Vec<(String, i64)> = sqlx::query_as(
                "WITH held AS (SELECT l.session_id FROM live_leases l \
                 JOIN unnest($2::text[], $3::int8[]) AS h (session_id, epoch) \
                 ON l.session_id = h.session_id AND l.epoch = h.epoch \
                 ORDER BY l.session_id FOR NO KEY UPDATE OF l) \
                 UPDATE live_leases SET expires_at = $1 FROM held \
                 WHERE live_leases.session_id = held.session_id \
                 RETURNING live_leases.session_id, live_leases.epoch",
            )
            .bind(until)
            .bind(&ids)
            .bind(&epochs)
            .fetch_all(&self.pool)
            .await?;
            let renewed: std::collections::HashSet<(String, i64)> = renewed.into_iter().collect();
            Ok(held
                .iter()
                .map(|(id, epoch)| renewed.contains(&(id.clone(), *epoch)))
                .collect())
        })
    }

    fn live_lease<'a>(&'a self, id: &'a str) -> Fut<'a, Option<LiveLease>> {
        Box::pin(async move {
            let row: Option<(String, String, i64, i64)> = sqlx::query_as(
                "SELECT node, url, epoch, expires_at FROM live_leases WHERE session_id = $1",
            )
            .bind(id.to_string())
            .fetch_optional(&self.pool)
            .await?;
            Ok(row.map(|(id, url, epoch, expires_ms)| LiveLease {
                node: Node { id, url },
                epoch,
                expires_ms,
            }))
        })
    }

    fn create_ticket<'a>(
        &'a self,
        hash: &'a str,
        owner: i64,
        session: &'a str,
        ttl: Duration,
        max_per_owner: usize,
    ) -> Fut<'a, ()> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let keep = i64::try_from(max_per_owner.saturating_sub(1)).unwrap_or(i64::MAX);
            let mut tx = self.pool.begin().await?;
            // The owner's key row, locked: two nodes making tickets for one owner at once
            // take turns, so the owner's count stays within the bound.
            sqlx::query("SELECT 1 FROM api_keys WHERE id = $1 FOR UPDATE")
                .bind(owner)
                .execute(&mut *tx)
                .await?;
            sqlx::query("DELETE FROM live_tickets WHERE expires_at <= $1")
                .bind(now)
                .execute(&mut *tx)
                .await?;
            sqlx::query(
                "DELETE FROM live_tickets WHERE owner_key_id = $1 AND ticket_hash NOT IN \
                 (SELECT ticket_hash FROM live_tickets WHERE owner_key_id = $1 \
                  ORDER BY expires_at DESC LIMIT $2)",
            )
            .bind(owner)
            .bind(keep)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "INSERT INTO live_tickets (ticket_hash, owner_key_id, session_id, expires_at) \
                 VALUES ($1, $2, $3, $4)",
            )
            .bind(hash.to_string())
            .bind(owner)
            .bind(session.to_string())
            .bind(now.saturating_add(jobs::ms(ttl)))
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            Ok(())
        })
    }

    fn redeem_ticket<'a>(&'a self, hash: &'a str) -> Fut<'a, Option<(i64, String)>> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let row: Option<(i64, String, i64)> = sqlx::query_as(
                "DELETE FROM live_tickets WHERE ticket_hash = $1 \
                 RETURNING owner_key_id, session_id, expires_at",
            )
            .bind(hash.to_string())
            .fetch_optional(&self.pool)
            .await?;
            Ok(row
                .filter(|(_, _, expires)| *expires > now)
                .map(|(owner, session, _)| (owner, session)))
        })
    }

    fn live_under_way(&self) -> Fut<'_, Vec<(i64, String)>> {
        Box::pin(async move {
            Ok(sqlx::query_as(
                "SELECT owner_key_id, id FROM sessions s WHERE live = 1 AND status = 'running' \
                 AND NOT EXISTS (SELECT 1 FROM jobs j WHERE j.session_id = s.id)",
            )
            .fetch_all(&self.pool)
            .await?)
        })
    }

    fn last_batch<'a>(&'a self, id: &'a str) -> Fut<'a, i64> {
        Box::pin(async move {
            Ok(sqlx::query_scalar(
                "SELECT COALESCE(MAX(seq), 0)::BIGINT FROM live_batches WHERE session_id = $1",
            )
            .bind(id.to_string())
            .fetch_one(&self.pool)
            .await?)
        })
    }

    fn batches<'a>(&'a self, id: &'a str) -> Fut<'a, Vec<(i64, Vec<u8>)>> {
        Box::pin(async move {
            Ok(sqlx::query_as(
                "SELECT seq, samples FROM live_batches WHERE session_id = $1 ORDER BY seq",
            )
            .bind(id.to_string())
            .fetch_all(&self.pool)
            .await?)
        })
    }

    fn batch_and_before<'a>(
        &'a self,
        id: &'a str,
        seq: i64,
    ) -> Fut<'a, super::backend::BatchAndBefore> {
        Box::pin(async move {
            let rows: Vec<(i64, Vec<u8>)> = sqlx::query_as(
                "SELECT seq, samples FROM live_batches WHERE session_id = $1 \
                 AND seq IN ($2, $3)",
            )
            .bind(id.to_string())
            .bind(seq)
            .bind(seq - 1)
            .fetch_all(&self.pool)
            .await?;
            let pick = |n: i64| rows.iter().find(|(s, _)| *s == n).map(|(_, b)| b.clone());
            Ok((pick(seq), pick(seq - 1)))
        })
    }

    fn end_live<'a>(&'a self, id: &'a str, epoch: i64) -> Fut<'a, ()> {
        Box::pin(async move {
            let now = self.clock.now_ms();
            let mut tx = self.pool.begin().await?;
            // The session's row before the lease's, as `take_live` locks them.
            sqlx::query("UPDATE sessions SET status = 'queued', started_at = NULL WHERE id = $1")
                .bind(id.to_string())
                .execute(&mut *tx)
                .await?;
            release(&mut tx, id, epoch).await?;
            enqueue(&mut tx, id, now).await?;
            tx.commit().await?;
            Ok(())
        })
    }

    fn fail_live<'a>(&'a self, id: &'a str, epoch: i64, error: &'a str) -> Fut<'a, ()> {
        Box::pin(async move {
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "UPDATE sessions SET status = 'failed', error = $1, finished_at = $2 \
                 WHERE id = $3",
            )
            .bind(error.to_string())
            .bind(rfc3339(self.clock.now_ms()))
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
            release(&mut tx, id, epoch).await?;
            tx.commit().await?;
            Ok(())
        })
    }

    fn batch_sink(&self) -> Fut<'_, Box<dyn BatchSink>> {
        Box::pin(async move {
            let conn = self.options.connect().await?;
            let sink: Box<dyn BatchSink> = Box::new(PgSink { conn });
            Ok(sink)
        })
    }

    fn checkpoint(&self) -> Fut<'_, ()> {
        // Postgres checkpoints and recycles its WAL itself (`max_wal_size`).
        Box::pin(async { Ok(()) })
    }

    fn new_blob(&self) -> Fut<'_, i64> {
        Box::pin(async move {
            Ok(
                sqlx::query_scalar("INSERT INTO blobs (created_ms) VALUES ($1) RETURNING id")
                    .bind(self.clock.now_ms())
                    .fetch_one(&self.pool)
                    .await?,
            )
        })
    }

    fn put_chunk(&self, blob: i64, n: i64, data: Vec<u8>) -> Fut<'_, ()> {
        Box::pin(async move {
            sqlx::query("INSERT INTO blob_chunks (blob_id, n, data) VALUES ($1, $2, $3)")
                .bind(blob)
                .bind(n)
                .bind(data)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
    }

    fn finish_blob(&self, blob: i64, size: u64) -> Fut<'_, ()> {
        Box::pin(async move {
            sqlx::query("UPDATE blobs SET size = $1 WHERE id = $2")
                .bind(i64::try_from(size).unwrap_or(i64::MAX))
                .bind(blob)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
    }

    fn delete_blob(&self, blob: i64) -> Fut<'_, ()> {
        Box::pin(async move {
            sqlx::query("DELETE FROM blobs WHERE id = $1")
                .bind(blob)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
    }

    fn sweep_blobs(&self) -> Fut<'_, u64> {
        Box::pin(async move {
            let done = sqlx::query(
                "DELETE FROM blobs WHERE created_ms < $1 AND NOT EXISTS \
                 (SELECT 1 FROM uploads u WHERE u.body_blob = blobs.id)",
            )
            .bind(self.clock.now_ms().saturating_sub(ms(SWEEP_AGE)))
            .execute(&self.pool)
            .await?;
            Ok(done.rows_affected())
        })
    }

    fn blob_chunk(&self, blob: i64, n: i64) -> Fut<'_, Option<Vec<u8>>> {
        Box::pin(async move {
            Ok(
                sqlx::query_scalar("SELECT data FROM blob_chunks WHERE blob_id = $1 AND n = $2")
                    .bind(blob)
                    .bind(n)
                    .fetch_optional(&self.chunk_reads)
                    .await?,
            )
        })
    }

    fn writable(&self, within: Duration) -> Fut<'_, (), Unwritable> {
        Box::pin(async move {
            // A committed write, as an upload's: a read-only server (a standby, or
            // `default_transaction_read_only`) and a full disk fail it.
            let attempt = async {
                let mut tx = self.pool.begin().await?;
                sqlx::query("UPDATE health_probe SET writes = writes + 1 WHERE id = 1")
                    .execute(&mut *tx)
                    .await?;
                tx.commit().await
            };
            match tokio::time::timeout(within, attempt).await {
                Ok(Ok(())) => Ok(()),
                Ok(Err(e)) => Err(Unwritable::from(&e)),
                Err(_) => Err(Unwritable::Busy(within)),
            }
        })
    }

    /// The database server's disk is out of this process's sight, and Postgres has no size
    /// cap of its own: no limit is reported here. A full disk fails the write probe instead
    /// (`disk_full`, read as `Unwritable::Full`), so `/healthz` still says 503 for it.
    fn room(&self) -> Fut<'_, Room, Unwritable> {
        Box::pin(async move {
            Ok(Room {
                cap: u64::MAX,
                disk: None,
            })
        })
    }

    fn watch_queue<'a>(&'a self, wake: &'a (dyn Fn() + Send + Sync)) -> Fut<'a, ()> {
        Box::pin(async move {
            let mut listener = sqlx::postgres::PgListener::connect_with(&self.pool).await?;
            listener.listen(QUEUE_CHANNEL).await?;
            loop {
                // `recv` connects again by itself after a lost connection (notifications
                // sent meanwhile are lost: the workers' poll finds those jobs).
                listener.recv().await?;
                wake();
            }
        })
    }

    fn close(&self) -> Pin<Box<dyn Future<Output = ()> + Send + '_>> {
        Box::pin(async move {
            self.chunk_reads.close().await;
            self.pool.close().await;
        })
    }
}

/// The live batch writer's own connection on Postgres: a group of batches is one multi-row
/// `INSERT`, which commits (and syncs) once for the group.
#[derive(Debug)]
struct PgSink {
    conn: PgConnection,
}

impl BatchSink for PgSink {
    fn append<'a>(
        &'a mut self,
        batches: &'a [NewBatch],
    ) -> Pin<Box<dyn Future<Output = Vec<Result<()>>> + Send + 'a>> {
        Box::pin(async move {
            if batches.is_empty() {
                return Vec::new();
            }
            let stored: std::result::Result<Vec<(String, i64)>, _> = fenced_insert(batches)
                .build_query_as()
                .fetch_all(&mut self.conn)
                .await;
            match stored {
                Ok(stored) => live::fenced_results(batches, &stored),
                Err(e) if is_constraint(&e) => self.one_by_one(batches).await,
                Err(e) => {
                    let e = StoreError::from(e);
                    batches.iter().map(|_| Err(e.again())).collect()
                }
            }
        })
    }
}

impl PgSink {
    /// The slow path: each batch its own statement, all in one transaction. A failed
    /// statement aborts a Postgres transaction, so each runs in a savepoint of its own, and
    /// only the bad ones are rolled back.
    async fn one_by_one(&mut self, batches: &[NewBatch]) -> Vec<Result<()>> {
        let all_fail = |e: sqlx::Error| {
            let e = StoreError::from(e);
            batches.iter().map(|_| Err(e.again())).collect()
        };
        let mut tx = match self.conn.begin().await {
            Ok(tx) => tx,
            Err(e) => return all_fail(e),
        };
        let mut results = Vec::with_capacity(batches.len());
        for b in batches {
            // A nested `begin` on the transaction's connection is a savepoint.
            let mut point = match Connection::begin(&mut *tx).await {
                Ok(p) => p,
                Err(e) => return all_fail(e),
            };
            let one = std::slice::from_ref(b);
            let r: std::result::Result<Vec<(String, i64)>, _> = fenced_insert(one)
                .build_query_as()
                .fetch_all(&mut *point)
                .await;
            let ended = match &r {
                Ok(_) => point.commit().await,
                Err(_) => point.rollback().await,
            };
            if let Err(e) = ended {
                return all_fail(e);
            }
            results.push(match r {
                Ok(stored) => live::fenced_results(one, &stored).remove(0),
                Err(e) => Err(StoreError::from(e)),
            });
        }
        match tx.commit().await {
            Ok(()) => results,
            Err(e) => all_fail(e),
        }
    }
}

fn is_constraint(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.kind() != sqlx::error::ErrorKind::Other)
}
