//! One live walk: its pipeline, where it has got to, the positions so far and the channel its
//! watchers listen on. Socket-free, so the device handler and a rebuild after a restart share
//! it.

use super::protocol::{MAX_BATCH, Position, ServerMsg};
use crate::geo::{Geodetic, LocalFrame};
use crate::jobs::run::JobSettings;
use crate::store::{SessionRow, Store, StoreError};
use nav::imu::ImuSample;
use nav::pipeline::{Estimate, Footfall, Pipeline, Sink};
use std::sync::Arc;
use tokio::sync::{broadcast, watch};

/// Messages a watcher may lag behind before it is dropped.
const WATCH_BUFFER: usize = 1024;
/// Positions per second of walk time while the foot moves, at least.
const MOVING_RATE_HZ: f64 = 10.0;

/// Values per sample row: t, ax, ay, az, gx, gy, gz.
const ROW: usize = 7;

pub struct Live {
    pub id: String,
    pub owner: i64,
    pipeline: Pipeline,
    frame: LocalFrame,
    /// Factors from the declared units to m/s² and rad/s, as ingest applies them.
    accel_si: f64,
    gyro_si: f64,
    /// The last batch stored, and the last sample time in it.
    pub last_seq: i64,
    last_t: Option<f64>,
    emitter: Emitter,
    /// Every position sent so far, for a watcher that joins late.
    pub positions: Vec<Position>,
    /// To the watchers: JSON text of each position, then `ended`.
    pub tx: broadcast::Sender<Arc<str>>,
    /// The connection that feeds the walk; a resume bumps it, and the old one closes.
    pub holder: watch::Sender<u64>,
    /// Why the filter gave up, if it did.
    pub failed: Option<String>,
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
}

/// What a batch did.
#[derive(Debug)]
pub enum Taken {
    /// Stored and run: the positions it gave.
    New(Vec<Position>),
    /// Already stored (a resend after a dropped connection): acknowledged again, not run.
    Repeat,
}

impl Live {
    /// `owner`'s walk with `row`'s settings, at its start.
    pub fn new(row: &SessionRow, owner: i64) -> Result<Self, String> {
        let job: JobSettings = serde_json::from_str(&row.settings)
            .map_err(|e| format!("stored settings unreadable: {e}"))?;
        let mut settings = job.walk.to_settings(false);
        // Live positions are the forward filter's; the stored session is smoothed afterwards
        // if its settings say so.
        settings.nav.smoothing = false;
        let pipeline = Pipeline::new(settings.nav).map_err(|e| e.to_string())?;
        let (tx, _) = broadcast::channel(WATCH_BUFFER);
        let (holder, _) = watch::channel(0);
        Ok(Self {
            id: row.id.clone(),
            owner,
            pipeline,
            frame: LocalFrame::new(Geodetic {
                lat_deg: row.latitude_deg,
                lon_deg: row.longitude_deg,
                height_m: row.height_m,
            }),
            accel_si: job.walk.accel_unit.map_or(1.0, |u| u.to_si()),
            gyro_si: job.walk.gyro_unit.map_or(1.0, |u| u.to_si()),
            last_seq: 0,
            last_t: None,
            emitter: Emitter::default(),
            positions: Vec::new(),
            tx,
            holder,
            failed: None,
        })
    }

    /// The walk so far, rebuilt from its stored batches (after a restart): every batch run
    /// again, its positions kept for watchers, nothing sent.
    pub async fn rebuild(row: &SessionRow, owner: i64, store: &Store) -> Result<Self, String> {
        let mut live = Self::new(row, owner)?;
        let batches = store.batches(&row.id).await.map_err(|e| e.to_string())?;
        for (seq, blob) in batches {
            let rows = decode(&blob);
            live.check(&rows)
                .map_err(|e| format!("stored batch {seq}: {e}"))?;
            live.last_seq = seq;
            live.last_t = rows.last().map(|r| r[0]);
            let positions = live
                .run(&rows)
                .map_err(|e| format!("stored batch {seq}: {e}"))?;
            live.positions.extend(positions);
        }
        Ok(live)
    }

    /// Take batch `seq`: check it, store it (committed before this returns), run it.
    pub async fn take(
        &mut self,
        seq: i64,
        rows: &[Vec<f64>],
        writer: &super::writer::Writer,
    ) -> Result<Taken, Refused> {
        if let Some(reason) = &self.failed {
            return Err(Refused::Fatal(reason.clone()));
        }
        if seq <= self.last_seq && seq >= 1 {
            return Ok(Taken::Repeat);
        }
        if seq != self.last_seq + 1 {
            return Err(Refused::Bad(format!(
                "batch seq {seq} is out of order: the next one is {}",
                self.last_seq + 1
            )));
        }
        self.check(rows).map_err(Refused::Bad)?;
        writer
            .append(&self.id, seq, encode(rows))
            .await
            .map_err(Refused::Store)?;
        self.last_seq = seq;
        self.last_t = rows.last().map(|r| r[0]);
        match self.run(rows) {
            Ok(positions) => {
                self.positions.extend_from_slice(&positions);
                for p in &positions {
                    let _ = self.tx.send(ServerMsg::Position(*p).text().into());
                }
                Ok(Taken::New(positions))
            }
            Err(e) => {
                self.failed = Some(e.clone());
                Err(Refused::Fatal(e))
            }
        }
    }

    /// Rows of seven finite numbers, times increasing from the last batch's: what fails here
    /// never reaches the filter.
    fn check(&self, rows: &[Vec<f64>]) -> Result<(), String> {
        if rows.is_empty() {
            return Err("the batch has no samples".into());
        }
        if rows.len() > MAX_BATCH {
            return Err(format!(
                "the batch has {} samples; at most {MAX_BATCH} are taken at once",
                rows.len()
            ));
        }
        let mut last = self.last_t;
        for (i, r) in rows.iter().enumerate() {
            if r.len() != ROW {
                return Err(format!(
                    "sample {i}: {} values; each is [t, ax, ay, az, gx, gy, gz]",
                    r.len()
                ));
            }
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                return Err(format!("sample {i}: value {j} is not a finite number"));
            }
            if let Some(prev) = last
                && r[0] <= prev
            {
                return Err(format!(
                    "sample {i}: t = {} does not come after the previous sample's {prev}",
                    r[0]
                ));
            }
            last = Some(r[0]);
        }
        Ok(())
    }

    /// Run checked rows through the pipeline; the positions they give.
    fn run(&mut self, rows: &[Vec<f64>]) -> Result<Vec<Position>, String> {
        self.emitter.frame = Some(self.frame);
        for r in rows {
            let s = ImuSample::new(
                r[0],
                [
                    r[1] * self.accel_si,
                    r[2] * self.accel_si,
                    r[3] * self.accel_si,
                ],
                [
                    r[4] * self.gyro_si,
                    r[5] * self.gyro_si,
                    r[6] * self.gyro_si,
                ],
            );
            self.pipeline
                .push(s, &mut self.emitter)
                .map_err(|e| format!("at t = {}: {e}", r[0]))?;
        }
        Ok(std::mem::take(&mut self.emitter.out))
    }

    /// The walk's upload: its batches, read back from the store, as a canonical CSV in the
    /// units `start` declared (numbers written as the shortest text that reads back the same).
    pub async fn upload(&self, store: &Store) -> Result<Vec<u8>, StoreError> {
        use std::fmt::Write;
        let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
        for (_, blob) in store.batches(&self.id).await? {
            for r in decode(&blob) {
                let _ = writeln!(
                    csv,
                    "{},{},{},{},{},{},{}",
                    r[0], r[1], r[2], r[3], r[4], r[5], r[6]
                );
            }
        }
        Ok(csv.into_bytes())
    }
}

/// Rows as little-endian f64 septuples.
fn encode(rows: &[Vec<f64>]) -> Vec<u8> {
    rows.iter()
        .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

fn decode(blob: &[u8]) -> Vec<Vec<f64>> {
    blob.chunks_exact(8 * ROW)
        .map(|c| {
            c.chunks_exact(8)
                .map(|b| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    f64::from_le_bytes(a)
                })
                .collect()
        })
        .collect()
}

/// Picks the positions to send from the pipeline's estimates: the first, one after each
/// footfall, and while the foot moves one every 1/10 s of walk time.
#[derive(Debug, Default)]
struct Emitter {
    frame: Option<LocalFrame>,
    last_sent_t: Option<f64>,
    footfall_pending: bool,
    out: Vec<Position>,
}

impl Sink for Emitter {
    fn estimate(&mut self, e: &Estimate) {
        let due = match self.last_sent_t {
            None => true,
            // A hair under 0.1 s, so sample times that are not exact multiples do not skip one.
            Some(last) => !e.stationary && e.t - last >= 1.0 / MOVING_RATE_HZ - 1e-6,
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
        self.last_sent_t = Some(e.t);
        self.footfall_pending = false;
    }

    fn footfall(&mut self, _f: &Footfall) {
        self.footfall_pending = true;
    }
}
