//! The filter on simulated walks with known truth (seeded): what the paper claims, measured.

use nav::config::{Config, GyroBiasInit};
use nav::metrics::{WalkAccumulator, WalkMetrics};
use nav::pipeline::{Estimate, Pipeline, Sink};
use nav::rotation::Rotation;
use nav::sim::{ImuErrorModel, SimConfig, Simulator};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The z-gyro bias of the office walk: inside its 0.1–0.2 °/s.
const Z_BIAS_DEG_S: f64 = 0.15;

/// What a run gives: the walk metrics, the final z-bias estimate and the true z bias at the
/// last sample (the simulator's bias wanders by its random walk).
struct Run {
    metrics: WalkMetrics,
    z_bias_est_deg_s: f64,
    z_bias_sigma_deg_s: f64,
    z_bias_true_deg_s: f64,
    rotation_used: Rotation,
    rotation_detected: Option<bool>,
}

#[derive(Default)]
struct Last(Option<Estimate>);
impl Sink for Last {
    fn estimate(&mut self, e: &Estimate) {
        self.0 = Some(*e);
    }
}

/// Runs the filter over the walk, at the simulation's latitude and height (both model Earth
/// rate by default).
fn run(sim: SimConfig, mut cfg: Config) -> Run {
    cfg.latitude = sim.latitude_rad;
    cfg.height = sim.height_m;
    let mut p = Pipeline::new(cfg).expect("valid config");
    let mut sink = (WalkAccumulator::default(), Last::default());
    let mut z_true = f64::NAN;
    for s in Simulator::new(sim).expect("valid simulation") {
        p.push(s.imu, &mut sink).expect("sample accepted");
        z_true = s.gyro_bias.z;
    }
    p.finish(&mut sink).expect("walk ends");
    let last = sink.1.0.expect("estimates");
    let al = p.alignment().expect("aligned");
    Run {
        metrics: sink.0.metrics(),
        z_bias_est_deg_s: last.gyro_bias.z / DEG,
        z_bias_sigma_deg_s: last.gyro_bias_sigma.z / DEG,
        z_bias_true_deg_s: z_true / DEG,
        rotation_used: p.rotation().expect("aligned"),
        rotation_detected: al.rotation_detected,
    }
}

fn office(seed: u64, rotation: Rotation) -> SimConfig {
    SimConfig {
        seed,
        rounds: 10,
        rotation,
        errors: ImuErrorModel {
            gyro_bias: Some([0.1 * DEG, -0.12 * DEG, Z_BIAS_DEG_S * DEG]),
            ..ImuErrorModel::default()
        },
        ..SimConfig::default()
    }
}

fn scheme(n: u8, rate_deg_s: f64) -> Rotation {
    Rotation::scheme(n, rate_deg_s * DEG).expect("scheme 0..5")
}

/// A perfect IMU around two rounds: what is left is the strapdown's own integration error at
/// 200 Hz (about 0.04° of heading a round on these foot dynamics) and the ZUPT boundaries.
#[test]
fn a_perfect_imu_closes_the_loop() {
    const TOL_M: f64 = 0.01; // seen: 0.0017 m on 73 m
    let sim = SimConfig {
        rounds: 2,
        errors: ImuErrorModel::perfect(),
        ..SimConfig::default()
    };
    let truth_distance = Simulator::new(sim.clone())
        .expect("valid")
        .meta()
        .distance_m;
    let r = run(sim, Config::default());
    assert!(r.metrics.rpe_m < TOL_M, "rpe {} m", r.metrics.rpe_m);
    // Distance from footfalls: every stride found, none split.
    assert!(
        (r.metrics.distance_m - truth_distance).abs() < 0.01 * truth_distance,
        "distance {} vs {truth_distance}",
        r.metrics.distance_m
    );
}

/// A still IMU with the GX3-25's errors stays put: ZUPTs hold it.
#[test]
fn a_still_imu_stays_put() {
    const TOL_M: f64 = 0.01;
    let sim = SimConfig {
        rounds: 0,
        initial_standstill_s: 120.0,
        final_standstill_s: 0.0,
        ..SimConfig::default()
    };
    let r = run(sim, Config::default());
    let p = r.metrics.end_position;
    assert!((p[0].hypot(p[1])) < TOL_M, "drifted to {p:?}");
    assert!(r.metrics.zupt_fraction > 0.99);
    assert_eq!(r.rotation_detected, Some(false));
}

/// The office walk (about 370 m, ten rounds, GX3-25 errors, z-gyro bias 0.15 °/s):
/// with scheme 2 at 6 °/s the return error stays within 0.1 % of the distance and the z bias
/// converges to within 0.01 °/s of the truth; the same walk without rotation drifts (paper
/// Table 1: ~1 % without, ~0.2 % with rotation).
#[test]
fn rotation_makes_the_z_bias_observable_on_the_office_walk() {
    const RPE_PERCENT_MAX: f64 = 0.1; // the target; seen 0.03–0.04 % on these seeds
    const Z_BIAS_TOL_DEG_S: f64 = 0.01; // the target; seen ≤ 0.004 °/s
    const MIN_RATIO: f64 = 5.0; // the paper reports about tenfold; seen ≥ 25 here
    for seed in [1, 2] {
        let rotating = run(
            office(seed, scheme(2, 6.0)),
            Config {
                rotation: scheme(2, 6.0),
                ..Config::default()
            },
        );
        let rpe_pct = rotating.metrics.rpe_percent.expect("distance");
        assert!(rpe_pct <= RPE_PERCENT_MAX, "seed {seed}: rpe {rpe_pct} %");
        let dz = rotating.z_bias_est_deg_s - rotating.z_bias_true_deg_s;
        assert!(
            dz.abs() <= Z_BIAS_TOL_DEG_S,
            "seed {seed}: z bias off by {dz} °/s"
        );

        // What the filter itself observes: the bias starts at zero, as without a standstill
        // (the default starts it at the standstill mean, which the simulated walk makes exact).
        // ZUPTs alone, as the paper's fixed IMU: the stances' zero-angular-rate updates
        // would give it its vertical bias too (they are what the real walks get).
        let mut zero_start = Config::default();
        zero_start.filter.gyro_bias_init = nav::config::GyroBiasInit::Zero;
        zero_start.filter.stance_rate_sigma = 0.0;
        let fixed = run(office(seed, Rotation::None), zero_start);
        let fixed_pct = fixed.metrics.rpe_percent.expect("distance");
        assert!(
            fixed_pct > MIN_RATIO * rpe_pct,
            "seed {seed}: fixed {fixed_pct} % vs rotating {rpe_pct} %"
        );
        // Unobservable: the fixed IMU's estimate does not find the bias.
        let dz_fixed = fixed.z_bias_est_deg_s - fixed.z_bias_true_deg_s;
        assert!(
            dz_fixed.abs() > 0.1,
            "seed {seed}: fixed z bias off by only {dz_fixed}"
        );
    }
}

/// The paper's Fig. 4–5 experiment: standing still with the platform turning, the z-bias
/// estimate (started at zero) converges; without rotation it never does.
#[test]
fn z_bias_converges_at_rest_for_every_scheme_and_rate() {
    const TOL_DEG_S: f64 = 0.01;
    let at_rest = |rotation: Rotation, seconds: f64| SimConfig {
        rounds: 0,
        initial_standstill_s: seconds,
        final_standstill_s: 0.0,
        rotation,
        errors: ImuErrorModel {
            gyro_bias: Some([0.1 * DEG, -0.1 * DEG, Z_BIAS_DEG_S * DEG]),
            ..ImuErrorModel::default()
        },
        ..SimConfig::default()
    };
    let zero_start = |rotation: Rotation| {
        let mut cfg = Config {
            rotation,
            ..Config::default()
        };
        cfg.filter.gyro_bias_init = GyroBiasInit::Zero;
        cfg.filter.gyro_bias_calibrated = 0.2 * DEG;
        cfg
    };
    // Seen at 600 s: within 0.005 °/s for schemes 1–4 at 6 °/s and for 1 and 0.6 °/s, with
    // σ ≈ 0.006 °/s. The 45° scheme is the slowest (paper: TTC ~1000 s): its estimate gets
    // there by 1000 s but its σ levels off at 0.0115 °/s, where a 45° sweep adds information
    // no faster than the bias random walk takes it away.
    for (rotation, seconds, sigma_max) in [
        (scheme(1, 6.0), 600.0, TOL_DEG_S),
        (scheme(2, 6.0), 600.0, TOL_DEG_S),
        (scheme(3, 6.0), 600.0, TOL_DEG_S),
        (scheme(4, 6.0), 600.0, TOL_DEG_S),
        (scheme(5, 6.0), 1000.0, 0.015),
        (scheme(1, 1.0), 600.0, TOL_DEG_S),
        (scheme(1, 0.6), 1000.0, TOL_DEG_S),
    ] {
        let r = run(at_rest(rotation, seconds), zero_start(rotation));
        let dz = r.z_bias_est_deg_s - r.z_bias_true_deg_s;
        assert!(dz.abs() < TOL_DEG_S, "{rotation:?}: off by {dz} °/s");
        assert!(
            r.z_bias_sigma_deg_s < sigma_max,
            "{rotation:?}: σ {}",
            r.z_bias_sigma_deg_s
        );
    }
    // ZUPTs alone, as the paper's (its Fig. 5): at rest the zero-angular-rate update pins a
    // fixed IMU's z bias as well (`a_fixed_imu_at_rest_is_pinned_by_its_standstill` below).
    let mut paper_fixed = zero_start(Rotation::None);
    paper_fixed.filter.stance_rate_sigma = 0.0;
    let fixed = run(at_rest(Rotation::None, 600.0), paper_fixed);
    let dz = fixed.z_bias_est_deg_s - fixed.z_bias_true_deg_s;
    assert!(
        dz.abs() > 0.1,
        "a fixed IMU cannot see its z bias, yet it is off by only {dz}"
    );
}

/// `auto` recognises every scheme and rate of the paper, and up to 10 °/s, during the first
/// standstill, and does not see a turn on a fixed IMU. A platform turning at 10 °/s must not
/// defeat the detector: every stride is still found.
#[test]
fn auto_detects_every_scheme_and_the_detector_survives_10_deg_s() {
    let mut cases = vec![];
    for n in 1..=5 {
        cases.push(scheme(n, 6.0));
    }
    cases.extend([
        scheme(1, 0.6),
        scheme(1, 1.0),
        scheme(2, 10.0),
        scheme(1, 10.0),
    ]);
    for (rotation, standstill_s) in cases.into_iter().map(|r| (r, 10.0)).chain([
        // The paper aligned for about 1 s (§3.1): even the slowest rate must be seen in it.
        (scheme(1, 0.6), 1.0),
        (scheme(2, 6.0), 1.0),
    ]) {
        let sim = SimConfig {
            rounds: 1,
            rotation,
            initial_standstill_s: standstill_s,
            ..SimConfig::default()
        };
        let steps = Simulator::new(sim.clone()).expect("valid").meta().steps;
        let r = run(sim, Config::default());
        assert_eq!(r.rotation_detected, Some(true), "{rotation:?}");
        let rate = rotation.rate().expect("rate");
        let seen = r.rotation_used.rate().expect("detected rate");
        assert!(
            (seen - rate).abs() < 0.1 * rate + 0.2 * DEG,
            "{rotation:?}: detected {} °/s",
            seen / DEG
        );
        // The initial standstill is the first footfall; then one per stride.
        assert_eq!(r.metrics.steps, steps + 1, "{rotation:?}");
    }
    let fixed = run(
        SimConfig {
            rounds: 1,
            ..SimConfig::default()
        },
        Config::default(),
    );
    assert_eq!(fixed.rotation_detected, Some(false));
    assert_eq!(fixed.rotation_used, Rotation::None);
}

#[derive(Default)]
struct All(Vec<Estimate>);
impl Sink for All {
    fn estimate(&mut self, e: &Estimate) {
        self.0.push(*e);
    }
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config { cases: 8, ..Default::default() })]
    /// Streaming is batch: however the samples are sliced into pushes, every estimate is
    /// bit-identical, and attitude stays a unit quaternion.
    #[test]
    fn slicing_the_stream_changes_nothing(cuts in proptest::collection::vec(1usize..400, 1..40)) {
        let sim = SimConfig { rounds: 1, rotation: scheme(2, 6.0), ..SimConfig::default() };
        let samples: Vec<_> = Simulator::new(sim).expect("valid").map(|s| s.imu).collect();
        let cfg = Config::default();
        let mut whole = All::default();
        let mut p = Pipeline::new(cfg.clone()).expect("valid");
        p.push_slice(&samples, &mut whole).expect("runs");
        p.finish(&mut whole).expect("ends");

        let mut sliced = All::default();
        let mut p = Pipeline::new(cfg).expect("valid");
        let mut rest = &samples[..];
        let mut k = 0;
        while !rest.is_empty() {
            let n = cuts[k % cuts.len()].min(rest.len());
            p.push_slice(&rest[..n], &mut sliced).expect("runs");
            rest = &rest[n..];
            k += 1;
        }
        p.finish(&mut sliced).expect("ends");
        proptest::prop_assert_eq!(whole.0.len(), samples.len());
        proptest::prop_assert!(whole.0 == sliced.0);
        for e in &whole.0 {
            proptest::prop_assert!((e.q.norm() - 1.0).abs() < 1e-12);
        }
    }
}

/// Over the walk, `auto` tells the schemes apart: a reversal seen in the stances makes it back
/// and forth, and the time between two reversals gives the sweep.
#[test]
fn auto_tells_continuous_from_back_and_forth_and_measures_the_sweep() {
    const SPAN_TOL: f64 = 0.05; // a reversal is seen at the next stance, within a stride
    for (n, want_span_deg) in [
        (1u8, None),
        (3, Some(180.0)),
        (4, Some(90.0)),
        (5, Some(45.0)),
    ] {
        let rotation = scheme(n, 6.0);
        let sim = SimConfig {
            rounds: 3,
            rotation,
            ..SimConfig::default()
        };
        let mut cfg = Config {
            latitude: sim.latitude_rad,
            height: sim.height_m,
            ..Config::default()
        };
        cfg.rotation = Rotation::Auto;
        let mut p = Pipeline::new(cfg).expect("valid");
        for s in Simulator::new(sim).expect("valid") {
            p.push(s.imu, &mut ()).expect("runs");
        }
        p.finish(&mut ()).expect("ends");
        match (p.rotation().expect("aligned"), want_span_deg) {
            (Rotation::Continuous { rate_rad_s }, None) => {
                assert!(
                    (rate_rad_s / DEG - 6.0).abs() < 0.3,
                    "scheme {n}: {}",
                    rate_rad_s / DEG
                );
            }
            (Rotation::BackAndForth { span_rad, .. }, Some(want)) => {
                let got = span_rad / DEG;
                assert!(
                    (got - want).abs() < SPAN_TOL * want,
                    "scheme {n}: span {got}° vs {want}°"
                );
            }
            (other, _) => panic!("scheme {n}: detected {other:?}"),
        }
    }
}

/// The smoother (batch only) brings the track closer to the truth within each stride and
/// ends where the forward filter ends, to the bit: smoothing does not change the forward
/// filter, not even where its deferred covariance is settled (`Runner::segment_len`).
#[test]
fn smoothing_improves_the_track_and_keeps_the_end() {
    struct Track(Vec<Estimate>);
    impl Sink for Track {
        fn estimate(&mut self, e: &Estimate) {
            self.0.push(*e);
        }
    }
    let sim = SimConfig {
        seed: 4,
        rounds: 2,
        ..SimConfig::default()
    };
    let samples: Vec<_> = Simulator::new(sim.clone()).expect("valid").collect();
    let mean_error = |smoothing: bool| {
        let cfg = Config {
            latitude: sim.latitude_rad,
            height: sim.height_m,
            smoothing,
            ..Config::default()
        };
        let mut p = Pipeline::new(cfg).expect("valid");
        let mut track = Track(vec![]);
        for s in &samples {
            p.push(s.imu, &mut track).expect("runs");
        }
        p.finish(&mut track).expect("ends");
        assert_eq!(
            track.0.len(),
            samples.len(),
            "one estimate per sample, in order"
        );
        let err: f64 = track
            .0
            .iter()
            .zip(&samples)
            .map(|(e, s)| {
                assert_eq!(e.t, s.imu.t);
                (e.p - s.position).xy().norm()
            })
            .sum::<f64>()
            / samples.len() as f64;
        (err, track.0.last().expect("estimates").p)
    };
    let (forward, end_f) = mean_error(false);
    let (smoothed, end_s) = mean_error(true);
    assert!(
        smoothed < forward,
        "smoothed {smoothed} m vs forward {forward} m"
    );
    assert_eq!(end_f, end_s, "ends differ");
}

/// Field note 10: every standstill is a zero-angular-rate measurement. A fixed IMU standing
/// still for 60 s with its z bias started at zero (0.2 °/s spread): with ZUPTs alone it never
/// sees the bias (above), with the default zero-angular-rate updates it is pinned.
#[test]
fn a_fixed_imu_at_rest_is_pinned_by_its_standstill() {
    let sim = SimConfig {
        rounds: 0,
        initial_standstill_s: 60.0,
        final_standstill_s: 0.0,
        rotation: Rotation::None,
        errors: ImuErrorModel {
            gyro_bias: Some([0.1 * DEG, -0.1 * DEG, Z_BIAS_DEG_S * DEG]),
            ..ImuErrorModel::default()
        },
        ..SimConfig::default()
    };
    let mut cfg = Config::default();
    cfg.filter.gyro_bias_init = GyroBiasInit::Zero;
    cfg.filter.gyro_bias_calibrated = 0.2 * DEG;
    let r = run(sim, cfg);
    let dz = r.z_bias_est_deg_s - r.z_bias_true_deg_s;
    assert!(dz.abs() < 0.01, "off by {dz} °/s");
}

/// A ZUPT every 10 ms of a stance, its variance divided by the samples it stands for
/// (`FilterConfig::zupt_interval_s`), tells the filter what one at every sample told it: the
/// loop's end and the rotating IMU's z bias, which the stances' information sets (paper
/// §2.2), and its uncertainty stay where they were (seen: rpe 0.0269 and 0.0268 m, z bias
/// 0.1490 ± 0.0075 °/s both, true 0.1487).
#[test]
fn a_zupt_every_10_ms_tells_what_one_at_every_sample_did() {
    let sim = office(5, scheme(2, 6.0));
    let with = |interval: f64| {
        let mut cfg = Config {
            rotation: Rotation::Auto,
            ..Config::default()
        };
        cfg.filter.zupt_interval_s = interval;
        run(sim.clone(), cfg)
    };
    let every = with(0.0);
    let spaced = with(0.01);
    assert!(
        (spaced.metrics.rpe_m - every.metrics.rpe_m).abs() < 0.003,
        "rpe {} m against {} m",
        spaced.metrics.rpe_m,
        every.metrics.rpe_m
    );
    assert!(
        (spaced.z_bias_est_deg_s - every.z_bias_est_deg_s).abs() < 0.002,
        "z bias {} °/s against {} °/s",
        spaced.z_bias_est_deg_s,
        every.z_bias_est_deg_s
    );
    let ratio = spaced.z_bias_sigma_deg_s / every.z_bias_sigma_deg_s;
    assert!((0.95..1.05).contains(&ratio), "z bias σ ratio {ratio}");
    assert_eq!(spaced.metrics.steps, every.metrics.steps);
}
