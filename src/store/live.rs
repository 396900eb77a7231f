//! Live sessions: created by a device's `start`, fed batch by batch, ended into an upload and
//! a job like any other session. A batch is acknowledged only once its insert has committed.

use super::sessions::SessionRow;
use super::{Result, Store, StoreError, now_ms, rfc3339};
use sqlx::{ConnectOptions, Connection, QueryBuilder, Sqlite, SqliteConnection};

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
    /// A new live session, `running` (the walk is being processed as it comes) with no job:
    /// the job is queued when the walk ends.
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
        let live: i64 = sqlx::query_scalar("SELECT live FROM sessions WHERE id = ?")
            .bind(id.to_string())
            .fetch_one(&self.pool)
            .await?;
        if live == 1 && row.status == "running" && !self.has_upload(id).await? {
            Ok(row)
        } else {
            Err(StoreError::NotFound)
        }
    }

    /// The live walks under way (not ended, not failed): (owner, id) of each.
    pub async fn live_under_way(&self) -> Result<Vec<(i64, String)>> {
        Ok(sqlx::query_as(
            "SELECT owner_key_id, id FROM sessions s WHERE live = 1 AND status = 'running' \
             AND NOT EXISTS (SELECT 1 FROM uploads u WHERE u.session_id = s.id)",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    async fn has_upload(&self, id: &str) -> Result<bool> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM uploads WHERE session_id = ?")
            .bind(id.to_string())
            .fetch_one(&self.pool)
            .await?;
        Ok(n > 0)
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

    /// End live session `id`: its batches become the upload `body` (they go), and its job is
    /// queued, in one transaction.
    pub async fn end_live(&self, id: &str, body: Vec<u8>) -> Result<()> {
        let now = now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query("INSERT INTO uploads (session_id, body) VALUES (?, ?)")
            .bind(id.to_string())
            .bind(body)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM live_batches WHERE session_id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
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

    /// Fail live session `id` with `error` (the filter refused its samples). With `upload`
    /// (its batches up to `seq` as a CSV), that becomes the session's upload, as at an end,
    /// so that `/raw` gives what was accepted; those batches go.
    pub async fn fail_live(
        &self,
        id: &str,
        error: &str,
        upload: Option<(Vec<u8>, i64)>,
    ) -> Result<()> {
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "UPDATE sessions SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
        )
        .bind(error.to_string())
        .bind(rfc3339(now_ms()))
        .bind(id.to_string())
        .execute(&mut *tx)
        .await?;
        if let Some((body, seq)) = upload {
            sqlx::query("INSERT INTO uploads (session_id, body) VALUES (?, ?)")
                .bind(id.to_string())
                .bind(body)
                .execute(&mut *tx)
                .await?;
            sqlx::query("DELETE FROM live_batches WHERE session_id = ? AND seq <= ?")
                .bind(id.to_string())
                .bind(seq)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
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
    /// for them or for writers (`PASSIVE`); the next writer then starts the WAL over.
    pub async fn checkpoint(&self) -> Result<()> {
        sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
            .execute(&self.pool)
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
                let msg = e.to_string();
                batches
                    .iter()
                    .map(|_| Err(StoreError::Other(msg.clone().into())))
                    .collect()
            }
        }
    }

    /// The slow path: each batch its own statement, all in one transaction.
    async fn one_by_one(&mut self, batches: &[(String, i64, Vec<u8>)]) -> Vec<Result<()>> {
        let all_fail = |e: sqlx::Error| {
            let msg = e.to_string();
            batches
                .iter()
                .map(|_| Err(StoreError::Other(msg.clone().into())))
                .collect()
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
