//! Sessions (one uploaded walk each), their raw uploads and their results, in SQLite.

use super::SqliteStore;
use crate::store::sessions::{COLUMNS, STATUS, SessionRow, id_prefix, new_id, records};
use crate::store::{
    Created, Idempotency, JobState, NewSession, Raw, Reprocess, Result, SessionFilter,
    SessionRecord, SessionStatus, StoreError, Upload, blobs, jobs, live, rfc3339,
};

impl SqliteStore {
    /// Store session `new` with its upload in blob `blob`, and its job, in one transaction:
    /// once this returns, the upload survives a crash and will be processed. Two uploads
    /// racing with one idempotency key meet at the unique index; the loser replays.
    pub async fn insert_session(&self, new: &NewSession, blob: i64) -> Result<Created> {
        let id = new_id(self.clock.now_ms())?;
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        let (key, hash) = match &new.idempotency {
            Some(i) => (Some(i.key.clone()), Some(i.request_hash.clone())),
            None => (None, None),
        };
        let inserted = sqlx::query(
            "INSERT INTO sessions (id, owner_key_id, name, device, settings, params, \
             latitude_deg, longitude_deg, height_m, status, created_at, idempotency_key, \
             request_hash) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'queued', ?, ?, ?)",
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
            // Rolled back here, not by the drop: a dropped transaction's rollback is only
            // queued on its connection's thread, and the next writer, let in as this one
            // returns, would find its lock still held.
            tx.rollback().await?;
            return match (StoreError::from(e), &new.idempotency) {
                (StoreError::Conflict(_), Some(i)) => self
                    .idempotent(new.owner_key_id, i)
                    .await?
                    .ok_or_else(|| StoreError::Other("idempotency key conflict vanished".into())),
                (e, _) => Err(e),
            };
        }
        sqlx::query(
            "INSERT INTO uploads (session_id, body, reference, body_blob) VALUES (?, X'', ?, ?)",
        )
        .bind(id.clone())
        .bind(new.reference.clone())
        .bind(blob)
        .execute(&mut *tx)
        .await?;
        sqlx::query("INSERT INTO jobs (session_id, state, run_after) VALUES (?, 'queued', ?)")
            .bind(id.clone())
            .bind(now)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Created::New(self.session_by_id(&id).await?))
    }

    /// The session an earlier upload with this idempotency key made, if any.
    pub async fn idempotent(&self, owner: i64, i: &Idempotency) -> Result<Option<Created>> {
        let earlier: Option<(String, Option<String>)> = sqlx::query_as(
            "SELECT id, request_hash FROM sessions WHERE owner_key_id = ? AND idempotency_key = ?",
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
    }

    /// Queue `owner`'s session `id` again with new settings: its results go, its job starts
    /// over with no attempts used. A session being processed is refused with `Conflict`, as
    /// delete is; one that is still queued just takes the new settings.
    pub async fn reprocess(&self, owner: i64, id: &str, new: Reprocess) -> Result<SessionRecord> {
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        // A live walk that stopped before its first batch has nothing to run again.
        let empty_live: Option<bool> = sqlx::query_scalar(
            "SELECT live = 1 AND status = 'failed' AND NOT EXISTS (SELECT 1 FROM live_batch_rows b \
             WHERE b.session_id = s.id) FROM sessions s WHERE id = ? AND owner_key_id = ?",
        )
        .bind(id.to_string())
        .bind(owner)
        .fetch_optional(&mut *tx)
        .await?;
        if empty_live == Some(true) {
            return Err(StoreError::Conflict(format!(
                "session {id} is a live walk that stopped before its first batch: it has no \
                 samples to process"
            )));
        }
        let updated = sqlx::query(
            "UPDATE sessions SET name = ?, device = ?, settings = ?, params = ?, \
             latitude_deg = ?, longitude_deg = ?, \
             height_m = ?, status = 'queued', error = NULL, metrics = NULL, started_at = NULL, \
             finished_at = NULL, runs = runs + 1 \
             WHERE id = ? AND owner_key_id = ? AND status <> 'running'",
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
            // The `UPDATE` took the write lock though it changed nothing: let it go before
            // the write gate does (see `insert_session`).
            tx.rollback().await?;
            let row = self.session(owner, id).await?;
            return Err(StoreError::Conflict(if row.status == SessionStatus::Live {
                format!(
                    "session {id} is live: its device is still streaming it; reprocess it once \
                     the walk has ended"
                )
            } else {
                format!(
                    "session {id} is being processed; reprocess it once its status is done or \
                     failed"
                )
            }));
        }
        sqlx::query("DELETE FROM results WHERE session_id = ?")
            .bind(id.to_string())
            .execute(&mut *tx)
            .await?;
        // A live walk that failed while it streamed (the filter gave up, its device
        // cancelled it) never had a job: it gets one here, and runs from its stored batches
        // as an ended walk does. Without it the session stayed queued for ever.
        sqlx::query(
            "INSERT INTO jobs (session_id, state, run_after) VALUES (?, 'queued', ?) \
             ON CONFLICT (session_id) DO UPDATE SET state = 'queued', attempts = 0, \
             run_after = excluded.run_after, lease_until = NULL, last_error = NULL",
        )
        .bind(id.to_string())
        .bind(now)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        self.session_by_id(id).await
    }

    /// Jobs by state, for `/metrics`: every state, zero included.
    pub async fn job_counts(&self) -> Result<Vec<(JobState, i64)>> {
        let rows: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                .fetch_all(&self.pool)
                .await?;
        Ok(jobs::counts(&rows))
    }

    async fn session_by_id(&self, id: &str) -> Result<SessionRecord> {
        let row: SessionRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM sessions WHERE id = ?",
            *COLUMNS
        )))
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await?;
        row.try_into()
    }

    /// Session `id` of `owner`: `NotFound` for another owner's, exactly as for a missing one.
    pub async fn session(&self, owner: i64, id: &str) -> Result<SessionRecord> {
        let row: SessionRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM sessions WHERE id = ? AND owner_key_id = ?",
            *COLUMNS
        )))
        .bind(id.to_string())
        .bind(owner)
        .fetch_one(&self.pool)
        .await?;
        row.try_into()
    }

    /// `owner`'s sessions, newest first.
    pub async fn sessions(&self, owner: i64, filter: &SessionFilter) -> Result<Vec<SessionRecord>> {
        let rows: Vec<SessionRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "SELECT {} FROM sessions WHERE owner_key_id = ? \
             AND (?2 IS NULL OR {STATUS} = ?2) AND (?3 IS NULL OR id < ?3) \
             AND (?5 IS NULL OR device = ?5) AND (?6 IS NULL OR name = ?6) \
             AND (?7 IS NULL OR id >= ?7) AND (?8 IS NULL OR id < ?8) \
             ORDER BY id DESC LIMIT ?4",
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
    }

    /// The settings JSON of session `id` (for the worker: no owner check).
    pub async fn session_settings(&self, id: &str) -> Result<String> {
        Ok(
            sqlx::query_scalar("SELECT settings FROM sessions WHERE id = ?")
                .bind(id.to_string())
                .fetch_one(&self.pool)
                .await?,
        )
    }

    /// The raw upload of session `id` and its reference track (for the worker: no owner
    /// check).
    pub async fn upload(&self, id: &str) -> Result<Upload> {
        // body, reference, body_blob, the blob's size.
        type Row = (Vec<u8>, Option<Vec<u8>>, Option<i64>, Option<i64>);
        let row: Option<Row> = sqlx::query_as(
            "SELECT u.body, u.reference, u.body_blob, b.size FROM uploads u \
             LEFT JOIN blobs b ON b.id = u.body_blob WHERE u.session_id = ?",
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
    }

    /// Was a reference track uploaded with session `id`?
    pub async fn has_reference(&self, id: &str) -> Result<bool> {
        let n: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM uploads WHERE session_id = ? AND reference IS NOT NULL",
        )
        .bind(id.to_string())
        .fetch_one(&self.pool)
        .await?;
        Ok(n > 0)
    }

    /// The raw upload of `owner`'s session `id`, byte for byte: where its chunks are, or
    /// (stored before chunks, or a live walk's) the body itself.
    pub async fn owned_upload(&self, owner: i64, id: &str) -> Result<Raw> {
        // The blob's id and size first: a body stored whole is read only if there is no blob.
        let row: Option<(Option<i64>, Option<i64>)> = sqlx::query_as(
            "SELECT u.body_blob, b.size FROM uploads u JOIN sessions s ON s.id = u.session_id \
             LEFT JOIN blobs b ON b.id = u.body_blob WHERE s.id = ? AND s.owner_key_id = ?",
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
                    sqlx::query_scalar("SELECT body FROM uploads WHERE session_id = ?")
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
    }

    /// Delete `owner`'s session `id` and everything stored for it (upload, results, job and
    /// live batches go with it: `ON DELETE CASCADE`). A session being processed is refused
    /// with `Conflict`: its worker would otherwise write results for a session that no longer
    /// exists. A live walk is deleted (its caller closes its sockets first). One statement, so
    /// a worker cannot claim the job between the check and the delete.
    ///
    /// The upload's file goes after the commit (`drain_files`); one not removed then (an
    /// error is logged) is removed by the next drain or start.
    pub async fn delete_session(&self, owner: i64, id: &str) -> Result<()> {
        let done = {
            let _write = self.writing().await;
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "DELETE FROM sessions WHERE id = ? AND owner_key_id = ? \
                 AND {STATUS} <> 'running'"
            )))
            .bind(id.to_string())
            .bind(owner)
            .execute(&self.pool)
            .await?
        };
        if done.rows_affected() == 1 {
            self.drain_files_or_warn().await;
            return Ok(());
        }
        // Nothing deleted: missing (or another owner's), or running.
        self.session(owner, id).await?;
        Err(StoreError::Conflict(format!(
            "session {id} is being processed; delete it once its status is done or failed"
        )))
    }

    /// The stored results of `owner`'s session `id`: the point blob and the footfalls JSON.
    /// `NotFound` until the session is done.
    pub async fn results(&self, owner: i64, id: &str) -> Result<(Vec<u8>, String)> {
        let row: Option<(Vec<u8>, String)> = sqlx::query_as(
            "SELECT r.points, r.footfalls FROM results r JOIN sessions s ON s.id = r.session_id \
             WHERE s.id = ? AND s.owner_key_id = ?",
        )
        .bind(id.to_string())
        .bind(owner)
        .fetch_optional(&self.pool)
        .await?;
        row.ok_or(StoreError::NotFound)
    }

    /// The stored bias series (JSON) of `owner`'s session `id`: `NotFound` until the session
    /// is done, `None` for results stored before the series were kept.
    pub async fn biases(&self, owner: i64, id: &str) -> Result<Option<String>> {
        let row: Option<(Option<String>,)> = sqlx::query_as(
            "SELECT r.biases FROM results r JOIN sessions s ON s.id = r.session_id \
             WHERE s.id = ? AND s.owner_key_id = ?",
        )
        .bind(id.to_string())
        .bind(owner)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|(b,)| b).ok_or(StoreError::NotFound)
    }
}
