//! Two `pednav serve --db postgres://…` nodes on one database (issue 16): uploads to node A
//! are processed by node B's workers while A's are busy, and node A killed with SIGKILL in the
//! middle of a job loses no accepted upload: B finishes every one once A's lease runs out.
//! Node A killed with SIGKILL in the middle of a live walk: the device resumes on B with no
//! sample lost or doubled, and a watcher follows it there through a ticket asked of B.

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
        Self::start_with(db, &[])
    }

    fn start_with(db: &str, extra: &[&str]) -> Self {
        let mut child = Command::new(BIN)
            .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1"])
            .args(["--job-lease-s", LEASE_S, "--db", db])
            .args(extra)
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

    // Eight long walks to A at once, and A has one worker: its jobs queue up behind it, while
    // B's idle worker hears of each (a notification at commit, else its poll): B takes some.
    // (One at a time, on a loaded machine an upload could take longer than its job, and A's
    // worker then kept up alone.)
    let first: Vec<String> = futures_util::future::join_all(
        (0..FIRST_UPLOADS).map(|_| upload(&client, &a, &key, &long)),
    )
    .await;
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

/// The nodes' hold on a live walk [s] (`--live-lease-s`): short, so that a ticket asked of B
/// would point at A (dead) for two seconds at most even if the device had not resumed yet.
const LIVE_LEASE_S: &str = "2";

/// A WebSocket to `url` (`ws://…`), offering `pednav.v1`, with `key` as its bearer if given.
async fn ws(url: &str, key: Option<&str>) -> crate::live::Ws {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request().expect("request");
    req.headers_mut().insert(
        "sec-websocket-protocol",
        "pednav.v1".parse().expect("header"),
    );
    if let Some(k) = key {
        req.headers_mut().insert(
            "authorization",
            format!("Bearer {k}").parse().expect("header"),
        );
    }
    tokio_tungstenite::connect_async(req)
        .await
        .unwrap_or_else(|e| panic!("WebSocket to {url}: {e}"))
        .0
}

/// A ticket to watch `id`, asked of `node`: the URL to open with it.
async fn ticket(client: &reqwest::Client, node: &Node, key: &str, id: &str) -> String {
    let resp = client
        .post(format!("{}/v1/sessions/{id}/live/ticket", node.base))
        .bearer_auth(key)
        .send()
        .await
        .expect("ticket");
    assert_eq!(resp.status(), 201);
    let v: serde_json::Value = resp.json().await.expect("JSON");
    v["url"].as_str().expect("url").to_string()
}

/// The positions a watcher gets until `n` have come after time `after` (or the socket ends):
/// all it got.
async fn watch_until(w: &mut crate::live::Ws, after: f64, n: usize) -> Vec<serde_json::Value> {
    let mut got = Vec::new();
    while got
        .iter()
        .filter(|p: &&serde_json::Value| p["t"].as_f64().is_some_and(|t| t > after))
        .count()
        < n
    {
        match crate::live::recv(w).await {
            Ok(v) if v["type"] == "position" => got.push(v),
            Ok(v) => panic!("the watcher got {v}"),
            Err(code) => panic!(
                "the watcher was closed ({code:?}) after {} positions",
                got.len()
            ),
        }
    }
    got
}

/// Send batch `seq` of `rows`; read up to its ack, counting the positions before it in
/// `positions`: the rows the server dropped as repeats.
async fn acked(
    dev: &mut crate::live::Ws,
    seq: usize,
    rows: &[[f64; 7]],
    positions: &mut usize,
) -> usize {
    use futures_util::SinkExt;
    let msg = serde_json::json!({"type": "samples", "seq": seq, "samples": rows});
    dev.send(tokio_tungstenite::tungstenite::Message::Text(
        msg.to_string().into(),
    ))
    .await
    .expect("send");
    loop {
        let v = crate::live::recv(dev).await.expect("the ack");
        match v["type"].as_str() {
            Some("ack") => {
                assert_eq!(v["seq"], seq, "{v}");
                return v["dropped"].as_u64().expect("dropped") as usize;
            }
            Some("position") => *positions += 1,
            _ => panic!("waiting for ack {seq}: {v}"),
        }
    }
}

/// Node A killed with SIGKILL in the middle of a live walk, one batch sent and not yet
/// acknowledged: the device resumes on node B, which takes the walk over (A's lease still
/// live: A never let it go) and rebuilds it from the stored batches; the device goes on from
/// the `last_seq` B gives, so the ended session holds exactly the acknowledged samples, none
/// lost or twice. A watcher that asked B for a ticket while A held the walk was sent to A;
/// after the kill it asks B again, is sent to B, and sees the walk's positions go on there.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_walk_survives_its_node_killed() {
    use crate::live::{BATCH, expect, send, settings, walk};
    use serde_json::json;
    let name = "a_live_walk_survives_its_node_killed";
    let Some(db) = Db::fresh(Kind::Postgres, name).await else {
        return;
    };
    let url = db.arg();
    let key = crate::common::keys_create(std::path::Path::new(&url), "nodes");
    let lease = ["--live-lease-s", LIVE_LEASE_S];
    let mut a = Node::start_with(&url, &lease);
    let b = Node::start_with(&url, &lease);
    let ws_base = |n: &Node| n.base.replacen("http", "ws", 1);
    let client = reqwest::Client::new();
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    // Half the walk: past its first standstill, so that it has positions to watch.
    let cut = chunks.len() / 2;

    // The device starts on A and streams half the walk, every batch acknowledged.
    let mut dev = ws(&format!("{}/v1/live", ws_base(&a)), Some(&key)).await;
    send(&mut dev, json!({"type": "start", "settings": settings()})).await;
    let id = expect(&mut dev, "started").await["session_id"]
        .as_str()
        .expect("id")
        .to_string();
    let (mut kept, mut heard) = (0, 0);
    for (i, chunk) in chunks.iter().enumerate().take(cut) {
        kept += chunk.len() - acked(&mut dev, i + 1, chunk, &mut heard).await;
    }
    assert!(heard > 0, "no position in the first half of the walk");
    // A watcher asks B: the ticket points at A, which holds the walk, and works there.
    let at_a = ticket(&client, &b, &key, &id).await;
    assert!(
        at_a.starts_with(&format!("{}/v1/sessions/{id}/live?ticket=", ws_base(&a))),
        "a ticket asked of B points at A, which holds the walk: {at_a}"
    );
    let mut watcher = ws(&at_a, None).await;
    let seen_on_a = watch_until(&mut watcher, f64::NEG_INFINITY, 1).await;
    // The next batch goes out, and A dies before its ack can come: stored or not, the
    // device cannot know.
    send(
        &mut dev,
        json!({"type": "samples", "seq": cut + 1, "samples": chunks[cut]}),
    )
    .await;
    a.child.kill().expect("SIGKILL node A");
    a.child.wait().expect("reap node A");
    drop(dev);
    drop(watcher);

    // The device resumes on B at once (A's lease is still live: B takes the walk over).
    let mut dev = ws(&format!("{}/v1/live", ws_base(&b)), Some(&key)).await;
    send(&mut dev, json!({"type": "resume", "session_id": id})).await;
    let last_seq = expect(&mut dev, "resumed").await["last_seq"]
        .as_u64()
        .expect("last_seq") as usize;
    assert!(
        last_seq == cut || last_seq == cut + 1,
        "B says {last_seq} batches are stored; {cut} were acknowledged and one more sent"
    );
    if last_seq == cut + 1 {
        // Stored before the kill, never acknowledged: B has it, the device does not resend.
        kept += chunks[cut].len();
    }
    // The watcher asks B again: now B holds the walk, and the ticket points there.
    let at_b = ticket(&client, &b, &key, &id).await;
    assert!(
        at_b.starts_with(&format!("{}/v1/sessions/{id}/live?ticket=", ws_base(&b))),
        "after the takeover a ticket points at B: {at_b}"
    );
    let mut watcher = ws(&at_b, None).await;
    let history = watch_until(&mut watcher, f64::NEG_INFINITY, 1).await;
    let before = history
        .last()
        .and_then(|p| p["t"].as_f64())
        .expect("a position");
    assert!(
        before >= seen_on_a[0]["t"].as_f64().expect("t"),
        "B's rebuilt walk has what the watcher saw on A"
    );
    // The rest of the walk, from where B said, on B; the watcher sees it go on.
    let watching = tokio::spawn(async move {
        let more = watch_until(&mut watcher, before, 5).await;
        (watcher, more)
    });
    for (i, chunk) in chunks.iter().enumerate().skip(last_seq) {
        kept += chunk.len() - acked(&mut dev, i + 1, chunk, &mut heard).await;
    }
    let (mut watcher, more) = watching.await.expect("the watcher");
    assert!(
        more.iter()
            .any(|p| p["t"].as_f64().is_some_and(|t| t > before)),
        "the watcher on B saw no position after the takeover"
    );
    send(&mut dev, json!({"type": "end"})).await;
    loop {
        let v = crate::live::recv(&mut dev).await.expect("ended");
        if v["type"] == "ended" {
            break;
        }
    }
    loop {
        match crate::live::recv(&mut watcher).await {
            Ok(v) if v["type"] == "ended" => break,
            Ok(_) => {}
            Err(code) => panic!("the watcher was closed ({code:?}) before `ended`"),
        }
    }
    assert!(b.said("live walk taken over from another node"));
    all_done(&client, &b, &key, std::slice::from_ref(&id)).await;
    // The session holds every acknowledged sample once: as many, and in strictly increasing
    // time (a batch stored twice would repeat its times).
    let raw = client
        .get(format!("{}/v1/sessions/{id}/raw", b.base))
        .bearer_auth(&key)
        .send()
        .await
        .expect("raw")
        .text()
        .await
        .expect("text");
    let times: Vec<f64> = raw
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().expect("t").parse().expect("a time"))
        .collect();
    assert_eq!(times.len(), kept, "samples stored vs acknowledged");
    assert!(
        times.windows(2).all(|w| w[0] < w[1]),
        "a sample is stored twice"
    );
    let s: serde_json::Value = client
        .get(format!("{}/v1/sessions/{id}", b.base))
        .bearer_auth(&key)
        .send()
        .await
        .expect("session")
        .json()
        .await
        .expect("JSON");
    assert_eq!(s["metrics"]["samples"], kept, "{s}");
    drop(a);
    drop(b);
    db.finish().await;
}
