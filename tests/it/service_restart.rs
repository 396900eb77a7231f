//! The real binary killed with SIGKILL while a job runs, then started again on the same
//! database: every upload answered 202 is still there, the killed job runs again once its
//! lease has passed, and every session ends `done` with the CLI's metrics.

use crate::common;

use common::{BIN, JOB_DEADLINE, cli_json, keys_create};
use pednav::store::Store;
use reqwest::{Client, StatusCode};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `pednav serve` on port 0 with one worker and a 2 s lease; returns the child and its URL,
/// read from the line it logs when listening. Its log keeps being drained so it never blocks.
fn serve(db: &Path) -> (Child, String) {
    let mut child = Command::new(BIN)
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--workers",
            "1",
            "--job-lease-s",
            "2",
        ])
        .arg("--db")
        .arg(db)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("start pednav serve");
    let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
    let base = loop {
        let line = lines
            .next()
            .expect("serve exited before listening")
            .expect("read its log");
        if let Some(rest) = line.split("listening on ").nth(1) {
            break rest
                .split([',', ' '])
                .next()
                .expect("an address")
                .to_string();
        }
    };
    std::thread::spawn(move || lines.for_each(drop));
    (child, base)
}

async fn status(client: &Client, base: &str, key: &str, id: &str) -> Value {
    let resp = client
        .get(format!("{base}/v1/sessions/{id}"))
        .bearer_auth(key)
        .send()
        .await
        .expect("GET session");
    assert_eq!(resp.status(), StatusCode::OK);
    resp.json().await.expect("JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_killed_mid_run_completes_after_restart_with_nothing_lost() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let db = dir.path().join("pednav.db");
    // A 5-minute walk: long enough to be caught running, short enough for CI.
    let walk_dir = dir.path().join("walk");
    let out = Command::new(BIN)
        .args([
            "simulate", "--rounds", "10", "--scheme", "2", "--seed", "7", "--out",
        ])
        .arg(&walk_dir)
        .output()
        .expect("simulate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let walk_path = walk_dir.join("imu.csv");
    let walk = std::fs::read(&walk_path).expect("the walk");
    let key = keys_create(&db, "alice");
    let client = Client::new();

    const WALKS: usize = 6;
    let (mut first, mut base) = serve(&db);
    let mut ids = Vec::new();
    for i in 0..WALKS {
        let resp = client
            .post(format!(
                "{base}/v1/sessions?name=walk{i}&latitude_deg=52.94&height_m=50"
            ))
            .bearer_auth(&key)
            .header("content-type", "text/csv")
            .body(walk.clone())
            .send()
            .await
            .expect("upload");
        assert_eq!(resp.status(), StatusCode::ACCEPTED);
        let s: Value = resp.json().await.expect("JSON");
        ids.push(s["id"].as_str().expect("id").to_string());
    }
    // Kill the server the moment a job is seen running (one worker: one at a time). The job
    // may finish between the look and the kill; then the kill did not land mid-run, and the
    // server is started again to try once more (the other walks are still queued).
    let mut killed_mid_run = None;
    for _attempt in 0..4 {
        let deadline = Instant::now() + JOB_DEADLINE;
        'find: loop {
            for id in &ids {
                if status(&client, &base, &key, id).await["status"] == "running" {
                    break 'find;
                }
            }
            assert!(Instant::now() < deadline, "no job started");
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        first.kill().expect("SIGKILL");
        first.wait().expect("reap");
        // On disk, as the dead server left it: a job mid-run, and every upload there.
        let store = Store::open(&db).await.expect("open the database");
        let owner = store.authenticate(&key).await.expect("auth").expect("key");
        let all = store
            .sessions(
                owner,
                &pednav::store::SessionFilter {
                    limit: 10,
                    ..Default::default()
                },
            )
            .await
            .expect("list");
        assert_eq!(all.len(), WALKS, "an upload answered 202 is missing");
        killed_mid_run = all
            .iter()
            .find(|r| r.status == pednav::store::SessionStatus::Running)
            .map(|r| r.id.clone());
        store.close().await;
        if killed_mid_run.is_some() {
            break;
        }
        (first, base) = serve(&db);
    }
    assert!(
        killed_mid_run.is_some(),
        "the kill never landed while a job ran"
    );

    let (mut second, base) = serve(&db);
    let expected = cli_json(
        walk_path.to_str().unwrap(),
        &["--latitude-deg", "52.94", "--height-m", "50"],
    );
    for id in &ids {
        let deadline = Instant::now() + JOB_DEADLINE;
        let s = loop {
            let s = status(&client, &base, &key, id).await;
            if s["status"] == "done" || s["status"] == "failed" {
                break s;
            }
            assert!(
                Instant::now() < deadline,
                "session {id} still {}",
                s["status"]
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        assert_eq!(s["status"], "done", "{s}");
        assert_eq!(s["metrics"], expected, "session {id}");
        // Processed once more, not reprocessed: still its first run.
        assert_eq!(s["runs"], 1);
    }
    second.kill().expect("stop");
    second.wait().expect("reap");
}
