//! Timing between gyro and accelerometer shows up as height (field note 11).
//!
//! The strapdown rotates each accelerometer sample with the attitude of its own time stamp
//! (`mechanization::Mechanization::step`, mid-interval attitude). If the gyro and the
//! accelerometer of a sample were taken a sample apart, the foot's pitch during the swing
//! (up to 10 rad/s) tilts every stride's specific force the same way, and the ZUPTs, which
//! see only velocity, leave the height to drift while the horizontal track barely moves. On a
//! perfect simulated IMU, where the two are simultaneous by construction, that is the only
//! error: these tests pin that the pipeline pairs a gyro sample with the accelerometer sample
//! of the same time (a one-sample slip inside the pipeline would fail the first), and measure
//! what a one-sample offset in the data does, the sign included, so that the height drift of a
//! real walk can be read as a timing offset (README, *Measuring on the development set*).

use nav::config::Config;
use nav::imu::ImuSample;
use nav::metrics::{WalkAccumulator, WalkMetrics};
use nav::pipeline::Pipeline;
use nav::sim::{ImuErrorModel, SimConfig, Simulator};

/// Two rounds of the simulated office loop (about 73 m) with a perfect IMU.
fn walk() -> (SimConfig, Vec<ImuSample>) {
    let sim = SimConfig {
        rounds: 2,
        errors: ImuErrorModel::perfect(),
        ..SimConfig::default()
    };
    let samples = Simulator::new(sim.clone())
        .expect("valid simulation")
        .map(|s| s.imu)
        .collect();
    (sim, samples)
}

fn run(sim: &SimConfig, samples: &[ImuSample]) -> WalkMetrics {
    let cfg = Config {
        latitude: sim.latitude_rad,
        height: sim.height_m,
        ..Config::default()
    };
    let mut p = Pipeline::new(cfg).expect("valid config");
    let mut acc = WalkAccumulator::default();
    p.push_slice(samples, &mut acc).expect("samples accepted");
    p.finish(&mut acc).expect("walk ends");
    acc.metrics()
}

/// Each sample's gyro replaced by the one `lag` samples before it (a gyro that reads late),
/// or after it for a negative lag (a gyro that reads early).
fn slip_gyro(samples: &[ImuSample], lag: isize) -> Vec<ImuSample> {
    let n = samples.len() as isize;
    (0..n)
        .map(|i| {
            let j = (i - lag).clamp(0, n - 1) as usize;
            ImuSample {
                gyro: samples[j].gyro,
                ..samples[i as usize]
            }
        })
        .collect()
}

/// Height error left at the end of the simultaneous walk [m]: seen 0.00005 m on these 73 m
/// (0.001 m on 110 m), the strapdown's own integration error.
const SIMULTANEOUS_DOWN_M: f64 = 0.05;
/// Height error a one-sample (5 ms at 200 Hz) offset leaves at least [m]: seen 0.635 m up
/// (late) and 0.636 m down (early) on these 73 m, 0.95 m on 110 m; half of it is the bound.
const SLIPPED_DOWN_M: f64 = 0.3;
/// Horizontal end error the same offset may leave [m]: seen 0.007 and 0.010 m, against
/// 0.009 m without it. Height, not the horizontal track, is what timing moves.
const SLIPPED_HORIZONTAL_M: f64 = 0.05;

#[test]
fn a_simultaneous_gyro_and_accelerometer_keep_the_height() {
    let (sim, samples) = walk();
    let m = run(&sim, &samples);
    let down = m.end_position[2];
    assert!(
        down.abs() < SIMULTANEOUS_DOWN_M,
        "ends {down} m below the start"
    );
}

#[test]
fn a_gyro_a_sample_late_lifts_the_track_and_one_early_sinks_it() {
    let (sim, samples) = walk();
    let late = run(&sim, &slip_gyro(&samples, 1));
    let early = run(&sim, &slip_gyro(&samples, -1));
    // NED: down is positive. A late gyro ends above the start, an early one below it (as
    // OpenShoe's GX2 walks do: their height flattens with the gyro delayed by 4–5 ms).
    assert!(
        late.end_position[2] < -SLIPPED_DOWN_M,
        "late gyro: ends {} m down",
        late.end_position[2]
    );
    assert!(
        early.end_position[2] > SLIPPED_DOWN_M,
        "early gyro: ends {} m down",
        early.end_position[2]
    );
    for (what, m) in [("late", &late), ("early", &early)] {
        let h = m.end_position[0].hypot(m.end_position[1]);
        assert!(
            h < SLIPPED_HORIZONTAL_M,
            "{what} gyro: ends {h} m from the start horizontally"
        );
    }
}
