//! The service's storage: SQLite through sqlx. Every SQL statement lives in this module, one
//! file per table group, because the API and the worker share it. The schema is in
//! `migrations/`, applied when the store opens.

mod blobs;
mod jobs;
mod keys;
mod live;
mod room;
mod sessions;

pub use blobs::{BlobWriter, CHUNK, HEAD, Staged};
pub use jobs::{ClaimedJob, RetryPolicy};
pub use keys::ApiKey;
pub use live::{BatchSink, NewLive, decode as decode_batch, encode as encode_batch};
pub use room::{MIN_ROOM, Room};
pub use sessions::{
    Created, Idempotency, NewSession, Raw, Reprocess, SessionFilter, SessionRow, Status, UploadBody,
};

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// How long a connection waits for another writer before `SQLITE_BUSY`. Uploads and the
/// workers write concurrently; their transactions are short, so a few seconds is plenty.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Bytes a WAL file keeps when it starts over (`PRAGMA journal_size_limit`).
const JOURNAL_SIZE_LIMIT: u64 = 1 << 20;

/// Connections of the pool that reads upload chunks (see `Store::chunk_reads`).
const CHUNK_READERS: u32 = 4;

/// SQLite's default page size [bytes], which this schema keeps.
const PAGE_SIZE: u64 = 4096;

/// Connections in the pool: SQLite has one writer at a time, readers run beside it in WAL mode.
const MAX_CONNECTIONS: u32 = 8;

/// SQLite's primary result code for a full database or disk.
const SQLITE_FULL: i32 = 13;

/// A storage failure, classified once so the API can answer 404 or 409 without looking at
/// SQLite error codes.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("not found")]
    NotFound,
    #[error("conflict: {0}")]
    Conflict(String),
    /// The disk (or the database's cap, `serve --max-db-mib`) is full: nothing more can be
    /// written until room is made. The caller's request was not at fault.
    #[error("storage is full: {0}")]
    Full(String),
    #[error("storage: {0}")]
    Other(#[source] Box<dyn std::error::Error + Send + Sync>),
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        match &e {
            sqlx::Error::RowNotFound => StoreError::NotFound,
            sqlx::Error::Database(d) if d.is_unique_violation() || d.is_foreign_key_violation() => {
                StoreError::Conflict(d.message().to_string())
            }
            // SQLITE_FULL (13): the disk is full, or the database reached `max_page_count`.
            // SQLite reports a write that fails with ENOSPC as this too.
            sqlx::Error::Database(d)
                if d.code()
                    .and_then(|c| c.parse::<i32>().ok())
                    .is_some_and(|c| c & 0xff == SQLITE_FULL) =>
            {
                StoreError::Full(d.message().to_string())
            }
            sqlx::Error::Io(io) if io.kind() == std::io::ErrorKind::StorageFull => {
                StoreError::Full(io.to_string())
            }
            _ => StoreError::Other(Box::new(e)),
        }
    }
}

impl From<sqlx::migrate::MigrateError> for StoreError {
    fn from(e: sqlx::migrate::MigrateError) -> Self {
        StoreError::Other(Box::new(e))
    }
}

impl StoreError {
    /// The same error again, for each of several callers one statement failed for (a group
    /// commit): its class kept, its cause as text.
    pub fn again(&self) -> Self {
        match self {
            StoreError::NotFound => StoreError::NotFound,
            StoreError::Conflict(m) => StoreError::Conflict(m.clone()),
            StoreError::Full(m) => StoreError::Full(m.clone()),
            StoreError::Other(e) => StoreError::Other(e.to_string().into()),
        }
    }
}

pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// Why the database cannot take a write ([`Store::writable`]), in words for an operator.
#[derive(Debug, thiserror::Error)]
pub enum Unwritable {
    #[error("the database is read-only: {0}")]
    ReadOnly(String),
    #[error("the database file is corrupt or not a database: {0}")]
    Corrupt(String),
    #[error("the disk holding the database is full: {0}")]
    Full(String),
    #[error("the database did not take a write within {} s", .0.as_secs())]
    Busy(Duration),
    #[error("the database cannot be written: {0}")]
    Other(String),
}

impl Unwritable {
    /// Is it the database file's own fault (read-only, corrupt: the operator gave a file that
    /// will not do), rather than the machine's (a full disk, a lock held)?
    pub fn is_the_files(&self) -> bool {
        matches!(self, Unwritable::ReadOnly(_) | Unwritable::Corrupt(_))
    }

    /// What a failure to open the database says, if it was SQLite's (through the migrator
    /// too): so that `serve` can tell a corrupt file from a failing machine.
    pub fn of_open(e: &StoreError) -> Option<Self> {
        let StoreError::Other(source) = e else {
            return None;
        };
        let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(source.as_ref());
        while let Some(c) = cause {
            if let Some(sql) = c.downcast_ref::<sqlx::Error>() {
                return Some(Self::from(sql));
            }
            cause = c.source();
        }
        None
    }
}

impl From<&sqlx::Error> for Unwritable {
    fn from(e: &sqlx::Error) -> Self {
        // SQLite's primary result codes (the low byte of the extended code):
        // SQLITE_PERM 3, SQLITE_READONLY 8, SQLITE_CORRUPT 11, SQLITE_FULL 13 (as
        // `StoreError::Full`), SQLITE_CANTOPEN 14, SQLITE_NOTADB 26.
        let code = match e {
            sqlx::Error::Database(d) => d.code().and_then(|c| c.parse::<i32>().ok()),
            _ => None,
        };
        let text = e.to_string();
        match code.map(|c| c & 0xff) {
            Some(3 | 8 | 14) => Unwritable::ReadOnly(text),
            Some(11 | 26) => Unwritable::Corrupt(text),
            Some(SQLITE_FULL) => Unwritable::Full(text),
            _ => Unwritable::Other(text),
        }
    }
}

/// The database: a connection pool with the schema applied.
#[derive(Debug, Clone)]
pub struct Store {
    pool: SqlitePool,
    /// Connections for reading upload chunks (`/raw`, the worker) alone: many large reads at
    /// once queue here, never for a connection of `pool` that a small request waits for.
    chunk_reads: SqlitePool,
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
}

/// The write lock of an ordinary writer (see `Store::gate`).
struct Writing<'a> {
    _write: tokio::sync::MutexGuard<'a, ()>,
    _gate: tokio::sync::MutexGuard<'a, ()>,
}

impl Store {
    /// Open (creating if missing) the database at `path` and apply the migrations.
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
    pub async fn open(path: &Path) -> Result<Self> {
        Self::open_capped(path, None).await
    }

    /// [`Store::open`], with the database kept to `max_bytes` at most (`serve --max-db-mib`):
    /// a write that would grow it past that fails as a full disk does (`StoreError::Full`).
    /// SQLite's `max_page_count` is a setting of each connection, so every connection the
    /// store opens sets it.
    pub async fn open_capped(path: &Path, max_bytes: Option<u64>) -> Result<Self> {
        if let Some(problem) = path_problem(path) {
            return Err(StoreError::Other(problem.into()));
        }
        let lock = open_lock(path).await?;
        let result = Self::open_locked(path, max_bytes).await;
        drop(lock);
        result
    }

    async fn open_locked(path: &Path, max_bytes: Option<u64>) -> Result<Self> {
        let mut options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(BUSY_TIMEOUT)
            // What a WAL that has been checkpointed whole is cut back to when it starts over;
            // unset, it kept its largest size for ever.
            .pragma("journal_size_limit", JOURNAL_SIZE_LIMIT.to_string())
            .foreign_keys(true);
        if let Some(max) = max_bytes {
            options = options.pragma("max_page_count", (max / PAGE_SIZE).max(1).to_string());
        }
        let pool = SqlitePoolOptions::new()
            .max_connections(MAX_CONNECTIONS)
            .connect_with(options.clone())
            .await?;
        sqlx::migrate!("./migrations").run(&pool).await?;
        let chunk_reads = SqlitePoolOptions::new()
            .max_connections(CHUNK_READERS)
            .connect_with(options.clone().read_only(true))
            .await?;
        Ok(Self {
            pool,
            chunk_reads,
            options,
            write: Arc::new(tokio::sync::Mutex::new(())),
            gate: Arc::new(tokio::sync::Mutex::new(())),
            checkpointer: Arc::default(),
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

    /// Can the database take a write now? One small transaction that commits: it counts one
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

    /// Close the pool, waiting for connections to be returned.
    pub async fn close(&self) {
        self.chunk_reads.close().await;
        self.pool.close().await;
    }
}

/// What is wrong with `path` as a database to open or create, if something visibly is: its
/// directory is missing, or it is a directory itself. (SQLite only says "unable to open
/// database file".)
pub fn path_problem(path: &Path) -> Option<String> {
    if path.is_dir() {
        return Some(format!(
            "{} is a directory, not a database file",
            path.display()
        ));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    (!dir.is_dir()).then(|| {
        format!(
            "{}: there is no directory {} to create the database in",
            path.display(),
            dir.display()
        )
    })
}

/// The file whose lock is held while a process opens the database (see `Store::open`).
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

/// Milliseconds since the Unix epoch, now.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

/// RFC 3339 UTC text with milliseconds, e.g. `2026-12-12T09:15:17.123Z`.
pub fn rfc3339(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let millis = ms.rem_euclid(1000);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Days to civil date: Howard Hinnant's `civil_from_days`.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Unix milliseconds of an RFC 3339 date-time (`2026-12-12T09:15:17Z`, with optional
/// fraction and a `Z` or `±hh:mm` offset; `t`, `z` and a space for `T` accepted as §5.6
/// allows). `None` for anything else, or an impossible date.
pub fn parse_rfc3339(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = b.get(r)?;
        t.iter()
            .all(u8::is_ascii_digit)
            .then(|| t.iter().fold(0i64, |n, d| n * 10 + i64::from(d - b'0')))
    };
    if b.len() < 20 || b[4] != b'-' || b[7] != b'-' || !matches!(b[10], b'T' | b't' | b' ') {
        return None;
    }
    if b[13] != b':' || b[16] != b':' {
        return None;
    }
    let (year, month, day) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (hour, minute, second) = (num(11..13)?, num(14..16)?, num(17..19)?);
    let mut i = 19;
    let mut millis = 0;
    if b[i] == b'.' {
        let start = i + 1;
        i = start;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i == start {
            return None;
        }
        // Milliseconds: the first three digits, the rest truncated.
        let digits = &s[start..i.min(start + 3)];
        millis = digits.parse::<i64>().ok()? * 10i64.pow(3 - digits.len() as u32);
    }
    let offset_min = match b.get(i..)? {
        [b'Z' | b'z'] => 0,
        [sign @ (b'+' | b'-'), _, _, b':', _, _] => {
            let (h, m) = (num(i + 1..i + 3)?, num(i + 4..i + 6)?);
            if h > 23 || m > 59 {
                return None;
            }
            if *sign == b'+' {
                h * 60 + m
            } else {
                -(h * 60 + m)
            }
        }
        _ => return None,
    };
    let leap = year % 4 == 0 && (year % 100 != 0 || year % 400 == 0);
    let month_days = [
        31,
        if leap { 29 } else { 28 },
        31,
        30,
        31,
        30,
        31,
        31,
        30,
        31,
        30,
        31,
    ];
    // Second 60 is a leap second (§5.6); it is read as the next second.
    if !(1..=12).contains(&month)
        || day < 1
        || day > month_days[(month - 1) as usize]
        || hour > 23
        || minute > 59
        || second > 60
    {
        return None;
    }
    // Civil date to days: Howard Hinnant's `days_from_civil`.
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    let secs = days * 86_400 + hour * 3600 + minute * 60 + second - offset_min * 60;
    Some(secs * 1000 + millis)
}

/// `n` random bytes from the operating system.
pub fn random_bytes<const N: usize>() -> Result<[u8; N]> {
    let mut buf = [0u8; N];
    getrandom::fill(&mut buf).map_err(|e| StoreError::Other(e.to_string().into()))?;
    Ok(buf)
}

/// Lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes
        .iter()
        .fold(String::with_capacity(2 * bytes.len()), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56.789 UTC.
        assert_eq!(rfc3339(951_827_696_789), "2000-02-29T12:34:56.789Z");
        assert_eq!(rfc3339(1_798_761_599_999), "2026-12-31T23:59:59.999Z");
    }

    #[test]
    fn rfc3339_parses_what_it_writes_and_offsets() {
        for ms in [0, 951_827_696_789, 1_798_761_599_999, 4_102_444_800_000] {
            assert_eq!(parse_rfc3339(&rfc3339(ms)), Some(ms), "{}", rfc3339(ms));
        }
        assert_eq!(parse_rfc3339("1970-01-01T01:00:00+01:00"), Some(0));
        assert_eq!(parse_rfc3339("1969-12-31T19:00:00-05:00"), Some(0));
        assert_eq!(parse_rfc3339("1970-01-01t00:00:00.5z"), Some(500));
        assert_eq!(parse_rfc3339("1970-01-01 00:00:00.123456Z"), Some(123));
        for bad in [
            "",
            "2026-12-12",
            "2026-12-12T10:00:00",
            "2026-13-01T00:00:00Z",
            "2026-02-29T00:00:00Z",
            "2026-12-12T24:00:00Z",
            "2026-12-12T10:00:00.Z",
            "2026-12-12T10:00:00+1:00",
            "2026-12-12T10:00:00Zjunk",
            "+026-12-12T10:00:00Z",
        ] {
            assert_eq!(parse_rfc3339(bad), None, "{bad}");
        }
    }
}
