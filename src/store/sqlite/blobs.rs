//! Upload blobs in SQLite: the rows in `blobs`, the bytes in a file each beside the database
//! (`files`, migration 0009); blobs stored before that read from their chunk rows.

use super::SqliteStore;
use super::files::Files;
use crate::store::{CHUNK, Result, StoreError};

impl SqliteStore {
    /// A new, empty blob, its file made and open.
    pub async fn new_blob(&self) -> Result<i64> {
        let name = Files::new_name()?;
        let id: i64 = {
            let _write = self.writing().await;
            sqlx::query_scalar("INSERT INTO blobs (created_ms, file) VALUES (?, ?) RETURNING id")
                .bind(self.clock.now_ms())
                .bind(&name)
                .fetch_one(&self.chunk_writes)
                .await?
        };
        // The row first: a file always has one (see `files`).
        if let Err(e) = self.files.create(id, &name).await {
            if let Err(d) = self.delete_blob(id).await {
                tracing::warn!("deleting upload blob {id} whose file was not made: {d}");
            }
            return Err(e);
        }
        Ok(id)
    }

    /// Chunk `n` of blob `blob`, written to its file (synced by `finish_blob`). Refused as
    /// full when the database's pages in use and the upload files would pass the size cap.
    pub async fn put_chunk(&self, blob: i64, n: i64, data: Vec<u8>) -> Result<()> {
        if !self.files.is_writing(blob) {
            return Err(StoreError::Other(
                format!("upload blob {blob} is not being written").into(),
            ));
        }
        if let Some(max) = self.max_bytes {
            let used = self
                .pages_in_use()
                .await?
                .saturating_add(self.files.bytes());
            if used.saturating_add(data.len() as u64) > max {
                return Err(StoreError::Full(format!(
                    "{} KiB of {} KiB used under the size cap (--max-db-mib), and the upload's \
                     next {} KiB do not fit",
                    used >> 10,
                    max >> 10,
                    data.len() >> 10
                )));
            }
        }
        let offset = u64::try_from(n).unwrap_or(0).saturating_mul(CHUNK as u64);
        self.files.write(blob, offset, data).await
    }

    /// Blob `blob` is complete, `size` bytes: its file synced, then its row says so.
    pub async fn finish_blob(&self, blob: i64, size: u64) -> Result<()> {
        self.files.finish(blob).await?;
        let _write = self.writing().await;
        sqlx::query("UPDATE blobs SET size = ? WHERE id = ?")
            .bind(i64::try_from(size).unwrap_or(i64::MAX))
            .bind(blob)
            .execute(&self.chunk_writes)
            .await?;
        Ok(())
    }

    pub async fn delete_blob(&self, id: i64) -> Result<()> {
        self.files.forget(id).await?;
        {
            let _write = self.writing().await;
            sqlx::query("DELETE FROM blobs WHERE id = ?")
                .bind(id)
                .execute(&self.pool)
                .await?;
        }
        self.drain_files().await
    }

    /// Delete every blob no upload names: uploads cut off by the end of the last run, then
    /// the files of blobs deleted before a crash and files no blob names. Only the server
    /// calls this, at its start, before it takes uploads (another process, such as `pednav
    /// keys`, must not: it would delete uploads under way).
    pub async fn sweep_blobs(&self) -> Result<u64> {
        let done = {
            let _write = self.writing().await;
            sqlx::query(
                "DELETE FROM blobs WHERE id NOT IN \
                 (SELECT body_blob FROM uploads WHERE body_blob IS NOT NULL)",
            )
            .execute(&self.pool)
            .await?
        };
        self.drain_files().await?;
        let strays = self.sweep_files().await?;
        Ok(done.rows_affected() + strays)
    }

    /// Chunk `n` of blob `id`, or `None` past its last; one statement on a connection of the
    /// chunk readers' pool, taken for it alone, then a read of its file.
    pub async fn blob_chunk(&self, id: i64, n: i64) -> Result<Option<Vec<u8>>> {
        let file: Option<Option<String>> =
            sqlx::query_scalar("SELECT file FROM blobs WHERE id = ?")
                .bind(id)
                .fetch_optional(&self.chunk_reads)
                .await?;
        match file {
            Some(Some(name)) => self.files.chunk(&name, n).await,
            // In chunk rows, as before migration 0009 (or no such blob: no chunks).
            _ => Ok(
                sqlx::query_scalar("SELECT data FROM blob_chunks WHERE blob_id = ? AND n = ?")
                    .bind(id)
                    .bind(n)
                    .fetch_optional(&self.chunk_reads)
                    .await?,
            ),
        }
    }

    /// Bytes of the database's pages in use (its pages less the free ones).
    async fn pages_in_use(&self) -> Result<u64> {
        let (size, count, free): (i64, i64, i64) = sqlx::query_as(
            "SELECT page_size, page_count, freelist_count \
             FROM pragma_page_size, pragma_page_count, pragma_freelist_count",
        )
        .fetch_one(&self.chunk_reads)
        .await?;
        Ok((count.saturating_sub(free).max(0) as u64).saturating_mul(size.max(0) as u64))
    }
}
