//! Live sessions: created by a device's `start`, fed batch by batch, ended with a job like
//! any other session. A batch is acknowledged only once its insert has committed. The batches
//! stay: they are the session's upload (`Store::upload` and `/raw` read them as a CSV), so
//! ending a walk writes no sample again. (Walks ended before this kept a copy in `uploads`,
//! which is read first.)

use super::sessions::SessionRow;
use super::{Result, Store, StoreError, now_ms, rfc3339};
use sqlx::{ConnectOptions, Connection, QueryBuilder, Sqlite, SqliteConnection};

/// WAL frames (pages, 4 KiB by default: 8 MiB) past which `checkpoint` starts the WAL over.
const WAL_FRAMES: i64 = 2048;
/// WAL frames past which a WAL copied whole is started over: after a load, it shrinks.
const WAL_FRAMES_IDLE: i64 = 256;
/// How long the WAL's restart waits for readers of the old WAL.
const CHECKPOINT_BUSY: std::time::Duration = std::time::Duration::from_millis(200);

/// What a live session starts with (as an upload's [`super::NewSession`], without a body).
#[derive(Debug, Clone)]
pub struct NewLive {
    pub owner_key_id: i64,
    pub name: Option<String>,
    pub device: Option<String>,
    pub settings: String,
    pub params: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
}

impl Store {
    /// A new live session, stored as `running` with no job, which the API shows as `live`
    /// (see `sessions::STATUS`): the job is queued when the walk ends.
    pub async fn create_live(&self, new: NewLive) -> Result<SessionRow> {
        let id = super::sessions::new_id()?;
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

    /// `owner`'s live session `id` that has not ended yet; `NotFound` otherwise.
    pub async fn open_live(&self, owner: i64, id: &str) -> Result<SessionRow> {
        let row = self.session(owner, id).await?;
        if row.status == "live" {
            Ok(row)
        } else {
            Err(StoreError::NotFound)
        }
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

    /// A live session's upload: its stored batches as a canonical CSV in the units `start`
    /// declared (numbers written as the shortest text that reads back the same); `None` for
    /// a session without batches (an upload's, or a walk that got none).
    pub(super) async fn live_upload(&self, id: &str) -> Result<Option<Vec<u8>>> {
        let batches = self.batches(id).await?;
        if batches.is_empty() {
            return Ok(None);
        }
        // An hour's walk is 720,000 rows to format: not on the runtime's threads.
        let csv = tokio::task::spawn_blocking(move || {
            use std::fmt::Write;
            let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
            for (_, blob) in batches {
                for r in decode(&blob) {
                    let _ = writeln!(
                        csv,
                        "{},{},{},{},{},{},{}",
                        r[0], r[1], r[2], r[3], r[4], r[5], r[6]
                    );
                }
            }
            csv.into_bytes()
        })
        .await
        .map_err(|e| StoreError::Other(e.to_string().into()))?;
        Ok(Some(csv))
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
pub struct BatchSink {
    conn: SqliteConnection,
    /// The store's write lock (see `Store::write`).
    write: std::sync::Arc<tokio::sync::Mutex<()>>,
}

impl Store {
    /// A connection of its own for storing live batches.
    pub async fn batch_sink(&self) -> Result<BatchSink> {
        let mut conn = self.options.connect().await?;
        // Its commits never checkpoint: a checkpoint copies the WAL into the database and
        // syncs that, tens of milliseconds that every waiting ack would wait for too. The
        // server checkpoints from another connection instead (`Store::checkpoint`).
        sqlx::query("PRAGMA wal_autocheckpoint = 0")
            .execute(&mut conn)
            .await?;
        Ok(BatchSink {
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

impl BatchSink {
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

/// Values per stored sample: t, ax, ay, az, gx, gy, gz.
const ROW: usize = 7;

/// Rows as little-endian f64 septuples, as `live_batches.samples` holds them.
pub fn encode(rows: &[[f64; ROW]]) -> Vec<u8> {
    rows.iter()
        .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

pub fn decode(blob: &[u8]) -> Vec<[f64; ROW]> {
    blob.chunks_exact(8 * ROW)
        .map(|c| {
            let mut row = [0.0; ROW];
            for (v, b) in row.iter_mut().zip(c.chunks_exact(8)) {
                let mut a = [0u8; 8];
                a.copy_from_slice(b);
                *v = f64::from_le_bytes(a);
            }
            row
        })
        .collect()
}
