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
        let id: i64 = retry_busy(|| {
            sqlx::query_scalar(
                "INSERT INTO api_keys (name, key_hash, created_at) VALUES (?, ?, ?) RETURNING id",
            )
            .bind(name.to_string())
            .bind(hash(&key))
            .bind(created_at.clone())
            .fetch_one(&self.pool)
        })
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
            let at = rfc3339(self.clock.now_ms());
            retry_busy(|| {
                sqlx::query(
                    "UPDATE api_keys SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL",
                )
                .bind(at.clone())
                .bind(id)
                .execute(&self.pool)
            })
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

/// Run a key's one-statement write, again while SQLite says busy. `pednav keys` runs in a
/// process of its own beside a server, and in WAL mode SQLite answers `SQLITE_BUSY` at once,
/// without its busy handler, in a few states (<https://www.sqlite.org/wal.html>, "Sometimes
/// Queries Return SQLITE_BUSY In WAL Mode": a connection closing and cleaning up the WAL, a
/// recovery): `keys create` against a server that had just started failed so, now and then.
/// The statement is one autocommit write, so running it again is safe, for up to
/// [`KEY_WRITE_PATIENCE`]; anything else is the caller's at once.
async fn retry_busy<T, F, Fut>(mut attempt: F) -> std::result::Result<T, sqlx::Error>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = std::result::Result<T, sqlx::Error>>,
{
    let deadline = std::time::Instant::now() + KEY_WRITE_PATIENCE;
    let mut pause = std::time::Duration::from_millis(10);
    loop {
        match attempt().await {
            Err(sqlx::Error::Database(d))
                if is_busy(d.as_ref()) && std::time::Instant::now() + pause < deadline =>
            {
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(std::time::Duration::from_millis(200));
            }
            other => return other,
        }
    }
}

/// How long a key's write keeps trying while SQLite says busy. Longer than the connection's
/// busy timeout: an attempt may itself wait out that timeout (the server's writer holding the
/// lock through it, seen once with the machine's two cores shared by three test runs at load
/// average 8, `keys create` then failing after 5 s), and a user who makes a key from the
/// command line beside a busy server would rather wait than be told to try again.
const KEY_WRITE_PATIENCE: std::time::Duration = std::time::Duration::from_secs(30);

/// SQLite's `SQLITE_BUSY` (5), plain or extended (its low byte is 5).
fn is_busy(d: &dyn sqlx::error::DatabaseError) -> bool {
    d.code()
        .and_then(|c| c.parse::<i64>().ok())
        .is_some_and(|c| c & 0xff == 5)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A write that finds the database locked by another connection (an `EXCLUSIVE`
    /// transaction held for 300 ms, past the connection's own zero busy timeout) goes through
    /// once the lock is let go, where it failed at once before.
    #[tokio::test]
    async fn a_write_that_finds_the_database_locked_is_tried_again() {
        use sqlx::ConnectOptions;
        use sqlx::sqlite::SqliteConnectOptions;
        let dir = tempfile::tempdir().expect("temporary directory");
        let path = dir.path().join("busy.db");
        let options = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true)
            .busy_timeout(std::time::Duration::ZERO);
        let mut holder = options.connect().await.expect("open");
        sqlx::query("CREATE TABLE t (x INTEGER)")
            .execute(&mut holder)
            .await
            .expect("create");
        let mut writer = options.connect().await.expect("open");
        sqlx::query("BEGIN EXCLUSIVE")
            .execute(&mut holder)
            .await
            .expect("lock");
        let once = sqlx::query("INSERT INTO t VALUES (1)")
            .execute(&mut writer)
            .await;
        assert!(
            matches!(&once, Err(sqlx::Error::Database(d)) if is_busy(d.as_ref())),
            "{once:?}"
        );
        let release = async {
            tokio::time::sleep(std::time::Duration::from_millis(300)).await;
            sqlx::query("COMMIT")
                .execute(&mut holder)
                .await
                .expect("unlock");
        };
        let writer = tokio::sync::Mutex::new(writer);
        let w = &writer;
        let retried = retry_busy(move || async move {
            let mut conn = w.lock().await;
            sqlx::query("INSERT INTO t VALUES (2)")
                .execute(&mut *conn)
                .await
        });
        let ((), r) = tokio::join!(release, retried);
        assert_eq!(r.expect("retried").rows_affected(), 1);
    }
}
