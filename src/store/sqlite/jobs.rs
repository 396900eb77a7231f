//! The job queue's table in SQLite. A claim is one `UPDATE … RETURNING` under the process's
//! write lock, and SQLite has one writer at a time: two workers cannot take the same job.

use super::SqliteStore;
use crate::store::jobs::ms;
use crate::store::{ClaimedJob, Result, RetryPolicy, rfc3339};
use std::time::Duration;

impl SqliteStore {
    /// Take the oldest ready job (queued and due, or running with an expired lease) for
    /// `lease`, and mark its session running. One `UPDATE … RETURNING` statement, so two
    /// workers cannot take the same job.
    pub async fn claim_job(&self, lease: Duration) -> Result<Option<ClaimedJob>> {
        let now = self.clock.now_ms();
        // An idle worker polls every second: look first, so that a poll with nothing to do
        // reads only and never makes a writer (a live batch's commit) wait.
        let ready: bool = sqlx::query_scalar(
            "SELECT EXISTS (SELECT 1 FROM jobs \
                            WHERE (state = 'queued' AND run_after <= ?1) \
                               OR (state = 'running' AND lease_until < ?1))",
        )
        .bind(now)
        .fetch_one(&self.pool)
        .await?;
        if !ready {
            return Ok(None);
        }
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        let row: Option<(i64, String, i64)> = sqlx::query_as(
            "UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_until = ?1 \
             WHERE id = (SELECT id FROM jobs \
                         WHERE (state = 'queued' AND run_after <= ?2) \
                            OR (state = 'running' AND lease_until < ?2) \
                         ORDER BY run_after, id LIMIT 1) \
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
            "UPDATE sessions SET status = 'running', started_at = ?, error = NULL WHERE id = ?",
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
    }

    /// Extend the lease of a running job.
    pub async fn heartbeat_job(&self, job: &ClaimedJob, lease: Duration) -> Result<()> {
        let _write = self.writing().await;
        sqlx::query("UPDATE jobs SET lease_until = ? WHERE id = ? AND state = 'running'")
            .bind(self.clock.now_ms().saturating_add(ms(lease)))
            .bind(job.id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Store the results and mark the job and its session done.
    pub async fn complete_job(
        &self,
        job: &ClaimedJob,
        metrics: &str,
        points: Vec<u8>,
        footfalls: &str,
        biases: &str,
    ) -> Result<()> {
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "INSERT INTO results (session_id, points, footfalls, biases) VALUES (?1, ?2, ?3, ?4) \
             ON CONFLICT (session_id) DO UPDATE SET points = ?2, footfalls = ?3, biases = ?4",
        )
        .bind(job.session_id.clone())
        .bind(points)
        .bind(footfalls.to_string())
        .bind(biases.to_string())
        .execute(&mut *tx)
        .await?;
        sqlx::query(
            "UPDATE sessions SET status = 'done', metrics = ?, error = NULL, finished_at = ? \
             WHERE id = ?",
        )
        .bind(metrics.to_string())
        .bind(rfc3339(self.clock.now_ms()))
        .bind(job.session_id.clone())
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE jobs SET state = 'done', lease_until = NULL WHERE id = ?")
            .bind(job.id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Record a failed attempt. A `permanent` failure (the walk itself is bad) or the last
    /// allowed attempt fails the session with `error`; otherwise the job waits its backoff.
    /// Returns whether the session is now `failed`.
    pub async fn fail_job(
        &self,
        job: &ClaimedJob,
        error: &str,
        permanent: bool,
        policy: &RetryPolicy,
    ) -> Result<bool> {
        let give_up = permanent || job.attempts >= policy.max_attempts;
        let now = self.clock.now_ms();
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        if give_up {
            sqlx::query(
                "UPDATE jobs SET state = 'failed', lease_until = NULL, last_error = ? WHERE id = ?",
            )
            .bind(error.to_string())
            .bind(job.id)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "UPDATE sessions SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
            )
            .bind(error.to_string())
            .bind(rfc3339(now))
            .bind(job.session_id.clone())
            .execute(&mut *tx)
            .await?;
        } else {
            sqlx::query(
                "UPDATE jobs SET state = 'queued', lease_until = NULL, last_error = ?, \
                 run_after = ? WHERE id = ?",
            )
            .bind(error.to_string())
            .bind(now.saturating_add(ms(policy.backoff(job.attempts))))
            .bind(job.id)
            .execute(&mut *tx)
            .await?;
            sqlx::query("UPDATE sessions SET status = 'queued' WHERE id = ?")
                .bind(job.session_id.clone())
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(give_up)
    }

    /// Hand a job back to the queue untouched (the server is shutting down): the attempt
    /// does not count.
    pub async fn release_job(&self, job: &ClaimedJob) -> Result<()> {
        let _write = self.writing().await;
        let mut tx = self.pool.begin().await?;
        sqlx::query(
            "UPDATE jobs SET state = 'queued', lease_until = NULL, \
             attempts = MAX(attempts - 1, 0) WHERE id = ? AND state = 'running'",
        )
        .bind(job.id)
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE sessions SET status = 'queued', started_at = NULL WHERE id = ?")
            .bind(job.session_id.clone())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }
}
