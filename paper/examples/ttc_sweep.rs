//! Sensitivity of the stationary TTCs (paper §3.2–3.3, Figs. 4–5) to one setting the paper
//! does not publish: the filter's noise and priors, or the simulated sensor's errors.
//!
//! ```text
//! cargo run --release -p paper --example ttc_sweep -- PARAM V1,V2,… [SEEDS] [DURATION_S] [CASES]
//! ```
//!
//! `PARAM` is one of the names matched in `set` below, each with what it changes: a
//! `FilterConfig` field (`zupt_sigma`, `accel_noise`, `gyro_noise`, `accel_bias_walk`,
//! `gyro_bias_walk`, `accel_bias_prior`, `gyro_bias_prior`, `tilt_prior`, in SI units but
//! °/√s and °/s where the field is an angle), `max_alignment_s`, an `ImuErrorModel` figure
//! multiplied by the value (`sim.accel_noise_density`, …, `sim.random` for all the random
//! errors at once), a true bias axis (`sim.gyro_bias_z`), the filter told the simulated
//! sensor's own figures (`matched`), the sensor made exactly the filter's model
//! (`consistent_constant`, `.gyro_noise`), the sample rate (`sim.rate_hz`), any of these on a simulation with the
//! turn-on biases alone (`noise_free.PARAM`) or on the experiment's earlier settings, the data
//! sheet's full error model at 200 Hz and `pednav process`'s filter (`datasheet.PARAM`), or
//! `none` for the experiment's own settings. `CASES` is a
//! comma list of `s1`…`s5` (schemes at 6 °/s) and `r0.6`, `r1`, `r6` (scheme 1 at that
//! rate); default all schemes. Each line: the median TTC over the seeds to 0.1 and 0.01 °/s
//! (and the range over the seeds), then the first time the filter's own 1σ of the z bias is
//! below 0.033, 0.01 and 0.0033 °/s on seed 1 (at rest the covariance hardly depends on the
//! seed: a noise-free measure of how fast the filter gains information), and the largest
//! final 1σ over the seeds. With `NEES=1` set, also the RMS over the seeds of the estimate's
//! error and of its 1σ at fixed times, for the first value (is the filter consistent?); with
//! `PER_SEED=1`, each case's TTCs to 0.1 and 0.01 °/s seed by seed.
//! `docs/paper-reproduction.md` reports the sweep.

use nav::rotation::Rotation;
use paper::convergence::{self, Convergence, median_ttc};
use paper::parallel;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn case(name: &str) -> Rotation {
    if let Some(n) = name.strip_prefix('s') {
        Rotation::scheme(n.parse().expect("scheme"), 6.0 * DEG).expect("scheme 1-5")
    } else if let Some(r) = name.strip_prefix('r') {
        Rotation::Continuous {
            rate_rad_s: r.parse::<f64>().expect("rate") * DEG,
        }
    } else {
        panic!("unknown case {name}")
    }
}

fn set(param: &str, v: f64, cfg: &mut nav::config::Config, sim: &mut nav::sim::SimConfig) {
    // `datasheet.PARAM`: PARAM on the experiment's settings before it was made consistent (the
    // data sheet's sensor with its bias walks and scale factors at 200 Hz, `pednav process`'s
    // filter), on which the study of docs/paper-reproduction.md was run.
    if let Some(inner) = param.strip_prefix("datasheet.") {
        sim.errors = nav::sim::ImuErrorModel {
            gyro_bias: sim.errors.gyro_bias,
            ..nav::sim::ImuErrorModel::default()
        };
        sim.rate_hz = 200.0;
        cfg.filter = nav::config::FilterConfig {
            gyro_bias_init: cfg.filter.gyro_bias_init,
            gyro_bias_calibrated: cfg.filter.gyro_bias_calibrated,
            ..nav::config::FilterConfig::default()
        };
        return set(inner, v, cfg, sim);
    }
    // `noise_free.PARAM`: PARAM on a simulation without noise, bias walks or scale factors,
    // the deterministic transient alone.
    if let Some(inner) = param.strip_prefix("noise_free.") {
        sim.errors = nav::sim::ImuErrorModel {
            accel_bias_sigma: sim.errors.accel_bias_sigma,
            gyro_bias_sigma: sim.errors.gyro_bias_sigma,
            accel_bias: sim.errors.accel_bias,
            gyro_bias: sim.errors.gyro_bias,
            ..nav::sim::ImuErrorModel::perfect()
        };
        return set(inner, v, cfg, sim);
    }
    let f = &mut cfg.filter;
    let e = &mut sim.errors;
    match param {
        "none" => {}
        "zupt_sigma" => f.zupt_sigma = v,
        "accel_noise" => f.accel_noise = v,
        "gyro_noise" => f.gyro_noise = v * DEG,
        "accel_bias_walk" => f.accel_bias_walk = v,
        "gyro_bias_walk" => f.gyro_bias_walk = v * DEG,
        "accel_bias_prior" => f.accel_bias_prior = v,
        // The start of a zeroed bias uses `gyro_bias_calibrated` on x and z and
        // `gyro_bias_prior` on the platform axis y.
        "gyro_bias_prior" => {
            f.gyro_bias_prior = v * DEG;
            f.gyro_bias_calibrated = v * DEG;
        }
        // The filter told the simulated sensor's own noise figures (the value is ignored).
        "matched" => {
            f.accel_noise = e.accel_noise_density;
            f.gyro_noise = e.gyro_noise_density;
            f.accel_bias_walk = e.accel_bias_random_walk;
            f.gyro_bias_walk = e.gyro_bias_random_walk;
        }
        "sim.accel_scale_factor_sigma" => e.accel_scale_factor_sigma *= v,
        "sim.gyro_scale_factor_sigma" => e.gyro_scale_factor_sigma *= v,
        "sim.scale_factor_sigma" => {
            e.accel_scale_factor_sigma *= v;
            e.gyro_scale_factor_sigma *= v;
        }
        // `matched` with the scale factors times the value.
        "matched.scale_factor_sigma" => {
            set("matched", v, cfg, sim);
            set("sim.scale_factor_sigma", v, cfg, sim);
        }
        // The simulated sensor's noise, bias walks and scale factors times the value (0: the
        // turn-on biases alone).
        "sim.random" => {
            e.accel_noise_density *= v;
            e.gyro_noise_density *= v;
            e.accel_bias_random_walk *= v;
            e.gyro_bias_random_walk *= v;
            e.accel_scale_factor_sigma *= v;
            e.gyro_scale_factor_sigma *= v;
        }
        // One axis of the true turn-on gyro bias [°/s] (the experiment's: 0.1, −0.1, 0.15).
        "sim.gyro_bias_x" | "sim.gyro_bias_z" => {
            let mut b = e.gyro_bias.expect("the experiment gives the bias");
            b[if param.ends_with('x') { 0 } else { 2 }] = v * DEG;
            e.gyro_bias = Some(b);
        }
        // A consistent filter: the simulated gyro noise raised to the filter's 0.05 °/√s,
        // the filter's gyro bias walk the value [°/s/√s].
        "consistent.gyro_bias_walk" => {
            e.gyro_noise_density = f.gyro_noise;
            f.gyro_bias_walk = v * DEG;
        }
        // The simulation exactly the filter's model, and the filter told its figures: white
        // noise at the data sheet's density, constant turn-on biases (no bias walk, no scale
        // factor), the filter's gyro bias walk the value [°/s/√s] and its accelerometer bias
        // walk 1e-6 m/s²/√s.
        "consistent_constant" => {
            e.accel_bias_random_walk = 0.0;
            e.gyro_bias_random_walk = 0.0;
            e.accel_scale_factor_sigma = 0.0;
            e.gyro_scale_factor_sigma = 0.0;
            f.accel_noise = e.accel_noise_density;
            f.gyro_noise = e.gyro_noise_density;
            f.accel_bias_walk = 1e-6;
            f.gyro_bias_walk = v * DEG;
        }
        // `consistent_constant` with the gyro white noise, in the sensor and the filter alike,
        // the value [°/√s] (the filter's gyro bias walk 1e-6 °/s/√s).
        "consistent_constant.gyro_noise" => {
            set("consistent_constant", 1e-6, cfg, sim);
            sim.errors.gyro_noise_density = v * DEG;
            cfg.filter.gyro_noise = v * DEG;
        }
        // The true turn-on gyro bias drawn per seed from the GX3-25's ±0.2 °/s (§3.1) as 1σ
        // instead of the experiment's fixed one (the value is ignored).
        "sim.drawn_gyro_bias" => e.gyro_bias = None,
        "max_alignment_s" => cfg.max_alignment_s = v,
        "sim.rate_hz" => sim.rate_hz = v,
        "tilt_prior" => f.tilt_prior = v * DEG,
        "sim.accel_noise_density" => e.accel_noise_density *= v,
        "sim.gyro_noise_density" => e.gyro_noise_density *= v,
        "sim.accel_bias_random_walk" => e.accel_bias_random_walk *= v,
        "sim.gyro_bias_random_walk" => e.gyro_bias_random_walk *= v,
        _ => panic!("unknown parameter {param}"),
    }
}

/// First time the z-bias 1σ is below `level` [s].
fn sigma_time(run: &Convergence, level: f64) -> Option<f64> {
    run.series.iter().find(|p| p.sigma < level).map(|p| p.t)
}

fn show(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.0}"))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let param = args.first().map_or("none", String::as_str).to_string();
    let values: Vec<f64> = args
        .get(1)
        .map_or("0".into(), String::clone)
        .split(',')
        .map(|v| v.parse().expect("value"))
        .collect();
    let seeds: u64 = args.get(2).map_or(8, |s| s.parse().expect("seeds"));
    let duration_s: f64 = args.get(3).map_or(1800.0, |s| s.parse().expect("duration"));
    let cases: Vec<String> = args
        .get(4)
        .map_or("s1,s2,s3,s4,s5".into(), String::clone)
        .split(',')
        .map(String::from)
        .collect();
    let setup = convergence::Setup {
        duration_s,
        seeds: seeds as u32,
        ..convergence::Setup::default()
    };
    let jobs: Vec<(usize, usize, u64)> = (0..values.len())
        .flat_map(|v| (0..cases.len()).flat_map(move |c| (1..=seeds).map(move |s| (v, c, s))))
        .collect();
    let runs: Vec<Convergence> = parallel(&jobs, |&(v, c, seed)| {
        let rotation = case(&cases[c]);
        let mut sim = convergence::simulation(&setup, rotation, seed);
        let mut cfg = convergence::filter(&setup, rotation);
        set(&param, values[v], &mut cfg, &mut sim);
        convergence::run_with(&setup, &sim, cfg).expect("run")
    });
    let done: Vec<(usize, Convergence)> = runs.into_iter().enumerate().collect();
    if std::env::var_os("NEES").is_some() {
        for (c, name) in cases.iter().enumerate() {
            let rs: Vec<&Convergence> = done
                .iter()
                .filter(|(i, _)| jobs[*i].1 == c && jobs[*i].0 == 0)
                .map(|(_, r)| r)
                .collect();
            let mut line = format!("{name}:");
            for t in [10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1200.0] {
                let (mut n, mut e2, mut s2) = (0.0, 0.0, 0.0);
                for r in &rs {
                    if let Some(p) = r.series.iter().find(|p| p.t >= t) {
                        let e = p.estimate - p.truth;
                        n += 1.0;
                        e2 += e * e;
                        s2 += p.sigma * p.sigma;
                    }
                }
                line += &format!(
                    "  t={t:.0}: rms err {:.4} rms σ {:.4} °/s",
                    (e2 / n).sqrt() / DEG,
                    (s2 / n).sqrt() / DEG
                );
            }
            println!("{line}");
        }
    }
    // `PER_SEED=1`: each case's TTCs to 0.1 and 0.01 °/s seed by seed (-1 for never), so that the
    // medians of disjoint blocks of seeds can be compared (is an ordering robust to the seeds?).
    if std::env::var_os("PER_SEED").is_some() {
        for (v, value) in values.iter().enumerate() {
            for (c, name) in cases.iter().enumerate() {
                for (k, tol) in ["0.1", "0.01"].iter().enumerate() {
                    let ttcs: Vec<String> = done
                        .iter()
                        .filter(|(i, _)| jobs[*i].0 == v && jobs[*i].1 == c)
                        .map(|(_, r)| r.ttc_s[k].map_or("-1".into(), |t| format!("{t:.1}")))
                        .collect();
                    println!("per-seed{tol} {value} {name} {}", ttcs.join(","));
                }
            }
        }
    }
    println!(
        "| {param} | case | TTC 0.1 °/s [s] | TTC 0.01 °/s [s] (min–max) | 1σ < 0.033 °/s [s] | 1σ < 0.01 °/s [s] | 1σ < 0.0033 °/s [s] | final 1σ [°/s] |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (v, value) in values.iter().enumerate() {
        for (c, name) in cases.iter().enumerate() {
            let runs: Vec<&Convergence> = done
                .iter()
                .filter(|(i, _)| jobs[*i].0 == v && jobs[*i].1 == c)
                .map(|(_, r)| r)
                .collect();
            let ttc = |k: usize| median_ttc(&runs.iter().map(|r| r.ttc_s[k]).collect::<Vec<_>>());
            let all: Vec<f64> = runs
                .iter()
                .map(|r| r.ttc_s[1].unwrap_or(f64::INFINITY))
                .collect();
            let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = all.iter().copied().fold(0.0, f64::max);
            let final_sigma = runs.iter().map(|r| r.final_sigma_rad_s).fold(0.0, f64::max);
            println!(
                "| {value} | {name} | {} | {} ({}–{}) | {} | {} | {} | {:.4} |",
                show(ttc(0)),
                show(ttc(1)),
                show(lo.is_finite().then_some(lo)),
                show(hi.is_finite().then_some(hi)),
                show(sigma_time(runs[0], 0.1 * DEG / 3.0)),
                show(sigma_time(runs[0], 0.01 * DEG)),
                show(sigma_time(runs[0], 0.01 * DEG / 3.0)),
                final_sigma / DEG
            );
        }
    }
}
