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

/// Chunk rows of every blob (blobs stored before migration 0009 keep their bytes there).
pub async fn blob_chunks(db: &Path) -> i64 {
    scalar(db, "SELECT COUNT(*) FROM blob_chunks").await
}

/// The sizes of the upload files beside the database (`<db>-uploads`), smallest first.
pub fn upload_files(db: &Path) -> Vec<u64> {
    let mut dir = db.as_os_str().to_os_string();
    dir.push("-uploads");
    let mut sizes: Vec<u64> = std::fs::read_dir(&dir)
        .expect("the upload directory")
        .map(|e| e.expect("an entry").metadata().expect("its metadata").len())
        .collect();
    sizes.sort_unstable();
    sizes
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

/// Session `id`'s upload as a database from migrations 0005 to 0008 holds it: a blob of chunk
/// rows of `chunk` bytes, no file.
pub async fn store_upload_in_chunk_rows(db: &Path, id: &str, body: &[u8], chunk: usize) {
    let mut c = open(db).await;
    let in_file: i64 = sqlx::query_scalar("SELECT body_blob FROM uploads WHERE session_id = ?")
        .bind(id)
        .fetch_one(&mut c)
        .await
        .expect("the upload's blob");
    let blob: i64 = sqlx::query_scalar(
        "INSERT INTO blobs (created_ms, size, file) VALUES (0, ?, NULL) RETURNING id",
    )
    .bind(body.len() as i64)
    .fetch_one(&mut c)
    .await
    .expect("a blob in rows");
    for (n, part) in body.chunks(chunk).enumerate() {
        sqlx::query("INSERT INTO blob_chunks (blob_id, n, data) VALUES (?, ?, ?)")
            .bind(blob)
            .bind(n as i64)
            .bind(part)
            .execute(&mut c)
            .await
            .expect("a chunk row");
    }
    sqlx::query("UPDATE uploads SET body = X'', body_blob = ? WHERE session_id = ?")
        .bind(blob)
        .bind(id)
        .execute(&mut c)
        .await
        .expect("the upload names the blob");
    // Its blob in a file goes (the server removes the file at its next drain).
    sqlx::query("DELETE FROM blobs WHERE id = ?")
        .bind(in_file)
        .execute(&mut c)
        .await
        .expect("the upload's blob in a file deleted");
    c.close().await.expect("close the test database");
}

/// Name `file` as a deleted blob's file still to be removed, as a crash between a blob's
/// delete and its file's removal leaves it.
pub async fn name_gone_file(db: &Path, file: &str) {
    let mut c = open(db).await;
    sqlx::query("INSERT INTO blob_files_gone (file) VALUES (?)")
        .bind(file)
        .execute(&mut c)
        .await
        .expect("a gone file named");
    c.close().await.expect("close the test database");
}
