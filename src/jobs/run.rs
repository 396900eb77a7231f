//! One job: the stored upload through [`crate::process::run`], into what the store keeps.
//! Blocking and CPU-bound: the worker calls it on tokio's blocking pool.

use crate::cli::WalkSettings;
use crate::ingest::{Caller, SampleReader, read_reference};
use crate::process::{self, ProcessError};
use nav::pipeline::{Estimate, Footfall, Sink};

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

#[derive(Default)]
struct Collect {
    points: Vec<u8>,
    footfalls: Vec<StoredFootfall>,
}

impl Sink for Collect {
    fn estimate(&mut self, e: &Estimate) {
        for v in [e.t, e.p.x, e.p.y, e.p.z] {
            self.points.extend_from_slice(&v.to_le_bytes());
        }
    }
    fn footfall(&mut self, f: &Footfall) {
        self.footfalls.push(StoredFootfall {
            index: f.index,
            t: f.t,
            position: f.position,
        });
    }
}

/// What a job runs with: the walk settings, and what `pednav process` takes beside them.
/// Stored as the session's `settings` JSON (one flat object, named like the parameters).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JobSettings {
    #[serde(flatten)]
    pub walk: WalkSettings,
    /// `--fit-heading`: fit the initial heading before comparing with the reference track.
    #[serde(default)]
    pub fit_heading: bool,
}

/// Process `upload` with `settings` (the session's stored settings JSON), against the
/// `reference` track if one was uploaded: what `pednav process --json [--reference R]
/// [--fit-heading]` does with the same files.
pub fn run(upload: &[u8], reference: Option<&[u8]>, settings: &str) -> Result<Output, RunError> {
    let job: JobSettings = serde_json::from_str(settings)
        .map_err(|e| RunError::Internal(format!("stored settings unreadable: {e}")))?;
    let mut settings = job.walk.to_settings(job.fit_heading);
    // The session's error is read over HTTP: its fixes are named as query parameters.
    settings.ingest.caller = Caller::Http;
    let bad = |e: ProcessError| RunError::Bad(e.to_string());
    let reference = match reference {
        None => None,
        Some(r) => Some(
            read_reference(r).map_err(|e| RunError::Bad(format!("the reference track: {e}")))?,
        ),
    };
    let reader = SampleReader::new(upload, &settings.ingest).map_err(|e| bad(e.into()))?;
    let mut sink = Collect::default();
    let summary = process::run(reader, &settings, reference.as_deref(), &mut sink).map_err(bad)?;
    let json = |e: serde_json::Error| RunError::Internal(e.to_string());
    Ok(Output {
        metrics: serde_json::to_string(&summary).map_err(json)?,
        points: sink.points,
        footfalls: serde_json::to_string(&sink.footfalls).map_err(json)?,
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
