//! `GET /v1/sessions/{id}/live`: watch a walk. First the positions so far, then each new one,
//! then `ended`. A watcher that falls behind is dropped; it never slows the walk. Idle
//! watchers (a walk standing still sends nothing) are kept open with pings.

use super::closing::{self, NORMAL};
use super::device::{IDLE, PING, REVOKED_REASON, Unwatchable, open, upgrade};
use super::protocol::{ServerMsg, TICKET_PARAM, close};
use super::session::ENDED;
use super::{Hub, MAX_TICKETS_PER_OWNER, TICKET_LIFETIME};
use crate::api::AppState;
use crate::api::auth::{Owner, owner_of};
use crate::api::error::{ApiError, ApiResult};
use crate::store::{StoreError, hex, random_bytes, ticket_hash};
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde_json::json;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::broadcast::error::RecvError;

/// `POST /v1/sessions/{id}/live/ticket`: a one-use ticket for a browser's WebSocket, which
/// cannot send an Authorization header: `GET /v1/sessions/{id}/live?ticket=…` within 60 s.
/// Tickets are kept in the database, so any node redeems one; the URL given is the node that
/// holds the walk (its lease's `--public-url`), or this one (as the request reached it) for a
/// walk no other node holds now.
pub async fn ticket(
    State(state): State<AppState>,
    Extension(hub): Extension<Arc<Hub>>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    uri: axum::http::Uri,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let here = ws_origin(&uri, &headers)?;
    state.store.session(owner, &id).await.map_err(|e| match e {
        StoreError::NotFound => ApiError::no_session(&id),
        e => e.into(),
    })?;
    let now = state.store.clock().now_ms();
    let origin = match state.store.live_lease(&id).await? {
        Some(lease) if lease.live_at(now) && lease.node != hub.node => ws_url(&lease.node.url),
        _ => here,
    };
    let ticket = hex(&random_bytes::<24>()?);
    state
        .store
        .create_ticket(
            &ticket_hash(&ticket),
            owner,
            &id,
            TICKET_LIFETIME,
            MAX_TICKETS_PER_OWNER,
        )
        .await?;
    Ok((
        StatusCode::CREATED,
        Json(json!({
            "ticket": ticket,
            "expires_in_s": TICKET_LIFETIME.as_secs(),
            "url": format!("{origin}/v1/sessions/{id}/live?{TICKET_PARAM}={ticket}"),
        })),
    )
        .into_response())
}

/// A node's public URL (`http://…` or `https://…`) as the origin of its WebSocket URLs.
fn ws_url(public: &str) -> String {
    match public.split_once("://") {
        Some(("https", rest)) => format!("wss://{}", rest.trim_end_matches('/')),
        Some((_, rest)) => format!("ws://{}", rest.trim_end_matches('/')),
        None => format!("ws://{}", public.trim_end_matches('/')),
    }
}

/// `ws://HOST` for the host the request was sent to (HTTP/2's authority, else the `Host`
/// header), so the ticket's URL opens as it is; `wss://` when a proxy in front says it took
/// the request over TLS (`X-Forwarded-Proto: https`).
fn ws_origin(uri: &axum::http::Uri, headers: &HeaderMap) -> ApiResult<String> {
    let host = match uri.authority() {
        Some(a) => a.clone(),
        None => headers
            .get(header::HOST)
            .ok_or_else(|| {
                ApiError::bad_request("header Host: missing (the ticket's URL needs it)")
            })?
            .to_str()
            .ok()
            .and_then(|h| h.parse::<axum::http::uri::Authority>().ok())
            .filter(|a| !a.as_str().contains('@'))
            .ok_or_else(|| ApiError::bad_request("header Host: not a host[:port]"))?,
    };
    let tls = headers
        .get("x-forwarded-proto")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|p| p.trim().eq_ignore_ascii_case("https"));
    Ok(format!("{}://{host}", if tls { "wss" } else { "ws" }))
}

/// `GET /v1/sessions/{id}/live`, with `Authorization: Bearer KEY` or `?ticket=`.
pub async fn connect(
    State(state): State<AppState>,
    Extension(hub): Extension<Arc<Hub>>,
    Path(id): Path<String>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let ws = upgrade(ws, &headers);
    let (owner, ws) = match query.get(TICKET_PARAM) {
        Some(t) => {
            // Checked before the ticket is used up: a handshake that fails keeps it.
            let ws = ws?;
            // A ticket is its key's: a revoked key's tickets open nothing.
            match state.store.redeem_ticket(&ticket_hash(t)).await? {
                Some((owner, session))
                    if session == id && state.store.key_is_live(owner).await? =>
                {
                    (owner, Ok(ws))
                }
                _ => {
                    return Err(ApiError::unauthorized(
                        "the ticket is unknown, used, expired, for another session or of a \
                         revoked key: get a new one with POST /v1/sessions/{id}/live/ticket",
                    ));
                }
            }
        }
        None => (owner_of(&headers, &state).await?, ws),
    };
    let row = state.store.session(owner, &id).await.map_err(|e| match e {
        StoreError::NotFound => ApiError::no_session(&id),
        e => e.into(),
    })?;
    let ws = ws?;
    let slot = state.sockets.claim(owner)?;
    Ok(ws.on_upgrade(move |socket| async move {
        let _slot = slot;
        watch(state, hub, owner, row.id, socket).await
    }))
}

/// The reason a watcher's socket closes with (`close::MOVED`) when its walk is on another
/// node.
const MOVED_REASON: &str = "the walk is on another node: ask for a new ticket, whose url is there";

async fn watch(state: AppState, hub: Arc<Hub>, owner: i64, id: String, socket: WebSocket) {
    let ended = ServerMsg::Ended { session_id: &id }.text();
    let mut w = Watcher { socket };
    let live = match open(&state, &hub, owner, &id).await {
        Ok(live) => live,
        Err(Unwatchable::Elsewhere(node)) => {
            tracing::debug!(session = %id, node = %node.url, "watcher sent to the walk's node");
            w.close(close::MOVED, MOVED_REASON).await;
            return;
        }
        Err(Unwatchable::Gone(_)) => {
            // Not under way: it ended (or was uploaded); its trajectory is the record.
            if w.send(Message::Text(ended.into())).await {
                w.close(NORMAL, ENDED).await;
            }
            return;
        }
    };
    // The history and the subscription at once: no position falls between them.
    let track = live.lock().await.track.clone();
    drop(live);
    let (history, mut rx, last) = track.subscribe(f64::NEG_INFINITY);
    // Until the walk is gone from this node (then `rx` says how it ended).
    let mut moved = Some(track.moves());
    drop(track);
    for p in history {
        let text = ServerMsg::Position(p).text();
        if !w.send(Message::Text(text.into())).await {
            return;
        }
    }
    // The walk ended (or was cancelled) between `open` and the subscription.
    if let Some(note) = last {
        if w.send(Message::Text(Utf8Bytes::from(&*note.text))).await {
            w.close(NORMAL, note.last.unwrap_or(ENDED)).await;
        }
        return;
    }
    // A standing walk sends nothing: pings keep the connection open through proxies, and a
    // watcher that answers nothing (no pong) for IDLE is closed.
    let mut ping = tokio::time::interval(PING);
    ping.tick().await;
    let mut heard = Instant::now();
    let revoked = state.revocations.revoked(owner);
    tokio::pin!(revoked);
    loop {
        tokio::select! {
            () = &mut revoked => {
                w.close(close::REVOKED, REVOKED_REASON).await;
                return;
            }
            m = async {
                match moved.as_mut() {
                    Some(m) => m.wait_for(|m| *m).await.map(|_| ()).is_ok(),
                    None => std::future::pending().await,
                }
            } => {
                if m {
                    w.close(close::MOVED, MOVED_REASON).await;
                    return;
                }
                moved = None;
            }
            msg = rx.recv() => match msg {
                Ok(note) => {
                    if !w.send(Message::Text(Utf8Bytes::from(&*note.text))).await {
                        return;
                    }
                    if let Some(reason) = note.last {
                        // `ended` or `cancelled`: nothing more will come.
                        w.close(NORMAL, reason).await;
                        return;
                    }
                }
                Err(RecvError::Lagged(n)) => {
                    w.close(close::TOO_SLOW, &format!("fell {n} messages behind the walk")).await;
                    return;
                }
                Err(RecvError::Closed) => {
                    // The walk failed (or its server is stopping): nothing more will come.
                    w.close(NORMAL, "the walk is over").await;
                    return;
                }
            },
            msg = w.socket.recv() => match msg {
                None => return,
                Some(Err(e)) => {
                    closing::read_failed(&mut w.socket, e).await;
                    return;
                }
                Some(Ok(Message::Close(_))) => {
                    closing::answer(&mut w.socket).await;
                    return;
                }
                _ => heard = Instant::now(),
            },
            _ = ping.tick() => {
                if heard.elapsed() > IDLE {
                    w.close(close::IDLE, &format!("nothing heard for {} s", IDLE.as_secs())).await;
                    return;
                }
                if !w.send(Message::Ping(Default::default())).await {
                    return;
                }
            }
        }
    }
}

/// A send that the watcher's socket has not taken in this long means the watcher stopped
/// reading: it is dropped, and its task with it. (One that reads, but too slowly, falls
/// behind the walk's buffer first and is closed with `TOO_SLOW`.)
const SEND_DEADLINE: Duration = Duration::from_secs(10);

struct Watcher {
    socket: WebSocket,
}

impl Watcher {
    /// Send `msg`; false if the watcher is gone or took none of it for `SEND_DEADLINE`.
    async fn send(&mut self, msg: Message) -> bool {
        matches!(
            tokio::time::timeout(SEND_DEADLINE, self.socket.send(msg)).await,
            Ok(Ok(()))
        )
    }

    /// Close with `code`, waiting for the watcher's answer as long as a send may take.
    async fn close(&mut self, code: u16, reason: &str) {
        let _ = tokio::time::timeout(
            SEND_DEADLINE,
            closing::close(&mut self.socket, code, reason),
        )
        .await;
    }
}
