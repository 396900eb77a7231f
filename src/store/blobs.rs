//! Uploads in chunks (SQLite's migrations 0005 and 0009). An upload is written [`CHUNK`]
//! bytes at a time as it arrives (on SQLite to a file of its own beside the database, on
//! Postgres each chunk a row in a short write transaction of its own), so that neither a
//! 200 MB upload nor a slow one holds the writer or its whole body; its session, upload row
//! and job are then committed in one transaction as before (`Store::create_session`), so the
//! 202 means what it did: every chunk is durable before that commit. `/raw` reads a blob
//! back a chunk at a time, each read on its own, so large reads never hold a connection that
//! a small request waits for. This part is the same on both backends; the storing is theirs
//! (`Backend::put_chunk` and the rest).

use super::{Backend, Result, Store, StoreError};
use sha2::{Digest, Sha256};

/// Bytes in one chunk: large enough that a 200 MB upload is 200 rows, small enough that the
/// server holds a few of them per request (one being filled, one being written or sent).
pub const CHUNK: usize = 1 << 20;

/// Bytes of an upload's start kept in memory beside the chunks, for the checks made before
/// the 202 (`api::upload::check_files` reads the layout from the first lines).
pub const HEAD: usize = 1 << 20;

/// A blob id, deleted when dropped unless it became an upload's (an upload cut off, refused,
/// or replayed under its `Idempotency-Key` leaves nothing behind).
#[derive(Debug)]
struct Owned {
    store: Store,
    id: i64,
    kept: bool,
}

impl Drop for Owned {
    fn drop(&mut self) {
        if self.kept {
            return;
        }
        let (store, id) = (self.store.clone(), self.id);
        // A handler dropped mid-upload (the client went away) has no await left: delete on
        // the runtime. With no runtime (the process is ending) the sweep at the next start
        // deletes it (`Store::sweep_blobs`).
        if let Ok(rt) = tokio::runtime::Handle::try_current() {
            rt.spawn(async move {
                if let Err(e) = store.delete_blob(id).await {
                    tracing::warn!("deleting partial upload {id}: {e}");
                }
            });
        }
    }
}

/// An upload being written, a chunk at a time.
#[derive(Debug)]
pub struct BlobWriter {
    owned: Owned,
    n: i64,
    buf: Vec<u8>,
    head: Vec<u8>,
    size: u64,
    /// `None` when no digest was asked for (an upload without an `Idempotency-Key`: SHA-256
    /// of a 15 MB walk was 8 % of the server's CPU under a queue of uploads).
    hash: Option<Sha256>,
}

/// A complete upload in chunks, not yet any session's.
#[derive(Debug)]
pub struct Staged {
    owned: Owned,
    /// Bytes in it.
    pub size: u64,
    /// SHA-256 of its bytes, when its writer was asked for it.
    pub digest: Option<[u8; 32]>,
    /// Its first [`HEAD`] bytes (all of it if shorter).
    pub head: Vec<u8>,
}

impl Staged {
    pub(super) fn id(&self) -> i64 {
        self.owned.id
    }
    /// It is an upload's now: keep it.
    pub(super) fn keep(mut self) {
        self.owned.kept = true;
    }
}

impl BlobWriter {
    /// The writer of blob `id`, just made in `store`, taking the bytes' SHA-256 if `hashed`.
    pub(super) fn new(store: Store, id: i64, hashed: bool) -> Self {
        BlobWriter {
            owned: Owned {
                store,
                id,
                kept: false,
            },
            n: 0,
            buf: Vec::with_capacity(CHUNK),
            head: Vec::new(),
            size: 0,
            hash: hashed.then(Sha256::new),
        }
    }

    /// Append `data`; every full chunk is written (committed) before this returns.
    pub async fn write(&mut self, mut data: &[u8]) -> Result<()> {
        if self.head.len() < HEAD {
            let take = data.len().min(HEAD - self.head.len());
            self.head.extend_from_slice(&data[..take]);
        }
        if let Some(h) = &mut self.hash {
            h.update(data);
        }
        self.size += data.len() as u64;
        while !data.is_empty() {
            let take = data.len().min(CHUNK - self.buf.len());
            self.buf.extend_from_slice(&data[..take]);
            data = &data[take..];
            if self.buf.len() == CHUNK {
                self.flush().await?;
            }
        }
        Ok(())
    }

    async fn flush(&mut self) -> Result<()> {
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK));
        self.owned
            .store
            .put_chunk(self.owned.id, self.n, chunk)
            .await?;
        self.n += 1;
        Ok(())
    }

    /// Bytes written so far.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// Write what is left and close the blob.
    pub async fn finish(mut self) -> Result<Staged> {
        if !self.buf.is_empty() {
            self.flush().await?;
        }
        self.owned
            .store
            .finish_blob(self.owned.id, self.size)
            .await?;
        Ok(Staged {
            owned: self.owned,
            size: self.size,
            digest: self.hash.map(|h| h.finalize().into()),
            head: self.head,
        })
    }
}

/// Blob `id` whole, `size` bytes (for the worker, which parses an upload whole).
pub(super) async fn whole(store: &(impl Backend + ?Sized), id: i64, size: u64) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(usize::try_from(size).unwrap_or(0));
    let mut n = 0;
    while let Some(chunk) = store.blob_chunk(id, n).await? {
        out.extend_from_slice(&chunk);
        n += 1;
    }
    if out.len() as u64 != size {
        return Err(StoreError::Other(
            format!("upload blob {id} holds {} bytes, not {size}", out.len()).into(),
        ));
    }
    Ok(out)
}
