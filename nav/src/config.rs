//! Every setting of the pipeline, with defaults that work across the real walks in the
//! repository's test data without per-file tuning.

use crate::error::Error;
use crate::rotation::Rotation;
use crate::zupt::DetectorConfig;
use serde::{Deserialize, Serialize};

/// Where the filter's gyro bias estimate starts.
///
/// On a fixed IMU the bias about the vertical is never corrected (field note 1), so its start
/// is permanent, and only the standstill can give it. The standstill mean is the bias only if
/// the foot really stood still: on all three real walks the foot moves at 0.5–3 °/s for about
/// a second before the motion thresholds trip, so the aligner cuts the standstill where the
/// rate leaves its resting scatter (`align`). On that clean part the mean is the bias: the
/// gravity direction stays put while the gyro means would have tilted it by 0.2–2°, and
/// OpenShoe's GX2 shows the same vertical rate (≈0.1 °/s) in its standstills before and after
/// the walk. Zero (factory calibration) left that 0.1 °/s in OpenShoe's heading: 0.28 m.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum GyroBiasInit {
    /// The standstill mean on the axes the platform does not turn about (paper §4: "initialised
    /// with its average bias values during alignment").
    #[default]
    Standstill,
    /// Zero: trust the sensor's factory calibration (what PyShoe's and OpenShoe's 9-state
    /// filters assume).
    Zero,
}

impl std::str::FromStr for GyroBiasInit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "standstill" => Ok(Self::Standstill),
            "zero" => Ok(Self::Zero),
            _ => Err(format!(
                "unknown gyro bias start {s:?}: expected standstill or zero"
            )),
        }
    }
}

/// Noise and prior settings of the 15-state filter, as spectral densities so that they do not
/// depend on the sample rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FilterConfig {
    /// Velocity random walk [m/s/√s]. Far above the accelerometer's noise density: it stands
    /// for what the strapdown model misses on a foot (vibration, scale factor, coning at heel
    /// strike).
    pub accel_noise: f64,
    /// Angle random walk [rad/√s]: with `gyro_noise_measured`, the most the filter assumes;
    /// otherwise what it assumes.
    pub gyro_noise: f64,
    /// Take the angle random walk from the gyro itself: its white noise in the first
    /// standstill (the per-sample 1σ times √dt, the density the sensor shows at rest), within
    /// `gyro_noise_floor` and `gyro_noise`. A fixed figure above every sensor's own density
    /// (0.05 °/√s, where the GX2 of OpenShoe shows 0.020, the GX3-25 of the VICON trials 0.029,
    /// the GX5-25 and x-io's NGIMU 0.008) lets each ZUPT turn the heading by what the
    /// correlations of a noisier gyro would allow, and the heading, which nothing else holds on
    /// a fixed IMU, wanders by that much stride after stride. With the sensor's own (main
    /// 4aaae7a's other defaults; full ZUPT weight was 10^3 then): OpenShoe's
    /// four loops 0.31 % mean, 0.68 % worst → 0.23 %, 0.35 %; x-io 0.28 → 0.23 %; VICON's mean
    /// 0.103 → 0.104 m, SensorConnect's footfall mean 0.424 → 0.432 m and walk 43's end
    /// 1.75 → 2.03 m. Half the
    /// measured density did better still on OpenShoe (0.20 %) but would assume a gyro quieter
    /// than it is. A standstill that fidgets measures motion, not noise: the cap keeps it.
    /// A rotating IMU keeps `gyro_noise`: its platform's motion is more than the gyro's noise,
    /// and with the measured figure the simulated 0.6 °/s platform at rest took 1,312 s, not
    /// 111 s, to hold its z bias within 0.01 °/s (`scripts/paper.sh`).
    pub gyro_noise_measured: bool,
    /// The least angle random walk assumed [rad/√s]: below the quietest gyro seen
    /// (0.008 °/s/√Hz), so that a sensor reading the same value at rest (a perfect or heavily
    /// quantised one) does not make the attitude exempt from noise.
    pub gyro_noise_floor: f64,
    /// Accelerometer bias random walk [m/s²/√s].
    pub accel_bias_walk: f64,
    /// Gyro bias random walk [rad/s/√s].
    pub gyro_bias_walk: f64,
    /// Prior 1σ of the accelerometer bias [m/s²] (paper §3.1: ±0.01 g).
    pub accel_bias_prior: f64,
    /// Where the gyro bias estimate starts.
    pub gyro_bias_init: GyroBiasInit,
    /// Prior 1σ of the gyro bias about the platform axis of a rotating IMU, which the
    /// standstill cannot give [rad/s] (paper §3.1: ±0.2 °/s).
    pub gyro_bias_prior: f64,
    /// Floor on the prior 1σ of a gyro bias taken from the standstill mean [rad/s]. Well above
    /// the mean's white-noise error: a real bias moves by that much between the standstill and
    /// the walk (x-io's drifts by 0.1 °/s within its own 13 s standstill).
    pub gyro_bias_standstill_floor: f64,
    /// Prior 1σ of the residual bias of a factory-calibrated gyro, when the estimate starts at
    /// zero [rad/s].
    pub gyro_bias_calibrated: f64,
    /// The gyro bias a sensor can plausibly have, 1σ [rad/s]: what the standstill mean is
    /// weighed against (`align::weigh_standstill`). 0.5 °/s covers the raw turn-on bias of
    /// the MEMS sensors seen (the GX5-25 reads 0.3–1 °/s at rest) with the GX3-25's 0.2 °/s
    /// specification well inside it.
    pub gyro_bias_plausible: f64,
    /// 1σ of the foot's own turning in a stance's still core, about each axis [rad/s]: the
    /// noise of the zero-angular-rate update each stance makes of the gyro bias (field note
    /// 10), beyond the white noise that averaging over the core removes. 0 turns the update
    /// off. On the development set 0.1 °/s; 0.05 and 0.2 do worse on one source or another.
    pub stance_rate_sigma: f64,
    /// A stance whose mean rate is farther than this from the bias estimate, in standard
    /// deviations of the innovation (a χ² gate, 3 degrees of freedom), is a foot that pivoted
    /// in stance (walking in circles does), not a bias, and is left out.
    pub stance_rate_gate: f64,
    /// 1σ of the angle a clipped gyro sample missed, as a share of the angle it read (see
    /// `pipeline::ClipWatch`); 0 turns the saturation handling off. The rate beyond the range
    /// is unknown: 0.3 says a clipped sample may have missed a third of its turn. On the
    /// development set 0.3 does better than 0.1 and 1 (SensorConnect 35 ends 0.75 m off at 0.3,
    /// 1.6 m at 1).
    pub clipped_rate_error: f64,
    /// 1σ of a zero-velocity measurement [m/s].
    pub zupt_sigma: f64,
    /// A stance's first ZUPT waits until the velocity it would zero is within this many
    /// standard deviations of zero (a χ² gate, 3 degrees of freedom, `S = P_vv + R`), or the
    /// stance has lasted `Config::min_stance_s` (see `pipeline::Runner::admit`); 0 turns the
    /// gate off. It keeps a dip of the statistic in a fast swing from zeroing a foot that
    /// moves at metres a second: SensorConnect 43's strides came out up to 0.9 m short, 91.8 m
    /// for 99.9 m, and 97.1 m with it. On the development set (with the saturation watch of
    /// `pipeline::ClipWatch`): 4 and 6 lose SensorConnect 35's short stances of a fast stride
    /// (23 and 26 of its 28 strides), 8 to 12 keep every count and give the SensorConnect
    /// figures below, 20 lets one dip of 43 through again (61 of 60 strides); OpenShoe and
    /// x-io do not change from 4 to 20, VICON's mean ARMSE is 0.097–0.099 m from 6 to 20.
    pub zupt_gate: f64,
    /// Least time between two ZUPTs of a stance [s] (0: one at every stance sample). A ZUPT
    /// then stands for the stance samples since the one before, and its noise variance is
    /// `zupt_sigma²` divided by their count, so a stance gives the filter the information it
    /// gave with one at every sample (the foot's velocity hardly changes from one sample to
    /// the next: n updates of variance R and one of R/n say the same of it), for half the
    /// updates at 200 Hz. A stance's first ZUPT (see `zupt_gate`) is made at once,
    /// for itself alone. On the development set and the simulated walks (200–250 Hz, so
    /// every second stance sample at 10 ms): OpenShoe's and VICON's figures and those of six
    /// simulated walks are the same as with a ZUPT at every sample, SensorConnect's footfall
    /// error 0.319 → 0.317 m and end error 0.473 → 0.475 m, x-io's return error 0.24 →
    /// 0.23 %; every fourth sample (20 ms) moves VICON's largest ARMSE to 0.192 m and
    /// SensorConnect's end error to 0.491 m, every tenth (50 ms) VICON's mean to 0.103 m.
    pub zupt_interval_s: f64,
    /// Initial attitude 1σ, roll/pitch [rad].
    pub tilt_prior: f64,
    /// Initial heading 1σ [rad]. Heading is a convention at the start, so small.
    pub heading_prior: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            accel_noise: 0.03,
            gyro_noise: f64::to_radians(0.05),
            gyro_noise_measured: true,
            gyro_noise_floor: 1.0e-4,
            accel_bias_walk: 1e-4,
            gyro_bias_walk: f64::to_radians(5e-4),
            accel_bias_prior: 0.01 * crate::earth::STANDARD_GRAVITY,
            gyro_bias_init: GyroBiasInit::Standstill,
            gyro_bias_prior: f64::to_radians(0.2),
            gyro_bias_standstill_floor: f64::to_radians(0.05),
            gyro_bias_calibrated: f64::to_radians(0.02),
            gyro_bias_plausible: f64::to_radians(0.5),
            stance_rate_sigma: f64::to_radians(0.1),
            stance_rate_gate: 3.0,
            clipped_rate_error: 0.3,
            zupt_sigma: 0.01,
            zupt_gate: 8.0,
            zupt_interval_s: 0.01,
            tilt_prior: f64::to_radians(1.0),
            heading_prior: f64::to_radians(0.1),
        }
    }
}

/// Settings of one run of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Config {
    /// Heading of the sensor x axis at the start [rad] (see [`crate::attitude::level`]).
    pub heading: f64,
    /// Geodetic latitude [rad], for gravity and Earth rate.
    pub latitude: f64,
    /// Ellipsoidal height [m], for gravity.
    pub height: f64,
    /// Model Earth rate in the mechanization. On by default: every gyro senses it (0.004 °/s
    /// about the vertical at 60°N, comparable to the heading errors that matter on a real
    /// walk). The aligner removes it from the standstill mean before that becomes the bias.
    pub earth_rate: bool,
    /// The rotating platform.
    pub rotation: Rotation,
    pub detector: DetectorConfig,
    pub filter: FilterConfig,
    /// Shortest first standstill to align on [s].
    pub min_standstill_s: f64,
    /// Longest part of the first standstill used for alignment [s]; the rest is ZUPT-aided.
    pub max_alignment_s: f64,
    /// A stance shorter than this does not count as a footfall [s]. A fast walk's stance is
    /// 40–50 ms long as the detector sees it (SensorConnect walk 35 has five such among its
    /// 28 strides); flicker at a stance's edges is merged by the 0.2 s minimum swing instead (`pipeline::MIN_SWING_S`).
    pub min_stance_s: f64,
    /// Smooth each stride once its stance is over ([`crate::smoother`]): estimates then come
    /// out one stride late, and better. Off by default, and off for live tracking, whose
    /// track is the forward filter's.
    pub smoothing: bool,
    /// Longest interval between two samples the strapdown integrates across [s]; a longer
    /// gap is refused, since nothing is known of the motion inside it.
    pub max_gap_s: f64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            heading: 0.0,
            latitude: f64::to_radians(45.0),
            height: 0.0,
            earth_rate: true,
            rotation: Rotation::Auto,
            detector: DetectorConfig::default(),
            filter: FilterConfig::default(),
            min_standstill_s: 0.1,
            max_alignment_s: 30.0,
            min_stance_s: 0.04,
            smoothing: false,
            max_gap_s: 0.5,
        }
    }
}

fn check(name: &'static str, ok: bool, reason: &str) -> Result<(), Error> {
    if ok {
        Ok(())
    } else {
        Err(Error::Config {
            name,
            reason: reason.to_string(),
        })
    }
}

impl Config {
    /// Reject settings the pipeline cannot run with, naming the setting.
    pub fn validate(&self) -> Result<(), Error> {
        check(
            "heading",
            self.heading.is_finite(),
            "must be a finite angle",
        )?;
        check(
            "latitude",
            self.latitude.is_finite() && self.latitude.abs() <= std::f64::consts::FRAC_PI_2,
            "must be within ±90°",
        )?;
        check(
            "height",
            self.height.is_finite() && self.height.abs() < 1.0e5,
            "must be within ±100 km",
        )?;
        match self.rotation {
            Rotation::Continuous { rate_rad_s } => check(
                "rotation_rate",
                rate_rad_s.is_finite() && rate_rad_s > 0.0 && rate_rad_s < 10.0,
                "must be positive and below 10 rad/s",
            )?,
            Rotation::BackAndForth {
                rate_rad_s,
                span_rad,
            } => {
                check(
                    "rotation_rate",
                    rate_rad_s.is_finite() && rate_rad_s > 0.0 && rate_rad_s < 10.0,
                    "must be positive and below 10 rad/s",
                )?;
                check(
                    "rotation_span",
                    span_rad.is_finite()
                        && span_rad > 0.0
                        && span_rad <= 4.0 * std::f64::consts::PI,
                    "must be positive and at most 720°",
                )?;
            }
            Rotation::None | Rotation::Auto => {}
        }
        self.detector.validate()?;
        let f = &self.filter;
        for (name, v) in [
            ("accel_noise", f.accel_noise),
            ("gyro_noise", f.gyro_noise),
            ("gyro_noise_floor", f.gyro_noise_floor),
            ("accel_bias_walk", f.accel_bias_walk),
            ("gyro_bias_walk", f.gyro_bias_walk),
            ("accel_bias_prior", f.accel_bias_prior),
            ("gyro_bias_prior", f.gyro_bias_prior),
            ("gyro_bias_standstill_floor", f.gyro_bias_standstill_floor),
            ("gyro_bias_calibrated", f.gyro_bias_calibrated),
            ("tilt_prior", f.tilt_prior),
            ("heading_prior", f.heading_prior),
            ("clipped_rate_error", f.clipped_rate_error),
            ("zupt_gate", f.zupt_gate),
        ] {
            check(
                name,
                v.is_finite() && v >= 0.0,
                "must be a finite number ≥ 0",
            )?;
        }
        check(
            "gyro_bias_plausible",
            f.gyro_bias_plausible.is_finite() && f.gyro_bias_plausible > 0.0,
            "must be > 0",
        )?;
        check(
            "stance_rate_sigma",
            f.stance_rate_sigma.is_finite() && f.stance_rate_sigma >= 0.0,
            "must be a finite number ≥ 0",
        )?;
        check(
            "stance_rate_gate",
            f.stance_rate_gate.is_finite() && f.stance_rate_gate > 0.0,
            "must be > 0",
        )?;
        check(
            "zupt_sigma",
            f.zupt_sigma.is_finite() && f.zupt_sigma > 0.0,
            "must be > 0",
        )?;
        check(
            "zupt_interval_s",
            f.zupt_interval_s.is_finite() && (0.0..=0.1).contains(&f.zupt_interval_s),
            "must be between 0 and 0.1 s",
        )?;
        check(
            "min_standstill_s",
            self.min_standstill_s.is_finite() && self.min_standstill_s > 0.0,
            "must be > 0",
        )?;
        check(
            "max_alignment_s",
            self.max_alignment_s.is_finite()
                && self.max_alignment_s >= self.min_standstill_s
                && self.max_alignment_s <= 600.0,
            "must be between min_standstill_s and 600 s",
        )?;
        check(
            "max_gap_s",
            self.max_gap_s.is_finite() && self.max_gap_s > 0.0,
            "must be > 0",
        )?;
        check(
            "min_stance_s",
            self.min_stance_s.is_finite() && self.min_stance_s >= 0.0,
            "must be ≥ 0",
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zupt_interval_outside_0_to_100_ms_is_refused_by_name() {
        for bad in [-0.001, 0.1001, f64::NAN, f64::INFINITY] {
            let mut cfg = Config::default();
            cfg.filter.zupt_interval_s = bad;
            match cfg.validate() {
                Err(Error::Config { name, .. }) => assert_eq!(name, "zupt_interval_s", "{bad}"),
                other => panic!("{bad}: {other:?}"),
            }
        }
        for good in [0.0, 0.01, 0.1] {
            let mut cfg = Config::default();
            cfg.filter.zupt_interval_s = good;
            assert!(cfg.validate().is_ok(), "{good}");
        }
    }
}
