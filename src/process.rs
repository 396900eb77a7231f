//! The processing job: one walk file in, the navigation core run over it as a stream, the
//! paper's metrics out. `pednav process` runs it on a file; the service will run the same
//! function on an upload, so their metrics cannot differ.

use crate::ingest::{IngestError, IngestOptions, Location, ReferencePoint, SampleReader, Warning};
use nav::config::Config;
use nav::metrics::{RefPoint, ReferenceComparison, WalkAccumulator};
use nav::pipeline::{Estimate, Footfall, Pipeline, Sink, Stance};
use nav::rotation::Rotation;
use serde::Serialize;
use std::io::BufRead;

/// Everything that decides how a walk is processed.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    pub ingest: IngestOptions,
    pub nav: Config,
    /// Fit the initial heading (one rotation about the start) before comparing with the
    /// reference track (field note 7).
    pub fit_heading: bool,
    /// The walk is declared a closed loop (`--loop`, `loop=true`).
    pub closed_loop: bool,
}

/// Why a walk could not be processed.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// The file is malformed; the error names the line or byte.
    #[error("{0}")]
    Ingest(#[from] IngestError),
    /// The samples were read but cannot be navigated (no standstill to align on, …).
    #[error("{0}")]
    Nav(#[from] nav::Error),
    /// The navigation core refused a sample read at `location` (a gap it cannot bridge, …).
    #[error("{location}: {error}")]
    NavAt {
        location: Location,
        error: nav::Error,
    },
    /// A setting the core refuses, or a reference track it cannot use.
    #[error("{0}")]
    Settings(String),
}

/// How the platform turned, as used or detected, in display units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RotationReport {
    /// `none`, `continuous` or `back-and-forth`.
    pub mode: &'static str,
    pub rate_deg_s: Option<f64>,
    pub span_deg: Option<f64>,
    /// `true`/`false` when `auto` looked for a turning platform, `null` when it was configured.
    pub detected: Option<bool>,
}

impl RotationReport {
    fn new(r: &Rotation, detected: Option<bool>) -> Self {
        let (mode, rate, span) = match *r {
            Rotation::None | Rotation::Auto => ("none", None, None),
            Rotation::Continuous { rate_rad_s } => ("continuous", Some(rate_rad_s), None),
            Rotation::BackAndForth {
                rate_rad_s,
                span_rad,
            } => (
                "back-and-forth",
                Some(rate_rad_s),
                span_rad.is_finite().then_some(span_rad),
            ),
        };
        Self {
            mode,
            rate_deg_s: rate.map(f64::to_degrees),
            span_deg: span.map(f64::to_degrees),
            detected,
        }
    }
}

/// What the first standstill gave.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlignmentReport {
    pub t_start: f64,
    pub duration_s: f64,
    pub sample_rate_hz: f64,
    /// Specific force magnitude at rest [m/s²].
    pub gravity_measured_m_s2: f64,
    /// Gyro mean over the standstill [°/s] (the platform axis excluded when it turns).
    pub standstill_gyro_mean_deg_s: [f64; 3],
    /// `standstill` or `zero`: where the filter's gyro bias estimate started.
    pub gyro_bias_start: &'static str,
    /// Measured noise at rest, 1σ.
    pub accel_noise_m_s2: f64,
    pub gyro_noise_deg_s: f64,
}

/// What reading the file reported besides the samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IngestReport {
    pub format: String,
    pub accel_unit: String,
    pub gyro_unit: String,
    pub duplicates_dropped: u64,
    pub bytes_skipped: u64,
    pub gaps: u64,
    pub warnings_total: u64,
    /// The first warnings, each naming its line or byte offset.
    pub warnings: Vec<String>,
}

/// The result of processing one walk: `pednav process --json` prints exactly this.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub samples: u64,
    pub duration_s: f64,
    /// Horizontal path length between successive footfalls (paper Table 1).
    pub distance_m: f64,
    /// Return position error: horizontal distance from start to end.
    pub rpe_m: f64,
    pub rpe_percent: Option<f64>,
    /// Whether `rpe_m` is a closed loop's return error (the walk was declared a loop, or a
    /// reference track was given) or only the end point's distance from the start.
    pub closed_loop: bool,
    /// Against the reference track (all `null` without one).
    pub mean_hpe_m: Option<f64>,
    pub max_hpe_m: Option<f64>,
    pub max_pe_north_m: Option<f64>,
    pub max_pe_east_m: Option<f64>,
    pub reference_points: Option<usize>,
    pub heading_fitted: Option<bool>,
    pub heading_fit_deg: Option<f64>,
    /// Final gyro bias estimate and its 1σ [°/s], sensor x, y, z.
    pub gyro_bias_deg_s: [f64; 3],
    pub gyro_bias_sigma_deg_s: [f64; 3],
    /// Final accelerometer bias estimate and its 1σ [m/s²].
    pub accel_bias_m_s2: [f64; 3],
    pub accel_bias_sigma_m_s2: [f64; 3],
    /// Fraction of samples with a zero-velocity update.
    pub zupt_fraction: f64,
    pub steps: u64,
    /// Final position [m], north, east, down from the start.
    pub end_position_m: [f64; 3],
    pub rotation: RotationReport,
    pub alignment: AlignmentReport,
    pub ingest: IngestReport,
}

/// Interpolation needs a reference sorted by time; `read_reference` guarantees it.
fn ref_points(points: &[ReferencePoint]) -> Vec<RefPoint> {
    points
        .iter()
        .map(|p| RefPoint {
            t: p.t,
            north: p.north,
            east: p.east,
        })
        .collect()
}

pub(crate) fn deg3(v: &nav::nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x.to_degrees(), v.y.to_degrees(), v.z.to_degrees()]
}

/// The metric sinks plus the caller's own.
struct Fan<'a, S: Sink> {
    walk: WalkAccumulator,
    reference: Option<ReferenceComparison>,
    user: &'a mut S,
}

impl<S: Sink> Sink for Fan<'_, S> {
    fn aligned(&mut self, a: &nav::align::Alignment) {
        self.user.aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        self.walk.estimate(e);
        if let Some(r) = &mut self.reference {
            r.estimate(e);
        }
        self.user.estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        self.walk.footfall(f);
        self.user.footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        self.user.stance(s);
    }
}

/// Run the pipeline over every sample of `reader`, sending every estimate, footfall and stance
/// to `sink` as it goes, and return the summary. Memory stays flat however long the walk
/// (the reference track, if any, is held whole: it is the caller's to bound).
pub fn run<R: BufRead>(
    mut reader: SampleReader<R>,
    settings: &Settings,
    reference: Option<&[ReferencePoint]>,
    sink: &mut impl Sink,
) -> Result<Summary, ProcessError> {
    let mut pipeline = Pipeline::new(settings.nav.clone())?;
    let mut fan = Fan {
        walk: WalkAccumulator::default(),
        reference: reference.map(|r| ReferenceComparison::new(ref_points(r))),
        user: sink,
    };
    // Not a `for` loop: the body asks the reader where the sample came from.
    while let Some(sample) = reader.next() {
        if let Err(error) = pipeline.push(sample?, &mut fan) {
            // A unit mistake must not be reported as the standstill it hides.
            if let nav::Error::NoStandstill { .. } = error
                && let Some(e) = reader.units_verdict()
            {
                return Err(e.into());
            }
            return Err(ProcessError::NavAt {
                location: reader.last_location(),
                error,
            });
        }
    }
    pipeline.finish(&mut fan)?;
    let warnings: Vec<Warning> = reader.take_warnings();

    let walk = fan.walk.metrics();
    let refm = fan
        .reference
        .as_ref()
        .and_then(|r| r.metrics(settings.fit_heading));
    if reference.is_some() && refm.is_none() {
        return Err(ProcessError::Settings(
            "the reference track has no point inside the walk's time span".into(),
        ));
    }
    let last = pipeline.current().ok_or(nav::Error::Empty)?;
    let al = pipeline.alignment().ok_or(nav::Error::Empty)?;
    let stats = reader.stats();
    let (accel_unit, gyro_unit) = reader.units();
    let from_standstill =
        settings.nav.filter.gyro_bias_init == nav::config::GyroBiasInit::Standstill;
    Ok(Summary {
        samples: walk.samples,
        duration_s: walk.duration_s,
        distance_m: walk.distance_m,
        rpe_m: walk.rpe_m,
        rpe_percent: walk.rpe_percent,
        closed_loop: settings.closed_loop || reference.is_some(),
        mean_hpe_m: refm.map(|r| r.mean_hpe_m),
        max_hpe_m: refm.map(|r| r.max_hpe_m),
        max_pe_north_m: refm.map(|r| r.max_pe_north_m),
        max_pe_east_m: refm.map(|r| r.max_pe_east_m),
        reference_points: refm.map(|r| r.points),
        heading_fitted: refm.map(|r| r.heading_fitted),
        heading_fit_deg: refm.map(|r| r.heading_fit_deg),
        gyro_bias_deg_s: deg3(&last.gyro_bias),
        gyro_bias_sigma_deg_s: deg3(&last.gyro_bias_sigma),
        accel_bias_m_s2: last.accel_bias.into(),
        accel_bias_sigma_m_s2: last.accel_bias_sigma.into(),
        zupt_fraction: walk.zupt_fraction,
        steps: walk.steps,
        end_position_m: walk.end_position,
        rotation: RotationReport::new(
            &pipeline.rotation().unwrap_or(al.rotation),
            al.rotation_detected,
        ),
        alignment: AlignmentReport {
            t_start: al.t_start,
            duration_s: al.t_end - al.t_start,
            sample_rate_hz: 1.0 / al.dt,
            gravity_measured_m_s2: al.g_ref,
            standstill_gyro_mean_deg_s: deg3(&al.gyro_bias),
            gyro_bias_start: if from_standstill {
                "standstill"
            } else {
                "zero"
            },
            accel_noise_m_s2: al.sigma_a,
            gyro_noise_deg_s: al.sigma_g.to_degrees(),
        },
        ingest: IngestReport {
            format: reader.format().name().to_string(),
            accel_unit: accel_unit.name().to_string(),
            gyro_unit: gyro_unit.name().to_string(),
            duplicates_dropped: stats.duplicates_dropped,
            bytes_skipped: stats.bytes_skipped,
            gaps: stats.gaps,
            warnings_total: stats.warnings_total,
            warnings: warnings.iter().map(|w| w.to_string()).collect(),
        },
    })
}
