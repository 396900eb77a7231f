//! The paper's Table 1 on simulated office walks: each trial walked with the IMU turning
//! (scheme 2 at 6 °/s, the scheme the paper chose, §3.3) and fixed, against the simulated
//! truth (§4, Table 1; the z-bias estimates of Fig. 6 and the tracks of Fig. 7).
//!
//! The two walks of a trial are the same unit with the same seed: the same turn-on biases and
//! the same noise, as the paper walked its two walks back to back with the IMU kept switched
//! on (§3.1). Different trials have different seeds, hence different units.

use super::{DEG, TruthSink, at_site, run};
use nav::config::{Config, GyroBiasInit};
use nav::error::Error;
use nav::metrics::{RefPoint, ReferenceComparison, ReferenceMetrics, WalkAccumulator, WalkMetrics};
use nav::pipeline::{Estimate, Footfall};
use nav::rotation::Rotation;
use nav::sim::{SimConfig, SimMeta, SimSample, Simulator};

pub use super::convergence::BiasPoint;

/// The two ways of walking a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Scheme 2: 360° back and forth at 6 °/s (§3.3).
    Rimu,
    /// The IMU fixed on the foot.
    Fixed,
}

impl Method {
    pub const BOTH: [Method; 2] = [Method::Rimu, Method::Fixed];

    pub fn name(self) -> &'static str {
        match self {
            Method::Rimu => "rimu",
            Method::Fixed => "fixed",
        }
    }

    pub fn rotation(self) -> Rotation {
        match self {
            Method::Rimu => Rotation::BackAndForth {
                rate_rad_s: 6.0 * DEG,
                span_rad: 360.0 * DEG,
            },
            Method::Fixed => Rotation::None,
        }
    }
}

/// The walks' settings. The paper gives the means of its three trials (Table 1: 13.4 min and
/// 458 m with the RIMU, 13.5 min and 470 m without) and "rectangular" office loops walked ten
/// rounds (§3.1); the rest is assumed here.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Trials, seeds 1 to `trials`.
    pub trials: u32,
    /// Rounds of the loop (§3.1: ten).
    pub rounds: u32,
    /// Standing still before the first step [s]: "approximately 1 s" of alignment (§3.1).
    pub standstill_s: f64,
    /// How far apart the points of the tracks and bias series kept for the figures are [s].
    pub series_step_s: f64,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            trials: 3,
            rounds: 10,
            standstill_s: 1.0,
            series_step_s: 0.5,
        }
    }
}

/// The office loop: 15.4 m × 9.4 m with 1.4 m strides gives 46.2 m a round (32 strides), so ten
/// rounds are 462 m, the paper's 458–470 m. Its walkers took 13.4 min for that, 0.57 m/s,
/// about half a brisk walk's pace; the stance is lengthened to 1.85 s (the swing is kept at
/// the simulator's 0.65 s) so that ten rounds take 13.35 min. A slow walk with long stances
/// is what those figures imply; it also gives the fixed IMU's heading the paper's time to
/// drift.
pub fn simulation(setup: &Setup, seed: u64, method: Method) -> SimConfig {
    SimConfig {
        seed,
        rounds: setup.rounds,
        office_length_m: 15.4,
        office_width_m: 9.4,
        stance_s: 1.85,
        initial_standstill_s: setup.standstill_s,
        rotation: method.rotation(),
        ..SimConfig::default()
    }
}

/// The filter: `pednav process`'s defaults (smoothing on, the gyro bias started from the
/// standstill mean, as both of the paper's datasets were, §4), told the platform's scheme, and
/// with ZUPTs alone as the paper's (§2.2): the stances' zero-angular-rate updates, which give
/// a fixed IMU its vertical bias too, are off, so that what is compared is the rotation.
pub fn filter(method: Method) -> Config {
    let mut cfg = Config {
        rotation: method.rotation(),
        smoothing: true,
        ..Config::default()
    };
    cfg.filter.stance_rate_sigma = 0.0;
    // And its configured angle random walk, not the one the standstill measures (pednav's,
    // like the zero-angular-rate update): the paper's filter as these figures were made with.
    cfg.filter.gyro_noise_measured = false;
    debug_assert_eq!(cfg.filter.gyro_bias_init, GyroBiasInit::Standstill);
    cfg
}

/// A point of a track [s, m north, m east].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub t: f64,
    pub north: f64,
    pub east: f64,
}

/// One walk of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkResult {
    pub trial: u32,
    pub seed: u64,
    pub method: Method,
    /// What was simulated (true distance, duration, turn-on biases).
    pub meta: SimMeta,
    /// Metrics from the estimate alone, as `pednav process` gives them.
    pub walk: WalkMetrics,
    /// Against the true track at every sample, without a heading fit (the paper's reference
    /// is aligned with the walk, not fitted to it).
    pub reference: ReferenceMetrics,
    /// Final gyro bias estimate and its 1σ [rad/s], and the true bias at the end.
    pub gyro_bias_rad_s: [f64; 3],
    pub gyro_bias_sigma_rad_s: [f64; 3],
    pub gyro_bias_true_rad_s: [f64; 3],
    /// The estimated and true tracks and the z-bias series, every `series_step_s`.
    pub track: Vec<TrackPoint>,
    pub truth: Vec<TrackPoint>,
    pub bias: Vec<BiasPoint>,
}

struct Series {
    step: f64,
    next_t: f64,
    track: Vec<TrackPoint>,
    truth: Vec<TrackPoint>,
    bias: Vec<BiasPoint>,
    last: Option<(Estimate, [f64; 3])>,
}

impl TruthSink for Series {
    fn estimate(&mut self, e: &Estimate, s: &SimSample) {
        self.last = Some((*e, s.gyro_bias.into()));
        if e.t < self.next_t {
            return;
        }
        self.next_t = e.t + self.step;
        self.track.push(TrackPoint {
            t: e.t,
            north: e.p.x,
            east: e.p.y,
        });
        self.truth.push(TrackPoint {
            t: e.t,
            north: s.position.x,
            east: s.position.y,
        });
        self.bias.push(BiasPoint {
            t: e.t,
            estimate: e.gyro_bias.z,
            sigma: e.gyro_bias_sigma.z,
            truth: s.gyro_bias.z,
        });
    }
}

/// Metric accumulators, the ones `pednav process` runs.
struct Metrics {
    walk: WalkAccumulator,
    reference: ReferenceComparison,
}

impl nav::pipeline::Sink for Metrics {
    fn estimate(&mut self, e: &Estimate) {
        self.walk.estimate(e);
        self.reference.estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        self.walk.footfall(f);
    }
}

/// Walks trial `trial` (seed `trial`) one way.
pub fn run_trial(setup: &Setup, trial: u32, method: Method) -> Result<WalkResult, Error> {
    let seed = u64::from(trial);
    let sim = simulation(setup, seed, method);
    // The reference is the true track at every sample, as `truth.csv` holds it: the same
    // comparison `pednav process --reference truth.csv` makes (a first, cheap pass).
    let simulator = Simulator::new(sim.clone())?;
    let meta = simulator.meta().clone();
    let reference: Vec<RefPoint> = simulator
        .map(|s| RefPoint {
            t: s.imu.t,
            north: s.position.x,
            east: s.position.y,
        })
        .collect();
    let mut series = Series {
        step: setup.series_step_s,
        next_t: f64::NEG_INFINITY,
        track: Vec::new(),
        truth: Vec::new(),
        bias: Vec::new(),
        last: None,
    };
    let mut metrics = Metrics {
        walk: WalkAccumulator::default(),
        reference: ReferenceComparison::new(reference),
    };
    run(
        &sim,
        at_site(&sim, filter(method)),
        &mut series,
        &mut metrics,
    )?;
    let (last, true_bias) = series.last.ok_or(Error::Empty)?;
    let reference = metrics.reference.metrics(false).ok_or(Error::Empty)?;
    Ok(WalkResult {
        trial,
        seed,
        method,
        meta,
        walk: metrics.walk.metrics(),
        reference,
        gyro_bias_rad_s: last.gyro_bias.into(),
        gyro_bias_sigma_rad_s: last.gyro_bias_sigma.into(),
        gyro_bias_true_rad_s: true_bias,
        track: series.track,
        truth: series.truth,
        bias: series.bias,
    })
}

/// Table 1's columns for one walk or averaged over several.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    pub duration_s: f64,
    pub distance_m: f64,
    pub max_pe_north_m: f64,
    pub max_pe_east_m: f64,
    pub rpe_m: f64,
    pub rpe_percent: f64,
    pub mean_hpe_m: f64,
    pub max_hpe_m: f64,
}

impl Row {
    pub fn of(r: &WalkResult) -> Self {
        Self {
            duration_s: r.walk.duration_s,
            distance_m: r.walk.distance_m,
            max_pe_north_m: r.reference.max_pe_north_m,
            max_pe_east_m: r.reference.max_pe_east_m,
            rpe_m: r.walk.rpe_m,
            rpe_percent: r.walk.rpe_percent.unwrap_or(f64::NAN),
            mean_hpe_m: r.reference.mean_hpe_m,
            max_hpe_m: r.reference.max_hpe_m,
        }
    }

    /// The mean of each column (Table 1's MEAN rows).
    pub fn mean<'a>(rows: impl IntoIterator<Item = &'a Row>) -> Self {
        let mut sum = Row::default();
        let mut n = 0.0;
        for r in rows {
            sum.duration_s += r.duration_s;
            sum.distance_m += r.distance_m;
            sum.max_pe_north_m += r.max_pe_north_m;
            sum.max_pe_east_m += r.max_pe_east_m;
            sum.rpe_m += r.rpe_m;
            sum.rpe_percent += r.rpe_percent;
            sum.mean_hpe_m += r.mean_hpe_m;
            sum.max_hpe_m += r.max_hpe_m;
            n += 1.0;
        }
        let n = if n > 0.0 { n } else { f64::NAN };
        Row {
            duration_s: sum.duration_s / n,
            distance_m: sum.distance_m / n,
            max_pe_north_m: sum.max_pe_north_m / n,
            max_pe_east_m: sum.max_pe_east_m / n,
            rpe_m: sum.rpe_m / n,
            rpe_percent: sum.rpe_percent / n,
            mean_hpe_m: sum.mean_hpe_m / n,
            max_hpe_m: sum.max_hpe_m / n,
        }
    }

    /// The paper's "maximum HPE" (§4): computed from the North and East maximum PEs,
    /// `√(max PE_N² + max PE_E²)` (1.9 m and 13.2 m from its MEAN rows), which is at least the
    /// largest HPE of the walk and can exceed it (the two maxima need not coincide).
    pub fn paper_max_hpe_m(&self) -> f64 {
        self.max_pe_north_m.hypot(self.max_pe_east_m)
    }
}

/// How much smaller the RIMU's figure is than the fixed IMU's [%] (§4: "reducing more than
/// 85% of maximum HPE").
pub fn reduction_percent(rimu: f64, fixed: f64) -> f64 {
    100.0 * (1.0 - rimu / fixed)
}
