//! `pednav evaluate`: run walks whose truth is known through the same pipeline as `pednav
//! process` ([`crate::process::run`]) and score them. The metrics are defined in
//! [`METRICS_HELP`] (also `pednav evaluate --help` and the README); [`discover`] finds walks and
//! their truth by the development set's layout, [`report`] prints and summarises.

pub mod discover;
pub mod gcp;
pub mod report;
pub mod truth;

use crate::process::{self, Summary};
use crate::settings::Settings;
use gcp::{ControlPointScore, TrackFrame};
use ingest::{ReferencePoint, SampleReader};
use nav::nalgebra::{Rotation2, Vector2};
use nav::pipeline::{Estimate, Footfall, Sink};
use serde::Serialize;
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

/// What `--help` and the README say the figures are.
pub const METRICS_HELP: &str = "\
Metrics (every walk runs with the settings given, as `pednav process` would):
  distance   path length between successive footfalls (as `process` reports it).
  strides    footfalls after the first (the first is the standing start) / the true
             strides (control points after stride 0), where the truth has them.
  return     return error: the end's horizontal distance from the start, in % of the
             distance; the score of a closed loop.
  ARMSE      against a reference track: the mean horizontal error at the reference's times
             after the heading fit, one rotation of the track about its start that fits the
             reference best in least squares (as `process --reference --fit-heading`).
             In-file motion-capture truth (gt_x_m, gt_y_m) leaves out positions held
             unchanged for 20 ms or more: a marker the cameras lost.
  footfall   against ground control points (z-up floor frame, stride 0 the start): the
             track (north, east, down) is mirrored into the floor's z-up frame, then rotated
             about the start. Matched (m): as many footfalls as control points, footfall i
             pairs with point i, the rotation is their least-squares fit, the error their
             mean distance. Nearest (n): otherwise each control point is compared with the
             nearest point of the track, the rotation minimising the squared distances.
  end        the track's last position from the true end (the start for a loop, the last
             reference point, the last control point) after the same rotation.
Truth by layout (a directory is a source, or holds sources one level down): a walk with
`NAME.gcp.csv` beside it has control points; with `NAME_vicon.csv` (t,north,east) or
`t_s,gt_x_m,gt_y_m` columns in its own file, a reference track; a walk in a directory named
`openshoe` or `xio` is a closed loop.";

/// What a walk is scored against.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "file", rename_all = "kebab-case")]
pub enum Truth {
    /// A closed loop: the walk ends where it started.
    Loop,
    /// A reference track: a `t,north,east[,down]` CSV, or a walk file with `gt_x_m, gt_y_m`.
    Track(PathBuf),
    /// Ground control points, `stride,x_m,y_m`.
    ControlPoints(PathBuf),
}

impl Truth {
    pub fn name(&self) -> &'static str {
        match self {
            Truth::Loop => "loop",
            Truth::Track(_) => "track",
            Truth::ControlPoints(_) => "control-points",
        }
    }
}

/// A walk to evaluate.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Walk {
    pub file: PathBuf,
    /// The data source it belongs to (its directory's name): the summary groups by it.
    pub source: String,
    pub truth: Truth,
}

/// One walk's figures (see [`METRICS_HELP`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    pub distance_m: f64,
    /// Footfalls, as `process` counts them (the standing start is the first).
    pub steps: u64,
    /// Footfalls after the first, and the truth's strides where it has them.
    pub strides: u64,
    pub true_strides: Option<u64>,
    pub return_error_m: f64,
    pub return_error_percent: Option<f64>,
    /// Against a reference track.
    pub armse_m: Option<f64>,
    pub heading_fit_deg: Option<f64>,
    /// Reference rows left out as a lost motion-capture marker (held positions).
    pub truth_rows_left_out: Option<usize>,
    /// Against control points.
    pub control_points: Option<ControlPointScore>,
    /// From the true end [m] (`None` when no reference point fell inside the walk).
    pub end_error_m: Option<f64>,
}

/// One row of the evaluation: the figures, or why the walk was refused.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WalkResult {
    #[serde(flatten)]
    pub walk: Walk,
    /// Why the walk (or its truth) was refused; `None` when it was scored.
    pub error: Option<String>,
    pub scores: Option<Scores>,
    /// Everything `pednav process --json` prints for the walk.
    pub process: Option<Summary>,
}

/// The horizontal track and footfalls, kept for scoring after the run.
#[derive(Default)]
struct Collect {
    track: Vec<(f64, Vector2<f64>)>,
    footfalls: Vec<Vector2<f64>>,
}

impl Sink for Collect {
    fn estimate(&mut self, e: &Estimate) {
        self.track.push((e.t, e.p.xy()));
    }
    fn footfall(&mut self, f: &Footfall) {
        self.footfalls
            .push(Vector2::new(f.position[0], f.position[1]));
    }
}

enum Loaded {
    Loop,
    Track(truth::Track),
    ControlPoints(Vec<truth::ControlPoint>),
}

/// Run one walk and score it; a walk or truth that cannot be read or navigated is a row with
/// its error.
pub fn evaluate(walk: &Walk, settings: &Settings) -> WalkResult {
    match run(walk, settings) {
        Ok((scores, summary)) => WalkResult {
            walk: walk.clone(),
            error: None,
            scores: Some(scores),
            process: Some(summary),
        },
        Err(error) => WalkResult {
            walk: walk.clone(),
            error: Some(error),
            scores: None,
            process: None,
        },
    }
}

/// Evaluate every walk, two at a time (the experiments' pool), in the order given.
pub fn evaluate_all(walks: &[Walk], settings: &Settings) -> Vec<WalkResult> {
    paper::parallel(walks, |w| evaluate(w, settings))
}

fn run(walk: &Walk, settings: &Settings) -> Result<(Scores, Summary), String> {
    let loaded = match &walk.truth {
        Truth::Loop => Loaded::Loop,
        Truth::Track(p) => Loaded::Track(truth::read_track(p).map_err(|e| e.to_string())?),
        Truth::ControlPoints(p) => {
            Loaded::ControlPoints(truth::read_control_points(p).map_err(|e| e.to_string())?)
        }
    };
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", walk.file.display());
    let file = File::open(&walk.file).map_err(|e| at(&e))?;
    let reader = SampleReader::new(BufReader::with_capacity(1 << 16, file), &settings.ingest)
        .map_err(|e| at(&e))?;
    let settings = Settings {
        fit_heading: true,
        ..settings.clone()
    };
    let reference = match &loaded {
        Loaded::Track(r) => Some(r.points.as_slice()),
        _ => None,
    };
    let mut got = Collect::default();
    let summary = process::run(reader, &settings, reference, &mut got).map_err(|e| at(&e))?;

    let mut scores = Scores {
        distance_m: summary.distance_m,
        steps: summary.steps,
        strides: summary.steps.saturating_sub(1),
        true_strides: None,
        return_error_m: summary.rpe_m,
        return_error_percent: summary.rpe_percent,
        armse_m: None,
        heading_fit_deg: None,
        truth_rows_left_out: None,
        control_points: None,
        end_error_m: None,
    };
    match &loaded {
        Loaded::Loop => scores.end_error_m = Some(summary.rpe_m),
        Loaded::Track(reference) => {
            scores.armse_m = summary.mean_hpe_m;
            scores.heading_fit_deg = summary.heading_fit_deg;
            scores.truth_rows_left_out = Some(reference.left_out);
            scores.end_error_m = track_end_error(
                &got.track,
                &reference.points,
                summary.heading_fit_deg.unwrap_or(0.0).to_radians(),
            );
        }
        Loaded::ControlPoints(points) => {
            let track: Vec<Vector2<f64>> = got.track.iter().map(|(_, p)| *p).collect();
            let s = gcp::score(&track, &got.footfalls, points, TrackFrame::ZDown)
                .ok_or_else(|| at(&"no position to score"))?;
            scores.true_strides = Some(points.len() as u64 - 1);
            scores.end_error_m = Some(s.end_error_m);
            scores.control_points = Some(s);
        }
    }
    Ok((scores, summary))
}

/// The last reference point inside the walk against the track at that time, the track turned
/// by the heading fit about its start (as [`nav::metrics::ReferenceComparison`] turns it).
fn track_end_error(
    track: &[(f64, Vector2<f64>)],
    reference: &[ReferencePoint],
    angle: f64,
) -> Option<f64> {
    let (&(t0, origin), &(t1, _)) = (track.first()?, track.last()?);
    let r = reference.iter().rev().find(|r| r.t >= t0 && r.t <= t1)?;
    // The first sample at or after the reference time, and the one before it.
    let k = track.partition_point(|(t, _)| *t < r.t);
    let p = match (k.checked_sub(1).map(|i| track[i]), track.get(k)) {
        (Some((ta, a)), Some(&(tb, b))) if tb > ta => a + (b - a) * ((r.t - ta) / (tb - ta)),
        (_, Some(&(_, b))) => b,
        (Some((_, a)), None) => a,
        (None, None) => return None,
    };
    let turned = origin + Rotation2::new(angle) * (p - origin);
    Some((turned - Vector2::new(r.north, r.east)).norm())
}
