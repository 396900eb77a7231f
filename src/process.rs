//! The processing job: one walk file in, the navigation core run over it as a stream, the
//! paper's metrics out. `pednav process` runs it on a file; the service will run the same
//! function on an upload, so their metrics cannot differ.

use crate::settings::Settings;
use ingest::{IngestError, Location, ReferencePoint, SampleReader, Warning};
use nav::align::Alignment;
use nav::imu::ImuSample;
use nav::metrics::{RefPoint, ReferenceComparison, WalkAccumulator};
use nav::pipeline::{Estimate, Footfall, Pipeline, Segment, Sink, Stance};
use nav::rotation::Rotation;
use serde::Serialize;
use std::io::BufRead;

/// Why a walk could not be processed.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// The file is malformed; the error names the line or byte.
    #[error("{0}")]
    Ingest(#[from] IngestError),
    /// The samples were read but cannot be navigated (no standstill to align on, …).
    #[error("{0}")]
    Nav(#[from] nav::Error),
    /// The navigation core refused a sample read at `location` (a gap it cannot bridge, …).
    #[error("{location}: {error}")]
    NavAt {
        location: Location,
        error: nav::Error,
    },
    /// A setting the core refuses, or a reference track it cannot use.
    #[error("{0}")]
    Settings(String),
}

/// How the platform turned, as used or detected, in display units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RotationReport {
    /// `none`, `continuous` or `back-and-forth`.
    pub mode: &'static str,
    pub rate_deg_s: Option<f64>,
    pub span_deg: Option<f64>,
    /// `true`/`false` when `auto` looked for a turning platform, `null` when it was configured.
    pub detected: Option<bool>,
}

impl RotationReport {
    fn new(r: &Rotation, detected: Option<bool>) -> Self {
        let (mode, rate, span) = match *r {
            Rotation::None | Rotation::Auto => ("none", None, None),
            Rotation::Continuous { rate_rad_s } => ("continuous", Some(rate_rad_s), None),
            Rotation::BackAndForth {
                rate_rad_s,
                span_rad,
            } => (
                "back-and-forth",
                Some(rate_rad_s),
                span_rad.is_finite().then_some(span_rad),
            ),
        };
        Self {
            mode,
            rate_deg_s: rate.map(f64::to_degrees),
            span_deg: span.map(f64::to_degrees),
            detected,
        }
    }
}

/// What the first standstill gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignmentReport {
    pub t_start: f64,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    /// Specific force magnitude at rest [m/s²].
    pub gravity_measured_m_s2: f64,
    /// Gyro mean over the standstill [°/s] (the platform axis excluded when it turns).
    pub standstill_gyro_mean_deg_s: [f64; 3],
    /// `standstill` or `zero`: where the filter's gyro bias estimate started.
    pub gyro_bias_start: &'static str,
    /// Measured noise at rest, 1σ.
    pub accel_noise_m_s2: f64,
    pub gyro_noise_deg_s: f64,
}

/// What reading the file reported besides the samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IngestReport {
    pub format: String,
    pub accel_unit: String,
    pub gyro_unit: String,
    pub duplicates_dropped: u64,
    pub bytes_skipped: u64,
    pub gaps: u64,
    pub warnings_total: u64,
    /// The first warnings, each naming its line or byte offset.
    pub warnings: Vec<String>,
}

/// The result of processing one walk: `pednav process --json` prints exactly this.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub samples: u64,
    pub duration_s: f64,
    /// Horizontal path length between successive footfalls (paper Table 1).
    pub distance_m: f64,
    /// Return position error: horizontal distance from start to end.
    pub rpe_m: f64,
    pub rpe_percent: Option<f64>,
    /// Whether `rpe_m` is a closed loop's return error (the walk was declared a loop, or a
    /// reference track was given) or only the end point's distance from the start.
    pub closed_loop: bool,
    /// Against the reference track (all `null` without one).
    pub mean_hpe_m: Option<f64>,
    pub max_hpe_m: Option<f64>,
    pub max_pe_north_m: Option<f64>,
    pub max_pe_east_m: Option<f64>,
    pub reference_points: Option<usize>,
    pub heading_fitted: Option<bool>,
    pub heading_fit_deg: Option<f64>,
    /// Final gyro bias estimate and its 1σ [°/s], sensor x, y, z.
    pub gyro_bias_deg_s: [f64; 3],
    pub gyro_bias_sigma_deg_s: [f64; 3],
    /// Final accelerometer bias estimate and its 1σ [m/s²].
    pub accel_bias_m_s2: [f64; 3],
    pub accel_bias_sigma_m_s2: [f64; 3],
    /// Fraction of samples with a zero-velocity update.
    pub zupt_fraction: f64,
    pub steps: u64,
    /// Final position [m], north, east, down from the start.
    pub end_position_m: [f64; 3],
    pub rotation: RotationReport,
    pub alignment: AlignmentReport,
    pub ingest: IngestReport,
}

/// Interpolation needs a reference sorted by time; `read_reference` guarantees it.
fn ref_points(points: &[ReferencePoint]) -> Vec<RefPoint> {
    points
        .iter()
        .map(|p| RefPoint {
            t: p.t,
            north: p.north,
            east: p.east,
        })
        .collect()
}

pub(crate) fn deg3(v: &nav::nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x.to_degrees(), v.y.to_degrees(), v.z.to_degrees()]
}

/// The metric sinks plus the caller's own.
struct Fan<'a, S: Sink> {
    walk: WalkAccumulator,
    reference: Option<ReferenceComparison>,
    user: &'a mut S,
}

impl<S: Sink> Sink for Fan<'_, S> {
    fn aligned(&mut self, a: &Alignment) {
        self.user.aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        self.walk.estimate(e);
        if let Some(r) = &mut self.reference {
            r.estimate(e);
        }
        self.user.estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        self.walk.footfall(f);
        self.user.footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        self.user.stance(s);
    }
}

/// Samples handed from the reading thread to the filter at a time: large enough that the
/// channel costs nothing per sample, small enough that the filter starts at once.
const CHUNK: usize = 4096;
/// The first chunk's samples: the filter waits for it alone, so it is a fraction of a
/// millisecond's parsing (4096 samples were 1.2–1.5 ms of the 10-minute walk's 45 ms).
const FIRST_CHUNK: usize = 512;
/// Chunks in flight: the reader runs at most this far ahead (about 1 MB of samples).
const CHUNKS_AHEAD: usize = 4;

/// What the reading thread hands the filter: samples with where each was read, and the error
/// that ended the input, if one did (after the samples before it).
struct Chunk {
    samples: Vec<(ImuSample, Location)>,
    error: Option<IngestError>,
}

/// One call of the filter's on its sink, as handed to the output's thread.
enum Event {
    Aligned(Box<Alignment>),
    Estimate(Estimate),
    Footfall(Footfall),
    Stance(Stance),
    /// A segment to smooth, whose estimates come here in the order of the calls.
    Segment(Segment),
}

/// Events handed over at a time, unless a segment ends the batch first (about 100 kB of
/// unsmoothed estimates).
const EVENTS: usize = 512;
/// Batches in flight. With smoothing each holds a segment, a stride's samples (about 130 kB;
/// [`nav::smoother::MAX_SEGMENT`] samples, 1.3 MB, at most): enough for the strides the filter
/// runs through while the reading thread parses [`DRAIN_EVERY`] samples.
const BATCHES_AHEAD: usize = 8;
/// Samples the reading thread parses between looks at the events waiting for it.
const DRAIN_EVERY: usize = 256;

/// The filter's sink: every call is handed back to the reading thread in its order, and each
/// segment is smoothed there, so that the filter's thread does only the forward pass, unless
/// the filter has caught up with the reading: a segment that ends while no parsed chunk waits
/// for the filter is smoothed on the filter's thread, which would otherwise wait, and its
/// estimates are handed over in its place. The reading thread parses and smooths, so it is the
/// slower of the two once the filter does little more than the forward pass (callgrind, the
/// 10-minute walk: 429 against 394 million instructions).
struct Relay {
    batch: Vec<Event>,
    /// Chunks parsed and not yet taken by the filter (see [`run`]).
    waiting: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    tx: std::sync::mpsc::SyncSender<Vec<Event>>,
    /// What the reading thread is done with, back for the allocations.
    spent_batches: std::sync::mpsc::Receiver<Vec<Event>>,
    spent_segments: std::sync::mpsc::Receiver<Segment>,
}

impl Relay {
    fn push(&mut self, event: Event) {
        self.batch.push(event);
        if self.batch.len() >= EVENTS {
            self.send();
        }
    }

    /// Hand the batch over, even an empty one: the reading thread may be waiting for word
    /// that the filter has taken a chunk and made room for the next.
    fn send(&mut self) {
        let next = self
            .spent_batches
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(EVENTS));
        let full = std::mem::replace(&mut self.batch, next);
        // Refused only once the reading thread is gone (a panic its join carries on).
        let _ = self.tx.send(full);
    }
}

impl Sink for Relay {
    fn aligned(&mut self, a: &Alignment) {
        self.push(Event::Aligned(Box::new(a.clone())));
    }
    fn estimate(&mut self, e: &Estimate) {
        self.push(Event::Estimate(*e));
    }
    fn footfall(&mut self, f: &Footfall) {
        self.push(Event::Footfall(*f));
    }
    fn stance(&mut self, s: &Stance) {
        self.push(Event::Stance(*s));
    }
    fn segment(&mut self, segment: &mut Segment) {
        if self.waiting.load(std::sync::atomic::Ordering::Relaxed) == 0 {
            // Smoothing empties the segment for the filter's next one.
            segment.smooth(|e| self.push(Event::Estimate(*e)));
            return;
        }
        let spare = self.spent_segments.try_recv().unwrap_or_default();
        self.push(Event::Segment(std::mem::replace(segment, spare)));
        self.send();
    }
}

/// Where the filter's calls go: with smoothing, to the reading thread, which smooths each
/// segment there (see [`Relay`]); without, straight to the output on the filter's own thread,
/// as each estimate would otherwise cross a channel to save the filter nothing (measured 1.02
/// times the wall time for the hour).
enum Here<F> {
    Relay(Relay),
    Direct(F),
}

impl<F: Sink> Sink for Here<F> {
    fn aligned(&mut self, a: &Alignment) {
        match self {
            Here::Relay(r) => r.aligned(a),
            Here::Direct(f) => f.aligned(a),
        }
    }
    fn estimate(&mut self, e: &Estimate) {
        match self {
            Here::Relay(r) => r.estimate(e),
            Here::Direct(f) => f.estimate(e),
        }
    }
    fn footfall(&mut self, ft: &Footfall) {
        match self {
            Here::Relay(r) => r.footfall(ft),
            Here::Direct(f) => f.footfall(ft),
        }
    }
    fn stance(&mut self, s: &Stance) {
        match self {
            Here::Relay(r) => r.stance(s),
            Here::Direct(f) => f.stance(s),
        }
    }
    fn segment(&mut self, s: &mut Segment) {
        match self {
            Here::Relay(r) => r.segment(s),
            Here::Direct(f) => f.segment(s),
        }
    }
}

/// The output's side, on the reading thread: the events the filter hands back, done in order.
struct Output<F: Sink> {
    fan: F,
    events: std::sync::mpsc::Receiver<Vec<Event>>,
    batch_back: std::sync::mpsc::SyncSender<Vec<Event>>,
    segment_back: std::sync::mpsc::SyncSender<Segment>,
}

impl<F: Sink> Output<F> {
    fn handle(&mut self, mut batch: Vec<Event>) {
        for event in batch.drain(..) {
            match event {
                Event::Aligned(a) => self.fan.aligned(&a),
                Event::Estimate(e) => self.fan.estimate(&e),
                Event::Footfall(f) => self.fan.footfall(&f),
                Event::Stance(s) => self.fan.stance(&s),
                Event::Segment(mut segment) => {
                    let fan = &mut self.fan;
                    segment.smooth(|e| fan.estimate(e));
                    // Full when the filter has spares enough: this one is dropped then.
                    let _ = self.segment_back.try_send(segment);
                }
            }
        }
        let _ = self.batch_back.try_send(batch);
    }

    /// Everything waiting, without blocking.
    fn drain(&mut self) {
        while let Ok(batch) = self.events.try_recv() {
            self.handle(batch);
        }
    }

    /// Wait for one batch and do it; `false` once the filter has ended.
    fn wait(&mut self) -> bool {
        match self.events.recv() {
            Ok(batch) => {
                self.handle(batch);
                true
            }
            Err(_) => false,
        }
    }
}

/// Run the pipeline over every sample of `reader`, sending every estimate, footfall and stance
/// to `sink` as it goes, and return the summary. Memory stays flat however long the walk
/// (the reference track, if any, is held whole: it is the caller's to bound).
///
/// Two threads. The forward filter runs on the caller's. The input is read and parsed on the
/// other, a bounded channel ahead of the filter. With smoothing, that thread also smooths each
/// segment the filter hands back (a bounded channel the other way) and does `sink`'s work and
/// the metrics', between chunks of parsing and while the filter has all the chunks it may
/// hold; a segment that ends while the filter has caught up with the parsing is smoothed on
/// the filter's thread instead (see [`Relay`]), so each thread takes what the other cannot
/// (the 10-minute walk: paired wall-time ratio 0.96 over 30 runs, the hour 0.96 over 7).
/// On two cores the wall time is about the slower thread's. An error stops both at the sample
/// it names.
pub fn run<R: BufRead + Send>(
    mut reader: SampleReader<R>,
    settings: &Settings,
    reference: Option<&[ReferencePoint]>,
    sink: &mut (impl Sink + Send),
) -> Result<Summary, ProcessError> {
    let mut pipeline = Pipeline::new(settings.nav_config())?;
    let fan = Fan {
        walk: WalkAccumulator::default(),
        reference: reference.map(|r| ReferenceComparison::new(ref_points(r))),
        user: sink,
    };
    let (mut reader, fan) = std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Chunk>(CHUNKS_AHEAD);
        // Counted up before each chunk is handed over and down as the filter takes it.
        let waiting = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let handed = waiting.clone();
        let (mut here, mut out) = if settings.no_smoothing {
            (Here::Direct(fan), None)
        } else {
            let (events, batches) = std::sync::mpsc::sync_channel::<Vec<Event>>(BATCHES_AHEAD);
            let (batch_back, spent_batches) = std::sync::mpsc::sync_channel(BATCHES_AHEAD);
            let (segment_back, spent_segments) = std::sync::mpsc::sync_channel(BATCHES_AHEAD);
            let relay = Relay {
                batch: Vec::with_capacity(EVENTS),
                waiting: waiting.clone(),
                tx: events,
                spent_batches,
                spent_segments,
            };
            let out = Output {
                fan,
                events: batches,
                batch_back,
                segment_back,
            };
            (Here::Relay(relay), Some(out))
        };
        let producer = scope.spawn(move || {
            // Hand a chunk to the filter; while its channel is full, do the filter's output.
            // `false` once the filter has stopped.
            let hand = move |out: &mut Option<Output<_>>, mut chunk: Chunk| {
                handed.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                loop {
                    let Some(out) = out else {
                        return tx.send(chunk).is_ok();
                    };
                    match tx.try_send(chunk) {
                        Ok(()) => return true,
                        Err(std::sync::mpsc::TrySendError::Full(c)) => {
                            chunk = c;
                            // The filter sends a batch for every chunk it takes, so this wakes.
                            if !out.wait() {
                                return false;
                            }
                        }
                        Err(std::sync::mpsc::TrySendError::Disconnected(_)) => return false,
                    }
                }
            };
            // The first chunk is short, so that the filter starts while the rest is parsed.
            let mut size = FIRST_CHUNK;
            let mut chunk = Vec::with_capacity(size);
            let mut error = None;
            // Not a `for` loop: each sample takes the location the reader gives it.
            while let Some(sample) = reader.next() {
                match sample {
                    Ok(s) => chunk.push((s, reader.last_location())),
                    Err(e) => {
                        error = Some(e);
                        break;
                    }
                }
                if chunk.len() % DRAIN_EVERY == 0
                    && let Some(out) = &mut out
                {
                    out.drain();
                }
                if chunk.len() == size {
                    size = CHUNK;
                    let full = std::mem::replace(&mut chunk, Vec::with_capacity(CHUNK));
                    let samples = Chunk {
                        samples: full,
                        error: None,
                    };
                    if !hand(&mut out, samples) {
                        break;
                    }
                }
            }
            // The last samples, with the error that ended them if one did. The filter stopping
            // first has dropped its receiver; nothing is lost then.
            let last = Chunk {
                samples: chunk,
                error,
            };
            hand(&mut out, last);
            // The filter's loop ends with the input (`hand` holds its sender): then the rest
            // of its output.
            drop(hand);
            let fan = out.map(|mut out| {
                while out.wait() {}
                out.fan
            });
            (reader, fan)
        });
        let mut failed = None;
        'chunks: for chunk in &rx {
            waiting.fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
            if let Here::Relay(relay) = &mut here {
                // Word that there is room for another chunk (see `hand`).
                relay.send();
            }
            for (sample, location) in chunk.samples {
                if let Err(error) = pipeline.push(sample, &mut here) {
                    failed = Some(ProcessError::NavAt { location, error });
                    break 'chunks;
                }
            }
            if let Some(e) = chunk.error {
                failed = Some(e.into());
                break;
            }
        }
        // Dropping `rx` ends a reader waiting to hand a chunk over.
        drop(rx);
        if failed.is_none()
            && let Err(e) = pipeline.finish(&mut here)
        {
            failed = Some(e.into());
        }
        let direct = match here {
            Here::Direct(fan) => Some(fan),
            Here::Relay(mut relay) => {
                // The output's last batch, then (the relay dropped) the end of its input.
                relay.send();
                None
            }
        };
        // A panic on the reading thread is a bug; carry it on here rather than hide it.
        let (mut reader, relayed) = producer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        let fan = direct
            .or(relayed)
            .expect("the output is on one thread or the other");
        match failed {
            None => Ok((reader, fan)),
            Some(e) => {
                // A unit mistake must not be reported as the standstill it hides (the verdict
                // reads on from where the reading thread stopped).
                if let ProcessError::NavAt {
                    error: nav::Error::NoStandstill { .. },
                    ..
                } = e
                    && let Some(verdict) = reader.units_verdict()
                {
                    return Err(verdict.into());
                }
                Err(e)
            }
        }
    })?;
    let warnings: Vec<Warning> = reader.take_warnings();

    let walk = fan.walk.metrics();
    let refm = fan
        .reference
        .as_ref()
        .and_then(|r| r.metrics(settings.fit_heading));
    if reference.is_some() && refm.is_none() {
        return Err(ProcessError::Settings(
            "the reference track has no point inside the walk's time span".into(),
        ));
    }
    let last = pipeline.current().ok_or(nav::Error::Empty)?;
    let al = pipeline.alignment().ok_or(nav::Error::Empty)?;
    let stats = reader.stats();
    let (accel_unit, gyro_unit) = reader.units();
    let from_standstill = settings.gyro_bias_start == crate::settings::BiasStart::Standstill;
    Ok(Summary {
        samples: walk.samples,
        duration_s: walk.duration_s,
        distance_m: walk.distance_m,
        rpe_m: walk.rpe_m,
        rpe_percent: walk.rpe_percent,
        closed_loop: settings.closed_loop || reference.is_some(),
        mean_hpe_m: refm.map(|r| r.mean_hpe_m),
        max_hpe_m: refm.map(|r| r.max_hpe_m),
        max_pe_north_m: refm.map(|r| r.max_pe_north_m),
        max_pe_east_m: refm.map(|r| r.max_pe_east_m),
        reference_points: refm.map(|r| r.points),
        heading_fitted: refm.map(|r| r.heading_fitted),
        heading_fit_deg: refm.map(|r| r.heading_fit_deg),
        gyro_bias_deg_s: deg3(&last.gyro_bias),
        gyro_bias_sigma_deg_s: deg3(&last.gyro_bias_sigma),
        accel_bias_m_s2: last.accel_bias.into(),
        accel_bias_sigma_m_s2: last.accel_bias_sigma.into(),
        zupt_fraction: walk.zupt_fraction,
        steps: walk.steps,
        end_position_m: walk.end_position,
        rotation: RotationReport::new(
            &pipeline.rotation().unwrap_or(al.rotation),
            al.rotation_detected,
        ),
        alignment: AlignmentReport {
            t_start: al.t_start,
            duration_s: al.t_end - al.t_start,
            sample_rate_hz: 1.0 / al.dt,
            gravity_measured_m_s2: al.g_ref,
            standstill_gyro_mean_deg_s: deg3(&al.gyro_bias),
            gyro_bias_start: if from_standstill {
                "standstill"
            } else {
                "zero"
            },
            accel_noise_m_s2: al.sigma_a,
            gyro_noise_deg_s: al.sigma_g.to_degrees(),
        },
        ingest: IngestReport {
            format: reader.format().name().to_string(),
            accel_unit: accel_unit.name().to_string(),
            gyro_unit: gyro_unit.name().to_string(),
            duplicates_dropped: stats.duplicates_dropped,
            bytes_skipped: stats.bytes_skipped,
            gaps: stats.gaps,
            warnings_total: stats.warnings_total,
            warnings: warnings.iter().map(|w| w.to_string()).collect(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ingest::IngestOptions;

    /// Counts the estimates it is sent.
    #[derive(Default)]
    struct Count(u64);

    impl Sink for Count {
        fn estimate(&mut self, _e: &Estimate) {
            self.0 += 1;
        }
    }

    /// `rows` rows of a sensor standing still at 200 Hz from `first`, canonical CSV.
    fn standing(first: usize, rows: usize) -> String {
        (first..first + rows)
            .map(|i| format!("{:.3},0.01,-0.02,9.81,0.001,0,0.002\n", i as f64 * 0.005))
            .collect()
    }

    fn run_csv(csv: &str) -> (Result<Summary, ProcessError>, u64) {
        let reader = SampleReader::new(csv.as_bytes(), &IngestOptions::default()).unwrap();
        let mut count = Count::default();
        let result = run(reader, &Settings::default(), None, &mut count);
        (result, count.0)
    }

    /// The reading thread runs chunks ahead of the filter: a bad row several chunks in is
    /// still reported at its own line, and only after every sample before it was filtered.
    #[test]
    fn a_bad_row_chunks_in_is_reported_at_its_line_after_the_samples_before_it() {
        let good = 3 * CHUNK + 17;
        let header = "t,ax,ay,az,gx,gy,gz\n";
        let whole = format!("{header}{}", standing(0, good));
        let (ok, _) = run_csv(&whole);
        assert_eq!(
            ok.expect("the good rows alone process").samples,
            good as u64
        );
        // What the filter gives for the good rows fed one by one, unfinished (as a walk that
        // fails is left).
        let mut sequential = Count::default();
        let mut pipeline = Pipeline::new(Settings::default().nav_config()).unwrap();
        let reader = SampleReader::new(whole.as_bytes(), &IngestOptions::default()).unwrap();
        for sample in reader {
            pipeline.push(sample.unwrap(), &mut sequential).unwrap();
        }

        let bad = format!(
            "{header}{}x,1,2,3,4,5,6\n{}",
            standing(0, good),
            standing(good, 50)
        );
        let (err, before) = run_csv(&bad);
        match err {
            Err(ProcessError::Ingest(e)) => {
                assert_eq!(e.location, Location::Line(good as u64 + 2), "{e}");
            }
            other => panic!("expected the bad row's error, got {other:?}"),
        }
        assert_eq!(
            before, sequential.0,
            "every sample before the bad row reached the filter"
        );
    }

    /// Every call a sink gets, in order.
    #[derive(Default, Debug, PartialEq)]
    struct Calls(Vec<String>);

    impl Sink for Calls {
        fn aligned(&mut self, a: &Alignment) {
            self.0.push(format!("aligned {a:?}"));
        }
        fn estimate(&mut self, e: &Estimate) {
            self.0.push(format!("estimate {e:?}"));
        }
        fn footfall(&mut self, f: &Footfall) {
            self.0.push(format!("footfall {f:?}"));
        }
        fn stance(&mut self, s: &Stance) {
            self.0.push(format!("stance {s:?}"));
        }
    }

    /// Input that arrives slowly (a pause after every 2 kB read), so that the filter catches up
    /// with the parsing at every chunk and smooths its segments on its own thread.
    struct Slow<'a> {
        rest: &'a [u8],
        since_pause: usize,
    }

    impl std::io::Read for Slow<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = std::io::BufRead::fill_buf(self)?.len().min(buf.len());
            buf[..n].copy_from_slice(&self.rest[..n]);
            std::io::BufRead::consume(self, n);
            Ok(n)
        }
    }

    impl std::io::BufRead for Slow<'_> {
        fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
            Ok(&self.rest[..self.rest.len().min(2048 - self.since_pause)])
        }
        fn consume(&mut self, n: usize) {
            self.rest = &self.rest[n..];
            self.since_pause += n;
            if self.since_pause >= 2048 {
                std::thread::sleep(std::time::Duration::from_micros(100));
                self.since_pause = 0;
            }
        }
    }

    /// The two threads hand a real walk's calls on in the order the pipeline makes them, and
    /// the segments smoothed on either thread come out as the pipeline smooths them itself:
    /// with smoothing and without, input at full speed and slow, to the last bit.
    #[test]
    fn the_threads_give_the_pipelines_own_calls_in_its_order() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/xio/short_walk.csv");
        let text = std::fs::read(path).unwrap();
        for (no_smoothing, slow) in [(false, false), (false, true), (true, false)] {
            let settings = Settings {
                no_smoothing,
                ..Settings::default()
            };
            let reader = || SampleReader::new(&text[..], &IngestOptions::default()).unwrap();
            let mut threaded = Calls::default();
            let summary = if slow {
                let input = Slow {
                    rest: &text,
                    since_pause: 0,
                };
                let slow = SampleReader::new(input, &IngestOptions::default()).unwrap();
                run(slow, &settings, None, &mut threaded).unwrap()
            } else {
                run(reader(), &settings, None, &mut threaded).unwrap()
            };
            assert!(summary.samples as usize > 2 * CHUNK, "several chunks");

            let mut direct = Calls::default();
            let mut pipeline = Pipeline::new(settings.nav_config()).unwrap();
            for sample in reader() {
                pipeline.push(sample.unwrap(), &mut direct).unwrap();
            }
            pipeline.finish(&mut direct).unwrap();
            assert_eq!(
                threaded.0.len(),
                direct.0.len(),
                "no_smoothing {no_smoothing}, slow {slow}"
            );
            assert!(direct.0.iter().any(|c| c.starts_with("footfall")));
            for (i, (a, b)) in threaded.0.iter().zip(&direct.0).enumerate() {
                assert_eq!(a, b, "call {i}, no_smoothing {no_smoothing}, slow {slow}");
            }
        }
    }

    /// A bad row in the first chunk (the reader has not filled one yet) stops the walk too.
    #[test]
    fn a_bad_row_in_the_first_chunk_is_reported() {
        let csv = format!("t,ax,ay,az,gx,gy,gz\n{}0.5,1,2\n", standing(0, 10));
        match run_csv(&csv).0 {
            Err(ProcessError::Ingest(e)) => assert_eq!(e.location, Location::Line(12), "{e}"),
            other => panic!("expected the short row's error, got {other:?}"),
        }
    }
}
