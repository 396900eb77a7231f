//! Issue 14: the service attacked from outside, each attack bounded in count and time, against
//! the real server on loopback.

pub use crate::common::ws_request;
use crate::common::{BIN, Server};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

mod answers;
mod defects;
mod limits;
mod memory;
mod metrics;
mod revoke;
mod wal;

pub type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// How long a test waits for one message before it calls the server stuck.
pub const WAIT: Duration = Duration::from_secs(30);

pub async fn ws(server: &Server, path: &str, key: Option<&str>) -> Ws {
    tokio_tungstenite::connect_async(ws_request(server, path, key))
        .await
        .expect("WebSocket handshake")
        .0
}

pub async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into()))
        .await
        .expect("send");
}

/// The next JSON message (pings skipped); `Err` when the server closed, with its code.
pub async fn recv(ws: &mut Ws, within: Duration) -> Result<Value, Option<u16>> {
    let deadline = tokio::time::Instant::now() + within;
    loop {
        let msg = match tokio::time::timeout_at(deadline, ws.next()).await {
            Ok(m) => m,
            Err(_) => panic!("nothing from the server in {within:?}"),
        };
        match msg {
            Some(Ok(Message::Text(t))) => return Ok(serde_json::from_str(&t).expect("JSON")),
            Some(Ok(Message::Close(frame))) => return Err(frame.map(|f| f.code.into())),
            Some(Ok(_)) => continue,
            Some(Err(_)) | None => return Err(None),
        }
    }
}

/// A device socket with a walk started and one batch acknowledged: the socket and its
/// session id.
pub async fn walking(server: &Server, key: &str) -> (Ws, String) {
    let mut dev = ws(server, "/v1/live", Some(key)).await;
    send(
        &mut dev,
        json!({"type": "start", "settings": {"latitude_deg": 51.5, "accel_unit": "mps2",
               "gyro_unit": "rad"}}),
    )
    .await;
    let started = recv(&mut dev, WAIT).await.expect("started");
    assert_eq!(started["type"], "started", "{started}");
    let id = started["session_id"].as_str().unwrap().to_string();
    let rows: Vec<[f64; 7]> = (0..20)
        .map(|i| [i as f64 / 200.0, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0])
        .collect();
    send(
        &mut dev,
        json!({"type": "samples", "seq": 1, "samples": rows}),
    )
    .await;
    let ack = recv(&mut dev, WAIT).await.expect("ack");
    assert_eq!(ack["type"], "ack", "{ack}");
    (dev, id)
}

/// `pednav keys ARGS --db DB`.
pub fn keys(db: &std::path::Path, args: &[&str]) -> std::process::Command {
    let mut c = std::process::Command::new(BIN);
    c.arg("keys").args(args).arg("--db").arg(db);
    c
}
