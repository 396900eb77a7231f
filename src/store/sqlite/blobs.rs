//! Upload blobs in SQLite: each chunk its own short write transaction (see `store::blobs`).

use super::SqliteStore;
use crate::store::Result;

impl SqliteStore {
    /// A new, empty blob.
    pub async fn new_blob(&self) -> Result<i64> {
        let _write = self.writing().await;
        Ok(
            sqlx::query_scalar("INSERT INTO blobs (created_ms) VALUES (?) RETURNING id")
                .bind(self.clock.now_ms())
                .fetch_one(&self.chunk_writes)
                .await?,
        )
    }

    /// Chunk `n` of blob `blob`.
    pub async fn put_chunk(&self, blob: i64, n: i64, data: Vec<u8>) -> Result<()> {
        let _write = self.writing().await;
        sqlx::query("INSERT INTO blob_chunks (blob_id, n, data) VALUES (?, ?, ?)")
            .bind(blob)
            .bind(n)
            .bind(data)
            .execute(&self.chunk_writes)
            .await?;
        Ok(())
    }

    /// Blob `blob` is complete, `size` bytes.
    pub async fn finish_blob(&self, blob: i64, size: u64) -> Result<()> {
        let _write = self.writing().await;
        sqlx::query("UPDATE blobs SET size = ? WHERE id = ?")
            .bind(i64::try_from(size).unwrap_or(i64::MAX))
            .bind(blob)
            .execute(&self.chunk_writes)
            .await?;
        Ok(())
    }

    pub async fn delete_blob(&self, id: i64) -> Result<()> {
        let _write = self.writing().await;
        sqlx::query("DELETE FROM blobs WHERE id = ?")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Delete every blob no upload names: uploads cut off by the end of the last run. Only
    /// the server calls this, at its start, before it takes uploads (another process, such as
    /// `pednav keys`, must not: it would delete uploads under way).
    pub async fn sweep_blobs(&self) -> Result<u64> {
        let _write = self.writing().await;
        let done = sqlx::query(
            "DELETE FROM blobs WHERE id NOT IN \
             (SELECT body_blob FROM uploads WHERE body_blob IS NOT NULL)",
        )
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected())
    }

    /// Chunk `n` of blob `id`, or `None` past its last; one statement on a connection of the
    /// chunk readers' pool, taken for it alone.
    pub async fn blob_chunk(&self, id: i64, n: i64) -> Result<Option<Vec<u8>>> {
        Ok(
            sqlx::query_scalar("SELECT data FROM blob_chunks WHERE blob_id = ? AND n = ?")
                .bind(id)
                .bind(n)
                .fetch_optional(&self.chunk_reads)
                .await?,
        )
    }
}
