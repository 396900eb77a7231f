//! Upload bodies in files beside the database (migration 0009): the directory `<db>-uploads`,
//! one file a blob, named at random in its `blobs` row. A body is written once, where chunk
//! rows went through the write-ahead log and again through the checkpoint, each page
//! checksummed both times (under the queue's uploads, SQLite's writing thread was half the
//! server's CPU). The order of writes keeps every file owned:
//!
//! - a blob's row (with its file's name) commits before the file is made, so a file always
//!   has a row or a name in `blob_files_gone`, bar a power cut before that commit (the sweep
//!   at start removes such files, which no row names);
//! - the file is synced, and its directory, before the blob is marked complete, and that is
//!   before the session that names it commits (the 202): an answered upload is on the disk;
//! - a blob's row deleted by any path names its file in `blob_files_gone` in the same
//!   transaction (a trigger), and the file is removed after that commits (`drain`).
//!
//! The bytes of the files count against `serve --max-db-mib` with the database's pages.

use super::SqliteStore;
use crate::store::{CHUNK, Result, StoreError};
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The upload files of one database.
#[derive(Debug)]
pub(super) struct Files {
    dir: PathBuf,
    /// Bytes in the directory's files, counted at open and kept by this process's writes and
    /// removals (another process writes none: uploads are taken by `serve` alone).
    bytes: Count,
    /// Blobs this process is writing: their files, open, and the bytes in each.
    writing: Mutex<HashMap<i64, Arc<Writing>>>,
}

#[derive(Debug)]
struct Writing {
    file: File,
    /// Held across each write and its count, and by `forget`: once a blob is forgotten no
    /// write lands in its file (a write the caller stopped waiting for still runs on its
    /// blocking thread), so its file's length is what the count holds when it is removed.
    state: Mutex<State>,
}

#[derive(Debug, Default)]
struct State {
    /// Bytes in the file, as counted in `Files::bytes`.
    len: u64,
    /// Deleted: no more writes.
    gone: bool,
}

/// A count of bytes shared with the blocking threads that write.
type Count = Arc<AtomicU64>;

fn add(count: &AtomicU64, from: u64, to: u64) {
    if to >= from {
        count.fetch_add(to - from, Ordering::Relaxed);
    } else {
        sub(count, from - to);
    }
}

fn sub(count: &AtomicU64, n: u64) {
    let _ = count.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |b| {
        Some(b.saturating_sub(n))
    });
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // Every holder leaves the value whole (plain stores), so one that panicked left nothing
    // half done.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The directory beside `db` that holds its upload files.
pub fn dir_of(db: &Path) -> PathBuf {
    let mut name = db.as_os_str().to_os_string();
    name.push("-uploads");
    PathBuf::from(name)
}

fn io_error(what: String, e: std::io::Error) -> StoreError {
    if e.kind() == std::io::ErrorKind::StorageFull {
        StoreError::Full(format!("{what}: {e}"))
    } else {
        StoreError::Other(format!("{what}: {e}").into())
    }
}

/// Run blocking file work off the runtime's threads.
async fn blocking<T: Send + 'static>(f: impl FnOnce() -> Result<T> + Send + 'static) -> Result<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| StoreError::Other(e.to_string().into()))?
}

/// A name this module made: 32 hex digits, so that a name read from the database can only
/// ever be a file directly in the directory.
fn valid(name: &str) -> bool {
    name.len() == 32 && name.bytes().all(|b| b.is_ascii_hexdigit())
}

#[cfg(unix)]
fn write_all_at(file: &File, data: &[u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::write_all_at(file, data, offset)
}

#[cfg(unix)]
fn read_exact_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(windows)]
fn write_all_at(file: &File, mut data: &[u8], mut offset: u64) -> std::io::Result<()> {
    while !data.is_empty() {
        let n = std::os::windows::fs::FileExt::seek_write(file, data, offset)?;
        data = &data[n..];
        offset += n as u64;
    }
    Ok(())
}

#[cfg(windows)]
fn read_exact_at(file: &File, mut buf: &mut [u8], mut offset: u64) -> std::io::Result<()> {
    while !buf.is_empty() {
        match std::os::windows::fs::FileExt::seek_read(file, buf, offset)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            n => {
                buf = &mut buf[n..];
                offset += n as u64;
            }
        }
    }
    Ok(())
}

impl Files {
    /// The upload files beside `db`, the directory made if missing.
    pub(super) async fn open(db: &Path) -> Result<Files> {
        let dir = dir_of(db);
        let bytes = blocking({
            let dir = dir.clone();
            move || {
                let what = || format!("the upload directory {}", dir.display());
                std::fs::create_dir_all(&dir).map_err(|e| io_error(what(), e))?;
                let mut bytes = 0u64;
                for entry in std::fs::read_dir(&dir).map_err(|e| io_error(what(), e))? {
                    let meta = entry
                        .and_then(|e| e.metadata())
                        .map_err(|e| io_error(what(), e))?;
                    if meta.is_file() {
                        bytes = bytes.saturating_add(meta.len());
                    }
                }
                Ok(bytes)
            }
        })
        .await?;
        Ok(Files {
            dir,
            bytes: Arc::new(AtomicU64::new(bytes)),
            writing: Mutex::default(),
        })
    }

    /// Bytes in the files now.
    pub(super) fn bytes(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    fn path(&self, name: &str) -> Result<PathBuf> {
        if !valid(name) {
            return Err(StoreError::Other(
                format!("upload file name {name:?} in the database is not one pednav makes").into(),
            ));
        }
        Ok(self.dir.join(name))
    }

    fn writing(&self) -> std::sync::MutexGuard<'_, HashMap<i64, Arc<Writing>>> {
        lock(&self.writing)
    }

    /// A fresh name for a new blob's file.
    pub(super) fn new_name() -> Result<String> {
        Ok(crate::store::hex(&crate::store::random_bytes::<16>()?))
    }

    /// Make blob `id`'s file `name`, empty, and keep it open for its chunks.
    pub(super) async fn create(&self, id: i64, name: &str) -> Result<()> {
        let path = self.path(name)?;
        let file = blocking(move || {
            File::options()
                .write(true)
                .create_new(true)
                .open(&path)
                .map_err(|e| io_error(format!("making upload file {}", path.display()), e))
        })
        .await?;
        self.writing().insert(
            id,
            Arc::new(Writing {
                file,
                state: Mutex::default(),
            }),
        );
        Ok(())
    }

    /// Is blob `id` being written to a file here?
    pub(super) fn is_writing(&self, id: i64) -> bool {
        self.writing().contains_key(&id)
    }

    /// Write `data` at byte `offset` of blob `id`'s file (not synced: `finish` syncs).
    pub(super) async fn write(&self, id: i64, offset: u64, data: Vec<u8>) -> Result<()> {
        let w = self.writing().get(&id).cloned().ok_or_else(|| {
            StoreError::Other(format!("upload blob {id} is not being written").into())
        })?;
        let count = self.bytes.clone();
        blocking(move || {
            let mut state = lock(&w.state);
            if state.gone {
                return Err(StoreError::Other(
                    format!("upload blob {id} was deleted").into(),
                ));
            }
            let result = write_all_at(&w.file, &data, offset);
            // What the file holds now, written whole or not (a full disk cuts a write
            // short), so that the count of bytes stays true.
            let len = match result {
                Ok(()) => (offset + data.len() as u64).max(state.len),
                Err(_) => w.file.metadata().map_or(state.len, |m| m.len()),
            };
            add(&count, state.len, len);
            state.len = len;
            result.map_err(|e| io_error(format!("writing upload blob {id}'s file"), e))
        })
        .await
    }

    /// Blob `id` is complete: sync its file and the directory that names it, and close it.
    pub(super) async fn finish(&self, id: i64) -> Result<()> {
        let w = self.writing().remove(&id).ok_or_else(|| {
            StoreError::Other(format!("upload blob {id} is not being written").into())
        })?;
        let dir = self.dir.clone();
        blocking(move || {
            w.file
                .sync_data()
                .map_err(|e| io_error(format!("syncing upload blob {id}'s file"), e))?;
            sync_dir(&dir)
        })
        .await
    }

    /// Stop writing blob `id` (it is being deleted), if this process was: once this returns
    /// no write of it is under way or to come.
    pub(super) async fn forget(&self, id: i64) -> Result<()> {
        let Some(w) = self.writing().remove(&id) else {
            return Ok(());
        };
        // On a blocking thread: it waits for a write under way.
        blocking(move || {
            lock(&w.state).gone = true;
            Ok(())
        })
        .await
    }

    /// Remove file `name`; one already gone is no error.
    pub(super) async fn remove(&self, name: &str) -> Result<()> {
        let path = self.path(name)?;
        let freed = blocking(move || {
            let what = || format!("removing upload file {}", path.display());
            let len = match std::fs::metadata(&path) {
                Ok(m) => m.len(),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
                Err(e) => return Err(io_error(what(), e)),
            };
            match std::fs::remove_file(&path) {
                Ok(()) => Ok(len),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
                Err(e) => Err(io_error(what(), e)),
            }
        })
        .await?;
        sub(&self.bytes, freed);
        Ok(())
    }

    /// The names of the files in the directory that look like ours.
    pub(super) async fn names(&self) -> Result<Vec<String>> {
        let dir = self.dir.clone();
        blocking(move || {
            let what = || format!("listing upload directory {}", dir.display());
            let mut names = Vec::new();
            for entry in std::fs::read_dir(&dir).map_err(|e| io_error(what(), e))? {
                let entry = entry.map_err(|e| io_error(what(), e))?;
                if let Some(name) = entry.file_name().to_str().filter(|n| valid(n)) {
                    names.push(name.to_string());
                }
            }
            Ok(names)
        })
        .await
    }

    /// Chunk `n` (bytes `n·CHUNK ..`, at most [`CHUNK`] of them) of file `name`, or `None`
    /// past its end: the chunks a blob in rows would have.
    pub(super) async fn chunk(&self, name: &str, n: i64) -> Result<Option<Vec<u8>>> {
        let path = self.path(name)?;
        blocking(move || {
            let what = || format!("reading upload file {}", path.display());
            let file = File::open(&path).map_err(|e| io_error(what(), e))?;
            let len = file.metadata().map_err(|e| io_error(what(), e))?.len();
            let offset = u64::try_from(n)
                .unwrap_or(u64::MAX)
                .saturating_mul(CHUNK as u64);
            if offset >= len {
                return Ok(None);
            }
            let mut buf = vec![0u8; (len - offset).min(CHUNK as u64) as usize];
            read_exact_at(&file, &mut buf, offset).map_err(|e| io_error(what(), e))?;
            Ok(Some(buf))
        })
        .await
    }
}

/// Sync directory `dir`, so that the names in it are on the disk (a file's own sync does not
/// cover its directory entry).
#[cfg(unix)]
fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| io_error(format!("syncing upload directory {}", dir.display()), e))
}

/// Directories cannot be opened for syncing here; NTFS logs its metadata.
#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> Result<()> {
    Ok(())
}

impl SqliteStore {
    /// Remove the files of deleted blobs (`blob_files_gone`, migration 0009), and their names
    /// once removed. Called after every commit that can delete a blob, and at the server's
    /// start for those a crash left.
    pub(super) async fn drain_files(&self) -> Result<()> {
        let names: Vec<String> = sqlx::query_scalar("SELECT file FROM blob_files_gone")
            .fetch_all(&self.pool)
            .await?;
        for name in names {
            // A name not ours is dropped, not followed.
            if valid(&name) {
                self.files.remove(&name).await?;
            }
            let _write = self.writing().await;
            sqlx::query("DELETE FROM blob_files_gone WHERE file = ?")
                .bind(name)
                .execute(&self.pool)
                .await?;
        }
        Ok(())
    }

    /// `drain_files` where a failure is not the caller's: logged, left for the next drain.
    pub(super) async fn drain_files_or_warn(&self) {
        if let Err(e) = self.drain_files().await {
            tracing::warn!("removing deleted uploads' files: {e}");
        }
    }

    /// Files in the directory that no blob names and none is deleting: made just before a
    /// power cut lost the commit of their row. Only at the server's start, as the blob sweep.
    pub(super) async fn sweep_files(&self) -> Result<u64> {
        let on_disk = self.files.names().await?;
        let known: std::collections::HashSet<String> = sqlx::query_scalar(
            "SELECT file FROM blobs WHERE file IS NOT NULL \
             UNION SELECT file FROM blob_files_gone",
        )
        .fetch_all(&self.pool)
        .await?
        .into_iter()
        .collect();
        let mut removed = 0;
        for name in on_disk.iter().filter(|n| !known.contains(*n)) {
            self.files.remove(name).await?;
            removed += 1;
        }
        Ok(removed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_names_pednav_makes_are_paths() {
        let name = Files::new_name().unwrap();
        assert!(valid(&name), "{name}");
        assert!(!valid("../../etc/passwd"));
        assert!(!valid(&format!("{}/", &name[..31])));
        assert!(!valid(""));
    }

    #[tokio::test]
    async fn the_count_of_bytes_follows_writes_and_removals() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("t.db");
        let files = Files::open(&db).await.unwrap();
        assert_eq!(files.bytes(), 0);
        let name = Files::new_name().unwrap();
        files.create(7, &name).await.unwrap();
        files.write(7, 0, vec![1; 10]).await.unwrap();
        files.write(7, 10, vec![2; 5]).await.unwrap();
        assert_eq!(files.bytes(), 15);
        let back = files.chunk(&name, 0).await.unwrap().unwrap();
        assert_eq!(back, [[1u8; 10].as_slice(), &[2; 5]].concat());
        assert_eq!(files.chunk(&name, 1).await.unwrap(), None);
        files.forget(7).await.unwrap();
        assert!(files.write(7, 15, vec![3; 5]).await.is_err());
        assert_eq!(files.bytes(), 15);
        // A second database opened on the same directory counts what is there.
        assert_eq!(Files::open(&db).await.unwrap().bytes(), 15);
        files.remove(&name).await.unwrap();
        assert_eq!(files.bytes(), 0);
        // Removing again is no error and takes nothing more.
        files.remove(&name).await.unwrap();
        assert_eq!(files.bytes(), 0);
        assert!(files.chunk(&name, 0).await.is_err());
    }
}
