//! One live walk: where its stream has got to, the positions so far and the channel the
//! device and the watchers hear them on, and its runner. Socket-free, so the device handler
//! and a rebuild after a restart share it.
//!
//! A batch is checked, stored and acknowledged on the connection's task; the runner (a task
//! of its own per walk) then runs it through the filter and puts its positions on the track.
//! So an ack waits only for the commit, never for its own walk's filter. Until the walk is
//! aligned the runner uses the blocking pool, since the batch that ends the standstill's
//! alignment replays the whole standstill through the filter, and two hundred walks may reach
//! it together; after that a batch takes tens of microseconds and runs on the task itself.

use super::protocol::{Batch, MAX_BATCH, Position, ServerMsg};
use crate::geo::{Geodetic, LocalFrame};
use crate::settings::Settings;
use crate::store::{
    SessionRecord, Store, StoreError, decode_batch as decode, encode_batch as encode,
};
use ingest::{BatchChecks, Checked, Row};
use nav::imu::ImuSample;
use nav::pipeline::{Estimate, Footfall, Pipeline, Sink};
use std::sync::Arc;
use tokio::sync::{Semaphore, broadcast, mpsc, oneshot, watch};

/// Close reasons (with 1000) after a walk's last message.
pub const ENDED: &str = "the walk has ended";
pub const CANCELLED: &str = "the walk was cancelled";

/// Messages a watcher may lag behind before it is dropped.
const WATCH_BUFFER: usize = 1024;
/// Positions per second of walk time while the foot moves, at least.
const MOVING_RATE_HZ: f64 = 10.0;

/// Samples stored but not yet run that a walk holds at most: a minute of walk at 200 Hz
/// (about 1.3 MB), whatever the batches' size. Counted in batches (32, 3.2 s in batches of 20)
/// the bound held the acks of 1,000 walks that aligned together: each replays its first
/// standstill through the filter, several seconds of both cores in all, and their devices'
/// acks waited for room in the feed (p99 0.9-2.1 s in those seconds, against mostly
/// 60-160 ms in the others). The ack says a batch is stored, not that it has run.
const FEED_SAMPLES: usize = 12_000;

pub struct Live {
    pub id: String,
    pub owner: i64,
    /// The epoch of this node's lease of the walk it was built under: its batches are
    /// stored, and it is ended or failed, only while the walk's lease is that epoch's.
    pub epoch: i64,
    /// The last batch stored, and the last sample time in it.
    pub last_seq: i64,
    last_t: Option<f64>,
    /// Stored batches to the walk's runner, in order; unbounded itself, each batch holds
    /// permits of `room` for its samples until it has run.
    feed: mpsc::UnboundedSender<Feed>,
    /// [`FEED_SAMPLES`] permits.
    room: Arc<Semaphore>,
    /// The positions so far and the channel they go out on.
    pub track: Arc<Track>,
    /// The connection that feeds the walk; a resume bumps it, and the old one closes.
    pub holder: watch::Sender<u64>,
    /// Its batches have become the session's upload: nothing more is taken.
    pub ended: bool,
    /// The checks an upload's samples pass, a batch at a time (ingest's, not a copy).
    checks: BatchChecks,
    /// Where its batches are, to judge a resend by.
    store: Store,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live")
            .field("id", &self.id)
            .field("last_seq", &self.last_seq)
            .finish_non_exhaustive()
    }
}

/// Why a batch was not taken.
#[derive(Debug)]
pub enum Refused {
    /// The batch is wrong; the walk goes on without it.
    Bad(String),
    /// The filter cannot go on: the session has failed.
    Fatal(String),
    /// The batch could not be stored.
    Store(StoreError),
    /// The walk is no longer this node's (another node took it over): nothing of it is
    /// stored here any more.
    Lost,
}

/// What a batch did.
#[derive(Debug)]
pub enum Taken {
    /// Stored now, and handed to the runner; `dropped` exact repeats were left out.
    New { dropped: usize },
    /// Already stored (a resend after a dropped connection): acknowledged again, not run.
    Repeat,
}

/// What the runner is fed.
enum Feed {
    /// A batch as the checks took it: its rows (to name a sample by its time as sent) and
    /// their samples in SI (what the filter runs).
    Batch(Checked, tokio::sync::OwnedSemaphorePermit),
    /// Answered once every batch before it has run.
    Flush(oneshot::Sender<()>),
    /// The checks found the walk's declared units wrong: fail the session with this reason.
    Fail(String),
}

/// One message to a walk's device and watchers, as JSON text.
#[derive(Debug, Clone)]
pub struct Note {
    pub text: Arc<str>,
    /// The walk's last message (`ended`, `cancelled`): a socket closes after it with 1000 and
    /// this reason.
    pub last: Option<&'static str>,
}

/// Every position of the walk so far, the channel each new one goes out on to the device and
/// the watchers, and whether the filter gave up.
#[derive(Debug)]
pub struct Track {
    positions: std::sync::Mutex<Sent>,
    tx: broadcast::Sender<Note>,
    failed: watch::Sender<Option<String>>,
    /// Set when the walk has moved to another node: its watchers here close, to follow it
    /// there through a new ticket.
    moved: watch::Sender<bool>,
}

/// What the track has sent: every position, and the walk's last message once it is sent.
#[derive(Debug, Default)]
struct Sent {
    positions: Vec<Position>,
    last: Option<Note>,
}

impl Track {
    fn new() -> Self {
        Self {
            positions: std::sync::Mutex::default(),
            tx: broadcast::channel(WATCH_BUFFER).0,
            failed: watch::channel(None).0,
            moved: watch::channel(false).0,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Sent> {
        self.positions.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The positions after time `after` (all with `f64::NEG_INFINITY`), a subscription to the
    /// ones to come, and the walk's last message if it has been sent (`ended`, `cancelled`),
    /// under one lock: none falls between them or comes twice, and a watcher whose socket
    /// opened as the walk ended still hears how it ended (the receiver alone would only see
    /// the channel close).
    pub fn subscribe(
        &self,
        after: f64,
    ) -> (Vec<Position>, broadcast::Receiver<Note>, Option<Note>) {
        let sent = self.lock();
        let from = sent.positions.partition_point(|p| p.t <= after);
        (
            sent.positions[from..].to_vec(),
            self.tx.subscribe(),
            sent.last.clone(),
        )
    }

    fn publish(&self, new: &[Position]) {
        let mut sent = self.lock();
        let positions = &mut sent.positions;
        positions.extend_from_slice(new);
        for p in new {
            let _ = self.tx.send(Note {
                text: ServerMsg::Position(*p).text().into(),
                last: None,
            });
        }
    }

    /// Tell every subscriber the walk has ended.
    pub fn ended(&self, id: &str) {
        self.last(Note {
            text: ServerMsg::Ended { session_id: id }.text().into(),
            last: Some(ENDED),
        });
    }

    /// Send the walk's last message and keep it for subscribers still to come.
    fn last(&self, note: Note) {
        let mut sent = self.lock();
        sent.last = Some(note.clone());
        let _ = self.tx.send(note);
    }

    /// Tell every subscriber the walk was cancelled (or its session deleted), and why.
    pub fn cancelled(&self, id: &str, reason: &str) {
        self.last(Note {
            text: ServerMsg::Cancelled {
                session_id: id,
                reason,
            }
            .text()
            .into(),
            last: Some(CANCELLED),
        });
    }

    /// Why the filter gave up, if it did.
    pub fn failed(&self) -> Option<String> {
        self.failed.borrow().clone()
    }

    /// Changes when the filter gives up.
    pub fn failures(&self) -> watch::Receiver<Option<String>> {
        self.failed.subscribe()
    }

    /// The walk has moved to another node: tell its watchers here.
    pub fn moved(&self) {
        self.moved.send_replace(true);
    }

    /// Becomes true when the walk moves to another node.
    pub fn moves(&self) -> watch::Receiver<bool> {
        self.moved.subscribe()
    }
}

/// The walk's filter: the pipeline and what turns its estimates into positions. Until the
/// walk is aligned it runs on the blocking pool, off the runtime's threads, so that a batch
/// that takes long (the one that ends the alignment replays the whole standstill through the
/// filter) never holds up another device's ack.
struct Engine {
    pipeline: Pipeline,
    emitter: Emitter,
}

impl Engine {
    fn new(row: &SessionRecord) -> Result<Self, String> {
        let settings = Settings::from_stored(&row.settings)?;
        // Live positions are the forward filter's; the stored session is smoothed afterwards
        // if its settings say so.
        let nav = nav::config::Config {
            smoothing: false,
            ..settings.nav_config()
        };
        let frame = LocalFrame::new(Geodetic {
            lat_deg: row.latitude_deg,
            lon_deg: row.longitude_deg,
            height_m: row.height_m,
        });
        Ok(Self {
            pipeline: Pipeline::new(nav).map_err(|e| e.to_string())?,
            emitter: Emitter {
                frame: Some(frame),
                ..Emitter::default()
            },
        })
    }

    /// Run checked samples (in SI, as the checks made them from `rows`) through the pipeline;
    /// the positions they give. An error names the sample by its time as sent.
    fn run(&mut self, rows: &[Row], samples: &[ImuSample]) -> Result<Vec<Position>, String> {
        for (r, s) in rows.iter().zip(samples) {
            self.pipeline
                .push(*s, &mut self.emitter)
                .map_err(|e| format!("at t = {}: {e}", nav::error::Num(r[0])))?;
        }
        Ok(std::mem::take(&mut self.emitter.out))
    }
}

/// What a runner needs from the server.
#[derive(Debug, Clone)]
pub struct Ctx {
    pub store: Store,
    /// Filters running at once at most: one per core, so that they never crowd out the
    /// threads that answer the sockets.
    pub compute: Arc<Semaphore>,
}

impl Live {
    /// `owner`'s walk with `row`'s settings, at its start under lease epoch `epoch`, with its
    /// runner started.
    pub fn new(row: &SessionRecord, owner: i64, epoch: i64, ctx: &Ctx) -> Result<Self, String> {
        let engine = Engine::new(row)?;
        let checks = checks(row)?;
        Ok(Self::with(
            row,
            owner,
            epoch,
            engine,
            Arc::new(Track::new()),
            checks,
            ctx,
        ))
    }

    fn with(
        row: &SessionRecord,
        owner: i64,
        epoch: i64,
        engine: Engine,
        track: Arc<Track>,
        checks: BatchChecks,
        ctx: &Ctx,
    ) -> Self {
        let (feed, rx) = mpsc::unbounded_channel();
        tokio::spawn(run(
            Box::new(engine),
            rx,
            track.clone(),
            ctx.clone(),
            row.id.clone(),
            epoch,
        ));
        Self {
            id: row.id.clone(),
            owner,
            epoch,
            last_seq: 0,
            last_t: None,
            feed,
            room: Arc::new(Semaphore::new(FEED_SAMPLES)),
            track,
            holder: watch::channel(0).0,
            ended: false,
            checks,
            store: ctx.store.clone(),
        }
    }

    /// The walk so far, rebuilt from its stored batches (after a restart, or a takeover from
    /// another node under lease epoch `epoch`, read after the takeover committed): every
    /// batch run again, its positions kept for watchers, nothing sent.
    pub async fn rebuild(
        row: &SessionRecord,
        owner: i64,
        epoch: i64,
        ctx: &Ctx,
    ) -> Result<Self, String> {
        let mut engine = Engine::new(row)?;
        let mut checks = checks(row)?;
        let batches = ctx
            .store
            .batches(&row.id)
            .await
            .map_err(|e| e.to_string())?;
        let (engine, checks, positions, last) = tokio::task::spawn_blocking(move || {
            let mut positions = Vec::new();
            // The last batch's seq and its last sample time: where the stream goes on.
            let mut last = None;
            for (seq, blob) in batches {
                let rows = decode(&blob);
                // They passed when they came: this only brings the checks up to date.
                let _ = checks.batch(&rows, None);
                let samples: Vec<ImuSample> = rows.iter().map(|r| checks.to_si(r)).collect();
                let ps = engine
                    .run(&rows, &samples)
                    .map_err(|e| format!("stored batch {seq}: {e}"))?;
                positions.extend(ps);
                // A batch of nothing but repeats leaves the last time where it was.
                let t = rows.last().map(|r| r[0]);
                last = Some((seq, t.or(last.and_then(|(_, t)| t))));
            }
            Ok::<_, String>((engine, checks, positions, last))
        })
        .await
        .map_err(|e| format!("rebuilding the walk: {e}"))??;
        let track = Arc::new(Track::new());
        track.publish(&positions);
        let mut live = Self::with(row, owner, epoch, engine, track, checks, ctx);
        if let Some((seq, last_t)) = last {
            live.last_seq = seq;
            live.last_t = last_t;
        }
        Ok(live)
    }

    /// Take batch `seq`: check it and store it (committed before this returns), then hand it
    /// to the runner. Its positions follow on the track.
    pub async fn take(
        &mut self,
        seq: i64,
        batch: &Batch,
        writer: &super::writer::Writer,
    ) -> Result<Taken, Refused> {
        if let Some(reason) = self.track.failed() {
            return Err(Refused::Fatal(reason));
        }
        if self.ended {
            // Cancelled or deleted while this batch waited: the `cancelled` note follows.
            return Err(Refused::Bad(
                "the walk was cancelled: it takes no more".into(),
            ));
        }
        if seq <= self.last_seq && seq >= 1 {
            return self.repeat(seq, batch).await;
        }
        if seq != self.last_seq + 1 {
            return Err(Refused::Bad(format!(
                "batch seq {seq} is out of order: the next one is {}",
                self.last_seq + 1
            )));
        }
        let before = self.checks.clone();
        let checked = match self.check(batch) {
            Ok(c) => c,
            // Wrong units refuse every batch after this one too: the walk has failed, and its
            // device and watchers hear why (a batch refused again and again stalled it).
            Err(e) if e.units => {
                let reason = e.message;
                let _ = self.feed.send(Feed::Fail(reason.clone()));
                return Err(Refused::Fatal(reason));
            }
            Err(e) => return Err(Refused::Bad(e.message)),
        };
        let dropped = checked.dropped;
        if let Err(e) = writer
            .append(&self.id, seq, encode(&checked.rows), self.epoch)
            .await
        {
            // Not taken: the checks forget it, so that its resend is judged as new.
            self.checks = before;
            return Err(match e {
                StoreError::Conflict(m) if m == crate::store::NOT_HELD => Refused::Lost,
                e => Refused::Store(e),
            });
        }
        self.last_seq = seq;
        self.last_t = checked.rows.last().map(|r| r[0]).or(self.last_t);
        // A full feed (the filter is FEED_SAMPLES behind) waits here: memory stays bounded
        // and the device is slowed, not dropped. A batch has at most MAX_BATCH samples, fewer
        // than the permits.
        let samples = u32::try_from(checked.rows.len().min(FEED_SAMPLES)).unwrap_or(u32::MAX);
        let Ok(permit) = self.room.clone().acquire_many_owned(samples).await else {
            return Err(Refused::Fatal("the walk's filter has stopped".into()));
        };
        if self.feed.send(Feed::Batch(checked, permit)).is_err() {
            return Err(Refused::Fatal("the walk's filter has stopped".into()));
        }
        Ok(Taken::New { dropped })
    }

    /// Batch `seq` again: acknowledged again if it is the batch stored under that seq (a
    /// resend after a dropped connection), refused if it carries other samples, which would
    /// otherwise be acknowledged and never stored.
    async fn repeat(&self, seq: i64, batch: &Batch) -> Result<Taken, Refused> {
        let (stored, before) = self
            .store
            .batch_and_before(&self.id, seq)
            .await
            .map_err(Refused::Store)?;
        let Some(stored) = stored else {
            return Err(Refused::Store(StoreError::Other(
                format!("batch {seq} of {} is not stored", self.id).into(),
            )));
        };
        let before = match before {
            _ if seq == 1 => Before::Nothing,
            Some(b) => decode(&b)
                .last()
                .map_or(Before::Unknown, |r| Before::Row(*r)),
            None => Before::Unknown,
        };
        if same_batch(batch, &decode(&stored), before) {
            Ok(Taken::Repeat)
        } else {
            Err(Refused::Bad(format!(
                "seq {seq} was acknowledged before with other samples: a resend must repeat \
                 them exactly, and new samples go in a new batch, seq {}",
                self.last_seq + 1
            )))
        }
    }

    /// Once every batch taken so far has run (its positions are on the track).
    pub async fn flush(&self) -> Result<(), Refused> {
        let (done, wait) = oneshot::channel();
        let stopped = || Refused::Fatal("the walk's filter has stopped".into());
        self.feed.send(Feed::Flush(done)).map_err(|_| stopped())?;
        wait.await.map_err(|_| stopped())?;
        match self.track.failed() {
            Some(reason) => Err(Refused::Fatal(reason)),
            None => Ok(()),
        }
    }

    /// The batch through ingest's checks (the ones an upload passes): what fails here never
    /// reaches the filter, and is not acknowledged.
    fn check(&mut self, batch: &Batch) -> Result<Checked, ingest::BatchRefused> {
        let bad = |message: String| ingest::BatchRefused {
            message,
            units: false,
        };
        if batch.len == 0 {
            return Err(bad("the batch has no samples".into()));
        }
        if batch.len > MAX_BATCH {
            return Err(bad(format!(
                "the batch has {} samples; at most {MAX_BATCH} are taken at once",
                batch.len
            )));
        }
        self.checks.batch(&batch.rows, batch.misshapen)
    }
}

/// The sample stored just before a batch, which decides whether the batch's first row was
/// dropped as a repeat of it.
#[derive(Debug, Clone, Copy)]
enum Before {
    /// The batch is the walk's first.
    Nothing,
    Row(Row),
    /// The batch before was all repeats (stored empty): either way is taken.
    Unknown,
}

/// Is `resent` the batch that was stored as `stored`? Stored is what the checks took: the
/// rows less those identical to the row before them (`before` for the first).
fn same_batch(resent: &Batch, stored: &[Row], before: Before) -> bool {
    // A row without seven values was never stored.
    if resent.misshapen.is_some() {
        return false;
    }
    let mut kept: Vec<&Row> = Vec::with_capacity(resent.rows.len());
    for r in &resent.rows {
        if kept.last() != Some(&r) {
            kept.push(r);
        }
    }
    let equal =
        |rows: &[&Row]| rows.len() == stored.len() && rows.iter().zip(stored).all(|(a, b)| *a == b);
    let first_dropped = |b: &Row| kept.first().is_some_and(|f| *f == b);
    match before {
        Before::Nothing => equal(&kept),
        Before::Row(b) if first_dropped(&b) => equal(&kept[1..]),
        Before::Row(_) => equal(&kept),
        Before::Unknown => equal(&kept) || (!kept.is_empty() && equal(&kept[1..])),
    }
}

/// The checks for a walk with `row`'s settings.
fn checks(row: &SessionRecord) -> Result<BatchChecks, String> {
    Ok(BatchChecks::new(
        &Settings::from_stored(&row.settings)?.ingest,
    ))
}

/// Rows that an aligned walk's runner filters on its own task (~0.4 ms at most); a longer
/// batch goes to the blocking pool, as every batch does before alignment.
const INLINE_ROWS: usize = 200;

/// A walk's runner: runs its batches in order, one at a time (on the blocking pool until the
/// walk is aligned), and puts their positions on the track. When the filter gives up, the
/// session is failed and the rest is dropped; flushes are still answered.
async fn run(
    mut engine: Box<Engine>,
    mut feed: mpsc::UnboundedReceiver<Feed>,
    track: Arc<Track>,
    ctx: Ctx,
    id: String,
    epoch: i64,
) {
    let mut gone = false;
    while let Some(item) = feed.recv().await {
        // The batch's permits go back once it has run.
        let (batch, _room) = match item {
            Feed::Flush(done) => {
                let _ = done.send(());
                continue;
            }
            Feed::Batch(..) | Feed::Fail(_) if gone => continue,
            Feed::Fail(reason) => {
                gone = true;
                fail(&ctx, &track, &id, epoch, reason).await;
                continue;
            }
            Feed::Batch(batch, permit) => (batch, permit),
        };
        let outcome = if engine.pipeline.alignment().is_some() && batch.rows.len() <= INLINE_ROWS {
            // Aligned, a batch costs the filter ~2 µs a sample (40 µs for 20): less than
            // handing it to the blocking pool and back, whose thread wake-ups were a large part
            // of the server's CPU at 200 devices.
            let run = || engine.run(&batch.rows, &batch.samples);
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
                Ok(r) => Ok((engine, r)),
                Err(_) => Err("panicked".to_string()),
            }
        } else {
            // Still aligning: this batch may end the first standstill, which replays it whole
            // (up to `max_alignment_s` of samples, milliseconds), so it runs off the runtime.
            let Ok(_permit) = ctx.compute.acquire().await else {
                return;
            };
            tokio::task::spawn_blocking(move || {
                let r = engine.run(&batch.rows, &batch.samples);
                (engine, r)
            })
            .await
            .map_err(|join| join.to_string())
        };
        let reason = match outcome {
            Ok((e, Ok(positions))) => {
                engine = e;
                track.publish(&positions);
                continue;
            }
            Ok((e, Err(reason))) => {
                engine = e;
                reason
            }
            Err(join) => {
                tracing::error!(session = %id, "the live filter panicked: {join}");
                // The engine went with the panic; nothing more can run.
                return fail(
                    &ctx,
                    &track,
                    &id,
                    epoch,
                    "internal error in the filter".into(),
                )
                .await;
            }
        };
        gone = true;
        fail(&ctx, &track, &id, epoch, reason).await;
    }
}

/// Fail the session (its batches stay, and are what `/raw` gives), then tell its device.
async fn fail(ctx: &Ctx, track: &Track, id: &str, epoch: i64, reason: String) {
    if let Err(e) = ctx.store.fail_live(id, epoch, &reason).await {
        tracing::error!(session = %id, "recording a failed live walk: {e}");
    }
    track.failed.send_replace(Some(reason));
}

/// Picks the positions to send from the pipeline's estimates: the first, one after each
/// footfall, and while the foot moves the first estimate in each tenth of a second of walk
/// time (`t` in [k/10, (k+1)/10)), so ten a second on a clock of walk time. (An interval
/// counted from the last position sent would drift by up to a sample each time: 9.6 a second
/// on the x-io walk.)
#[derive(Debug, Default)]
struct Emitter {
    frame: Option<LocalFrame>,
    /// The start of the next tenth of a second of walk time without a position.
    next_due_t: Option<f64>,
    footfall_pending: bool,
    out: Vec<Position>,
}

/// Slack in comparing a sample time with a tenth of a second: sample times are decimal
/// fractions that f64 cannot hold exactly (0.3 is 0.29999…), and a sample that falls on a
/// boundary belongs to the tenth it starts.
const CLOCK_SLACK_S: f64 = 1e-9;

impl Sink for Emitter {
    fn estimate(&mut self, e: &Estimate) {
        let due = match self.next_due_t {
            None => true,
            Some(next) => !e.stationary && e.t >= next - CLOCK_SLACK_S,
        };
        if !(due || self.footfall_pending) {
            return;
        }
        let Some(frame) = self.frame else { return };
        let g = frame.to_geodetic(e.p.x, e.p.y, e.p.z);
        self.out.push(Position {
            t: e.t,
            north: e.p.x,
            east: e.p.y,
            down: e.p.z,
            lat: g.lat_deg,
            lon: g.lon_deg,
            stationary: e.stationary,
            steps: e.steps,
        });
        let tenth = (e.t * MOVING_RATE_HZ + CLOCK_SLACK_S).floor();
        self.next_due_t = Some((tenth + 1.0) / MOVING_RATE_HZ);
        self.footfall_pending = false;
    }

    fn footfall(&mut self, _f: &Footfall) {
        self.footfall_pending = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A watcher whose subscription comes after the walk ended still hears `ended` (seen in
    /// the full suite: a watcher's task ran after the walk's `end`, saw the channel close and
    /// closed with no `ended`); one subscribed before hears it on the channel, once.
    #[test]
    fn a_subscriber_after_the_end_hears_how_the_walk_ended() {
        let track = Track::new();
        let (_, mut early, none) = track.subscribe(f64::NEG_INFINITY);
        assert!(none.is_none(), "nothing has ended yet");
        track.ended("s1");
        let heard = early
            .try_recv()
            .expect("the early subscriber hears the end");
        assert_eq!(heard.last, Some(ENDED));
        let (_, mut late, last) = track.subscribe(f64::NEG_INFINITY);
        let last = last.expect("the late subscriber is told the walk's end");
        assert_eq!(last.last, Some(ENDED));
        assert_eq!(last.text, heard.text);
        assert!(late.try_recv().is_err(), "and it is not sent twice");
    }
}
