//! Live sessions: created by a device's `start`, fed batch by batch, ended into an upload and
//! a job like any other session. A batch is acknowledged only once its insert has committed.

use super::sessions::SessionRow;
use super::{Result, Store, StoreError, now_ms, rfc3339};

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

    /// Fail live session `id` with `error` (the filter refused its samples).
    pub async fn fail_live(&self, id: &str, error: &str) -> Result<()> {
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

impl Store {
    /// Keep several batches (of any sessions) in one transaction: one commit, one sync, for
    /// however many devices are streaming. Each gets its own result: a batch that breaks a
    /// constraint (its session deleted, say) fails alone.
    pub async fn append_batches(&self, batches: &[(String, i64, Vec<u8>)]) -> Vec<Result<()>> {
        let mut results: Vec<Result<()>> = Vec::with_capacity(batches.len());
        let mut tx = match self.pool.begin().await {
            Ok(tx) => tx,
            Err(e) => {
                let msg = e.to_string();
                return batches
                    .iter()
                    .map(|_| Err(StoreError::Other(msg.clone().into())))
                    .collect();
            }
        };
        for (id, seq, samples) in batches {
            let r =
                sqlx::query("INSERT INTO live_batches (session_id, seq, samples) VALUES (?, ?, ?)")
                    .bind(id.clone())
                    .bind(*seq)
                    .bind(samples.clone())
                    .execute(&mut *tx)
                    .await;
            results.push(r.map(|_| ()).map_err(StoreError::from));
        }
        if let Err(e) = tx.commit().await {
            let msg = e.to_string();
            return batches
                .iter()
                .map(|_| Err(StoreError::Other(msg.clone().into())))
                .collect();
        }
        results
    }
}
