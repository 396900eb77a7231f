//! Two `pednav serve --db postgres://…` nodes on one database (issue 16): uploads to node A
//! are processed by node B's workers while A's are busy, and node A killed with SIGKILL in the
//! middle of a job loses no accepted upload: B finishes every one once A's lease runs out.

#![cfg(unix)]

use super::{Db, Kind};
use crate::common::{BIN, JOB_DEADLINE};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The nodes' lease: A's job is B's this long after A died.
const LEASE_S: &str = "2";
/// Uploads of the first part, each an 8-minute walk (the CLI processes one in about 0.2 s
/// here): A's one worker has about two seconds of work queued, twice B's poll (1 s).
const FIRST_UPLOADS: usize = 8;
/// Uploads of the second part, sent at once.
const SECOND_UPLOADS: usize = 6;
/// How long a node may take to start on a loaded machine.
const PATIENCE: Duration = Duration::from_secs(30);

/// A node: its process, its address, and every line it has logged so far.
struct Node {
    child: Child,
    base: String,
    log: Arc<Mutex<Vec<String>>>,
}

impl Node {
    fn start(db: &str) -> Self {
        let mut child = Command::new(BIN)
            .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1"])
            .args(["--job-lease-s", LEASE_S, "--db", db])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start pednav serve");
        let stderr = child.stderr.take().expect("stderr");
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel();
        let lines = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.split("listening on http://").nth(1) {
                    let _ = tx.send(rest.split(',').next().unwrap_or_default().to_string());
                }
                lines.lock().expect("log").push(line);
            }
        });
        let addr = rx.recv_timeout(PATIENCE).unwrap_or_else(|_| {
            panic!(
                "the node did not start: {}",
                log.lock().expect("log").join("\n")
            )
        });
        Node {
            child,
            base: format!("http://{addr}"),
            log,
        }
    }

    /// Sessions whose job this node finished.
    fn done(&self) -> Vec<String> {
        self.log
            .lock()
            .expect("log")
            .iter()
            .filter(|l| l.contains("job done"))
            .filter_map(|l| l.split("session=").nth(1))
            .map(|s| s.split_whitespace().next().unwrap_or_default().to_string())
            .collect()
    }

    fn said(&self, what: &str) -> bool {
        self.log
            .lock()
            .expect("log")
            .iter()
            .any(|l| l.contains(what))
    }

    /// Has this node started the job of session `id`?
    fn started(&self, id: &str) -> bool {
        self.log
            .lock()
            .expect("log")
            .iter()
            .any(|l| l.contains("job started") && l.contains(&format!("session={id} ")))
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn upload(client: &reqwest::Client, node: &Node, key: &str, body: &[u8]) -> String {
    let resp = client
        .post(format!("{}/v1/sessions", node.base))
        .bearer_auth(key)
        .header("content-type", "text/csv")
        .body(body.to_vec())
        .send()
        .await
        .expect("upload");
    assert_eq!(resp.status(), 202);
    let v: serde_json::Value = resp.json().await.expect("JSON");
    v["id"].as_str().expect("id").to_string()
}

/// Wait until every session in `ids` is done, asking `node`.
async fn all_done(client: &reqwest::Client, node: &Node, key: &str, ids: &[String]) {
    let deadline = Instant::now() + JOB_DEADLINE * 2;
    for id in ids {
        loop {
            let v: serde_json::Value = client
                .get(format!("{}/v1/sessions/{id}", node.base))
                .bearer_auth(key)
                .send()
                .await
                .expect("poll")
                .json()
                .await
                .expect("JSON");
            match v["status"].as_str() {
                Some("done") => break,
                Some("failed") => panic!("session {id} failed: {v}"),
                _ => {}
            }
            assert!(Instant::now() < deadline, "session {id} not done: {v}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_nodes_share_the_queue_and_survive_a_kill() {
    let Some(db) = Db::fresh(
        Kind::Postgres,
        "two_nodes_share_the_queue_and_survive_a_kill",
    )
    .await
    else {
        return;
    };
    let url = db.arg();
    let out = Command::new(BIN)
        .args(["keys", "create", "--name", "nodes", "--db", &url])
        .output()
        .expect("keys create");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let key = String::from_utf8(out.stdout)
        .expect("UTF-8")
        .lines()
        .last()
        .expect("the key")
        .to_string();
    let mut a = Node::start(&url);
    let b = Node::start(&url);
    let client = reqwest::Client::new();
    // An 8-minute simulated walk at 200 Hz (~96,000 samples), as scripts/service-latency.sh
    // makes its 10-minute one.
    let sim = tempfile::tempdir().expect("temporary directory");
    let made = Command::new(BIN)
        .args(["simulate", "--rounds", "16", "--scheme", "2", "--out"])
        .arg(sim.path().join("walk"))
        .output()
        .expect("simulate");
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let long = std::fs::read(sim.path().join("walk").join("imu.csv")).expect("the walk");

    // Eight long walks to A, which has one worker: its jobs queue up behind it for seconds,
    // while B's idle worker looks at the queue once a second (its poll): B takes some.
    let mut first = Vec::new();
    for _ in 0..FIRST_UPLOADS {
        first.push(upload(&client, &a, &key, &long).await);
    }
    all_done(&client, &b, &key, &first).await;
    let (by_a, by_b) = (a.done(), b.done());
    assert_eq!(
        by_a.len() + by_b.len(),
        first.len(),
        "A {by_a:?} B {by_b:?}"
    );
    assert!(
        !by_b.is_empty(),
        "B processed none of A's uploads: A {by_a:?}"
    );
    assert!(
        !by_a.is_empty(),
        "A processed none of its uploads: B {by_b:?}"
    );
    // Six long walks to A at once, so that jobs are queued behind both nodes' workers when
    // the last is accepted (one at a time, an upload takes longer than its job); A is killed
    // with SIGKILL while it runs one of them.
    let second: Vec<String> = futures_util::future::join_all(
        (0..SECOND_UPLOADS).map(|_| upload(&client, &a, &key, &long)),
    )
    .await;
    let deadline = Instant::now() + JOB_DEADLINE;
    let inflight = loop {
        if let Some(id) = second
            .iter()
            .find(|id| a.started(id) && !a.done().contains(id))
        {
            break id.clone();
        }
        assert!(
            Instant::now() < deadline,
            "A started none of the second uploads"
        );
        tokio::time::sleep(Duration::from_millis(2)).await;
    };
    a.child.kill().expect("SIGKILL node A");
    a.child.wait().expect("reap node A");
    let a_done = a.done();
    assert!(
        !a_done.contains(&inflight),
        "A finished {inflight} before the kill"
    );
    // Every accepted upload finishes on B, the one A was running included.
    all_done(&client, &b, &key, &second).await;
    let b_done = b.done();
    for id in &second {
        assert!(
            a_done.contains(id) || b_done.contains(id),
            "{id} finished on neither node"
        );
    }
    // The job A was running when it died: B claimed it again once A's lease ran out.
    assert!(b_done.contains(&inflight), "B did not finish {inflight}");
    assert!(
        b.said(&format!("session={inflight} attempt=2")),
        "B's claim of {inflight} was not its second attempt"
    );
    drop(a);
    drop(b);
    db.finish().await;
}
