//! The service's storage, behind one interface ([`Backend`]) with two implementations:
//! SQLite in one file (the default, embedded: [`sqlite`]) and PostgreSQL for several nodes on
//! one database ([`postgres`]). Every SQL statement lives under this module; the HTTP, live and
//! job layers hold a [`Store`], which is the interface, and never name sqlx or SQL. Each
//! backend's schema is in `migrations/<backend>/`, applied when the store opens.

mod backend;
mod blobs;
mod jobs;
mod keys;
mod live;
mod postgres;
mod room;
mod sessions;
mod sqlite;

pub use backend::{Backend, BatchSink, Fut};
pub use blobs::{BlobWriter, CHUNK, HEAD, Staged};
pub use jobs::{ClaimedJob, JobState, RetryPolicy};
pub use keys::{ApiKey, KEY_PREFIX};
pub use live::{
    Batches, LiveLease, NOT_HELD, NewBatch, NewLive, Node, Takeover, csv as live_csv,
    decode as decode_batch, encode as encode_batch, rows as batch_rows, ticket_hash,
    write_csv as write_live_csv,
};
pub use room::{MIN_ROOM, Room};
pub use sessions::{
    Created, Idempotency, NewSession, Raw, Reprocess, SessionFilter, SessionRecord, SessionStatus,
    Upload, UploadBody,
};

pub use crate::clock::Clock;
use std::ffi::OsStr;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// Which database the service runs on: `--db sqlite:PATH` (or a bare path) or
/// `--db postgres://…`.
#[derive(Clone, PartialEq, Eq)]
pub enum Location {
    /// A SQLite file, created with its schema if missing.
    Sqlite(PathBuf),
    /// A PostgreSQL connection URL (`postgres://` or `postgresql://`); the database must
    /// exist, its schema is applied at open.
    Postgres(String),
}

impl Location {
    /// Read `--db`'s value: `postgres://…` or `postgresql://…` is Postgres, `sqlite:PATH` or
    /// `sqlite://PATH` and any other text without a scheme is a SQLite file. Another scheme
    /// (`mysql://…`) is refused rather than taken for a file name.
    pub fn parse(text: &OsStr) -> Result<Self, String> {
        let Some(s) = text.to_str() else {
            return Ok(Location::Sqlite(PathBuf::from(text)));
        };
        if s.starts_with("postgres://") || s.starts_with("postgresql://") {
            return Ok(Location::Postgres(s.to_string()));
        }
        if let Some(rest) = s.strip_prefix("sqlite:") {
            let path = rest.strip_prefix("//").unwrap_or(rest);
            if path.is_empty() {
                return Err(format!("{s}: no file after `sqlite:`"));
            }
            return Ok(Location::Sqlite(PathBuf::from(path)));
        }
        if let Some((scheme, _)) = s.split_once("://")
            && !scheme.is_empty()
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
        {
            return Err(format!(
                "{}: unknown database scheme `{scheme}://`; use `sqlite:PATH` (or a path) or \
                 `postgres://…`",
                Redacted(s)
            ));
        }
        Ok(Location::Sqlite(PathBuf::from(s)))
    }

    /// What is visibly wrong with it before trying to open it: for a SQLite file, a missing
    /// directory or a directory in its place ([`path_problem`]).
    pub fn problem(&self) -> Option<String> {
        match self {
            Location::Sqlite(p) => path_problem(p),
            Location::Postgres(_) => None,
        }
    }
}

impl From<&Path> for Location {
    fn from(p: &Path) -> Self {
        Location::parse(p.as_os_str()).unwrap_or_else(|_| Location::Sqlite(p.to_path_buf()))
    }
}

impl From<&PathBuf> for Location {
    fn from(p: &PathBuf) -> Self {
        Location::from(p.as_path())
    }
}

impl From<PathBuf> for Location {
    fn from(p: PathBuf) -> Self {
        Location::from(p.as_path())
    }
}

/// The location as an operator reads it in logs and errors: a Postgres URL without its
/// password.
impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Sqlite(p) => write!(f, "{}", p.display()),
            Location::Postgres(url) => write!(f, "{}", Redacted(url)),
        }
    }
}

impl fmt::Debug for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Location({self})")
    }
}

/// A URL shown with the password of its user info replaced by `***`.
struct Redacted<'a>(&'a str);

impl fmt::Display for Redacted<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let url = self.0;
        let Some((scheme, rest)) = url.split_once("://") else {
            return f.write_str(url);
        };
        let authority_end = rest.find(['/', '?', '#']).unwrap_or(rest.len());
        let (authority, tail) = rest.split_at(authority_end);
        match authority.rsplit_once('@') {
            Some((user_info, host)) => match user_info.split_once(':') {
                Some((user, _)) => write!(f, "{scheme}://{user}:***@{host}{tail}"),
                None => f.write_str(url),
            },
            None => f.write_str(url),
        }
    }
}

/// The database, as the service's layers hold it: the interface, whichever backend is behind
/// it. Cheap to clone (one `Arc`).
#[derive(Debug, Clone)]
pub struct Store(Arc<dyn Backend>);

impl std::ops::Deref for Store {
    type Target = dyn Backend;
    fn deref(&self) -> &Self::Target {
        self.0.as_ref()
    }
}

impl Store {
    /// Open the database at `location` and apply its backend's migrations.
    pub async fn open(location: impl Into<Location>) -> Result<Self> {
        Self::open_capped(location, None).await
    }

    /// [`Store::open`], with a SQLite database and its upload files kept to `max_bytes` at
    /// most together (`serve --max-db-mib`): a write that would grow them past that fails as
    /// a full disk does
    /// (`StoreError::Full`). Postgres has no such cap of its own (a quota is the database
    /// server's business): asking for one there is refused.
    pub async fn open_capped(
        location: impl Into<Location>,
        max_bytes: Option<u64>,
    ) -> Result<Self> {
        Self::open_with(location, max_bytes, Clock::system()).await
    }

    /// [`Store::open_capped`] with `clock` as its time (a test's [`crate::clock::ManualClock`]).
    pub async fn open_with(
        location: impl Into<Location>,
        max_bytes: Option<u64>,
        clock: Clock,
    ) -> Result<Self> {
        match location.into() {
            Location::Sqlite(path) => Ok(Store(Arc::new(
                sqlite::SqliteStore::open(&path, max_bytes, clock).await?,
            ))),
            Location::Postgres(url) => {
                if max_bytes.is_some() {
                    return Err(StoreError::Other(
                        "a size cap (--max-db-mib) applies to SQLite databases only; on \
                         Postgres use the database server's own limits"
                            .into(),
                    ));
                }
                Ok(Store(Arc::new(postgres::PgStore::open(&url, clock).await?)))
            }
        }
    }

    /// Store the session, its raw upload and its job in one transaction: once this returns,
    /// the upload survives a crash and will be processed. With an `Idempotency-Key` seen
    /// before, nothing is stored: the earlier session is returned, or refused if the request
    /// differs. Two uploads racing with one key meet at the unique index; the loser replays.
    pub async fn create_session(&self, new: NewSession, body: UploadBody) -> Result<Created> {
        if let Some(i) = &new.idempotency
            && let Some(earlier) = self.0.idempotent(new.owner_key_id, i).await?
        {
            return Ok(earlier);
        }
        let staged = match body {
            UploadBody::Staged(s) => *s,
            UploadBody::Bytes(b) => self.stage(&b).await?,
        };
        let created = self.0.insert_session(&new, staged.id()).await?;
        if matches!(created, Created::New(_)) {
            staged.keep();
        }
        Ok(created)
    }

    /// Begin an upload in chunks, its SHA-256 taken as it is written if `hashed` (what an
    /// `Idempotency-Key` compares).
    pub async fn blob_writer(&self, hashed: bool) -> Result<BlobWriter> {
        let id = self.0.new_blob().await?;
        Ok(BlobWriter::new(self.clone(), id, hashed))
    }

    /// Store `bytes` as a blob (an upload already in memory), hashed.
    pub async fn stage(&self, bytes: &[u8]) -> Result<Staged> {
        let mut w = self.blob_writer(true).await?;
        w.write(bytes).await?;
        w.finish().await
    }
}

/// SQLite's primary result code for a full database or disk.
const SQLITE_FULL: i32 = 13;

/// A storage failure, classified once so the API can answer 404 or 409 without looking at
/// either database's error codes.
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
            sqlx::Error::Database(d) if is_full(d.as_ref()) => {
                StoreError::Full(d.message().to_string())
            }
            sqlx::Error::Io(io) if io.kind() == std::io::ErrorKind::StorageFull => {
                StoreError::Full(io.to_string())
            }
            _ => StoreError::Other(Box::new(e)),
        }
    }
}

/// Postgres' SQLSTATE for a full disk (class 53, insufficient resources: `disk_full`).
const PG_DISK_FULL: &str = "53100";

/// Postgres' SQLSTATE for a write in a read-only transaction (a standby, or
/// `default_transaction_read_only`).
const PG_READ_ONLY: &str = "25006";

/// Is it a Postgres error (whose code is a SQLSTATE), rather than SQLite's (a number)?
fn is_postgres(d: &dyn sqlx::error::DatabaseError) -> bool {
    d.try_downcast_ref::<sqlx::postgres::PgDatabaseError>()
        .is_some()
}

/// Is it "the disk is full"? SQLITE_FULL (13): the disk is full, or the database reached
/// `max_page_count` (SQLite reports a write that fails with ENOSPC as this too); Postgres'
/// `disk_full`.
fn is_full(d: &dyn sqlx::error::DatabaseError) -> bool {
    let code = d.code();
    if is_postgres(d) {
        return code.as_deref() == Some(PG_DISK_FULL);
    }
    code.and_then(|c| c.parse::<i32>().ok())
        .is_some_and(|c| c & 0xff == SQLITE_FULL)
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

    /// What a failure to open the database says, if it was the database's (through the
    /// migrator too): so that `serve` can tell a corrupt file from a failing machine.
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
        let text = e.to_string();
        let sqlx::Error::Database(d) = e else {
            return Unwritable::Other(text);
        };
        if is_postgres(d.as_ref()) {
            return match d.code().as_deref() {
                Some(PG_READ_ONLY) => Unwritable::ReadOnly(text),
                Some(PG_DISK_FULL) => Unwritable::Full(text),
                _ => Unwritable::Other(text),
            };
        }
        // SQLite's primary result codes (the low byte of the extended code):
        // SQLITE_PERM 3, SQLITE_READONLY 8, SQLITE_CORRUPT 11, SQLITE_FULL 13 (as
        // `StoreError::Full`), SQLITE_CANTOPEN 14, SQLITE_NOTADB 26.
        let code = d.code().and_then(|c| c.parse::<i32>().ok());
        match code.map(|c| c & 0xff) {
            Some(3 | 8 | 14) => Unwritable::ReadOnly(text),
            Some(11 | 26) => Unwritable::Corrupt(text),
            Some(SQLITE_FULL) => Unwritable::Full(text),
            _ => Unwritable::Other(text),
        }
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
