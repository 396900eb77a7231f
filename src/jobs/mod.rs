//! The job queue and its workers. The queue is the `jobs` table in the service's own database
//! ([`crate::store`], SQLite or Postgres); each worker is a tokio task that claims a job with a
//! lease, runs the navigation on a thread of its own, heartbeats while it runs and stores the
//! result. On Postgres the workers of every node on the database share the queue (claims skip
//! rows another worker holds locked); a node that dies leaves its job's lease to run out, and
//! another node's worker claims it again. A node's workers are woken at once by a job queued
//! on any node (its own directly, other nodes' through the store's queue watch, a Postgres
//! notification), and look at the queue every [`POLL`] anyway.
//!
//! Why not apalis: apalis 1.0 with its SQLite backend builds against the store's own database
//! driver (no second copy of it or of libsqlite3), but it keeps its own tables and migrations
//! in the database, so a job's state and its session's status would be written in two places
//! and could disagree after a crash, and its migrations would share the store's migration
//! table. The
//! queue the service needs is small — claim with a lease, heartbeat, retry with backoff,
//! re-claim an expired lease after a crash — and here each of its state changes is one
//! transaction together with the session's (see `store/sqlite/jobs.rs` and
//! `store/postgres.rs`), on either backend.

pub mod run;

use crate::store::{ClaimedJob, RetryPolicy, Store};
use crate::telemetry::Telemetry;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;
use tracing::{error, info, warn};

/// How long a claimed job is a worker's without a heartbeat, by default. A job whose process
/// died is claimed again this long after its last heartbeat (`serve --job-lease-s`).
pub const LEASE: Duration = Duration::from_secs(30);
/// An idle worker looks at the queue this often even unprompted (backoffs, expired leases).
const POLL: Duration = Duration::from_secs(1);

/// What wakes the workers and stops them.
#[derive(Debug, Clone)]
pub struct Queue {
    store: Store,
    wake: Arc<Notify>,
    policy: RetryPolicy,
    lease: Duration,
    telemetry: Arc<Telemetry>,
    /// Bytes a zip upload may decode to (the upload limit).
    max_decoded: u64,
}

impl Queue {
    /// Jobs in `store`, retried by `policy`, held for `lease` between heartbeats (which come
    /// three times per lease, so one late beat does not lose the job).
    pub fn new(
        store: Store,
        policy: RetryPolicy,
        lease: Duration,
        telemetry: Arc<Telemetry>,
    ) -> Self {
        Self {
            store,
            wake: Arc::new(Notify::new()),
            policy,
            lease,
            telemetry,
            max_decoded: ingest::DEFAULT_MAX_DECODED,
        }
    }

    /// A zip upload's files may decode to `bytes` at most, as an upload may be that large.
    pub fn with_upload_limit(mut self, bytes: usize) -> Self {
        self.max_decoded = bytes as u64;
        self
    }

    /// A job was queued: wake a worker now rather than at its next poll.
    pub fn notify(&self) {
        self.wake.notify_one();
    }

    /// Start `n` workers; they stop when `shutdown` turns true, handing back a job they hold.
    /// With them, the watch of the database's queue ([`Store::watch_queue`]: other nodes'
    /// jobs), which stops then too.
    pub fn spawn_workers(&self, n: u32, shutdown: watch::Receiver<bool>) -> Vec<JoinHandle<()>> {
        let mut handles: Vec<_> = (0..n)
            .map(|i| {
                let q = self.clone();
                let rx = shutdown.clone();
                tokio::spawn(async move { q.work(i, rx).await })
            })
            .collect();
        if n > 0 {
            let q = self.clone();
            handles.push(tokio::spawn(async move { q.watch(shutdown).await }));
        }
        handles
    }

    /// Wake a worker for each job queued on the database, until `shutdown`; a failed watch
    /// is started again after [`POLL`] (the workers' poll covers the gap).
    async fn watch(self, mut shutdown: watch::Receiver<bool>) {
        let wake = self.wake.clone();
        let notify = move || wake.notify_one();
        while !*shutdown.borrow() {
            tokio::select! {
                r = self.store.watch_queue(&notify) => match r {
                    Ok(()) => return,
                    Err(e) => {
                        warn!("watching the job queue failed: {e}");
                        tokio::select! {
                            _ = tokio::time::sleep(POLL) => {}
                            _ = shutdown.changed() => {}
                        }
                    }
                },
                _ = shutdown.changed() => {}
            }
        }
    }

    async fn work(self, worker: u32, mut shutdown: watch::Receiver<bool>) {
        while !*shutdown.borrow() {
            match self.store.claim_job(self.lease).await {
                Ok(Some(job)) => self.run_one(worker, job, &mut shutdown).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(POLL) => {}
                        _ = shutdown.changed() => {}
                    }
                }
                Err(e) => {
                    error!(worker, "claiming a job failed: {e}");
                    tokio::time::sleep(POLL).await;
                }
            }
        }
    }

    async fn run_one(&self, worker: u32, job: ClaimedJob, shutdown: &mut watch::Receiver<bool>) {
        if job.attempts > self.policy.max_attempts {
            // Claimed again after its lease ran out each time: the process died while
            // running it, too often to try once more.
            let msg = format!(
                "processing stopped {} times without finishing (the server died while \
                 running it); not trying again",
                job.attempts - 1
            );
            self.fail(&job, &msg, true, Instant::now()).await;
            return;
        }
        info!(worker, session = %job.session_id, attempt = job.attempts, "job started");
        let started = Instant::now();
        let inputs = async {
            let upload = self.store.upload(&job.session_id).await?;
            let settings = self.store.session_settings(&job.session_id).await?;
            Ok::<_, crate::store::StoreError>((upload, settings))
        };
        let ((body, reference), settings) = match inputs.await {
            Ok(v) => v,
            Err(e) => {
                return self
                    .fail(&job, &format!("reading the upload: {e}"), false, started)
                    .await;
            }
        };
        let max_decoded = self.max_decoded;
        let task =
            background(move || run::run(&body, reference.as_deref(), &settings, max_decoded));
        tokio::pin!(task);
        let mut beat = tokio::time::interval(self.lease / 3);
        beat.tick().await;
        let result = loop {
            tokio::select! {
                r = &mut task => break r,
                _ = beat.tick() => {
                    if let Err(e) = self.store.heartbeat_job(&job, self.lease).await {
                        warn!(worker, "heartbeat failed: {e}");
                    }
                }
                _ = shutdown.changed() => {
                    // The blocking task cannot be interrupted; its result is dropped and the
                    // job goes back to the queue for the next start.
                    if let Err(e) = self.store.release_job(&job).await {
                        error!(worker, "handing back job {}: {e}", job.id);
                    }
                    info!(worker, session = %job.session_id, "job handed back at shutdown");
                    return;
                }
            }
        };
        match result {
            Ok(Ok(out)) => {
                let stored = self
                    .store
                    .complete_job(&job, &out.metrics, out.points, &out.footfalls, &out.biases)
                    .await;
                match stored {
                    Ok(()) => {
                        self.telemetry.job("done", started.elapsed());
                        info!(worker, session = %job.session_id, "job done");
                    }
                    Err(e) => {
                        self.fail(&job, &format!("storing the results: {e}"), false, started)
                            .await
                    }
                }
            }
            Ok(Err(run::RunError::Bad(msg))) => self.fail(&job, &msg, true, started).await,
            Ok(Err(run::RunError::Internal(msg))) => self.fail(&job, &msg, false, started).await,
            Err(why) => {
                let msg = "internal error while processing";
                error!(worker, session = %job.session_id, "{msg}: {why}");
                self.fail(&job, msg, false, started).await;
            }
        }
    }

    async fn fail(&self, job: &ClaimedJob, msg: &str, permanent: bool, started: Instant) {
        match self.store.fail_job(job, msg, permanent, &self.policy).await {
            Ok(true) => {
                self.telemetry.job("failed", started.elapsed());
                info!(session = %job.session_id, "job failed: {msg}")
            }
            Ok(false) => {
                self.telemetry.job("retried", started.elapsed());
                warn!(session = %job.session_id, attempt = job.attempts, "job will be retried: {msg}")
            }
            Err(e) => error!(session = %job.session_id, "recording a failure: {e}"),
        }
    }
}

/// Run `f` on a thread of its own at a lower priority (nice 10 on Linux), and wait for it.
/// Post-processing a walk is throughput work: on a busy machine it must not take the cores
/// from the live streams' acks and positions, which someone is waiting for. A thread of its
/// own, not the blocking pool, since a thread's priority cannot be raised back without
/// privileges and the pool's threads run the live filters too.
async fn background<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, String> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("pednav-job".into())
        .spawn(move || {
            lower_priority();
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let _ = tx.send(out);
        })
        .map_err(|e| format!("starting a job thread: {e}"))?;
    match rx.await {
        Ok(Ok(out)) => Ok(out),
        Ok(Err(_)) => Err("the job panicked".into()),
        Err(_) => Err("the job thread ended without a result".into()),
    }
}

#[cfg(target_os = "linux")]
fn lower_priority() {
    // On Linux each thread has its own nice value, and PRIO_PROCESS with a thread id names
    // that thread. A failure leaves the thread at its priority, which is harmless.
    let _ = rustix::process::setpriority_process(Some(rustix::thread::gettid()), 10);
}

#[cfg(not(target_os = "linux"))]
fn lower_priority() {}
