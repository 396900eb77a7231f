//! One behavioural suite of the store interface, run against both backends: every case is a
//! function of a fresh [`Store`], and `both!` makes a SQLite test and a Postgres test of it.
//!
//! Postgres: the URL of a server (whose user may create databases) is read from
//! `PEDNAV_TEST_POSTGRES`, e.g. `postgres://postgres@127.0.0.1:5433/postgres`; each case runs
//! in a database of its own, made for it and dropped after. Where the variable is unset the
//! Postgres cases say that they were skipped and pass, unless `PEDNAV_TEST_POSTGRES_REQUIRED`
//! is set (`.ci/run` sets both): then a missing or unreachable server fails them.

mod cases;
pub mod file;
mod nodes;
mod service;

use pednav::store::{Location, Store};
use sqlx::Connection;

/// The environment variable with the Postgres server's URL.
pub const URL_VAR: &str = "PEDNAV_TEST_POSTGRES";
/// Set (to anything): a Postgres case without a server fails rather than skips.
pub const REQUIRED_VAR: &str = "PEDNAV_TEST_POSTGRES_REQUIRED";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Sqlite,
    Postgres,
}

/// A database made for one test, removed by [`Db::finish`] (a test that panics leaves its
/// Postgres database behind in the throwaway cluster, which is stopped and deleted anyway).
pub struct Db {
    pub location: Location,
    _dir: Option<tempfile::TempDir>,
    /// The server's URL and the database's name, to drop it.
    postgres: Option<(String, String)>,
}

impl Db {
    /// A fresh, empty database of `kind`, or `None` (said on stderr) if it is Postgres and
    /// no server is given and none is required.
    pub async fn fresh(kind: Kind, test: &str) -> Option<Self> {
        match kind {
            Kind::Sqlite => {
                let dir = tempfile::tempdir().expect("temporary directory");
                Some(Db {
                    location: Location::Sqlite(dir.path().join("pednav.db")),
                    _dir: Some(dir),
                    postgres: None,
                })
            }
            Kind::Postgres => {
                let server = postgres_url(test)?;
                let name = format!(
                    "pednav_test_{}",
                    pednav::store::hex(&pednav::store::random_bytes::<6>().expect("random"))
                );
                let mut admin = sqlx::PgConnection::connect(&server)
                    .await
                    .unwrap_or_else(|e| panic!("{URL_VAR}: connecting to the server: {e}"));
                sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
                    .execute(&mut admin)
                    .await
                    .expect("CREATE DATABASE");
                let _ = admin.close().await;
                Some(Db {
                    location: Location::Postgres(with_database(&server, &name)),
                    _dir: None,
                    postgres: Some((server, name)),
                })
            }
        }
    }

    /// The store on it, on a manual clock of its own (`cases::clock` moves it).
    pub async fn open(&self) -> Store {
        Store::open_with(
            self.location.clone(),
            None,
            pednav::clock::ManualClock::new().clock(),
        )
        .await
        .unwrap_or_else(|e| panic!("opening {}: {e}", self.location))
    }

    /// The value `serve --db` takes for it.
    pub fn arg(&self) -> String {
        match &self.location {
            Location::Sqlite(p) => format!("sqlite:{}", p.display()),
            Location::Postgres(url) => url.clone(),
        }
    }

    /// Drop the test's Postgres database (its store must be closed).
    pub async fn finish(self) {
        if let Some((server, name)) = &self.postgres {
            let mut admin = sqlx::PgConnection::connect(server)
                .await
                .expect("connecting to drop the test database");
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "DROP DATABASE IF EXISTS {name} WITH (FORCE)"
            )))
            .execute(&mut admin)
            .await
            .expect("DROP DATABASE");
            let _ = admin.close().await;
        }
    }
}

/// The Postgres server to test against, or `None` after saying the test `test` is skipped.
fn postgres_url(test: &str) -> Option<String> {
    match std::env::var(URL_VAR) {
        Ok(url) if !url.is_empty() => Some(url),
        _ if std::env::var_os(REQUIRED_VAR).is_some() => {
            panic!("{REQUIRED_VAR} is set but {URL_VAR} is not: no Postgres server to test on")
        }
        _ => {
            eprintln!("{test}: skipped on Postgres ({URL_VAR} is not set)");
            None
        }
    }
}

/// `url` with its database (the path) replaced by `name`.
fn with_database(url: &str, name: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((b, q)) => (b, Some(q)),
        None => (url, None),
    };
    let scheme_end = base.find("://").map_or(0, |i| i + 3);
    let authority = match base[scheme_end..].find('/') {
        Some(i) => &base[..scheme_end + i],
        None => base,
    };
    match query {
        Some(q) => format!("{authority}/{name}?{q}"),
        None => format!("{authority}/{name}"),
    }
}

/// A SQLite test and a Postgres test of the case `cases::$name(store)`.
macro_rules! both {
    ($($name:ident),* $(,)?) => {$(
        mod $name {
            use super::Kind;
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                super::run(Kind::Sqlite, stringify!($name), super::cases::$name).await
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                super::run(Kind::Postgres, stringify!($name), super::cases::$name).await
            }
        }
    )*};
}

/// Run `case` on a fresh store of `kind`, then close it and drop the database.
async fn run<F, Fut>(kind: Kind, name: &str, case: F)
where
    F: FnOnce(Store) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let Some(db) = Db::fresh(kind, name).await else {
        return;
    };
    let store = db.open().await;
    case(store.clone()).await;
    store.close().await;
    db.finish().await;
}

both!(
    keys,
    sessions_and_uploads,
    idempotency,
    listing,
    queue_states,
    queue_no_double_claims,
    lease_expiry,
    delete_and_reprocess,
    live_walks,
    live_leases,
    live_leases_renewed_together,
    live_tickets,
    batch_group_commit,
    batch_index_passes,
    blobs_in_chunks,
    readiness,
);

#[test]
fn with_database_replaces_the_path() {
    assert_eq!(
        with_database("postgres://u@h:5/postgres", "t1"),
        "postgres://u@h:5/t1"
    );
    assert_eq!(
        with_database("postgres://u@h:5/postgres?sslmode=disable", "t1"),
        "postgres://u@h:5/t1?sslmode=disable"
    );
    assert_eq!(with_database("postgres://u@h", "t1"), "postgres://u@h/t1");
}

/// A SQLite database made by the service before the store had two backends (main at
/// migration 0006: `tests/data/store/main-0006.db.gz`, one key and one done session of the
/// first lines of the x-io walk) opens, and reads as it was written: the migrations moved to
/// `migrations/sqlite/` with their versions and checksums.
#[tokio::test]
async fn sqlite_made_before_opens_and_migrates() {
    use std::io::Read;
    let dir = tempfile::tempdir().expect("temporary directory");
    let db = dir.path().join("old.db");
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(
        std::fs::File::open("tests/data/store/main-0006.db.gz").expect("fixture"),
    )
    .read_to_end(&mut bytes)
    .expect("gunzip");
    std::fs::write(&db, bytes).expect("write");
    let store = Store::open(Location::Sqlite(db)).await.expect("opens");
    let keys = store.list_keys().await.expect("keys");
    assert_eq!(keys.len(), 1);
    assert_eq!(keys[0].name, "fixture");
    let sessions = store
        .sessions(
            keys[0].id,
            &pednav::store::SessionFilter {
                limit: 10,
                ..Default::default()
            },
        )
        .await
        .expect("sessions");
    assert_eq!(sessions.len(), 1);
    let s = &sessions[0];
    assert_eq!(
        (s.status, s.name.as_deref()),
        (pednav::store::SessionStatus::Done, Some("fixture"))
    );
    // Its upload: the walk's first lines, cut at the last line end in its first 4000 bytes.
    let walk = crate::common::short_walk();
    let end = walk[..4000]
        .iter()
        .rposition(|b| *b == b'\n')
        .expect("a line")
        + 1;
    assert_eq!(
        store
            .upload(&s.id)
            .await
            .expect("upload")
            .file()
            .expect("a file")
            .0,
        &walk[..end]
    );
    assert!(store.results(keys[0].id, &s.id).await.is_ok());
    store
        .writable(std::time::Duration::from_secs(5))
        .await
        .expect("writable");
    store.close().await;
}
