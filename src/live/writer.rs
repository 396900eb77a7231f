//! Group commit for live batches. Every acknowledged batch must be on disk first, and each
//! commit waits for a sync (SQLite with `synchronous = FULL`, Postgres with its default
//! `synchronous_commit = on`); one commit per batch would cap the service at the disk's sync
//! rate. So connections hand their batches to one writer task, which takes all that are
//! waiting, stores them in one statement (one multi-row `INSERT`, one commit, on either
//! backend) on a connection of its own, on a thread of its own, and answers each only after
//! that commit.

use crate::store::{BatchSink, NewBatch, Store, StoreError};
use crate::telemetry::Telemetry;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::{mpsc, oneshot};

/// Batches waiting at most; a connection that finds the queue full waits for room.
const QUEUE: usize = 4096;
/// How often the WAL is checkpointed while the server runs.
const CHECKPOINT: std::time::Duration = std::time::Duration::from_secs(1);
/// The shortest time between two commits' starts (below).
const PACE: std::time::Duration = std::time::Duration::from_millis(1);
/// Batches in one statement at most: five values each, so 2,560 values at most (on SQLite the
/// list is padded to a power of two, which 512 already is), well under the bind parameters a
/// statement may have (SQLite's 32,766, Postgres' 65,535).
const GROUP: usize = 512;
/// The longest the writer waits for a batch before it does its housekeeping anyway.
const IDLE: std::time::Duration = std::time::Duration::from_secs(1);

type Job = (NewBatch, oneshot::Sender<Result<(), StoreError>>);

#[derive(Debug, Clone)]
pub struct Writer {
    tx: mpsc::Sender<Job>,
}

impl Writer {
    /// The writer for `store`, with its connection, on a thread of its own (below); it ends
    /// when every `Writer` handle is gone.
    pub async fn start(store: &Store, telemetry: Arc<Telemetry>) -> Result<Self, StoreError> {
        let (tx, rx) = mpsc::channel::<Job>(QUEUE);
        let (ready, started) = oneshot::channel::<Result<(), StoreError>>();
        let of_thread = |e: std::io::Error| StoreError::Other(Box::new(e));
        // Its own thread and runtime: on the server's runtime the writer was one task among a
        // thousand connections' and runners', and each of its awaits in a commit (the
        // statement sent to SQLite's thread, its rows back, the replies) waited for a turn
        // behind them. Every ack waits for it, so it must be the first to run, not the last.
        // The connection is opened on that runtime too (a Postgres socket belongs to the
        // runtime it was made on).
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(of_thread)?;
        let sink_store = store.clone();
        std::thread::Builder::new()
            .name("live-writer".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let sink = sink_store.batch_sink().await;
                    // The writer holds its connection, not the store's pool.
                    drop(sink_store);
                    match sink {
                        Ok(sink) => {
                            let _ = ready.send(Ok(()));
                            commit_loop(sink, rx, telemetry).await;
                        }
                        Err(e) => {
                            let _ = ready.send(Err(e));
                        }
                    }
                });
            })
            .map_err(of_thread)?;
        started
            .await
            .map_err(|_| StoreError::Other("the batch writer's thread stopped".into()))??;
        // No connection's commits checkpoint (`wal_autocheckpoint = 0` in the SQLite store's
        // options): this does, once a second, off the path of the acks, until the writer is
        // gone (a no-op on Postgres).
        let weak = tx.downgrade();
        let store = store.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(CHECKPOINT);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                if weak.upgrade().is_none() {
                    return;
                }
                if let Err(e) = store.checkpoint().await {
                    tracing::warn!("checkpointing the WAL: {e}");
                }
            }
        });
        Ok(Self { tx })
    }

    /// Store batch `seq` of session `id`, taken under lease epoch `epoch`; returns once it is
    /// committed (or refused: the walk's lease is another epoch's now).
    pub async fn append(
        &self,
        id: &str,
        seq: i64,
        samples: Vec<u8>,
        epoch: i64,
    ) -> Result<(), StoreError> {
        let (reply, answer) = oneshot::channel();
        let batch = NewBatch {
            session_id: id.to_string(),
            seq,
            samples,
            epoch,
        };
        self.tx
            .send((batch, reply))
            .await
            .map_err(|_| StoreError::Other("the batch writer has stopped".into()))?;
        answer
            .await
            .map_err(|_| StoreError::Other("the batch writer has stopped".into()))?
    }
}

/// The writer's loop: take every batch waiting (up to `GROUP`), store them in one commit and
/// answer each, until every `Writer` handle is gone.
async fn commit_loop(
    mut sink: Box<dyn BatchSink>,
    mut rx: mpsc::Receiver<Job>,
    telemetry: Arc<Telemetry>,
) {
    let mut jobs: Vec<Job> = Vec::with_capacity(GROUP);
    let mut last = Instant::now();
    loop {
        // Waiting for a group at most IDLE, so that the store's housekeeping (below) also
        // runs when the batches stop.
        let got = match tokio::time::timeout(IDLE, rx.recv_many(&mut jobs, GROUP)).await {
            Ok(0) => break,
            Ok(n) => n,
            Err(_) => 0,
        };
        if got > 0 {
            commit(&mut *sink, &mut rx, &mut jobs, &mut last, &telemetry).await;
        }
        if let Err(e) = sink.settle(got == 0).await {
            tracing::warn!("indexing the live batches: {e}");
        }
    }
    if let Err(e) = sink.settle(true).await {
        tracing::warn!("indexing the live batches: {e}");
    }
}

/// Store the group in `jobs` (and what arrives within PACE of the last commit) in one
/// commit, and answer each.
async fn commit(
    sink: &mut dyn BatchSink,
    rx: &mut mpsc::Receiver<Job>,
    jobs: &mut Vec<Job>,
    last: &mut Instant,
    telemetry: &Telemetry,
) {
    // Commit at most once per PACE (the timer's tick, so 1-2 ms): each commit costs
    // a sync and, on a VM, the exits that start its writes, whatever it holds. At
    // 200 devices this cut commits from ~23,000 to ~9,000 in 20 s and the server's
    // CPU by ~13 points of a core, for ~1.5 ms on the median ack.
    if let Some(wait) = PACE.checked_sub(last.elapsed()) {
        tokio::time::sleep(wait).await;
        while jobs.len() < GROUP {
            match rx.try_recv() {
                Ok(job) => jobs.push(job),
                Err(_) => break,
            }
        }
    }
    *last = Instant::now();
    let (batches, replies): (Vec<_>, Vec<_>) = jobs.drain(..).unzip();
    let results = sink.append(&batches).await;
    telemetry.live_commit(last.elapsed());
    for (reply, result) in replies.into_iter().zip(results) {
        let _ = reply.send(result);
    }
}
