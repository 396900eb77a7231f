//! Checks shared by every format, run on each sample in SI units (field note 6: say what was
//! dropped, refuse what cannot be trusted, and name the line).
//!
//! The first [`WINDOW`] samples are held back (constant memory) so that the nominal sample
//! period, the plausibility of the rate and the units at rest are judged before anything is
//! handed on; later samples pass straight through.

use std::collections::VecDeque;

use nav::ImuSample;

use super::error::{IngestError, IngestErrorKind, Location, TimePair};
use super::{AccelUnit, Caller, G, GyroUnit, Report, TimeUnit};

/// Samples held back to estimate the nominal period: 50 periods, as the median needs.
pub const WINDOW: usize = 51;
/// Fewest periods from which the rate is judged; a shorter file is too short to say.
pub const MIN_PERIODS_FOR_RATE: usize = 10;
/// Slowest and fastest plausible rates for a foot-mounted IMU: a stride lasts about a second
/// and stance a few tenths, so below 20 Hz there is no stance to detect; above 5 kHz no
/// consumer IMU streams, and a time column in ms or ticks would land there.
pub const MIN_RATE_HZ: f64 = 20.0;
pub const MAX_RATE_HZ: f64 = 5_000.0;
/// A gap is a step longer than this many nominal periods. 5.5 rather than 5: real steps come
/// in whole periods (x-io's walk has one of exactly 5.0, four samples lost), and the half
/// keeps a step of five periods from flickering in and out with the clock's rounding.
pub const GAP_PERIODS: f64 = 5.5;
/// Beyond these a sample is not a foot-mounted IMU in these units (heel strikes reach about
/// 10–20 g, foot rotation about 15 rad/s): most likely the units are wrong.
pub const MAX_ACCEL_G: f64 = 50.0;
pub const MAX_GYRO_RAD_S: f64 = 50.0;
/// The start is "at rest" when |accel| varies by less than this fraction of its mean.
pub const AT_REST_SPREAD: f64 = 0.05;
/// Fewest samples from which rest and its magnitude are judged.
pub const MIN_SAMPLES_AT_REST: usize = 10;
/// At rest, the RMS of the change in angular rate from one sample to the next is the gyro's
/// white noise: under 0.035 rad/s in every walk of the development set (0.009 to 0.032), and
/// about 0.2 for a gyro in °/s read as rad/s (the x-io walk: 0.22). A foot's own motion is
/// smooth at these rates, so jitter over this at rest means °/s. The aligner would take that
/// noise for motion (0.2 rad/s) and report "no initial standstill" instead.
pub const MAX_GYRO_JITTER_AT_REST_RAD_S: f64 = 0.1;
/// A walking or running foot turns at up to about 15 rad/s (14.1 in the fastest run of the
/// development set); rates peaking above this in a walk read as rad/s are °/s.
pub const MAX_FOOT_RATE_RAD_S: f64 = 20.0;
/// A still gyro reads under this [rad/s] (11 °/s: MEMS biases are a few °/s, a rotating
/// platform turns at up to 0.1 rad/s); it is also the rate above which the aligner will not
/// begin a standstill (`nav::align`'s start rate). A still start whose rate stays above it,
/// while the same numbers in °/s would be under it, is a gyro in °/s read as rad/s: a
/// low-noise one, whose jitter passes [`MAX_GYRO_JITTER_AT_REST_RAD_S`], would otherwise
/// only ever be told as "no initial standstill" (and a live walk has no samples ahead to
/// judge by). A guess, so it is made only where the layout states no unit (canonical CSV, a
/// declared `--columns` layout, a live walk): every vendor export pednav reads documents its
/// gyro's unit (each reader's module docs cite where), or states it in the file (Shimmer's
/// units row, an Xsens preamble naming °/s), and that unit is read, not guessed over.
pub const MAX_GYRO_AT_REST_RAD_S: f64 = 0.2;

/// The shared checks, and the queue of samples that passed them.
#[derive(Debug, Clone)]
pub(crate) struct Validator {
    units: (AccelUnit, GyroUnit),
    /// Factor from the time column's unit to seconds (1 unless declared).
    time_si: f64,
    prev: Option<ImuSample>,
    window: VecDeque<(Location, ImuSample)>,
    ready: VecDeque<(Location, ImuSample)>,
    /// Set once the window has been judged.
    primed: bool,
    nominal_period: Option<f64>,
    warned_duplicate: bool,
    /// The layout states its units (see [`MAX_GYRO_AT_REST_RAD_S`]).
    units_stated: bool,
}

impl Validator {
    pub fn new(units: (AccelUnit, GyroUnit), time_si: f64) -> Self {
        Self {
            units,
            time_si,
            prev: None,
            window: VecDeque::with_capacity(WINDOW),
            ready: VecDeque::with_capacity(WINDOW),
            primed: false,
            nominal_period: None,
            warned_duplicate: false,
            units_stated: false,
        }
    }

    /// The layout read states (or documents) its units: the at-rest guess of
    /// [`MAX_GYRO_AT_REST_RAD_S`] is not made.
    pub fn units_stated(mut self, stated: bool) -> Self {
        self.units_stated = stated;
        self
    }

    /// A sample that has passed every check, with where it was read, if one is waiting.
    pub fn pop(&mut self) -> Option<(Location, ImuSample)> {
        self.ready.pop_front()
    }

    /// Forget everything waiting (after an error, nothing more is handed on).
    pub fn clear(&mut self) {
        self.window.clear();
        self.ready.clear();
    }

    /// Check one sample and queue it (or drop it as an exact repeat).
    pub fn push(
        &mut self,
        at: Location,
        s: ImuSample,
        report: &mut Report,
    ) -> Result<(), IngestError> {
        let fail = |kind| Err(IngestError::new(at, kind));
        if let Some(kind) = non_finite(&s) {
            return fail(kind);
        }
        if let Some(kind) = self.implausible(&s) {
            return fail(kind);
        }
        if let Some(prev) = self.prev {
            if s == prev {
                report.stats.duplicates_dropped += 1;
                if !self.warned_duplicate {
                    self.warned_duplicate = true;
                    report.warn(
                        at,
                        "dropped a row identical to the previous one (later repeats are only \
                         counted)"
                            .to_string(),
                    );
                }
                return Ok(());
            }
            if s.t == prev.t {
                return fail(IngestErrorKind::TimeRepeated {
                    t: s.t,
                    detail: ", with different values",
                });
            }
            if s.t < prev.t {
                let times = TimePair {
                    t: s.t,
                    prev: prev.t,
                };
                return fail(IngestErrorKind::TimeBackwards(times));
            }
            if self.primed {
                self.check_gap(at, prev.t, s.t, report);
            }
        }
        self.prev = Some(s);
        if self.primed {
            self.ready.push_back((at, s));
        } else {
            self.window.push_back((at, s));
            if self.window.len() >= WINDOW {
                self.prime(report)?;
            }
        }
        Ok(())
    }

    /// The input has ended: judge whatever the window holds.
    pub fn finish(&mut self, report: &mut Report) -> Result<(), IngestError> {
        if self.primed {
            Ok(())
        } else {
            self.prime(report)
        }
    }

    fn prime(&mut self, report: &mut Report) -> Result<(), IngestError> {
        self.primed = true;
        let Some(&(first_at, _)) = self.window.front() else {
            return Ok(());
        };
        self.nominal_period = self.check_rate()?;
        self.check_units_at_rest(first_at, report)?;
        let window = std::mem::take(&mut self.window);
        let mut prev_t = None;
        for (at, s) in window {
            if let Some(prev_t) = prev_t {
                self.check_gap(at, prev_t, s.t, report);
            }
            prev_t = Some(s.t);
            self.ready.push_back((at, s));
        }
        Ok(())
    }

    /// The median period of the samples held back, refused if its rate is implausible once
    /// there are [`MIN_PERIODS_FOR_RATE`] periods to judge by. A live walk asks after each
    /// batch, before the window is full, so that a 10 Hz stream is refused at its first
    /// batches rather than at its end.
    pub fn check_rate(&self) -> Result<Option<f64>, IngestError> {
        let Some(&(first_at, _)) = self.window.front() else {
            return Ok(self.nominal_period);
        };
        let mut periods: Vec<f64> = self
            .window
            .iter()
            .zip(self.window.iter().skip(1))
            .map(|((_, a), (_, b))| b.t - a.t)
            .collect();
        if periods.is_empty() {
            return Ok(None);
        }
        periods.sort_by(f64::total_cmp);
        let median = periods[periods.len() / 2];
        let rate_hz = 1.0 / median;
        if periods.len() >= MIN_PERIODS_FOR_RATE && !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate_hz)
        {
            // A time column in ms read as s shows a rate a thousand times too low: name the
            // unit that brings it into the bounds, if one does.
            let time_unit = TimeUnit::ALL.into_iter().find(|u| {
                let k = self.time_si / u.to_si();
                k > 1.5 && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&(rate_hz * k))
            });
            let kind = IngestErrorKind::ImplausibleRate {
                rate_hz,
                periods: periods.len(),
                min_hz: MIN_RATE_HZ,
                max_hz: MAX_RATE_HZ,
                time_unit,
                caller: Caller::Cli,
            };
            return Err(IngestError::new(first_at, kind));
        }
        Ok(Some(median))
    }

    /// Whether the window has been judged (every later sample passes straight through).
    pub fn primed(&self) -> bool {
        self.primed
    }

    fn check_gap(&mut self, at: Location, prev_t: f64, t: f64, report: &mut Report) {
        let Some(period) = self.nominal_period else {
            return;
        };
        let step = t - prev_t;
        if step > GAP_PERIODS * period {
            report.stats.gaps += 1;
            report.warn(
                at,
                format!(
                    "gap of {:.4} s ({:.1} sample periods of {:.2} ms) after t = {} s",
                    nav::error::Num(step),
                    step / period,
                    period * 1e3,
                    nav::error::Num(prev_t)
                ),
            );
        }
    }

    /// A file in g read as m/s² (or the reverse) shows at rest as |accel| ≈ 1 (or ≈ 96): say
    /// which option fixes it, before any sample is handed on.
    fn check_units_at_rest(&self, at: Location, report: &mut Report) -> Result<(), IngestError> {
        if self.window.len() < MIN_SAMPLES_AT_REST {
            return Ok(());
        }
        let n = self.window.len() as f64;
        let mags: Vec<f64> = self.window.iter().map(|(_, s)| s.accel.norm()).collect();
        let mean = mags.iter().sum::<f64>() / n;
        let spread = (mags.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / n).sqrt();
        if mean <= 0.0 || spread > AT_REST_SPREAD * mean {
            return Ok(()); // moving from the start: nothing to judge by
        }
        let in_g = mean / G;
        match self.units.0 {
            // Read as m/s², a file in g shows |a| ≈ 1 m/s² ≈ 0.1 g.
            AccelUnit::Mps2 if (0.05..0.2).contains(&in_g) => Err(IngestError::new(
                at,
                IngestErrorKind::AccelLooksLikeG {
                    magnitude: mean,
                    caller: Caller::Cli,
                },
            )),
            // Read as g, a file in m/s² shows |a| ≈ 9.8 g.
            AccelUnit::G if (5.0..20.0).contains(&in_g) => Err(IngestError::new(
                at,
                IngestErrorKind::AccelLooksLikeMps2 {
                    magnitude: in_g,
                    caller: Caller::Cli,
                },
            )),
            _ => {
                if !(0.5..2.0).contains(&in_g) {
                    report.warn(
                        at,
                        format!(
                            "accelerometer magnitude at rest is {mean:.2} m/s² ({in_g:.2} g), far \
                             from 1 g; check the units"
                        ),
                    );
                }
                // The accelerometer's units first: a file wrong in both hears of it first.
                self.check_gyro_at_rest(at)
            }
        }
    }

    /// A gyro in °/s read as rad/s, told by its noise at rest (see
    /// [`MAX_GYRO_JITTER_AT_REST_RAD_S`]).
    fn check_gyro_at_rest(&self, at: Location) -> Result<(), IngestError> {
        if self.units.1 == GyroUnit::Rad {
            let jumps: Vec<f64> = self
                .window
                .iter()
                .zip(self.window.iter().skip(1))
                .map(|((_, a), (_, b))| (b.gyro - a.gyro).norm_squared())
                .collect();
            let jitter = (jumps.iter().sum::<f64>() / jumps.len().max(1) as f64).sqrt();
            if jitter > MAX_GYRO_JITTER_AT_REST_RAD_S {
                let evidence = format!(
                    "at rest the rate jumps by {jitter:.2} rad/s (RMS) from one sample to the \
                     next, more than any gyro's noise ({MAX_GYRO_JITTER_AT_REST_RAD_S} rad/s)"
                );
                let caller = Caller::Cli;
                let kind = IngestErrorKind::GyroLooksLikeDeg { evidence, caller };
                return Err(IngestError::new(at, kind));
            }
            // The smallest rate of the window: a still gyro's every sample is under the bound.
            let least = self
                .window
                .iter()
                .map(|(_, s)| s.gyro.norm())
                .fold(f64::INFINITY, f64::min);
            if !self.units_stated
                && least > MAX_GYRO_AT_REST_RAD_S
                && least.to_radians() < MAX_GYRO_AT_REST_RAD_S
            {
                let evidence = format!(
                    "at rest the rate never drops below {least:.2} rad/s, more than a still \
                     gyro reads ({MAX_GYRO_AT_REST_RAD_S} rad/s)"
                );
                let caller = Caller::Cli;
                let kind = IngestErrorKind::GyroLooksLikeDeg { evidence, caller };
                return Err(IngestError::new(at, kind));
            }
        }
        Ok(())
    }

    fn implausible(&self, s: &ImuSample) -> Option<IngestErrorKind> {
        let a = s.accel.norm();
        if a > MAX_ACCEL_G * G {
            return Some(IngestErrorKind::ImplausibleAccel {
                mps2: a,
                limit_g: MAX_ACCEL_G,
                unit: (self.units.0 == AccelUnit::G).then_some("mps2"),
                caller: Caller::Cli,
            });
        }
        let w = s.gyro.norm();
        if w > MAX_GYRO_RAD_S {
            return Some(IngestErrorKind::ImplausibleGyro {
                rad_s: w,
                limit: MAX_GYRO_RAD_S,
                unit: (self.units.1 == GyroUnit::Rad).then_some("deg"),
                caller: Caller::Cli,
            });
        }
        None
    }
}

/// Text formats refuse non-finite numbers as they parse them, naming the column; this catches
/// the rest (a binary record may carry NaN).
fn non_finite(s: &ImuSample) -> Option<IngestErrorKind> {
    let values = [
        ("t", s.t),
        ("ax", s.accel.x),
        ("ay", s.accel.y),
        ("az", s.accel.z),
        ("gx", s.gyro.x),
        ("gy", s.gyro.y),
        ("gz", s.gyro.z),
    ];
    values
        .iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(name, v)| IngestErrorKind::NotFinite {
            column: name.to_string(),
            text: v.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::super::{Caller, IngestOptions, SampleReader};

    fn csv(rows: impl Iterator<Item = String>) -> String {
        let mut s = "t,ax,ay,az,gx,gy,gz\n".to_string();
        rows.for_each(|r| s.push_str(&r));
        s
    }

    fn still(t: f64) -> String {
        format!("{t},0,0.1,9.8,0,0,0\n")
    }

    #[test]
    fn a_gap_is_a_warning_naming_the_line_and_its_length() {
        let times = (0..60)
            .filter(|i| !(30..=36).contains(i))
            .map(|i| f64::from(i) * 0.01);
        let input = csv(times.map(still));
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.by_ref().collect::<Result<Vec<_>, _>>().unwrap().len(), 53);
        assert_eq!(r.stats().gaps, 1);
        let w = r.take_warnings();
        assert_eq!(w.len(), 1);
        assert!(
            w[0].to_string().starts_with(
                "line 32: gap of 0.0800 s (8.0 sample periods of 10.00 ms) after t = 0.29"
            ),
            "{}",
            w[0]
        );
    }

    #[test]
    fn five_periods_is_not_yet_a_gap() {
        let times = (0..60)
            .filter(|i| !(30..=33).contains(i))
            .map(|i| f64::from(i) * 0.01);
        let input = csv(times.map(still));
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert!(r.by_ref().all(|s| s.is_ok()));
        assert_eq!(r.stats().gaps, 0);
    }

    #[test]
    fn an_implausible_rate_is_an_error() {
        let input = csv((0..20).map(|i| still(f64::from(i))));
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .unwrap()
            .filter_map(Result::err)
            .next()
            .unwrap();
        assert_eq!(
            e.to_string(),
            "line 2: sample rate 1.0 Hz (median of the first 19 sample periods) is outside 20 Hz \
             to 5000 Hz; is the time column in ms? pass --time-unit ms"
        );
        // 10 Hz in seconds: no unit brings it into the bounds.
        let input = csv((0..20).map(|i| still(f64::from(i) * 0.1)));
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .unwrap()
            .find_map(Result::err)
            .unwrap();
        assert!(
            e.to_string()
                .ends_with("a foot-mounted IMU must sample at least that fast to see each stance"),
            "{e}"
        );
    }

    /// A still gyro's noise in °/s, read as rad/s, is refused as such, in the caller's words,
    /// before the filter could take it for motion; the same noise in rad/s passes.
    #[test]
    fn gyro_noise_in_degrees_at_rest_names_the_unit() {
        let noisy = |scale: f64| {
            csv((0..60).map(move |i| {
                let w = if i % 2 == 0 { 0.2 } else { -0.2 } * scale;
                format!("{},0,0.1,9.8,{w},{},0\n", f64::from(i) * 0.01, -w)
            }))
        };
        let read = |input: String, caller| {
            let opts = IngestOptions {
                caller,
                ..Default::default()
            };
            SampleReader::new(input.as_bytes(), &opts)
                .unwrap()
                .find_map(Result::err)
                .map(|e| e.to_string())
        };
        let e = read(noisy(1.0), Caller::Cli).unwrap();
        assert!(
            e.starts_with("line 2: the angular rates look like °/s, not rad/s: at rest the rate jumps by 0.57 rad/s"),
            "{e}"
        );
        assert!(e.ends_with("; pass --gyro-unit deg"), "{e}");
        assert!(
            read(noisy(1.0), Caller::Http)
                .unwrap()
                .ends_with("; pass gyro_unit=deg")
        );
        assert!(
            read(noisy(1.0), Caller::Live)
                .unwrap()
                .ends_with("; pass \"gyro_unit\":\"deg\"")
        );
        // The same noise in rad/s of a gyro in °/s (0.2 °/s) is a gyro's noise.
        assert_eq!(read(noisy(std::f64::consts::PI / 180.0), Caller::Cli), None);
    }

    #[test]
    fn a_huge_rate_in_a_degree_file_read_as_radians_gets_a_hint() {
        let input = csv((0..3).map(|i| format!("{},0,0,9.8,200,0,0\n", f64::from(i) * 0.01)));
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .unwrap()
            .filter_map(Result::err)
            .next()
            .unwrap();
        assert_eq!(
            e.to_string(),
            "line 2: angular rate magnitude 200.0 rad/s exceeds 50 rad/s; is the file in °/s? \
             (pass --gyro-unit deg)"
        );
    }

    #[test]
    fn a_huge_acceleration_is_an_error() {
        let input = csv(std::iter::once("0,0,0,600,0,0,0\n".to_string()));
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .unwrap()
            .filter_map(Result::err)
            .next()
            .unwrap();
        assert_eq!(
            e.to_string(),
            "line 2: accelerometer magnitude 600.0 m/s² (61.2 g) exceeds 50 g"
        );
    }

    #[test]
    fn an_error_ends_the_stream_and_drops_what_was_held_back() {
        let mut rows: Vec<String> = (0..5).map(|i| still(f64::from(i) * 0.01)).collect();
        rows.push("0.05,0,0,9.8,x,0,0\n".into());
        rows.push(still(0.06));
        let input = csv(rows.into_iter());
        let got: Vec<_> = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .unwrap()
            .collect();
        assert_eq!(got.len(), 1);
        assert!(got[0].is_err());
    }
}
