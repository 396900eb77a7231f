//! The WebSocket close handshake (RFC 6455 §5.5.1, §7.1.2), for device and watcher sockets
//! alike: a peer's Close frame is answered, the server's own close waits for the peer's answer,
//! and a message over the limit is closed with 1009 and a reason rather than a dropped
//! connection.

use super::protocol::MAX_MESSAGE;
use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket};
use futures_util::SinkExt;
use std::time::Duration;

/// RFC 6455 §7.4.1: the purpose of the connection is fulfilled.
pub const NORMAL: u16 = 1000;
/// RFC 6455 §7.4.1: a message too big to process.
pub const TOO_BIG: u16 = 1009;

/// How long a close waits for the peer's half of the handshake.
const CLOSE_WAIT: Duration = Duration::from_secs(2);
/// How long the server keeps a connection after closing it for a message over the limit. The
/// rest of that message is never read (the frame cannot be skipped without reading it), and
/// dropping a socket with unread data sends a TCP reset, which can destroy the close frame
/// before the peer reads it; this gives the peer time to read it and close first.
const TOO_BIG_LINGER: Duration = Duration::from_secs(1);

/// Close `socket` with `code` and `reason`, then read until the peer's Close frame (what it
/// sent meanwhile is dropped), for `CLOSE_WAIT` at most.
pub async fn close(socket: &mut WebSocket, code: u16, reason: &str) {
    let frame = CloseFrame {
        code,
        reason: Utf8Bytes::from(truncate(reason)),
    };
    let _ = tokio::time::timeout(CLOSE_WAIT, async {
        if socket.send(Message::Close(Some(frame))).await.is_err() {
            return;
        }
        while let Some(Ok(msg)) = socket.recv().await {
            if matches!(msg, Message::Close(_)) {
                break;
            }
        }
    })
    .await;
}

/// The peer sent a Close frame: send the answer tungstenite has queued (it goes out on the
/// next flush, and a socket dropped without one leaves the peer with 1006).
pub async fn answer(socket: &mut WebSocket) {
    let _ = tokio::time::timeout(CLOSE_WAIT, SinkExt::close(socket)).await;
}

/// A read failed: a message over the limit is closed with 1009 saying so; any other failure
/// (the peer vanished, a protocol error) leaves nothing to answer.
pub async fn read_failed(socket: &mut WebSocket, e: axum::Error) {
    use tokio_tungstenite::tungstenite::Error;
    let Ok(e) = e.into_inner().downcast::<Error>() else {
        return;
    };
    if let Error::Capacity(c) = *e {
        tracing::debug!("live: closing with 1009: {c}");
        let reason = format!("message too big: at most {MAX_MESSAGE} bytes");
        let frame = CloseFrame {
            code: TOO_BIG,
            reason: Utf8Bytes::from(reason),
        };
        if socket.send(Message::Close(Some(frame))).await.is_ok() {
            tokio::time::sleep(TOO_BIG_LINGER).await;
        }
    }
}

/// Close reasons are at most 123 bytes (RFC 6455 §5.5).
pub fn truncate(s: &str) -> String {
    let mut end = s.len().min(120);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    s[..end].to_string()
}
