//! The paper's error metrics (Table 1), computed as the stream goes.
//!
//! - `duration_s`: time from the first to the last sample.
//! - `distance_m`: horizontal path length between successive footfalls, plus the last leg to
//!   the final position.
//! - `rpe_m`: Return Position Error, the horizontal distance between the start and the end of a
//!   closed walk; `rpe_percent` is it over the distance.
//! - Against a reference track: the maximum north and east position errors (Max. PE), the mean
//!   and maximum Horizontal Position Error `HPE = √(δN² + δE²)` (§4), optionally after fitting
//!   the initial heading (one rotation about the start, as PyShoe's ARMSE does; field note 7).

use crate::estimate::{Estimate, Footfall};
use crate::sink::Sink;
use nalgebra::{Rotation2, Vector2};
use serde::Serialize;

/// The walk-only metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WalkMetrics {
    pub samples: u64,
    pub duration_s: f64,
    pub distance_m: f64,
    pub rpe_m: f64,
    pub rpe_percent: Option<f64>,
    pub steps: u64,
    /// The share of samples in an admitted stance, the ones the ZUPTs stand for (see
    /// `FilterConfig::zupt_interval_s`).
    pub zupt_fraction: f64,
    /// Final position [m], NED.
    pub end_position: [f64; 3],
}

/// Accumulates [`WalkMetrics`] from the pipeline's output in constant memory.
#[derive(Debug, Clone, Default)]
pub struct WalkAccumulator {
    first_t: Option<f64>,
    last_t: f64,
    samples: u64,
    stance: u64,
    start: Option<Vector2<f64>>,
    last_footfall: Option<Vector2<f64>>,
    distance: f64,
    steps: u64,
    end: [f64; 3],
}

impl Sink for WalkAccumulator {
    fn estimate(&mut self, e: &Estimate) {
        self.first_t.get_or_insert(e.t);
        if self.start.is_none() {
            self.start = Some(e.p.xy());
        }
        self.last_t = e.t;
        self.samples += 1;
        self.stance += e.stationary as u64;
        self.end = e.p.into();
    }

    fn footfall(&mut self, f: &Footfall) {
        let p = Vector2::new(f.position[0], f.position[1]);
        if let Some(last) = self.last_footfall {
            self.distance += (p - last).norm();
        }
        self.last_footfall = Some(p);
        self.steps += 1;
    }
}

impl WalkAccumulator {
    pub fn metrics(&self) -> WalkMetrics {
        let end = Vector2::new(self.end[0], self.end[1]);
        let start = self.start.unwrap_or_default();
        let distance = self.distance + self.last_footfall.map_or(0.0, |f| (end - f).norm());
        let rpe = (end - start).norm();
        WalkMetrics {
            samples: self.samples,
            duration_s: self.first_t.map_or(0.0, |t0| self.last_t - t0),
            distance_m: distance,
            rpe_m: rpe,
            rpe_percent: (distance > 0.0).then(|| 100.0 * rpe / distance),
            steps: self.steps,
            zupt_fraction: if self.samples > 0 {
                self.stance as f64 / self.samples as f64
            } else {
                0.0
            },
            end_position: self.end,
        }
    }
}

/// One point of a reference track, NED [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    pub t: f64,
    pub north: f64,
    pub east: f64,
}

/// Metrics against a reference track.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReferenceMetrics {
    /// Reference points inside the estimated track's time span that were compared.
    pub points: usize,
    pub max_pe_north_m: f64,
    pub max_pe_east_m: f64,
    pub mean_hpe_m: f64,
    pub max_hpe_m: f64,
    /// Whether the initial heading was fitted, and the rotation applied to the estimate [deg].
    pub heading_fitted: bool,
    pub heading_fit_deg: f64,
}

/// The rotation angle θ [rad] that best maps each estimate `e` onto its reference `r` in least
/// squares, both given relative to the point rotated about (the start):
/// θ = atan2(Σ e×r, Σ e·r). The heading fit of [`ReferenceComparison`] and of `pednav
/// evaluate`'s control points; 0 when the pairs carry no direction.
pub fn fit_rotation(pairs: impl IntoIterator<Item = (Vector2<f64>, Vector2<f64>)>) -> f64 {
    let (mut cross, mut dot) = (0.0, 0.0);
    for (e, r) in pairs {
        cross += e.x * r.y - e.y * r.x;
        dot += e.dot(&r);
    }
    if cross == 0.0 && dot == 0.0 {
        0.0
    } else {
        cross.atan2(dot)
    }
}

/// Compares the estimate with a reference track at the reference's times (the estimate is
/// interpolated linearly between samples). Memory grows with the reference, not the walk.
#[derive(Debug, Clone)]
pub struct ReferenceComparison {
    reference: Vec<RefPoint>,
    next: usize,
    prev: Option<(f64, Vector2<f64>)>,
    /// (estimate, reference) horizontal pairs, at reference times.
    pairs: Vec<(Vector2<f64>, Vector2<f64>)>,
    origin: Option<Vector2<f64>>,
}

impl ReferenceComparison {
    /// `reference` must be sorted by time.
    pub fn new(reference: Vec<RefPoint>) -> Self {
        let n = reference.len();
        Self {
            reference,
            next: 0,
            prev: None,
            pairs: Vec::with_capacity(n),
            origin: None,
        }
    }

    /// The metrics, rotating the estimate about its start by the heading that fits best when
    /// `fit_heading`. `None` when no reference point fell inside the walk.
    pub fn metrics(&self, fit_heading: bool) -> Option<ReferenceMetrics> {
        if self.pairs.is_empty() {
            return None;
        }
        let origin = self.origin.unwrap_or_default();
        let angle = if fit_heading {
            fit_rotation(self.pairs.iter().map(|(e, r)| (e - origin, r - origin)))
        } else {
            0.0
        };
        let rot = Rotation2::new(angle);
        let (mut max_n, mut max_e, mut sum, mut max_h) = (0.0f64, 0.0f64, 0.0, 0.0f64);
        for (e, r) in &self.pairs {
            let d = (origin + rot * (e - origin)) - r;
            max_n = max_n.max(d.x.abs());
            max_e = max_e.max(d.y.abs());
            let h = d.norm();
            sum += h;
            max_h = max_h.max(h);
        }
        Some(ReferenceMetrics {
            points: self.pairs.len(),
            max_pe_north_m: max_n,
            max_pe_east_m: max_e,
            mean_hpe_m: sum / self.pairs.len() as f64,
            max_hpe_m: max_h,
            heading_fitted: fit_heading,
            heading_fit_deg: angle.to_degrees(),
        })
    }
}

impl Sink for ReferenceComparison {
    fn estimate(&mut self, e: &Estimate) {
        let p = e.p.xy();
        if self.origin.is_none() {
            self.origin = Some(p);
        }
        // Reference points before the first estimate are outside the walk.
        while self.prev.is_none()
            && self.next < self.reference.len()
            && self.reference[self.next].t < e.t
        {
            self.next += 1;
        }
        while self.next < self.reference.len() && self.reference[self.next].t <= e.t {
            let r = self.reference[self.next];
            let est = match self.prev {
                Some((t0, p0)) if e.t > t0 => p0 + (p - p0) * ((r.t - t0) / (e.t - t0)),
                _ => p,
            };
            self.pairs.push((est, Vector2::new(r.north, r.east)));
            self.next += 1;
        }
        self.prev = Some((e.t, p));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn est(t: f64, n: f64, e: f64, stationary: bool) -> Estimate {
        Estimate {
            t,
            p: Vector3::new(n, e, 0.0),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            stationary,
            zupt_statistic: 0.0,
            steps: 0,
            accel_bias: Vector3::zeros(),
            accel_bias_sigma: Vector3::zeros(),
            gyro_bias: Vector3::zeros(),
            gyro_bias_sigma: Vector3::zeros(),
        }
    }

    #[test]
    fn a_square_walk_has_known_distance_and_rpe() {
        let mut acc = WalkAccumulator::default();
        let corners = [
            (0.0, 0.0),
            (10.0, 0.0),
            (10.0, 10.0),
            (0.0, 10.0),
            (0.0, 0.3),
        ];
        for (i, &(n, e)) in corners.iter().enumerate() {
            acc.estimate(&est(i as f64, n, e, true));
            acc.footfall(&Footfall {
                index: i as u64,
                t: i as f64,
                position: [n, e, 0.0],
            });
        }
        let m = acc.metrics();
        assert!((m.distance_m - 39.7).abs() < 1e-12);
        assert!((m.rpe_m - 0.3).abs() < 1e-12);
        assert!((m.rpe_percent.unwrap() - 30.0 / 39.7).abs() < 1e-12);
        assert_eq!(m.steps, 5);
        assert_eq!(m.duration_s, 4.0);
        assert_eq!(m.zupt_fraction, 1.0);
    }

    #[test]
    fn heading_fit_recovers_a_rotation_and_reports_it() {
        let rot = Rotation2::new(f64::to_radians(20.0));
        let track: Vec<(f64, Vector2<f64>)> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.1;
                (
                    t,
                    Vector2::new(t.sin() * 3.0 + t * 0.2, (1.0 - t.cos()) * 2.0),
                )
            })
            .collect();
        // Reference = estimate rotated by +20° and sampled at other times.
        let reference: Vec<RefPoint> = (0..150)
            .map(|k| {
                let t = 0.05 + k as f64 * 0.13;
                let p = rot * Vector2::new(t.sin() * 3.0 + t * 0.2, (1.0 - t.cos()) * 2.0);
                RefPoint {
                    t,
                    north: p.x,
                    east: p.y,
                }
            })
            .collect();
        let mut cmp = ReferenceComparison::new(reference);
        for (t, p) in &track {
            cmp.estimate(&est(*t, p.x, p.y, false));
        }
        let fitted = cmp.metrics(true).unwrap();
        assert!(
            (fitted.heading_fit_deg - 20.0).abs() < 0.05,
            "{}",
            fitted.heading_fit_deg
        );
        // Linear interpolation of a curve sampled at 10 Hz: errors of a few mm remain.
        assert!(fitted.mean_hpe_m < 0.01, "{}", fitted.mean_hpe_m);
        let raw = cmp.metrics(false).unwrap();
        assert!(!raw.heading_fitted && raw.mean_hpe_m > 0.5);
        assert!(raw.max_hpe_m >= raw.mean_hpe_m);
    }
}
