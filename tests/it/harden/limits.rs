//! Timeouts and caps: a slow or silent client loses its connection, an upload that stops
//! making progress is cut off with nothing stored, and the connections and one key's
//! WebSockets are counted.

use super::{WAIT, walking, ws_request};
use crate::common::{Server, short_walk};
use reqwest::StatusCode;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// The timeouts the tests serve with: short, so that the tests are.
const TIMEOUT: Duration = Duration::from_secs(1);
/// Allowance over a timeout for a loaded machine; on main the sockets were held for ever.
const SLACK: Duration = Duration::from_secs(4);

/// Read until the server closes the connection (or `within` passes: `None`); what it sent.
async fn until_closed(tcp: &mut TcpStream, within: Duration) -> Option<String> {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, tcp.read(&mut buf)).await {
            Err(_) => return None,
            Ok(Ok(0)) | Ok(Err(_)) => return Some(String::from_utf8_lossy(&got).into_owned()),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_headers_silence_and_idle_keep_alive_are_cut_off() {
    let server = Server::start_with(|c| c.limits.header_timeout = TIMEOUT).await;
    let mut half = server.tcp().await;
    half.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        .await
        .unwrap();
    let mut silent = server.tcp().await;
    let mut idle = server.tcp().await;
    idle.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        .await
        .unwrap();
    let started = Instant::now();
    for (what, tcp) in [
        ("half headers", &mut half),
        ("nothing", &mut silent),
        ("an idle keep-alive", &mut idle),
    ] {
        let sent = until_closed(tcp, TIMEOUT + SLACK).await;
        assert!(sent.is_some(), "a connection sending {what} was held");
        if what == "an idle keep-alive" {
            assert!(
                sent.unwrap().starts_with("HTTP/1.1 200"),
                "keep-alive answered"
            );
        }
    }
    assert!(started.elapsed() >= TIMEOUT - Duration::from_millis(100));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_trickled_upload_is_cut_off_and_nothing_is_stored() {
    let server = Server::start_with(|c| c.limits.body_timeout = TIMEOUT).await;
    let key = server.key("alice");
    let walk = short_walk();
    let mut tcp = server.tcp().await;
    let head = format!(
        "POST /v1/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {key}\r\n\
         Content-Type: text/csv\r\nContent-Length: {}\r\n\r\n",
        walk.len()
    );
    tcp.write_all(head.as_bytes()).await.unwrap();
    let (mut rd, mut wr) = tcp.into_split();
    // A byte every 50 ms (20 B/s), for at most as long as the test waits.
    let trickle = tokio::spawn(async move {
        for b in walk
            .iter()
            .take(((TIMEOUT + SLACK).as_millis() / 50) as usize)
        {
            if wr.write_all(&[*b]).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let mut got = Vec::new();
    let answered = tokio::time::timeout(TIMEOUT + SLACK, async {
        let mut buf = [0u8; 4096];
        while !String::from_utf8_lossy(&got).contains("\r\n\r\n{") {
            match rd.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    trickle.abort();
    let text = String::from_utf8_lossy(&got);
    assert!(answered.is_ok(), "a trickled upload was held: {text:?}");
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("--body-timeout-s"), "{text}");
    let list = server.get_json("/v1/sessions", &key, StatusCode::OK).await;
    assert_eq!(list["sessions"].as_array().unwrap().len(), 0, "{list}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_over_the_cap_are_answered_503_and_slots_come_back() {
    const CAP: usize = 6;
    const HELD: Duration = Duration::from_secs(3);
    let server = Server::start_with(|c| {
        c.limits.max_connections = CAP;
        // Long enough that the first silent socket is still held when the last is opened.
        c.limits.header_timeout = HELD;
    })
    .await;
    // The client's pooled connection from the start may hold a slot: open silent sockets
    // until one is refused, which must come by the cap's count.
    let mut held = Vec::new();
    let mut refused = None;
    for _ in 0..=CAP {
        let mut tcp = server.tcp().await;
        match until_closed(&mut tcp, Duration::from_millis(100)).await {
            Some(sent) => {
                refused = Some(sent);
                break;
            }
            None => held.push(tcp),
        }
    }
    let sent = refused.expect("no connection over the cap was refused");
    assert!(sent.starts_with("HTTP/1.1 503"), "{sent}");
    assert!(sent.contains("application/problem+json") && sent.contains("--max-connections"));
    // The silent ones go at the header timeout, and their slots with them.
    for tcp in &mut held {
        assert!(until_closed(tcp, HELD + SLACK).await.is_some(), "held");
    }
    let fresh = reqwest::Client::new();
    let resp = fresh.get(server.url("/healthz")).send().await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_key_has_at_most_its_share_of_websockets() {
    let server = Server::start_with(|c| c.limits.sockets_per_key = 2).await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let (first, _) = walking(&server, &alice).await;
    let (_second, _) = walking(&server, &alice).await;
    match tokio_tungstenite::connect_async(ws_request(&server, "/v1/live", Some(&alice))).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 429);
            let body = String::from_utf8_lossy(resp.body().as_deref().unwrap_or_default());
            assert!(body.contains("--max-sockets-per-key"), "{body}");
        }
        other => panic!("a third socket of the key: {:?}", other.map(|_| ())),
    }
    // Another key is not counted with alice's.
    let (_bobs, _) = walking(&server, &bob).await;
    // A closed socket gives its place back.
    drop(first);
    let deadline = Instant::now() + WAIT;
    loop {
        match tokio_tungstenite::connect_async(ws_request(&server, "/v1/live", Some(&alice))).await
        {
            Ok(_) => break,
            Err(e) => assert!(Instant::now() < deadline, "no place came back: {e}"),
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    server.stop().await;
}
