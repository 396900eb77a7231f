//! The ideal signals are the truth's derivatives: integrated by a careful strapdown, the
//! error-free samples give back the simulator's position and attitude.
//!
//! Pure inertial integration is unforgiving: a tilt error ε makes a position error of about
//! ½ g ε t², so holding a few millimetres over a 40 s round needs the attitude right to about
//! 1e-6 rad, and a wrong sign, a missing centripetal or Coriolis term or a frame mix-up in
//! the simulator fails by metres. The strapdown here is test-only and shares nothing with the
//! crate's own mechanization, so the two cannot share a mistake.
//!
//! Why a fourth-order attitude step rather than the plain exponential step: the simulated foot
//! pitches at up to about 6 rad/s with angular accelerations near 100 rad/s², as a real foot
//! does, and at 200 Hz the second-order step (trapezoid rotation vector with its coning term)
//! is itself off by 0.04° and 27 cm after one round, far above what this test must see. That
//! step still has its use: `second_order_step_converges_at_its_order` shows its error falls
//! fourfold each time the rate doubles, which only happens if the samples are the exact
//! derivatives of the truth (a wrong signal leaves an error that does not shrink).

use nav::Rotation;
use nav::nalgebra::{Quaternion, UnitQuaternion, Vector3};
use nav::sim::{ImuErrorModel, SimConfig, SimSample, Simulator};

/// Position error allowed over the first round at 200 Hz [m]. The fourth-order strapdown's
/// own error there is 2.4 mm, nearly all of it from its 1.5e-6 rad attitude error acting on
/// gravity for 40 s (it falls 15-fold at 400 Hz); one missing term of the signals costs metres.
const POSITION_TOL_M: f64 = 5e-3;
/// Attitude error allowed at 200 Hz [rad]: 0.001°, seven times the integrator's own error and a
/// tenth of the 0.01° a coarse check would accept.
const ATTITUDE_TOL_RAD: f64 = 1e-5;
/// Velocity error allowed at 200 Hz [m/s]: the trapezoid's transient error in mid-swing,
/// dt²/12 times the jerk (up to ≈ 400 m/s³), is 0.8 mm/s.
const VELOCITY_TOL_M_S: f64 = 2e-3;

const SIX_DEG_S: f64 = 6.0 * std::f64::consts::PI / 180.0;
const EARTH_RATE: f64 = 7.292_115e-5;

#[derive(Debug, Clone, Copy)]
struct Errors {
    position: f64,
    velocity: f64,
    attitude: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    /// RK4 on `q̇ = ½ q ω` with the rate at mid-step from the cubic through four samples.
    FourthOrder,
    /// Exponential of the trapezoid rotation vector plus its coning term (Bortz, 2nd order).
    SecondOrder,
}

fn half_q_omega(q: &Quaternion<f64>, w: &Vector3<f64>) -> Quaternion<f64> {
    q * Quaternion::from_parts(0.0, *w) * 0.5
}

/// Integrates the samples from the truth at `samples[1]`, with the given signal (`ideal` or
/// `imu`), gravity [m/s²] down and Earth rate in NED; returns the worst errors against the truth.
fn integrate(
    samples: &[SimSample],
    signal: fn(&SimSample) -> (Vector3<f64>, Vector3<f64>),
    step: Step,
    gravity: f64,
    earth_rate: Vector3<f64>,
) -> Errors {
    let g = Vector3::new(0.0, 0.0, gravity);
    let start = &samples[1];
    let (mut q, mut v, mut p) = (start.attitude, start.velocity, start.position);
    let accel = |q: &UnitQuaternion<f64>, f: &Vector3<f64>, v: &Vector3<f64>| {
        q * f + g - 2.0 * earth_rate.cross(v)
    };
    let mut worst = Errors {
        position: 0.0,
        velocity: 0.0,
        attitude: 0.0,
    };
    for four in samples.windows(4) {
        let (a, b) = (&four[1], &four[2]);
        let dt = b.ideal.t - a.ideal.t;
        let ((f0, w0), (f1, w1)) = (signal(a), signal(b));
        let body = match step {
            Step::FourthOrder => {
                let (wa, wb) = (signal(&four[0]).1, signal(&four[3]).1);
                let w_mid = (w0 * 9.0 + w1 * 9.0 - wa - wb) / 16.0;
                let q0 = *q.quaternion();
                let k1 = half_q_omega(&q0, &w0);
                let k2 = half_q_omega(&(q0 + k1 * (0.5 * dt)), &w_mid);
                let k3 = half_q_omega(&(q0 + k2 * (0.5 * dt)), &w_mid);
                let k4 = half_q_omega(&(q0 + k3 * dt), &w1);
                UnitQuaternion::from_quaternion(q0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0))
            }
            Step::SecondOrder => {
                let phi = (w0 + w1) * (0.5 * dt) + w0.cross(&w1) * (dt * dt / 12.0);
                q * UnitQuaternion::from_scaled_axis(phi)
            }
        };
        // Earth rate turns the navigation frame under the sensor: a left factor, which
        // commutes with the body step, so applying it separately is exact.
        let q1 = UnitQuaternion::from_scaled_axis(-earth_rate * dt) * body;
        let a0 = accel(&q, &f0, &v);
        let v1 = v + (a0 + accel(&q1, &f1, &(v + a0 * dt))) * (0.5 * dt);
        p += (v + v1) * (0.5 * dt);
        (q, v) = (q1, v1);
        worst.position = worst.position.max((p - b.position).norm());
        worst.velocity = worst.velocity.max((v - b.velocity).norm());
        worst.attitude = worst.attitude.max((b.attitude.inverse() * q).angle());
    }
    worst
}

fn ideal(s: &SimSample) -> (Vector3<f64>, Vector3<f64>) {
    (s.ideal.accel, s.ideal.gyro)
}

fn measured(s: &SimSample) -> (Vector3<f64>, Vector3<f64>) {
    (s.imu.accel, s.imu.gyro)
}

/// Error-free and without Earth rate (its own test below adds it), so that what is left is the
/// signals' consistency with the truth alone.
fn perfect(rotation: Rotation) -> SimConfig {
    SimConfig {
        rounds: 1,
        rotation,
        earth_rate: false,
        errors: ImuErrorModel::perfect(),
        ..SimConfig::default()
    }
}

/// Runs the walk up to half a second after the last footfall of `rounds` rounds and
/// integrates it.
fn run(
    cfg: SimConfig,
    rounds: u32,
    signal: fn(&SimSample) -> (Vector3<f64>, Vector3<f64>),
    step: Step,
) -> Errors {
    let earth = if cfg.earth_rate {
        let lat = cfg.latitude_rad;
        Vector3::new(lat.cos(), 0.0, -lat.sin()) * EARTH_RATE
    } else {
        Vector3::zeros()
    };
    let sim = Simulator::new(cfg).expect("valid config");
    let meta = sim.meta().clone();
    let c = &meta.config;
    let walking = f64::from(rounds) * meta.strides_per_round as f64 * (c.swing_s + c.stance_s);
    let end = c.initial_standstill_s + walking + 0.5;
    let samples: Vec<SimSample> = sim.take_while(|s| s.ideal.t <= end).collect();
    integrate(&samples, signal, step, meta.gravity_m_s2, earth)
}

fn assert_first_round(name: &str, cfg: SimConfig) {
    let e = run(cfg, 1, ideal, Step::FourthOrder);
    eprintln!("{name}: {e:?}");
    assert!(
        e.position < POSITION_TOL_M,
        "{name}: position off by {} m",
        e.position
    );
    assert!(
        e.velocity < VELOCITY_TOL_M_S,
        "{name}: velocity off by {} m/s",
        e.velocity
    );
    assert!(
        e.attitude < ATTITUDE_TOL_RAD,
        "{name}: attitude off by {} rad",
        e.attitude
    );
}

/// Named `sim` so that `cargo test -p nav sim` selects these tests.
mod sim {
    use super::*;

    #[test]
    fn fixed_imu_integrates_back_to_the_truth() {
        assert_first_round("fixed", perfect(Rotation::None));
    }

    #[test]
    fn continuous_rotation_integrates_back_to_the_truth() {
        assert_first_round("scheme 1", perfect(Rotation::scheme(1, SIX_DEG_S).unwrap()));
    }

    #[test]
    fn back_and_forth_rotation_integrates_back_to_the_truth() {
        // The first reversal of scheme 2 at 6 °/s is at 60 s, after this first round.
        assert_first_round("scheme 2", perfect(Rotation::scheme(2, SIX_DEG_S).unwrap()));
    }

    #[test]
    fn earth_rate_and_coriolis_integrate_back_to_the_truth() {
        let cfg = SimConfig {
            earth_rate: true,
            ..perfect(Rotation::scheme(1, SIX_DEG_S).unwrap())
        };
        assert_first_round("earth rate", cfg);
    }

    #[test]
    fn left_turns_and_another_heading_integrate_back_to_the_truth() {
        let cfg = SimConfig {
            clockwise: false,
            initial_heading_rad: 2.0,
            turn_strides: 1,
            ..perfect(Rotation::scheme(1, -SIX_DEG_S).unwrap())
        };
        assert_first_round("left turns", cfg);
    }

    /// All ten rounds, at 800 Hz where the strapdown's own attitude error is 6e-9 rad: a whole
    /// walk of pure inertial integration still lands within millimetres. This covers what the
    /// first round cannot: the join from one round to the next and long-run consistency.
    #[test]
    fn whole_walk_integrates_back_to_the_truth() {
        /// Over 300 s, ½ g ε t² with ε = 6e-9 rad is 2.6 mm; the tolerance leaves a factor of two.
        const WHOLE_WALK_POSITION_TOL_M: f64 = 5e-3;
        let cfg = SimConfig {
            rounds: 10,
            rate_hz: 800.0,
            ..perfect(Rotation::scheme(1, SIX_DEG_S).unwrap())
        };
        let e = run(cfg, 10, ideal, Step::FourthOrder);
        eprintln!("whole walk: {e:?}");
        assert!(
            e.position < WHOLE_WALK_POSITION_TOL_M,
            "position off by {} m",
            e.position
        );
        assert!(
            e.attitude < ATTITUDE_TOL_RAD,
            "attitude off by {} rad",
            e.attitude
        );
    }

    /// The second-order step's error over the first round falls by its order, 2² = 4, per
    /// doubling of the rate. Bounds of 3.8 and 4.2 allow for the higher-order terms still present
    /// at 200 Hz; an inconsistent signal would leave an error floor and a ratio near 1.
    #[test]
    fn second_order_step_converges_at_its_order() {
        const RATIO_MIN: f64 = 3.8;
        const RATIO_MAX: f64 = 4.2;
        let errors: Vec<Errors> = [200.0, 400.0, 800.0]
            .into_iter()
            .map(|rate_hz| {
                let cfg = SimConfig {
                    rate_hz,
                    ..perfect(Rotation::scheme(1, SIX_DEG_S).unwrap())
                };
                run(cfg, 1, ideal, Step::SecondOrder)
            })
            .collect();
        for pair in errors.windows(2) {
            let ratios = [
                pair[0].position / pair[1].position,
                pair[0].attitude / pair[1].attitude,
            ];
            eprintln!("{pair:?}: ratios {ratios:?}");
            for r in ratios {
                assert!((RATIO_MIN..RATIO_MAX).contains(&r), "ratio {r}: {pair:?}");
            }
        }
    }

    /// The test can fail: a gyro bias of 0.002 °/s about z, far below any real unit's, turns the
    /// heading by 0.08° over the round and moves the track by more than the position tolerance.
    #[test]
    fn a_tiny_gyro_bias_breaks_the_tolerance() {
        let bias = 0.002_f64.to_radians();
        let cfg = SimConfig {
            errors: ImuErrorModel {
                gyro_bias: Some([0.0, 0.0, bias]),
                ..ImuErrorModel::perfect()
            },
            ..perfect(Rotation::None)
        };
        let e = run(cfg, 1, measured, Step::FourthOrder);
        assert!(e.position > 2.0 * POSITION_TOL_M, "{e:?}");
    }

    /// The one place the signals are not smooth: a back-and-forth platform reverses
    /// instantly (the triangle wave of `platform_angle`), so the sampled y rate cannot
    /// describe the step in which it reverses. The second-order step is then off by at most
    /// `rate · dt` about y per reversal (5.2e-4 rad at 6 °/s and 200 Hz), and no more: the
    /// rest of the signal stays exact.
    #[test]
    fn a_platform_reversal_costs_at_most_rate_times_dt() {
        let cfg = SimConfig {
            rounds: 0,
            initial_standstill_s: 40.0,
            final_standstill_s: 0.0,
            ..perfect(Rotation::scheme(4, SIX_DEG_S).unwrap())
        };
        // 90° at 6 °/s: reversals at 15 s and 30 s.
        let bound = SIX_DEG_S / cfg.rate_hz;
        let sim = Simulator::new(cfg).unwrap();
        let gravity = sim.meta().gravity_m_s2;
        let samples: Vec<SimSample> = sim.collect();
        let before = integrate(
            &samples[..2900],
            ideal,
            Step::SecondOrder,
            gravity,
            Vector3::zeros(),
        );
        // A turn about one fixed axis at a constant rate: the step is exact up to rounding.
        assert!(before.attitude < 1e-12, "{before:?}");
        let all = integrate(
            &samples,
            ideal,
            Step::SecondOrder,
            gravity,
            Vector3::zeros(),
        );
        eprintln!("reversals: {all:?}, bound {bound:e} per reversal");
        assert!(all.attitude <= 2.0 * bound * (1.0 + 1e-9), "{all:?}");
    }
}
