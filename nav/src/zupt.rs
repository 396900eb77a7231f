//! Zero-velocity detectors: SHOE (the GLRT of Skog, Händel, Nilsson and Rantakokko,
//! "Zero-velocity detection — an algorithm evaluation", IEEE TBME 2010, Eq. 11), ARED, MV and
//! MAG (the same paper's angular-rate energy, acceleration moving variance and acceleration
//! magnitude detectors).
//!
//! Each statistic is computed over a window centred on the sample it decides, so the detector
//! delays the stream by half a window; it holds only that window (constant memory).
//!
//! The statistic is scaled by fixed reference noise levels, not by the noise measured in the
//! first standstill. Field note 3 suggests the latter, and it was tried: the "noise" of a real
//! standstill includes the onset of the first step (on OpenShoe's walk, leaving out the last
//! 0.5 s of it halves both σ's and the detector then misses nearly every stance), so it is no
//! stable scale. On the fixed scale, the stance minima of all three real walks lie within
//! 10^2.8–10^4.6 and the swing maxima near 10^7.5, so one threshold in between carries. What
//! does come from the standstill ([`Calibration`]) is the gravity magnitude the sensor reads
//! at rest (field note 2), the gyro offset, and on a turning platform its turn rate, which the
//! angular-rate term removes (field note 4).

use crate::error::Error;
use crate::imu::ImuSample;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DetectorKind {
    /// Stance hypothesis optimal detector (GLRT): accelerometer direction and gyro energy.
    #[default]
    Shoe,
    /// Angular rate energy.
    Ared,
    /// Acceleration moving variance.
    Mv,
    /// Acceleration magnitude.
    Mag,
}

impl std::str::FromStr for DetectorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "shoe" | "glrt" => Ok(Self::Shoe),
            "ared" => Ok(Self::Ared),
            "mv" => Ok(Self::Mv),
            "mag" => Ok(Self::Mag),
            _ => Err(format!(
                "unknown detector {s:?}: expected shoe, ared, mv or mag"
            )),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectorConfig {
    pub kind: DetectorKind,
    /// Window length [s]; at least 3 samples are used.
    pub window_s: f64,
    /// Stance when the statistic is below this.
    pub threshold: f64,
    /// A ZUPT has its full weight (noise `zupt_sigma`) while the statistic is below this;
    /// above it the noise variance grows in proportion to the statistic. The threshold must be
    /// permissive to catch the stances of a noisy sensor or a turning foot, but then the edges
    /// of each stance, where the foot has begun to move, pass too: on an error-free simulated
    /// walk, hard ZUPTs at the default threshold leave the track 2.3 cm (mean) from the truth
    /// within each stride, weighted ones 0.16 cm.
    pub full_weight_below: f64,
    /// Reference accelerometer noise 1σ that scales the statistic [m/s²].
    pub sigma_a: f64,
    /// Reference gyro noise 1σ that scales the statistic [rad/s].
    pub sigma_g: f64,
    /// The gait-following part (field note 8): the threshold and the full-weight level are
    /// raised to `gait_ratio` times the lowest statistic of the last `gait_window_s`, when that
    /// is above them, by at most `gait_max_raise`. See [`GaitLevel`].
    pub gait_window_s: f64,
    /// How far above the recent stance floor a stance may reach (a ratio of statistics): 10,
    /// a decade. 10^0.8 missed the short stances of a walk that speeds up (SensorConnect 35:
    /// 26 of 28 strides, 28 at 10); the swing's own dips stay above a decade over the floor.
    pub gait_ratio: f64,
    /// The most the gait may raise the threshold by (a factor; 1 turns gait following off).
    pub gait_max_raise: f64,
    /// How far below the swing's peak a stance reaches (a ratio of statistics; 0 turns this
    /// part off): the threshold is also raised to the highest statistic of the last
    /// `gait_window_s` divided by this, within the same bounds. See [`GaitLevel`].
    pub gait_peak_ratio: f64,
}

impl Default for DetectorConfig {
    /// OpenShoe's published scale (σ_a = 0.01 m/s², σ_g = 0.1 °/s), with a threshold in the
    /// middle of the gap between stance and swing that all three real walks show on that
    /// scale: stance minima 10^2.8–10^4.6, swing maxima near 10^7.5. Full ZUPT weight below
    /// 5·10^2, the quietest stance cores. On the first three walks 3·10^2–2·10^3 did alike;
    /// on the development set's twenty, with the gait-raised threshold and the measured angle
    /// random walk (issue 12; `pednav evaluate /work/shared/data`, OpenShoe mean return error,
    /// VICON mean ARMSE): 2·10^2 0.26 %, 0.101 m; 3·10^2 0.19 %, 0.097 m; 4·10^2 0.19 %,
    /// 0.096 m; 5·10^2 0.19 %, 0.097 m; 6·10^2 0.21 %, 0.099 m; 8·10^2 0.21 %, 0.103 m;
    /// 10^3 0.23 %, 0.104 m; 2·10^3 0.27 %, 0.116 m. The middle of that basin; a ZUPT above
    /// it is trusted less in proportion (the foot has begun to roll).
    fn default() -> Self {
        Self {
            kind: DetectorKind::Shoe,
            window_s: 0.025,
            threshold: 1.0e5,
            full_weight_below: 5.0e2,
            sigma_a: 0.01,
            sigma_g: f64::to_radians(0.1),
            gait_window_s: 1.2,
            gait_ratio: 10.0,
            gait_max_raise: 10f64.powf(1.5),
            gait_peak_ratio: 150.0,
        }
    }
}

impl DetectorConfig {
    /// The defaults for a detector. Each statistic has its own scale (ARED is SHOE's gyro term
    /// alone, MV and MAG its accelerometer term), so each has its own threshold, chosen where
    /// it works on all three real walks at once (return error below 1 % on each). Measured
    /// with the defaults otherwise (return errors of OpenShoe / x-io, PyShoe's VICON mean
    /// error): SHOE 10^5 (0.043 / 0.046 m, 0.034 m; 3·10^4 gives 0.13 / 0.033 m, 5·10^5
    /// 0.025 / 0.043 m; at 10^4 stances are missed), ARED 10^5 (0.032 / 0.049 m, 0.034 m),
    /// MV 150 (0.069 / 0.067 m, 0.055 m), MAG 100 (0.097 / 0.075 m, 0.031 m; 150 gives
    /// 0.030 / 0.048 m).
    pub fn for_kind(kind: DetectorKind) -> Self {
        // The gait's reach was measured on SHOE's scale (ARED is its gyro term, on the same
        // scale); MV and MAG, which see the accelerometer alone, keep their fixed thresholds.
        let (threshold, full_weight_below, gait_max_raise, gait_peak_ratio) = match kind {
            DetectorKind::Shoe | DetectorKind::Ared => (1.0e5, 5.0e2, 10f64.powf(1.5), 150.0),
            DetectorKind::Mv => (150.0, 150.0, 1.0, 0.0),
            DetectorKind::Mag => (100.0, 100.0, 1.0, 0.0),
        };
        Self {
            kind,
            threshold,
            full_weight_below,
            gait_max_raise,
            gait_peak_ratio,
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), Error> {
        let bad = |name, reason: &str| Error::Config {
            name,
            reason: reason.to_string(),
        };
        if !(self.window_s.is_finite() && self.window_s > 0.0 && self.window_s <= 1.0) {
            return Err(bad("detector_window_s", "must be in (0, 1] s"));
        }
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return Err(bad("detector_threshold", "must be > 0"));
        }
        if !(self.full_weight_below.is_finite() && self.full_weight_below > 0.0) {
            return Err(bad("detector_full_weight_below", "must be > 0"));
        }
        if !(self.sigma_a.is_finite() && self.sigma_a > 0.0) {
            return Err(bad("detector_sigma_a", "must be > 0"));
        }
        if !(self.sigma_g.is_finite() && self.sigma_g > 0.0) {
            return Err(bad("detector_sigma_g", "must be > 0"));
        }
        if !(self.gait_window_s.is_finite()
            && self.gait_window_s > 0.0
            && self.gait_window_s <= 10.0)
        {
            return Err(bad("detector_gait_window_s", "must be in (0, 10] s"));
        }
        if !(self.gait_ratio.is_finite() && self.gait_ratio >= 1.0) {
            return Err(bad("detector_gait_ratio", "must be ≥ 1"));
        }
        if !(self.gait_max_raise.is_finite() && self.gait_max_raise >= 1.0) {
            return Err(bad("detector_gait_max_raise", "must be ≥ 1"));
        }
        if !(self.gait_peak_ratio == 0.0
            || self.gait_peak_ratio.is_finite() && self.gait_peak_ratio >= 1.0)
        {
            return Err(bad("detector_gait_peak_ratio", "must be 0 (off) or ≥ 1"));
        }
        Ok(())
    }

    /// The window in samples at a sample period `dt`: odd, at least 3, at most 255.
    pub fn window_samples(&self, dt: f64) -> usize {
        let n = (self.window_s / dt).round();
        let n = if n.is_finite() {
            n.clamp(3.0, 255.0) as usize
        } else {
            3
        };
        n | 1
    }
}

/// What the first standstill tells the detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Calibration {
    /// Accelerometer reference noise 1σ [m/s²].
    pub sigma_a: f64,
    /// Gyro reference noise 1σ [rad/s].
    pub sigma_g: f64,
    /// Specific-force magnitude at rest [m/s²].
    pub g_ref: f64,
    /// Gyro reading at rest [rad/s], removed before the energy is taken.
    pub gyro_offset: Vector3<f64>,
    /// Turn rate of the platform about the sensor y axis [rad/s], 0 for a fixed IMU. The
    /// direction may flip (back and forth), so the detector compares |ω_y| with it.
    pub platform_rate: f64,
}

/// One decided sample.
#[derive(Debug, Clone, Copy)]
pub struct Decision {
    pub sample: ImuSample,
    pub stance: bool,
    pub statistic: f64,
    /// The full-weight level in force for this sample (raised with the threshold by the
    /// gait, see [`GaitLevel`]).
    pub full_weight_below: f64,
}

/// The floor of the statistic over the last stride or so, which sets how quiet a stance of
/// the current gait gets (field note 8, issue 12). In a walk the foot comes to rest and the
/// SHOE statistic of a stance bottoms out at 10^3–10^4.5 on the reference scale; in a run the
/// foot never quite stops and it bottoms out at 10^4.9–10^6, while swings stay near 10^7.5
/// for both. A fixed threshold between walking's floor and its swing (10^5) misses most running
/// stances, one above running's floor adds false stances to a walk. The floor itself is what
/// follows the gait: a stance is where the statistic stays within `gait_ratio` of the lowest
/// value of the last `gait_window_s` (one stride at the slowest running cadence), never below
/// the configured threshold and never above `max_threshold`.
///
/// The floor alone lags a change of gait: after a standstill, or when a walk breaks into a
/// run, the last stride's floor is a quiet one and the threshold stays low while the first
/// running stances go by (SensorConnect 35, which starts fast; VICON's running trials
/// 2017-11-27-11-11-24 and -11-13-41, 0.105 and 0.228 m with the floor alone). What is not
/// slow to follow is the swing: a harder stride swings harder, and its stance sits about as
/// far below its swing's peak whatever the pace. So the threshold is also raised to the peak
/// of the last `gait_window_s` over `gait_peak_ratio` (issue 12 suggests the stride's
/// intensity). On the development set's stances and swings (stance floors 10^3–10^6, swing
/// peaks 10^7–10^8.5), 150 (10^2.2) finds those two trials' stances (0.042 and 0.150 m) and
/// keeps the walks' own: OpenShoe's, x-io's and the walking trials' figures move by under
/// 0.01 m; 30 adds false stances to OpenShoe's walks (return error 0.31 → 0.52 %), 300
/// finds fewer of the running ones (figures with main 196a9b7's other defaults). The
/// window's minimum and maximum are kept in blocks ([`Extreme`]).
#[derive(Debug, Clone)]
struct GaitLevel {
    ratio: f64,
    base: f64,
    max: f64,
    floor: Extreme,
    /// The peak's divisor, 0 for none.
    peak_ratio: f64,
    peak: Extreme,
}

/// The least (or the greatest) of the last `window` values pushed, by van Herk's and Gil and
/// Werman's blocks (van Herk 1992; Gil & Werman 1993): the values are cut into blocks of
/// `window`; the last `window` are the current block's first ones and the previous block's
/// last ones, so the answer is the current block's running extreme against the previous
/// block's extreme from the right place on, which is computed once for each block when it
/// completes. About three comparisons a value and none that depends on the data: the
/// monotonic queue this replaces popped a data-dependent number of entries each time, and its
/// mispredicted branches made it 6 % of the filter's cycles in `perf` (the bench's walk).
/// Memory: two blocks, `2 window` values (7.7 kB for both of a detector's at 200 Hz).
#[derive(Debug, Clone)]
struct Extreme {
    window: usize,
    greatest: bool,
    /// The current block's values (at most `window`: a full block becomes the previous one
    /// at the next push) …
    block: Vec<f64>,
    /// … and their extreme.
    running: f64,
    /// `suffix[i]`: the previous block's extreme over its values from `i` on (empty until a
    /// block has completed).
    suffix: Vec<f64>,
}

impl Extreme {
    fn new(window: u64, greatest: bool) -> Self {
        Self {
            window: usize::try_from(window).unwrap_or(usize::MAX).max(1),
            greatest,
            block: Vec::new(),
            running: Self::none(greatest),
            suffix: Vec::new(),
        }
    }

    /// What any value beats.
    fn none(greatest: bool) -> f64 {
        if greatest {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        }
    }

    #[inline]
    fn pick(&self, a: f64, b: f64) -> f64 {
        if self.greatest { a.max(b) } else { a.min(b) }
    }

    /// Take the next value; returns the extreme of the last `window` (of all, while fewer).
    fn push(&mut self, v: f64) -> f64 {
        if self.block.len() == self.window {
            // The block is complete: it becomes the previous one, as its suffix extremes.
            std::mem::swap(&mut self.block, &mut self.suffix);
            self.block.clear();
            for i in (0..self.suffix.len() - 1).rev() {
                self.suffix[i] = self.pick(self.suffix[i], self.suffix[i + 1]);
            }
            self.running = Self::none(self.greatest);
        }
        let at = self.block.len();
        self.block.push(v);
        self.running = self.pick(self.running, v);
        match self.suffix.get(at + 1) {
            Some(&before) => self.pick(before, self.running),
            None => self.running,
        }
    }
}

impl GaitLevel {
    fn new(cfg: &DetectorConfig, dt: f64) -> Self {
        let window = (cfg.gait_window_s / dt).round();
        let window = if window.is_finite() && window >= 1.0 {
            window.min(1.0e6) as u64
        } else {
            1
        };
        Self {
            ratio: cfg.gait_ratio,
            base: cfg.threshold,
            max: cfg.threshold * cfg.gait_max_raise,
            floor: Extreme::new(window, false),
            peak_ratio: cfg.gait_peak_ratio,
            peak: Extreme::new(window, true),
        }
    }

    /// Take the next statistic; returns the factor (≥ 1) the threshold is raised by.
    fn push(&mut self, statistic: f64) -> f64 {
        let mut level = self.ratio * self.floor.push(statistic);
        if self.peak_ratio > 0.0 {
            level = level.max(self.peak.push(statistic) / self.peak_ratio);
        }
        level.clamp(self.base, self.max) / self.base
    }
}

/// The last values pushed, up to a window's worth, as one slice: a `Vec` written forward and
/// moved back to its start only when it is full (every three windows' pushes), so a window is
/// read as a plain slice. The detector's `VecDeque` was read as a range of two slices, and its
/// iteration was about a sixth of the detector's time in `perf` on the bench's walk.
#[derive(Debug, Clone)]
struct Slide<T> {
    buf: Vec<T>,
    /// Where the values still held begin.
    start: usize,
}

impl<T: Copy> Slide<T> {
    /// Room for four windows of `window` values: one held, three pushed before a move.
    fn new(window: usize) -> Self {
        Self {
            buf: Vec::with_capacity(4 * window.max(1)),
            start: 0,
        }
    }

    fn len(&self) -> usize {
        self.buf.len() - self.start
    }

    fn pop_front(&mut self) {
        self.start = (self.start + 1).min(self.buf.len());
    }

    fn push_back(&mut self, v: T) {
        if self.buf.len() == self.buf.capacity() && self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.push(v);
    }

    fn as_slice(&self) -> &[T] {
        &self.buf[self.start..]
    }

    fn clear(&mut self) {
        self.buf.clear();
        self.start = 0;
    }
}

/// A sample in the detector's window, with its own terms of the statistic.
#[derive(Debug, Clone, Copy)]
struct Entry {
    sample: ImuSample,
    /// `|a|²` [m²/s⁴] (SHOE, MV), or `(|a| − g)²` (MAG).
    accel: f64,
    /// The angular-rate term `|ω − ω₀|²/σ_g²`.
    rate: f64,
}

/// The streaming detector: push samples, get decisions half a window later.
#[derive(Debug, Clone)]
pub struct Detector {
    kind: DetectorKind,
    threshold: f64,
    full_weight_below: f64,
    gait: GaitLevel,
    cal: Calibration,
    window: usize,
    /// `1/σ_a²` and `1/σ_g²`.
    inv_a: f64,
    inv_g: f64,
    /// The window's samples, each with the terms of the statistic that do not depend on the
    /// window (see [`Entry`]), computed once, not once for each window the sample is in.
    buf: Slide<Entry>,
    /// Index in `buf` of the next sample to decide.
    next: usize,
}

impl Detector {
    pub fn new(cfg: &DetectorConfig, cal: Calibration, dt: f64) -> Self {
        let window = cfg.window_samples(dt);
        Self {
            kind: cfg.kind,
            threshold: cfg.threshold,
            full_weight_below: cfg.full_weight_below,
            gait: GaitLevel::new(cfg, dt),
            cal,
            window,
            inv_a: 1.0 / (cal.sigma_a * cal.sigma_a),
            inv_g: 1.0 / (cal.sigma_g * cal.sigma_g),
            buf: Slide::new(window),
            next: 0,
        }
    }

    pub fn window(&self) -> usize {
        self.window
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// The angular rate relative to the standstill (offset and platform turn removed).
    #[inline]
    fn rate_residual(&self, w: &Vector3<f64>) -> Vector3<f64> {
        let mut r = w - self.cal.gyro_offset;
        if self.cal.platform_rate > 0.0 {
            // The offset removed the platform's rate in the direction it turned during the
            // standstill; compare the magnitude instead, so a reversal counts as standing too.
            r.y = w.y.abs() - self.cal.platform_rate;
        }
        r
    }

    /// The noise-scaled statistic over `buf[lo..hi]`, from one pass of sums over the window.
    ///
    /// SHOE's accelerometer term (Skog et al. 2010's GLRT) is `Σ_k |a_k − g u|²`, `u = S/|S|`
    /// the direction of the window's sum `S = Σ_k a_k`. Expanded, with `|u| = 1` and
    /// `u·S = |S|`, it is `Σ_k |a_k|² − 2 g |S| + n g²`; MV's `Σ_k |a_k − S/n|²` is
    /// `Σ_k |a_k|² − |S|²/n` likewise. So the window needs only the sums of each sample's own
    /// terms and `S`, not a second pass against its mean (callgrind, the bench's walk: the
    /// decision less the gait level 276 → 180 instructions a sample). The expansion cancels:
    /// `Σ|a_k|²` is `n g²` ≈ 480 m²/s⁴ for a 5-sample window, so round-off is ~10⁻¹³ m²/s⁴,
    /// 10⁻⁹ σ_a² at σ_a = 0.01 m/s², against a threshold of 10⁵ (a unit test holds it to the
    /// two-pass form at 10⁻⁸ of the threshold).
    fn statistic(&self, lo: usize, hi: usize) -> f64 {
        let n = (hi - lo) as f64;
        let (inv_a, g) = (self.inv_a, self.cal.g_ref);
        let mut sum_a = Vector3::zeros();
        let (mut own, mut rate) = (0.0, 0.0);
        for e in &self.buf.as_slice()[lo..hi] {
            sum_a += e.sample.accel;
            own += e.accel;
            rate += e.rate;
        }
        let sum = match self.kind {
            // A window of zero net force has no direction; its term is Σ|a_k|² + n g² then.
            DetectorKind::Shoe => {
                (own - 2.0 * g * sum_a.norm() + n * g * g).max(0.0) * inv_a + rate
            }
            DetectorKind::Ared => rate,
            DetectorKind::Mv => (own - sum_a.norm_squared() / n).max(0.0) * inv_a,
            DetectorKind::Mag => own * inv_a,
        };
        sum / n
    }

    fn decide(&mut self, i: usize, lo: usize, hi: usize) -> Decision {
        let statistic = self.statistic(lo, hi);
        let raise = self.gait.push(statistic);
        Decision {
            sample: self.buf.as_slice()[i].sample,
            stance: statistic < self.threshold * raise,
            statistic,
            full_weight_below: self.full_weight_below * raise,
        }
    }

    /// Add a sample; returns the decision for the sample half a window back, once known.
    pub fn push(&mut self, s: ImuSample) -> Option<Decision> {
        if self.buf.len() == self.window {
            self.buf.pop_front();
            self.next = self.next.saturating_sub(1);
        }
        let rate = self.rate_residual(&s.gyro).norm_squared() * self.inv_g;
        let accel = match self.kind {
            DetectorKind::Shoe | DetectorKind::Mv => s.accel.norm_squared(),
            DetectorKind::Mag => {
                let d = s.accel.norm() - self.cal.g_ref;
                d * d
            }
            DetectorKind::Ared => 0.0,
        };
        self.buf.push_back(Entry {
            sample: s,
            accel,
            rate,
        });
        let half = self.window / 2;
        // Until the window is full, the first samples are decided on the part they have.
        if self.buf.len() > self.next + half {
            let i = self.next;
            self.next += 1;
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(self.buf.len());
            Some(self.decide(i, lo, hi))
        } else {
            None
        }
    }

    /// Decide the samples still waiting at the end of the stream, on truncated windows.
    pub fn flush(&mut self, mut out: impl FnMut(Decision)) {
        let half = self.window / 2;
        while self.next < self.buf.len() {
            let i = self.next;
            self.next += 1;
            let lo = i.saturating_sub(half);
            let hi = self.buf.len();
            out(self.decide(i, lo, hi));
        }
        self.buf.clear();
        self.next = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The blocks give what a scan of the last `window` values gives: for windows of one
        /// value up, over many blocks, before the first is complete, with ties, both ways.
        #[test]
        fn the_extreme_is_the_window_scanned(
            window in 1u64..60,
            greatest in proptest::prelude::any::<bool>(),
            values in proptest::collection::vec(0u8..12, 1..400),
        ) {
            let mut e = Extreme::new(window, greatest);
            for (k, &v) in values.iter().enumerate() {
                let got = e.push(f64::from(v));
                let from = (k + 1).saturating_sub(window as usize);
                let seen = values[from..=k].iter().map(|&v| f64::from(v));
                let want = if greatest {
                    seen.fold(f64::NEG_INFINITY, f64::max)
                } else {
                    seen.fold(f64::INFINITY, f64::min)
                };
                proptest::prop_assert_eq!(got, want, "value {} of window {}", k, window);
            }
        }
    }

    /// The statistic as the papers write it: the window's mean first, then a second pass.
    fn two_pass(d: &Detector, lo: usize, hi: usize) -> f64 {
        let w = &d.buf.as_slice()[lo..hi];
        let n = w.len() as f64;
        let (inv_a, g) = (d.inv_a, d.cal.g_ref);
        let mean = w.iter().map(|e| e.sample.accel).sum::<Vector3<f64>>() / n;
        let sum: f64 = w
            .iter()
            .map(|e| match d.kind {
                DetectorKind::Shoe => {
                    let u = mean.try_normalize(1e-12).unwrap_or_else(Vector3::z);
                    (e.sample.accel - g * u).norm_squared() * inv_a + e.rate
                }
                DetectorKind::Ared => e.rate,
                DetectorKind::Mv => (e.sample.accel - mean).norm_squared() * inv_a,
                DetectorKind::Mag => (e.sample.accel.norm() - g).powi(2) * inv_a,
            })
            .sum();
        sum / n
    }

    proptest::proptest! {
        /// The one-pass sums give the two-pass statistic to within 10⁻⁸ of the threshold (or
        /// of the statistic, in a swing far above it): at rest, where the expansion cancels
        /// most, and through a running foot's ±16 g.
        #[test]
        fn the_one_pass_statistic_is_the_two_pass_one(
            kind in proptest::sample::select(vec![
                DetectorKind::Shoe, DetectorKind::Ared, DetectorKind::Mv, DetectorKind::Mag,
            ]),
            rest in proptest::prelude::any::<bool>(),
            values in proptest::collection::vec(
                (proptest::array::uniform3(-1.0..1.0f64), proptest::array::uniform3(-1.0..1.0f64)),
                1..40,
            ),
        ) {
            let cfg = DetectorConfig::for_kind(kind);
            let mut d = Detector::new(&cfg, cal(), 0.005);
            for (k, (a, w)) in values.iter().enumerate() {
                let (accel, gyro) = if rest {
                    // A still foot: gravity on z, noise of a few σ.
                    ([0.03 * a[0], 0.03 * a[1], 9.8 + 0.03 * a[2]], w.map(|x| 0.005 * x))
                } else {
                    (a.map(|x| 160.0 * x), w.map(|x| 30.0 * x))
                };
                d.push(ImuSample::new(k as f64 * 0.005, accel, gyro));
                let hi = d.buf.len();
                for lo in 0..hi {
                    let (got, want) = (d.statistic(lo, hi), two_pass(&d, lo, hi));
                    let tol = 1e-8 * (cfg.threshold + want.abs());
                    proptest::prop_assert!(
                        (got - want).abs() <= tol,
                        "{:?} {}..{}: {} against {}", kind, lo, hi, got, want
                    );
                }
            }
        }
    }

    /// Pushed and popped across several moves back to its start, the slide holds the last
    /// values in order.
    #[test]
    fn the_slide_holds_the_last_window_in_order() {
        let mut s = Slide::new(3);
        for v in 0..100usize {
            if s.len() == 3 {
                s.pop_front();
            }
            s.push_back(v);
            let from = (v + 1).saturating_sub(3);
            assert_eq!(s.as_slice(), (from..=v).collect::<Vec<_>>(), "after {v}");
        }
        assert_eq!(s.buf.capacity(), 12, "never grown");
    }

    fn cal() -> Calibration {
        Calibration {
            sigma_a: 0.01,
            sigma_g: 0.002,
            g_ref: 9.8,
            gyro_offset: Vector3::new(0.01, 0.0, 0.0),
            platform_rate: 0.0,
        }
    }

    fn still(t: f64) -> ImuSample {
        ImuSample::new(t, [0.0, 0.0, 9.8], [0.01, 0.0, 0.0])
    }

    /// Mid-swing magnitudes: a few g and several rad/s.
    fn moving(t: f64) -> ImuSample {
        ImuSample::new(t, [30.0, 10.0, 25.0], [2.0, 8.0, -1.5])
    }

    #[test]
    fn every_sample_is_decided_once_and_in_order() {
        for kind in [
            DetectorKind::Shoe,
            DetectorKind::Ared,
            DetectorKind::Mv,
            DetectorKind::Mag,
        ] {
            let cfg = DetectorConfig {
                kind,
                ..Default::default()
            };
            let mut d = Detector::new(&cfg, cal(), 0.005);
            let mut out = vec![];
            for k in 0..100 {
                let t = k as f64 * 0.005;
                let s = if (40..60).contains(&k) {
                    moving(t)
                } else {
                    still(t)
                };
                if let Some(dec) = d.push(s) {
                    out.push(dec);
                }
            }
            d.flush(|dec| out.push(dec));
            assert_eq!(out.len(), 100, "{kind:?}");
            for (k, dec) in out.iter().enumerate() {
                assert_eq!(dec.sample.t, k as f64 * 0.005);
            }
            // A still sensor is stance, well inside the motion it is not (MV and MAG only see
            // accelerometer changes, which the constant "moving" sample does not have inside).
            assert!(out[10].stance && out[90].stance, "{kind:?}");
            if matches!(kind, DetectorKind::Shoe | DetectorKind::Ared) {
                assert!(!out[50].stance, "{kind:?}");
            }
            assert!(
                !out[40].stance || kind == DetectorKind::Ared,
                "{kind:?} edge"
            );
        }
    }

    #[test]
    fn a_turning_platform_is_still_stance() {
        let rate = f64::to_radians(6.0);
        let c = Calibration {
            platform_rate: rate,
            gyro_offset: Vector3::new(0.0, rate, 0.0),
            ..cal()
        };
        let mut d = Detector::new(&DetectorConfig::default(), c, 0.005);
        let mut n_stance = 0;
        let mut n = 0;
        for k in 0..200 {
            // Back and forth: the platform reverses half way.
            let w = if k < 100 { rate } else { -rate };
            if let Some(dec) = d.push(ImuSample::new(
                k as f64 * 0.005,
                [0.0, 0.0, 9.8],
                [0.0, w, 0.0],
            )) {
                n += 1;
                n_stance += dec.stance as usize;
            }
        }
        assert_eq!(n_stance, n);
    }

    /// A simulated gait at 200 Hz: `strides` strides of a stance whose foot still turns at
    /// `stance_rate` and a swing at 8 rad/s with a dip to `dip_rate` mid-swing (where a real
    /// swing's statistic dips too). Returns the stance runs the default detector finds.
    fn stances_found(stance_s: f64, swing_s: f64, stance_rate: f64, dip_rate: f64) -> usize {
        let dt = 0.005;
        let c = Calibration {
            sigma_a: 0.01,
            sigma_g: f64::to_radians(0.1),
            g_ref: 9.8,
            gyro_offset: Vector3::zeros(),
            platform_rate: 0.0,
        };
        let mut d = Detector::new(&DetectorConfig::default(), c, dt);
        let (mut runs, mut was) = (0, false);
        let mut count = |dec: Decision| {
            if dec.stance && !was {
                runs += 1;
            }
            was = dec.stance;
        };
        let period = stance_s + swing_s;
        let strides = 12;
        let n = (strides as f64 * period / dt) as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let phase = t % period;
            let rate = if phase < stance_s {
                stance_rate
            } else {
                let u = (phase - stance_s) / swing_s;
                if (0.45..0.55).contains(&u) {
                    dip_rate
                } else {
                    8.0
                }
            };
            // The rate about y, alternating in sign sample to sample: the statistic sees its
            // energy, the accelerometer term stays at rest.
            let w = if k % 2 == 0 { rate } else { -rate };
            if let Some(dec) = d.push(ImuSample::new(t, [0.0, 0.0, 9.8], [0.0, w, 0.0])) {
                count(dec);
            }
        }
        d.flush(&mut count);
        runs
    }

    /// Known answers (issue 12, field note 8). A run: the foot never quite stops, its stance
    /// statistic bottoms out near 10^5.5 (1 rad/s on the reference scale), above the fixed
    /// threshold of 10^5 that missed every one of them; the gait-following threshold finds
    /// all twelve. A walk: a still stance (10^3) and a swing that dips to 10^6.1 mid-way
    /// (2 rad/s): twelve stances, and the dip is not one.
    #[test]
    fn every_stance_of_a_simulated_run_and_walk_is_found_and_no_other() {
        assert_eq!(stances_found(0.12, 0.45, 1.0, 8.0), 12, "run");
        assert_eq!(stances_found(0.5, 0.6, 0.05, 2.0), 12, "walk");
        // A run whose swing dips as low as its stance cannot be told apart: more than twelve.
        assert!(stances_found(0.12, 0.45, 1.0, 1.0) > 12);
    }

    /// A run from a standstill at 200 Hz: `still_s` at rest, then twelve strides of a 0.12 s
    /// stance whose foot still turns at `stance_rate` and a 0.45 s swing at `swing_rate`, with
    /// the detector `cfg`. Returns the stance runs found after the standstill's own.
    fn running_stances_after_rest(
        cfg: &DetectorConfig,
        stance_rate: f64,
        swing_rate: f64,
    ) -> usize {
        let dt = 0.005;
        let c = Calibration {
            sigma_a: 0.01,
            sigma_g: f64::to_radians(0.1),
            g_ref: 9.8,
            gyro_offset: Vector3::zeros(),
            platform_rate: 0.0,
        };
        let mut d = Detector::new(cfg, c, dt);
        let (mut runs, mut was) = (0, false);
        let mut count = |dec: Decision| {
            if dec.stance && !was {
                runs += 1;
            }
            was = dec.stance;
        };
        let (still_s, stance_s, swing_s) = (2.0, 0.12, 0.45);
        let period = stance_s + swing_s;
        let n = ((still_s + 12.0 * period) / dt) as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let rate = if t < still_s {
                0.0
            } else if (t - still_s) % period < swing_s {
                swing_rate
            } else {
                stance_rate
            };
            let w = if k % 2 == 0 { rate } else { -rate };
            if let Some(dec) = d.push(ImuSample::new(t, [0.0, 0.0, 9.8], [0.0, w, 0.0])) {
                count(dec);
            }
        }
        d.flush(&mut count);
        runs - 1
    }

    /// Known answers (issue 12): a run that starts from a standstill, its stances at 10^5.2
    /// (0.7 rad/s on the reference scale), just above the fixed threshold, and its swings at
    /// 10^7.5 (10 rad/s). The stride floor alone stays at the standstill's for the window
    /// after it and misses the first stances; the swing's peak over 150 (10^5.3) finds all
    /// twelve at once. A walk's still stances are found either way, and a swing at the run's
    /// pace with no stance in it (the stance as hard as 4 rad/s, 10^6.7) gives none.
    #[test]
    fn a_run_from_a_standstill_is_followed_from_its_first_stride() {
        let cfg = DetectorConfig::default();
        let floor_alone = DetectorConfig {
            gait_peak_ratio: 0.0,
            ..cfg
        };
        assert_eq!(running_stances_after_rest(&cfg, 0.7, 10.0), 12);
        let missed = running_stances_after_rest(&floor_alone, 0.7, 10.0);
        assert!(missed < 12, "the floor alone found {missed}");
        assert_eq!(running_stances_after_rest(&cfg, 0.05, 10.0), 12);
        assert_eq!(running_stances_after_rest(&floor_alone, 0.05, 10.0), 12);
        assert_eq!(running_stances_after_rest(&cfg, 4.0, 10.0), 0);
    }

    #[test]
    fn a_peak_ratio_below_one_is_refused() {
        for bad in [0.5, -1.0, f64::NAN, f64::INFINITY] {
            let cfg = DetectorConfig {
                gait_peak_ratio: bad,
                ..DetectorConfig::default()
            };
            assert!(cfg.validate().is_err(), "{bad}");
        }
        let off = DetectorConfig {
            gait_peak_ratio: 0.0,
            ..DetectorConfig::default()
        };
        assert!(off.validate().is_ok());
    }

    #[test]
    fn window_is_odd_and_bounded() {
        let cfg = DetectorConfig::default();
        assert_eq!(cfg.window_samples(1.0 / 200.0), 5);
        assert_eq!(cfg.window_samples(1.0 / 400.0), 11);
        assert_eq!(cfg.window_samples(1.0), 3);
        assert_eq!(cfg.window_samples(0.0), 3);
    }
}
