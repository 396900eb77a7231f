//! The store's interface: what the HTTP, live and job layers may ask of a database, grouped
//! by concern. [`super::sqlite::SqliteStore`] and [`super::postgres::PgStore`] implement it;
//! [`super::Store`] holds one behind an `Arc` and adds what is the same on both (staging an
//! upload's chunks, the idempotency check before it). The methods return boxed futures so
//! that the trait can be used as `dyn Backend` (an `async fn` in a trait cannot, yet).

use super::{
    ApiKey, ClaimedJob, Created, Idempotency, JobState, LiveLease, NewBatch, NewLive, NewSession,
    Node, Raw, Reprocess, Result, RetryPolicy, Room, SessionFilter, SessionRecord, SessionStatus,
    StoreError, Takeover, Unwritable, Upload,
};
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// A stored batch and the one before it (`None` where there is none): what a resend of the
/// batch is judged by (`Backend::batch_and_before`).
pub type BatchAndBefore = (Option<Vec<u8>>, Option<Vec<u8>>);

/// What each method returns: a boxed future of a store result.
pub type Fut<'a, T, E = StoreError> = Pin<Box<dyn Future<Output = Result<T, E>> + Send + 'a>>;

pub trait Backend: Send + Sync + std::fmt::Debug {
    /// What time it is for this store: every stamp and expiry it writes is read from it.
    fn clock(&self) -> &crate::clock::Clock;

    // --- API keys (random, shown once, stored as their SHA-256) ---

    /// A new key named `name`: its record and the key itself (which is not stored).
    fn create_key<'a>(&'a self, name: &'a str) -> Fut<'a, (ApiKey, String)>;
    /// Every key, revoked ones included, oldest first.
    fn list_keys(&self) -> Fut<'_, Vec<ApiKey>>;
    /// Revoke key `id`; `NotFound` if there is none, `Conflict` if it was already revoked
    /// (of two revokes racing, exactly one succeeds).
    fn revoke_key(&self, id: i64) -> Fut<'_, ()>;
    /// The ids of every revoked key, for the server to close their sockets.
    fn revoked_keys(&self) -> Fut<'_, Vec<i64>>;
    /// Is key `id` there and not revoked?
    fn key_is_live(&self, id: i64) -> Fut<'_, bool>;
    /// The id of the live key `key`, or `None` for an unknown or revoked one.
    fn authenticate<'a>(&'a self, key: &'a str) -> Fut<'a, Option<i64>>;

    // --- Sessions (one walk each), their uploads and results ---

    /// The session an earlier upload with this idempotency key made, if any.
    fn idempotent<'a>(&'a self, owner: i64, i: &'a Idempotency) -> Fut<'a, Option<Created>>;
    /// Store session `new` with the upload in blob `blob` and its job, in one transaction
    /// (see [`super::Store::create_session`]). A race on the idempotency key is answered as
    /// the earlier upload.
    fn insert_session<'a>(&'a self, new: &'a NewSession, blob: i64) -> Fut<'a, Created>;
    /// Queue `owner`'s session `id` again with new settings: its results go, its job starts
    /// over with no attempts used. A session being processed (or live) is refused with
    /// `Conflict`; one still queued just takes the new settings.
    fn reprocess<'a>(&'a self, owner: i64, id: &'a str, new: Reprocess) -> Fut<'a, SessionRecord>;
    /// Jobs by state, for `/metrics`: every state, zero included.
    fn job_counts(&self) -> Fut<'_, Vec<(JobState, i64)>>;
    /// Session `id` of `owner`: `NotFound` for another owner's, exactly as for a missing one.
    fn session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, SessionRecord>;
    /// `owner`'s sessions, newest first.
    fn sessions<'a>(&'a self, owner: i64, filter: &'a SessionFilter)
    -> Fut<'a, Vec<SessionRecord>>;
    /// The settings JSON of session `id` (for the worker: no owner check).
    fn session_settings<'a>(&'a self, id: &'a str) -> Fut<'a, String>;
    /// What session `id`'s job reads (for the worker: no owner check): the raw upload and
    /// its reference track, or a live walk's batches (`NotFound` for a walk without any).
    fn upload<'a>(&'a self, id: &'a str) -> Fut<'a, Upload>;
    /// Was a reference track uploaded with session `id`?
    fn has_reference<'a>(&'a self, id: &'a str) -> Fut<'a, bool>;
    /// The raw upload of `owner`'s session `id`, byte for byte: where its chunks are, the
    /// body itself (stored before chunks), or a live walk's batches.
    fn owned_upload<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Raw>;
    /// Delete `owner`'s session `id` and everything stored for it. A session being processed
    /// is refused with `Conflict`; the check and the delete are one statement.
    fn delete_session<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, ()>;
    /// The stored results of `owner`'s session `id`: the point blob and the footfalls JSON.
    /// `NotFound` until the session is done.
    fn results<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, (Vec<u8>, String)>;
    /// The stored bias series (JSON) of `owner`'s session `id`: `NotFound` until the session
    /// is done, `None` for results stored before the series were kept.
    fn biases<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, Option<String>>;

    // --- The job queue: a job is claimed with a lease; an expired lease is claimed again ---

    /// Take the oldest ready job (queued and due, or running with an expired lease) for
    /// `lease`, and mark its session running. Two workers (of any nodes) never take the same
    /// job.
    fn claim_job(&self, lease: Duration) -> Fut<'_, Option<ClaimedJob>>;
    /// Extend the lease of a running job.
    fn heartbeat_job<'a>(&'a self, job: &'a ClaimedJob, lease: Duration) -> Fut<'a, ()>;
    /// Store the results and mark the job and its session done.
    fn complete_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        metrics: &'a str,
        points: Vec<u8>,
        footfalls: &'a str,
        biases: &'a str,
    ) -> Fut<'a, ()>;
    /// Record a failed attempt. A `permanent` failure or the last allowed attempt fails the
    /// session with `error`; otherwise the job waits its backoff. Returns whether the session
    /// is now `failed`.
    fn fail_job<'a>(
        &'a self,
        job: &'a ClaimedJob,
        error: &'a str,
        permanent: bool,
        policy: &'a RetryPolicy,
    ) -> Fut<'a, bool>;
    /// Hand a job back to the queue untouched (the server is shutting down): the attempt
    /// does not count.
    fn release_job<'a>(&'a self, job: &'a ClaimedJob) -> Fut<'a, ()>;
    /// Call `wake` each time a job is queued by any process on the database, until an error
    /// ends the watch. On SQLite, whose one server wakes its own workers, there is nothing to
    /// watch: it returns at once. On Postgres, other nodes' uploads wake this node's workers
    /// through a notification.
    fn watch_queue<'a>(&'a self, wake: &'a (dyn Fn() + Send + Sync)) -> Fut<'a, ()> {
        let _ = wake;
        Box::pin(async { Ok(()) })
    }

    // --- Live walks: created by `start`, fed batch by batch, ended with a job ---

    /// A new live session with no job (status `live`), its lease `new.holder`'s (epoch 1):
    /// the job is queued when it ends.
    fn create_live(&self, new: NewLive) -> Fut<'_, SessionRecord>;
    /// Take live walk `id` over for `node`, for `lease` from now, whoever held it: the
    /// lease's epoch grows by one, so that the batches of the one before are refused from
    /// the moment this commits (a batch insert of the one before that was under way when
    /// this began is waited for: what the new holder reads after this is all there is).
    /// `NotFound` if it is not a walk under way (ended, failed, deleted).
    fn take_live<'a>(&'a self, id: &'a str, node: &'a Node, lease: Duration) -> Fut<'a, Takeover>;
    /// Extend epoch `epoch`'s lease of walk `id` to `lease` from now: false if the walk's
    /// lease is no longer that epoch's (another node took it over, or it ended).
    fn renew_live<'a>(&'a self, id: &'a str, epoch: i64, lease: Duration) -> Fut<'a, bool>;
    /// [`Backend::renew_live`] for many walks at once (a node's heartbeat renews all it
    /// holds in one statement, not one synced write per walk): each `(id, epoch)` of `held`
    /// extended to `lease` from now if its walk's lease is still that epoch's; the answer
    /// holds, in `held`'s order, whether it was.
    fn renew_lives<'a>(&'a self, held: &'a [(String, i64)], lease: Duration) -> Fut<'a, Vec<bool>>;
    /// Who holds live walk `id`, if anyone does (expired leases included: see
    /// [`LiveLease::live_at`]).
    fn live_lease<'a>(&'a self, id: &'a str) -> Fut<'a, Option<LiveLease>>;
    /// Keep a watch ticket (its hash) of `owner` for `session` for `ttl`: expired ones go,
    /// and beyond `max_per_owner` unused ones the owner's oldest go (per owner, so that no
    /// owner can evict another's).
    fn create_ticket<'a>(
        &'a self,
        hash: &'a str,
        owner: i64,
        session: &'a str,
        ttl: Duration,
        max_per_owner: usize,
    ) -> Fut<'a, ()>;
    /// Use up the ticket with hash `hash`: its (owner, session) if it was there and not
    /// expired. A ticket is gone after this either way.
    fn redeem_ticket<'a>(&'a self, hash: &'a str) -> Fut<'a, Option<(i64, String)>>;
    /// `owner`'s live session `id` that has not ended yet; `NotFound` otherwise.
    fn open_live<'a>(&'a self, owner: i64, id: &'a str) -> Fut<'a, SessionRecord> {
        Box::pin(async move {
            let row = self.session(owner, id).await?;
            if row.status == SessionStatus::Live {
                Ok(row)
            } else {
                Err(StoreError::NotFound)
            }
        })
    }
    /// The live walks under way (not ended, not failed): (owner, id) of each.
    fn live_under_way(&self) -> Fut<'_, Vec<(i64, String)>>;
    /// The number of the last batch stored for live session `id`, 0 before the first: a walk
    /// whose number still grows is being fed, by this node or (on a shared database) another.
    fn last_batch<'a>(&'a self, id: &'a str) -> Fut<'a, i64>;
    /// Every batch of live session `id`, in order: (seq, samples).
    fn batches<'a>(&'a self, id: &'a str) -> Fut<'a, Vec<(i64, Vec<u8>)>>;
    /// Batch `seq` of live session `id` as stored, and the one before it (`None` where there
    /// is none), to judge a resend of `seq` by.
    fn batch_and_before<'a>(&'a self, id: &'a str, seq: i64) -> Fut<'a, BatchAndBefore>;
    /// End live session `id` under lease epoch `epoch`: its job is queued, its lease goes;
    /// its batches stay and are its upload. `Conflict` ([`super::NOT_HELD`]) if the epoch
    /// is no longer the walk's.
    fn end_live<'a>(&'a self, id: &'a str, epoch: i64) -> Fut<'a, ()>;
    /// Fail live session `id` with `error` under lease epoch `epoch` (as `end_live`), its
    /// lease gone. Its batches stay: `/raw` gives what was accepted.
    fn fail_live<'a>(&'a self, id: &'a str, epoch: i64, error: &'a str) -> Fut<'a, ()>;
    /// A connection of its own for the live batch writer's group commits.
    fn batch_sink(&self) -> Fut<'_, Box<dyn BatchSink>>;
    /// Housekeeping the batch writer's commits leave to another connection, once a second:
    /// on SQLite, bounding the WAL (see there); nothing on Postgres.
    fn checkpoint(&self) -> Fut<'_, ()>;

    // --- Upload blobs, in chunks ---

    /// A new, empty blob: its id.
    fn new_blob(&self) -> Fut<'_, i64>;
    /// Chunk `n` of blob `blob`, stored before this returns (committed on Postgres; on
    /// SQLite written to the blob's file, synced by `finish_blob`).
    fn put_chunk(&self, blob: i64, n: i64, data: Vec<u8>) -> Fut<'_, ()>;
    /// Blob `blob` is complete, `size` bytes, and all of it durable.
    fn finish_blob(&self, blob: i64, size: u64) -> Fut<'_, ()>;
    /// Delete blob `blob` and its chunks (an upload cut off or refused).
    fn delete_blob(&self, blob: i64) -> Fut<'_, ()>;
    /// Delete every blob no upload names: uploads cut off by the end of the last run. Only a
    /// server starting on a database no other process writes to may call this: it would
    /// delete uploads under way (with several nodes on one database, see the Postgres
    /// implementation's age limit).
    fn sweep_blobs(&self) -> Fut<'_, u64>;
    /// Chunk `n` of blob `blob`, or `None` past its last; large reads never hold a
    /// connection a small request waits for.
    fn blob_chunk(&self, blob: i64, n: i64) -> Fut<'_, Option<Vec<u8>>>;

    // --- Readiness ---

    /// Can the database take a write now? One small transaction that commits, within
    /// `within` (waiting its turn as an upload would).
    fn writable(&self, within: Duration) -> Fut<'_, (), Unwritable>;
    /// How much more the database can hold ([`Room`]), measured now: `/healthz` is 503 when
    /// it is less than one upload chunk.
    fn room(&self) -> Fut<'_, Room, Unwritable>;
    /// Close the connections, waiting for them to be returned.
    fn close(&self) -> Pin<Box<dyn Future<Output = ()> + Send + '_>>;
}

/// The live batch writer's connection: stores a group of batches (of any sessions) in one
/// commit, and answers each batch on its own.
pub trait BatchSink: Send {
    /// Keep `batches`: each gets its own result, so that a batch stored already (its walk
    /// and seq) fails alone with `Conflict`, and a batch whose lease epoch is no longer its walk's (another node took
    /// the walk over, or its session was deleted) is not stored and fails with `Conflict`
    /// ([`super::NOT_HELD`]), checked in the statement that stores it.
    fn append<'a>(
        &'a mut self,
        batches: &'a [NewBatch],
    ) -> Pin<Box<dyn Future<Output = Vec<Result<()>>> + Send + 'a>>;

    /// Housekeeping between groups, off the path of any ack: the writer calls it after each
    /// group and when it has waited `idle` for one. SQLite indexes the batches stored since
    /// its last pass once that tail is old or long enough (see its migration 0008); Postgres
    /// has nothing to do.
    fn settle(&mut self, _idle: bool) -> Pin<Box<dyn Future<Output = Result<()>> + Send + '_>> {
        Box::pin(async { Ok(()) })
    }
}
