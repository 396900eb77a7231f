//! Live sessions in SQLite, and the batch writer's connection (see `store::live`).

use super::SqliteStore;
use crate::store::sessions::new_id;
use crate::store::{BatchSink, NewLive, Result, SessionRecord, StoreError, now_ms, rfc3339};
use sqlx::{ConnectOptions, Connection, QueryBuilder, Sqlite, SqliteConnection};
use std::future::Future;
use std::pin::Pin;

/// WAL frames (pages, 4 KiB by default: 8 MiB) past which `checkpoint` starts the WAL over.
const WAL_FRAMES: i64 = 2048;
/// WAL frames past which a WAL copied whole is started over: after a load, it shrinks.
const WAL_FRAMES_IDLE: i64 = 256;
/// How long the WAL's restart waits for readers of the old WAL.
const CHECKPOINT_BUSY: std::time::Duration = std::time::Duration::from_millis(200);

impl SqliteStore {
    /// A new live session, stored as `running` with no job, which the API shows as `live`
    /// (see `sessions::STATUS`): the job is queued when the walk ends.
    pub async fn create_live(&self, new: NewLive) -> Result<SessionRecord> {
        let id = new_id()?;
        let now = now_ms();
        let _write = self.writing().await;
        sqlx::query(
            "INSERT INTO sessions (id, owner_key_id, name, device, settings, params, \
             latitude_deg, longitude_deg, height_m, status, created_at, started_at, live) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?, 1)",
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
        .bind(rfc3339(now))
        .bind(rfc3339(now))
        .execute(&self.pool)
        .await?;
        self.session(new.owner_key_id, &id).await
    }

    /// The live walks under way (not ended, not failed): (owner, id) of each.
    pub async fn live_under_way(&self) -> Result<Vec<(i64, String)>> {
        Ok(sqlx::query_as(
            "SELECT owner_key_id, id FROM sessions s WHERE live = 1 AND status = 'running' \
             AND NOT EXISTS (SELECT 1 FROM jobs j WHERE j.session_id = s.id)",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// The number of the last batch of live session `id`, 0 before the first.
    pub async fn last_batch(&self, id: &str) -> Result<i64> {
        Ok(sqlx::query_scalar(
            "SELECT COALESCE(MAX(seq), 0) FROM live_batches WHERE session_id = ?",
        )
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await?)
    }

    /// Every batch of live session `id`, in order.
    pub async fn batches(&self, id: &str) -> Result<Vec<(i64, Vec<u8>)>> {
        Ok(sqlx::query_as(
            "SELECT seq, samples FROM live_batches WHERE session_id = ? ORDER BY seq",
        )
        .bind(id.to_string())
        .fetch_all(&self.pool)
        .await?)
    }

    /// Batch `seq` of live session `id` as stored, and the one before it (`None` where there
    /// is none), to judge a resend of `seq` by.
    pub async fn batch_and_before(
        &self,
        id: &str,
        seq: i64,
    ) -> Result<(Option<Vec<u8>>, Option<Vec<u8>>)> {
        let rows: Vec<(i64, Vec<u8>)> = sqlx::query_as(
            "SELECT seq, samples FROM live_batches WHERE session_id = ? AND seq IN (?, ?)",
        )
        .bind(id.to_string())
        .bind(seq)
        .bind(seq - 1)
        .fetch_all(&self.pool)
        .await?;
        let pick = |n: i64| rows.iter().find(|(s, _)| *s == n).map(|(_, b)| b.clone());
        Ok((pick(seq), pick(seq - 1)))
    }

    /// End live session `id`: its job is queued. Its batches stay and are its upload (read
    /// as a CSV by `Store::upload`), so that ending two hundred walks at once writes two
    /// hundred small rows, not every sample again.
    pub async fn end_live(&self, id: &str) -> Result<()> {
        let now = now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query("INSERT INTO jobs (session_id, state, run_after) VALUES (?, 'queued', ?)")
            .bind(id.to_string())
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query("UPDATE sessions SET status = 'queued', started_at = NULL WHERE id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Fail live session `id` with `error` (the filter refused its samples). Its batches
    /// stay: `/raw` gives what was accepted.
    pub async fn fail_live(&self, id: &str, error: &str) -> Result<()> {
        let _write = self.writing().await;
        sqlx::query(
            "UPDATE sessions SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
        )
        .bind(error.to_string())
        .bind(rfc3339(now_ms()))
        .bind(id.to_string())
        .execute(&self.pool)
        .await?;
        Ok(())
    }
}

/// The live batch writer's own connection. Acks wait for it, so it is kept out of the pool
/// (no acquire, no health check) and stores a group of batches in one statement: each
/// round trip to SQLite's thread is a wait for a busy runtime to poll the writer again, and
/// a group of 200 batches cost 200 of them.
#[derive(Debug)]
pub struct SqliteSink {
    conn: SqliteConnection,
    /// The store's write lock (see `SqliteStore::write`).
    write: std::sync::Arc<tokio::sync::Mutex<()>>,
}

impl SqliteStore {
    /// A connection of its own for storing live batches.
    pub async fn batch_sink(&self) -> Result<SqliteSink> {
        let mut conn = self.options.connect().await?;
        // Its commits never checkpoint: a checkpoint copies the WAL into the database and
        // syncs that, tens of milliseconds that every waiting ack would wait for too. The
        // server checkpoints from another connection instead (`SqliteStore::checkpoint`).
        sqlx::query("PRAGMA wal_autocheckpoint = 0")
            .execute(&mut conn)
            .await?;
        Ok(SqliteSink {
            conn,
            write: self.write.clone(),
        })
    }

    /// Copy what the WAL holds into the database, as far as readers allow, without waiting
    /// for them or for writers (`PASSIVE`). That alone does not bound the WAL: it starts over
    /// only when a writer begins after a checkpoint has copied it whole, which a steady stream
    /// of batch commits never allows (issue 14: 483 MB in 30 s at 200 devices, never
    /// shrinking). So once the WAL holds more than [`WAL_FRAMES`], or it was copied whole and
    /// holds more than [`WAL_FRAMES_IDLE`], it is started over and cut to nothing
    /// (`TRUNCATE`) with the write lock held: the batch writer waits for that in line, for
    /// the little the `PASSIVE` pass left to copy, rather than in SQLite's busy handler. A
    /// reader that holds the old WAL makes it give up after `CHECKPOINT_BUSY`; it is tried
    /// again at the next call.
    pub async fn checkpoint(&self) -> Result<()> {
        let (_busy, log, copied): (i64, i64, i64) =
            sqlx::query_as("PRAGMA wal_checkpoint(PASSIVE)")
                .fetch_one(&self.pool)
                .await?;
        if !(log > WAL_FRAMES || (log > WAL_FRAMES_IDLE && copied == log)) {
            return Ok(());
        }
        let _write = self.write.lock().await;
        let mut slot = self.checkpointer.lock().await;
        let conn = match &mut *slot {
            Some(c) => c,
            None => slot.insert(
                self.options
                    .clone()
                    .busy_timeout(CHECKPOINT_BUSY)
                    .connect()
                    .await?,
            ),
        };
        sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .fetch_one(conn)
            .await?;
        Ok(())
    }
}

impl BatchSink for SqliteSink {
    fn append<'a>(
        &'a mut self,
        batches: &'a [(String, i64, Vec<u8>)],
    ) -> Pin<Box<dyn Future<Output = Vec<Result<()>>> + Send + 'a>> {
        Box::pin(SqliteSink::append(self, batches))
    }
}

impl SqliteSink {
    /// Keep several batches (of any sessions) in one statement: one commit, one sync, for
    /// however many devices are streaming. Each gets its own result: if the statement fails
    /// on a constraint (a session deleted mid-walk, say), the batches are tried one by one so
    /// that only the bad one fails.
    pub async fn append(&mut self, batches: &[(String, i64, Vec<u8>)]) -> Vec<Result<()>> {
        if batches.is_empty() {
            return Vec::new();
        }
        let write = self.write.clone();
        let _write = write.lock().await;
        let mut insert =
            QueryBuilder::<Sqlite>::new("INSERT INTO live_batches (session_id, seq, samples) ");
        insert.push_values(batches, |mut row, (id, seq, samples)| {
            row.push_bind(id.as_str())
                .push_bind(*seq)
                .push_bind(samples.as_slice());
        });
        match insert.build().execute(&mut self.conn).await {
            Ok(_) => batches.iter().map(|_| Ok(())).collect(),
            Err(e) if is_constraint(&e) => self.one_by_one(batches).await,
            Err(e) => {
                let e = StoreError::from(e);
                batches.iter().map(|_| Err(e.again())).collect()
            }
        }
    }

    /// The slow path: each batch its own statement, all in one transaction.
    async fn one_by_one(&mut self, batches: &[(String, i64, Vec<u8>)]) -> Vec<Result<()>> {
        let all_fail = |e: sqlx::Error| {
            let e = StoreError::from(e);
            batches.iter().map(|_| Err(e.again())).collect()
        };
        let mut tx = match self.conn.begin().await {
            Ok(tx) => tx,
            Err(e) => return all_fail(e),
        };
        let mut results = Vec::with_capacity(batches.len());
        for (id, seq, samples) in batches {
            let r =
                sqlx::query("INSERT INTO live_batches (session_id, seq, samples) VALUES (?, ?, ?)")
                    .bind(id.as_str())
                    .bind(*seq)
                    .bind(samples.as_slice())
                    .execute(&mut *tx)
                    .await;
            results.push(r.map(|_| ()).map_err(StoreError::from));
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
