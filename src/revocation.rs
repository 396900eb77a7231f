//! A revoked key stops at once. `pednav keys revoke` is another process writing the database,
//! so the server learns of a revocation by reading it: every [`POLL`] it reads the revoked
//! keys, and every open WebSocket of a newly revoked key is closed with
//! [`close::REVOKED`](crate::live::protocol::close::REVOKED). HTTP requests need none of
//! this: each one looks its key up.

use crate::store::Store;
use std::collections::HashSet;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// How often the revoked keys are read: a revocation reaches the sockets within this and a
/// close frame's trip (the bound is a second). One indexed query of a small table.
pub const POLL: Duration = Duration::from_millis(250);

/// The keys this server has seen revoked.
#[derive(Debug)]
pub struct Revocations {
    revoked: watch::Sender<HashSet<i64>>,
}

impl Default for Revocations {
    fn default() -> Self {
        Self {
            revoked: watch::Sender::new(HashSet::new()),
        }
    }
}

impl Revocations {
    /// Resolves once key `owner` is seen revoked (never, if the server stops first). It
    /// subscribes at once, so a revocation between this call and the first poll is not missed.
    pub fn revoked(&self, owner: i64) -> impl Future<Output = ()> + Send + 'static {
        let mut rx = self.revoked.subscribe();
        async move {
            if rx.wait_for(|s| s.contains(&owner)).await.is_err() {
                std::future::pending::<()>().await;
            }
        }
    }

    /// Read the revoked keys now; the sockets of any new one are told.
    pub async fn refresh(&self, store: &Store) -> crate::store::Result<()> {
        let now: HashSet<i64> = store.revoked_keys().await?.into_iter().collect();
        self.revoked.send_if_modified(|seen| {
            let changed = *seen != now;
            if changed {
                *seen = now;
            }
            changed
        });
        Ok(())
    }

    /// Poll the store every [`POLL`] until `stop` turns true.
    pub async fn watch(self: Arc<Self>, store: Store, mut stop: watch::Receiver<bool>) {
        let mut tick = tokio::time::interval(POLL);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = tick.tick() => {
                    if let Err(e) = self.refresh(&store).await {
                        tracing::warn!("reading revoked keys: {e}");
                    }
                }
                () = async { drop(stop.wait_for(|s| *s).await) } => return,
            }
        }
    }
}
