//! A new user's first hour: the README's steps with the real binary, where they went wrong.

#![cfg(unix)]

use crate::common::BIN;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Fresh databases opened by `serve` and `keys create` started together. Before the open
/// lock, 11 of 20 such runs failed with the built binary; each run takes a fraction of a
/// second.
const RACE_RUNS: usize = 20;
/// How long the binary may take to start or stop on a loaded machine.
const PATIENCE: Duration = Duration::from_secs(30);

fn serve(db: &Path) -> Child {
    Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1", "--db"])
        .arg(db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav serve")
}

fn keys_create(db: &Path) -> Child {
    Command::new(BIN)
        .args(["keys", "create", "--name", "alice", "--db"])
        .arg(db)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav keys create")
}

/// The server's stderr lines, as they come.
fn lines(child: &mut Child) -> mpsc::Receiver<String> {
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The address the server says it listens on, or everything it said before it exited.
fn listening(rx: &mpsc::Receiver<String>) -> Result<String, String> {
    let mut said = Vec::new();
    let deadline = Instant::now() + PATIENCE;
    while let Ok(line) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        if let Some(rest) = line.split("listening on http://").nth(1) {
            return Ok(rest.split(',').next().unwrap_or_default().to_string());
        }
        said.push(line);
    }
    Err(said.join("\n"))
}

fn stop(child: &mut Child) -> std::process::ExitStatus {
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(killed.success());
    child.wait().expect("wait for pednav serve")
}

fn text(o: &Output) -> String {
    format!(
        "status {}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_and_keys_create_on_a_fresh_database_both_succeed() {
    for run in 0..RACE_RUNS {
        let dir = tempfile::tempdir().expect("temporary directory");
        let db = dir.path().join("pednav.db");
        // Either one first, as a shell starting `serve &` and then `keys create` may.
        let (mut server, keys) = if run % 2 == 0 {
            let s = serve(&db);
            (s, keys_create(&db))
        } else {
            let k = keys_create(&db);
            (serve(&db), k)
        };
        let rx = lines(&mut server);
        let keys = keys.wait_with_output().expect("keys create");
        assert!(
            keys.status.success(),
            "run {run}: keys create: {}",
            text(&keys)
        );
        let stdout = String::from_utf8_lossy(&keys.stdout);
        let key = stdout.lines().last().unwrap_or_default();
        assert!(
            key.len() >= 32 && !key.contains(' '),
            "run {run}: the last line is not a key: {stdout:?}"
        );
        let addr = listening(&rx).unwrap_or_else(|said| {
            let _ = server.kill();
            panic!("run {run}: the server did not listen; it said:\n{said}")
        });
        let sessions = reqwest::Client::new()
            .get(format!("http://{addr}/v1/sessions"))
            .bearer_auth(key)
            .send()
            .await
            .expect("request");
        assert_eq!(
            sessions.status(),
            reqwest::StatusCode::OK,
            "run {run}: the new key is not taken"
        );
        let status = stop(&mut server);
        let rest: Vec<String> = rx.try_iter().collect();
        assert!(
            status.success(),
            "run {run}: serve exited {status}:\n{}",
            rest.join("\n")
        );
    }
}

#[test]
fn serve_on_a_missing_directory_says_why_once_and_never_listens() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let db = dir.path().join("missing").join("x.db");
    let out = Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(&db)
        .output()
        .expect("run pednav serve");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(!stderr.contains("listening"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("--db") && stderr.contains("no directory"),
        "names the flag and the reason: {stderr}"
    );
    let missing = dir.path().join("missing");
    assert_eq!(
        stderr.matches(&*missing.to_string_lossy()).count(),
        2,
        "the path, then the directory, each once: {stderr}"
    );
    assert!(!missing.exists(), "nothing was created");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_resolves_a_host_name() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let mut server = Command::new(BIN)
        .args(["serve", "--listen", "localhost:0", "--workers", "1", "--db"])
        .arg(dir.path().join("pednav.db"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav serve");
    let rx = lines(&mut server);
    let addr = listening(&rx).unwrap_or_else(|said| {
        let _ = server.kill();
        panic!("`--listen localhost:0` was refused:\n{said}")
    });
    let health = reqwest::get(format!("http://{addr}/healthz"))
        .await
        .expect("request");
    assert_eq!(health.status(), reqwest::StatusCode::OK);
    assert!(stop(&mut server).success());
}
