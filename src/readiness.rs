//! `/healthz`'s readiness answer without a write in the request. Whether the database takes a
//! write (`Store::writable`: a commit, synced, and the file's header read anew) and has room
//! for one more upload chunk (`Store::room`: SQLite's page counts and the disk's free space) is probed every
//! [`PROBE_EVERY`] by one task, and `/healthz` answers from the last probe: a commit's sync
//! costs 5–100 ms on a busy disk, which a probe that must answer within 50 ms (issue 14, with
//! 24 large `/raw` reads under way) cannot pay itself. The answer is at most [`STALE_AFTER`]
//! old, or it is 503: a probe that has not come back by then is itself the fault.

use crate::store::Store;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// How often the database is asked to take a write: one tiny commit a second.
pub const PROBE_EVERY: Duration = Duration::from_secs(1);

/// How long a probe may wait for its turn to write before it counts as a failure.
pub const WRITE_WAIT: Duration = Duration::from_millis(500);

/// A result older than this means the probe itself is stuck: not ready.
pub const STALE_AFTER: Duration = Duration::from_secs(3);

/// The last probe: when it finished, and why the database could not be written if it could
/// not (in words for an operator).
#[derive(Debug)]
pub struct Readiness {
    last: Mutex<(Instant, Result<(), String>)>,
}

impl Readiness {
    /// Probe once now, so that the first `/healthz` has an answer.
    pub async fn new(store: &Store) -> Self {
        Self {
            last: Mutex::new(probe(store).await),
        }
    }

    /// Ready, or why not.
    pub fn answer(&self) -> Result<(), String> {
        let (at, result) = &*self.last.lock().unwrap_or_else(|p| p.into_inner());
        let age = at.elapsed();
        if age > STALE_AFTER {
            return Err(format!(
                "the database has not answered a write probe for {:.1} s",
                age.as_secs_f64()
            ));
        }
        result.clone()
    }

    /// Probe every [`PROBE_EVERY`] until `stop` turns true.
    pub async fn watch(self: std::sync::Arc<Self>, store: Store, mut stop: watch::Receiver<bool>) {
        let mut tick = tokio::time::interval(PROBE_EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = tick.tick() => {
                    let now = probe(&store).await;
                    if let Err(e) = &now.1 {
                        tracing::error!("health check: {e}");
                    }
                    *self.last.lock().unwrap_or_else(|p| p.into_inner()) = now;
                }
                () = async { drop(stop.wait_for(|s| *s).await) } => return,
            }
        }
    }
}

/// A commit that succeeds says the file is writable, not that it has room: the probe's own
/// row is rewritten in place. The room left is counted after it (`Store::room`).
async fn probe(store: &Store) -> (Instant, Result<(), String>) {
    let result = async {
        store.writable(WRITE_WAIT).await?;
        store.room().await?.check()
    }
    .await
    .map_err(|e| e.to_string());
    (Instant::now(), result)
}
