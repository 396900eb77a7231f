//! The real server on port 0 with a temporary database, a real HTTP client, and keys made by
//! the real `pednav keys create`.

#![allow(dead_code)] // each test file uses its own part of this

use pednav::Config;
use pednav::store::Location;
use reqwest::{Client, Response, StatusCode};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use tempfile::TempDir;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

pub const BIN: &str = env!("CARGO_BIN_EXE_pednav");
pub const SHORT_WALK: &str = "tests/data/xio/short_walk.csv";

/// How long a test waits for a job: the x-io walk takes well under a second in the test
/// profile; this allows for a loaded CI machine without hanging for ever.
pub const JOB_DEADLINE: Duration = Duration::from_secs(60);
const POLL: Duration = Duration::from_millis(50);

pub struct Server {
    pub base: String,
    /// The SQLite file (for tests that look into it); see `location` for the database itself.
    pub db: PathBuf,
    /// Where the database is: this SQLite file, or a Postgres database (`start_at`).
    pub location: Location,
    pub client: Client,
    stop: Option<oneshot::Sender<()>>,
    handle: Option<JoinHandle<Result<(), pednav::server::ServeError>>>,
    _dir: TempDir,
}

impl Server {
    pub async fn start() -> Self {
        Self::start_with(|_| {}).await
    }

    /// Start with the defaults changed by `tune`, on a fresh database.
    pub async fn start_with(tune: impl FnOnce(&mut Config)) -> Self {
        let dir = tempfile::tempdir().expect("temporary directory");
        Self::start_in(dir, tune).await
    }

    /// Start on the database `pednav.db` in `dir` (which may already hold one).
    pub async fn start_in(dir: TempDir, tune: impl FnOnce(&mut Config)) -> Self {
        let db = dir.path().join("pednav.db");
        Self::start_on(dir, Location::Sqlite(db), tune).await
    }

    /// Start on the database at `location`, of either backend (which may already hold one).
    pub async fn start_at(location: Location, tune: impl FnOnce(&mut Config)) -> Self {
        let dir = tempfile::tempdir().expect("temporary directory");
        Self::start_on(dir, location, tune).await
    }

    async fn start_on(dir: TempDir, location: Location, tune: impl FnOnce(&mut Config)) -> Self {
        let db = match &location {
            Location::Sqlite(p) => p.clone(),
            Location::Postgres(_) => dir.path().join("no-sqlite-file"),
        };
        let mut config = Config::new(location.clone());
        tune(&mut config);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind port 0");
        let base = format!("http://{}", listener.local_addr().expect("local address"));
        let (stop, stopped) = oneshot::channel::<()>();
        let handle = tokio::spawn(pednav::serve(config, listener, async {
            let _ = stopped.await;
        }));
        let server = Self {
            base,
            db,
            location,
            client: Client::new(),
            stop: Some(stop),
            handle: Some(handle),
            _dir: dir,
        };
        // The store is opened inside `serve`; wait until it answers.
        let deadline = Instant::now() + JOB_DEADLINE;
        while server.get("/healthz", None).await.ok().map(|r| r.status()) != Some(StatusCode::OK) {
            assert!(Instant::now() < deadline, "server did not come up");
            tokio::time::sleep(POLL).await;
        }
        server
    }

    /// A new API key, made as a user would: the last line `pednav keys create` prints.
    ///
    /// The server runs on the test's runtime, and this waits for the command on the test's
    /// thread. On a current-thread runtime that stops the server mid-transaction whenever one
    /// of its tasks (the health probe, a job's claim) holds SQLite's write lock: the command
    /// then waits out its patience for that lock and fails (`database is locked`, after 30 s).
    /// So a test that makes keys runs on the multi-thread runtime, where another worker
    /// carries the server on.
    pub fn key(&self, name: &str) -> String {
        let current_thread = tokio::runtime::Handle::try_current()
            .is_ok_and(|h| h.runtime_flavor() == tokio::runtime::RuntimeFlavor::CurrentThread);
        assert!(
            !current_thread,
            "Server::key on a current-thread runtime: use #[tokio::test(flavor = \"multi_thread\")]"
        );
        keys_create(Path::new(&db_arg(&self.location)), name)
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// `host:port` of the server, as a raw request's `Host` header names it.
    pub fn addr(&self) -> &str {
        self.base.trim_start_matches("http://")
    }

    /// A plain TCP connection to the server, for requests no HTTP client would send.
    pub async fn tcp(&self) -> tokio::net::TcpStream {
        tokio::net::TcpStream::connect(self.addr())
            .await
            .expect("connect")
    }

    pub async fn get(&self, path: &str, key: Option<&str>) -> reqwest::Result<Response> {
        let mut req = self.client.get(self.url(path));
        if let Some(k) = key {
            req = req.bearer_auth(k);
        }
        req.send().await
    }

    pub async fn delete(&self, path: &str, key: &str) -> reqwest::Result<Response> {
        self.client
            .delete(self.url(path))
            .bearer_auth(key)
            .send()
            .await
    }

    /// GET as JSON, asserting the status.
    pub async fn get_json(&self, path: &str, key: &str, status: StatusCode) -> Value {
        let resp = self.get(path, Some(key)).await.expect("request");
        assert_eq!(resp.status(), status, "GET {path}");
        resp.json().await.expect("JSON body")
    }

    /// Upload `body` with `query` (without the `?`).
    pub async fn upload(&self, key: &str, query: &str, body: Vec<u8>) -> Response {
        self.client
            .post(self.url(&format!("/v1/sessions?{query}")))
            .bearer_auth(key)
            .header("content-type", "text/csv")
            .body(body)
            .send()
            .await
            .expect("upload request")
    }

    /// Upload a multipart `form` (the walk and its parts).
    pub async fn upload_form(&self, key: &str, form: reqwest::multipart::Form) -> Response {
        self.client
            .post(self.url("/v1/sessions"))
            .bearer_auth(key)
            .multipart(form)
            .send()
            .await
            .expect("multipart upload request")
    }

    /// Poll the session until it is done or failed.
    pub async fn wait(&self, key: &str, id: &str) -> Value {
        let deadline = Instant::now() + JOB_DEADLINE;
        loop {
            let s = self
                .get_json(&format!("/v1/sessions/{id}"), key, StatusCode::OK)
                .await;
            if s["status"] == "done" || s["status"] == "failed" {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "session {id} still {}",
                s["status"]
            );
            tokio::time::sleep(POLL).await;
        }
    }

    /// Shut down as SIGTERM would, and check that `serve` returns cleanly; hands back the
    /// database directory.
    pub async fn stop(mut self) -> TempDir {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(h) = self.handle.take() {
            h.await.expect("server task").expect("serve returns Ok");
        }
        let dir = tempfile::tempdir().expect("temporary directory");
        std::mem::replace(&mut self._dir, dir)
    }
}

/// The value `--db` takes for `location`.
pub fn db_arg(location: &Location) -> String {
    match location {
        Location::Sqlite(p) => format!("sqlite:{}", p.display()),
        Location::Postgres(url) => url.clone(),
    }
}

/// `pednav keys create --db DB --name NAME`; the key is the last line.
pub fn keys_create(db: &Path, name: &str) -> String {
    let out = Command::new(BIN)
        .args(["keys", "create", "--db"])
        .arg(db)
        .args(["--name", name])
        .output()
        .expect("run pednav keys create");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("UTF-8 output");
    text.lines().last().expect("a line of output").to_string()
}

/// A problem+json response: checks the media type and the status member, returns the body.
pub async fn problem(resp: Response, status: StatusCode) -> Value {
    assert_eq!(resp.status(), status);
    let ct = resp
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    assert_eq!(ct, "application/problem+json");
    let body: Value = resp.json().await.expect("JSON problem");
    assert_eq!(body["status"], status.as_u16());
    assert!(
        body["title"].is_string() && body["type"].is_string(),
        "{body}"
    );
    assert!(
        body["detail"].as_str().is_some_and(|d| !d.is_empty()),
        "{body}"
    );
    body
}

pub fn short_walk() -> Vec<u8> {
    std::fs::read(SHORT_WALK).expect("read the x-io walk")
}

/// Run the built binary with `args`, to its end.
pub fn pednav(args: &[&str]) -> std::process::Output {
    std::process::Command::new(BIN)
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The one JSON object a successful run printed on stdout.
pub fn json(out: &std::process::Output) -> Value {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// `pednav process FILE ARGS --json`, parsed.
pub fn cli_json(file: &str, args: &[&str]) -> Value {
    let out = Command::new(BIN)
        .arg("process")
        .arg(file)
        .args(args)
        .arg("--json")
        .output()
        .expect("run pednav process");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("CLI JSON")
}

/// The `Location` of a 202 and its session id.
pub async fn accepted(resp: Response) -> (String, Value) {
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let location = resp
        .headers()
        .get("location")
        .and_then(|v| v.to_str().ok())
        .expect("Location header")
        .to_string();
    let body: Value = resp.json().await.expect("session JSON");
    let id = body["id"].as_str().expect("id").to_string();
    assert_eq!(location, format!("/v1/sessions/{id}"));
    (id, body)
}

/// The handshake request for `path` with the pednav.v1 subprotocol and, if given, the key.
pub fn ws_request(
    server: &Server,
    path: &str,
    key: Option<&str>,
) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    let url = server.url(path).replacen("http", "ws", 1);
    let mut req =
        tokio_tungstenite::tungstenite::client::IntoClientRequest::into_client_request(url)
            .expect("request");
    req.headers_mut()
        .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
    if let Some(k) = key {
        req.headers_mut()
            .insert("authorization", format!("Bearer {k}").parse().unwrap());
    }
    req
}
