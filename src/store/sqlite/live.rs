//! Live sessions in SQLite, and the batch writer's connection (see `store::live`).

use super::SqliteStore;
use crate::store::jobs::ms;
use crate::store::live::fenced_results;
use crate::store::sessions::new_id;
use crate::store::{
    BatchSink, LiveLease, NOT_HELD, NewBatch, NewLive, Node, Result, SessionRecord, StoreError,
    Takeover, rfc3339,
};
use sqlx::{ConnectOptions, Connection, QueryBuilder, Sqlite, SqliteConnection};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// Leases renewed in one statement at most (two bind parameters each, well under SQLite's
/// 32,766).
const RENEW_GROUP: usize = 4096;

/// The batch writer's page cache, 32 MiB (negative: KiB): the index pages of a few thousand
/// walks under way (one 4 KiB leaf each, and the table's last pages), with room to spare.
const SINK_CACHE: &str = "PRAGMA cache_size = -32768";

/// WAL frames (pages, 4 KiB by default: 8 MiB) past which `checkpoint` starts the WAL over.
const WAL_FRAMES: i64 = 2048;
/// WAL frames past which a WAL copied whole is started over: after a load, it shrinks.
const WAL_FRAMES_IDLE: i64 = 256;
/// `PASSIVE` passes at most in one `checkpoint` before the WAL is started over.
const CHECKPOINT_PASSES: u32 = 4;
/// How long the WAL's restart waits for readers of the old WAL.
const CHECKPOINT_BUSY: std::time::Duration = std::time::Duration::from_millis(200);

impl SqliteStore {
    /// A new live session, stored as `running` with no job, which the API shows as `live`
    /// (see `sessions::STATUS`): the job is queued when the walk ends.
    pub async fn create_live(&self, new: NewLive) -> Result<SessionRecord> {
        let id = new_id(self.clock.now_ms())?;
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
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
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO live_leases (session_id, node, url, epoch, expires_at) \
             VALUES (?, ?, ?, 1, ?)",
        )
        .bind(id.clone())
        .bind(new.holder.id)
        .bind(new.holder.url)
        .bind(now.saturating_add(ms(new.lease)))
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        drop(_write);
        self.session(new.owner_key_id, &id).await
    }

    /// Take live walk `id` over for `node` (see `Backend::take_live`). One writer at a time
    /// (the write lock), so the check that the walk is under way and the new epoch are one
    /// step, and no batch insert is between them.
    pub async fn take_live(&self, id: &str, node: &Node, lease: Duration) -> Result<Takeover> {
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        let under_way: bool = sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM sessions s WHERE id = ? AND live = 1 \
             AND status = 'running' AND NOT EXISTS (SELECT 1 FROM jobs j WHERE j.session_id = s.id))",
        )
        .bind(id.to_string())
        .fetch_one(&mut *tx)
        .await?;
        if !under_way {
            return Err(StoreError::NotFound);
        }
        let before: Option<(String, String, i64, i64)> = sqlx::query_as(
            "SELECT node, url, epoch, expires_at FROM live_leases WHERE session_id = ?",
        )
        .bind(id.to_string())
        .fetch_optional(&mut *tx)
        .await?;
        let epoch = before.as_ref().map_or(1, |b| b.2 + 1);
        sqlx::query(
            "INSERT INTO live_leases (session_id, node, url, epoch, expires_at) \
             VALUES (?1, ?2, ?3, ?4, ?5) ON CONFLICT (session_id) DO UPDATE SET \
             node = ?2, url = ?3, epoch = ?4, expires_at = ?5",
        )
        .bind(id.to_string())
        .bind(node.id.clone())
        .bind(node.url.clone())
        .bind(epoch)
        .bind(now.saturating_add(ms(lease)))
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
    }

    /// Extend epoch `epoch`'s lease of walk `id`; false if it is not that epoch's any more.
    pub async fn renew_live(&self, id: &str, epoch: i64, lease: Duration) -> Result<bool> {
        let until = self.clock.now_ms().saturating_add(ms(lease));
        let _write = self.writing().await;
        let done =
            sqlx::query("UPDATE live_leases SET expires_at = ? WHERE session_id = ? AND epoch = ?")
                .bind(until)
                .bind(id.to_string())
                .bind(epoch)
                .execute(&self.pool)
                .await?;
        Ok(done.rows_affected() == 1)
    }

    /// Extend every `(id, epoch)` lease of `held` still of that epoch, a group of walks per
    /// statement (one write, one sync); which were (see `Backend::renew_lives`).
    pub async fn renew_lives(&self, held: &[(String, i64)], lease: Duration) -> Result<Vec<bool>> {
        let until = self.clock.now_ms().saturating_add(ms(lease));
        let mut renewed = std::collections::HashSet::new();
        if !held.is_empty() {
            let _write = self.writing().await;
            let mut tx = self.pool.begin().await?;
            for group in held.chunks(RENEW_GROUP) {
                let mut q = QueryBuilder::<Sqlite>::new("UPDATE live_leases SET expires_at = ");
                q.push_bind(until)
                    .push(" WHERE (session_id, epoch) IN (VALUES ");
                let mut rows = q.separated(", ");
                for (id, epoch) in group {
                    rows.push("(")
                        .push_bind_unseparated(id.as_str())
                        .push_unseparated(", ")
                        .push_bind_unseparated(*epoch)
                        .push_unseparated(")");
                }
                q.push(") RETURNING session_id, epoch");
                let got: Vec<(String, i64)> = q.build_query_as().fetch_all(&mut *tx).await?;
                renewed.extend(got);
            }
            tx.commit().await?;
        }
        Ok(held
            .iter()
            .map(|(id, epoch)| renewed.contains(&(id.clone(), *epoch)))
            .collect())
    }

    /// Who holds walk `id`, if anyone.
    pub async fn live_lease(&self, id: &str) -> Result<Option<LiveLease>> {
        let row: Option<(String, String, i64, i64)> = sqlx::query_as(
            "SELECT node, url, epoch, expires_at FROM live_leases WHERE session_id = ?",
        )
        .bind(id.to_string())
        .fetch_optional(&self.pool)
        .await?;
        Ok(row.map(|(id, url, epoch, expires_ms)| LiveLease {
            node: Node { id, url },
            epoch,
            expires_ms,
        }))
    }

    /// Keep a watch ticket (see `Backend::create_ticket`).
    pub async fn create_ticket(
        &self,
        hash: &str,
        owner: i64,
        session: &str,
        ttl: Duration,
        max_per_owner: usize,
    ) -> Result<()> {
        let now = self.clock.now_ms();
        let keep = i64::try_from(max_per_owner.saturating_sub(1)).unwrap_or(i64::MAX);
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query("DELETE FROM live_tickets WHERE expires_at <= ?")
            .bind(now)
            .execute(&mut *tx)
            .await?;
        sqlx::query(
            "DELETE FROM live_tickets WHERE owner_key_id = ?1 AND ticket_hash NOT IN \
             (SELECT ticket_hash FROM live_tickets WHERE owner_key_id = ?1 \
              ORDER BY expires_at DESC LIMIT ?2)",
        )
        .bind(owner)
        .bind(keep)
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "INSERT INTO live_tickets (ticket_hash, owner_key_id, session_id, expires_at) \
             VALUES (?, ?, ?, ?)",
        )
        .bind(hash.to_string())
        .bind(owner)
        .bind(session.to_string())
        .bind(now.saturating_add(ms(ttl)))
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Use up a watch ticket: its (owner, session) if it was good.
    pub async fn redeem_ticket(&self, hash: &str) -> Result<Option<(i64, String)>> {
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let row: Option<(i64, String, i64)> = sqlx::query_as(
            "DELETE FROM live_tickets WHERE ticket_hash = ? \
             RETURNING owner_key_id, session_id, expires_at",
        )
        .bind(hash.to_string())
        .fetch_optional(&self.pool)
        .await?;
        Ok(row
            .filter(|(_, _, expires)| *expires > now)
            .map(|(owner, session, _)| (owner, session)))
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
    pub async fn end_live(&self, id: &str, epoch: i64) -> Result<()> {
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        release(&mut tx, id, epoch).await?;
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
    pub async fn fail_live(&self, id: &str, epoch: i64, error: &str) -> Result<()> {
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        release(&mut tx, id, epoch).await?;
        sqlx::query(
            "UPDATE sessions SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
        )
        .bind(error.to_string())
        .bind(rfc3339(self.clock.now_ms()))
        .bind(id.to_string())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }
}

/// Drop epoch `epoch`'s lease of walk `id`, in `tx`: `Conflict` if the walk's lease is not
/// that epoch's (another node took it over).
async fn release(tx: &mut sqlx::Transaction<'_, Sqlite>, id: &str, epoch: i64) -> Result<()> {
    let gone = sqlx::query("DELETE FROM live_leases WHERE session_id = ? AND epoch = ?")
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
        // Its commits never checkpoint (no connection's do, `wal_autocheckpoint = 0`): a
        // checkpoint copies the WAL into the database and syncs that, tens of milliseconds
        // that every waiting ack would wait for too. The server checkpoints from another
        // connection instead (`SqliteStore::checkpoint`).
        let mut conn = self.options.connect().await?;
        // Every batch inserts into the (session_id, seq) index at its walk's place, so a
        // group touches one index page per walk; with SQLite's default 2 MB of cache, 1,000
        // walks' pages did not stay, and each insert read its page again (10,000 reads in
        // 5 s at 1,000 devices).
        sqlx::query(SINK_CACHE).execute(&mut conn).await?;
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
        // PASSIVE passes until little is left to copy (or `CHECKPOINT_PASSES`): what one pass
        // leaves is what the writer added while it copied (the WAL grew 20-40 MB a second at
        // 1,000 devices), and the `TRUNCATE` below copies that with the write lock held,
        // every ack waiting.
        let mut passes = 0;
        let (log, copied) = loop {
            let (_busy, log, copied): (i64, i64, i64) =
                sqlx::query_as("PRAGMA wal_checkpoint(PASSIVE)")
                    .fetch_one(&self.pool)
                    .await?;
            passes += 1;
            if log - copied <= WAL_FRAMES_IDLE || passes >= CHECKPOINT_PASSES {
                break (log, copied);
            }
        };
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
        batches: &'a [NewBatch],
    ) -> Pin<Box<dyn Future<Output = Vec<Result<()>>> + Send + 'a>> {
        Box::pin(SqliteSink::append(self, batches))
    }
}

/// The insert of a group of batches, each only if its lease epoch is its walk's: the
/// batches as a `VALUES` list joined with the leases, so the check and the insert are one
/// statement (and, with the write lock held, nothing changes a lease between them).
fn fenced_insert(batches: &[NewBatch]) -> QueryBuilder<Sqlite> {
    let mut q = QueryBuilder::<Sqlite>::new("WITH v (session_id, seq, samples, epoch) AS (");
    q.push_values(batches, |mut row, b| {
        row.push_bind(b.session_id.as_str())
            .push_bind(b.seq)
            .push_bind(b.samples.as_slice())
            .push_bind(b.epoch);
    });
    q.push(
        ") INSERT INTO live_batches (session_id, seq, samples) \
         SELECT v.session_id, v.seq, v.samples FROM v JOIN live_leases l \
         ON l.session_id = v.session_id AND l.epoch = v.epoch WHERE true \
         RETURNING session_id, seq",
    );
    q
}

impl SqliteSink {
    /// Keep several batches (of any sessions) in one statement: one commit, one sync, for
    /// however many devices are streaming. Each gets its own result: a batch whose walk this
    /// node no longer holds is not stored; if the statement fails on a constraint, the
    /// batches are tried one by one so that only the bad one fails.
    pub async fn append(&mut self, batches: &[NewBatch]) -> Vec<Result<()>> {
        if batches.is_empty() {
            return Vec::new();
        }
        let write = self.write.clone();
        let _write = write.lock().await;
        let stored: std::result::Result<Vec<(String, i64)>, _> = fenced_insert(batches)
            .build_query_as()
            .fetch_all(&mut self.conn)
            .await;
        match stored {
            Ok(stored) => fenced_results(batches, &stored),
            Err(e) if is_constraint(&e) => self.one_by_one(batches).await,
            Err(e) => {
                let e = StoreError::from(e);
                batches.iter().map(|_| Err(e.again())).collect()
            }
        }
    }

    /// The slow path: each batch its own statement, all in one transaction.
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
            let one = std::slice::from_ref(b);
            let r: std::result::Result<Vec<(String, i64)>, _> = fenced_insert(one)
                .build_query_as()
                .fetch_all(&mut *tx)
                .await;
            results.push(match r {
                Ok(stored) => fenced_results(one, &stored).remove(0),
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
