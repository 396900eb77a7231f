//! The z-gyro bias at rest on a turning platform: its estimate against time and its time to
//! converge (TTC), for the paper's rotation rates (§3.2, Fig. 4) and schemes (§3.3, Fig. 5).
//!
//! The IMU stands still for the whole run with the platform turning from the first sample
//! (§3.1: the platform runs from power-on); only zero-velocity updates aid the filter. The
//! filter is told the scheme (the paper's simulation knew it) and starts its gyro bias
//! estimate at zero with the GX3-25's ±0.2 °/s (§3.1) as its 1σ: the z bias is unknown to it,
//! as the figures' estimates, which start far from the true bias, show.
//!
//! The simulation is consistent: the simulated sensor is exactly the filter's model (white
//! noise and constant turn-on biases, "the true simulated bias" of §3.2) and the filter is told
//! its figures, so that the estimate's error follows the filter's 1σ and a TTC measures the
//! information the rotation gives. The gyro white noise, which sets the time scale, is the one
//! figure fitted to the paper: see [`Setup::gyro_noise_rad_rt_s`].

use super::{DEG, TruthSink, at_site, run};
use nav::config::{Config, GyroBiasInit};
use nav::error::Error;
use nav::pipeline::Estimate;
use nav::rotation::Rotation;
use nav::sim::{ImuErrorModel, SimConfig, SimSample};

/// The filter's bias random walks in the stationary runs [m/s²/√s, rad/s/√s]: the simulated
/// biases are constant, so the filter's walks are a floor that keeps its covariance from
/// collapsing, far below the sensor's in-run stability (`ImuErrorModel::default`).
pub const ACCEL_BIAS_WALK: f64 = 1e-6;
pub const GYRO_BIAS_WALK: f64 = 1e-6 * DEG;

/// The two tolerances the paper reports TTCs for: 0.1 °/s for the rates (§3.2) and 0.01 °/s
/// for the schemes (§3.3). Both are reported for every case.
pub const TOLERANCES_RAD_S: [f64; 2] = [0.1 * DEG, 0.01 * DEG];

/// A convergence that happens this close to the end of the run is not one: the estimate must
/// then stay within the tolerance for at least as long as the quickest convergence the paper
/// reports took (about 100 s, §3.2–3.3).
pub const MIN_HOLD_S: f64 = 100.0;

/// The paper's rates for scheme 1 (§3.2, Fig. 4) [°/s].
pub const RATES_DEG_S: [f64; 3] = [0.6, 1.0, 6.0];

/// The paper's schemes (§3.3, Fig. 5), all at 6 °/s.
pub const SCHEMES: [u8; 5] = [1, 2, 3, 4, 5];
pub const SCHEME_RATE_DEG_S: f64 = 6.0;

/// What the stationary runs share. The paper publishes neither its simulated biases nor its
/// run length; these are the assumptions, each with its reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Length of each run [s]. The slowest TTC the paper reports is about 1000 s (scheme 5,
    /// §3.3), so a run must be longer than that to show it, and `MIN_HOLD_S` longer still.
    pub duration_s: f64,
    /// Runs per case, seeds 1 to `seeds`: the same unit (the biases below) with different
    /// noise. One run's TTC is the last time a noisy estimate left a narrow band, and at
    /// 0.01 °/s it varies thirtyfold from seed to seed (16–500 s, scheme 1): one run cannot
    /// order cases closer than that, so each case reports the median over the seeds, and each
    /// seed. Over 16 seeds the median of scheme 4 was not the slowest of schemes 1–4 in one
    /// of eight disjoint blocks of seeds 1–128; over 32 seeds it was in all four
    /// (docs/paper-reproduction.md).
    pub seeds: u32,
    /// The gyro white noise [rad/s/√Hz], of the simulated sensor and the filter alike. It sets
    /// how long convergence takes, and the paper publishes neither. 0.06 °/√s makes schemes
    /// 1–3 converge to 0.01 °/s in about the paper's 100 s (§3.3). The data sheet's 0.03 °/√s
    /// makes them converge in about 20 s, inside scheme 4's first two 90° sweeps, where
    /// whether scheme 4 comes out slower depends on the sample rate (docs/paper-reproduction.md).
    pub gyro_noise_rad_rt_s: f64,
    /// Sample rate [Hz]. At rest the information about the biases is set by the noise
    /// densities, not the rate: the 1σ curves at 100 and 200 Hz agree to the second, the
    /// TTCs at 0.06 °/√s within the seeds' spread, and the runs take half the time.
    pub rate_hz: f64,
    /// The true turn-on gyro bias [rad/s]. The z bias is inside the GX3-25's ±0.2 °/s (§3.1)
    /// and outside the 0.1 °/s tolerance, so that a start at zero has to converge to meet
    /// even the loose one; the x and y biases make the filter separate three unknowns.
    pub gyro_bias_rad_s: [f64; 3],
    /// Interval of the bias series kept for the figures [s].
    pub series_step_s: f64,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            duration_s: 1800.0,
            seeds: 32,
            gyro_noise_rad_rt_s: 0.06 * DEG,
            rate_hz: 100.0,
            gyro_bias_rad_s: [0.1 * DEG, -0.1 * DEG, 0.15 * DEG],
            series_step_s: 1.0,
        }
    }
}

/// One point of the z-gyro bias series [s, rad/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasPoint {
    pub t: f64,
    pub estimate: f64,
    pub sigma: f64,
    pub truth: f64,
}

/// The result of one stationary run.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub rotation: Rotation,
    pub seed: u64,
    /// Time to converge to each of [`TOLERANCES_RAD_S`] and stay there [s], counted from the
    /// first sample; `None` if the estimate never did (within the run, held `MIN_HOLD_S`).
    pub ttc_s: [Option<f64>; 2],
    /// The same for the filter's own 1σ of the z bias: from when it stays below each
    /// tolerance. At rest the covariance hardly depends on the noise drawn, so this is how
    /// fast the rotation lets the filter gain information, free of the chance that decides
    /// a TTC to 0.01 °/s (docs/paper-reproduction.md, the scheme-4 study).
    pub sigma_below_s: [Option<f64>; 2],
    /// The estimate's error and 1σ at the end of the run [rad/s].
    pub final_error_rad_s: f64,
    pub final_sigma_rad_s: f64,
    pub duration_s: f64,
    pub series: Vec<BiasPoint>,
}

/// The rotations of Fig. 4: scheme 1 at each of the paper's rates.
pub fn rate_cases() -> Vec<Rotation> {
    RATES_DEG_S
        .iter()
        .map(|r| Rotation::Continuous {
            rate_rad_s: r * DEG,
        })
        .collect()
}

/// The rotations of Fig. 5: each scheme at 6 °/s.
pub fn scheme_cases() -> Vec<(u8, Rotation)> {
    SCHEMES
        .iter()
        .filter_map(|&n| Rotation::scheme(n, SCHEME_RATE_DEG_S * DEG).map(|r| (n, r)))
        .collect()
}

/// The simulated sensor of the stationary runs: the GX3-25's turn-on biases (the setup's gyro
/// bias, accelerometer biases drawn per seed) and accelerometer noise, the setup's gyro noise,
/// and nothing the filter does not model: no bias walk, no scale-factor error.
pub fn sensor(setup: &Setup) -> ImuErrorModel {
    ImuErrorModel {
        gyro_bias: Some(setup.gyro_bias_rad_s),
        gyro_noise_density: setup.gyro_noise_rad_rt_s,
        accel_bias_random_walk: 0.0,
        gyro_bias_random_walk: 0.0,
        accel_scale_factor_sigma: 0.0,
        gyro_scale_factor_sigma: 0.0,
        ..ImuErrorModel::default()
    }
}

/// The simulated recording of one case.
pub fn simulation(setup: &Setup, rotation: Rotation, seed: u64) -> SimConfig {
    SimConfig {
        seed,
        rounds: 0,
        initial_standstill_s: setup.duration_s,
        final_standstill_s: 0.0,
        rotation,
        rate_hz: setup.rate_hz,
        errors: sensor(setup),
        ..SimConfig::default()
    }
}

/// The filter of one case: told the scheme and the [`sensor`]'s noise, its bias walks the
/// floor above, its gyro bias started at zero with the sensor's specification as the spread,
/// forward filter only (the figures show a filter's estimate).
pub fn filter(setup: &Setup, rotation: Rotation) -> Config {
    let mut cfg = Config {
        rotation,
        smoothing: false,
        ..Config::default()
    };
    // ZUPTs alone, as the paper's filter (§2.2): see `walks::filter`.
    cfg.filter.stance_rate_sigma = 0.0;
    let sensor = sensor(setup);
    cfg.filter.accel_noise = sensor.accel_noise_density;
    cfg.filter.gyro_noise = sensor.gyro_noise_density;
    // The filter knows its simulated sensor's noise exactly: nothing to measure.
    cfg.filter.gyro_noise_measured = false;
    cfg.filter.accel_bias_walk = ACCEL_BIAS_WALK;
    cfg.filter.gyro_bias_walk = GYRO_BIAS_WALK;
    cfg.filter.gyro_bias_init = GyroBiasInit::Zero;
    cfg.filter.gyro_bias_calibrated = 0.2 * DEG;
    cfg
}

/// Tracks when the error last left each tolerance, and samples the series.
struct Tracker {
    step: f64,
    next_t: f64,
    t0: Option<f64>,
    last_t: f64,
    last_out: [Option<f64>; 2],
    last_sigma_out: [Option<f64>; 2],
    last_error: f64,
    last_sigma: f64,
    series: Vec<BiasPoint>,
}

impl TruthSink for Tracker {
    fn estimate(&mut self, e: &Estimate, truth: &SimSample) {
        let t0 = *self.t0.get_or_insert(e.t);
        let error = e.gyro_bias.z - truth.gyro_bias.z;
        for (k, tol) in TOLERANCES_RAD_S.into_iter().enumerate() {
            if error.abs() > tol {
                self.last_out[k] = Some(e.t - t0);
            }
            if e.gyro_bias_sigma.z >= tol {
                self.last_sigma_out[k] = Some(e.t - t0);
            }
        }
        self.last_t = e.t - t0;
        self.last_error = error;
        self.last_sigma = e.gyro_bias_sigma.z;
        if e.t >= self.next_t {
            self.series.push(BiasPoint {
                t: e.t - t0,
                estimate: e.gyro_bias.z,
                sigma: e.gyro_bias_sigma.z,
                truth: truth.gyro_bias.z,
            });
            self.next_t = e.t + self.step;
        }
    }
}

/// Time to converge from when the error last left the tolerance (the next sample is the
/// first of the run of samples inside it; one sample's difference is ignored).
fn ttc(last_out: Option<f64>, end: f64) -> Option<f64> {
    match last_out {
        None => Some(0.0),
        Some(t) if end - t >= MIN_HOLD_S => Some(t),
        Some(_) => None,
    }
}

/// Runs one stationary case with one seed.
pub fn run_case(setup: &Setup, rotation: Rotation, seed: u64) -> Result<Convergence, Error> {
    run_with(
        setup,
        &simulation(setup, rotation, seed),
        filter(setup, rotation),
    )
}

/// Runs one stationary recording through the filter `cfg` (told the site by [`at_site`]):
/// [`run_case`] with the recording and the filter given, so that a study can vary the
/// settings the paper does not publish (`nav/examples/ttc_sweep.rs`).
pub fn run_with(setup: &Setup, sim: &SimConfig, cfg: Config) -> Result<Convergence, Error> {
    let (rotation, seed) = (sim.rotation, sim.seed);
    let cfg = at_site(sim, cfg);
    let mut tracker = Tracker {
        step: setup.series_step_s,
        next_t: f64::NEG_INFINITY,
        t0: None,
        last_t: 0.0,
        last_out: [None; 2],
        last_sigma_out: [None; 2],
        last_error: f64::NAN,
        last_sigma: f64::NAN,
        series: Vec::new(),
    };
    run(sim, cfg, &mut tracker, &mut ())?;
    let end = tracker.last_t;
    Ok(Convergence {
        rotation,
        seed,
        ttc_s: tracker.last_out.map(|out| ttc(out, end)),
        sigma_below_s: tracker.last_sigma_out.map(|out| ttc(out, end)),
        final_error_rad_s: tracker.last_error,
        final_sigma_rad_s: tracker.last_sigma,
        duration_s: end,
        series: tracker.series,
    })
}

/// The median of TTCs, a run that never converged counting as longer than any that did;
/// `None` when the median itself never converged (or there is nothing).
pub fn median_ttc(ttcs: &[Option<f64>]) -> Option<f64> {
    let mut v: Vec<f64> = ttcs.iter().map(|t| t.unwrap_or(f64::INFINITY)).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let m = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    m.is_finite().then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_counts_never_as_longest() {
        assert_eq!(median_ttc(&[]), None);
        assert_eq!(median_ttc(&[Some(3.0), None, Some(1.0)]), Some(3.0));
        assert_eq!(median_ttc(&[Some(3.0), Some(1.0)]), Some(2.0));
        assert_eq!(median_ttc(&[Some(3.0), None]), None);
    }

    #[test]
    fn ttc_needs_the_hold() {
        assert_eq!(ttc(None, 10.0), Some(0.0));
        assert_eq!(ttc(Some(50.0), 1800.0), Some(50.0));
        assert_eq!(ttc(Some(1750.0), 1800.0), None);
    }
}
