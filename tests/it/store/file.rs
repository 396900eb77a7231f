//! What a SQLite database file holds, for the service tests that look past the store
//! interface: how uploads are chunked, that nothing is left behind, and rows as an older
//! version of pednav left them. The one place outside `src/store` and this suite's cases
//! that names SQL, so that a change of schema is mended here.

use sqlx::{Connection, SqliteConnection};
use std::path::Path;

async fn open(db: &Path) -> SqliteConnection {
    SqliteConnection::connect(&format!("sqlite://{}", db.display()))
        .await
        .expect("open the test database")
}

async fn scalar(db: &Path, sql: &'static str) -> i64 {
    let mut c = open(db).await;
    let n = sqlx::query_scalar::<_, Option<i64>>(sql)
        .fetch_one(&mut c)
        .await
        .expect(sql);
    c.close().await.expect("close the test database");
    n.unwrap_or(0)
}

/// Sessions stored, of every status.
pub async fn sessions(db: &Path) -> i64 {
    scalar(db, "SELECT COUNT(*) FROM sessions").await
}

/// Stored blobs (an upload's body), finished or not.
pub async fn blobs(db: &Path) -> i64 {
    scalar(db, "SELECT COUNT(*) FROM blobs").await
}

/// Chunks of every blob.
pub async fn blob_chunks(db: &Path) -> i64 {
    scalar(db, "SELECT COUNT(*) FROM blob_chunks").await
}

/// The largest chunk's bytes (0 with none).
pub async fn widest_chunk(db: &Path) -> i64 {
    scalar(db, "SELECT MAX(length(data)) FROM blob_chunks").await
}

/// Bytes of upload bodies held in their rows, as before chunked blobs (0 with none).
pub async fn bodies_in_rows(db: &Path) -> i64 {
    scalar(db, "SELECT SUM(length(body)) FROM uploads").await
}

/// Move every page home from the write-ahead log into the file, so that the file alone is the
/// database.
pub async fn checkpoint(db: &Path) {
    let mut c = open(db).await;
    sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
        .execute(&mut c)
        .await
        .expect("checkpoint");
    c.close().await.expect("close the test database");
}

/// Results as a database migrated from before the bias series holds them: without it.
pub async fn forget_biases(db: &Path) {
    let mut c = open(db).await;
    sqlx::query("UPDATE results SET biases = NULL")
        .execute(&mut c)
        .await
        .expect("clear the bias series");
    c.close().await.expect("close the test database");
}

/// Session `id`'s upload as a database from before chunked blobs (migration 0005) holds it:
/// `body` whole in the row, no blob.
pub async fn store_upload_whole(db: &Path, id: &str, body: &[u8]) {
    let mut c = open(db).await;
    sqlx::query("UPDATE uploads SET body = ?, body_blob = NULL WHERE session_id = ?")
        .bind(body)
        .bind(id)
        .execute(&mut c)
        .await
        .expect("an upload stored whole");
    c.close().await.expect("close the test database");
}
