//! `pednav serve` itself: it listens where told, answers, and stops cleanly on SIGTERM.

#![cfg(unix)]

use crate::common;

use common::BIN;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// How long the binary may take to start, or to stop after SIGTERM, on a loaded machine.
const PATIENCE: Duration = Duration::from_secs(30);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_answers_and_stops_on_sigterm() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let db = dir.path().join("service.db");
    let mut child = Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1", "--db"])
        .arg(&db)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("start pednav serve");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let addr = loop {
        let line = rx.recv_timeout(PATIENCE).expect("a log line");
        if let Some(rest) = line.split("listening on http://").nth(1) {
            break rest.split(',').next().expect("address").to_string();
        }
    };
    let health = reqwest::get(format!("http://{addr}/healthz"))
        .await
        .expect("request");
    assert_eq!(health.status(), reqwest::StatusCode::OK);
    assert!(db.exists(), "the database was created");

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(killed.success());
    let mut said_so = false;
    while let Ok(line) = rx.recv_timeout(PATIENCE) {
        said_so |= line.contains("shutting down");
    }
    let status = child.wait().expect("wait for pednav serve");
    assert!(status.success(), "exit status {status}");
    assert!(said_so, "no shutdown line in the log");
}
