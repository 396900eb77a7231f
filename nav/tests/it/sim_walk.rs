//! The truth of a simulated walk: closed loops, the distance walked, still stances, the gait's
//! proportions and the platform angle.

use nav::Rotation;
use nav::nalgebra::{Vector2, Vector3};
use nav::rotation::platform_angle;
use nav::sim::{ImuErrorModel, SimConfig, SimMeta, SimSample, Simulator};
use std::f64::consts::{FRAC_PI_2, PI};

/// Footfalls are placed by closed-form geometry from each side's start, so a loop closes to
/// rounding error: 1e-9 m is a million times tighter than the 1 mm a test of "the same
/// place" would need.
const CLOSURE_TOL_M: f64 = 1e-9;
/// What is exact in closed form (sums of distances, headings after whole corners) but goes
/// through a few hundred floating-point operations: 1e-9 in metres or radians.
const ROUNDING_TOL: f64 = 1e-9;
/// One quaternion rotation of a unit vector or of gravity: a few ulps.
const ROTATION_TOL: f64 = 1e-12;
/// Stance fraction of the walking samples: sampling at 200 Hz moves each swing's two
/// boundaries by up to one sample, 0.5 % of a 1.1 s stride each.
const STANCE_FRACTION_TOL: f64 = 0.01;
/// Peak lift and pitch, sampled at 200 Hz: the peak of a smooth bump is missed by at most
/// half a sample, (dt/2)² · |f″|/2 ≈ 1e-5 m and 0.01° for these shapes; the roll tilts the
/// toe axis by up to (1 − cos 4°) of the pitch, 0.06°.
const LIFT_TOL_M: f64 = 1e-4;
const PITCH_TOL_DEG: f64 = 0.5;
const SIX_DEG_S: f64 = 6.0 * PI / 180.0;

fn walk(cfg: SimConfig) -> (SimMeta, Vec<SimSample>) {
    let sim = Simulator::new(cfg).expect("valid config");
    let meta = sim.meta().clone();
    (meta, sim.collect())
}

/// Error-free and without Earth rate: the ideal signals are then the foot's motion alone.
fn quiet(rounds: u32, rotation: Rotation) -> SimConfig {
    SimConfig {
        rounds,
        rotation,
        earth_rate: false,
        errors: ImuErrorModel::perfect(),
        ..SimConfig::default()
    }
}

/// The stance positions, one per stance phase (the first and last standstills included).
fn footfalls(samples: &[SimSample]) -> Vec<Vector3<f64>> {
    let mut out: Vec<Vector3<f64>> = Vec::new();
    let mut was_stance = false;
    for s in samples {
        if s.stance && !was_stance {
            out.push(s.position);
        }
        was_stance = s.stance;
    }
    out
}

/// Length of the rounded rectangle's path for one round, and the chord shortfall on its
/// corners, from the geometry alone.
fn expected_distance(meta: &SimMeta) -> f64 {
    let c = &meta.config;
    let r = meta.corner_radius_m;
    let n = f64::from(c.turn_strides);
    let straight = 2.0 * (c.office_length_m + c.office_width_m) - 8.0 * r;
    // Each corner stride spans (π/2)/n of heading on radius r: its chord is 2 r sin(π/4n).
    let corners = 4.0 * n * 2.0 * r * (FRAC_PI_2 / n / 2.0).sin();
    f64::from(c.rounds) * (straight + corners)
}

mod sim {
    use super::*;

    #[test]
    fn the_loop_closes_after_every_round() {
        for clockwise in [true, false] {
            let cfg = SimConfig {
                clockwise,
                initial_heading_rad: 0.7,
                ..quiet(3, Rotation::None)
            };
            let (meta, samples) = walk(cfg);
            let steps = footfalls(&samples);
            let per_round = meta.strides_per_round as usize;
            assert_eq!(steps.len() as u64, meta.steps + 1);
            for (round, p) in steps.iter().step_by(per_round).enumerate() {
                assert!(
                    p.norm() < CLOSURE_TOL_M,
                    "round {round} ends {} m off",
                    p.norm()
                );
            }
            let last = samples.last().unwrap();
            assert!(last.position.norm() < CLOSURE_TOL_M);
            assert!(last.stance);
        }
    }

    #[test]
    fn the_distance_is_the_path_between_footfalls() {
        let (meta, samples) = walk(quiet(10, Rotation::None));
        let steps = footfalls(&samples);
        let walked: f64 = steps
            .windows(2)
            .map(|w| Vector2::new(w[1].x - w[0].x, w[1].y - w[0].y).norm())
            .sum();
        // Footfall to footfall in closed form: only rounding separates the three.
        assert!(
            (walked - meta.distance_m).abs() < ROUNDING_TOL,
            "{walked} vs {}",
            meta.distance_m
        );
        let geometry = expected_distance(&meta);
        assert!(
            (geometry - meta.distance_m).abs() < ROUNDING_TOL,
            "{geometry}"
        );
        // Ten rounds of the 12 m × 8 m office: 400 m less the rounded corners (R ≈ 1.78 m
        // cuts (8 − 2π) R ≈ 3.1 m a round), inside the paper's 354–476 m trials.
        let perimeter = 10.0 * 40.0;
        assert!(
            (meta.distance_m - perimeter).abs() < 0.1 * perimeter,
            "within 10 %"
        );
        assert!(
            (354.0..476.0).contains(&meta.distance_m),
            "{}",
            meta.distance_m
        );
    }

    #[test]
    fn the_foot_is_exactly_still_in_stance() {
        let (meta, samples) = walk(quiet(2, Rotation::None));
        let g = meta.gravity_m_s2;
        let mut stance = 0usize;
        for s in &samples {
            if s.stance {
                stance += 1;
                assert_eq!(s.velocity, Vector3::zeros(), "t = {}", s.ideal.t);
                assert_eq!(s.position.z, 0.0);
                // Flat and still: the accelerometers feel gravity alone, the gyros nothing.
                assert!((s.ideal.accel.norm() - g).abs() < ROTATION_TOL);
                assert_eq!(s.ideal.gyro, Vector3::zeros());
            } else {
                assert!(
                    s.velocity.norm() > 0.0,
                    "moving in swing at t = {}",
                    s.ideal.t
                );
            }
        }
        // Over the walking part a stance is 0.45 s of each 1.1 s stride: 40.9 %. Sampling
        // at 200 Hz moves each boundary by at most one sample (0.5 % of a stride).
        let c = &meta.config;
        let walking: Vec<&SimSample> = samples
            .iter()
            .filter(|s| {
                let t = s.ideal.t - c.initial_standstill_s;
                t > 0.0 && t < meta.steps as f64 * (c.swing_s + c.stance_s)
            })
            .collect();
        let fraction = walking.iter().filter(|s| s.stance).count() as f64 / walking.len() as f64;
        let want = c.stance_s / (c.stance_s + c.swing_s);
        assert!(
            (fraction - want).abs() < STANCE_FRACTION_TOL,
            "{fraction} vs {want}"
        );
        assert!(stance > 0);
    }

    /// The swing has the size the configuration asks: it lifts 0.1 m and pitches ±25°, and
    /// the foot's peak speed (about 2.2 times the 2.15 m/s mean of a swing) stays realistic.
    #[test]
    fn the_swing_is_shaped_as_configured() {
        let (meta, samples) = walk(quiet(1, Rotation::None));
        let c = &meta.config;
        let lift = samples.iter().map(|s| -s.position.z).fold(0.0, f64::max);
        assert!((lift - c.swing_lift_m).abs() < LIFT_TOL_M, "lift {lift}");
        let pitch = |s: &SimSample| {
            let x = s.attitude * Vector3::x();
            (-x.z).asin()
        };
        let most_up = samples.iter().map(pitch).fold(f64::MIN, f64::max);
        let most_down = samples.iter().map(pitch).fold(f64::MAX, f64::min);
        let tol = PITCH_TOL_DEG.to_radians();
        assert!(
            (most_up - c.swing_pitch_rad).abs() < tol,
            "{}",
            most_up.to_degrees()
        );
        assert!(
            (most_down + c.swing_pitch_rad).abs() < tol,
            "{}",
            most_down.to_degrees()
        );
        let speed = samples
            .iter()
            .map(|s| s.velocity.norm())
            .fold(0.0, f64::max);
        // Walking feet peak at 4–5 m/s in mid-swing.
        assert!((3.5..5.5).contains(&speed), "peak speed {speed} m/s");
    }

    /// After each corner the foot stands with its heading turned by a quarter turn.
    #[test]
    fn corners_turn_a_quarter_each() {
        let heading0 = 0.4;
        let cfg = SimConfig {
            initial_heading_rad: heading0,
            ..quiet(1, Rotation::None)
        };
        let (_, samples) = walk(cfg);
        let mut headings: Vec<f64> = Vec::new();
        let mut was_stance = false;
        for s in &samples {
            if s.stance && !was_stance {
                let x = s.attitude * Vector3::x();
                headings.push(x.y.atan2(x.x));
            }
            was_stance = s.stance;
        }
        // In quarter turns from the start: whole numbers on the sides, halves mid-corner
        // (two strides per corner).
        let turned: Vec<f64> = headings
            .iter()
            .map(|h| (h - heading0).rem_euclid(2.0 * PI) / FRAC_PI_2)
            .collect();
        let on_sides: Vec<i64> = turned
            .iter()
            .filter(|q| (*q - q.round()).abs() < ROUNDING_TOL)
            .map(|q| (q.round() as i64) % 4)
            .collect();
        let mid_corner = turned
            .iter()
            .filter(|q| (*q - q.floor() - 0.5).abs() < ROUNDING_TOL)
            .count();
        assert_eq!(on_sides.len() + mid_corner, turned.len(), "{turned:?}");
        assert_eq!(mid_corner, 4);
        // Every quarter turn is visited, in order, and the round ends facing the start.
        let mut distinct = on_sides.clone();
        distinct.dedup();
        assert_eq!(distinct, vec![0, 1, 2, 3, 0]);
        assert!((headings.last().unwrap() - heading0).abs() < ROUNDING_TOL);
    }

    /// The platform angle is the scheme's from the first sample on, and it turns the sensor
    /// about the foot's lateral axis: in stance the sensor's y axis stays horizontal and its
    /// x axis pitches by the platform angle.
    #[test]
    fn the_platform_angle_follows_the_scheme() {
        let schemes = [
            Rotation::None,
            Rotation::scheme(1, SIX_DEG_S).unwrap(),
            Rotation::scheme(2, SIX_DEG_S).unwrap(),
            Rotation::scheme(5, 1f64.to_radians()).unwrap(),
            Rotation::Continuous {
                rate_rad_s: 0.6f64.to_radians(),
            },
        ];
        for rotation in schemes {
            let (_, samples) = walk(quiet(1, rotation));
            for s in &samples {
                let (angle, rate) = platform_angle(&rotation, s.ideal.t);
                assert_eq!(s.platform_angle, angle, "{rotation:?} at {}", s.ideal.t);
                if s.stance {
                    let y = s.attitude * Vector3::y();
                    let x = s.attitude * Vector3::x();
                    assert!(
                        y.z.abs() < ROTATION_TOL,
                        "{rotation:?}: y axis tilted at {}",
                        s.ideal.t
                    );
                    assert!(
                        (x.z + angle.sin()).abs() < ROTATION_TOL,
                        "{rotation:?} at {}",
                        s.ideal.t
                    );
                    // The gyros see the platform's turn about y and nothing else.
                    let want = Vector3::new(0.0, rate, 0.0);
                    assert!((s.ideal.gyro - want).norm() < ROTATION_TOL);
                }
            }
        }
    }

    #[test]
    fn samples_are_evenly_timed_and_counted() {
        let sim = Simulator::new(quiet(1, Rotation::None)).unwrap();
        let meta = sim.meta().clone();
        assert_eq!(
            sim.size_hint(),
            (meta.samples as usize, Some(meta.samples as usize))
        );
        let c = &meta.config;
        let asked = c.initial_standstill_s + meta.steps as f64 * (c.swing_s + c.stance_s)
            - c.stance_s
            + c.final_standstill_s;
        assert!(meta.duration_s >= asked && meta.duration_s < asked + 1.0 / c.rate_hz);
        let mut n = 0u64;
        for (k, s) in sim.enumerate() {
            assert_eq!(s.ideal.t, k as f64 / c.rate_hz);
            assert_eq!(s.imu.t, s.ideal.t);
            n += 1;
        }
        assert_eq!(n, meta.samples);
        assert_eq!((n - 1) as f64 / c.rate_hz, meta.duration_s);
    }

    /// No rounds is a pure standstill, as in the paper's stationary convergence tests.
    #[test]
    fn zero_rounds_is_a_standstill() {
        let cfg = SimConfig {
            rounds: 0,
            initial_standstill_s: 30.0,
            final_standstill_s: 0.0,
            ..quiet(0, Rotation::scheme(1, SIX_DEG_S).unwrap())
        };
        let (meta, samples) = walk(cfg);
        assert_eq!(meta.steps, 0);
        assert_eq!(meta.distance_m, 0.0);
        assert_eq!(meta.samples, 30 * 200 + 1);
        assert!(
            samples
                .iter()
                .all(|s| s.stance && s.position == Vector3::zeros())
        );
    }
}
