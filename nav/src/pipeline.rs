//! The one streaming pipeline: samples in, estimates out, constant memory.
//!
//! Batch processing pushes a whole file and calls [`Pipeline::finish`]; live tracking pushes
//! each batch as it arrives. Both run exactly this code, so they cannot drift apart. The only
//! buffering is the first standstill (at most `max_alignment_s`, replayed once aligned), half a
//! detector window, and with `smoothing` on one segment of at most
//! [`crate::smoother::MAX_SEGMENT`] samples.

use crate::align::{Aligner, Alignment};
use crate::config::{Config, GyroBiasInit};
use crate::earth::{earth_rate_ned, gravity_ned};
use crate::ekf::{Cov, Ekf, ProcessNoise, idx};
use crate::error::Error;
pub use crate::estimate::{Estimate, Footfall, Stance};
use crate::imu::ImuSample;
use crate::mechanization::{Mechanization, NavState, rotation_increment};
use crate::rotation::Rotation;
pub use crate::sink::Sink;
pub use crate::smoother::Segment;
use crate::smoother::{MAX_SEGMENT, Record, Smoother};
use crate::zupt::{Calibration, Decision, Detector};
use nalgebra::{Matrix3, Vector3};

/// A stance that starts within this time of the previous one's end continues the same step:
/// no foot swings through a stride that fast [s]. The detector flickers at the edges of a
/// stance, and a foot that rolls in stance, or a swing whose statistic dips, breaks one
/// stance into two. On the development set such breaks last 0.11–0.18 s (SensorConnect 31 at
/// 21.3 s, 0.11 s with the foot turning at 0.7 rad/s at most: one step counted twice, 34
/// strides for 33; OpenShoe's loops 2, 33 and 38, three more), while the shortest gap between
/// the stances of two real steps is 0.32 s (VICON's shuffling trial 2017-11-22-11-28-39; a
/// running stride's is 0.45 s and more). 0.1 s let those breaks through as steps.
/// SensorConnect 43's 0.24 s gap near its end, before a stance of 0.05 s, stays a step:
/// nothing in the signal says which it is.
const MIN_SWING_S: f64 = 0.2;

/// Watches a turning platform through the walk: in the still core of every stance the gyro's
/// y axis reads the platform's rate, so a change of its sign from one stance to the next is a
/// reversal (back and forth, paper §3.3) and the time between two reversals is one sweep. The
/// edges of a stance are left out: there the foot pitches about the same axis.
#[derive(Debug, Clone, Default)]
struct PlatformWatch {
    rate: f64,
    sign: f64,
    last_flip: Option<f64>,
    flips: u64,
    sweep_sum: f64,
    sweeps: u64,
    /// The current stance's core: Σ ω_y, count, and the time of its first sample.
    sum: f64,
    n: u32,
    t0: f64,
    /// Σ |ω_y − b̂_y| over the stance cores, and their count: the platform's rate without the
    /// gyro's y bias, which the filter estimates as the walk goes.
    rate_sum: f64,
    rate_n: u64,
}

impl PlatformWatch {
    fn core_sample(&mut self, t: f64, wy: f64) {
        if self.n == 0 {
            self.t0 = t;
        }
        self.sum += wy;
        self.n += 1;
    }

    fn stance_end(&mut self, t: f64, bias_y: f64) {
        // A few samples of a still foot, or the stance says nothing.
        const MIN_CORE: u32 = 5;
        let (n, sum, t0) = (self.n, self.sum, self.t0);
        self.n = 0;
        self.sum = 0.0;
        if n < MIN_CORE {
            return;
        }
        let wy = sum / n as f64;
        if wy.abs() < 0.5 * self.rate {
            // Mid-reversal, or the platform stopped.
            return;
        }
        self.rate_sum += (wy - bias_y).abs();
        self.rate_n += 1;
        let t = 0.5 * (t0 + t);
        let sign = wy.signum();
        if self.sign != 0.0 && sign != self.sign {
            if let Some(last) = self.last_flip {
                self.sweep_sum += t - last;
                self.sweeps += 1;
            }
            self.last_flip = Some(t);
            self.flips += 1;
        }
        self.sign = sign;
    }

    /// What the walk showed: back and forth once a reversal was seen (with the sweep measured
    /// once two were), else continuous.
    fn rotation(&self) -> Rotation {
        let rate = if self.rate_n > 0 {
            self.rate_sum / self.rate_n as f64
        } else {
            self.rate
        };
        if self.flips == 0 {
            return Rotation::Continuous { rate_rad_s: rate };
        }
        let span = if self.sweeps > 0 {
            rate * self.sweep_sum / self.sweeps as f64
        } else {
            f64::NAN
        };
        Rotation::BackAndForth {
            rate_rad_s: rate,
            span_rad: span,
        }
    }
}

/// Gathers the gyro readings of a stance's still core for a zero-angular-rate update (field
/// note 10): a fixed IMU's vertical gyro bias is otherwise never corrected after the first
/// standstill (field note 1), and every stance and later standstill measures it.
#[derive(Debug, Clone)]
struct RateWatch {
    /// Σ (ω − b̂_g − ω_ie) over the core so far, and its count.
    sum: Vector3<f64>,
    n: u32,
    /// Samples of one measurement: a long standstill gives one per this many.
    chunk: u32,
    /// Fewest core samples that make a measurement.
    min: u32,
    /// White-noise variance of one sample [rad²/s²], and the variance of the foot's own
    /// turning in a stance core, which no averaging removes.
    white: f64,
    motion: f64,
    /// See `FilterConfig::stance_rate_gate`.
    gate: f64,
}

/// A long standstill gives a zero-angular-rate measurement every this long [s] …
const RATE_CHUNK_S: f64 = 1.0;
/// … and a stance core shorter than this none [s] (a few samples say nothing).
const RATE_MIN_S: f64 = 0.05;

impl RateWatch {
    /// The measurement gathered, if enough of it; starts the next.
    fn take(&mut self) -> Option<(Vector3<f64>, Matrix3<f64>)> {
        let (sum, n) = (self.sum, self.n);
        self.sum = Vector3::zeros();
        self.n = 0;
        (n >= self.min).then(|| {
            let r = self.white / n as f64 + self.motion;
            (sum / n as f64, Matrix3::identity() * r)
        })
    }
}

/// Gyro saturation. A MEMS gyro's output stops at its range (±300 to ±2000 °/s by model and
/// setting), and a foot's swing exceeds the smaller ones: on the development set the GX3-25
/// of most VICON trials stops at 526 °/s and the GX5-25 at 500 °/s about the foot's lateral
/// axis, for up to 150 ms of a fast stride. The attitude then lags the foot by what the clipped
/// part would have added (several degrees a stride), and the next ZUPT, which sees it as tilt,
/// would charge it to the gyro bias: SensorConnect 35's y bias ran to −5 °/s. A clipped sample
/// is one within 4 % (`CLIP_FLAG`) of the ceiling the axis keeps hitting and holding (see
/// [`Plateaus`]). Such a sample adds attitude noise for the rate it may have missed, so the
/// ZUPT corrects the attitude instead.
#[derive(Debug, Clone, Default)]
struct ClipWatch {
    /// Per axis: the plateaus seen (see [`Plateaus`]).
    axes: [Plateaus; 3],
    /// See `FilterConfig::clipped_rate_error`.
    error: f64,
}

/// Where one gyro axis has held its output flat at a high rate, and so the ceiling it clips
/// at. A run of samples within `CLIP_BAND` of its first one for `CLIP_HOLD_S` is a plateau (a
/// smooth swing peak is a point); its samples are counted at their level, among up to
/// `CLIP_LEVELS` levels. The ceiling is the highest level that
/// - has `CLIP_HITS` held samples;
/// - no sample has passed by more than `CLIP_OVER`: a clipped output cannot go far beyond its
///   range. A gyro that does not clip (OpenShoe's GX2 at 250 Hz) is flat for 3–5 samples at
///   the top of many of its swings, at levels from 4.5 to 6.7 rad/s about x, and goes past
///   them to 7.5 in other strides;
/// - is held whenever it is reached: at least one in `CLIP_NEAR_SHARE` of the samples from
///   `CLIP_FLAG` of it up is held. The simulator's strides, all alike, reach the same peak in
///   every stride, but hold it (two samples astride it) in one of forty, about one in
///   forty-five of the samples near it.
///
/// Not simply the largest rate seen (as this watch had it before): a sensor's compensated
/// output (the GX5-25's `estAngularRate`, SensorConnect 43) mixes the axes after the clip, so
/// it holds its ceiling at 8.75–8.78 rad/s about y and passes it by up to 1.3 % in a few
/// single samples, a maximum its plateaus never reach, and its clipping went unseen.
#[derive(Debug, Clone, Copy, Default)]
struct Plateaus {
    /// The current run: its first rate [rad/s] and how long the output has stayed within
    /// `CLIP_BAND` of it [s].
    run: f64,
    held: f64,
    /// The largest |ω| seen [rad/s].
    max: f64,
    /// The levels seen; a new one replaces the least held.
    levels: [Level; CLIP_LEVELS],
}

/// A plateau level [rad/s], with its held samples and the samples from `CLIP_FLAG` of it up
/// (held or not).
#[derive(Debug, Clone, Copy, Default)]
struct Level {
    rate: f64,
    held: u32,
    near: u32,
}

impl Plateaus {
    /// Take one sample's |ω| [rad/s]; returns the ceiling, once there is one, for a sample
    /// that could be at it.
    fn push(&mut self, r: f64, dt: f64) -> Option<f64> {
        if (r - self.run).abs() <= CLIP_BAND * self.run {
            self.held += dt;
        } else {
            self.run = r;
            self.held = 0.0;
        }
        self.max = self.max.max(r);
        // Below any ceiling's flag level nothing is counted and no caller flags the sample:
        // most samples of a walk end here.
        if r < CLIP_FLAG * CLIP_MIN_RATE {
            return None;
        }
        for l in &mut self.levels {
            if r >= CLIP_FLAG * l.rate {
                l.near += 1;
            }
        }
        if self.held >= CLIP_HOLD_S && r > CLIP_MIN_RATE {
            match self
                .levels
                .iter_mut()
                .find(|l| (r - l.rate).abs() <= CLIP_LEVEL_BAND * l.rate)
            {
                Some(l) => l.held += 1,
                None => {
                    let least = self
                        .levels
                        .iter_mut()
                        .min_by_key(|l| l.held)
                        .expect("CLIP_LEVELS > 0");
                    *least = Level {
                        rate: r,
                        held: 1,
                        near: 1,
                    };
                }
            }
        }
        let max = self.max;
        self.levels
            .iter()
            .filter(|l| {
                l.held >= CLIP_HITS
                    && (1.0 + CLIP_OVER) * l.rate >= max
                    && l.held * CLIP_NEAR_SHARE >= l.near
            })
            .map(|l| l.rate)
            .reduce(f64::max)
    }
}

/// How far above its ceiling a clipped output may still read (the GX5-25's compensated
/// output: 1.3 %).
const CLIP_OVER: f64 = 0.02;
/// A ceiling is held in at least one in this many of the samples near it.
const CLIP_NEAR_SHARE: u32 = 4;
/// A held sample counts at a level this close to it: one plateau drifts by 0.3–0.5 % (the
/// GX5-25's scaled output, SensorConnect 35, from 8.70 to 8.73 rad/s and back), and its
/// samples are one level's.
const CLIP_LEVEL_BAND: f64 = 0.01;

/// Plateau levels kept per axis (see [`Plateaus`]): the ceiling and a few outliers.
const CLIP_LEVELS: usize = 4;

/// Held samples that make a level a ceiling (see [`Plateaus`]) …
const CLIP_HITS: u32 = 10;
/// … a plateau staying within this share of its first sample (a clipped output holds its
/// value to 0.1–0.2 %) …
const CLIP_BAND: f64 = 0.003;
/// … for at least this long [s] (two samples at 200–250 Hz, three at 400 Hz): a clipped
/// output stays flat for tens of milliseconds, while a smooth peak leaves the band at once
/// (15 ms misses most of the VICON trials' clipping).
const CLIP_HOLD_S: f64 = 0.0075;
/// … and a sample this close to the ceiling is taken as clipped: the output's last few
/// samples before it flattens are already short of the true rate (0.96: 0.98–0.92 give the
/// same figures within 3 cm on the development set, 0.99 misses most of SensorConnect 35's).
const CLIP_FLAG: f64 = 0.96;
/// … above a rate no gyro's range is below [rad/s] (229 °/s; the smallest common range is
/// ±250–300 °/s).
const CLIP_MIN_RATE: f64 = 4.0;

impl ClipWatch {
    /// Attitude noise variance this sample adds about each sensor axis [rad²]: for a clipped
    /// axis, `error` times the angle the sample turned (`w` the bias-corrected mean rate over
    /// `dt`), squared.
    fn noise(&mut self, gyro: &Vector3<f64>, w: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let mut q = Vector3::zeros();
        for i in 0..3 {
            let r = gyro[i].abs();
            if let Some(ceiling) = self.axes[i].push(r, dt)
                && r >= CLIP_FLAG * ceiling
            {
                let e = self.error * w[i] * dt;
                q[i] = e * e;
            }
        }
        q
    }
}

/// The stance samples one ZUPT may stand for at sample interval `dt`: as many as fit in
/// `interval` (a thousandth of a sample's slack for the rounding of `interval / dt`), at least
/// one.
fn zupt_every(interval: f64, dt: f64) -> u32 {
    let n = (interval / dt + 1e-3).floor();
    if n.is_finite() && n >= 1.0 {
        n.min(1000.0) as u32
    } else {
        1
    }
}

#[derive(Debug, Clone)]
struct Runner {
    mech: Mechanization,
    nav: NavState,
    ekf: Ekf,
    accel_bias: Vector3<f64>,
    gyro_bias: Vector3<f64>,
    detector: Detector,
    prev: Option<ImuSample>,
    in_stance: bool,
    stance_start: f64,
    last_stance_end: f64,
    footfall_done: bool,
    steps: u64,
    min_stance_s: f64,
    /// See `FilterConfig::zupt_gate` (0 is off).
    zupt_gate: f64,
    /// The detector's current run of stance samples: when it began, and whether it has been
    /// admitted (see [`Runner::admit`]).
    run_start: Option<f64>,
    run_admitted: bool,
    /// A ZUPT at least every this many stance samples (`FilterConfig::zupt_interval_s`) …
    zupt_every: u32,
    /// … and the admitted stance samples since the last one (this one included).
    zupt_owed: u32,
    last_statistic: f64,
    platform: Option<PlatformWatch>,
    smoother: Option<Smoother>,
    /// Samples in the smoother's current segment, counted with or without a smoother: the
    /// covariance is settled at each segment's first sample either way (see `Ekf::defer`), so
    /// that smoothing never changes the forward filter's rounding.
    segment_len: usize,
    zaru: Option<RateWatch>,
    clip: Option<ClipWatch>,
}

#[derive(Debug, Clone)]
enum Phase {
    Aligning(Aligner),
    Running(Box<Runner>),
    /// The stream has ended; the runner is kept for its final estimate.
    Finished(Option<Box<Runner>>),
}

#[derive(Debug, Clone)]
pub struct Pipeline {
    cfg: Config,
    phase: Phase,
    alignment: Option<Alignment>,
    last_t: Option<f64>,
    /// Samples accepted so far.
    samples: u64,
}

impl Pipeline {
    pub fn new(cfg: Config) -> Result<Self, Error> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            phase: Phase::Aligning(Aligner::new()),
            alignment: None,
            last_t: None,
            samples: 0,
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The alignment, once the first standstill is over.
    pub fn alignment(&self) -> Option<&Alignment> {
        self.alignment.as_ref()
    }

    /// Samples accepted so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Feed one sample. Samples must be finite and strictly increasing in time; a sample that
    /// is not is refused with an error and changes nothing.
    pub fn push(&mut self, s: ImuSample, sink: &mut impl Sink) -> Result<(), Error> {
        let index = self.samples;
        if !s.is_finite() {
            return Err(Error::BadSample {
                index,
                t: s.t,
                reason: "a value is not a finite number".into(),
            });
        }
        if let Some(last) = self.last_t {
            if s.t <= last {
                return Err(Error::BadSample {
                    index,
                    t: s.t,
                    reason: format!("time does not increase (previous sample at {last} s)"),
                });
            }
            if s.t - last > self.cfg.max_gap_s {
                return Err(Error::BadSample {
                    index,
                    t: s.t,
                    reason: format!(
                        "a gap of {:.3} s after the sample at {last:.3} s, longer than the {} s the strapdown can bridge",
                        s.t - last,
                        self.cfg.max_gap_s
                    ),
                });
            }
        }
        match &mut self.phase {
            Phase::Finished(_) => {
                return Err(Error::Config {
                    name: "pipeline",
                    reason: "already finished".into(),
                });
            }
            Phase::Aligning(aligner) => {
                if aligner.push(s, &self.cfg) {
                    self.start_running(sink)?;
                }
            }
            Phase::Running(r) => {
                if let Some(d) = r.detector.push(s) {
                    r.process(d, sink)?;
                }
            }
        }
        self.last_t = Some(s.t);
        self.samples += 1;
        Ok(())
    }

    /// Feed a slice of samples.
    pub fn push_slice(&mut self, samples: &[ImuSample], sink: &mut impl Sink) -> Result<(), Error> {
        samples.iter().try_for_each(|s| self.push(*s, sink))
    }

    fn start_running(&mut self, sink: &mut impl Sink) -> Result<(), Error> {
        let aligner = match std::mem::replace(&mut self.phase, Phase::Finished(None)) {
            Phase::Aligning(a) => a,
            other => {
                self.phase = other;
                return Ok(());
            }
        };
        let (al, replay) = aligner.finish(&self.cfg)?;
        sink.aligned(&al);
        let mut runner = Box::new(Runner::new(&self.cfg, &al));
        self.alignment = Some(al);
        for s in replay {
            if let Some(d) = runner.detector.push(s) {
                runner.process(d, sink)?;
            }
        }
        self.phase = Phase::Running(runner);
        Ok(())
    }

    /// End of the stream: align if the walk never moved, decide the last samples.
    pub fn finish(&mut self, sink: &mut impl Sink) -> Result<(), Error> {
        if let Phase::Aligning(_) = self.phase {
            if self.samples == 0 {
                return Err(Error::Empty);
            }
            self.start_running(sink)?;
        }
        if let Phase::Running(r) = &mut self.phase {
            let mut pending = Vec::with_capacity(r.detector.window());
            r.detector.flush(|d| pending.push(d));
            for d in pending {
                r.process(d, sink)?;
            }
            if let Some(sm) = &mut r.smoother {
                sm.flush(sink);
            }
            if r.in_stance {
                sink.stance(&Stance {
                    start: r.stance_start,
                    end: r.prev.map_or(r.stance_start, |p| p.t),
                });
            }
        }
        self.phase = match std::mem::replace(&mut self.phase, Phase::Finished(None)) {
            Phase::Running(r) => Phase::Finished(Some(r)),
            other => other,
        };
        Ok(())
    }

    /// How the platform turned: as configured, or for `auto` what the walk showed (a turning
    /// platform seen in the first standstill is continuous until a reversal shows it goes back
    /// and forth; the sweep is measured between reversals). `None` before alignment.
    pub fn rotation(&self) -> Option<Rotation> {
        let al = self.alignment.as_ref()?;
        match &self.phase {
            Phase::Running(r) | Phase::Finished(Some(r)) => Some(
                r.platform
                    .as_ref()
                    .map_or(al.rotation, PlatformWatch::rotation),
            ),
            _ => Some(al.rotation),
        }
    }

    /// The latest estimate of the filter (the final one once finished), if aligned.
    pub fn current(&self) -> Option<Estimate> {
        match &self.phase {
            Phase::Running(r) | Phase::Finished(Some(r)) => r
                .prev
                .map(|p| r.estimate(p.t, r.in_stance, r.last_statistic)),
            _ => None,
        }
    }
}

impl Runner {
    fn new(cfg: &Config, al: &Alignment) -> Self {
        let f = &cfg.filter;
        let mech = Mechanization {
            g_n: gravity_ned(cfg.latitude, cfg.height),
            w_ie_n: if cfg.earth_rate {
                earth_rate_ned(cfg.latitude)
            } else {
                Vector3::zeros()
            },
        };
        let rotating = al.rotation.is_rotating();
        let mut p0 = Cov::zeros();
        let set = |p: &mut Cov, block: usize, sig: Vector3<f64>| {
            for i in 0..3 {
                p[(block + i, block + i)] = sig[i] * sig[i];
            }
        };
        set(&mut p0, idx::P, Vector3::repeat(1e-3));
        set(&mut p0, idx::V, Vector3::repeat(1e-2));
        set(
            &mut p0,
            idx::TH,
            Vector3::new(f.tilt_prior, f.tilt_prior, f.heading_prior),
        );
        set(&mut p0, idx::BA, Vector3::repeat(f.accel_bias_prior));
        // Gyro biases. A fixed IMU's vertical bias is never observed (field note 1), so its
        // starting value is permanent: it comes from the still part of the first standstill, as
        // the paper's does (§4); a rotating IMU then corrects it (§2.2). See `GyroBiasInit`.
        let from_standstill = f.gyro_bias_init == GyroBiasInit::Standstill;
        let (b_g0, sig) = if from_standstill {
            (
                al.gyro_bias,
                al.gyro_bias_sigma.max(f.gyro_bias_standstill_floor),
            )
        } else {
            (Vector3::zeros(), f.gyro_bias_calibrated)
        };
        // The platform axis of a rotating IMU: its standstill mean is the turn itself, so the
        // bias starts at zero with the sensor's specification as its spread.
        let bg = if rotating {
            Vector3::new(sig, f.gyro_bias_prior, sig)
        } else {
            Vector3::repeat(sig)
        };
        let b_g0 = if rotating {
            Vector3::new(b_g0.x, 0.0, b_g0.z)
        } else {
            b_g0
        };
        set(&mut p0, idx::BG, bg);
        let q = ProcessNoise {
            vel: f.accel_noise * f.accel_noise,
            att: {
                // The gyro's own white noise, as the standstill showed it (see
                // `FilterConfig::gyro_noise_measured`); the cap wins over the floor. Not on a
                // turning platform, whose own motion the strapdown does not model (its rate's
                // jitter, its axis off the sensor's y): there the configured figure stands.
                let arw = if f.gyro_noise_measured && !rotating {
                    (al.sigma_g * al.dt.sqrt())
                        .max(f.gyro_noise_floor)
                        .min(f.gyro_noise)
                } else {
                    f.gyro_noise
                };
                arw * arw
            },
            accel_bias: f.accel_bias_walk * f.accel_bias_walk,
            gyro_bias: f.gyro_bias_walk * f.gyro_bias_walk,
        };
        let dc = &cfg.detector;
        let cal = Calibration {
            sigma_a: dc.sigma_a,
            sigma_g: dc.sigma_g,
            g_ref: al.g_ref,
            gyro_offset: al.gyro_bias,
            platform_rate: al.platform_rate,
        };
        Self {
            mech,
            nav: NavState {
                p: Vector3::zeros(),
                v: Vector3::zeros(),
                q: al.q0,
            },
            ekf: Ekf::new(p0, q, f.zupt_sigma),
            accel_bias: Vector3::zeros(),
            gyro_bias: b_g0,
            detector: Detector::new(dc, cal, al.dt),
            prev: None,
            in_stance: false,
            stance_start: al.t_start,
            last_stance_end: f64::NEG_INFINITY,
            footfall_done: false,
            steps: 0,
            min_stance_s: cfg.min_stance_s,
            zupt_gate: f.zupt_gate,
            run_start: None,
            run_admitted: false,
            zupt_every: zupt_every(f.zupt_interval_s, al.dt),
            zupt_owed: 0,
            last_statistic: f64::NAN,
            smoother: cfg.smoothing.then(Smoother::default),
            segment_len: 0,
            // A rotating IMU observes its vertical bias through the turn (paper §2.2), and its
            // stances turn about y: no zero-angular-rate update there.
            zaru: (!rotating && f.stance_rate_sigma > 0.0).then(|| RateWatch {
                sum: Vector3::zeros(),
                n: 0,
                chunk: ((RATE_CHUNK_S / al.dt).round() as u32).max(1),
                min: ((RATE_MIN_S / al.dt).round() as u32).max(1),
                white: al.sigma_g * al.sigma_g,
                motion: f.stance_rate_sigma * f.stance_rate_sigma,
                gate: f.stance_rate_gate,
            }),
            clip: (f.clipped_rate_error > 0.0).then(|| ClipWatch {
                error: f.clipped_rate_error,
                ..ClipWatch::default()
            }),
            platform: (rotating && al.rotation_detected == Some(true)).then(|| PlatformWatch {
                rate: al.platform_rate,
                ..PlatformWatch::default()
            }),
        }
    }

    fn estimate(&self, t: f64, stationary: bool, zupt_statistic: f64) -> Estimate {
        let sigmas = self.ekf.bias_sigmas();
        Estimate {
            t,
            zupt_statistic,
            p: self.nav.p,
            v: self.nav.v,
            q: self.nav.q,
            stationary,
            steps: self.steps,
            accel_bias: self.accel_bias,
            accel_bias_sigma: sigmas.0,
            gyro_bias: self.gyro_bias,
            gyro_bias_sigma: sigmas.1,
        }
    }

    fn process(&mut self, d: Decision, sink: &mut impl Sink) -> Result<(), Error> {
        let s = d.sample;
        let mut transition = None;
        let mut extra_att = None;
        if let Some(prev) = self.prev {
            let dt = s.t - prev.t;
            let f = (prev.accel + s.accel) * 0.5 - self.accel_bias;
            let phi = rotation_increment(
                &(prev.gyro - self.gyro_bias),
                &(s.gyro - self.gyro_bias),
                dt,
            );
            let terms = self.mech.step(&mut self.nav, &f, &phi, dt);
            // In a swing `P` is read by nothing until the next stance (a ZUPT, the gate, a
            // zero-angular-rate update, the smoother's first sample of a segment, a clipped
            // gyro's noise: each propagates what is pending first), so its propagation is
            // deferred there and made once over several steps (see `Ekf::defer`).
            if d.stance {
                self.ekf.predict(&terms, dt);
            } else {
                self.ekf.defer(&terms, dt);
            }
            if let Some(clip) = &mut self.clip {
                let w = (prev.gyro + s.gyro) * 0.5 - self.gyro_bias;
                let q_b = clip.noise(&s.gyro, &w, dt);
                if q_b != Vector3::zeros() {
                    let q_n = terms.c_nb * Matrix3::from_diagonal(&q_b) * terms.c_nb.transpose();
                    let mut th = self.ekf.p_mut().fixed_view_mut::<3, 3>(idx::TH, idx::TH);
                    th += q_n;
                    extra_att = Some(q_n);
                }
            }
            transition = Some((terms, dt));
        }
        // What the smoother needs of the prior, before the update changes it (`P`, 225
        // numbers, only where the smoother asks for it: a segment's first sample).
        if self.segment_len == 0 {
            self.ekf.settle();
        }
        let prior = self.smoother.as_ref().map(|sm| {
            let p = sm
                .needs_prior_cov(transition.is_some())
                .then(|| Box::new(*self.ekf.p()));
            (self.nav, self.accel_bias, self.gyro_bias, p)
        });
        let mut updates = [None, None];
        // Trust a ZUPT less the more motion the detector saw (see `DetectorConfig`).
        let scale = (d.statistic / d.full_weight_below).max(1.0);
        let admitted_before = self.run_admitted;
        let stance = self.admit(d.stance, scale, s.t);
        self.zupt_owed = if stance { self.zupt_owed + 1 } else { 0 };
        // A stance's first ZUPT at once; then one for every `zupt_every` samples, its variance
        // divided by the samples it stands for (see `FilterConfig::zupt_interval_s`).
        if stance && (!admitted_before || self.zupt_owed >= self.zupt_every) {
            let n = f64::from(self.zupt_owed);
            self.zupt_owed = 0;
            let u = self.ekf.zupt_weighted(&self.nav.v, scale / n, s.t)?;
            let dx = u.dx;
            // Only the smoother reads an update again (its 500 bytes are not copied for nothing).
            if prior.is_some() {
                updates[0] = Some(*u);
            }
            self.correct(&dx);
        }
        if stance
            && let Some(w) = &mut self.platform
            && d.statistic < d.full_weight_below
        {
            w.core_sample(s.t, s.gyro.y);
        }
        if let Some(z) = &mut self.zaru {
            if stance && d.statistic < d.full_weight_below {
                // A still foot turns with the Earth: that is not bias.
                let w_ie_b = self.nav.q.inverse() * self.mech.w_ie_n;
                z.sum += s.gyro - self.gyro_bias - w_ie_b;
                z.n += 1;
            }
            // A measurement at the end of each stance, and every `chunk` samples of a long one.
            if (!stance || z.n >= z.chunk)
                && let Some((y, r)) = z.take()
            {
                // Gate: the innovation's Mahalanobis distance, S = P_bg + R.
                let s_bg = self.ekf.p().fixed_view::<3, 3>(idx::BG, idx::BG) + r;
                let d2 = s_bg
                    .try_inverse()
                    .map_or(f64::INFINITY, |si| (y.transpose() * si * y)[0]);
                if d2 <= z.gate * z.gate {
                    // `take` gives an isotropic R: its diagonal is all of it.
                    let u = self.ekf.zaru(&y, &r.diagonal(), s.t)?;
                    let dx = u.dx;
                    if prior.is_some() {
                        updates[1] = Some(*u);
                    }
                    self.correct(&dx);
                }
            }
        }
        if !(self
            .nav
            .p
            .iter()
            .chain(self.nav.v.iter())
            .all(|x| x.is_finite())
            && self.nav.q.coords.iter().all(|x| x.is_finite()))
        {
            return Err(Error::Diverged {
                t: s.t,
                what: "the navigation state",
            });
        }
        if self.ekf.has_non_finite() {
            return Err(Error::Diverged {
                t: s.t,
                what: "the covariance",
            });
        }
        self.prev = Some(s);
        // Stance bookkeeping: a footfall once a stance has lasted long enough; flicker at the
        // edges of a stance does not start a new step.
        let mut segment_end = false;
        match (self.in_stance, stance) {
            (false, true) => {
                self.in_stance = true;
                if s.t - self.last_stance_end > MIN_SWING_S
                    || self.steps == 0 && !self.footfall_done
                {
                    self.stance_start = s.t;
                    self.footfall_done = false;
                }
            }
            (true, false) => {
                self.in_stance = false;
                segment_end = true;
                if let Some(w) = &mut self.platform {
                    w.stance_end(s.t, self.gyro_bias.y);
                }
                self.last_stance_end = s.t;
                if self.footfall_done {
                    sink.stance(&Stance {
                        start: self.stance_start,
                        end: s.t,
                    });
                }
            }
            _ => {}
        }
        if self.in_stance && !self.footfall_done && s.t - self.stance_start >= self.min_stance_s {
            self.footfall_done = true;
            let index = self.steps;
            self.steps += 1;
            sink.footfall(&Footfall {
                index,
                t: self.stance_start,
                position: self.nav.p.into(),
            });
        }
        self.last_statistic = d.statistic;
        let est = self.estimate(s.t, stance, d.statistic);
        // Taken at every sample, for the smoother or not, so that it reports one sample's.
        let noise = self.ekf.take_noise();
        match (&mut self.smoother, prior) {
            (Some(sm), Some((nav, accel_bias, gyro_bias, p_prior))) => {
                sm.push(
                    Record {
                        est,
                        p: nav.p,
                        v: nav.v,
                        q: nav.q,
                        accel_bias,
                        gyro_bias,
                        p_prior,
                        transition,
                        noise,
                        extra_att,
                    },
                    &updates,
                );
            }
            _ => sink.estimate(&est),
        }
        self.segment_len += 1;
        if segment_end || self.segment_len >= MAX_SEGMENT {
            self.segment_len = 0;
            if let Some(sm) = &mut self.smoother {
                sm.flush(sink);
            }
        }
        Ok(())
    }

    /// Whether a sample the detector calls a stance gets its ZUPT. A run of stance samples is
    /// admitted at its first sample whose velocity is a plausible zero: the innovation's
    /// Mahalanobis distance `vᵀ S⁻¹ v`, `S = P_vv + R` (with the ZUPT's weighting), within
    /// `zupt_gate` standard deviations (a χ² gate, 3 degrees of freedom), or once the run has
    /// lasted `min_stance_s`, as long as a footfall needs, whatever the velocity says (a foot
    /// that rests that long is at rest, and a velocity that has drifted beyond its covariance
    /// must still be brought back). Once admitted, the rest of the run is. Before that, its
    /// samples are swing: a dip of the statistic in mid-swing, where the foot turns over at
    /// metres a second with little rotation, lasts 20–30 ms (SensorConnect 43's fast strides,
    /// at 1.8 m/s), and a ZUPT there takes a third of the stride away.
    fn admit(&mut self, stance: bool, scale: f64, t: f64) -> bool {
        if !stance {
            self.run_start = None;
            self.run_admitted = false;
            return false;
        }
        let start = *self.run_start.get_or_insert(t);
        if self.run_admitted || self.zupt_gate <= 0.0 || t - start >= self.min_stance_s {
            self.run_admitted = true;
            return true;
        }
        self.run_admitted =
            self.ekf.zupt_distance2(&self.nav.v, scale) <= self.zupt_gate * self.zupt_gate;
        self.run_admitted
    }

    /// Feed the error estimate back into the nominal state (the "reset" of the error-state
    /// filter: δx̂ is then zero again).
    fn correct(&mut self, dx: &crate::ekf::State) {
        use idx::*;
        self.nav.p += dx.fixed_rows::<3>(P);
        self.nav.v += dx.fixed_rows::<3>(V);
        // C_true = (I + [δθ×]) Ĉ: a small rotation in the navigation frame, on the left.
        let dth: Vector3<f64> = dx.fixed_rows::<3>(TH).into_owned();
        self.nav.q =
            crate::attitude::renormalize((crate::attitude::exp(&dth) * self.nav.q).into_inner());
        self.accel_bias += dx.fixed_rows::<3>(BA);
        self.gyro_bias += dx.fixed_rows::<3>(BG);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> impl Strategy<Value = (f64, [f64; 3], [f64; 3])> {
        let v = -1.0e3..1.0e3f64;
        (
            1e-4..0.2f64,
            [v.clone(), v.clone(), v.clone()],
            [v.clone(), v.clone(), v],
        )
    }

    proptest! {
        /// Whatever finite samples arrive, in time order, the pipeline answers with estimates
        /// or a typed error, never a panic, and every estimate it gives is finite.
        #[test]
        fn arbitrary_samples_never_panic(
            still in 0usize..200,
            steps in proptest::collection::vec(sample(), 0..300),
        ) {
            struct Check;
            impl Sink for Check {
                fn estimate(&mut self, e: &Estimate) {
                    assert!(e.p.iter().all(|x| x.is_finite()), "{e:?}");
                }
            }
            let mut p = Pipeline::new(Config::default()).expect("defaults are valid");
            let mut t = 0.0;
            let mut result = Ok(());
            for _ in 0..still {
                t += 0.005;
                result = result.and_then(|_| p.push(ImuSample::new(t, [0.0, 0.0, 9.8], [0.0; 3]), &mut Check));
            }
            for (dt, a, w) in steps {
                t += dt;
                if result.is_err() {
                    break;
                }
                result = p.push(ImuSample::new(t, a, w), &mut Check);
            }
            if result.is_ok() {
                let _ = p.finish(&mut Check);
            }
        }
    }

    /// Strides whose swing peaks at 9 rad/s about y, seen by a gyro whose range is 8.7 rad/s
    /// (500 °/s): the clipped samples of every stride after the first few are attitude noise;
    /// the same strides with a range above their peak, where each peak is reached once, never.
    #[test]
    fn a_clipped_gyro_is_told_from_a_smooth_peak() {
        let dt = 0.005;
        let run = |range: f64, peak_jitter: bool| {
            clipped_samples(dt, |stride, t| {
                // The swing's rate about y as a 0.2 s half-sine, as sharp as the simulator's
                // gait peaks (a 0.4 s half-sine stays within `CLIP_BAND` of its peak for
                // 20 ms, and would count as held); unclipped peaks differ from stride to stride.
                let peak = if peak_jitter {
                    9.0 * (1.0 + 0.02 * ((stride * 7 % 5) as f64 - 2.0))
                } else {
                    9.0
                };
                // Where the samples fall on the swing differs from stride to stride.
                let t = t + (stride * 3 % 7) as f64 / 7.0 * dt;
                (peak * (std::f64::consts::PI * t / 0.2).sin().max(0.0)).min(range)
            })
        };
        let clipped = run(8.7, false);
        assert!(clipped > 100, "clipped: {clipped}");
        let smooth = run(20.0, true);
        assert_eq!(smooth, 0);
        // Every stride alike, as the simulator's: the same peak each time is no ceiling.
        assert_eq!(run(20.0, false), 0);
    }

    /// Flagged samples of a walk of 20 strides of 0.4 s each, whose rate about y is
    /// `stride(i, t)` at `t` into stride `i`.
    fn clipped_samples(dt: f64, stride: impl Fn(usize, f64) -> f64) -> usize {
        let mut c = ClipWatch {
            error: 0.3,
            ..ClipWatch::default()
        };
        let mut flagged = 0;
        for i in 0..20 {
            for k in 0..(0.4 / dt).round() as usize {
                let g = Vector3::new(0.0, stride(i, k as f64 * dt), 0.1);
                if c.noise(&g, &g, dt).y > 0.0 {
                    flagged += 1;
                }
            }
        }
        flagged
    }

    /// SensorConnect 43's compensated output: clipped at 8.77 rad/s, where it holds within
    /// 0.1 %, and read 1 % above that in a single sample of some strides (the axes mixed after
    /// the clip). The largest rate seen is no ceiling the output holds; the plateau is.
    #[test]
    fn a_compensated_output_that_passes_its_ceiling_still_clips() {
        let flagged = clipped_samples(0.004, |i, t| {
            let w = (12.0 * (std::f64::consts::PI * t / 0.2).sin().max(0.0)).min(8.77);
            let spike = i % 3 == 0 && (0.06..0.064).contains(&t);
            if spike {
                8.86
            } else {
                w - 0.001 * (t * 1e3).sin()
            }
        });
        assert!(flagged > 100, "flagged {flagged}");
    }

    /// OpenShoe's GX2, which does not clip: its swings top out flat for a few samples at
    /// levels from 5.4 to 6.7 rad/s (a 0.4 s half-sine stays within `CLIP_BAND` of its peak
    /// for 20 ms), and some strides go on to 7.5. None is a ceiling.
    #[test]
    fn flat_swing_tops_below_the_largest_rate_are_not_clipping() {
        let flagged = clipped_samples(0.004, |i, t| {
            let peak = [5.4, 5.45, 6.7, 5.42, 7.5][i % 5];
            peak * (std::f64::consts::PI * t / 0.4).sin().max(0.0)
        });
        assert_eq!(flagged, 0);
    }

    #[test]
    fn a_zupt_stands_for_the_samples_that_fit_its_interval() {
        // 200, 250, 256 and 400 Hz, 100 Hz and slower, an interval of 0, and a sample interval
        // a hair over a quarter of it (3.9999999999999987 fit), which still counts four.
        for (interval, dt, n) in [
            (0.01, 0.005, 2),
            (0.01, 0.004, 2),
            (0.01, 1.0 / 256.0, 2),
            (0.01, 0.0025, 4),
            (0.01, 0.01, 1),
            (0.01, 0.02, 1),
            (0.0, 0.005, 1),
            (0.01, 0.01 / 4.0 + 1e-18, 4),
        ] {
            assert_eq!(zupt_every(interval, dt), n, "{interval} s at {dt} s");
        }
    }

    /// The velocity variance a stance leaves: a ZUPT every 10 ms, its variance divided by
    /// the two samples it stands for at 200 Hz, pins the velocity as one at every sample does;
    /// the same ZUPTs undivided (emulated by a zupt_sigma √2 larger) leave it looser.
    #[test]
    fn spaced_zupts_pin_the_velocity_as_zupts_at_every_sample_do() {
        // One round of the office walk, ending in a 5 s standstill where P is read.
        let sim = crate::sim::SimConfig {
            rounds: 1,
            final_standstill_s: 5.0,
            rate_hz: 200.0,
            ..crate::sim::SimConfig::default()
        };
        let p_vv = |interval: f64, sigma_scale: f64| {
            let mut cfg = Config::default();
            cfg.filter.zupt_interval_s = interval;
            cfg.filter.zupt_sigma *= sigma_scale;
            let mut p = Pipeline::new(cfg).unwrap();
            for s in crate::sim::Simulator::new(sim.clone()).unwrap() {
                p.push(s.imu, &mut ()).unwrap();
            }
            let Phase::Running(r) = &mut p.phase else {
                panic!("the walk is run")
            };
            let cov = r.ekf.p();
            (0..3).map(|i| cov[(idx::V + i, idx::V + i)]).sum::<f64>()
        };
        let every = p_vv(0.0, 1.0);
        let spaced = p_vv(0.01, 1.0);
        let undivided = p_vv(0.01, std::f64::consts::SQRT_2);
        // Seen: 5.74e-5, 6.53e-5 (the last sample's prediction since its ZUPT in it) and
        // 9.14e-5 m²/s².
        assert!(
            (0.9..1.25).contains(&(spaced / every)),
            "spaced {spaced:e} against every sample's {every:e}"
        );
        assert!(
            undivided / spaced > 1.3,
            "undivided {undivided:e} against divided {spaced:e}"
        );
    }

    #[test]
    fn a_gap_and_time_going_back_are_refused() {
        let mut p = Pipeline::new(Config::default()).unwrap();
        p.push(ImuSample::new(0.0, [0.0, 0.0, 9.8], [0.0; 3]), &mut ())
            .unwrap();
        let back = p.push(ImuSample::new(-1.0, [0.0, 0.0, 9.8], [0.0; 3]), &mut ());
        assert!(
            matches!(back, Err(Error::BadSample { index: 1, .. })),
            "{back:?}"
        );
        let gap = p.push(ImuSample::new(2.0, [0.0, 0.0, 9.8], [0.0; 3]), &mut ());
        assert!(
            matches!(&gap, Err(Error::BadSample { reason, .. }) if reason.contains("gap")),
            "{gap:?}"
        );
        // Refused samples change nothing: the stream goes on.
        p.push(ImuSample::new(0.005, [0.0, 0.0, 9.8], [0.0; 3]), &mut ())
            .unwrap();
        let nan = p.push(
            ImuSample::new(0.01, [f64::NAN, 0.0, 9.8], [0.0; 3]),
            &mut (),
        );
        assert!(nan.is_err());
        p.push(ImuSample::new(0.01, [0.0, 0.0, 9.8], [0.0; 3]), &mut ())
            .unwrap();
    }
}
