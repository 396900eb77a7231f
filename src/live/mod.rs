//! Live walks over WebSocket. A device streams its samples on `GET /v1/live`; the server
//! stores each batch, runs it through the same streaming pipeline as an upload (the forward
//! filter: no smoothing, which would wait for each stance to end) and sends positions back to
//! the device and to everyone watching on `GET /v1/sessions/{id}/live`. When the walk ends its
//! batches become the session's upload and its job is queued, so it gets the same metrics,
//! trajectory and GeoJSON as an uploaded walk.
//!
//! The protocol (`pednav.v1`, JSON text messages) is in the README and `openapi.yaml`;
//! [`protocol`] holds its messages and close codes.
//!
//! Across nodes on one database, a walk is held by one node at a time, with a lease in the
//! database (the node's id and URL, heartbeated): its batches are stored only under the
//! lease's current epoch, a resume on another node takes the walk over there (rebuilt from
//! its stored batches) and the node before lets it go, and a watch ticket asked of any node
//! points at the holder's URL. This layer uses the HTTP layer's extractors and errors and
//! gives it its routes; the HTTP layer knows it only as [`api::LiveWalks`].

pub mod closing;
pub mod device;
pub mod protocol;
pub mod session;
pub mod watch;
pub mod writer;

use crate::api::{self, Route};
use crate::store::{Fut, Node};
use session::Live;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, Weak};
use std::time::Duration;

/// How long a walk whose device has gone waits for a resume, by default: ten minutes, for a
/// phone that lost its signal in a lift or a tunnel.
pub const ABANDON: Duration = Duration::from_secs(600);

/// How long a node's lease of a live walk lasts without a heartbeat, by default (`serve
/// --live-lease-s`). A resume on another node takes the walk over at once whatever the lease
/// says (the device knows where it is connected); the lease says which node watchers are
/// sent to, and after how long another node may adopt a walk whose node died.
pub const LEASE: Duration = Duration::from_secs(15);
/// Heartbeats per lease: a node renews its walks' leases this many times within one, so one
/// renewal lost to a slow database does not lose the walk.
const HEARTBEATS_PER_LEASE: u32 = 3;

/// How long a watch ticket is good for.
pub const TICKET_LIFETIME: Duration = Duration::from_secs(60);
/// Unused tickets kept at most per owner (they expire; beyond this the owner's oldest go).
/// Per owner, so that no owner can evict another's; owners are keys, made by the operator,
/// so the whole store stays bounded.
pub const MAX_TICKETS_PER_OWNER: usize = 100;

/// The holder number a walk's connection sees when the walk has moved to another node.
pub(crate) const MOVED_AWAY: u64 = u64::MAX;

/// The live routes, for the API's router (their handlers take the [`Hub`] as an extension,
/// which the server adds).
pub fn routes() -> Vec<Route> {
    vec![
        api::get("/v1/live", device::connect),
        api::get("/v1/sessions/{id}/live", watch::connect),
        api::post("/v1/sessions/{id}/live/ticket", watch::ticket),
    ]
}

/// A walk this node holds: its lease's epoch and the walk.
#[derive(Debug, Clone)]
struct Held {
    epoch: i64,
    live: Arc<tokio::sync::Mutex<Live>>,
}

/// The live walks this node holds, and the writer their batches go through.
#[derive(Debug)]
pub struct Hub {
    live: Mutex<HashMap<String, Held>>,
    /// One takeover at a time per walk on this node (a watcher and its device may ask for a
    /// walk together after a restart): the second waits and takes the first one's walk,
    /// rather than taking it over again under a later epoch and leaving the first one's
    /// watchers on a walk that is no longer fed.
    opening: Mutex<HashMap<String, Arc<tokio::sync::Mutex<()>>>>,
    pub writer: writer::Writer,
    /// What each walk's runner is started with.
    pub ctx: session::Ctx,
    /// How long a walk whose device has gone waits for a resume before it is ended.
    pub abandon_after: Duration,
    /// This node, as its walks' leases name it.
    pub node: Node,
    /// How long a lease of this node's lasts without a heartbeat.
    pub lease: Duration,
    /// Itself, for the heartbeat task (which ends when the hub is gone).
    me: Weak<Hub>,
    /// The heartbeat task has been started (at the first walk this node holds).
    beating: std::sync::Once,
}

impl Hub {
    pub fn new(
        writer: writer::Writer,
        store: crate::store::Store,
        abandon_after: Duration,
        node: Node,
        lease: Duration,
    ) -> Arc<Self> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Arc::new_cyclic(|me| Self {
            live: Mutex::default(),
            opening: Mutex::default(),
            writer,
            ctx: session::Ctx {
                store,
                compute: Arc::new(tokio::sync::Semaphore::new(cores)),
            },
            abandon_after,
            node,
            lease,
            me: me.clone(),
            beating: std::sync::Once::new(),
        })
    }

    pub fn get(&self, id: &str) -> Option<Arc<tokio::sync::Mutex<Live>>> {
        self.lock_live().get(id).map(|h| h.live.clone())
    }

    /// The walk under `id` and its lease's epoch.
    fn held(&self, id: &str) -> Option<Held> {
        self.lock_live().get(id).cloned()
    }

    /// Keep `live`, built under lease epoch `epoch`, under `id`, unless one of a later (or
    /// the same) epoch is there already: that one is returned. (Two connections may take a
    /// walk over at once; the later epoch is the one the store takes batches of.) A walk
    /// kept here has its lease renewed until it goes.
    pub fn insert(
        &self,
        id: &str,
        epoch: i64,
        live: Arc<tokio::sync::Mutex<Live>>,
    ) -> Arc<tokio::sync::Mutex<Live>> {
        let mut map = self.lock_live();
        if let Some(h) = map.get(id)
            && h.epoch >= epoch
        {
            return h.live.clone();
        }
        map.insert(
            id.to_string(),
            Held {
                epoch,
                live: live.clone(),
            },
        );
        drop(map);
        self.beating
            .call_once(|| drop(tokio::spawn(heartbeat(self.me.clone()))));
        live
    }

    /// The lock that takeovers of walk `id` on this node take turns at.
    pub(crate) fn opening(&self, id: &str) -> Arc<tokio::sync::Mutex<()>> {
        self.opening
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .entry(id.to_string())
            .or_default()
            .clone()
    }

    /// A takeover of walk `id` is over: its lock goes (those waiting hold it still).
    pub(crate) fn opened(&self, id: &str) {
        self.opening
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(id);
    }

    pub fn remove(&self, id: &str) {
        self.lock_live().remove(id);
    }

    /// The walk `id` of lease epoch `epoch` is no longer this node's (another node took it
    /// over): it takes nothing more here, its connection here closes (the device is on the
    /// other node now) and its watchers here are told to follow it there.
    pub async fn lost(&self, id: &str, epoch: i64) {
        let held = {
            let mut map = self.lock_live();
            match map.get(id) {
                Some(h) if h.epoch == epoch => map.remove(id),
                _ => None,
            }
        };
        let Some(held) = held else { return };
        let mut l = held.live.lock().await;
        l.ended = true;
        l.holder.send_replace(MOVED_AWAY);
        l.track.moved();
        tracing::info!(session = %id, epoch, "live walk taken over by another node");
    }

    /// Stop live walk `l` for good: nothing more is taken, and its device and watchers hear
    /// `cancelled` with `reason` and close.
    pub fn stop(&self, l: &mut Live, reason: &str) {
        l.ended = true;
        l.track.cancelled(&l.id, reason);
        self.remove(&l.id);
    }

    /// Delete `owner`'s session `id` (`DELETE /v1/sessions/{id}`). A live walk under way is
    /// held while its rows go, so no batch is stored after them, and then stopped: its
    /// sockets close. (A walk another node holds loses its lease with its rows: that node's
    /// next batch or heartbeat finds it gone.)
    pub async fn delete(&self, owner: i64, id: &str) -> crate::store::Result<()> {
        let live = self.get(id);
        let mut held = match &live {
            Some(l) => Some(l.lock().await),
            None => None,
        };
        if held.as_ref().is_some_and(|l| l.owner != owner) {
            held = None;
        }
        self.ctx.store.delete_session(owner, id).await?;
        if let Some(l) = held.as_deref_mut() {
            self.stop(l, "its session was deleted");
        }
        Ok(())
    }

    /// The server is stopping: let every walk this node holds go at once (its lease made to
    /// run out now), so that a watcher sent to another node is taken there without waiting
    /// for the lease; their devices resume wherever they reconnect, as after any drop.
    pub async fn release_all(&self) {
        let held: Vec<(String, i64)> = self
            .lock_live()
            .drain()
            .map(|(id, h)| (id, h.epoch))
            .collect();
        if held.is_empty() {
            return;
        }
        if let Err(e) = self.ctx.store.renew_lives(&held, Duration::ZERO).await {
            tracing::warn!(walks = held.len(), "releasing live walks' leases: {e}");
        }
    }

    fn lock_live(&self) -> std::sync::MutexGuard<'_, HashMap<String, Held>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl api::LiveWalks for Hub {
    fn delete<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, ()> {
        Box::pin(Hub::delete(self, owner, id))
    }
}

/// Renew the leases of every walk this node holds, all in one statement, `HEARTBEATS_PER_LEASE`
/// times per lease, until the hub is gone; a walk whose lease the store says another node has
/// taken over (its epoch is not the one held here) is let go here ([`Hub::lost`]). One
/// statement per beat for the whole node, not one per walk: at 200 walks, one write every 5 s
/// rather than 40 synced writes a second queued with the batches.
async fn heartbeat(hub: Weak<Hub>) {
    let every = match hub.upgrade() {
        Some(h) => h.lease / HEARTBEATS_PER_LEASE,
        None => return,
    };
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    loop {
        tick.tick().await;
        let Some(hub) = hub.upgrade() else { return };
        let held: Vec<(String, i64)> = hub
            .lock_live()
            .iter()
            .map(|(id, h)| (id.clone(), h.epoch))
            .collect();
        if held.is_empty() {
            continue;
        }
        match hub.ctx.store.renew_lives(&held, hub.lease).await {
            Ok(renewed) => {
                for ((id, epoch), kept) in held.iter().zip(renewed) {
                    if !kept {
                        hub.lost(id, *epoch).await;
                    }
                }
            }
            // Tried again at the next beat; if the database stays away the leases run out,
            // and the fence keeps this node from storing what another has taken.
            Err(e) => tracing::warn!(walks = held.len(), "renewing live walks' leases: {e}"),
        }
    }
}
