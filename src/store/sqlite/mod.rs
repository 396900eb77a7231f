//! The SQLite backend: the service's database in one file, embedded. Every statement here is
//! SQLite's; [`SqliteStore`] implements [`Backend`] by handing each method to its own, in
//! the files of this module (one per table group).

mod blobs;
mod files;
mod jobs;
mod keys;
mod live;
mod room;
mod sessions;

use super::{
    ApiKey, Backend, BatchSink, ClaimedJob, Created, Fut, Idempotency, JobState, NewLive,
    NewSession, Raw, Reprocess, Result, RetryPolicy, Room, SessionFilter, SessionRecord,
    StoreError, Unwritable, Upload, path_problem,
};
use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// How long a connection waits for another writer before `SQLITE_BUSY`. Uploads and the
/// workers write concurrently; their transactions are short, so a few seconds is plenty.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Bytes a WAL file keeps when it starts over (`PRAGMA journal_size_limit`). Under load the
/// WAL is started over in place (see `SqliteStore::checkpoint`) and rewritten from its start:
/// pages the file keeps are overwritten where the page cache holds them, where a file cut
/// back has every page of its next second's writes allocated (and zeroed) by the kernel
/// afresh: under the queue's uploads that zeroing (`post_alloc_hook`) was 12-29 % of the
/// server's samples in `perf`, the WAL's writes 8 % of them. A second of uploads is about
/// 100 MB of WAL.
const JOURNAL_SIZE_LIMIT: u64 = 128 << 20;

/// Connections of the pool that reads upload chunks (see `SqliteStore::chunk_reads`).
const CHUNK_READERS: u32 = 4;

/// SQLite's default page size [bytes], which this schema keeps.
const PAGE_SIZE: u64 = 4096;

/// Connections in the pool: SQLite has one writer at a time, readers run beside it in WAL mode.
const MAX_CONNECTIONS: u32 = 8;

/// A SQLite database in one file: a connection pool with the schema applied.
#[derive(Debug, Clone)]
pub struct SqliteStore {
    pool: SqlitePool,
    /// Connections for reading upload chunks (`/raw`, the worker) alone: many large reads at
    /// once queue here, never for a connection of `pool` that a small request waits for.
    chunk_reads: SqlitePool,
    /// The connection an upload's blob row is written on (`new_blob`, `finish_blob`; its
    /// bytes go to its file, `files`), with `synchronous = NORMAL`: those commits are not
    /// synced one by one. None of them is answered: the upload's 202 comes after its
    /// session's commit (`insert_session`, on `pool`, `FULL`), and that commit's sync of the
    /// WAL, which is one file appended in order, makes every commit before it durable too. A
    /// power cut before it loses the row of an upload that was never answered, whose file
    /// the sweep at the next start removes.
    chunk_writes: SqlitePool,
    /// How the pool's connections are opened, for a connection of one's own.
    options: SqliteConnectOptions,
    /// One writer at a time in this process. SQLite takes one writer anyway, but a second
    /// one that finds the lock taken sleeps in SQLite's busy handler, which backs off 1, 2, 5,
    /// 10, … 100 ms between tries and so waits well past the moment the lock is free. Queued
    /// here (first come, first served), a writer starts as soon as the one before commits.
    /// The busy timeout stays for writers in other processes (`pednav keys`).
    write: Arc<tokio::sync::Mutex<()>>,
    /// Every writer but the live batch writer queues here first, so that at most one of them
    /// is ever ahead of the batch writer at `write`: acks wait for one other transaction at
    /// most, not for a queue of them (two hundred walks ending at once).
    gate: Arc<tokio::sync::Mutex<()>>,
    /// The connection `checkpoint` starts the WAL over on (made at its first need).
    checkpointer: Arc<tokio::sync::Mutex<Option<sqlx::SqliteConnection>>>,
    /// Whether the last start-over kept the WAL file's length (`RESTART`, under load), so that
    /// the next quiet `checkpoint` cuts it.
    wal_kept: Arc<std::sync::atomic::AtomicBool>,
    /// What time it is, for every stamp and expiry this store writes.
    pub(super) clock: crate::clock::Clock,
    /// The upload bodies' files beside the database (`files`).
    files: Arc<files::Files>,
    /// The size cap of the database and its upload files together (`serve --max-db-mib`).
    max_bytes: Option<u64>,
}

/// The write lock of an ordinary writer (see `SqliteStore::gate`).
struct Writing<'a> {
    _write: tokio::sync::MutexGuard<'a, ()>,
    _gate: tokio::sync::MutexGuard<'a, ()>,
}

impl SqliteStore {
    /// Open (creating if missing) the database at `path`, and its upload directory beside it
    /// (`files`), and apply the migrations, with the database and its upload files kept to
    /// `max_bytes` at most together if asked (`serve --max-db-mib`): a write that would grow
    /// them past that fails as a full disk does (`StoreError::Full`). SQLite's
    /// `max_page_count` is a setting of each connection, so every connection that writes
    /// sets it, anew from the files' bytes each time it is taken (`capped`).
    ///
    /// WAL mode lets the API read while a worker writes; `synchronous = FULL` syncs each
    /// commit, so an upload answered 202 survives a power cut, not only a crash (NORMAL would
    /// lose the last commits then); foreign keys are off in SQLite unless asked for.
    ///
    /// Two processes may open a new database at once (`serve` and `keys create` started
    /// together): SQLite cannot wait for the exclusive lock that switching to WAL takes, and
    /// sqlx's SQLite migrator takes no lock, so both would apply migration 1 and one would
    /// fail. So opening (creating, WAL, migrations) holds an exclusive lock on a file beside
    /// the database, `<db>-lock`: the second process waits there and finds the schema applied.
    /// (Not on the database file itself: closing any descriptor of it drops the POSIX locks
    /// SQLite holds on it in this process.)
    pub async fn open(
        path: &Path,
        max_bytes: Option<u64>,
        clock: crate::clock::Clock,
    ) -> Result<Self> {
        if let Some(problem) = path_problem(path) {
            return Err(StoreError::Other(problem.into()));
        }
        let lock = open_lock(path).await?;
        let result = Self::open_locked(path, max_bytes, clock).await;
        drop(lock);
        result
    }

    async fn open_locked(
        path: &Path,
        max_bytes: Option<u64>,
        clock: crate::clock::Clock,
    ) -> Result<Self> {
        let mut options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(BUSY_TIMEOUT)
            // What a WAL that has been checkpointed whole is cut back to when it starts over;
            // unset, it kept its largest size for ever.
            .pragma("journal_size_limit", JOURNAL_SIZE_LIMIT.to_string())
            // No connection checkpoints in its own commits: SQLite's automatic checkpoint
            // (at 1,000 pages of WAL) runs inside the commit that crosses it, while that
            // writer holds the store's write lock, so the live batch writer and every ack
            // waited for a copy of up to a second's WAL (tens of MB at 1,000 devices; 3.4 %
            // of the server's samples in `perf` at 600, from the lease heartbeat's commits).
            // The server checkpoints on its own, once a second (`checkpoint`); another
            // process (`pednav keys`) writes a few rows, and SQLite checkpoints when the last
            // connection to the database closes.
            .pragma("wal_autocheckpoint", "0")
            .foreign_keys(true);
        if let Some(max) = max_bytes {
            options = options.pragma("max_page_count", (max / PAGE_SIZE).max(1).to_string());
        }
        let files = Arc::new(files::Files::open(path).await?);
        let pool = capped(
            SqlitePoolOptions::new().max_connections(MAX_CONNECTIONS),
            max_bytes,
            &files,
        )
        .connect_with(options.clone())
        .await?;
        sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
        let chunk_reads = SqlitePoolOptions::new()
            .max_connections(CHUNK_READERS)
            .connect_with(options.clone().read_only(true))
            .await?;
        let chunk_writes = capped(
            SqlitePoolOptions::new().max_connections(1),
            max_bytes,
            &files,
        )
        .connect_with(options.clone().synchronous(SqliteSynchronous::Normal))
        .await?;
        Ok(Self {
            pool,
            chunk_reads,
            chunk_writes,
            options,
            write: Arc::new(tokio::sync::Mutex::new(())),
            gate: Arc::new(tokio::sync::Mutex::new(())),
            checkpointer: Arc::default(),
            wal_kept: Arc::default(),
            clock,
            files,
            max_bytes,
        })
    }

    /// Held from before a write transaction begins until it has committed (see `write`).
    async fn writing(&self) -> Writing<'_> {
        let gate = self.gate.lock().await;
        Writing {
            _write: self.write.lock().await,
            _gate: gate,
        }
    }

    /// Can the database take a write now ([`Backend::writable`])? One small transaction that commits: it counts one
    /// more write in `health_probe` (migration 0006), so the commit appends a page to the WAL
    /// and syncs it as every write does. A read-only file, a corrupt one and a full disk fail
    /// it as an upload would, where `SELECT 1` answered from a page already cached. It waits
    /// its turn at the write lock (at most `within`), as an upload does.
    pub async fn writable(&self, within: Duration) -> std::result::Result<(), Unwritable> {
        // The pages in use are cached and the commit appends to the WAL, so a file
        // overwritten under the server would go unseen until a checkpoint reads it: its
        // header, read anew, says at once.
        self.header_intact().await?;
        let attempt = async {
            let _write = self.writing().await;
            let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
            // One row of its own table (migration 0006): never page 1, see there.
            sqlx::query("UPDATE health_probe SET writes = writes + 1 WHERE id = 1")
                .execute(&mut *tx)
                .await?;
            tx.commit().await
        };
        match tokio::time::timeout(within, attempt).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(Unwritable::from(&e)),
            Err(_) => Err(Unwritable::Busy(within)),
        }
    }

    /// The database file still starts with SQLite's header (its first 16 bytes, file format
    /// §1.3: "SQLite format 3" and a NUL).
    async fn header_intact(&self) -> std::result::Result<(), Unwritable> {
        const MAGIC: &[u8; 16] = b"SQLite format 3\0";
        let path = self.options.get_filename().to_path_buf();
        let head = tokio::task::spawn_blocking(move || -> std::io::Result<[u8; 16]> {
            use std::io::Read;
            let mut head = [0u8; 16];
            std::fs::File::open(&path)?.read_exact(&mut head)?;
            Ok(head)
        })
        .await
        .map_err(|e| Unwritable::Other(e.to_string()))?;
        match head {
            Ok(h) if &h == MAGIC => Ok(()),
            Ok(_) => Err(Unwritable::Corrupt(
                "its file no longer starts with SQLite's header".into(),
            )),
            Err(e) => Err(Unwritable::Other(format!("reading its file: {e}"))),
        }
    }

    /// Close the pools, waiting for connections to be returned.
    pub async fn close(&self) {
        self.chunk_reads.close().await;
        self.chunk_writes.close().await;
        self.pool.close().await;
    }
}

/// A pool whose connections, when the database is capped, leave the upload files their
/// bytes of the cap: each connection's `max_page_count` is set anew from the files' bytes
/// whenever it is taken from the pool, so that the database and the files together stay
/// under `--max-db-mib` (SQLite keeps a count set below the file's pages at those pages:
/// the database then reuses its free pages but does not grow).
fn capped(
    pool: SqlitePoolOptions,
    max_bytes: Option<u64>,
    files: &Arc<files::Files>,
) -> SqlitePoolOptions {
    let Some(max) = max_bytes else {
        return pool;
    };
    let files = files.clone();
    pool.before_acquire(move |conn, _| {
        let pages = (max.saturating_sub(files.bytes()) / PAGE_SIZE).max(1);
        Box::pin(async move {
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "PRAGMA max_page_count = {pages}"
            )))
            .execute(&mut *conn)
            .await?;
            Ok(true)
        })
    })
}

/// The file whose lock is held while a process opens the database (see `SqliteStore::open`).
fn lock_path(db: &Path) -> std::path::PathBuf {
    let mut name = db.as_os_str().to_os_string();
    name.push("-lock");
    name.into()
}

/// Take the open lock of database `db`, waiting (off the runtime's threads) while another
/// process holds it. Released when the file is dropped.
async fn open_lock(db: &Path) -> Result<std::fs::File> {
    let path = lock_path(db);
    tokio::task::spawn_blocking(move || {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)?;
        file.lock()?;
        Ok(file)
    })
    .await
    .map_err(|e| StoreError::Other(e.to_string().into()))?
    .map_err(|e: std::io::Error| {
        StoreError::Other(format!("locking {}: {e}", lock_path(db).display()).into())
    })
}

/// Each method is the inherent one of the same name, in this module's files.
impl Backend for SqliteStore {
    fn clock(&self) -> &crate::clock::Clock {
        &self.clock
    }

    fn create_key<'a>(&'a self, name: &'a str) -> Fut<'a, (ApiKey, String)> {
        Box::pin(SqliteStore::create_key(self, name))
    }
    fn list_keys(&self) -> Fut<'_, Vec<ApiKey>> {
        Box::pin(SqliteStore::list_keys(self))
    }
    fn revoke_key(&self, id: i64) -> Fut<'_, ()> {
        Box::pin(SqliteStore::revoke_key(self, id))
    }
    fn revoked_keys(&self) -> Fut<'_, Vec<i64>> {
        Box::pin(SqliteStore::revoked_keys(self))
    }
    fn key_is_live(&self, id: i64) -> Fut<'_, bool> {
        Box::pin(SqliteStore::key_is_live(self, id))
    }
    fn authenticate<'a>(&'a self, key: &'a str) -> Fut<'a, Option<i64>> {
        Box::pin(SqliteStore::authenticate(self, key))
    }
    fn idempotent<'a>(&'a self, owner: i64, i: &'a Idempotency) -> Fut<'a, Option<Created>> {
        Box::pin(SqliteStore::idempotent(self, owner, i))
    }
    fn insert_session<'a>(&'a self, new: &'a NewSession, blob: i64) -> Fut<'a, Created> {
        Box::pin(SqliteStore::insert_session(self, new, blob))
    }
    fn reprocess<'a>(&'a self, owner: i64, id: &'a str, new: Reprocess) -> Fut<'a, SessionRecord> {
        Box::pin(SqliteStore::reprocess(self, owner, id, new))
    }
    fn job_counts(&self) -> Fut<'_, Vec<(JobState, i64)>> {
        Box::pin(SqliteStore::job_counts(self))
    }
    fn session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, SessionRecord> {
        Box::pin(SqliteStore::session(self, owner, id))
    }
    fn sessions<'a>(
        &'a self,
        owner: i64,
        filter: &'a SessionFilter,
    ) -> Fut<'a, Vec<SessionRecord>> {
        Box::pin(SqliteStore::sessions(self, owner, filter))
    }
    fn session_settings<'a>(&'a self, id: &'a str) -> Fut<'a, String> {
        Box::pin(SqliteStore::session_settings(self, id))
    }
    fn upload<'a>(&'a self, id: &'a str) -> Fut<'a, Upload> {
        Box::pin(SqliteStore::upload(self, id))
    }
    fn has_reference<'a>(&'a self, id: &'a str) -> Fut<'a, bool> {
        Box::pin(SqliteStore::has_reference(self, id))
    }
    fn owned_upload<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Raw> {
        Box::pin(SqliteStore::owned_upload(self, owner, id))
    }
    fn delete_session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, ()> {
        Box::pin(SqliteStore::delete_session(self, owner, id))
    }
    fn results<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, (Vec<u8>, String)> {
        Box::pin(SqliteStore::results(self, owner, id))
    }
    fn biases<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Option<String>> {
        Box::pin(SqliteStore::biases(self, owner, id))
    }
    fn claim_job(&self, lease: Duration) -> Fut<'_, Option<ClaimedJob>> {
        Box::pin(SqliteStore::claim_job(self, lease))
    }
    fn heartbeat_job<'a>(&'a self, job: &'a ClaimedJob, lease: Duration) -> Fut<'a, ()> {
        Box::pin(SqliteStore::heartbeat_job(self, job, lease))
    }
    fn complete_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        metrics: &'a str,
        points: Vec<u8>,
        footfalls: &'a str,
        biases: &'a str,
    ) -> Fut<'a, ()> {
        Box::pin(SqliteStore::complete_job(
            self, job, metrics, points, footfalls, biases,
        ))
    }
    fn fail_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        error: &'a str,
        permanent: bool,
        policy: &'a RetryPolicy,
    ) -> Fut<'a, bool> {
        Box::pin(SqliteStore::fail_job(self, job, error, permanent, policy))
    }
    fn release_job<'a>(&'a self, job: &'a ClaimedJob) -> Fut<'a, ()> {
        Box::pin(SqliteStore::release_job(self, job))
    }
    fn create_live(&self, new: NewLive) -> Fut<'_, SessionRecord> {
        Box::pin(SqliteStore::create_live(self, new))
    }
    fn live_under_way(&self) -> Fut<'_, Vec<(i64, String)>> {
        Box::pin(SqliteStore::live_under_way(self))
    }
    fn last_batch<'a>(&'a self, id: &'a str) -> Fut<'a, i64> {
        Box::pin(SqliteStore::last_batch(self, id))
    }
    fn batches<'a>(&'a self, id: &'a str) -> Fut<'a, Vec<(i64, Vec<u8>)>> {
        Box::pin(SqliteStore::batches(self, id))
    }
    fn batch_and_before<'a>(
        &'a self,
        id: &'a str,
        seq: i64,
    ) -> Fut<'a, crate::store::backend::BatchAndBefore> {
        Box::pin(SqliteStore::batch_and_before(self, id, seq))
    }
    fn end_live<'a>(&'a self, id: &'a str, epoch: i64) -> Fut<'a, ()> {
        Box::pin(SqliteStore::end_live(self, id, epoch))
    }
    fn fail_live<'a>(&'a self, id: &'a str, epoch: i64, error: &'a str) -> Fut<'a, ()> {
        Box::pin(SqliteStore::fail_live(self, id, epoch, error))
    }
    fn take_live<'a>(
        &'a self,
        id: &'a str,
        node: &'a crate::store::Node,
        lease: Duration,
    ) -> Fut<'a, crate::store::Takeover> {
        Box::pin(SqliteStore::take_live(self, id, node, lease))
    }
    fn renew_live<'a>(&'a self, id: &'a str, epoch: i64, lease: Duration) -> Fut<'a, bool> {
        Box::pin(SqliteStore::renew_live(self, id, epoch, lease))
    }
    fn renew_lives<'a>(&'a self, held: &'a [(String, i64)], lease: Duration) -> Fut<'a, Vec<bool>> {
        Box::pin(SqliteStore::renew_lives(self, held, lease))
    }
    fn live_lease<'a>(&'a self, id: &'a str) -> Fut<'a, Option<crate::store::LiveLease>> {
        Box::pin(SqliteStore::live_lease(self, id))
    }
    fn create_ticket<'a>(
        &'a self,
        hash: &'a str,
        owner: i64,
        session: &'a str,
        ttl: Duration,
        max_per_owner: usize,
    ) -> Fut<'a, ()> {
        Box::pin(SqliteStore::create_ticket(
            self,
            hash,
            owner,
            session,
            ttl,
            max_per_owner,
        ))
    }
    fn redeem_ticket<'a>(&'a self, hash: &'a str) -> Fut<'a, Option<(i64, String)>> {
        Box::pin(SqliteStore::redeem_ticket(self, hash))
    }
    fn batch_sink(&self) -> Fut<'_, Box<dyn BatchSink>> {
        Box::pin(async move {
            let sink: Box<dyn BatchSink> = Box::new(SqliteStore::batch_sink(self).await?);
            Ok(sink)
        })
    }
    fn checkpoint(&self) -> Fut<'_, ()> {
        Box::pin(SqliteStore::checkpoint(self))
    }
    fn new_blob(&self) -> Fut<'_, i64> {
        Box::pin(SqliteStore::new_blob(self))
    }
    fn put_chunk(&self, blob: i64, n: i64, data: Vec<u8>) -> Fut<'_, ()> {
        Box::pin(SqliteStore::put_chunk(self, blob, n, data))
    }
    fn finish_blob(&self, blob: i64, size: u64) -> Fut<'_, ()> {
        Box::pin(SqliteStore::finish_blob(self, blob, size))
    }
    fn delete_blob(&self, blob: i64) -> Fut<'_, ()> {
        Box::pin(SqliteStore::delete_blob(self, blob))
    }
    fn sweep_blobs(&self) -> Fut<'_, u64> {
        Box::pin(SqliteStore::sweep_blobs(self))
    }
    fn blob_chunk(&self, blob: i64, n: i64) -> Fut<'_, Option<Vec<u8>>> {
        Box::pin(SqliteStore::blob_chunk(self, blob, n))
    }
    fn writable(&self, within: Duration) -> Fut<'_, (), Unwritable> {
        Box::pin(SqliteStore::writable(self, within))
    }
    fn room(&self) -> Fut<'_, Room, Unwritable> {
        Box::pin(SqliteStore::room(self))
    }
    fn close(&self) -> std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send + '_>> {
        Box::pin(SqliteStore::close(self))
    }
}
