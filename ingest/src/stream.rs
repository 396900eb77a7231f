//! The checks of a live walk, a batch at a time: the same [`Validator`] an uploaded file
//! passes through (finiteness, magnitude bounds, time order, exact repeats dropped, the rate
//! bounds, the units at rest), so that what a live walk acknowledges an upload of the same
//! samples would have taken. A batch is checked whole before it is acknowledged: all of it
//! is taken, or none of it and the walk's state is as before.

use nav::ImuSample;

use super::error::{IngestError, IngestErrorKind, Location};
use super::validate::Validator;
use super::{AccelUnit, Caller, GyroUnit, IngestOptions, Report, TimeUnit};

/// Values in a live sample row: t, ax, ay, az, gx, gy, gz.
pub const ROW: usize = 7;

/// A batch as taken: its rows as sent (the declared units), less the exact repeats.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    pub rows: Vec<[f64; ROW]>,
    /// Rows identical to the one before them, dropped as an upload drops them.
    pub dropped: usize,
}

/// Why a batch was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct BatchRefused {
    /// The sample and what was wrong, in a live `start`'s words.
    pub message: String,
    /// The walk's declared units are wrong (told at rest): no later batch can be taken
    /// either, so the walk cannot go on and must say so rather than refuse every batch.
    pub units: bool,
}

/// One live walk's checks so far.
#[derive(Debug, Clone)]
pub struct BatchChecks {
    validator: Validator,
    report: Report,
    accel_si: f64,
    gyro_si: f64,
    time_si: f64,
    /// Samples taken so far (repeats included), to name a sample in messages.
    seen: u64,
}

impl BatchChecks {
    /// The checks for rows in the units `opts` declares (m/s², rad/s and s unless it says).
    pub fn new(opts: &IngestOptions) -> Self {
        let units = (
            opts.accel_unit.unwrap_or(AccelUnit::Mps2),
            opts.gyro_unit.unwrap_or(GyroUnit::Rad),
        );
        let time_si = opts.time_unit.map_or(1.0, TimeUnit::to_si);
        Self {
            validator: Validator::new(units, time_si),
            report: Report::default(),
            accel_si: units.0.to_si(),
            gyro_si: units.1.to_si(),
            time_si,
            seen: 0,
        }
    }

    /// Check one batch; on an error nothing of it is taken. The error names the walk's
    /// sample (counted from 1 over every batch) and the start setting that fixes it, as a
    /// live `start` spells it.
    pub fn batch(&mut self, rows: &[Vec<f64>]) -> Result<Checked, BatchRefused> {
        let before = self.clone();
        let result = self.try_batch(rows);
        // Warnings have nowhere to go on a live walk: only the counts are kept, so memory
        // stays flat.
        self.report.warnings.clear();
        if result.is_err() {
            *self = before;
        }
        result
    }

    fn try_batch(&mut self, rows: &[Vec<f64>]) -> Result<Checked, BatchRefused> {
        let said = |e: IngestError| {
            let e = e.for_caller(Caller::Live);
            let units = matches!(
                e.kind,
                IngestErrorKind::AccelLooksLikeG { .. }
                    | IngestErrorKind::AccelLooksLikeMps2 { .. }
                    | IngestErrorKind::GyroLooksLikeDeg { .. }
            );
            let message = format!("{}: {}", e.location, e.kind);
            BatchRefused { message, units }
        };
        let bad = |message: String| BatchRefused {
            message,
            units: false,
        };
        let mut out = Vec::with_capacity(rows.len());
        let mut dropped = 0;
        for r in rows {
            self.seen += 1;
            let at = Location::Sample(self.seen);
            let Ok(r) = <[f64; ROW]>::try_from(r.as_slice()) else {
                return Err(bad(format!(
                    "{at}: {} values; each is [t, ax, ay, az, gx, gy, gz]",
                    r.len()
                )));
            };
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                let column = super::CANONICAL_COLUMNS[j].to_string();
                let kind = IngestErrorKind::NotFinite {
                    column,
                    text: r[j].to_string(),
                };
                return Err(said(IngestError::new(at, kind)));
            }
            let (ka, kg) = (self.accel_si, self.gyro_si);
            let s = ImuSample::new(
                r[0] * self.time_si,
                [r[1] * ka, r[2] * ka, r[3] * ka],
                [r[4] * kg, r[5] * kg, r[6] * kg],
            );
            let repeats = self.report.stats.duplicates_dropped;
            self.validator.push(at, s, &mut self.report).map_err(said)?;
            if self.report.stats.duplicates_dropped > repeats {
                dropped += 1;
            } else {
                out.push(r);
            }
            // The samples themselves are the caller's: only the verdict is wanted here.
            while self.validator.pop().is_some() {}
        }
        // Before the window is full, judge the rate on what there is: a 10 Hz walk is
        // refused at its first batches, not at its end.
        if !self.validator.primed() {
            self.validator.check_rate().map_err(said)?;
        }
        Ok(Checked { rows: out, dropped })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(i: usize, period: f64) -> Vec<f64> {
        vec![i as f64 * period, 0.0, 0.1, 9.8, 0.001, 0.0, -0.001]
    }

    #[test]
    fn exact_repeats_are_dropped_and_counted_not_refused() {
        let mut c = BatchChecks::new(&IngestOptions::default());
        let mut rows: Vec<Vec<f64>> = (0..20).map(|i| still(i, 0.01)).collect();
        rows.insert(5, rows[4].clone());
        let got = c.batch(&rows).unwrap();
        assert_eq!(got.dropped, 1);
        assert_eq!(got.rows.len(), 20);
        // A repeat of the last row of the batch before is dropped too.
        let next = vec![still(19, 0.01), still(20, 0.01)];
        let got = c.batch(&next).unwrap();
        assert_eq!((got.dropped, got.rows.len()), (1, 1));
    }

    #[test]
    fn a_huge_finite_sample_is_refused_and_nothing_of_its_batch_is_taken() {
        let mut c = BatchChecks::new(&IngestOptions::default());
        let mut rows: Vec<Vec<f64>> = (0..5).map(|i| still(i, 0.01)).collect();
        rows[3][1] = 1e308;
        let e = c.batch(&rows).unwrap_err();
        assert!(!e.units);
        let e = e.message;
        assert!(
            e.starts_with("sample 4: accelerometer magnitude") && e.contains("exceeds 50 g"),
            "{e}"
        );
        // The state is as before the refused batch: the same rows, fixed, are taken.
        rows[3][1] = 0.0;
        assert_eq!(c.batch(&rows).unwrap().rows.len(), 5);
    }

    #[test]
    fn a_10_hz_walk_is_refused_at_its_first_batch_of_eleven() {
        let mut c = BatchChecks::new(&IngestOptions::default());
        let rows: Vec<Vec<f64>> = (0..20).map(|i| still(i, 0.1)).collect();
        assert!(c.batch(&rows[..5]).is_ok());
        let e = c.batch(&rows[5..]).unwrap_err().message;
        assert!(e.starts_with("sample 1: sample rate 10.0 Hz"), "{e}");
        // A 100 Hz walk timed in ms, declared as such, passes.
        let opts = IngestOptions {
            time_unit: Some(TimeUnit::Ms),
            ..Default::default()
        };
        let mut c = BatchChecks::new(&opts);
        let ms: Vec<Vec<f64>> = (0..20).map(|i| still(i, 10.0)).collect();
        assert!(c.batch(&ms).is_ok(), "100 Hz in ms");
    }

    #[test]
    fn units_at_rest_are_checked_in_a_live_start_s_words() {
        let opts = IngestOptions {
            accel_unit: Some(AccelUnit::Mps2),
            ..Default::default()
        };
        let mut c = BatchChecks::new(&opts);
        let rows: Vec<Vec<f64>> = (0..60)
            .map(|i| vec![i as f64 * 0.01, 0.0, 0.01, 1.0, 0.0, 0.0, 0.0])
            .collect();
        let e = c.batch(&rows).unwrap_err();
        assert!(e.units, "wrong units end the walk");
        assert!(
            e.message
                .ends_with("looks like g; pass \"accel_unit\":\"g\""),
            "{e}"
        );
        let e = c
            .batch(&[vec![0.0, f64::NAN, 0.0, 9.8, 0.0, 0.0, 0.0]])
            .unwrap_err();
        assert_eq!(e.message, "sample 1: ax: NaN is not a finite number");
        assert!(!e.units);
    }

    /// A low-noise gyro in °/s, still, with a bias of a few °/s: its jitter passes the noise
    /// check, and read as rad/s its rate never falls to what the aligner starts on, so the
    /// walk could only ever fail as "no initial standstill". It is told at rest instead.
    #[test]
    fn a_low_noise_gyro_in_degrees_is_told_at_rest() {
        let mut c = BatchChecks::new(&IngestOptions::default());
        let rows: Vec<Vec<f64>> = (0..60)
            .map(|i| {
                let n = 0.02 * ((i * 7919) % 13) as f64 / 13.0;
                vec![i as f64 * 0.01, 0.0, 0.1, 9.8, 0.4 + n, -0.3, 0.25 - n]
            })
            .collect();
        let e = c.batch(&rows).unwrap_err();
        assert!(e.units);
        assert!(
            e.message.contains("never drops below 0.5")
                && e.message.ends_with("pass \"gyro_unit\":\"deg\""),
            "{e}"
        );
        // The same numbers declared in °/s are a still gyro.
        let opts = IngestOptions {
            gyro_unit: Some(GyroUnit::Deg),
            ..Default::default()
        };
        assert!(BatchChecks::new(&opts).batch(&rows).is_ok());
        // In rad/s a still gyro that reads under the bound passes.
        let small: Vec<Vec<f64>> = rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r[4..].iter_mut().for_each(|w| *w *= 0.2);
                r
            })
            .collect();
        assert!(
            BatchChecks::new(&IngestOptions::default())
                .batch(&small)
                .is_ok()
        );
    }
}
