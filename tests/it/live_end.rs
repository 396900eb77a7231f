//! How a live walk stops: a device cancels it (also by `end` before any sample), `DELETE`
//! removes one under way and closes its sockets, and the session says it is `live` meanwhile.

use crate::common::Server;
use crate::live::{BATCH, Ws, batch, connect, expect, recv, send, start, walk};
use reqwest::StatusCode;
use serde_json::{Value, json};

/// The rest of a walk's messages up to the server's close: the messages and the close code.
async fn until_closed(ws: &mut Ws) -> (Vec<Value>, Option<u16>) {
    let mut seen = Vec::new();
    loop {
        match recv(ws).await {
            Ok(v) => seen.push(v),
            Err(code) => return (seen, code),
        }
    }
}

async fn session(server: &Server, key: &str, id: &str) -> Value {
    server
        .get_json(&format!("/v1/sessions/{id}"), key, StatusCode::OK)
        .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_device_cancels_its_walk_with_or_without_samples() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();

    // Under way, before any sample: `live`, not a job being run, and listed as such.
    let (mut dev, id) = start(&server, &key).await;
    assert_eq!(session(&server, &key, &id).await["status"], "live");
    let listed = server
        .get_json("/v1/sessions?status=live", &key, StatusCode::OK)
        .await;
    assert_eq!(listed["sessions"][0]["id"], id, "{listed}");
    send(&mut dev, json!({"type": "cancel"})).await;
    let (seen, code) = until_closed(&mut dev).await;
    assert_eq!(seen.len(), 1, "{seen:?}");
    assert_eq!(seen[0]["type"], "cancelled");
    assert_eq!(seen[0]["session_id"], id);
    assert_eq!(code, Some(1000));
    let s = session(&server, &key, &id).await;
    assert_eq!(s["status"], "failed", "{s}");
    assert_eq!(s["error"], "cancelled by its device");

    // `end` before any sample means the same.
    let (mut dev, id) = start(&server, &key).await;
    send(&mut dev, json!({"type": "end"})).await;
    let (seen, code) = until_closed(&mut dev).await;
    assert_eq!(seen[0]["type"], "cancelled", "{seen:?}");
    assert_eq!(code, Some(1000));
    assert_eq!(session(&server, &key, &id).await["status"], "failed");

    // With samples: a watcher hears it too, and nothing is processed.
    let (mut dev, id) = start(&server, &key).await;
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    batch(&mut dev, 1, &rows[..BATCH], &mut Vec::new()).await;
    send(&mut dev, json!({"type": "cancel"})).await;
    let (seen, code) = until_closed(&mut dev).await;
    assert_eq!(seen.last().unwrap()["type"], "cancelled", "{seen:?}");
    assert_eq!(code, Some(1000));
    let (seen, code) = until_closed(&mut watcher).await;
    assert_eq!(seen.last().unwrap()["type"], "cancelled", "{seen:?}");
    assert_eq!(code, Some(1000));
    let s = session(&server, &key, &id).await;
    assert_eq!(s["status"], "failed", "{s}");
    assert_eq!(s["metrics"], Value::Null);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delete_removes_a_live_walk_and_closes_its_sockets() {
    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();
    let (mut dev, id) = start(&server, &key).await;
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    batch(&mut dev, 1, &rows[..BATCH], &mut Vec::new()).await;

    // Another key's DELETE finds nothing and stops nothing.
    let other = server.key("bob");
    let path = format!("/v1/sessions/{id}");
    let resp = server.delete(&path, &other).await.unwrap();
    assert_eq!(resp.status(), StatusCode::NOT_FOUND);
    // Reprocessing a walk under way is refused, saying why.
    let resp = server
        .client
        .post(server.url(&format!("{path}/reprocess")))
        .bearer_auth(&key)
        .send()
        .await
        .unwrap();
    let p = crate::common::problem(resp, StatusCode::CONFLICT).await;
    assert!(p["detail"].as_str().unwrap().contains("live"), "{p}");
    batch(&mut dev, 2, &rows[BATCH..2 * BATCH], &mut Vec::new()).await;

    let resp = server.delete(&path, &key).await.unwrap();
    assert_eq!(resp.status(), StatusCode::NO_CONTENT);
    for ws in [&mut dev, &mut watcher] {
        let (seen, code) = until_closed(ws).await;
        let last = seen.last().expect("a message");
        assert_eq!(last["type"], "cancelled", "{seen:?}");
        assert!(
            last["reason"].as_str().unwrap().contains("deleted"),
            "{last}"
        );
        assert_eq!(code, Some(1000));
    }
    let resp = server.get(&path, Some(&key)).await.unwrap();
    assert_eq!(resp.status(), StatusCode::NOT_FOUND);
    // Nor can it be resumed.
    let mut again = connect(&server, "/v1/live", Some(&key)).await;
    send(&mut again, json!({"type": "resume", "session_id": id})).await;
    let e = expect(&mut again, "error").await;
    assert!(
        e["detail"].as_str().unwrap().contains("no live walk"),
        "{e}"
    );
    server.stop().await;
}

/// The close handshake: a client's Close gets one back (not a dropped connection, which
/// clients report as 1006); after `ended` the server closes device and watcher with 1000; a
/// message over the limit is closed with 1009 and a reason, not a TCP reset.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sockets_close_with_a_handshake() {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::Message;
    use tokio_tungstenite::tungstenite::protocol::CloseFrame;
    use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;

    let server = Server::start().await;
    let key = server.key("alice");
    let rows = walk();

    // A device and a watcher that close first are answered with their own code.
    let (mut dev, id) = start(&server, &key).await;
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    for ws in [&mut watcher, &mut dev] {
        ws.close(Some(CloseFrame {
            code: CloseCode::Normal,
            reason: "done here".into(),
        }))
        .await
        .expect("close sent");
        let (_, code) = until_closed(ws).await;
        assert_eq!(code, Some(1000), "the close was answered");
    }

    // After `ended`, the server closes both.
    let (mut dev, id) = start(&server, &key).await;
    let mut watcher = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    batch(&mut dev, 1, &rows[..BATCH], &mut Vec::new()).await;
    send(&mut dev, json!({"type": "end"})).await;
    for ws in [&mut dev, &mut watcher] {
        let (seen, code) = until_closed(ws).await;
        assert_eq!(seen.last().expect("ended")["type"], "ended", "{seen:?}");
        assert_eq!(code, Some(1000));
    }
    // A watcher of a walk that has ended hears `ended` and the same close.
    let mut late = connect(&server, &format!("/v1/sessions/{id}/live"), Some(&key)).await;
    let (seen, code) = until_closed(&mut late).await;
    assert_eq!(seen[0]["type"], "ended");
    assert_eq!(code, Some(1000));

    // Over the limit (1 MiB): 1009 and why, while the client is still sending.
    let dev = connect(&server, "/v1/live", Some(&key)).await;
    let (mut tx, mut rx) = dev.split();
    let big = "x".repeat(pednav::live::protocol::MAX_MESSAGE + 1);
    let sending = tokio::spawn(async move { tx.send(Message::Text(big.into())).await });
    let close = loop {
        match tokio::time::timeout(std::time::Duration::from_secs(30), rx.next())
            .await
            .expect("an answer in time")
        {
            Some(Ok(Message::Close(frame))) => break frame.expect("a close frame with a code"),
            Some(Ok(_)) => continue,
            other => panic!("no close frame: {other:?}"),
        }
    };
    assert_eq!(u16::from(close.code), 1009);
    assert!(close.reason.contains("too big"), "{}", close.reason);
    sending.abort();
    server.stop().await;
}

/// A live walk's job reads its stored batches straight into the reader, as rows: it gives
/// exactly what the walk's CSV (its `/raw`, which every live walk's job parsed before) gives
/// through the text reader: the same metrics (warnings, and the CSV lines they name,
/// included), trajectory, footfalls and biases, to the bit. In units a device may declare
/// (g, °/s, ms), so that the one conversion to SI is the same on both paths, and with a gap,
/// so that a warning is told.
#[test]
fn a_live_walk_s_batches_process_exactly_as_its_csv() {
    use pednav::ingest::{AccelUnit, Format, G, GyroUnit, IngestOptions, SampleReader, TimeUnit};
    use pednav::jobs::run;
    use pednav::store::{Batches, encode_batch, live_csv};

    let file = crate::common::short_walk();
    let reader = SampleReader::new(&file[..], &IngestOptions::default()).expect("the x-io walk");
    let samples: Vec<_> = reader.map(|s| s.expect("a sample")).collect();
    // 0.1 s and more of the walk left out, after the start's standstill.
    let gap = samples.len() / 2..samples.len() / 2 + 60;
    let rows: Vec<[f64; 7]> = samples
        .iter()
        .enumerate()
        .filter(|(i, _)| !gap.contains(i))
        .map(|(_, s)| {
            let (a, w) = (s.accel / G, s.gyro.map(f64::to_degrees));
            [s.t * 1e3, a.x, a.y, a.z, w.x, w.y, w.z]
        })
        .collect();
    let batches: Batches = rows
        .chunks(20)
        .zip(1..)
        .map(|(c, seq)| (seq, encode_batch(c)))
        .collect();
    let settings = pednav::settings::Settings {
        ingest: IngestOptions {
            format: Format::Csv,
            accel_unit: Some(AccelUnit::G),
            gyro_unit: Some(GyroUnit::Deg),
            time_unit: Some(TimeUnit::Ms),
            ..Default::default()
        },
        latitude_deg: 51.5,
        ..Default::default()
    };
    let settings = serde_json::to_string(&settings).expect("settings");

    // A layout the rows do not have (a reprocess may ask for one) is refused, not ignored.
    let mut skipping: serde_json::Value = serde_json::from_str(&settings).expect("settings");
    skipping["skip_rows"] = json!(1);
    match run::run_live(batches.clone(), &skipping.to_string()) {
        Err(run::RunError::Bad(e)) => assert!(e.contains("skip_rows does not apply"), "{e}"),
        other => panic!("{other:?}"),
    }

    let csv = live_csv(&batches);
    let text = run::run(&csv, None, &settings, u64::MAX).expect("the CSV");
    let direct = run::run_live(batches, &settings).expect("the batches");
    assert_eq!(direct.metrics, text.metrics);
    assert!(direct.points == text.points, "the trajectories differ");
    assert_eq!(direct.footfalls, text.footfalls);
    assert_eq!(direct.biases, text.biases);
    // A walk, read in the declared units, and the gap told at its line of the CSV.
    let m: Value = serde_json::from_str(&direct.metrics).expect("metrics");
    assert_eq!(m["samples"], rows.len(), "{m}");
    assert!(m["steps"].as_u64().expect("steps") > 10, "{m}");
    assert_eq!(
        (&m["ingest"]["accel_unit"], &m["ingest"]["gyro_unit"]),
        (&json!("g"), &json!("deg")),
        "{m}"
    );
    assert_eq!(m["ingest"]["gaps"], 1, "{m}");
    let line = gap.start + 2;
    let warning = m["ingest"]["warnings"][0].as_str().expect("a warning");
    assert!(warning.starts_with(&format!("line {line}: ")), "{warning}");
}
