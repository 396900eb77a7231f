//! Live walks through the real server with a real WebSocket client: the streamed track is the
//! forward batch result of the same samples, a watcher sees what the device sees, a dropped
//! connection resumes losing and repeating nothing, another owner is refused, and each kind of
//! bad message gets its error.

use crate::common;

use common::{BIN, SHORT_WALK, Server, problem};
use futures_util::{SinkExt, StreamExt};
use pednav::ingest::{IngestOptions, SampleReader};
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::process::Command;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

pub(crate) type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

pub(crate) const BATCH: usize = 20;
/// How long a test waits for one message.
const WAIT: Duration = Duration::from_secs(30);

/// The x-io walk as rows of SI numbers, as a device that converts its own units would send.
pub(crate) fn walk() -> Vec<[f64; 7]> {
    let bytes = std::fs::read(SHORT_WALK).expect("the x-io walk");
    SampleReader::new(&bytes[..], &IngestOptions::default())
        .expect("reader")
        .map(|s| {
            let s = s.expect("sample");
            [
                s.t, s.accel.x, s.accel.y, s.accel.z, s.gyro.x, s.gyro.y, s.gyro.z,
            ]
        })
        .collect()
}

pub(crate) fn settings() -> Value {
    json!({"latitude_deg": 51.5, "longitude_deg": -0.12, "accel_unit": "mps2", "gyro_unit": "rad",
           "name": "live loop"})
}

pub(crate) async fn connect(server: &Server, path: &str, key: Option<&str>) -> Ws {
    let req = crate::common::ws_request(server, path, key);
    let (ws, resp) = tokio_tungstenite::connect_async(req)
        .await
        .expect("WebSocket handshake");
    assert_eq!(
        resp.headers()["sec-websocket-protocol"],
        "pednav.v1",
        "subprotocol chosen"
    );
    ws
}

pub(crate) async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into()))
        .await
        .expect("send");
}

/// The next JSON message (pings skipped); `None` when the server closed, with its code.
pub(crate) async fn recv(ws: &mut Ws) -> Result<Value, Option<u16>> {
    loop {
        let msg = tokio::time::timeout(WAIT, ws.next())
            .await
            .expect("a message in time");
        match msg {
            Some(Ok(Message::Text(t))) => return Ok(serde_json::from_str(&t).expect("JSON")),
            Some(Ok(Message::Close(frame))) => return Err(frame.map(|f| f.code.into())),
            Some(Ok(_)) => continue,
            Some(Err(_)) | None => return Err(None),
        }
    }
}

pub(crate) async fn expect(ws: &mut Ws, kind: &str) -> Value {
    let v = recv(ws)
        .await
        .unwrap_or_else(|c| panic!("closed ({c:?}) waiting for {kind}"));
    assert_eq!(v["type"], kind, "{v}");
    v
}

/// Send batch `seq` and read up to its ack; positions before and after it are collected.
pub(crate) async fn batch(ws: &mut Ws, seq: usize, rows: &[[f64; 7]], positions: &mut Vec<Value>) {
    send(ws, json!({"type": "samples", "seq": seq, "samples": rows})).await;
    loop {
        let v = recv(ws).await.expect("ack");
        match v["type"].as_str() {
            Some("ack") => {
                assert_eq!(v["seq"], seq);
                return;
            }
            Some("position") => positions.push(v),
            _ => panic!("unexpected {v}"),
        }
    }
}

/// Read positions until `ended`.
pub(crate) async fn until_ended(ws: &mut Ws, positions: &mut Vec<Value>) -> Value {
    loop {
        let v = recv(ws).await.expect("ended");
        match v["type"].as_str() {
            Some("position") => positions.push(v),
            Some("ended") => return v,
            _ => panic!("unexpected {v}"),
        }
    }
}

/// A device connection with a walk started: the socket and the session id.
pub(crate) async fn start(server: &Server, key: &str) -> (Ws, String) {
    let mut dev = connect(server, "/v1/live", Some(key)).await;
    send(&mut dev, json!({"type": "start", "settings": settings()})).await;
    let id = expect(&mut dev, "started").await["session_id"]
        .as_str()
        .unwrap()
        .to_string();
    (dev, id)
}

/// Send batches `range` of `chunks` (seq = index + 1), each up to its ack.
async fn stream(
    ws: &mut Ws,
    chunks: &[&[[f64; 7]]],
    range: std::ops::Range<usize>,
    positions: &mut Vec<Value>,
) {
    for i in range {
        batch(ws, i + 1, chunks[i], positions).await;
    }
}

/// `pednav process FILE --no-smoothing --out DIR`: at every sample, t → (north, east, down)
/// and whether the foot was still.
struct Forward {
    at: HashMap<u64, [f64; 3]>,
    moving: Vec<f64>,
}

fn forward_track(file: &str) -> Forward {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let run = Command::new(BIN)
        .args([
            "process",
            file,
            "--no-smoothing",
            "--latitude-deg",
            "51.5",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("process");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut f = Forward {
        at: HashMap::new(),
        moving: Vec::new(),
    };
    for l in std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .skip(1)
    {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        f.at.insert(v[0].to_bits(), [v[1], v[2], v[3]]);
        // Column 11: `stationary`, 1 or 0.
        if v[11] == 0.0 {
            f.moving.push(v[0]);
        }
    }
    f
}

/// The live positions against the batch forward track of the same samples; and at least ten
/// a second while the foot moves: every moving sample has a position at most 0.1 s before it.
fn check_against_batch(positions: &[Value], track: &Forward) {
    const TOL_M: f64 = 0.01;
    assert!(positions.len() > 100, "{} positions", positions.len());
    let mut worst: f64 = 0.0;
    let mut times = Vec::new();
    for p in positions {
        let t = p["t"].as_f64().unwrap();
        let b = track
            .at
            .get(&t.to_bits())
            .unwrap_or_else(|| panic!("t = {t} not a sample time"));
        for (k, key) in ["north", "east", "down"].iter().enumerate() {
            worst = worst.max((p[key].as_f64().unwrap() - b[k]).abs());
        }
        times.push(t);
    }
    assert!(worst <= TOL_M, "live differs from batch by {worst} m");
    assert!(
        times.windows(2).all(|w| w[0] < w[1]),
        "a position came twice or out of order"
    );
    assert!(track.moving.len() > 1000);
    // Ten a second on a clock of walk time: every tenth of a second in which the foot moves
    // holds a position (an interval counted from the last position sent drifts, and skips
    // one every few tenths).
    let tenth = |t: f64| (t * 10.0 + 1e-9).floor() as i64;
    let with_position: std::collections::HashSet<i64> = times.iter().map(|&t| tenth(t)).collect();
    let skipped: Vec<f64> = track
        .moving
        .iter()
        .copied()
        .filter(|&t| !with_position.contains(&tenth(t)))
        .collect();
    assert!(
        skipped.is_empty(),
        "moving in {} tenths of a second without a position, the first at t = {:?}",
        skipped
            .iter()
            .map(|&t| tenth(t))
            .collect::<std::collections::HashSet<_>>()
            .len(),
        skipped.first()
    );
    let mut k = 0;
    for &t in &track.moving {
        while k + 1 < times.len() && times[k + 1] <= t {
            k += 1;
        }
        assert!(
            times[k] <= t && t - times[k] <= 0.1 + 1e-6,
            "moving at t = {t}, the last position was at {}",
            times[k]
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_streamed_walk_is_the_batch_forward_track_and_a_watcher_sees_the_same() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let (mut dev, id) = start(&server, &key).await;
    let mut positions = Vec::new();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let half = chunks.len() / 2;
    stream(&mut dev, &chunks, 0..half, &mut positions).await;
    // A watcher joins half-way, as a browser would, with a ticket.
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/live/ticket")))
        .bearer_auth(&key)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::CREATED);
    let ticket: Value = resp.json().await.unwrap();
    // An absolute URL, for the host the request went to, to open as it is.
    let url = ticket["url"].as_str().unwrap();
    let origin = server.base.replacen("http", "ws", 1);
    let path = url
        .strip_prefix(&origin)
        .unwrap_or_else(|| panic!("{url} is not under {origin}"));
    assert!(
        path.starts_with(&format!("/v1/sessions/{id}/live?ticket=")),
        "{url}"
    );
    let mut watcher = connect(&server, path, None).await;
    // A ticket is good once (a second handshake with it; a plain GET would be 426 first).
    let again = crate::harden::ws_request(&server, path, None);
    match tokio_tungstenite::connect_async(again).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status().as_u16(), 401)
        }
        other => panic!("a ticket used twice: {:?}", other.map(|_| ())),
    }
    stream(&mut dev, &chunks, half..chunks.len(), &mut positions).await;
    send(&mut dev, json!({"type": "end"})).await;
    let ended = until_ended(&mut dev, &mut positions).await;
    assert_eq!(ended["session_id"], id);
    let mut seen = Vec::new();
    until_ended(&mut watcher, &mut seen).await;
    assert_eq!(seen, positions, "the watcher saw something else");

    check_against_batch(&positions, &forward_track(SHORT_WALK));
    // One position at least at each footfall: every step count appears.
    let steps: Vec<u64> = positions
        .iter()
        .map(|p| p["steps"].as_u64().unwrap())
        .collect();
    let last = *steps.last().unwrap();
    for s in 1..=last {
        assert!(steps.contains(&s), "no position with steps = {s}");
    }

    // Then a stored session like an upload: metrics as the CLI gives for its upload.
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["metrics"]["samples"], rows.len());
    assert_eq!(done["metrics"]["steps"], last);
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("live.csv");
    std::fs::write(&file, &raw).unwrap();
    let cli = common::cli_json(file.to_str().unwrap(), &["--latitude-deg", "51.5"]);
    assert_eq!(done["metrics"], cli);
    // …and the x-io file itself gives the same walk.
    let xio = common::cli_json(SHORT_WALK, &["--latitude-deg", "51.5"]);
    assert_eq!(done["metrics"]["rpe_m"], xio["rpe_m"]);
    let geo = server
        .get(&format!("/v1/sessions/{id}/trajectory.geojson"), Some(&key))
        .await
        .unwrap();
    assert_eq!(geo.status(), StatusCode::OK);
    // /metrics timed every ack (a watcher's positions are not acks), and a commit or more.
    let text = server
        .get("/metrics", None)
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let count = |name: &str| -> u64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name)?.trim().parse().ok())
            .unwrap_or_else(|| panic!("no {name} in {text}"))
    };
    assert_eq!(count("pednav_live_ack_seconds_count"), chunks.len() as u64);
    let commits = count("pednav_live_commit_seconds_count");
    assert!(
        (1..=chunks.len() as u64).contains(&commits),
        "{commits} commits"
    );
    // A watcher of an ended walk hears that it ended.
    let mut late = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    expect(&mut late, "ended").await;
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dropped_connection_resumes_losing_and_repeating_nothing() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let cut = chunks.len() / 3;

    let (mut dev, id) = start(&server, &key).await;
    let mut positions = Vec::new();
    stream(&mut dev, &chunks, 0..cut, &mut positions).await;
    // The next batch goes out and the line drops before its ack is read.
    send(
        &mut dev,
        json!({"type": "samples", "seq": cut + 1, "samples": chunks[cut]}),
    )
    .await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    drop(dev);

    // The device says which position it heard last: the ones after it (of batches it sent
    // before the drop, whose positions it did not get) come again after `resumed`.
    // (Nothing heard yet: everything from the start.)
    let heard = positions.last().map_or(json!(f64::MIN), |p| p["t"].clone());
    let mut dev = connect(&server, "/v1/live", Some(&key)).await;
    send(
        &mut dev,
        json!({"type": "resume", "session_id": id, "after_t": heard}),
    )
    .await;
    let resumed = expect(&mut dev, "resumed").await;
    let last = resumed["last_seq"].as_u64().unwrap() as usize;
    assert!(
        last == cut || last == cut + 1,
        "last_seq {last}, sent {}",
        cut + 1
    );
    // Resending what was stored is acknowledged and not run again: run again, it would give
    // its positions a second time, out of order (checked with the track below), and the
    // filter would refuse its samples as not after the last.
    batch(&mut dev, last, chunks[last - 1], &mut positions).await;
    stream(&mut dev, &chunks, last..chunks.len(), &mut positions).await;
    send(&mut dev, json!({"type": "end"})).await;
    until_ended(&mut dev, &mut positions).await;
    let done = server.wait(&key, &id).await;
    assert_eq!(
        done["metrics"]["samples"],
        rows.len(),
        "samples lost or doubled"
    );
    // The track went on where it stopped: what the device heard after the cut is the batch
    // forward track too.
    check_against_batch(&positions, &forward_track(SHORT_WALK));
    let xio = common::cli_json(SHORT_WALK, &["--latitude-deg", "51.5"]);
    assert_eq!(done["metrics"]["rpe_m"], xio["rpe_m"]);

    // A second resume takes the walk over: the first connection is closed with 4003.
    let (mut a, id2) = start(&server, &key).await;
    batch(&mut a, 1, chunks[0], &mut Vec::new()).await;
    let mut b = connect(&server, "/v1/live", Some(&key)).await;
    send(&mut b, json!({"type": "resume", "session_id": id2})).await;
    assert_eq!(expect(&mut b, "resumed").await["last_seq"], 1);
    assert_eq!(recv(&mut a).await.err(), Some(Some(4003)));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_owner_cannot_resume_or_watch() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let (_dev, id) = start(&server, &alice).await;

    let mut theirs = connect(&server, "/v1/live", Some(&bob)).await;
    send(&mut theirs, json!({"type": "resume", "session_id": id})).await;
    let e = expect(&mut theirs, "error").await;
    assert!(
        e["detail"].as_str().unwrap().contains("no live walk"),
        "{e}"
    );
    // Watching: refused at the handshake, as a missing session is.
    let url = server
        .url(&format!("/v1/sessions/{id}/live"))
        .replacen("http", "ws", 1);
    let mut req = url.into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
    req.headers_mut()
        .insert("authorization", format!("Bearer {bob}").parse().unwrap());
    match tokio_tungstenite::connect_async(req).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 404)
        }
        other => panic!("bob watched alice's walk: {:?}", other.map(|_| ())),
    }
    let t = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/live/ticket")))
        .bearer_auth(&bob)
        .send()
        .await
        .unwrap();
    problem(t, StatusCode::NOT_FOUND).await;
    // No key: 401 before any upgrade; a plain GET: 426; no subprotocol: 400.
    problem(
        server.get("/v1/live", None).await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    let plain = server
        .client
        .get(server.url("/v1/live"))
        .bearer_auth(&alice)
        .header("sec-websocket-protocol", "pednav.v1")
        .send()
        .await
        .unwrap();
    problem(plain, StatusCode::UPGRADE_REQUIRED).await;
    let mut req = server
        .url("/v1/live")
        .replacen("http", "ws", 1)
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("authorization", format!("Bearer {alice}").parse().unwrap());
    match tokio_tungstenite::connect_async(req).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 400),
        other => panic!("no subprotocol accepted: {:?}", other.map(|_| ())),
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_bad_message_gets_its_error_and_the_stream_goes_on() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let mut dev = connect(&server, "/v1/live", Some(&key)).await;
    let bad = |v: &str| Message::Text(v.to_string().into());
    let before_start: Vec<(Message, &str)> = vec![
        (bad("{not json"), "not understood"),
        (bad(r#"{"type":"fly"}"#), "unknown variant"),
        (
            bad(r#"{"type":"samples","seq":1,"samples":[]}"#),
            "samples before start",
        ),
        (bad(r#"{"type":"end"}"#), "end before start"),
        (
            bad(r#"{"type":"resume","session_id":"nope"}"#),
            "no live walk",
        ),
        (
            bad(r#"{"type":"start","settings":{"rotation":"sideways"}}"#),
            "start setting rotation",
        ),
        (
            bad(r#"{"type":"start","settings":{"latitude_deg":"north"}}"#),
            "expected a number",
        ),
        (
            bad(r#"{"type":"start","settings":{"format":"xio"}}"#),
            "start setting format",
        ),
        (
            bad(r#"{"type":"start","settings":{"format":"fancy"}}"#),
            "start setting format: live samples are always",
        ),
        (
            bad(r#"{"type":"start","settings":{"fit_heading":true}}"#),
            "start setting fit_heading: it needs a reference track",
        ),
        (
            // The settings a live walk takes, without the layout and fit_heading it refuses.
            bad(r#"{"type":"start","settings":{"colour":"red"}}"#),
            "accepted: accel_unit, gyro_unit, time_unit, rotation,",
        ),
        (
            Message::Binary(vec![1u8, 2, 3].into()),
            "binary batch of 3 bytes",
        ),
        (
            Message::Binary(frame(1, &walk()[..2])),
            "samples before start",
        ),
    ];
    for (msg, says) in before_start {
        dev.send(msg).await.unwrap();
        let e = expect(&mut dev, "error").await;
        assert!(
            e["detail"].as_str().unwrap().contains(says),
            "{says:?}: {e}"
        );
    }
    send(&mut dev, json!({"type": "start", "settings": settings()})).await;
    let id = expect(&mut dev, "started").await["session_id"]
        .as_str()
        .unwrap()
        .to_string();
    send(&mut dev, json!({"type": "start", "settings": settings()})).await;
    assert!(
        expect(&mut dev, "error").await["detail"]
            .as_str()
            .unwrap()
            .contains("under way")
    );
    batch(&mut dev, 1, &rows[..BATCH], &mut Vec::new()).await;
    let next = &rows[BATCH..2 * BATCH];
    let mut backwards = next.to_vec();
    backwards.swap(3, 4);
    let cases: Vec<(Value, &str)> = vec![
        (
            json!({"type": "samples", "seq": 3, "samples": next}),
            "out of order: the next one is 2",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": []}),
            "no samples",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": [[1.0, 2.0, 3.0]]}),
            "3 values",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": backwards}),
            "time goes backwards",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": &rows[..BATCH]}),
            "time goes backwards",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": [["a", 0, 0, 0, 0, 0, 0]]}),
            "not understood",
        ),
        (
            json!({"type": "samples", "seq": 2, "samples": vec![rows[0]; 2001]}),
            "at most 2000",
        ),
    ];
    for (msg, says) in cases {
        send(&mut dev, msg).await;
        let e = expect(&mut dev, "error").await;
        assert!(
            e["detail"].as_str().unwrap().contains(says),
            "{says:?}: {e}"
        );
    }
    // Refused batches reached neither the store nor the filter: batch 2 is still next.
    batch(&mut dev, 2, next, &mut Vec::new()).await;

    // A gap longer than the filter bridges: the walk cannot go on (close 4001, session failed).
    let mut late: Vec<[f64; 7]> = rows[2 * BATCH..3 * BATCH].to_vec();
    for r in &mut late {
        r[0] += 5.0;
    }
    send(
        &mut dev,
        json!({"type": "samples", "seq": 3, "samples": late}),
    )
    .await;
    loop {
        match recv(&mut dev).await {
            Ok(v) if v["type"] == "error" => {
                assert!(
                    v["detail"].as_str().unwrap().contains("cannot go on"),
                    "{v}"
                );
            }
            Ok(_) => {}
            Err(code) => {
                assert_eq!(code, Some(4001));
                break;
            }
        }
    }
    let s = server
        .get_json(&format!("/v1/sessions/{id}"), &key, StatusCode::OK)
        .await;
    assert_eq!(s["status"], "failed", "{s}");
    assert!(s["error"].as_str().unwrap().contains("t = "), "{s}");
    // What was accepted is kept: the three stored batches are the failed session's upload.
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .unwrap();
    assert_eq!(raw.status(), StatusCode::OK);
    let text = raw.text().await.unwrap();
    let kept: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(kept.len(), 3 * BATCH, "{text}");
    assert_eq!(
        kept[0].split(',').next().unwrap().parse::<f64>().unwrap(),
        rows[0][0]
    );
    assert_eq!(
        kept[3 * BATCH - 1]
            .split(',')
            .next()
            .unwrap()
            .parse::<f64>()
            .unwrap(),
        late[BATCH - 1][0]
    );
    server.stop().await;
}

/// The server stops mid-walk and starts again on the same database: the device resumes, the
/// walk is rebuilt from its stored batches, and it ends as if nothing had happened.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walk_resumes_across_a_server_restart() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let cut = chunks.len() / 2;
    let (mut dev, id) = start(&server, &key).await;
    let mut before = Vec::new();
    stream(&mut dev, &chunks, 0..cut, &mut before).await;
    drop(dev);
    let dir = server.stop().await;
    let server = Server::start_in(dir, |_| {}).await;

    // A watcher of the rebuilt walk gets the positions from before the restart.
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    let mut dev = connect(&server, "/v1/live", Some(&key)).await;
    let heard = before.last().unwrap()["t"].clone();
    send(
        &mut dev,
        json!({"type": "resume", "session_id": id, "after_t": heard}),
    )
    .await;
    assert_eq!(expect(&mut dev, "resumed").await["last_seq"], cut);
    let mut after = Vec::new();
    stream(&mut dev, &chunks, cut..chunks.len(), &mut after).await;
    send(&mut dev, json!({"type": "end"})).await;
    until_ended(&mut dev, &mut after).await;
    let mut seen = Vec::new();
    until_ended(&mut watcher, &mut seen).await;
    let all: Vec<Value> = before.iter().chain(&after).cloned().collect();
    assert_eq!(seen, all, "the rebuilt walk's history or its sequel differ");
    check_against_batch(&all, &forward_track(SHORT_WALK));
    let done = server.wait(&key, &id).await;
    assert_eq!(done["metrics"]["samples"], rows.len());
    server.stop().await;
}

/// A batch as a binary frame: seq (little-endian i64), then seven little-endian f64 a sample.
fn frame(seq: i64, rows: &[[f64; 7]]) -> tokio_tungstenite::tungstenite::Bytes {
    let mut b = seq.to_le_bytes().to_vec();
    for r in rows {
        for v in r {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b.into()
}

/// The same walk in binary frames: the same positions, session and metrics as in JSON; a bad
/// frame gets its error and the stream goes on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn binary_batches_are_the_json_ones() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let (mut dev, id) = start(&server, &key).await;
    let mut positions = Vec::new();
    let bad: Vec<(tokio_tungstenite::tungstenite::Bytes, &str)> = vec![
        (vec![0u8; 8 + 55].into(), "binary batch of 63 bytes"),
        (frame(2, chunks[0]), "out of order"),
        (
            frame(1, &[[0.0, 1.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]]),
            "not a finite number",
        ),
    ];
    for (b, says) in bad {
        dev.send(Message::Binary(b)).await.unwrap();
        let e = expect(&mut dev, "error").await;
        assert!(
            e["detail"].as_str().unwrap().contains(says),
            "{says:?}: {e}"
        );
    }
    for (i, c) in chunks.iter().enumerate() {
        dev.send(Message::Binary(frame(i as i64 + 1, c)))
            .await
            .unwrap();
        loop {
            let v = recv(&mut dev).await.expect("ack");
            match v["type"].as_str() {
                Some("ack") => {
                    assert_eq!(v["seq"], i + 1);
                    break;
                }
                Some("position") => positions.push(v),
                _ => panic!("unexpected {v}"),
            }
        }
    }
    send(&mut dev, json!({"type": "end"})).await;
    until_ended(&mut dev, &mut positions).await;
    check_against_batch(&positions, &forward_track(SHORT_WALK));
    let done = server.wait(&key, &id).await;
    assert_eq!(done["metrics"]["samples"], rows.len());
    let xio = common::cli_json(SHORT_WALK, &["--latitude-deg", "51.5"]);
    assert_eq!(done["metrics"]["rpe_m"], xio["rpe_m"]);
    server.stop().await;
}

/// A device that goes and does not come back: after the server's `live_abandon` its walk is
/// ended as `end` would, and everything acknowledged becomes the session, also for a walk
/// left under way by a server that stopped. A walk without a sample fails.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_abandoned_walk_is_ended_with_what_was_acknowledged() {
    let short = |c: &mut pednav::Config| c.live_abandon = Duration::from_secs(1);
    let server = Server::start_in(tempfile::tempdir().unwrap(), short).await;
    let key = server.key("alice");
    let rows = walk();
    let chunks: Vec<&[[f64; 7]]> = rows.chunks(BATCH).collect();
    let cut = chunks.len() / 2;

    // Dropped mid-walk, never resumed.
    let (mut dev, id) = start(&server, &key).await;
    stream(&mut dev, &chunks, 0..cut, &mut Vec::new()).await;
    drop(dev);
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["metrics"]["samples"], cut * BATCH);
    // Its walk is over: a resume now is refused.
    let mut late = connect(&server, "/v1/live", Some(&key)).await;
    send(&mut late, json!({"type": "resume", "session_id": id})).await;
    let e = expect(&mut late, "error").await;
    assert!(
        e["detail"].as_str().unwrap().contains("no live walk"),
        "{e}"
    );

    // Started, then gone before a sample: failed, saying so.
    let (dev, empty) = start(&server, &key).await;
    drop(dev);
    let failed = server.wait(&key, &empty).await;
    assert_eq!(failed["status"], "failed", "{failed}");
    assert!(
        failed["error"]
            .as_str()
            .unwrap()
            .contains("before sending a sample"),
        "{failed}"
    );

    // Left under way by a server that stopped: the next one ends it after the same wait.
    let (mut dev, id) = start(&server, &key).await;
    stream(&mut dev, &chunks, 0..cut, &mut Vec::new()).await;
    let dir = server.stop().await;
    drop(dev);
    let server = Server::start_in(dir, short).await;
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["metrics"]["samples"], cut * BATCH);
    server.stop().await;
}

/// `pednav replay` streams a recorded walk as a device would and prints the positions.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replay_streams_a_file_and_prints_its_positions() {
    let server = Server::start().await;
    let key = server.key("alice");
    // The endpoint's own URL works as well as the server's (not /v1/live/v1/live).
    let url = format!("{}/v1/live/", server.base.replacen("http", "ws", 1));
    let k = key.clone();
    let out = tokio::task::spawn_blocking(move || {
        Command::new(BIN)
            .args([
                "replay", SHORT_WALK, "--url", &url, "--key", &k, "--speed", "0",
            ])
            .args(["--latitude-deg", "51.5"])
            .output()
            .expect("replay")
    })
    .await
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let mut lines = stdout.lines();
    assert_eq!(
        lines.next(),
        Some("t\tnorth\teast\tdown\tlat\tlon\tstationary\tsteps")
    );
    let positions: Vec<Value> = lines
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            assert_eq!(f.len(), 8, "{l}");
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            json!({"t": n(0), "north": n(1), "east": n(2), "down": n(3),
                   "stationary": f[6] == "true", "steps": f[7].parse::<u64>().unwrap()})
        })
        .collect();
    check_against_batch(&positions, &forward_track(SHORT_WALK));
    assert!(stderr.contains("817 acknowledged"), "{stderr}");
    let id = stderr
        .split_whitespace()
        .nth(1)
        .unwrap()
        .trim_end_matches(':')
        .to_string();
    let done = server.wait(&key, &id).await;
    assert_eq!(done["metrics"]["samples"], 16334);

    // A server that is not there: a clear error, exit non-zero.
    let bad = Command::new(BIN)
        .args([
            "replay",
            SHORT_WALK,
            "--url",
            "ws://127.0.0.1:9",
            "--key",
            "x",
            "--speed",
            "0",
        ])
        .output()
        .unwrap();
    // Not the caller's fault: exit 1, each cause once.
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("connecting to ws://127.0.0.1:9/v1/live"),
        "{stderr}"
    );
    assert_eq!(stderr.lines().count(), 1, "{stderr}");

    // What the caller gave is wrong: exit 2 and one line naming it, as for `process`; a
    // refused key with the server's reason.
    let ws = server.base.replacen("http", "ws", 1);
    for (args, says) in [
        (
            vec![
                SHORT_WALK,
                "--url",
                &ws,
                "--key",
                "not-a-key",
                "--speed",
                "0",
            ],
            "--key: ",
        ),
        (
            vec![SHORT_WALK, "--url", "http://127.0.0.1:9", "--key", "x"],
            "--url http://127.0.0.1:9: expected ws://",
        ),
        (
            vec![SHORT_WALK, "--url", &ws, "--key", &key, "--speed=-1"],
            "--speed -1",
        ),
        (
            vec!["no/such/walk.csv", "--url", &ws, "--key", &key],
            "no/such/walk.csv: ",
        ),
    ] {
        let out = Command::new(BIN)
            .arg("replay")
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
    }
    let out = Command::new(BIN)
        .args(["replay", SHORT_WALK, "--url", &ws, "--key", "not-a-key"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("answered 401: "), "the status: {stderr}");
    assert!(
        stderr.contains("unknown or revoked API key"),
        "and the server's detail: {stderr}"
    );
    server.stop().await;
}

/// The next ping on `ws` within `within`, other messages skipped; false if none came.
async fn pinged(ws: &mut Ws, within: Duration) -> bool {
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, ws.next()).await {
            Ok(Some(Ok(Message::Ping(_)))) => return true,
            Ok(Some(Ok(_))) => continue,
            Ok(Some(Err(_)) | None) | Err(_) => return false,
        }
    }
}

/// A walk that stands still sends no positions, so the server pings its device and each
/// watcher (every 15 s) to keep the connections open through proxies; both stay open.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_standing_walk_pings_its_device_and_its_watcher() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (mut dev, id) = start(&server, &key).await;
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    assert!(
        pinged(&mut dev, Duration::from_secs(20)).await,
        "device pinged"
    );
    assert!(
        pinged(&mut watcher, Duration::from_secs(20)).await,
        "watcher pinged"
    );
    // The walk goes on after the quiet: a batch is acknowledged and `end` ends it.
    let rows = walk();
    let mut positions = Vec::new();
    batch(&mut dev, 1, &rows[..BATCH], &mut positions).await;
    send(&mut dev, json!({"type": "end"})).await;
    assert_eq!(
        until_ended(&mut dev, &mut positions).await["session_id"],
        id
    );
    let mut seen = Vec::new();
    assert_eq!(until_ended(&mut watcher, &mut seen).await["session_id"], id);
    server.stop().await;
}
