//! `GET /v1/live`: a device's stream. One connection feeds at most one walk at a time; after
//! a dropped connection a new one resumes the walk where the store says it stopped.

use super::closing::{self, NORMAL, truncate};
use super::protocol::{
    Batch, ClientMsg, MAX_MESSAGE, Position, READ_BUFFER, SUBPROTOCOL, ServerMsg, binary_batch,
    close,
};
use super::session::{CANCELLED, ENDED, Live, Note, Refused, Taken};
use super::{Hub, MOVED_AWAY};
use crate::api::AppState;
use crate::api::auth::Owner;
use crate::api::error::{ApiError, ApiResult};
use crate::api::upload;
use crate::settings::{LAYOUT, Source};
use crate::store::{NewLive, Node, StoreError};
use axum::Extension;
use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::Response;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::broadcast::{self, error::RecvError, error::TryRecvError};
use tokio::sync::{Mutex, watch};

/// A ping this often, to devices and watchers; a peer silent (not even a pong) for `IDLE` is
/// closed.
pub(super) const PING: Duration = Duration::from_secs(15);
pub(super) const IDLE: Duration = Duration::from_secs(45);
/// The reason sent with `close::REVOKED`.
pub(super) const REVOKED_REASON: &str = "the API key of this connection was revoked";
/// Bad messages in a row before the connection is closed.
const MAX_ERRORS: u32 = 50;
/// The reason a device's connection closes with (`TAKEN_OVER`) when its walk was resumed on
/// another node.
const MOVED_REASON: &str = "this walk was resumed on another node";

/// The upgrade, or a problem+json answer a client can act on: 400 without the subprotocol
/// offered, 426 for a request that is not a WebSocket handshake.
pub fn upgrade(
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
    headers: &HeaderMap,
) -> ApiResult<WebSocketUpgrade> {
    let offered = headers
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        return Err(ApiError::bad_request(format!(
            "offer the WebSocket subprotocol {SUBPROTOCOL} (Sec-WebSocket-Protocol)"
        )));
    }
    let ws = ws.map_err(|e| {
        ApiError::new(
            StatusCode::UPGRADE_REQUIRED,
            format!(
                "this is a WebSocket endpoint (subprotocol {SUBPROTOCOL}): {}",
                e.body_text()
            ),
        )
    })?;
    Ok(ws
        .protocols([SUBPROTOCOL])
        .max_message_size(MAX_MESSAGE)
        .max_frame_size(MAX_MESSAGE)
        .read_buffer_size(READ_BUFFER))
}

/// `GET /v1/live`.
pub async fn connect(
    State(state): State<AppState>,
    Extension(hub): Extension<Arc<Hub>>,
    Owner(owner): Owner,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> ApiResult<Response> {
    let ws = upgrade(ws, &headers)?;
    let slot = state.sockets.claim(owner)?;
    Ok(ws.on_upgrade(move |socket| async move {
        let _slot = slot;
        Device {
            state,
            hub,
            owner,
            socket,
            walk: None,
            errors: 0,
        }
        .run()
        .await
    }))
}

struct Device {
    state: AppState,
    hub: Arc<Hub>,
    owner: i64,
    socket: WebSocket,
    /// The walk this connection feeds.
    walk: Option<Walk>,
    errors: u32,
}

struct Walk {
    live: Arc<Mutex<Live>>,
    /// The holder number this connection was given.
    mine: u64,
    rx: watch::Receiver<u64>,
    /// The walk's positions as the runner makes them, and its last message.
    positions: broadcast::Receiver<Note>,
    /// Changes when the filter gives up.
    failures: watch::Receiver<Option<String>>,
}

/// What the walk this connection feeds did.
enum WalkEvent {
    TakenOver,
    /// Resumed on another node.
    Moved,
    Position(Note),
    Lagged(u64),
    Failed(String),
}

impl Walk {
    async fn new(live: Arc<Mutex<Live>>, mine: u64, after: f64) -> (Self, Vec<Position>) {
        let (rx, failures, track) = {
            let l = live.lock().await;
            let mut rx = l.holder.subscribe();
            rx.mark_unchanged();
            (rx, l.track.failures(), l.track.clone())
        };
        // The walk's last message, if sent, was this walk's own `end` or `cancel` (or a
        // deletion): its device hears it from the connection that sent it or was closed.
        let (history, positions, _last) = track.subscribe(after);
        let walk = Self {
            live,
            mine,
            rx,
            positions,
            failures,
        };
        (walk, history)
    }

    async fn next(&mut self) -> WalkEvent {
        loop {
            tokio::select! {
                changed = self.rx.changed() => {
                    if changed.is_err() {
                        std::future::pending::<()>().await;
                    }
                    let now = *self.rx.borrow_and_update();
                    if now == MOVED_AWAY {
                        return WalkEvent::Moved;
                    }
                    if now != self.mine {
                        return WalkEvent::TakenOver;
                    }
                }
                p = self.positions.recv() => match p {
                    Ok(note) => return WalkEvent::Position(note),
                    Err(RecvError::Lagged(n)) => return WalkEvent::Lagged(n),
                    Err(RecvError::Closed) => std::future::pending::<()>().await,
                },
                f = self.failures.changed() => {
                    if f.is_err() {
                        std::future::pending::<()>().await;
                    }
                    if let Some(reason) = self.failures.borrow_and_update().clone() {
                        return WalkEvent::Failed(reason);
                    }
                }
            }
        }
    }
}

/// Why a walk cancelled by its device failed.
const CANCELLED_BY_DEVICE: &str = "cancelled by its device";

/// What the loop does after a message.
enum Next {
    Go,
    Close(u16, String),
}

impl Device {
    async fn run(mut self) {
        let mut ping = tokio::time::interval(PING);
        ping.tick().await;
        let mut heard = Instant::now();
        let revoked = self.state.revocations.revoked(self.owner);
        tokio::pin!(revoked);
        loop {
            // The walk's news: positions to pass on, a resume elsewhere (this connection then
            // closes), or the filter giving up.
            let walk_event = async {
                match &mut self.walk {
                    Some(w) => w.next().await,
                    None => std::future::pending().await,
                }
            };
            let next = tokio::select! {
                msg = self.socket.recv() => {
                    heard = Instant::now();
                    match msg {
                        None => break,
                        Some(Err(e)) => {
                            closing::read_failed(&mut self.socket, e).await;
                            break;
                        }
                        Some(Ok(Message::Close(_))) => {
                            closing::answer(&mut self.socket).await;
                            break;
                        }
                        Some(Ok(Message::Text(t))) => {
                            let next = self.text(t.as_str()).await;
                            // Silence is counted from when this connection can read again:
                            // while a batch waits for its commit (or its walk's filter), what
                            // the device sent waits unread, and at 1,000 devices on a loaded
                            // machine that wait closed ~100 sending devices as idle (4010).
                            heard = Instant::now();
                            next
                        }
                        Some(Ok(Message::Binary(b))) => {
                            let next = self.binary(&b).await;
                            heard = Instant::now();
                            next
                        }
                        Some(Ok(_)) => Next::Go,
                    }
                }
                event = walk_event => match event {
                    WalkEvent::TakenOver => Next::Close(
                        close::TAKEN_OVER,
                        "another connection resumed this walk".into(),
                    ),
                    WalkEvent::Moved => {
                        self.walk = None;
                        Next::Close(close::TAKEN_OVER, MOVED_REASON.into())
                    }
                    WalkEvent::Position(note) => {
                        if self.socket.send(Message::Text(Utf8Bytes::from(&*note.text))).await.is_err() {
                            break;
                        }
                        match note.last {
                            // Stopped from elsewhere (its session deleted): nothing to resume.
                            Some(reason) => {
                                self.walk = None;
                                Next::Close(NORMAL, reason.into())
                            }
                            None => Next::Go,
                        }
                    }
                    WalkEvent::Lagged(n) => Next::Close(
                        close::TOO_SLOW,
                        format!("fell {n} messages behind the walk"),
                    ),
                    WalkEvent::Failed(reason) => self.fatal(reason).await,
                },
                () = &mut revoked => Next::Close(close::REVOKED, REVOKED_REASON.into()),
                _ = ping.tick() => {
                    if heard.elapsed() > IDLE {
                        Next::Close(close::IDLE, format!("nothing heard for {} s", IDLE.as_secs()))
                    } else if self.socket.send(Message::Ping(Default::default())).await.is_err() {
                        break;
                    } else {
                        Next::Go
                    }
                }
            };
            if let Next::Close(code, reason) = next {
                closing::close(&mut self.socket, code, &reason).await;
                break;
            }
        }
        // Gone without `end`: the walk waits for a resume, and is ended if none comes.
        if let Some(w) = self.walk.take() {
            let wait = self.hub.abandon_after;
            tokio::spawn(abandon(
                self.state.clone(),
                self.hub.clone(),
                w.live,
                Some(w.mine),
                wait,
            ));
        }
    }

    async fn send(&mut self, msg: ServerMsg<'_>) -> bool {
        self.socket
            .send(Message::Text(msg.text().into()))
            .await
            .is_ok()
    }

    async fn error(&mut self, detail: &str) -> Next {
        self.errors += 1;
        let _ = self.send(ServerMsg::Error { detail }).await;
        if self.errors >= MAX_ERRORS {
            Next::Close(
                close::TOO_MANY_ERRORS,
                format!("{MAX_ERRORS} bad messages in a row"),
            )
        } else {
            Next::Go
        }
    }

    async fn text(&mut self, text: &str) -> Next {
        let read = Instant::now();
        let msg = match ClientMsg::parse(text) {
            Ok(m) => m,
            Err(e) => {
                return self
                    .error(&format!(
                        "message not understood: {e}; each is a JSON object with a type: start, \
                         samples, end, cancel or resume"
                    ))
                    .await;
            }
        };
        let next = match msg {
            ClientMsg::Start { settings } => self.start(settings).await,
            ClientMsg::Samples { seq, samples } => self.samples(seq, samples, read).await,
            ClientMsg::End {} => self.end().await,
            ClientMsg::Cancel {} => self.cancel().await,
            ClientMsg::Resume {
                session_id,
                after_t,
            } => self.resume(session_id, after_t).await,
        };
        match next {
            Ok(n) => {
                self.errors = 0;
                n
            }
            Err(detail) => self.error(&detail).await,
        }
    }

    /// A batch as a binary frame (`protocol::binary_batch`).
    async fn binary(&mut self, frame: &[u8]) -> Next {
        let read = Instant::now();
        let next = match binary_batch(frame) {
            Ok((seq, batch)) => self.samples(seq, batch, read).await,
            Err(e) => Err(e),
        };
        match next {
            Ok(n) => {
                self.errors = 0;
                n
            }
            Err(detail) => self.error(&detail).await,
        }
    }

    async fn start(
        &mut self,
        settings: serde_json::Map<String, serde_json::Value>,
    ) -> Result<Next, String> {
        if self.walk.is_some() {
            return Err("a walk is under way on this connection: end it first".into());
        }
        if let Some(k) = LAYOUT.iter().find(|k| settings.contains_key(**k)) {
            return Err(format!(
                "start setting {k}: live samples are always [t, ax, ay, az, gx, gy, gz] rows; declare their units with accel_unit, gyro_unit and time_unit"
            ));
        }
        let mut parsed = upload::parse_settings(Source::Live, settings).map_err(|e| e.detail)?;
        if parsed.settings.fit_heading {
            return Err(upload::no_reference(
                "start setting fit_heading",
                "a live walk has none (upload the walk with one to fit its heading)",
            )
            .detail);
        }
        parsed.settings.ingest.format = ingest::Format::Csv;
        let store = &self.state.store;
        let created = store
            .create_live(NewLive {
                owner_key_id: self.owner,
                name: parsed.labels.name.clone(),
                device: parsed.labels.device.clone(),
                settings: serde_json::to_string(&parsed.settings).map_err(|e| e.to_string())?,
                params: serde_json::to_string(&parsed.given).map_err(|e| e.to_string())?,
                latitude_deg: parsed.settings.latitude_deg,
                longitude_deg: parsed.settings.longitude_deg,
                height_m: parsed.settings.height_m,
                holder: self.hub.node.clone(),
                lease: self.hub.lease,
            })
            .await;
        let row = match created {
            Ok(row) => row,
            Err(e) => return Ok(self.storage_fault("the start", e).await),
        };
        // A new walk's lease is epoch 1 (`create_live`).
        let live = Live::new(&row, self.owner, 1, &self.hub.ctx)?;
        live.holder.send_replace(1);
        let live = Arc::new(Mutex::new(live));
        self.hub.insert(&row.id, 1, live.clone());
        self.walk = Some(Walk::new(live, 1, f64::INFINITY).await.0);
        self.send(ServerMsg::Started {
            session_id: &row.id,
        })
        .await;
        Ok(Next::Go)
    }

    async fn samples(&mut self, seq: i64, batch: Batch, read: Instant) -> Result<Next, String> {
        let Some(w) = &self.walk else {
            return Err("samples before start: send start (or resume) first".into());
        };
        let (live, mine) = (w.live.clone(), w.mine);
        let mut l = live.lock().await;
        if *l.holder.borrow() != mine {
            return Ok(Next::Close(
                close::TAKEN_OVER,
                "another connection resumed this walk".into(),
            ));
        }
        let taken = l.take(seq, &batch, &self.hub.writer).await;
        let epoch = l.epoch;
        drop(l);
        match taken {
            // The ack says only that the batch is stored: its positions follow as the
            // walk's runner makes them.
            Ok(Taken::New { dropped }) => {
                self.ack(seq, dropped, read).await;
                Ok(Next::Go)
            }
            Ok(Taken::Repeat) => {
                self.ack(seq, 0, read).await;
                Ok(Next::Go)
            }
            Err(Refused::Bad(detail)) => Err(format!("batch {seq}: {detail}")),
            Err(Refused::Store(e)) => Ok(self.storage_fault(&format!("batch {seq}"), e).await),
            Err(Refused::Fatal(reason)) => Ok(self.fatal(reason).await),
            Err(Refused::Lost) => {
                // Another node took the walk over (its device resumed there): let it go.
                self.walk = None;
                self.hub.lost(&live_id(&live).await, epoch).await;
                Ok(Next::Close(close::TAKEN_OVER, MOVED_REASON.into()))
            }
        }
    }

    /// `what` could not be stored: the server's fault, not the device's, so it is not
    /// counted as a bad message. Say so and close with `STORAGE_FAULT`; the walk waits for a
    /// resume as after a dropped connection (what was acknowledged is kept).
    async fn storage_fault(&mut self, what: &str, e: StoreError) -> Next {
        let detail = match &e {
            StoreError::Full(_) => format!(
                "the server's storage is full: {what} was not stored; resume the walk once \
                 its operator has made room"
            ),
            _ => format!(
                "the server failed to store {what} (a storage fault, not the device's); resume \
                 the walk later"
            ),
        };
        tracing::error!("live: storing {what}: {e}");
        self.send(ServerMsg::Error { detail: &detail }).await;
        Next::Close(close::STORAGE_FAULT, truncate(&detail))
    }

    /// The filter gave up (the runner has failed the session): say why and close.
    async fn fatal(&mut self, reason: String) -> Next {
        if let Some(w) = self.walk.take() {
            let id = w.live.lock().await.id.clone();
            self.hub.remove(&id);
        }
        let detail = format!("the walk cannot go on: {reason}");
        self.send(ServerMsg::Error { detail: &detail }).await;
        Next::Close(close::WALK_FAILED, truncate(&detail))
    }

    /// Acknowledge batch `seq`, read at `read`, of which `dropped` exact repeats were left out.
    async fn ack(&mut self, seq: i64, dropped: usize, read: Instant) {
        self.send(ServerMsg::Ack { seq, dropped }).await;
        self.state.telemetry.live_ack(read.elapsed());
    }

    async fn end(&mut self) -> Result<Next, String> {
        let Some(live) = self.walk.as_ref().map(|w| w.live.clone()) else {
            return Err("end before start: there is no walk on this connection".into());
        };
        let mut l = live.lock().await;
        if l.last_seq == 0 {
            // Nothing to process: ending it is cancelling it.
            drop(l);
            return self.cancel().await;
        }
        match l.flush().await {
            Ok(()) => {}
            Err(Refused::Fatal(reason)) => {
                drop(l);
                return Ok(self.fatal(reason).await);
            }
            Err(Refused::Bad(e)) => return Err(e),
            Err(Refused::Store(e)) => return Ok(self.storage_fault("the end", e).await),
            Err(Refused::Lost) => {
                drop(l);
                self.walk = None;
                return Ok(Next::Close(close::TAKEN_OVER, MOVED_REASON.into()));
            }
        }
        // Every position is on the track now: pass on what this connection has not yet, so
        // that `ended` comes after the last of them.
        let mut pending = Vec::new();
        if let Some(w) = self.walk.as_mut() {
            loop {
                match w.positions.try_recv() {
                    Ok(note) => pending.push(note.text),
                    Err(TryRecvError::Lagged(_)) => continue,
                    Err(_) => break,
                }
            }
        }
        for text in pending {
            if self
                .socket
                .send(Message::Text(Utf8Bytes::from(&*text)))
                .await
                .is_err()
            {
                break;
            }
        }
        let id = finish(&self.state, &self.hub, &mut l)
            .await
            .map_err(internal)?;
        drop(l);
        self.walk = None;
        self.send(ServerMsg::Ended { session_id: &id }).await;
        Ok(Next::Close(NORMAL, ENDED.into()))
    }

    /// Drop the walk: its session fails, saying so, and nothing is processed.
    async fn cancel(&mut self) -> Result<Next, String> {
        let Some(live) = self.walk.as_ref().map(|w| w.live.clone()) else {
            return Err("cancel before start: there is no walk on this connection".into());
        };
        let mut l = live.lock().await;
        if let Some(reason) = l.track.failed() {
            drop(l);
            return Ok(self.fatal(reason).await);
        }
        self.state
            .store
            .fail_live(&l.id, l.epoch, CANCELLED_BY_DEVICE)
            .await
            .map_err(internal)?;
        // The device hears it here, not from the track.
        self.walk = None;
        self.hub.stop(&mut l, CANCELLED_BY_DEVICE);
        let id = l.id.clone();
        drop(l);
        self.send(ServerMsg::Cancelled {
            session_id: &id,
            reason: CANCELLED_BY_DEVICE,
        })
        .await;
        Ok(Next::Close(NORMAL, CANCELLED.into()))
    }

    async fn resume(&mut self, id: String, after_t: Option<f64>) -> Result<Next, String> {
        if self.walk.is_some() {
            return Err("a walk is under way on this connection: end it first".into());
        }
        let live = take_up(&self.state, &self.hub, self.owner, &id).await?;
        let (holder_no, last_seq) = {
            let l = live.lock().await;
            if let Some(reason) = l.track.failed() {
                return Err(format!("the walk cannot go on: {reason}"));
            }
            if l.ended {
                return Err(no_walk(&id));
            }
            let holder_no = *l.holder.borrow() + 1;
            // The connection that had the walk sees this and closes.
            l.holder.send_replace(holder_no);
            (holder_no, l.last_seq)
        };
        let (walk, history) = Walk::new(live, holder_no, after_t.unwrap_or(f64::INFINITY)).await;
        self.walk = Some(walk);
        self.send(ServerMsg::Resumed {
            session_id: &id,
            last_seq,
        })
        .await;
        for p in history {
            if !self.send(ServerMsg::Position(p)).await {
                break;
            }
        }
        Ok(Next::Go)
    }
}

/// The id of walk `live`.
async fn live_id(live: &Mutex<Live>) -> String {
    live.lock().await.id.clone()
}

/// End `l`, whose batches have all run: its job is queued (its batches are its upload) and
/// the watchers hear `ended`. The session's id.
async fn finish(state: &AppState, hub: &Hub, l: &mut Live) -> Result<String, StoreError> {
    state.store.end_live(&l.id, l.epoch).await?;
    state.queue.notify();
    l.ended = true;
    l.track.ended(&l.id);
    hub.remove(&l.id);
    Ok(l.id.clone())
}

/// A walk whose device has gone (connection `holder`; `None` for one rebuilt without a
/// device, after a restart or for a watcher, which no connection has held): if no resume
/// takes it up within `wait`, it is ended as `end` would, so that what was acknowledged
/// becomes a session. One without a sample fails. (A walk taken over by another node
/// meanwhile is `ended` here: that node sees to it.)
async fn abandon(
    state: AppState,
    hub: Arc<Hub>,
    live: Arc<Mutex<Live>>,
    holder: Option<u64>,
    wait: Duration,
) {
    tokio::time::sleep(wait).await;
    let mut l = live.lock().await;
    let now = *l.holder.borrow();
    if now != holder.unwrap_or(0) || l.ended || l.track.failed().is_some() {
        return;
    }
    let id = l.id.clone();
    let after = hub.abandon_after.as_secs();
    if l.last_seq == 0 {
        let why =
            format!("the device left before sending a sample and did not resume within {after} s");
        if let Err(e) = state.store.fail_live(&id, l.epoch, &why).await {
            tracing::error!(session = %id, "failing an abandoned live walk: {e}");
        }
        l.ended = true;
        hub.remove(&id);
        return;
    }
    if let Err(e) = l.flush().await {
        // The filter gave up: the runner has failed the session already.
        tracing::warn!(session = %id, "abandoned live walk: {e:?}");
        hub.remove(&id);
        return;
    }
    match finish(&state, &hub, &mut l).await {
        Ok(_) => tracing::info!(session = %id, "live walk ended: no resume within {after} s"),
        Err(e) => tracing::error!(session = %id, "ending an abandoned live walk: {e}"),
    }
}

/// After a restart: each walk left under way waits for its device as a dropped one does. On a
/// database several nodes share, a walk under way may be another node's, its device connected
/// there: it is ended here only once no node has held its lease, and its batches have stopped
/// coming, for a whole `abandon_after` (a walk still fed or held is looked at again after
/// another one).
pub async fn abandon_all(state: AppState, hub: Arc<Hub>) {
    let open_walks = match state.store.live_under_way().await {
        Ok(w) => w,
        Err(e) => {
            tracing::error!("listing the live walks under way: {e}");
            return;
        }
    };
    for (owner, id) in open_walks {
        let state = state.clone();
        let hub = hub.clone();
        tokio::spawn(async move {
            let mut seen = match state.store.last_batch(&id).await {
                Ok(n) => n,
                Err(e) => return tracing::warn!(session = %id, "abandoned live walk: {e}"),
            };
            loop {
                tokio::time::sleep(hub.abandon_after).await;
                // Taken up since (a resume rebuilt it): that connection sees to it.
                if hub.get(&id).is_some() {
                    return;
                }
                if let Ok(Some(lease)) = state.store.live_lease(&id).await
                    && lease.live_at(state.store.clock().now_ms())
                {
                    continue;
                }
                match state.store.last_batch(&id).await {
                    Ok(n) if n != seen => seen = n,
                    Ok(_) => break,
                    Err(e) => return tracing::warn!(session = %id, "abandoned live walk: {e}"),
                }
            }
            match take_over(&state, &hub, owner, &id).await {
                Ok(live) => abandon(state, hub, live, None, Duration::ZERO).await,
                Err(e) => tracing::warn!(session = %id, "abandoned live walk: {e}"),
            }
        });
    }
}

/// Why a watcher cannot watch a walk here.
pub enum Unwatchable {
    /// No such walk under way for the key: it ended (or never was live).
    Gone(String),
    /// Another node holds it (its lease is live): watch it there.
    Elsewhere(Node),
}

/// `owner`'s unfinished live walk `id` for a watcher: the one this node holds, or, if no
/// node holds it (its node died, or the server restarted), rebuilt here from the store and
/// held by this node, waiting for its device as an abandoned walk does. A walk another node
/// holds is watched there.
pub async fn open(
    state: &AppState,
    hub: &Arc<Hub>,
    owner: i64,
    id: &str,
) -> Result<Arc<Mutex<Live>>, Unwatchable> {
    if let Some(live) = hub.get(id) {
        if live.lock().await.owner == owner {
            return Ok(live);
        }
        return Err(Unwatchable::Gone(no_walk(id)));
    }
    let now = state.store.clock().now_ms();
    match state.store.live_lease(id).await {
        Ok(Some(lease)) if lease.live_at(now) && lease.node != hub.node => {
            // Not a walk of this owner's: said as for one that is not there.
            return match state.store.open_live(owner, id).await {
                Ok(_) => Err(Unwatchable::Elsewhere(lease.node)),
                Err(StoreError::NotFound) => Err(Unwatchable::Gone(no_walk(id))),
                Err(e) => Err(Unwatchable::Gone(internal(e))),
            };
        }
        Ok(_) => {}
        Err(e) => return Err(Unwatchable::Gone(internal(e))),
    }
    let live = take_over(state, hub, owner, id)
        .await
        .map_err(Unwatchable::Gone)?;
    let wait = hub.abandon_after;
    tokio::spawn(abandon(
        state.clone(),
        hub.clone(),
        live.clone(),
        None,
        wait,
    ));
    Ok(live)
}

/// `owner`'s unfinished live walk `id` for a device resuming it: the one this node holds if
/// its lease is still this node's, else taken over here (whichever node held it: the device
/// is connected here now) and rebuilt from the store.
pub async fn take_up(
    state: &AppState,
    hub: &Arc<Hub>,
    owner: i64,
    id: &str,
) -> Result<Arc<Mutex<Live>>, String> {
    if let Some(held) = hub.held(id) {
        if held.live.lock().await.owner != owner {
            return Err(no_walk(id));
        }
        match state.store.renew_live(id, held.epoch, hub.lease).await {
            Ok(true) => return Ok(held.live),
            Ok(false) => hub.lost(id, held.epoch).await,
            Err(e) => return Err(internal(e)),
        }
    }
    take_over(state, hub, owner, id).await
}

/// Take `owner`'s walk `id` over for this node (a new lease epoch, whoever held it) and
/// rebuild it from its stored batches, read after the takeover: the node before stores none
/// after it, so none is missed or doubled.
async fn take_over(
    state: &AppState,
    hub: &Arc<Hub>,
    owner: i64,
    id: &str,
) -> Result<Arc<Mutex<Live>>, String> {
    let gate = hub.opening(id);
    let _turn = gate.lock().await;
    let result = take_over_now(state, hub, owner, id).await;
    hub.opened(id);
    result
}

/// [`take_over`], its turn come: a takeover just before it on this node is the walk.
async fn take_over_now(
    state: &AppState,
    hub: &Arc<Hub>,
    owner: i64,
    id: &str,
) -> Result<Arc<Mutex<Live>>, String> {
    if let Some(held) = hub.held(id) {
        return if held.live.lock().await.owner == owner {
            Ok(held.live)
        } else {
            Err(no_walk(id))
        };
    }
    let row = match state.store.open_live(owner, id).await {
        Ok(row) => row,
        Err(StoreError::NotFound) => return Err(no_walk(id)),
        Err(e) => return Err(internal(e)),
    };
    let taken = match state.store.take_live(id, &hub.node, hub.lease).await {
        Ok(t) => t,
        Err(StoreError::NotFound) => return Err(no_walk(id)),
        Err(e) => return Err(internal(e)),
    };
    if let Some(before) = taken.before.as_ref().filter(|b| b.node != hub.node) {
        tracing::info!(
            session = %id,
            from = %before.node.url,
            epoch = taken.epoch,
            "live walk taken over from another node"
        );
    }
    let live = Live::rebuild(&row, owner, taken.epoch, &hub.ctx).await?;
    // Two connections may take it over at once: the later epoch's is the one kept.
    Ok(hub.insert(id, taken.epoch, Arc::new(Mutex::new(live))))
}

fn no_walk(id: &str) -> String {
    format!("no live walk {id:?} under way for this API key (it may have ended)")
}

fn internal(e: impl std::fmt::Display) -> String {
    tracing::error!("live: {e}");
    "the server failed to store this; try again".into()
}
