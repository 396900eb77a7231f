//! Group commit for live batches. Every acknowledged batch must be on disk first, and with
//! `synchronous = FULL` each SQLite commit waits for a sync; one commit per batch would cap
//! the service at the disk's sync rate. So connections hand their batches to one writer task,
//! which takes all that are waiting, stores them in one transaction, and answers each.

use crate::store::{Store, StoreError};
use tokio::sync::{mpsc, oneshot};

/// Batches waiting at most; a connection that finds the queue full waits for room.
const QUEUE: usize = 4096;
/// Batches in one transaction at most.
const GROUP: usize = 512;

type Job = (
    (String, i64, Vec<u8>),
    oneshot::Sender<Result<(), StoreError>>,
);

#[derive(Debug, Clone)]
pub struct Writer {
    tx: mpsc::Sender<Job>,
}

impl Writer {
    /// The writer task for `store`; it ends when every `Writer` handle is gone.
    pub fn start(store: Store) -> Self {
        let (tx, mut rx) = mpsc::channel::<Job>(QUEUE);
        tokio::spawn(async move {
            let mut jobs: Vec<Job> = Vec::with_capacity(GROUP);
            while rx.recv_many(&mut jobs, GROUP).await > 0 {
                let (batches, replies): (Vec<_>, Vec<_>) = jobs.drain(..).unzip();
                let results = store.append_batches(&batches).await;
                for (reply, result) in replies.into_iter().zip(results) {
                    let _ = reply.send(result);
                }
            }
        });
        Self { tx }
    }

    /// Store batch `seq` of session `id`; returns once it is committed.
    pub async fn append(&self, id: &str, seq: i64, samples: Vec<u8>) -> Result<(), StoreError> {
        let (reply, answer) = oneshot::channel();
        self.tx
            .send(((id.to_string(), seq, samples), reply))
            .await
            .map_err(|_| StoreError::Other("the batch writer has stopped".into()))?;
        answer
            .await
            .map_err(|_| StoreError::Other("the batch writer has stopped".into()))?
    }
}
