//! API keys in SQLite (see `store::keys`).

use super::SqliteStore;
use crate::store::keys::{hash, new_key};
use crate::store::{ApiKey, Result, StoreError, rfc3339};

impl SqliteStore {
    /// A new key named `name`: its record and the key itself (which is not stored).
    pub async fn create_key(&self, name: &str) -> Result<(ApiKey, String)> {
        let key = new_key()?;
        let created_at = rfc3339(self.clock.now_ms());
        let _write = self.writing().await;
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO api_keys (name, key_hash, created_at) VALUES (?, ?, ?) RETURNING id",
        )
        .bind(name.to_string())
        .bind(hash(&key))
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
    }

    /// Every key, revoked ones included, oldest first.
    pub async fn list_keys(&self) -> Result<Vec<ApiKey>> {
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
    }

    /// Revoke key `id`; `NotFound` if there is none, `Conflict` if it was already revoked.
    /// The check is the `UPDATE`'s own condition, so of two revokes racing (two `pednav keys
    /// revoke` processes) exactly one changes the row and succeeds.
    pub async fn revoke_key(&self, id: i64) -> Result<()> {
        let changed = {
            let _write = self.writing().await;
            sqlx::query("UPDATE api_keys SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL")
                .bind(rfc3339(self.clock.now_ms()))
                .bind(id)
                .execute(&self.pool)
                .await?
                .rows_affected()
        };
        if changed == 1 {
            return Ok(());
        }
        let revoked: Option<Option<String>> =
            sqlx::query_scalar("SELECT revoked_at FROM api_keys WHERE id = ?")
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
    }

    /// The ids of every revoked key, for the server to close their sockets.
    pub async fn revoked_keys(&self) -> Result<Vec<i64>> {
        Ok(
            sqlx::query_scalar("SELECT id FROM api_keys WHERE revoked_at IS NOT NULL ORDER BY id")
                .fetch_all(&self.pool)
                .await?,
        )
    }

    /// Is key `id` there and not revoked?
    pub async fn key_is_live(&self, id: i64) -> Result<bool> {
        Ok(sqlx::query_scalar::<_, i64>(
            "SELECT count(*) FROM api_keys WHERE id = ? AND revoked_at IS NULL",
        )
        .bind(id)
        .fetch_one(&self.pool)
        .await?
            == 1)
    }

    /// The id of the live key `key`, or `None` for an unknown or revoked one.
    pub async fn authenticate(&self, key: &str) -> Result<Option<i64>> {
        Ok(
            sqlx::query_scalar("SELECT id FROM api_keys WHERE key_hash = ? AND revoked_at IS NULL")
                .bind(hash(key))
                .fetch_optional(&self.pool)
                .await?,
        )
    }
}
