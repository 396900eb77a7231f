//! A live walk's batches pass the checks an upload's samples pass, before their ack: exact
//! repeats dropped and counted in the ack, a huge finite sample and a 10 Hz stream refused,
//! errors naming the `start` field that fixes them.

use crate::common;

use common::Server;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// How long a test waits for one message.
const WAIT: Duration = Duration::from_secs(30);

async fn device(server: &Server, key: &str, settings: Value) -> Ws {
    let url = server.url("/v1/live").replacen("http", "ws", 1);
    let mut req = url.into_client_request().unwrap();
    req.headers_mut()
        .insert("sec-websocket-protocol", "pednav.v1".parse().unwrap());
    req.headers_mut()
        .insert("authorization", format!("Bearer {key}").parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    send(&mut ws, json!({"type": "start", "settings": settings})).await;
    ws
}

async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

/// The next message that is not a position.
async fn next(ws: &mut Ws) -> Value {
    loop {
        let msg = tokio::time::timeout(WAIT, ws.next())
            .await
            .expect("in time");
        if let Some(Ok(Message::Text(t))) = msg {
            let v: Value = serde_json::from_str(&t).unwrap();
            if v["type"] != "position" {
                return v;
            }
        } else if !matches!(msg, Some(Ok(Message::Ping(_) | Message::Pong(_)))) {
            panic!("closed: {msg:?}");
        }
    }
}

fn still(i: usize, hz: f64) -> [f64; 7] {
    [i as f64 / hz, 0.0, 0.1, 9.8, 0.001, -0.002, 0.001]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batches_pass_the_upload_checks_before_their_ack() {
    let server = Server::start().await;
    let key = server.key("alice");
    let mut dev = device(&server, &key, json!({})).await;
    assert_eq!(next(&mut dev).await["type"], "started");

    // One exact repeat (the x-io export has 205): dropped and said, not the batch refused.
    let mut rows: Vec<[f64; 7]> = (0..20).map(|i| still(i, 100.0)).collect();
    rows.insert(7, rows[6]);
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows}),
    )
    .await;
    let ack = next(&mut dev).await;
    assert_eq!(
        (&ack["type"], &ack["seq"], &ack["dropped"]),
        (&json!("ack"), &json!(1), &json!(1))
    );

    // A finite 1e308 is refused before any ack; the same batch without it is taken.
    let mut rows: Vec<[f64; 7]> = (20..40).map(|i| still(i, 100.0)).collect();
    rows[4][3] = 1e308;
    send(
        &mut dev,
        json!({"type": "samples", "seq": 2, "samples": rows}),
    )
    .await;
    let e = next(&mut dev).await;
    assert_eq!(e["type"], "error", "{e}");
    let d = e["detail"].as_str().unwrap();
    assert!(
        d.starts_with("batch 2: sample 26: accelerometer magnitude"),
        "{d}"
    );
    rows[4][3] = 9.8;
    send(
        &mut dev,
        json!({"type": "samples", "seq": 2, "samples": rows}),
    )
    .await;
    let ack = next(&mut dev).await;
    assert_eq!(
        (&ack["seq"], &ack["dropped"]),
        (&json!(2), &json!(0)),
        "{ack}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_10_hz_walk_is_refused_at_its_first_batches_and_fields_are_named() {
    let server = Server::start().await;
    let key = server.key("alice");
    let mut dev = device(&server, &key, json!({})).await;
    assert_eq!(next(&mut dev).await["type"], "started");
    let rows: Vec<[f64; 7]> = (0..20).map(|i| still(i, 10.0)).collect();
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows}),
    )
    .await;
    let e = next(&mut dev).await;
    let d = e["detail"].as_str().unwrap();
    assert!(
        d.contains("sample rate 10.0 Hz") && d.contains("20 Hz"),
        "{e}"
    );

    // The same at 100 Hz timed in ms, declared in the start: taken.
    let mut dev = device(&server, &key, json!({"time_unit": "ms"})).await;
    assert_eq!(next(&mut dev).await["type"], "started");
    let rows: Vec<[f64; 7]> = (0..20)
        .map(|i| {
            let mut r = still(i, 100.0);
            r[0] *= 1e3;
            r
        })
        .collect();
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows}),
    )
    .await;
    assert_eq!(next(&mut dev).await["type"], "ack");

    // A file layout has no place in a live start.
    let mut dev = device(
        &server,
        &key,
        json!({"columns": "t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7"}),
    )
    .await;
    let e = next(&mut dev).await;
    assert!(
        e["detail"]
            .as_str()
            .unwrap()
            .starts_with("start setting columns: "),
        "{e}"
    );
    server.stop().await;
}

/// A low-noise gyro in °/s declared as rad/s, still: told at the first standstill in a live
/// `start`'s words, and the walk fails (it stalled before: every later batch was refused).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gyro_in_degrees_at_rest_fails_the_walk_naming_the_start_field() {
    let server = Server::start().await;
    let key = server.key("alice");
    let mut dev = device(&server, &key, json!({})).await;
    assert_eq!(next(&mut dev).await["type"], "started");
    // Still, a bias of half a degree per second on x and a tenth of one of noise.
    let rows: Vec<[f64; 7]> = (0..80)
        .map(|i| {
            let n = 0.1 * ((i * 7919) % 13) as f64 / 13.0;
            [i as f64 / 100.0, 0.0, 0.1, 9.8, 0.5 + n, -0.3, 0.2 - n]
        })
        .collect();
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows}),
    )
    .await;
    let e = next(&mut dev).await;
    assert_eq!(e["type"], "error", "{e}");
    let d = e["detail"].as_str().unwrap();
    assert!(
        d.starts_with("the walk cannot go on: sample ")
            && d.ends_with("pass \"gyro_unit\":\"deg\""),
        "{d}"
    );
    let closed = tokio::time::timeout(WAIT, dev.next())
        .await
        .expect("in time");
    assert!(
        matches!(&closed, Some(Ok(Message::Close(Some(f)))) if u16::from(f.code) == 4001),
        "{closed:?}"
    );
    server.stop().await;
}
