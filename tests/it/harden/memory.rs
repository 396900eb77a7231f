//! Issue 14, severe item 5 and two defects: an upload streams into chunks and `/raw` gives
//! it back byte for byte; a gzip body is decoded against the limit (a bomb is 413); a full
//! database answers 507 on upload and closes a live walk with 4507, not 4029, and `/healthz`
//! says 503 while it is full. Memory itself
//! is measured by `scripts/abuse.sh`, not here: these check the behaviour that bounds it.

use super::{WAIT, recv, send, ws};
use crate::common::{Server, problem, short_walk};
use crate::store::file;
use flate2::Compression;
use flate2::write::GzEncoder;
use futures_util::SinkExt;
use pednav::store::CHUNK;
use reqwest::StatusCode;
use serde_json::json;
use std::io::Write;
use tokio_tungstenite::tungstenite::Message;

/// The short walk followed by `extra` bytes of noise: a body of several chunks whose start
/// is a walk file, so it passes the checks before the 202 (its job fails later; the bytes
/// are what is tested).
fn big_body(extra: usize) -> Vec<u8> {
    let mut body = short_walk();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    body.extend((0..extra).map(|_| {
        // xorshift: bytes of every value, so a lost or repeated chunk shows.
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x as u8
    }));
    body
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::default());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

async fn post(
    server: &Server,
    key: &str,
    body: Vec<u8>,
    encoding: Option<&str>,
) -> reqwest::Response {
    let mut req = server
        .client
        .post(server.url("/v1/sessions"))
        .bearer_auth(key)
        .header("content-type", "text/csv");
    if let Some(e) = encoding {
        req = req.header("content-encoding", e);
    }
    req.body(body).send().await.expect("upload request")
}

async fn raw(server: &Server, key: &str, id: &str) -> (Option<String>, Vec<u8>) {
    let resp = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(key))
        .await
        .expect("raw");
    assert_eq!(resp.status(), StatusCode::OK);
    let length = resp
        .headers()
        .get("content-length")
        .map(|v| v.to_str().unwrap().to_string());
    (length, resp.bytes().await.expect("raw body").to_vec())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_is_stored_in_a_file_and_raw_gives_it_back_byte_for_byte() {
    let server = Server::start().await;
    let key = server.key("alice");
    // Not a whole number of chunks, so the last one /raw reads is short.
    let body = big_body(3 * CHUNK + 12_345);
    let (id, _) = crate::common::accepted(post(&server, &key, body.clone(), None).await).await;
    let (length, got) = raw(&server, &key, &id).await;
    assert_eq!(length, Some(body.len().to_string()));
    assert!(got == body, "/raw differs from the upload");
    // Stored in one file beside the database, none of it in rows.
    assert_eq!(file::upload_files(&server.db), vec![body.len() as u64]);
    assert_eq!(file::blob_chunks(&server.db).await, 0);
    assert_eq!(file::bodies_in_rows(&server.db).await, 0);
    // Deleting the session takes its file with it (once its job has finished with it).
    server.wait(&key, &id).await;
    let resp = server
        .delete(&format!("/v1/sessions/{id}"), &key)
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::NO_CONTENT);
    assert_eq!(file::upload_files(&server.db), Vec::<u64>::new());
    assert_eq!(file::blobs(&server.db).await, 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_stored_in_chunk_rows_before_files_still_reads_and_deletes() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = crate::common::accepted(server.upload(&key, "", short_walk()).await).await;
    server.wait(&key, &id).await;
    // As migrations 0005 to 0008 stored it: chunk rows (a short last one), no file.
    let old = big_body(2 * CHUNK + 777);
    file::store_upload_in_chunk_rows(&server.db, &id, &old, CHUNK).await;
    let (length, got) = raw(&server, &key, &id).await;
    assert_eq!(length, Some(old.len().to_string()));
    assert!(got == old, "/raw of a body in chunk rows differs");
    let resp = server
        .delete(&format!("/v1/sessions/{id}"), &key)
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::NO_CONTENT);
    assert_eq!(file::blob_chunks(&server.db).await, 0);
    assert_eq!(file::blobs(&server.db).await, 0);
    // And the file of the blob the test replaced went at the delete's drain.
    assert_eq!(file::upload_files(&server.db), Vec::<u64>::new());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_files_a_crash_left_are_removed_at_the_next_start_and_uploads_kept() {
    let server = Server::start().await;
    let key = server.key("alice");
    let walk = short_walk();
    let (id, _) = crate::common::accepted(server.upload(&key, "", walk.clone()).await).await;
    server.wait(&key, &id).await;
    let db = server.db.clone();
    let dir = server.stop().await;
    let mut uploads = db.as_os_str().to_os_string();
    uploads.push("-uploads");
    let uploads = std::path::PathBuf::from(uploads);
    // A file whose blob's row a power cut lost, and one of a blob deleted just before a
    // crash (its name left in `blob_files_gone`).
    std::fs::write(uploads.join("0123456789abcdef0123456789abcdef"), b"no row").unwrap();
    std::fs::write(uploads.join("fedcba9876543210fedcba9876543210"), b"deleted").unwrap();
    file::name_gone_file(&db, "fedcba9876543210fedcba9876543210").await;
    // Not a name pednav makes: left alone.
    std::fs::write(uploads.join("README"), b"an operator's note").unwrap();
    let server = Server::start_in(dir, |_| {}).await;
    // The README (18 bytes) and the upload are left.
    assert_eq!(
        file::upload_files(&server.db),
        vec![18, walk.len() as u64],
        "the stray files stayed, or the upload went"
    );
    let (_, got) = raw(&server, &key, &id).await;
    assert!(got == walk, "the kept upload differs");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_stored_whole_before_chunks_still_reads() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = crate::common::accepted(server.upload(&key, "", short_walk()).await).await;
    server.wait(&key, &id).await;
    // As a database from before migration 0005 holds it: the body in the row, no blob.
    let old = big_body(1000);
    file::store_upload_whole(&server.db, &id, &old).await;
    let (_, got) = raw(&server, &key, &id).await;
    assert!(got == old, "/raw of a body stored whole differs");
    server.stop().await;
}

/// Wait until a partial upload's blob and its file are gone (its delete runs on the runtime
/// after the answer: the row, then the file), or fail after [`WAIT`].
async fn partial_upload_gone(server: &Server) {
    let deadline = std::time::Instant::now() + WAIT;
    while file::blobs(&server.db).await != 0 || !file::upload_files(&server.db).is_empty() {
        assert!(
            std::time::Instant::now() < deadline,
            "the partial upload stayed"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_cut_off_leaves_nothing() {
    let server = Server::start_with(|c| {
        c.limits.body_timeout = std::time::Duration::from_secs(1);
    })
    .await;
    let key = server.key("alice");
    // Two chunks' worth arrive of a longer declared body, then the client goes quiet: 408,
    // and nothing stays.
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let head = big_body(2 * CHUNK);
    let addr = server.addr();
    let mut sock = server.tcp().await;
    let request = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {key}\r\n\
         Content-Type: text/csv\r\nContent-Length: {}\r\n\r\n",
        head.len() * 2
    );
    sock.write_all(request.as_bytes()).await.expect("headers");
    sock.write_all(&head).await.expect("the first part");
    let mut answer = vec![0u8; 4096];
    let n = tokio::time::timeout(WAIT, sock.read(&mut answer))
        .await
        .expect("an answer in time")
        .expect("read");
    let answer = String::from_utf8_lossy(&answer[..n]).to_string();
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    // The partial upload is deleted on the runtime just after the answer.
    partial_upload_gone(&server).await;
    assert_eq!(file::sessions(&server.db).await, 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gzip_body_is_decoded_and_counted_decoded_against_the_limit() {
    const LIMIT: usize = 4 << 20;
    let server = Server::start_with(|c| c.body_limit = LIMIT).await;
    let key = server.key("alice");
    // Decoded and stored as the walk file itself.
    let walk = short_walk();
    let (id, _) =
        crate::common::accepted(post(&server, &key, gzip(&walk), Some("gzip")).await).await;
    let (_, got) = raw(&server, &key, &id).await;
    assert!(got == walk, "a gzip upload is stored decoded");
    // A bomb: 64 MiB of one byte in about 64 KB, under the limit compressed, far over it
    // decoded.
    let mut bomb = short_walk();
    bomb.resize(64 << 20, b'0');
    let bomb = gzip(&bomb);
    assert!(bomb.len() < LIMIT);
    let p = problem(
        post(&server, &key, bomb, Some("gzip")).await,
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains(&LIMIT.to_string()) && detail.contains("decoded"),
        "{detail}"
    );
    // A plain body labelled gzip.
    let p = problem(
        post(&server, &key, walk.clone(), Some("gzip")).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains("not a gzip stream"),
        "{p}"
    );
    // A gzip stream cut short.
    let mut cut = gzip(&walk);
    cut.truncate(cut.len() / 2);
    problem(
        post(&server, &key, cut, Some("gzip")).await,
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await;
    // An encoding the server does not decode.
    let p = problem(
        post(&server, &key, walk, Some("br")).await,
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("\"br\""), "{p}");
    // Only the first upload is stored.
    assert_eq!(file::sessions(&server.db).await, 1);
    server.stop().await;
}

/// Refused uploads whose bodies are larger than the sockets' buffers (a coding not taken, a
/// body that is not gzip, a bomb, a key not known): the server reads and drops what the
/// client is still sending before it answers, so the client reads the answer
/// rather than a broken pipe. Before it did, the gzip test above lost that race once in a
/// run of the suite with the 1.2 MB walk, and this one lost it at its first request; each
/// case runs three times.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_upload_is_read_to_its_end_so_the_client_hears_why() {
    const LIMIT: usize = 8 << 20;
    let server = Server::start_with(|c| c.body_limit = LIMIT).await;
    let key = server.key("alice");
    let big = big_body(5 << 20);
    // A bomb whose decoded size passes the limit in its first kilobytes and whose compressed
    // bytes go on for 5 MB after that.
    let mut bomb = vec![b'0'; 32 << 20];
    bomb.extend(big_body(5 << 20));
    let bomb = gzip(&bomb);
    assert!(bomb.len() < LIMIT && bomb.len() > 5 << 20, "{}", bomb.len());
    for _ in 0..3 {
        let p = problem(
            post(&server, &key, big.clone(), Some("br")).await,
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
        )
        .await;
        assert!(p["detail"].as_str().unwrap().contains("\"br\""), "{p}");
        let p = problem(
            post(&server, &key, big.clone(), Some("gzip")).await,
            StatusCode::UNPROCESSABLE_ENTITY,
        )
        .await;
        assert!(
            p["detail"].as_str().unwrap().contains("not a gzip stream"),
            "{p}"
        );
        let p = problem(
            post(&server, &key, bomb.clone(), Some("gzip")).await,
            StatusCode::PAYLOAD_TOO_LARGE,
        )
        .await;
        assert!(p["detail"].as_str().unwrap().contains("decoded"), "{p}");
        // A key the server does not know (a revoked one, say).
        problem(
            post(&server, "pednav_not_a_key", big.clone(), None).await,
            StatusCode::UNAUTHORIZED,
        )
        .await;
    }
    assert_eq!(file::sessions(&server.db).await, 0);
    server.stop().await;
}

/// A client that waits for `100 Continue` hears a coding not taken before it sends a byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_coding_not_taken_is_answered_before_the_body_when_the_client_waits_to_send_it() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let server = Server::start().await;
    let key = server.key("alice");
    let addr = server.addr();
    let mut sock = server.tcp().await;
    let head = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {key}\r\n\
         Content-Type: text/csv\r\nContent-Encoding: br\r\nContent-Length: 1000000\r\n\
         Expect: 100-continue\r\n\r\n"
    );
    sock.write_all(head.as_bytes())
        .await
        .expect("send the head");
    // Not a byte of the body is sent: the answer must come without it.
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    tokio::time::timeout(WAIT, async {
        while !String::from_utf8_lossy(&answer).contains("\r\n\r\n") {
            let n = sock.read(&mut buf).await.expect("read the answer");
            assert!(n > 0, "closed without an answer");
            answer.extend_from_slice(&buf[..n]);
        }
    })
    .await
    .expect("an answer before the body");
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 415"), "{text}");
    assert!(!text.contains("100 Continue"), "{text}");
    server.stop().await;
}

/// A sender with no known key that trickles its body (fast enough for the body timeout) is
/// answered 401 once the server has read it for 10 s, not after the 16 MiB it may drop.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trickled_body_without_a_key_is_answered_401_after_seconds_not_hours() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let server = Server::start().await;
    let addr = server.addr();
    let sock = server.tcp().await;
    let (mut rx, mut tx) = sock.into_split();
    let head = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer pednav_nobody\r\n\
         Content-Type: text/csv\r\nContent-Length: {}\r\n\r\n",
        16 << 20
    );
    tx.write_all(head.as_bytes()).await.expect("send the head");
    let started = std::time::Instant::now();
    // 32 KiB a second: 16 KiB every half second, over the body timeout's 16 KiB in 30 s.
    let trickle = tokio::spawn(async move {
        let piece = vec![b'0'; 16 << 10];
        while tx.write_all(&piece).await.is_ok() {
            tokio::time::sleep(std::time::Duration::from_millis(500)).await;
        }
    });
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    tokio::time::timeout(std::time::Duration::from_secs(25), async {
        while !String::from_utf8_lossy(&answer).contains("\r\n\r\n") {
            let n = rx.read(&mut buf).await.expect("read the answer");
            assert!(n > 0, "closed without an answer");
            answer.extend_from_slice(&buf[..n]);
        }
    })
    .await
    .expect("a 401 within 25 s, while the body would take 512 s");
    trickle.abort();
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 401"), "{text}");
    // It read for the linger's 10 s first (the answer does not come at once).
    assert!(
        started.elapsed() >= std::time::Duration::from_secs(9),
        "{:?}",
        started.elapsed()
    );
    server.stop().await;
}

/// The database's cap in the full-disk tests: room for the schema and a few small rows. A
/// capped database fails its writes with SQLITE_FULL exactly as a full disk does.
const CAP: u64 = 4 << 20;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_upload_on_a_full_disk_is_507_and_stores_nothing() {
    let server = Server::start_with(|c| c.max_db_bytes = Some(CAP)).await;
    let key = server.key("alice");
    // Each hears its 507, not a broken pipe: the server reads the rest of the body before it
    // answers (without that, one run of the harden suite in six lost the race here). Three
    // raw bodies and one multipart walk, so that the race would show.
    for multipart in [false, false, false, true] {
        let body = big_body(2 * CAP as usize);
        let resp = if multipart {
            let form = reqwest::multipart::Form::new().part(
                "imu",
                reqwest::multipart::Part::bytes(body).file_name("walk.csv"),
            );
            server.upload_form(&key, form).await
        } else {
            post(&server, &key, body, None).await
        };
        let p = problem(resp, StatusCode::INSUFFICIENT_STORAGE).await;
        assert!(
            p["detail"].as_str().unwrap().contains("storage is full"),
            "multipart {multipart}: {p}"
        );
    }
    assert_eq!(file::sessions(&server.db).await, 0);
    // The chunks written before the disk filled are deleted, and that room takes a small
    // upload again.
    partial_upload_gone(&server).await;
    let small = short_walk()[..100_000].to_vec();
    let resp = post(&server, &key, small, None).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    server.stop().await;
}

/// A binary batch (`protocol::binary_batch`) of 2000 stationary samples, 112 KB stored.
fn frame(seq: i64) -> Vec<u8> {
    let mut out = seq.to_le_bytes().to_vec();
    let first = (seq as usize - 1) * 2000;
    for i in first..first + 2000 {
        for v in [i as f64 / 200.0, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_walk_on_a_full_disk_is_closed_with_4507_not_blamed_on_the_device() {
    let server = Server::start_with(|c| c.max_db_bytes = Some(CAP)).await;
    let key = server.key("alice");
    let mut dev = ws(&server, "/v1/live", Some(&key)).await;
    send(
        &mut dev,
        json!({"type": "start", "settings": {"accel_unit": "mps2", "gyro_unit": "rad"}}),
    )
    .await;
    assert_eq!(
        recv(&mut dev, WAIT).await.expect("started")["type"],
        "started"
    );
    // Twice the cap in batches: the disk fills long before.
    let mut last = None;
    for seq in 1..=(2 * CAP / 112_000) as i64 {
        dev.send(Message::Binary(frame(seq).into()))
            .await
            .expect("send");
        match recv(&mut dev, WAIT).await {
            Ok(m) if m["type"] == "ack" => continue,
            Ok(m) if m["type"] == "position" => continue,
            Ok(m) => {
                last = Some(m);
                match recv(&mut dev, WAIT).await {
                    Err(code) => {
                        assert_eq!(code, Some(4507), "closed after {last:?}");
                        break;
                    }
                    Ok(m) => panic!("after {last:?}, {m}"),
                }
            }
            Err(code) => panic!("closed with {code:?} before any error"),
        }
    }
    let last = last.expect("the disk filled");
    assert_eq!(last["type"], "error", "{last}");
    assert!(
        last["detail"].as_str().unwrap().contains("storage is full"),
        "{last}"
    );
    server.stop().await;
}

/// Poll `/healthz` until it answers `want`, or fail after [`WAIT`]; the last answer's body.
async fn healthz_until(server: &Server, want: StatusCode) -> serde_json::Value {
    let deadline = std::time::Instant::now() + WAIT;
    loop {
        let resp = server.get("/healthz", None).await.expect("healthz");
        let status = resp.status();
        let body: serde_json::Value = resp.json().await.expect("healthz body");
        if status == want {
            return body;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "healthz still {status}: {body}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn healthz_is_503_while_the_database_is_full_and_200_once_room_is_made() {
    let server = Server::start_with(|c| c.max_db_bytes = Some(CAP)).await;
    let key = server.key("alice");
    // Small uploads until one no longer fits: each is far below the one chunk of room a
    // ready database keeps, so the last accepted one leaves less than that.
    let small = short_walk()[..100_000].to_vec();
    let mut ids = Vec::new();
    loop {
        let resp = post(&server, &key, small.clone(), None).await;
        match resp.status() {
            StatusCode::ACCEPTED => {
                let body: serde_json::Value = resp.json().await.expect("202 body");
                ids.push(body["id"].as_str().expect("id").to_string());
            }
            StatusCode::INSUFFICIENT_STORAGE => break,
            other => panic!("upload {}: {other}", ids.len() + 1),
        }
        assert!(
            ids.len() < 100,
            "a 4 MiB database took 100 uploads of 100 KB"
        );
    }
    assert!(ids.len() >= 5, "only {} uploads fitted", ids.len());
    let p = healthz_until(&server, StatusCode::SERVICE_UNAVAILABLE).await;
    let detail = p["detail"].as_str().expect("detail");
    assert!(
        detail.contains("full") && detail.contains("size cap (--max-db-mib)"),
        "{p}"
    );
    // Deleting walks frees their pages, which are room again.
    for id in &ids[..ids.len() / 2] {
        let resp = server
            .delete(&format!("/v1/sessions/{id}"), &key)
            .await
            .expect("delete");
        assert_eq!(resp.status(), StatusCode::NO_CONTENT, "delete {id}");
    }
    healthz_until(&server, StatusCode::OK).await;
    server.stop().await;
}
