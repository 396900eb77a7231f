//! A revoked key stops at once: its sockets close within a second with their own close code,
//! its tickets are void, and of two revokes of one key only one succeeds. Tickets are the
//! owner's own, and a failed handshake does not use one up.

use super::{WAIT, keys, recv, walking, ws, ws_request};
use crate::common::{Server, problem};
use reqwest::StatusCode;
use serde_json::Value;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// The close code a revoked key's sockets get (README, openapi.yaml).
const REVOKED: u16 = 4401;
/// The bound: every socket of the key closed within a second of the revoke.
const REACH: Duration = Duration::from_secs(1);

async fn ticket(server: &Server, key: &str, id: &str) -> reqwest::Response {
    server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/live/ticket")))
        .bearer_auth(key)
        .send()
        .await
        .expect("ticket request")
}

/// A new ticket's URL, as a path on `server` (the ticket gives it absolute).
async fn ticket_url(server: &Server, key: &str, id: &str) -> String {
    let resp = ticket(server, key, id).await;
    assert_eq!(resp.status(), StatusCode::CREATED);
    let v: Value = resp.json().await.unwrap();
    let url = v["url"].as_str().unwrap();
    let origin = server.base.replacen("http", "ws", 1);
    url.strip_prefix(&origin)
        .unwrap_or_else(|| panic!("{url} is not under {origin}"))
        .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_revoke_closes_the_keys_sockets_within_a_second_and_voids_its_tickets() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let (mut dev, id) = walking(&server, &alice).await;
    let mut watcher = ws(&server, &format!("/v1/sessions/{id}/live"), Some(&alice)).await;
    let url = ticket_url(&server, &alice, &id).await;
    // Another owner's socket stays open.
    let (mut bobs, _) = walking(&server, &bob).await;

    let out = keys(&server.db, &["revoke", "1"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let revoked = Instant::now();
    for sock in [&mut dev, &mut watcher] {
        match recv(sock, WAIT).await {
            Err(Some(code)) => assert_eq!(code, REVOKED),
            other => panic!("socket of a revoked key: {other:?}"),
        }
    }
    let took = revoked.elapsed();
    assert!(took <= REACH, "revoke reached the sockets after {took:?}");
    // A ticket minted before the revoke opens nothing.
    let req = ws_request(&server, &url, None);
    match tokio_tungstenite::connect_async(req).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 401)
        }
        other => panic!("a revoked key's ticket: {:?}", other.map(|_| ())),
    }
    // Bob's walk goes on.
    super::send(
        &mut bobs,
        serde_json::json!({"type": "samples", "seq": 2, "samples":
            [[0.2, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0]]}),
    )
    .await;
    assert_eq!(recv(&mut bobs, WAIT).await.expect("ack")["type"], "ack");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn of_two_concurrent_revokes_one_succeeds() {
    let server = Server::start().await;
    const KEYS: usize = 12;
    for i in 0..KEYS {
        server.key(&format!("k{i}"));
    }
    let mut both = 0;
    for id in 1..=KEYS {
        let id = id.to_string();
        let spawn = || {
            keys(&server.db, &["revoke", &id])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let ok = [a, b]
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .filter(|o| o.status.success())
            .count();
        assert!(ok >= 1, "neither revoke of key {id} succeeded");
        both += usize::from(ok == 2);
    }
    assert_eq!(both, 0, "both revokes succeeded for {both} of {KEYS} keys");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failed_handshake_keeps_its_ticket() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let (_dev, id) = walking(&server, &alice).await;
    let url = ticket_url(&server, &alice, &id).await;
    // A plain GET (no upgrade) with the ticket: 426, and the ticket is still good.
    let plain = server
        .client
        .get(server.url(&url))
        .header("sec-websocket-protocol", "pednav.v1")
        .send()
        .await
        .unwrap();
    problem(plain, StatusCode::UPGRADE_REQUIRED).await;
    let mut w = ws(&server, &url, None).await;
    // It was used now: a second handshake with it is refused.
    match tokio_tungstenite::connect_async(ws_request(&server, &url, None)).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 401),
        other => panic!("a ticket used twice: {:?}", other.map(|_| ())),
    }
    drop(w.close(None).await);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_owner_cannot_evict_anothers_tickets() {
    // Tickets are kept in the database, a write each: the flood may take longer than a
    // ticket's 60 s, so the clock stands still, and only eviction could void alice's ticket.
    let clock = pednav::clock::ManualClock::new();
    let server = Server::start_with(|c| c.clock = clock.clock()).await;
    let alice = server.key("alice");
    let mallory = server.key("mallory");
    let (_dev, id) = walking(&server, &alice).await;
    let (_dev2, theirs) = walking(&server, &mallory).await;
    let url = ticket_url(&server, &alice, &id).await;
    // More than the whole store held on main (10,000), eight at a time.
    const FLOOD: usize = 10_050;
    let started = Instant::now();
    let mut tasks = tokio::task::JoinSet::new();
    for part in 0..8 {
        let (client, base, key, theirs) = (
            server.client.clone(),
            server.url(""),
            mallory.clone(),
            theirs.clone(),
        );
        tasks.spawn(async move {
            for _ in (part..FLOOD).step_by(8) {
                let r = client
                    .post(format!("{base}/v1/sessions/{theirs}/live/ticket"))
                    .bearer_auth(&key)
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status(), StatusCode::CREATED);
            }
        });
    }
    while let Some(r) = tasks.join_next().await {
        r.unwrap();
    }
    assert!(started.elapsed() < Duration::from_secs(120));
    let mut w = ws(&server, &url, None).await;
    drop(w.close(None).await);
    server.stop().await;
}
