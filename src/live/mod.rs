//! Live walks over WebSocket. A device streams its samples on `GET /v1/live`; the server
//! stores each batch, runs it through the same streaming pipeline as an upload (the forward
//! filter: no smoothing, which would wait for each stance to end) and sends positions back to
//! the device and to everyone watching on `GET /v1/sessions/{id}/live`. When the walk ends its
//! batches become the session's upload and its job is queued, so it gets the same metrics,
//! trajectory and GeoJSON as an uploaded walk.
//!
//! The protocol (`pednav.v1`, JSON text messages) is in the README and `openapi.yaml`;
//! [`protocol`] holds its messages and close codes.

pub mod closing;
pub mod device;
pub mod protocol;
pub mod session;
pub mod watch;
pub mod writer;

use crate::store::{hex, random_bytes};
use session::Live;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long a walk whose device has gone waits for a resume, by default: ten minutes, for a
/// phone that lost its signal in a lift or a tunnel.
pub const ABANDON: Duration = Duration::from_secs(600);

/// How long a watch ticket is good for.
pub const TICKET_LIFETIME: Duration = Duration::from_secs(60);
/// Unused tickets kept at most per owner (they expire; beyond this the owner's oldest go).
/// Per owner, so that no owner can evict another's; owners are keys, made by the operator,
/// so the whole store stays bounded.
pub const MAX_TICKETS_PER_OWNER: usize = 100;

/// A one-use ticket to watch a session from a browser, which cannot set headers.
#[derive(Debug, Clone)]
struct Ticket {
    owner: i64,
    session: String,
    expires: Instant,
}

/// The live sessions of this server, the watch tickets, and the writer their batches go
/// through.
#[derive(Debug)]
pub struct Hub {
    live: Mutex<HashMap<String, Arc<tokio::sync::Mutex<Live>>>>,
    tickets: Mutex<HashMap<String, Ticket>>,
    pub writer: writer::Writer,
    /// What each walk's runner is started with.
    pub ctx: session::Ctx,
    /// How long a walk whose device has gone waits for a resume before it is ended.
    pub abandon_after: Duration,
}

impl Hub {
    pub fn new(
        writer: writer::Writer,
        store: crate::store::Store,
        abandon_after: Duration,
    ) -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Self {
            live: Mutex::default(),
            tickets: Mutex::default(),
            writer,
            ctx: session::Ctx {
                store,
                compute: Arc::new(tokio::sync::Semaphore::new(cores)),
            },
            abandon_after,
        }
    }

    pub fn get(&self, id: &str) -> Option<Arc<tokio::sync::Mutex<Live>>> {
        self.lock_live().get(id).cloned()
    }

    /// Keep `live` under `id`, unless one is there already: that one is returned.
    pub fn insert(
        &self,
        id: &str,
        live: Arc<tokio::sync::Mutex<Live>>,
    ) -> Arc<tokio::sync::Mutex<Live>> {
        self.lock_live()
            .entry(id.to_string())
            .or_insert(live)
            .clone()
    }

    pub fn remove(&self, id: &str) {
        self.lock_live().remove(id);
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
    /// sockets close.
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

    fn lock_live(
        &self,
    ) -> std::sync::MutexGuard<'_, HashMap<String, Arc<tokio::sync::Mutex<Live>>>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A new ticket for `owner` to watch `session`.
    pub fn ticket(&self, owner: i64, session: &str) -> crate::store::Result<String> {
        let ticket = hex(&random_bytes::<24>()?);
        let now = Instant::now();
        let mut t = self.tickets.lock().unwrap_or_else(|p| p.into_inner());
        t.retain(|_, v| v.expires > now);
        let theirs = t.values().filter(|v| v.owner == owner).count();
        if theirs >= MAX_TICKETS_PER_OWNER
            && let Some(oldest) = t
                .iter()
                .filter(|(_, v)| v.owner == owner)
                .min_by_key(|(_, v)| v.expires)
                .map(|(k, _)| k.clone())
        {
            t.remove(&oldest);
        }
        t.insert(
            ticket.clone(),
            Ticket {
                owner,
                session: session.to_string(),
                expires: now + TICKET_LIFETIME,
            },
        );
        Ok(ticket)
    }

    /// The owner a ticket was made for, if it is for `session` and still good; it is used up.
    pub fn redeem(&self, ticket: &str, session: &str) -> Option<i64> {
        let mut t = self.tickets.lock().unwrap_or_else(|p| p.into_inner());
        let found = t.remove(ticket)?;
        (found.session == session && found.expires > Instant::now()).then_some(found.owner)
    }
}
