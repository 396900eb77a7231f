//! Scoring a track against ground control points: footprints measured on the floor at every
//! stride, in a z-up floor frame, stride 0 at the start.
//!
//! - **Frame.** A z-down track (pednav's NED) seen from above is the mirror image of the same
//!   walk drawn in a z-up frame, so it is mirrored first, `(x, y) = (north, −east)`; then one
//!   rotation about the start is fitted, as the heading fit of `process --reference
//!   --fit-heading` does ([`nav::metrics::fit_rotation`]). Start and stride 0 coincide.
//! - **Matched** when the track has a footfall for every control point (the first footfall is
//!   the standing start, like stride 0): footfall i is paired with control point i, the
//!   rotation is their least-squares fit and the error is the distance of each pair.
//! - **Nearest** otherwise: each control point is compared with the nearest point of the
//!   track (any sample), and the rotation is the one that minimises the sum of those squared
//!   distances (a 1° grid, then closest-point iterations from the best angle).
//! - **End error**: the track's last position against the last control point, with the same
//!   rotation; as a percentage of the true length (the path through the control points).

use super::truth::ControlPoint;
use nav::metrics::fit_rotation;
use nav::nalgebra::{Rotation2, Vector2};
use serde::Serialize;

/// How control points were paired with the track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pairing {
    /// Footfall i with control point i: as many footfalls as control points.
    Matched,
    /// Each control point with the nearest track point: the footfall count differs.
    Nearest,
}

/// Which way up the track's frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackFrame {
    /// North, east, down (pednav's): mirrored before the fit.
    ZDown,
    /// Already in a z-up frame, x and y as the control points have them.
    ZUp,
}

/// A track scored against its control points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ControlPointScore {
    pub pairing: Pairing,
    /// Whether the track was mirrored (a z-down track) before the rotation.
    pub mirrored: bool,
    /// The fitted rotation about the start [°], applied to the (mirrored) track.
    pub rotation_deg: f64,
    /// Mean and largest distance of a control point from its footfall (matched) or from the
    /// nearest track point (nearest) [m].
    pub footfall_error_m: f64,
    pub footfall_max_error_m: f64,
    /// The track's last position from the last control point [m], and as a percentage of
    /// `true_length_m`.
    pub end_error_m: f64,
    pub end_error_percent: f64,
    /// Path length through the control points [m].
    pub true_length_m: f64,
}

/// The grid step of the rotation search without pairs: fine enough that the closest-point
/// iterations start in the right basin (a footprint 10 m out moves 0.17 m per degree, less
/// than a stride), coarse enough to stay cheap (360 angles).
const COARSE_STEP_DEG: f64 = 1.0;
/// The grid search uses at most this many track points (every k-th): the grid only has to
/// choose the basin, the refinement uses them all.
const COARSE_POINTS: usize = 2000;
/// Closest-point iterations: each lowers the cost or stops; they converge in a handful.
const MAX_ITERATIONS: usize = 100;
/// Angle change [rad] below which the iterations stop (1e-9 rad moves a point 100 m out by
/// 0.1 µm).
const ANGLE_TOLERANCE_RAD: f64 = 1e-9;

/// Score `track` (every sample's horizontal position, first the start) with its `footfalls`
/// against `points`. `None` when the track or the control points are empty.
pub fn score(
    track: &[Vector2<f64>],
    footfalls: &[Vector2<f64>],
    points: &[ControlPoint],
    frame: TrackFrame,
) -> Option<ControlPointScore> {
    let (&start, &end) = (track.first()?, track.last()?);
    let g0 = points.first()?;
    let mirrored = frame == TrackFrame::ZDown;
    // Into the floor frame, relative to the start.
    let floor = |p: &Vector2<f64>| {
        let d = p - start;
        if mirrored { Vector2::new(d.x, -d.y) } else { d }
    };
    let truth: Vec<Vector2<f64>> = points
        .iter()
        .map(|g| Vector2::new(g.x - g0.x, g.y - g0.y))
        .collect();
    let true_length_m: f64 = truth.windows(2).map(|w| (w[1] - w[0]).norm()).sum();

    let (pairing, angle, errors) = if footfalls.len() == points.len() {
        let feet: Vec<Vector2<f64>> = footfalls.iter().map(floor).collect();
        let angle = fit_rotation(feet.iter().copied().zip(truth.iter().copied()));
        let rot = Rotation2::new(angle);
        let errors: Vec<f64> = feet
            .iter()
            .zip(&truth)
            .map(|(f, g)| (rot * f - g).norm())
            .collect();
        (Pairing::Matched, angle, errors)
    } else {
        let path: Vec<Vector2<f64>> = track.iter().map(floor).collect();
        let angle = fit_nearest(&path, &truth);
        let errors = truth
            .iter()
            .map(|g| nearest(&path, angle, g).1.sqrt())
            .collect();
        (Pairing::Nearest, angle, errors)
    };
    let end_error_m = (Rotation2::new(angle) * floor(&end) - truth.last()?).norm();
    Some(ControlPointScore {
        pairing,
        mirrored,
        rotation_deg: angle.to_degrees(),
        footfall_error_m: errors.iter().sum::<f64>() / errors.len() as f64,
        footfall_max_error_m: errors.iter().copied().fold(0.0, f64::max),
        end_error_m,
        end_error_percent: if true_length_m > 0.0 {
            100.0 * end_error_m / true_length_m
        } else {
            f64::INFINITY
        },
        true_length_m,
    })
}

/// The track point nearest to `g` once the track is rotated by `angle`: its index and squared
/// distance. (|R t − g| = |t − R⁻¹ g|: one rotation per control point, not per sample.)
fn nearest(path: &[Vector2<f64>], angle: f64, g: &Vector2<f64>) -> (usize, f64) {
    let q = Rotation2::new(-angle) * g;
    path.iter()
        .enumerate()
        .map(|(i, t)| (i, (t - q).norm_squared()))
        .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
}

fn cost(path: &[Vector2<f64>], angle: f64, truth: &[Vector2<f64>]) -> f64 {
    truth.iter().map(|g| nearest(path, angle, g).1).sum()
}

/// The rotation minimising Σ (distance of each control point to the nearest track point)²:
/// the best angle of a grid, then closest-point iterations (pair each control point with its
/// nearest point, refit the rotation to those pairs), which never raise the cost.
fn fit_nearest(path: &[Vector2<f64>], truth: &[Vector2<f64>]) -> f64 {
    let every = path.len().div_ceil(COARSE_POINTS).max(1);
    let coarse: Vec<Vector2<f64>> = path.iter().step_by(every).copied().collect();
    let steps = (360.0 / COARSE_STEP_DEG).round() as usize;
    let mut angle = (0..steps)
        .map(|k| (k as f64 * COARSE_STEP_DEG - 180.0).to_radians())
        .map(|a| (a, cost(&coarse, a, truth)))
        .fold((0.0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
        .0;
    let mut best = cost(path, angle, truth);
    for _ in 0..MAX_ITERATIONS {
        let next = fit_rotation(truth.iter().map(|g| (path[nearest(path, angle, g).0], *g)));
        let c = cost(path, next, truth);
        if c >= best {
            break;
        }
        let moved = (next - angle).abs();
        (angle, best) = (next, c);
        if moved < ANGLE_TOLERANCE_RAD {
            break;
        }
    }
    angle
}
