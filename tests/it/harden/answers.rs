//! Issue 14's defects in what the server answers: readiness, hyper's own errors, labels,
//! message text, resent batches and reprocessing a failed live walk.

use super::{WAIT, recv, send, walking, ws};
use crate::common::{BIN, Server, problem, short_walk};
use reqwest::StatusCode;
use serde_json::json;
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// How long a corrupt database may go unseen by `/healthz`: its background probe, once a
/// second, reads the file's header anew, so the first probe after the damage should see it; the
/// slack is for a loaded machine.
const NOTICE_WITHIN: Duration = Duration::from_secs(5);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn healthz_answers_503_once_the_database_is_corrupt() {
    let server = Server::start().await;
    let ok = server.get("/healthz", None).await.unwrap();
    assert_eq!(ok.status(), StatusCode::OK);
    // First every page home from the WAL (the migrations left page 1 there): else the next
    // checkpoint writes page 1 back over the damage below, rightly healing it, and there is
    // nothing for the probe to see.
    crate::store::file::checkpoint(&server.db).await;
    // Overwrite the file's first page, as a disk fault or a stray writer would.
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(&server.db)
        .unwrap();
    f.write_all(&[0x5a; 4096]).unwrap();
    f.sync_all().unwrap();
    let deadline = Instant::now() + NOTICE_WITHIN;
    loop {
        let resp = server.get("/healthz", None).await.unwrap();
        if resp.status() == StatusCode::SERVICE_UNAVAILABLE {
            let body = problem(resp, StatusCode::SERVICE_UNAVAILABLE).await;
            let d = body["detail"].as_str().unwrap();
            assert!(
                d.contains("cannot accept work") && d.contains("corrupt"),
                "{d}"
            );
            break;
        }
        assert!(Instant::now() < deadline, "healthz still {}", resp.status());
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// `pednav serve --db DB` on a free port; its exit status and stderr (it must not start).
fn serve_refused(db: &std::path::Path, as_nobody: bool) -> (Option<i32>, String) {
    let mut cmd = std::process::Command::new(BIN);
    cmd.args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(db);
    if as_nobody {
        use std::os::unix::process::CommandExt;
        cmd.uid(65534).gid(65534);
    }
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("serve started on a database it cannot write");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (child.wait().unwrap().code(), err)
}

#[test]
fn serve_refuses_a_database_it_cannot_write_before_it_listens() {
    let dir = tempfile::tempdir().unwrap();
    // Not a database at all.
    let junk = dir.path().join("junk.db");
    std::fs::write(&junk, vec![0x5a; 8192]).unwrap();
    let (code, err) = serve_refused(&junk, false);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--db") && err.contains("not a database"),
        "{err}"
    );
    assert!(!err.contains("listening"), "{err}");

    // A real database this user may not write. Root writes any file, so the server runs as
    // nobody then.
    let db = dir.path().join("ro.db");
    crate::common::keys_create(&db, "alice");
    let root = rustix::process::geteuid().is_root();
    use std::os::unix::fs::PermissionsExt;
    let mode = |p: &std::path::Path, m: u32| {
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(m)).unwrap()
    };
    mode(dir.path(), 0o755);
    for f in std::fs::read_dir(dir.path()).unwrap() {
        let p = f.unwrap().path();
        let lock = p.to_string_lossy().ends_with("-lock");
        mode(&p, if lock { 0o666 } else { 0o444 });
    }
    let (code, err) = serve_refused(&db, root);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--db") && err.contains("read-only"), "{err}");
    assert!(!err.contains("listening"), "{err}");
    mode(dir.path(), 0o700);
}

/// Send `raw` on a new connection; the whole answer.
async fn raw(server: &Server, raw: Vec<u8>) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let addr = server.base.trim_start_matches("http://");
    let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    // The server may answer (and close) before it has read everything.
    let _ = tcp.write_all(&raw).await;
    let mut out = Vec::new();
    let _ = tokio::time::timeout(WAIT, tcp.read_to_end(&mut out)).await;
    String::from_utf8_lossy(&out).into_owned()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_hyper_answers_itself_are_problem_json() {
    let server = Server::start().await;
    let many: String = (0..200).map(|i| format!("X-{i}: a\r\n")).collect();
    let cases = [
        (b"NOT HTTP AT ALL\r\n\r\n".to_vec(), 400, "not valid HTTP"),
        (
            b"GET /healthz HTTP/1.1\r\nHost: x\r\nno colon here\r\n\r\n".to_vec(),
            400,
            "not valid HTTP",
        ),
        (
            format!("GET /{} HTTP/1.1\r\nHost: x\r\n\r\n", "a".repeat(70_000)).into_bytes(),
            414,
            "request target",
        ),
        (
            format!("GET /healthz HTTP/1.1\r\nHost: x\r\n{many}\r\n").into_bytes(),
            431,
            "headers",
        ),
    ];
    for (req, status, says) in cases {
        let answer = raw(&server, req).await;
        let (head, body) = answer.split_once("\r\n\r\n").expect("a head");
        assert!(head.starts_with(&format!("HTTP/1.1 {status} ")), "{answer}");
        assert!(
            head.to_ascii_lowercase()
                .contains("content-type: application/problem+json"),
            "{head}"
        );
        let v: serde_json::Value = serde_json::from_str(body).expect(body);
        assert_eq!(v["status"], status, "{v}");
        assert!(v["detail"].as_str().unwrap().contains(says), "{v}");
    }
    // The server still answers.
    let ok = server.get("/healthz", None).await.unwrap();
    assert_eq!(ok.status(), StatusCode::OK);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn names_and_devices_refuse_controls_bidi_and_bad_utf8() {
    let server = Server::start().await;
    let key = server.key("alice");
    for (query, param) in [
        ("name=a%00b", "name"),
        ("name=a%0Ab", "name"),
        ("device=a%1B%5B31m", "device"),
        ("device=gpj.%E2%80%AEexe", "device"),
        ("name=%E2%81%A6x", "name"),
        ("name=%FF", "name"),
        ("device=caf%C3", "device"),
    ] {
        let resp = server.upload(&key, query, short_walk()).await;
        let body = problem(resp, StatusCode::BAD_REQUEST).await;
        let d = body["detail"].as_str().unwrap();
        assert!(
            d.contains(&format!("query parameter {param}")),
            "{query}: {d}"
        );
    }
    // Nothing was stored, and plain text still is.
    let list = server.get_json("/v1/sessions", &key, StatusCode::OK).await;
    assert_eq!(list["sessions"].as_array().unwrap().len(), 0, "{list}");
    let resp = server.upload(&key, "name=caf%C3%A9+2", short_walk()).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);

    // A live start: the same rule, naming its field.
    let mut dev = ws(&server, "/v1/live", Some(&key)).await;
    send(
        &mut dev,
        json!({"type": "start", "settings": {"name": "a\u{202e}b"}}),
    )
    .await;
    let err = recv(&mut dev, WAIT).await.expect("an error");
    assert_eq!(err["type"], "error", "{err}");
    assert!(
        err["detail"].as_str().unwrap().contains("name")
            && err["detail"].as_str().unwrap().contains("U+202E"),
        "{err}"
    );
    server.stop().await;

    // The command line: a key's name.
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(BIN)
        .args(["keys", "create", "--name", "bad\u{1b}[2Jname", "--db"])
        .arg(dir.path().join("k.db"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--name") && err.contains("U+001B"), "{err}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn messages_read_well() {
    let server = Server::start().await;
    let key = server.key("alice");
    let no_runs = |d: &str| assert!(!d.contains("  "), "stray spaces: {d:?}");

    // The 422 of a reused idempotency key.
    let post = |body: Vec<u8>| {
        server
            .client
            .post(server.url("/v1/sessions"))
            .bearer_auth(&key)
            .header("content-type", "text/csv")
            .header("idempotency-key", "k1")
            .body(body)
            .send()
    };
    let first = post(short_walk()).await.unwrap();
    assert_eq!(first.status(), StatusCode::ACCEPTED);
    let id = first.headers()["location"]
        .to_str()
        .unwrap()
        .rsplit('/')
        .next()
        .unwrap()
        .to_string();
    let mut other = short_walk();
    other.extend_from_slice(b"\n");
    let reused = problem(post(other).await.unwrap(), StatusCode::UNPROCESSABLE_ENTITY).await;
    no_runs(reused["detail"].as_str().unwrap());

    // The 415 of a reprocess body that is not JSON.
    server.wait(&key, &id).await;
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .header("content-type", "text/plain")
        .body("rotation=none")
        .send()
        .await
        .unwrap();
    let body = problem(resp, StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    no_runs(body["detail"].as_str().unwrap());

    // The parameter named as the caller spelled it.
    let resp = server
        .upload(&key, "gyro_bias_sigma_deg_s=-1", short_walk())
        .await;
    let body = problem(resp, StatusCode::BAD_REQUEST).await;
    let d = body["detail"].as_str().unwrap();
    assert!(
        d.contains("gyro_bias_sigma_deg_s") && !d.contains("calibrated"),
        "{d}"
    );

    // A huge time is printed as a number, not 309 digits.
    let walk = b"t,ax,ay,az,gx,gy,gz\n1e308,0,0,9.8,0,0,0\n".to_vec();
    let resp = server.upload(&key, "", walk).await;
    let (id, _) = crate::common::accepted(resp).await;
    let done = server.wait(&key, &id).await;
    let e = done["error"].as_str().unwrap_or_default();
    assert!(e.contains("1e308") && !e.contains("0000000000"), "{e}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_resent_seq_with_other_samples_is_refused() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (mut dev, _id) = walking(&server, &key).await;
    // `walking` sent seq 1: twenty still rows at 200 Hz from t = 0.
    let rows = |from: usize, az: f64| -> Vec<[f64; 7]> {
        (from..from + 20)
            .map(|i| [i as f64 / 200.0, 0.0, 0.0, az, 0.0, 0.0, 0.0])
            .collect()
    };
    // The same batch again: acknowledged again (a resend after a lost ack).
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows(0, -9.81)}),
    )
    .await;
    let ack = recv(&mut dev, WAIT).await.expect("ack");
    assert_eq!(
        (ack["type"].as_str(), ack["seq"].as_i64()),
        (Some("ack"), Some(1)),
        "{ack}"
    );
    // Other samples under the same seq: an error, not an ack.
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows(20, -9.81)}),
    )
    .await;
    let err = recv(&mut dev, WAIT).await.expect("error");
    assert_eq!(err["type"], "error", "{err}");
    let d = err["detail"].as_str().unwrap();
    assert!(
        d.contains("seq 1") && d.contains("other samples") && d.contains("seq 2"),
        "{d}"
    );
    // The walk goes on with the next seq.
    send(
        &mut dev,
        json!({"type": "samples", "seq": 2, "samples": rows(20, -9.81)}),
    )
    .await;
    let ack = recv(&mut dev, WAIT).await.expect("ack");
    assert_eq!(
        (ack["type"].as_str(), ack["seq"].as_i64()),
        (Some("ack"), Some(2)),
        "{ack}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_live_walk_can_be_reprocessed() {
    let server = Server::start().await;
    let key = server.key("alice");
    let reprocess = |id: String| {
        server
            .client
            .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
            .bearer_auth(&key)
            .send()
    };
    // A walk cancelled after a batch: failed, with its batch stored.
    let (mut dev, id) = walking(&server, &key).await;
    send(&mut dev, json!({"type": "cancel"})).await;
    let cancelled = recv(&mut dev, WAIT).await.expect("cancelled");
    assert_eq!(cancelled["type"], "cancelled", "{cancelled}");
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "failed", "{s}");
    let resp = reprocess(id.clone()).await.unwrap();
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    // It runs (from its stored samples) and ends, rather than staying queued for ever;
    // 0.1 s of samples is too short to navigate, and says so.
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "failed", "{s}");
    assert_ne!(s["error"], "cancelled by its device", "{s}");
    assert_eq!(s["runs"], 2, "{s}");

    // One cancelled before any sample has nothing to run: refused, saying so.
    let mut dev = ws(&server, "/v1/live", Some(&key)).await;
    send(&mut dev, json!({"type": "start", "settings": {}})).await;
    let started = recv(&mut dev, WAIT).await.expect("started");
    let empty = started["session_id"].as_str().unwrap().to_string();
    send(&mut dev, json!({"type": "cancel"})).await;
    let _ = recv(&mut dev, WAIT).await;
    let body = problem(reprocess(empty).await.unwrap(), StatusCode::CONFLICT).await;
    assert!(
        body["detail"].as_str().unwrap().contains("no samples"),
        "{body}"
    );
    server.stop().await;
}
