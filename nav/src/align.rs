//! Initial alignment on the first standstill.
//!
//! Roll and pitch come from the mean specific force (any axis may be the vertical one), heading
//! from the configuration, gyro biases from the mean rate on the axes the platform does not
//! turn about, and the noise the sensor shows at rest scales the zero-velocity detector (field
//! notes 2 and 3). On a turning platform the specific force turns in the sensor frame during
//! the standstill, so it is first rotated back into the frame of the first sample with the
//! integrated gyro, and the alignment refers to that first sample.

use crate::attitude::{exp, level};
use crate::config::Config;
use crate::error::Error;
use crate::imu::ImuSample;
use crate::rotation::Rotation;
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// Motion that ends the first standstill: a rate this far from the standstill mean [rad/s]
/// (11 °/s, far above any sensor's noise and far below a step's swing) …
const MOTION_RATE: f64 = 0.2;
/// … or a specific-force magnitude this far from its standstill mean [m/s²].
const MOTION_ACCEL: f64 = 0.6;
/// Samples before the motion test starts, so the running means have settled.
const SETTLE_SAMPLES: usize = 16;
/// The foot starts moving before the thresholds trip: leave this much of the end of the
/// standstill out of the statistics [s] …
const BACK_OFF_S: f64 = 0.1;
/// … but at most this share of it, so that a short standstill (some walks give 0.2 s of quiet
/// before they move) still leaves something to level on.
const BACK_OFF_SHARE: f64 = 0.25;

/// How much of the end of a standstill of `len` seconds to leave out.
fn back_off(len: f64) -> f64 {
    BACK_OFF_S.min(BACK_OFF_SHARE * len.max(0.0))
}
/// Below this mean rate about y a platform is not taken as turning [rad/s] (0.2 °/s, the
/// GX3-25's bias specification, paper §3.1); the lowest rate the paper uses is 0.6 °/s.
const MIN_PLATFORM_RATE: f64 = 0.0035;
/// The gravity direction must turn by at least this in the sensor frame during the standstill
/// for the turn to be told from a gyro bias [rad].
const MIN_TURN_SEEN: f64 = 0.002;
/// … and about an axis within 45° of the sensor's y axis (cos 45°).
const MIN_AXIS_ALIGNMENT: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// … and steadily: the spread of the rate about y between 0.1 s blocks, beyond what the white
/// noise gives, at most this share of the rate. A platform's motor turns at a set rate; a foot
/// that rocks heel to toe in its standstill turns about the same axis, by as much as gravity
/// shows, but in fits and starts (on the development set 0.4–2 °/s means with a block spread
/// of 0.5–1.1 times the mean: SensorConnect 35, VICON 2017-11-22-11-40-44 and
/// 2018-02-09-11-32-01 were taken for turning platforms).
const MAX_RATE_UNSTEADINESS: f64 = 0.25;

/// The excess spread of the rate about y between blocks of `ONSET_BLOCK_S` [rad/s]: the RMS
/// deviation of the blocks' |mean ω_y| from their median, less the share the white noise
/// `sigma_g` accounts for. |·| so that a platform reversing in the standstill does not count
/// as unsteady (the block of the reversal itself adds rate/√blocks). Not the MAD: a foot that
/// rocks in fits, still half the time, has a bimodal rate whose MAD is zero.
fn rate_unsteadiness(still: &[ImuSample], sigma_g: f64) -> f64 {
    let n = still.len();
    let span = still[n - 1].t - still[0].t;
    if n < 8 || span <= 0.0 {
        return 0.0;
    }
    let m = ((ONSET_BLOCK_S / span) * n as f64).round().max(4.0) as usize;
    let mut means: Vec<f64> = still
        .chunks_exact(m)
        .map(|c| (c.iter().map(|s| s.gyro.y).sum::<f64>() / m as f64).abs())
        .collect();
    if means.len() < 3 {
        return 0.0;
    }
    let med = median(&mut means);
    let spread = (means.iter().map(|x| (x - med).powi(2)).sum::<f64>() / means.len() as f64).sqrt();
    (spread * spread - sigma_g * sigma_g / m as f64)
        .max(0.0)
        .sqrt()
}

/// Length of the blocks the onset of motion is looked for in [s].
const ONSET_BLOCK_S: f64 = 0.1;
/// A block is still while its mean rate stays within this many spreads of the standstill's
/// block means on every axis.
const ONSET_K: f64 = 4.0;
/// Quiet blocks in a row that mark the end of the standstill, counting back from the trip.
const ONSET_QUIET_BLOCKS: usize = 3;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// The foot starts moving well before the motion thresholds trip (on the real walks, about a
/// second of rates of 0.5–3 °/s, which is far above a gyro bias). Cut the standstill into
/// blocks of `ONSET_BLOCK_S`, take the median and the spread (MAD) of the block means on each
/// axis, and count back from the end to the last run of `ONSET_QUIET_BLOCKS` blocks whose
/// means all stay within `ONSET_K` spreads: the standstill ends there. Returns the number of
/// samples kept (all of them if no block moved, at least 8).
fn quiet_end(still: &[ImuSample]) -> usize {
    let n = still.len();
    if n < 16 {
        return n;
    }
    let span = still[n - 1].t - still[0].t;
    let m = ((ONSET_BLOCK_S / span) * n as f64).round().max(4.0) as usize;
    let nb = n / m;
    if nb < 2 * ONSET_QUIET_BLOCKS {
        return n;
    }
    let means: Vec<Vector3<f64>> = (0..nb)
        .map(|b| {
            still[b * m..(b + 1) * m]
                .iter()
                .map(|s| s.gyro)
                .sum::<Vector3<f64>>()
                / m as f64
        })
        .collect();
    let mut med = Vector3::zeros();
    let mut spread = Vector3::zeros();
    for i in 0..3 {
        let mut v: Vec<f64> = means.iter().map(|x| x[i]).collect();
        med[i] = median(&mut v);
        let mut d: Vec<f64> = means.iter().map(|x| (x[i] - med[i]).abs()).collect();
        spread[i] = 1.4826 * median(&mut d);
    }
    let quiet = |b: usize| (0..3).all(|i| (means[b][i] - med[i]).abs() <= ONSET_K * spread[i]);
    let mut run = 0;
    for b in (0..nb).rev() {
        if quiet(b) {
            run += 1;
            if run == ONSET_QUIET_BLOCKS {
                return ((b + ONSET_QUIET_BLOCKS) * m).max(8);
            }
        } else {
            run = 0;
        }
    }
    n
}

/// How far the gravity direction turned in the sensor frame between the first and the last
/// third of a standstill.
struct TiltSeen {
    /// The angle [rad] …
    angle: f64,
    /// … between the thirds' centres this far apart [s] …
    span_s: f64,
    /// … each third the mean of this many samples …
    samples: usize,
    /// … of a specific force this noisy, relative to its magnitude.
    noise: f64,
}

/// How much of a standstill's mean rate is the gyro's bias (field note 9, issue 12).
///
/// A still sensor's mean rate is its bias, known to the white noise over the samples. A foot
/// that fidgets turns for real, and its mean rate is then motion, not bias: many recordings
/// turn at 0.5–3 °/s in their "standstill", ten times a MEMS gyro's bias. The motion shows in
/// two ways the bias cannot: the gravity direction turns in the sensor frame (by what the
/// rate about the horizontal axes integrates to), and the means of 0.1 s blocks scatter more
/// than the noise allows. The larger of the two rates is taken as the motion's size ρ, which
/// the mean cannot tell from a bias about any axis (the vertical one included, which gravity
/// cannot check). The standstill then gives the bias as a measurement `mean ± √(σ²/n + ρ²)`,
/// combined with what the sensor can plausibly have, zero ± `plausible` (a raw MEMS gyro's
/// turn-on bias, 0.3–1 °/s for the GX5-25): a clean standstill keeps its mean (the biased
/// sensor is believed), a moving one is pulled towards zero, and either way the prior 1σ says
/// how well the bias is known. Returns the bias and its 1σ [rad/s].
fn weigh_standstill(
    still: &[ImuSample],
    mean: Vector3<f64>,
    tilt: &TiltSeen,
    plausible: f64,
) -> (Vector3<f64>, f64) {
    let n = still.len();
    let span = still[n - 1].t - still[0].t;
    let m = if span > 0.0 {
        ((ONSET_BLOCK_S / span) * n as f64).round().max(4.0) as usize
    } else {
        n
    };
    let nb = n / m.max(1);
    let raw_mean = still.iter().map(|s| s.gyro).sum::<Vector3<f64>>() / n as f64;
    // White noise from the scatter inside blocks; the motion from the blocks' scatter beyond it.
    let (mut within, mut between) = (0.0, 0.0);
    for b in 0..nb {
        let block = &still[b * m..(b + 1) * m];
        let bm = block.iter().map(|s| s.gyro).sum::<Vector3<f64>>() / m as f64;
        within += block
            .iter()
            .map(|s| (s.gyro - bm).norm_squared())
            .sum::<f64>();
        between += (bm - raw_mean).norm_squared();
    }
    let (var_w, rho_blocks) = if nb >= 2 {
        let var_w = within / (3.0 * (nb * m - nb) as f64);
        let var_b = between / (3.0 * (nb - 1) as f64);
        (var_w, (var_b - var_w / m as f64).max(0.0).sqrt())
    } else {
        let var = still
            .iter()
            .map(|s| (s.gyro - raw_mean).norm_squared())
            .sum::<f64>()
            / (3.0 * n as f64);
        (var, 0.0)
    };
    // The tilt two thirds' mean directions show from noise alone (3σ of their difference).
    let tilt_noise = 3.0 * std::f64::consts::SQRT_2 * tilt.noise / (tilt.samples as f64).sqrt();
    let rho_tilt = if tilt.span_s > 0.0 {
        (tilt.angle * tilt.angle - tilt_noise * tilt_noise)
            .max(0.0)
            .sqrt()
            / tilt.span_s
    } else {
        0.0
    };
    let rho = rho_blocks.max(rho_tilt);
    let var_m = var_w / n as f64 + rho * rho;
    let var_p = plausible * plausible;
    let w = var_p / (var_p + var_m);
    (mean * w, (w * var_m).sqrt())
}

/// What the alignment found, reported with the results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alignment {
    /// Time of the first sample, where the filter starts [s].
    pub t_start: f64,
    /// End of the part of the standstill used [s].
    pub t_end: f64,
    pub samples: usize,
    /// Nominal sample period (median interval) [s].
    pub dt: f64,
    /// Attitude at the first sample.
    #[serde(skip)]
    pub q0: UnitQuaternion<f64>,
    /// Gyro bias estimate [rad/s] (0 on the platform axis of a rotating IMU).
    pub gyro_bias: Vector3<f64>,
    /// 1σ of the standstill mean of each gyro axis [rad/s].
    pub gyro_bias_sigma: f64,
    /// Specific-force magnitude at rest [m/s²].
    pub g_ref: f64,
    /// Measured noise at rest: accelerometer [m/s²] and gyro [rad/s] 1σ.
    pub sigma_a: f64,
    pub sigma_g: f64,
    /// Mean |ω_y| at rest [rad/s]: the platform's turn rate when it turns.
    pub platform_rate: f64,
    /// The rotation used: the configured one, or for `auto` what was detected.
    pub rotation: Rotation,
    /// For `auto`: whether a turning platform was detected.
    pub rotation_detected: Option<bool>,
}

/// A sample this far from nominal gravity [m/s²] or turning this fast [rad/s] cannot start a
/// standstill: the first samples of one must look at rest before any mean is taken (the walk
/// may begin mid-stride). Generous, as uncalibrated sensors read 0.98–1.02 g (field note 2)
/// and a rotating platform turns at up to 0.1 rad/s.
const START_ACCEL: f64 = 1.0;
const START_RATE: f64 = MOTION_RATE;
/// Motion must last this long to end a standstill [s]: a knock of one or a few samples (x-io's
/// long walk has a 7.5 ms one 0.28 s into a 10 s standstill) is not a step, whose swing lasts
/// hundreds of milliseconds above the motion thresholds.
const MOTION_PERSIST_S: f64 = 0.03;

/// Collects the first standstill: the first stretch of at least `min_standstill_s` at rest. A
/// walk that starts moving, or whose first quiet stretch is too short, is searched on: it
/// aligns at its first long stance, and the track starts there.
#[derive(Debug, Clone, Default)]
pub struct Aligner {
    buf: Vec<ImuSample>,
    sum_w: Vector3<f64>,
    sum_fn: f64,
    done: bool,
    /// The first sample of the current run of moving samples, if one is going on.
    moving_since: Option<f64>,
    /// The first sample seen, and the latest: the span searched.
    searched: Option<(f64, f64)>,
    /// When motion that persisted ended the standstill.
    moved_at: Option<f64>,
}

impl Aligner {
    pub fn new() -> Self {
        Self::default()
    }

    fn restart(&mut self) {
        self.buf.clear();
        self.sum_w = Vector3::zeros();
        self.sum_fn = 0.0;
        self.moving_since = None;
    }

    /// Add a sample. Returns true once the standstill has ended (motion has persisted for
    /// `MOTION_PERSIST_S`) or has lasted `max_alignment_s`; the sample is kept either way, to be
    /// replayed.
    pub fn push(&mut self, s: ImuSample, cfg: &Config) -> bool {
        if self.done {
            self.buf.push(s);
            return true;
        }
        let searched = self.searched.get_or_insert((s.t, s.t));
        searched.1 = s.t;
        let n = self.buf.len();
        if n < SETTLE_SAMPLES {
            // Settling: every sample must look at rest on its own, or the search goes on.
            let g = crate::earth::STANDARD_GRAVITY;
            if s.gyro.norm() > START_RATE || (s.accel.norm() - g).abs() > START_ACCEL {
                self.restart();
                return false;
            }
        } else {
            let mean_w = self.sum_w / n as f64;
            let mean_f = self.sum_fn / n as f64;
            // Deviation from the mean, but about y only the magnitude: a platform that
            // reverses during the standstill is not motion.
            let mut dw = s.gyro - mean_w;
            dw.y = s.gyro.y.abs() - (mean_w.y.abs());
            let moving = dw.norm() > MOTION_RATE || (s.accel.norm() - mean_f).abs() > MOTION_ACCEL;
            match (moving, self.moving_since) {
                (false, _) => self.moving_since = None,
                (true, None) => self.moving_since = Some(s.t),
                (true, Some(t0)) if s.t - t0 >= MOTION_PERSIST_S => {
                    // The standstill ended at t0. Long enough to align on? Else search on.
                    let first = self.buf[0].t;
                    let kept = t0 - first - back_off(t0 - first);
                    if kept >= cfg.min_standstill_s {
                        self.done = true;
                        self.moved_at = Some(t0);
                    } else {
                        self.restart();
                        return false;
                    }
                }
                (true, Some(_)) => {}
            }
        }
        self.sum_w += s.gyro;
        self.sum_fn += s.accel.norm();
        self.buf.push(s);
        if let (Some(first), false) = (self.buf.first(), self.done)
            && s.t - first.t >= cfg.max_alignment_s
        {
            self.done = true;
        }
        self.done
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Align on what was collected; returns the alignment and the samples to replay.
    pub fn finish(self, cfg: &Config) -> Result<(Alignment, Vec<ImuSample>), Error> {
        let (from_s, to_s) = self.searched.unwrap_or((0.0, 0.0));
        let none = Error::NoStandstill {
            min_s: cfg.min_standstill_s,
            from_s,
            to_s,
        };
        let buf = self.buf;
        let (first, last) = match (buf.first(), buf.last()) {
            (Some(f), Some(l)) => (*f, *l),
            _ if self.searched.is_some() => return Err(none),
            _ => return Err(Error::Empty),
        };
        // The standstill proper: up to the motion that ended it, less the back-off; all of it
        // when it lasted `max_alignment_s` or the walk ended standing.
        let end_t = match self.moved_at {
            Some(t0) => t0 - back_off(t0 - first.t),
            None => last.t + 1e-9,
        };
        let mut n = buf.iter().take_while(|s| s.t <= end_t).count();
        if self.moved_at.is_some() {
            // Keep the cut only if what remains is still a standstill to align on.
            let q = quiet_end(&buf[..n]);
            if q >= 8 && buf[q - 1].t - first.t >= cfg.min_standstill_s {
                n = q;
            }
        }
        if n < 8 || end_t - first.t < cfg.min_standstill_s {
            return Err(none);
        }
        let still = &buf[..n];
        let nf = n as f64;

        let mut dts: Vec<f64> = still.windows(2).map(|w| w[1].t - w[0].t).collect();
        dts.sort_by(f64::total_cmp);
        let dt = dts[dts.len() / 2];

        let mean_w = still.iter().map(|s| s.gyro).sum::<Vector3<f64>>() / nf;
        let mean_abs_wy = still.iter().map(|s| s.gyro.y.abs()).sum::<f64>() / nf;
        let var_w = still
            .iter()
            .map(|s| {
                let mut d = s.gyro - mean_w;
                d.y = s.gyro.y.abs() - mean_abs_wy;
                d.norm_squared()
            })
            .sum::<f64>()
            / (3.0 * nf);
        let sigma_g = var_w.sqrt();
        let g_ref = still.iter().map(|s| s.accel.norm()).sum::<f64>() / nf;
        let sigma_a = (still
            .iter()
            .map(|s| (s.accel.norm() - g_ref).powi(2))
            .sum::<f64>()
            / nf)
            .sqrt();

        // Is the platform turning? A turn about y shows as a mean |ω_y| *and* as gravity
        // turning in the sensor frame by the integrated rate; a gyro bias shows only the first.
        let third = n / 3;
        let mean_f = |s: &[ImuSample]| {
            s.iter().map(|x| x.accel).sum::<Vector3<f64>>() / s.len().max(1) as f64
        };
        let (fa, fb) = (
            mean_f(&still[..third.max(1)]),
            mean_f(&still[n - third.max(1)..]),
        );
        let turn_seen = fa.angle(&fb);
        let span_t = still[n - 1 - third / 2].t - still[third / 2].t;
        let turn_expected = mean_abs_wy * span_t;
        // Gravity turns about the sensor's y axis when the platform turns: the turn the
        // accelerometer sees must be about y and at least half what the gyro says (the gyro's
        // own y bias, up to 0.2 °/s, is a large part of a 0.6 °/s reading).
        let axis_y = fa
            .cross(&fb)
            .try_normalize(1e-12)
            .map_or(0.0, |a| a.y.abs());
        let detected = mean_abs_wy > MIN_PLATFORM_RATE
            && turn_expected > MIN_TURN_SEEN
            && turn_seen > MIN_TURN_SEEN
            && turn_seen > 0.5 * turn_expected
            && axis_y > MIN_AXIS_ALIGNMENT
            && rate_unsteadiness(still, sigma_g) <= MAX_RATE_UNSTEADINESS * mean_abs_wy;

        let (rotation, rotation_detected) = match cfg.rotation {
            Rotation::Auto if detected => (
                Rotation::Continuous {
                    rate_rad_s: mean_abs_wy,
                },
                Some(true),
            ),
            Rotation::Auto => (Rotation::None, Some(false)),
            r => (r, None),
        };
        let rotating = rotation.is_rotating();

        // Gyro bias: the standstill mean, except about the platform axis where the mean is the
        // turn itself (its bias is left to the filter, which observes it through tilt).
        let mut gyro_bias = mean_w;
        if rotating {
            gyro_bias.y = 0.0;
        }
        // Rotate every specific force back into the first sample's frame with the integrated,
        // bias-corrected rate, then level on the mean.
        let mut r_b0_bk = UnitQuaternion::identity();
        let mut f0 = still[0].accel;
        for w in still.windows(2) {
            let dtk = w[1].t - w[0].t;
            let rate = (w[0].gyro + w[1].gyro) * 0.5 - gyro_bias;
            r_b0_bk *= exp(&(rate * dtk));
            f0 += r_b0_bk * w[1].accel;
        }
        f0 /= nf;
        let mut q0 = level(&f0, cfg.heading).ok_or(none)?;
        if cfg.earth_rate {
            // The standstill mean includes Earth rate; the bias is what remains.
            let w_ie_b = q0.inverse() * crate::earth::earth_rate_ned(cfg.latitude);
            gyro_bias -= if rotating {
                Vector3::new(w_ie_b.x, 0.0, w_ie_b.z)
            } else {
                w_ie_b
            };
        }
        q0 = UnitQuaternion::new_normalize(q0.into_inner());
        let (gyro_bias, gyro_bias_sigma) = if rotating {
            (gyro_bias, sigma_g / nf.sqrt())
        } else {
            let tilt = TiltSeen {
                angle: turn_seen,
                span_s: span_t,
                samples: third.max(1),
                noise: sigma_a / g_ref,
            };
            weigh_standstill(still, gyro_bias, &tilt, cfg.filter.gyro_bias_plausible)
        };
        let alignment = Alignment {
            t_start: first.t,
            t_end: still[n - 1].t,
            samples: n,
            dt,
            q0,
            gyro_bias,
            gyro_bias_sigma,
            g_ref,
            sigma_a,
            sigma_g,
            platform_rate: if rotating { mean_abs_wy } else { 0.0 },
            rotation,
            rotation_detected,
        };
        Ok((alignment, buf))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic, roughly uniform noise in [-1, 1).
    fn noise(k: u64, axis: u64) -> f64 {
        let mut x = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(axis * 1442695040888963407);
        x ^= x >> 33;
        x = x.wrapping_mul(0xff51afd7ed558ccd);
        x ^= x >> 33;
        (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// A 2 s standstill with a 0.1 °/s vertical bias and 0.3 °/s of noise, then a second of
    /// the foot starting to move at 2 °/s (below the motion thresholds), then the step: the
    /// bias comes from the still part only.
    #[test]
    fn the_onset_of_the_first_step_is_left_out_of_the_bias() {
        let cfg = Config::default();
        let bias = Vector3::new(0.0, 0.0, f64::to_radians(0.1));
        let sd = f64::to_radians(0.3) * 3f64.sqrt();
        let mut a = Aligner::new();
        let dt = 0.004;
        for k in 0..2000u64 {
            let t = k as f64 * dt;
            let mut w = bias + Vector3::new(noise(k, 0), noise(k, 1), noise(k, 2)) * sd;
            if t >= 2.0 {
                w += Vector3::new(0.0, f64::to_radians(-2.0), f64::to_radians(2.0));
            }
            if t >= 3.0 {
                w += Vector3::new(0.0, 1.0, 0.0);
            }
            if a.push(ImuSample::new(t, [0.0, 0.0, 9.8], w.into()), &cfg) {
                break;
            }
        }
        let (al, _) = a.finish(&cfg).unwrap();
        assert!(
            (al.t_end - 2.0).abs() < 0.15,
            "standstill ends at {} s",
            al.t_end
        );
        let dz = (al.gyro_bias.z - bias.z).to_degrees();
        assert!(dz.abs() < 0.03, "z bias off by {dz} °/s");
    }

    /// A 2 s standstill turning about y at 0.4 °/s on average: a platform turning steadily is
    /// one; a foot rocking heel to toe, in 0.3 s fits between 0 and 0.8 °/s, is not.
    #[test]
    fn a_rocking_foot_is_not_a_turning_platform() {
        let cfg = Config::default();
        let dt = 0.005;
        let detect = |rocking: bool| {
            let mut a = Aligner::new();
            let mut angle = 0.0f64;
            for k in 0..400u64 {
                let t = k as f64 * dt;
                let rate = if rocking {
                    if ((t / 0.3) as u64).is_multiple_of(2) {
                        0.8
                    } else {
                        0.0
                    }
                } else {
                    0.4
                };
                let rate = f64::to_radians(rate);
                angle += rate * dt;
                let w = Vector3::new(0.0, rate, 0.0)
                    + Vector3::new(noise(k, 0), noise(k, 1), noise(k, 2)) * 1e-4;
                // Gravity turns about y with the foot, in the sensor frame.
                let f = Vector3::new(-9.8 * angle.sin(), 0.0, 9.8 * angle.cos());
                a.push(ImuSample::new(t, f.into(), w.into()), &cfg);
            }
            let (al, _) = a.finish(&cfg).unwrap();
            al.rotation_detected
        };
        assert_eq!(detect(false), Some(true));
        assert_eq!(detect(true), Some(false));
    }
}
