//! One job: the stored upload through [`crate::process::run`], into what the store keeps.
//! Blocking and CPU-bound: the worker calls it on tokio's blocking pool.

use crate::process::{self, ProcessError};
use crate::settings::Settings;
use crate::store::Batches;
use ingest::{Caller, ReferencePoint, SampleReader, read_reference};
use nav::pipeline::{Estimate, Footfall, Sink};
use std::io::BufRead;

/// Bytes per stored trajectory point: t, north, east, down as little-endian f64.
pub const POINT_BYTES: usize = 32;

/// What a done job stores.
#[derive(Debug)]
pub struct Output {
    /// The [`crate::process::Summary`] as JSON: exactly what `pednav process --json` prints.
    pub metrics: String,
    /// [`POINT_BYTES`] per sample.
    pub points: Vec<u8>,
    /// JSON array of the footfalls.
    pub footfalls: String,
    /// The [`BiasSeries`] as JSON.
    pub biases: String,
}

/// Why a job failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The walk or its settings: running it again gives the same answer.
    #[error("{0}")]
    Bad(String),
    /// Anything else; worth another attempt.
    #[error("{0}")]
    Internal(String),
}

/// A footfall as stored: the core's [`Footfall`], readable back.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StoredFootfall {
    pub index: u64,
    /// When the stance began [s].
    pub t: f64,
    /// Where the foot rests [m, NED from the start].
    pub position: [f64; 3],
}

/// A series is thinned until it has fewer rows than twice this (and then has at least this
/// many, the walk permitting): enough for a plot as wide as a screen, small next to the track.
pub const BIAS_ROWS: usize = 1000;

/// The gyro bias estimates over the walk with their 1σ [°/s, sensor frame]: the gyro columns
/// of `pednav process --out`'s `biases.csv`, at every `stride`-th sample (a power of two) and
/// the last, so an hour at 200 Hz keeps about 1,400 rows. Columns, to keep the JSON small.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BiasSeries {
    /// Samples between two rows.
    pub stride: usize,
    /// Walk time [s].
    pub t: Vec<f64>,
    pub gyro_bias_deg_s: Vec<[f64; 3]>,
    pub gyro_bias_sigma_deg_s: Vec<[f64; 3]>,
}

impl Default for BiasSeries {
    fn default() -> Self {
        Self {
            stride: 1,
            t: Vec::new(),
            gyro_bias_deg_s: Vec::new(),
            gyro_bias_sigma_deg_s: Vec::new(),
        }
    }
}

type BiasRow = (f64, [f64; 3], [f64; 3]);

/// Keep the elements at even indices.
fn keep_even<T>(v: &mut Vec<T>) {
    let mut i = 0;
    v.retain(|_| {
        i += 1;
        i % 2 == 1
    });
}

/// Builds a [`BiasSeries`] as the samples stream, in memory bounded by `2 * BIAS_ROWS` rows:
/// when the rows reach that, every other one goes and the stride doubles.
#[derive(Default)]
struct BiasThinner {
    series: BiasSeries,
    seen: usize,
    last: Option<BiasRow>,
}

impl BiasThinner {
    fn push(&mut self, row: BiasRow) {
        let s = &mut self.series;
        if self.seen.is_multiple_of(s.stride) {
            s.t.push(row.0);
            s.gyro_bias_deg_s.push(row.1);
            s.gyro_bias_sigma_deg_s.push(row.2);
            if s.t.len() >= 2 * BIAS_ROWS {
                keep_even(&mut s.t);
                keep_even(&mut s.gyro_bias_deg_s);
                keep_even(&mut s.gyro_bias_sigma_deg_s);
                s.stride *= 2;
            }
        }
        self.seen += 1;
        self.last = Some(row);
    }

    /// The series, with the last sample's row (the final estimates) if not in it already.
    fn finish(mut self) -> BiasSeries {
        if let Some((t, b, sg)) = self.last
            && self.series.t.last() != Some(&t)
        {
            self.series.t.push(t);
            self.series.gyro_bias_deg_s.push(b);
            self.series.gyro_bias_sigma_deg_s.push(sg);
        }
        self.series
    }
}

#[derive(Default)]
struct Collect {
    points: Vec<u8>,
    footfalls: Vec<StoredFootfall>,
    biases: BiasThinner,
}

impl Sink for Collect {
    fn estimate(&mut self, e: &Estimate) {
        for v in [e.t, e.p.x, e.p.y, e.p.z] {
            self.points.extend_from_slice(&v.to_le_bytes());
        }
        self.biases.push((
            e.t,
            process::deg3(&e.gyro_bias),
            process::deg3(&e.gyro_bias_sigma),
        ));
    }
    fn footfall(&mut self, f: &Footfall) {
        self.footfalls.push(StoredFootfall {
            index: f.index,
            t: f.t,
            position: f.position,
        });
    }
}

/// Process `upload` with `settings` (the session's stored settings JSON), against the
/// `reference` track if one was uploaded: what `pednav process --json [--reference R]
/// [--fit-heading]` does with the same files. A zip upload may decode to `max_decoded`
/// bytes (the server's upload limit).
pub fn run(
    upload: &[u8],
    reference: Option<&[u8]>,
    settings: &str,
    max_decoded: u64,
) -> Result<Output, RunError> {
    let settings = stored(settings)?;
    let reference = match reference {
        None => None,
        Some(r) => Some(
            read_reference(r).map_err(|e| RunError::Bad(format!("the reference track: {e}")))?,
        ),
    };
    let reader = SampleReader::with_limit(upload, &settings.ingest, max_decoded)
        .map_err(|e| bad(e.into()))?;
    output(reader, &settings, reference.as_deref())
}

/// Process a live walk's stored `batches` with `settings` (its stored settings JSON): the
/// rows go straight to the reader, which takes them as it takes the walk's CSV (`/raw`), so
/// the result is what `pednav process --json` gives for that CSV, with no text written or
/// parsed.
pub fn run_live(batches: Batches, settings: &str) -> Result<Output, RunError> {
    let settings = stored(settings)?;
    let reader = SampleReader::from_rows(crate::store::batch_rows(batches), &settings.ingest)
        .map_err(|e| bad(e.into()))?;
    output(reader, &settings, None)
}

/// The session's stored settings, its errors to be read over HTTP.
fn stored(settings: &str) -> Result<Settings, RunError> {
    let mut settings = Settings::from_stored(settings).map_err(RunError::Internal)?;
    // The session's error is read over HTTP: its fixes are named as query parameters.
    settings.ingest.caller = Caller::Http;
    Ok(settings)
}

fn bad(e: ProcessError) -> RunError {
    RunError::Bad(e.to_string())
}

/// The walk `reader` gives through the filter, into what the store keeps.
fn output<R: BufRead + Send>(
    reader: SampleReader<R>,
    settings: &Settings,
    reference: Option<&[ReferencePoint]>,
) -> Result<Output, RunError> {
    let mut sink = Collect::default();
    let summary = process::run(reader, settings, reference, &mut sink).map_err(bad)?;
    let json = |e: serde_json::Error| RunError::Internal(e.to_string());
    Ok(Output {
        metrics: serde_json::to_string(&summary).map_err(json)?,
        points: sink.points,
        footfalls: serde_json::to_string(&sink.footfalls).map_err(json)?,
        biases: serde_json::to_string(&sink.biases.finish()).map_err(json)?,
    })
}

/// The stored points back: `(t, north, east, down)`.
pub fn decode_points(blob: &[u8]) -> impl Iterator<Item = [f64; 4]> + '_ {
    blob.chunks_exact(POINT_BYTES).map(|c| {
        let f = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&c[8 * i..8 * i + 8]);
            f64::from_le_bytes(b)
        };
        [f(0), f(1), f(2), f(3)]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thinned(n: usize) -> BiasSeries {
        let mut b = BiasThinner::default();
        for i in 0..n {
            let x = i as f64;
            b.push((x, [x, 0.0, 0.0], [1.0, 1.0, 1.0]));
        }
        b.finish()
    }

    #[test]
    fn bias_series_is_bounded_even_and_ends_at_the_last_sample() {
        assert_eq!(thinned(0).t, Vec::<f64>::new());
        let short = thinned(10);
        assert_eq!((short.stride, short.t.len()), (1, 10));
        for n in [2 * BIAS_ROWS - 1, 2 * BIAS_ROWS, 16_334, 723_031] {
            let s = thinned(n);
            assert!(
                s.t.len() >= BIAS_ROWS && s.t.len() <= 2 * BIAS_ROWS,
                "{n}: {}",
                s.t.len()
            );
            assert_eq!(s.t.len(), s.gyro_bias_deg_s.len());
            assert_eq!(s.t.len(), s.gyro_bias_sigma_deg_s.len());
            assert_eq!(s.t[0], 0.0);
            assert_eq!(*s.t.last().unwrap(), (n - 1) as f64, "{n}: the last sample");
            // Every row but the last is a multiple of the stride.
            for (k, t) in s.t[..s.t.len() - 1].iter().enumerate() {
                assert_eq!(*t, (k * s.stride) as f64, "{n}");
                assert_eq!(s.gyro_bias_deg_s[k][0], *t);
            }
        }
    }
}
