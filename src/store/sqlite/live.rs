//! Live sessions in SQLite, and the batch writer's connection (see `store::live`).

use super::SqliteStore;
use crate::store::jobs::ms;
use crate::store::sessions::new_id;
use crate::store::{
    BatchSink, LiveLease, NOT_HELD, NewBatch, NewLive, Node, Result, SessionRecord, StoreError,
    Takeover, rfc3339,
};
use sqlx::{ConnectOptions, Connection, QueryBuilder, Sqlite, SqliteConnection};
use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::pin::Pin;
use std::time::{Duration, Instant};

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
            "SELECT COALESCE(MAX(seq), 0) FROM live_batch_rows WHERE session_id = ?",
        )
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await?)
    }

    /// Every batch of live session `id`, in order.
    pub async fn batches(&self, id: &str) -> Result<Vec<(i64, Vec<u8>)>> {
        Ok(sqlx::query_as(
            "SELECT seq, samples FROM live_batch_rows WHERE session_id = ? ORDER BY seq",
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
            "SELECT seq, samples FROM live_batch_rows WHERE session_id = ? AND seq IN (?, ?)",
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
///
/// Batches are appended in arrival order and indexed by walk in passes (migration 0008), a
/// part of the walks at a time, so the key that refused a batch stored twice covers only
/// what the passes have indexed; the sink remembers the rest (each part's `tail`) until its
/// part's next pass, which enters those keys from memory.
#[derive(Debug)]
pub struct SqliteSink {
    conn: SqliteConnection,
    /// The store's write lock (see `SqliteStore::write`).
    write: std::sync::Arc<tokio::sync::Mutex<()>>,
    /// One a part (a row of `live_batch_mark`).
    parts: Vec<Part>,
    /// When the last pass ended.
    last_pass: Instant,
    /// The id of the last batch this sink stored (or found at its start).
    last_id: i64,
}

/// The batches of one part of the walks stored since its last pass.
#[derive(Debug, Default)]
struct Part {
    /// (walk, seq) of each, and its id.
    tail: HashMap<(String, i64), i64>,
    /// When the first of them was stored.
    since: Option<Instant>,
    /// Another connection stored batches since this part's last pass (their ids skipped
    /// some): its next pass reads the tail from the log, not from `tail`.
    foreign: bool,
}

/// The part of the walks that walk `id`'s batches are indexed with, of `parts`: FNV-1a of its
/// bytes (a hash fixed for good: the parts of stored batches depend on it).
fn part_of(id: &str, parts: usize) -> usize {
    let h = id.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    usize::try_from(h % parts.max(1) as u64).unwrap_or(0)
}

impl SqliteStore {
    /// A connection of its own for storing live batches. It indexes what an earlier process
    /// left unindexed first, so that every batch not in its own `tail` has its key.
    pub async fn batch_sink(&self) -> Result<SqliteSink> {
        // Its commits never checkpoint (no connection's do, `wal_autocheckpoint = 0`): a
        // checkpoint copies the WAL into the database and syncs that, tens of milliseconds
        // that every waiting ack would wait for too. The server checkpoints from another
        // connection instead (`SqliteStore::checkpoint`).
        let mut conn = self.options.connect().await?;
        // An indexing pass writes one key page per walk, read first; with SQLite's default
        // 2 MB of cache, 1,000 walks' pages did not stay between passes.
        sqlx::query(SINK_CACHE).execute(&mut conn).await?;
        let parts: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM live_batch_mark")
            .fetch_one(&mut conn)
            .await?;
        let mut sink = SqliteSink {
            conn,
            write: self.write.clone(),
            parts: (0..parts.max(1)).map(|_| Part::default()).collect(),
            last_pass: Instant::now(),
            last_id: 0,
        };
        // What an earlier process left unindexed, read from the log; nothing is written when
        // nothing is left (a server that wrote at its start made a `keys create` beside it
        // find the database busy).
        let (unindexed, last_id): (bool, i64) = sqlx::query_as(
            "SELECT COALESCE((SELECT MAX(id) FROM live_batch_log), 0) > \
             (SELECT MIN(indexed) FROM live_batch_mark), \
             COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'live_batch_log'), 0)",
        )
        .fetch_one(&mut sink.conn)
        .await?;
        sink.last_id = last_id;
        if unindexed {
            for part in 0..sink.parts.len() {
                sink.parts[part].foreign = true;
                sink.index(part).await?;
            }
        }
        Ok(sink)
    }

    /// Copy what the WAL holds into the database, as far as readers allow, without waiting
    /// for them or for writers (`PASSIVE`). That alone does not bound the WAL: it starts over
    /// only when a writer begins after a checkpoint has copied it whole, which a steady stream
    /// of batch commits never allows (issue 14: 483 MB in 30 s at 200 devices, never
    /// shrinking). So once the WAL holds more than [`WAL_FRAMES`], or it was copied whole and
    /// holds more than [`WAL_FRAMES_IDLE`], it is started over with the write lock held: the
    /// batch writer waits for that in line, for the little the `PASSIVE` pass left to copy,
    /// rather than in SQLite's busy handler. Under load (more than `WAL_FRAMES`) it starts
    /// over in place (`RESTART`: the next writer writes from the file's start, and cuts it
    /// to `JOURNAL_SIZE_LIMIT`), and once quiet it is cut to nothing (`TRUNCATE`), also the
    /// first quiet time after a start-over in place. In place rather than cut under the
    /// queue's uploads (`N=200 CLIENTS=4 scripts/queue-load.sh`, two sittings each): 6.37 and
    /// 5.98 jobs/s against 5.40 and 5.37, the server's CPU 51-56 s against 59-60 s (see the
    /// README's Live walks). A reader that holds the old WAL makes it give up after
    /// `CHECKPOINT_BUSY`; it is tried again at the next call.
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
        let kept = self.wal_kept.load(std::sync::atomic::Ordering::Relaxed);
        if !(log > WAL_FRAMES || (copied == log && (log > WAL_FRAMES_IDLE || kept))) {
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
        let in_place = log > WAL_FRAMES;
        let mode = if in_place {
            "PRAGMA wal_checkpoint(RESTART)"
        } else {
            "PRAGMA wal_checkpoint(TRUNCATE)"
        };
        let (busy, _, _): (i64, i64, i64) = sqlx::query_as(mode).fetch_one(conn).await?;
        // A cut that a reader held off (busy) is still owed.
        self.wal_kept
            .store(in_place || busy != 0, std::sync::atomic::Ordering::Relaxed);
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

    fn settle(&mut self, idle: bool) -> Pin<Box<dyn Future<Output = Result<()>> + Send + '_>> {
        Box::pin(async move {
            // The part whose tail is oldest, if any.
            let oldest = (0..self.parts.len())
                .filter_map(|p| self.parts[p].since.map(|t| (t, p)))
                .min();
            let Some((since, part)) = oldest else {
                return Ok(());
            };
            if idle {
                for part in 0..self.parts.len() {
                    if self.parts[part].since.is_some() {
                        self.index(part).await?;
                    }
                }
                return Ok(());
            }
            // One part's pass per TAIL_AGE / parts, so that the passes spread over the second
            // and each holds the commits up for a part's pages only.
            let spacing = TAIL_AGE / u32::try_from(self.parts.len()).unwrap_or(1);
            let unindexed: usize = self.parts.iter().map(|p| p.tail.len()).sum();
            let due = unindexed >= TAIL_MAX
                || (since.elapsed() >= TAIL_AGE && self.last_pass.elapsed() >= spacing);
            if due { self.index(part).await } else { Ok(()) }
        })
    }
}

/// The age of a part's oldest unindexed batch at which the writer indexes that part: a pass
/// writes each of its walks' key page once, so at 1,000 walks streaming about 1,000 pages a
/// second in all, against one page per batch (10,000 a second) when every insert entered its
/// key.
const TAIL_AGE: Duration = Duration::from_secs(1);
/// Unindexed batches at most, past which the oldest part is indexed at once: a read of a
/// walk's batches scans the tail (about 1.2 kB a batch of 20 samples: 18 MB at most), and the
/// sink remembers each one's key.
const TAIL_MAX: usize = 15_000;
/// Keys in one statement of a pass at most (three bind parameters each, padded to 8,192 rows:
/// 24,576 parameters, under SQLite's 32,766).
const KEYS_GROUP: usize = 8_000;

/// The insert of a group of batches, each only if its lease epoch is its walk's and no batch
/// of that walk and seq has been indexed: the batches as a `VALUES` list joined with the
/// leases, so the checks and the insert are one statement (and, with the write lock held,
/// nothing changes a lease between them).
///
/// The list is padded to a power of two with rows of `NULL`s, which join no lease and so are
/// never stored: the connection then prepares one statement for each of ten lengths (up to
/// the writer's group of 512) and keeps them all, where one for each group's length
/// overflowed its cache of 100 and was planned again at most commits. Planning a `VALUES`
/// list costs in its length (SQLite copies the join's terms into each of its rows,
/// `pushDownWhereTerms`, 1.5–2 % of the server's samples in `perf` at 1,000 devices).
fn fenced_insert(batches: &[(&NewBatch, usize)]) -> QueryBuilder<Sqlite> {
    let mut q = QueryBuilder::<Sqlite>::new("WITH v (session_id, seq, part, samples, epoch) AS (");
    q.push_values(padded(batches), |mut row, batch| match batch {
        Some((b, part)) => {
            row.push_bind(b.session_id.as_str())
                .push_bind(b.seq)
                .push_bind(i64::try_from(*part).unwrap_or(0))
                .push_bind(b.samples.as_slice())
                .push_bind(b.epoch);
        }
        None => {
            row.push_bind(None::<&str>)
                .push_bind(None::<i64>)
                .push_bind(None::<i64>)
                .push_bind(None::<&[u8]>)
                .push_bind(None::<i64>);
        }
    });
    q.push(
        ") INSERT INTO live_batch_log (session_id, seq, part, samples) \
         SELECT v.session_id, v.seq, v.part, v.samples FROM v JOIN live_leases l \
         ON l.session_id = v.session_id AND l.epoch = v.epoch \
         WHERE NOT EXISTS (SELECT 1 FROM live_batch_keys k \
         WHERE k.session_id = v.session_id AND k.seq = v.seq) \
         RETURNING id, session_id, seq",
    );
    q
}

/// `rows`, then `None`s up to the next power of two: the rows of a padded `VALUES` list (see
/// `fenced_insert`).
fn padded<T>(rows: &[T]) -> impl Iterator<Item = Option<&T>> {
    rows.iter()
        .map(Some)
        .chain(std::iter::repeat(None))
        .take(rows.len().next_power_of_two())
}

/// A batch refused because its walk has a batch of that seq stored.
fn stored_already(b: &NewBatch) -> StoreError {
    StoreError::Conflict(format!(
        "batch {} of live walk {} is stored already",
        b.seq, b.session_id
    ))
}

impl SqliteSink {
    /// Keep several batches (of any sessions) in one statement: one commit, one sync, for
    /// however many devices are streaming. Each gets its own result: a batch stored already
    /// fails with `Conflict`, and so does one whose walk this node no longer holds (it is not
    /// stored).
    pub async fn append(&mut self, batches: &[NewBatch]) -> Vec<Result<()>> {
        if batches.is_empty() {
            return Vec::new();
        }
        let write = self.write.clone();
        let _write = write.lock().await;
        // Repeats of the unindexed tail, and of each other, never reach the statement.
        let parts = self.parts.len();
        let in_tail = |sink: &Self, b: &NewBatch| {
            sink.parts[part_of(&b.session_id, parts)]
                .tail
                .contains_key(&(b.session_id.clone(), b.seq))
        };
        let mut seen = HashSet::new();
        let fresh: Vec<(&NewBatch, usize)> = batches
            .iter()
            .filter(|b| !in_tail(self, b) && seen.insert((b.session_id.as_str(), b.seq)))
            .map(|b| (b, part_of(&b.session_id, parts)))
            .collect();
        let stored: Vec<(i64, String, i64)> = if fresh.is_empty() {
            Vec::new()
        } else {
            match fenced_insert(&fresh)
                .build_query_as()
                .fetch_all(&mut self.conn)
                .await
            {
                Ok(stored) => stored,
                Err(e) => {
                    let e = StoreError::from(e);
                    return batches.iter().map(|_| Err(e.again())).collect();
                }
            }
        };
        // One statement's ids follow the last one's without a gap unless another connection
        // stored batches in between (another process on the file).
        let (low, high) = stored.iter().fold((i64::MAX, i64::MIN), |(lo, hi), r| {
            (lo.min(r.0), hi.max(r.0))
        });
        if !stored.is_empty() {
            let span = usize::try_from(high - low + 1).unwrap_or(0);
            if low != self.last_id + 1 || span != stored.len() {
                self.parts.iter_mut().for_each(|p| p.foreign = true);
            }
            self.last_id = high;
        }
        let mut stored: HashMap<(String, i64), i64> = stored
            .into_iter()
            .map(|(id, session, seq)| ((session, seq), id))
            .collect();
        let now = Instant::now();
        let mut results = Vec::with_capacity(batches.len());
        for b in batches {
            let key = (b.session_id.clone(), b.seq);
            let part = &mut self.parts[part_of(&b.session_id, parts)];
            // The first batch of a key that went in is stored; a repeat of it later in the
            // group finds it in the tail.
            if let Some(id) = stored.remove(&key) {
                part.since.get_or_insert(now);
                part.tail.insert(key, id);
                results.push(Ok(()));
                continue;
            }
            let repeat = part.tail.contains_key(&key);
            // Not stored by this call: a repeat (of the tail, of this group, or of an indexed
            // batch), or a walk not held. The key says which; few batches come this way.
            results.push(if repeat {
                Err(stored_already(b))
            } else {
                match self.indexed(b).await {
                    Ok(true) => Err(stored_already(b)),
                    Ok(false) => Err(StoreError::Conflict(NOT_HELD.into())),
                    Err(e) => Err(e),
                }
            });
        }
        results
    }

    /// Whether batch `b`'s walk has a batch of its seq indexed.
    async fn indexed(&mut self, b: &NewBatch) -> Result<bool> {
        Ok(sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM live_batch_keys WHERE session_id = ? AND seq = ?)",
        )
        .bind(b.session_id.as_str())
        .bind(b.seq)
        .fetch_one(&mut self.conn)
        .await?)
    }

    /// One indexing pass over part `part` of the walks: every batch of theirs past its
    /// `live_batch_mark.indexed` gets its key, walk by walk in order (so each walk's key page
    /// is written once). The keys come from the sink's memory of what it stored: read back
    /// from the log, the batches' pages were read again from the file (likely because SQLite
    /// discards a connection's page cache once another connection has written), about 25 µs
    /// a batch, 100-240 ms a pass at 1,000 devices. From the log only when another connection
    /// may have stored some too.
    /// A deleted walk's batches are gone already (its trigger in migration 0008) and get no
    /// key. If two batches of one walk and seq ever reached the log (two sinks on one file,
    /// each holding a different epoch's lease: the fencing forbids it), the first is kept and
    /// the other is never read.
    async fn index(&mut self, part: usize) -> Result<()> {
        let write = self.write.clone();
        let _write = write.lock().await;
        let p = i64::try_from(part).unwrap_or(0);
        // The write lock at once: a transaction that reads first and then writes fails at
        // once (`SQLITE_BUSY`, no busy wait) if another process wrote in between.
        let mut tx = self.conn.begin_with("BEGIN IMMEDIATE").await?;
        if self.parts[part].foreign {
            let (mark, top): (i64, Option<i64>) = sqlx::query_as(
                "SELECT indexed, (SELECT MAX(id) FROM live_batch_log) FROM live_batch_mark \
                 WHERE part = ?",
            )
            .bind(p)
            .fetch_one(&mut *tx)
            .await?;
            let top = top.unwrap_or(0);
            if top > mark {
                sqlx::query(
                    "INSERT OR IGNORE INTO live_batch_keys (session_id, seq, batch_id) \
                     SELECT session_id, seq, id FROM live_batch_log \
                     WHERE id > ?1 AND id <= ?2 AND part = ?3 ORDER BY session_id, seq, id",
                )
                .bind(mark)
                .bind(top)
                .bind(p)
                .execute(&mut *tx)
                .await?;
            }
            self.last_id = self.last_id.max(top);
        } else {
            let mut keys: Vec<(&(String, i64), &i64)> = self.parts[part].tail.iter().collect();
            keys.sort_unstable();
            for group in keys.chunks(KEYS_GROUP) {
                let mut q = QueryBuilder::<Sqlite>::new("WITH v (session_id, seq, batch_id) AS (");
                // Padded to a power of two with rows of `NULL`s, which name no session and
                // are never stored, for the reason `fenced_insert` gives: a pass's length is
                // new each time (1,200–1,900 keys at 1,000 devices, eight passes a second),
                // and each was planned anew.
                q.push_values(padded(group), |mut row, key| match key {
                    Some(((session, seq), id)) => {
                        row.push_bind(session.as_str())
                            .push_bind(*seq)
                            .push_bind(**id);
                    }
                    None => {
                        row.push_bind(None::<&str>)
                            .push_bind(None::<i64>)
                            .push_bind(None::<i64>);
                    }
                });
                q.push(
                    ") INSERT OR IGNORE INTO live_batch_keys (session_id, seq, batch_id) \
                     SELECT session_id, seq, batch_id FROM v WHERE EXISTS \
                     (SELECT 1 FROM sessions s WHERE s.id = v.session_id) \
                     ORDER BY session_id, seq",
                );
                q.build().execute(&mut *tx).await?;
            }
        }
        sqlx::query("UPDATE live_batch_mark SET indexed = MAX(indexed, ?) WHERE part = ?")
            .bind(self.last_id)
            .bind(p)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.parts[part] = Part::default();
        self.last_pass = Instant::now();
        Ok(())
    }
}
