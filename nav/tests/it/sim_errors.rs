//! The sensor error model and the seeding: biases as configured or drawn, noise by its
//! density, scale factors, and bit-identical repeats.

use nav::Rotation;
use nav::nalgebra::Vector3;
use nav::sim::{ImuErrorModel, SimConfig, SimSample, Simulator};

const DEG: f64 = std::f64::consts::PI / 180.0;
const RATE_HZ: f64 = 200.0;
/// Unit conversions and `(1 + s) x` against `x + s x`: a few ulps of numbers up to about 10.
const ROUNDING_TOL: f64 = 1e-12;

/// A still sensor for `seconds`, fixed, without Earth rate: the ideal gyro reads exactly zero
/// and the ideal accelerometer exactly gravity.
fn standstill(seconds: f64, errors: ImuErrorModel, seed: u64) -> SimConfig {
    SimConfig {
        seed,
        rounds: 0,
        initial_standstill_s: seconds,
        final_standstill_s: 0.0,
        rate_hz: RATE_HZ,
        errors,
        ..SimConfig::default()
    }
}

fn samples(cfg: SimConfig) -> Vec<SimSample> {
    Simulator::new(cfg).expect("valid config").collect()
}

/// Per-axis mean and standard deviation of `f(sample)`.
fn stats(
    samples: &[SimSample],
    f: impl Fn(&SimSample) -> Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let n = samples.len() as f64;
    let mean = samples.iter().map(&f).sum::<Vector3<f64>>() / n;
    let var = samples
        .iter()
        .map(|s| (f(s) - mean).map(|x| x * x))
        .sum::<Vector3<f64>>()
        / (n - 1.0);
    (mean, var.map(f64::sqrt))
}

fn gyro_error(s: &SimSample) -> Vector3<f64> {
    s.imu.gyro - s.ideal.gyro
}

fn accel_error(s: &SimSample) -> Vector3<f64> {
    s.imu.accel - s.ideal.accel
}

mod sim {
    use super::*;

    /// The paper's convergence tests need a z gyro bias set exactly (its Fig. 4–6 compare
    /// estimates with the true 0.1–0.2 °/s). Over 120 s of standstill the mean error is the
    /// bias give or take the white noise (σ/√N = 0.0074 rad/s / √24000 ≈ 4.8e-5 rad/s) and
    /// the random walk (K √(T/3) ≈ 9e-6 rad/s): 3e-4 rad/s (0.017 °/s) is over five sigmas.
    #[test]
    fn an_explicit_z_gyro_bias_is_what_the_gyro_shows() {
        const MEAN_TOL_RAD_S: f64 = 3e-4;
        let bias = 0.15 * DEG;
        let errors = ImuErrorModel {
            gyro_bias: Some([0.0, 0.0, bias]),
            ..ImuErrorModel::default()
        };
        let sim = Simulator::new(standstill(120.0, errors, 7)).unwrap();
        let meta = sim.meta().clone();
        assert_eq!(meta.gyro_bias_rad_s, [0.0, 0.0, bias]);
        assert!((meta.gyro_bias_deg_s[2] - 0.15).abs() < ROUNDING_TOL);
        let all: Vec<SimSample> = sim.collect();
        let (mean, _) = stats(&all, gyro_error);
        assert!(
            (mean.z - bias).abs() < MEAN_TOL_RAD_S,
            "{} vs {bias}",
            mean.z
        );
        assert!(mean.x.abs() < MEAN_TOL_RAD_S && mean.y.abs() < MEAN_TOL_RAD_S);
        // The first sample carries the turn-on bias itself.
        assert_eq!(all[0].gyro_bias, Vector3::new(0.0, 0.0, bias));
    }

    /// White noise by density: σ per sample = density · √rate. Over 60 s (12 000 samples)
    /// a sample standard deviation is within 1/√(2N) ≈ 0.65 % of the truth at one sigma;
    /// 4 % is six sigmas.
    #[test]
    fn noise_has_the_configured_density() {
        const STD_REL_TOL: f64 = 0.04;
        let model = ImuErrorModel {
            accel_noise_density: ImuErrorModel::default().accel_noise_density,
            gyro_noise_density: ImuErrorModel::default().gyro_noise_density,
            ..ImuErrorModel::perfect()
        };
        let all = samples(standstill(60.0, model, 3));
        let want_a = model.accel_noise_density * RATE_HZ.sqrt();
        let want_g = model.gyro_noise_density * RATE_HZ.sqrt();
        let (mean_a, std_a) = stats(&all, accel_error);
        let (mean_g, std_g) = stats(&all, gyro_error);
        for i in 0..3 {
            assert!(
                (std_a[i] / want_a - 1.0).abs() < STD_REL_TOL,
                "accel {i}: {}",
                std_a[i]
            );
            assert!(
                (std_g[i] / want_g - 1.0).abs() < STD_REL_TOL,
                "gyro {i}: {}",
                std_g[i]
            );
            // Zero-mean: five sigmas of the mean.
            assert!(mean_a[i].abs() < 5.0 * want_a / (all.len() as f64).sqrt());
            assert!(mean_g[i].abs() < 5.0 * want_g / (all.len() as f64).sqrt());
        }
        // The defaults are the data sheet's: 80 µg/√Hz and 0.03 °/s/√Hz.
        assert!((model.accel_noise_density - 80e-6 * 9.806_65).abs() < ROUNDING_TOL);
        assert!((model.gyro_noise_density - 0.03 * DEG).abs() < ROUNDING_TOL);
    }

    /// Drawn turn-on biases have the configured spread: over 400 seeds the sample standard
    /// deviation is within 1/√800 ≈ 3.5 % at one sigma of the truth; 15 % is over four.
    #[test]
    fn drawn_biases_have_the_configured_spread() {
        const STD_REL_TOL: f64 = 0.15;
        let model = ImuErrorModel::default();
        let (mut acc, mut gyr, mut sfa) = (Vec::new(), Vec::new(), Vec::new());
        for seed in 0..400 {
            let sim = Simulator::new(standstill(1.0, model, seed)).unwrap();
            let m = sim.meta();
            acc.extend(m.accel_bias_m_s2);
            gyr.extend(m.gyro_bias_rad_s);
            sfa.extend(m.accel_scale_factor);
        }
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        for (name, got, want) in [
            ("accel bias", rms(&acc), model.accel_bias_sigma),
            ("gyro bias", rms(&gyr), model.gyro_bias_sigma),
            (
                "accel scale factor",
                rms(&sfa),
                model.accel_scale_factor_sigma,
            ),
        ] {
            assert!(
                (got / want - 1.0).abs() < STD_REL_TOL,
                "{name}: {got} vs {want}"
            );
        }
        // The paper's figures: ±0.01 g and ±0.2 °/s (§3.1).
        assert!((model.accel_bias_sigma - 0.01 * 9.806_65).abs() < ROUNDING_TOL);
        assert!((model.gyro_bias_sigma - 0.2 * DEG).abs() < ROUNDING_TOL);
    }

    /// The bias random walk spreads by K √T: after 100 s, over 200 seeds, the RMS change of
    /// each axis is within 1/√400 = 5 % of K √T at one sigma; 25 % is five.
    #[test]
    fn biases_wander_by_their_random_walk() {
        const RMS_REL_TOL: f64 = 0.25;
        let k = 1e-4;
        let model = ImuErrorModel {
            gyro_bias_random_walk: k,
            ..ImuErrorModel::perfect()
        };
        let mut changes = Vec::new();
        for seed in 0..200 {
            let cfg = SimConfig {
                rate_hz: 20.0,
                ..standstill(100.0, model, seed)
            };
            let all = samples(cfg);
            let (first, last) = (all[0].gyro_bias, all.last().unwrap().gyro_bias);
            assert_eq!(first, Vector3::zeros());
            changes.push((last - first).z);
            // The bias in each sample is what the gyro shows, with no noise configured.
            let s = &all[all.len() / 2];
            assert!((gyro_error(s) - s.gyro_bias).norm() < ROUNDING_TOL);
        }
        let rms = (changes.iter().map(|x| x * x).sum::<f64>() / changes.len() as f64).sqrt();
        // 2000 steps of 0.05 s between the first sample and the last.
        let want = k * 100.0_f64.sqrt();
        assert!((rms / want - 1.0).abs() < RMS_REL_TOL, "{rms} vs {want}");
    }

    /// Scale factors multiply the ideal signal: on a continuously turning platform the y gyro
    /// reads (1 + s_y) times the platform rate, and at rest each accelerometer (1 + s) times
    /// its share of gravity.
    #[test]
    fn scale_factors_multiply_the_signal() {
        let model = ImuErrorModel {
            accel_scale_factor_sigma: 0.01,
            gyro_scale_factor_sigma: 0.01,
            ..ImuErrorModel::perfect()
        };
        let cfg = SimConfig {
            rotation: Rotation::scheme(1, 6.0 * DEG).unwrap(),
            ..standstill(20.0, model, 11)
        };
        let sim = Simulator::new(cfg).unwrap();
        let (sa, sg) = (sim.meta().accel_scale_factor, sim.meta().gyro_scale_factor);
        assert!(sa.iter().chain(&sg).all(|s| *s != 0.0));
        for s in sim {
            for i in 0..3 {
                let want = (1.0 + sa[i]) * s.ideal.accel[i];
                assert!((s.imu.accel[i] - want).abs() < ROUNDING_TOL);
                let want = (1.0 + sg[i]) * s.ideal.gyro[i];
                assert!((s.imu.gyro[i] - want).abs() < ROUNDING_TOL);
            }
        }
    }

    #[test]
    fn a_perfect_imu_reports_the_ideal_signals() {
        let cfg = SimConfig {
            rounds: 1,
            rotation: Rotation::scheme(2, 6.0 * DEG).unwrap(),
            errors: ImuErrorModel::perfect(),
            ..SimConfig::default()
        };
        for s in Simulator::new(cfg).unwrap() {
            assert_eq!(s.imu, s.ideal);
        }
    }

    /// The same seed gives bit-identical samples; another seed gives other errors but the
    /// same truth.
    #[test]
    fn the_seed_decides_everything_random() {
        let cfg = |seed| SimConfig {
            seed,
            rounds: 1,
            ..SimConfig::default()
        };
        let bits = |s: &SimSample| {
            let v = [
                s.imu.accel,
                s.imu.gyro,
                s.ideal.accel,
                s.ideal.gyro,
                s.position,
            ];
            v.iter()
                .flat_map(|x| x.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
                .collect::<Vec<u64>>()
        };
        let a: Vec<SimSample> = samples(cfg(42));
        let b: Vec<SimSample> = samples(cfg(42));
        let c: Vec<SimSample> = samples(cfg(43));
        assert_eq!(a.len(), b.len());
        assert!(a.iter().zip(&b).all(|(x, y)| bits(x) == bits(y)));
        assert_eq!(a.len(), c.len());
        assert!(
            a.iter()
                .zip(&c)
                .all(|(x, y)| x.ideal == y.ideal && x.position == y.position)
        );
        let differ = a
            .iter()
            .zip(&c)
            .filter(|(x, y)| x.imu.gyro != y.imu.gyro)
            .count();
        assert_eq!(
            differ,
            a.len(),
            "every sample's noise differs between seeds"
        );
        let (ma, mc) = (
            Simulator::new(cfg(42)).unwrap().meta().clone(),
            Simulator::new(cfg(43)).unwrap().meta().clone(),
        );
        assert_ne!(ma.gyro_bias_rad_s, mc.gyro_bias_rad_s);
    }

    /// Giving one bias explicitly leaves every other draw alone: the accelerometer errors
    /// and the gyro noise are those of the same seed without it.
    #[test]
    fn an_explicit_bias_leaves_the_other_draws_alone() {
        let drawn = samples(standstill(2.0, ImuErrorModel::default(), 5));
        let given = ImuErrorModel {
            gyro_bias: Some([0.0, 0.0, 0.15 * DEG]),
            ..ImuErrorModel::default()
        };
        let explicit = samples(standstill(2.0, given, 5));
        for (d, e) in drawn.iter().zip(&explicit) {
            assert_eq!(d.imu.accel, e.imu.accel);
            let noise_d = gyro_error(d) - d.gyro_bias;
            let noise_e = gyro_error(e) - e.gyro_bias;
            assert!((noise_d - noise_e).norm() < ROUNDING_TOL);
        }
    }
}
