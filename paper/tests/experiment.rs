//! The paper's orderings, checked on the experiments of the `paper` crate (shortened where
//! that cannot change the figures checked). Each ordering is an assertion helper with a
//! test that feeds it the broken ordering and sees it fail, so none of them can pass
//! vacuously.

use nav::config::GyroBiasInit;
use nav::rotation::Rotation;
use paper::convergence::{self, Convergence, median_ttc};
use paper::heading::{self, Case};
use paper::walks::{self, Method, Row, reduction_percent};

/// The stationary runs of the experiments, whole: a TTC is the last time the error left the
/// band, and some seeds leave it after 1000 s (scheme 4 to 0.01 °/s), so a shorter run would
/// change the TTCs checked. At 100 Hz they take about half a minute on two cores.
fn experiment() -> convergence::Setup {
    convergence::Setup::default()
}

/// The filter's 1σ needs no more than 600 s (it stays below 0.01 °/s from at most 300 s on,
/// scheme 5 included; seen: `pednav experiment schemes`).
const SHORT_S: f64 = 600.0;

/// Every seed of every rotation, on two threads.
fn run_all(setup: &convergence::Setup, rotations: &[Rotation]) -> Vec<Vec<Convergence>> {
    let jobs: Vec<(usize, u64)> = (0..rotations.len())
        .flat_map(|c| (1..=u64::from(setup.seeds)).map(move |s| (c, s)))
        .collect();
    let half = jobs.len().div_ceil(2);
    let done: Vec<(usize, Convergence)> = std::thread::scope(|s| {
        let workers: Vec<_> = jobs
            .chunks(half.max(1))
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|&(c, seed)| {
                            let r = convergence::run_case(setup, rotations[c], seed)
                                .expect("stationary run");
                            (c, r)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("worker"))
            .collect()
    });
    let mut by_case = vec![Vec::new(); rotations.len()];
    for (c, r) in done {
        by_case[c].push(r);
    }
    by_case
}

fn medians(runs: &[Convergence]) -> [Option<f64>; 2] {
    [0, 1].map(|k| median_ttc(&runs.iter().map(|r| r.ttc_s[k]).collect::<Vec<_>>()))
}

fn time(t: Option<f64>) -> f64 {
    t.unwrap_or(f64::INFINITY)
}

/// Fig. 4's ordering, fastest rate first: `ttc` is for 6, 1 and 0.6 °/s.
fn assert_faster_rates_converge_sooner(what: &str, ttc: [Option<f64>; 3]) {
    let [fast, mid, slow] = ttc.map(time);
    assert!(
        fast < mid && mid < slow,
        "{what}: TTC(6 °/s) {fast} s, TTC(1 °/s) {mid} s, TTC(0.6 °/s) {slow} s"
    );
}

#[test]
#[should_panic(expected = "TTC(6 °/s)")]
fn the_rate_ordering_check_fails_when_the_order_breaks() {
    assert_faster_rates_converge_sooner("broken", [Some(20.0), Some(10.0), Some(30.0)]);
}

/// What holds of the rates to 0.01 °/s: 0.6 °/s is the slowest (6 and 1 °/s tie within the
/// seeds' spread, docs/paper-reproduction.md). `ttc` is for 6, 1 and 0.6 °/s.
fn assert_slowest_rate_converges_last(ttc: [Option<f64>; 3]) {
    let [fast, mid, slow] = ttc.map(time);
    assert!(
        fast < slow && mid < slow,
        "0.01 °/s: TTC(0.6 °/s) {slow} s not after TTC(6 °/s) {fast} s and TTC(1 °/s) {mid} s"
    );
}

#[test]
#[should_panic(expected = "not after")]
fn the_slowest_rate_check_fails_when_0_6_is_not_last() {
    assert_slowest_rate_converges_last([Some(120.0), Some(160.0), Some(150.0)]);
}

/// §3.2, Fig. 4: the faster the platform turns, the sooner the z bias converges to 0.1 °/s
/// (the paper's tolerance for the rates), on the medians of the experiment's seeds; to
/// 0.01 °/s the slowest rate is the last.
#[test]
#[ignore = "slow paper experiment (~40 s of both cores): `cargo test --workspace --release --locked -- --ignored`"]
fn faster_rotation_converges_sooner() {
    let setup = experiment();
    let rates: Vec<Rotation> = convergence::rate_cases().into_iter().rev().collect();
    assert_eq!(rates[0].rate(), Some(6f64.to_radians()));
    let runs = run_all(&setup, &rates);
    assert_eq!(runs[0].len(), setup.seeds as usize);
    let med = [0, 1, 2].map(|c| medians(&runs[c])[0]);
    assert_faster_rates_converge_sooner("0.1 °/s, median", med);
    assert_slowest_rate_converges_last([0, 1, 2].map(|c| medians(&runs[c])[1]));
}

/// Fig. 5's other orderings: schemes 1, 2 and 3 close to each other, and the 45°
/// scheme 5 the slowest. "Close" is measured against the gap to scheme 5: their spread is
/// under a quarter of it. `ttc` is the median TTC to 0.01 °/s of schemes 1 to 5.
fn assert_schemes_1_to_3_close_and_5_slowest(ttc: [Option<f64>; 5]) {
    let t = ttc.map(time);
    let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
    for (n, x) in t.iter().enumerate().take(4) {
        assert!(
            *x < t[4],
            "scheme {} ({x} s) not faster than scheme 5 ({} s)",
            n + 1,
            t[4]
        );
    }
    assert!(
        hi - lo < 0.25 * (t[4] - hi),
        "schemes 1–3 not close: {lo}–{hi} s against scheme 5's {} s",
        t[4]
    );
}

#[test]
#[should_panic(expected = "not faster than scheme 5")]
fn the_scheme_5_check_fails_when_scheme_5_is_not_slowest() {
    let t = [Some(30.0), Some(30.0), Some(28.0), Some(400.0), Some(200.0)];
    assert_schemes_1_to_3_close_and_5_slowest(t);
}

#[test]
#[should_panic(expected = "not close")]
fn the_closeness_check_fails_when_schemes_1_to_3_spread() {
    let t = [Some(30.0), Some(30.0), Some(120.0), Some(30.0), Some(200.0)];
    assert_schemes_1_to_3_close_and_5_slowest(t);
}

/// The paper's remaining claim of Fig. 5: scheme 4 (90°) slower than schemes 1–3 (§3.3:
/// about 300 s against 100 s).
fn assert_scheme_4_slower_than_1_to_3(ttc: [Option<f64>; 5]) {
    let t = ttc.map(time);
    for n in 0..3 {
        assert!(
            t[n] < t[3],
            "scheme {} ({} s) not faster than scheme 4 ({} s)",
            n + 1,
            t[n],
            t[3]
        );
    }
}

/// The experiment's median TTCs to 0.01 °/s for schemes 1 to 5, run once for the tests that
/// check them.
fn scheme_medians() -> [Option<f64>; 5] {
    static MEDIANS: std::sync::OnceLock<[Option<f64>; 5]> = std::sync::OnceLock::new();
    *MEDIANS.get_or_init(|| {
        let rotations: Vec<Rotation> = convergence::scheme_cases()
            .into_iter()
            .map(|(_, r)| r)
            .collect();
        let runs = run_all(&experiment(), &rotations);
        [0, 1, 2, 3, 4].map(|c| medians(&runs[c])[1])
    })
}

/// §3.3, Fig. 5, to 0.01 °/s (its tolerance there), on the medians.
#[test]
#[ignore = "slow paper experiment (~40 s of both cores): `cargo test --workspace --release --locked -- --ignored`"]
fn schemes_1_to_3_are_close_and_scheme_5_is_slowest() {
    assert_schemes_1_to_3_close_and_5_slowest(scheme_medians());
}

/// §3.3, Fig. 5: scheme 4 slower than schemes 1–3, on the medians. It holds in the consistent
/// simulation with the gyro noise that gives the paper's time scale, not at the data sheet's
/// (docs/paper-reproduction.md, "Scheme 4").
#[test]
#[ignore = "slow paper experiment (~40 s of both cores): `cargo test --workspace --release --locked -- --ignored`"]
fn scheme_4_is_slower_than_schemes_1_to_3() {
    assert_scheme_4_slower_than_1_to_3(scheme_medians());
}

#[test]
#[should_panic(expected = "not faster than scheme 4")]
fn the_scheme_4_check_fails_when_scheme_4_is_fast() {
    assert_scheme_4_slower_than_1_to_3([Some(30.0), Some(30.0), Some(26.0), Some(22.0), None]);
}

/// Where the paper's Fig. 5 ordering does show here: in the filter's own 1σ of the z bias,
/// the time from which it stays below 0.01 °/s. Schemes 1–3 alike (their spread under a
/// quarter of the gap to scheme 4), each faster than scheme 4, and 4 faster than 5. `t` is that
/// time for schemes 1 to 5. This is not the paper's TTC, which the test above checks: it is
/// the information the rotation gives, whatever the noise drawn, and it shows the ordering
/// at every setting swept (docs/paper-reproduction.md, the scheme-4 study).
fn assert_sigma_orders_the_schemes(t: [Option<f64>; 5]) {
    let t = t.map(time);
    let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
    assert!(
        hi < t[3] && hi - lo < 0.25 * (t[3] - hi),
        "1σ: schemes 1–3 ({lo}–{hi} s) not close and faster than scheme 4 ({} s)",
        t[3]
    );
    assert!(
        t[3] < t[4],
        "1σ: scheme 4 ({} s) not faster than scheme 5 ({} s)",
        t[3],
        t[4]
    );
}

#[test]
#[should_panic(expected = "not close and faster than scheme 4")]
fn the_sigma_check_fails_when_scheme_4_is_as_fast() {
    assert_sigma_orders_the_schemes([Some(60.0), Some(60.0), Some(58.0), Some(62.0), None]);
}

#[test]
#[should_panic(expected = "not faster than scheme 5")]
fn the_sigma_check_fails_when_scheme_5_is_faster() {
    assert_sigma_orders_the_schemes([Some(60.0), Some(60.0), Some(58.0), Some(140.0), Some(100.0)]);
}

/// §3.3, Fig. 5's ordering in the filter's 1σ. One seed suffices (at rest the covariance
/// hardly depends on the noise: seed 1 gives the medians of seeds 1–32, 74, 74, 74, 116 and
/// 296 s), and a 600 s run holds them all with the 100 s hold.
#[test]
#[ignore = "slow paper experiment (~40 s of both cores): `cargo test --workspace --release --locked -- --ignored`"]
fn the_filter_sigma_orders_the_schemes_as_the_paper() {
    let setup = convergence::Setup {
        seeds: 1,
        duration_s: SHORT_S,
        ..convergence::Setup::default()
    };
    let rotations: Vec<Rotation> = convergence::scheme_cases()
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    let runs = run_all(&setup, &rotations);
    assert_sigma_orders_the_schemes([0, 1, 2, 3, 4].map(|c| runs[c][0].sigma_below_s[1]));
}

/// Table 1's claim (§4): the RIMU's max HPE is smaller in every trial and its mean is at least
/// `MIN_REDUCTION_PERCENT` below the fixed IMU's. `pairs` are (RIMU, fixed) max HPE per trial.
const MIN_REDUCTION_PERCENT: f64 = 80.0; // the target; the paper reports > 85 %
fn assert_rimu_better(pairs: &[(f64, f64)]) {
    for (i, (r, f)) in pairs.iter().enumerate() {
        assert!(r < f, "trial {}: RIMU max HPE {r} m, fixed {f} m", i + 1);
    }
    let n = pairs.len() as f64;
    let rimu = pairs.iter().map(|p| p.0).sum::<f64>() / n;
    let fixed = pairs.iter().map(|p| p.1).sum::<f64>() / n;
    let red = reduction_percent(rimu, fixed);
    assert!(
        red >= MIN_REDUCTION_PERCENT,
        "mean max HPE reduced by only {red:.1} % (RIMU {rimu} m, fixed {fixed} m)"
    );
}

#[test]
#[should_panic(expected = "trial 2")]
fn the_walk_check_fails_when_a_fixed_walk_wins() {
    assert_rimu_better(&[(0.2, 2.0), (1.0, 0.9), (0.1, 3.0)]);
}

#[test]
#[should_panic(expected = "reduced by only")]
fn the_walk_check_fails_below_the_reduction() {
    assert_rimu_better(&[(0.5, 1.0), (0.5, 1.0), (0.5, 1.0)]);
}

/// The walks experiment itself (three trials of ten rounds: it takes a few seconds).
#[test]
#[ignore = "slow paper experiment (~40 s of both cores): `cargo test --workspace --release --locked -- --ignored`"]
fn rimu_beats_the_fixed_imu_on_every_office_walk() {
    let setup = walks::Setup::default();
    let results: Vec<(u32, f64, f64)> = std::thread::scope(|s| {
        let workers: Vec<_> = (1..=setup.trials)
            .map(|t| {
                let setup = &setup;
                s.spawn(move || {
                    let hpe = |m| {
                        walks::run_trial(setup, t, m)
                            .expect("walk")
                            .reference
                            .max_hpe_m
                    };
                    (t, hpe(Method::Rimu), hpe(Method::Fixed))
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("worker"))
            .collect()
    });
    let pairs: Vec<(f64, f64)> = results.iter().map(|&(_, r, f)| (r, f)).collect();
    assert_rimu_better(&pairs);
}

/// Table 1's columns are what the paper tabulates, and the paper's "maximum HPE" is computed
/// from the mean rows' maximum PEs (§4: 1.6 and 1.1 m give 1.9 m).
#[test]
fn the_paper_max_hpe_is_that_of_the_mean_max_pe() {
    let row = Row {
        max_pe_north_m: 1.6,
        max_pe_east_m: 1.1,
        ..Row::default()
    };
    assert!((row.paper_max_hpe_m() - 1.94).abs() < 0.01);
    let fixed = Row {
        max_pe_north_m: 9.5,
        max_pe_east_m: 9.1,
        ..Row::default()
    };
    // The paper's "more than 85 %".
    let red = reduction_percent(row.paper_max_hpe_m(), fixed.paper_max_hpe_m());
    assert!(red > 85.0, "{red}");
}

/// §4: with the z bias zeroed, a fixed IMU's heading drifts during the 20 s before the walk by
/// about bias × 20 s, and the turning IMU's much less (it observes the bias within seconds);
/// and a fixed IMU's bias started from the alignment's mean ends far nearer the truth than
/// one started at zero. Three rounds: the start heading does not depend on the walk's length,
/// and the fixed IMU's drift from a zeroed bias is metres within minutes.
#[test]
fn a_zeroed_bias_drifts_the_fixed_heading_before_the_walk() {
    // The rotating IMU's heading at the first step within a fifth of the fixed one's: seen
    // 0.02–0.36° against 2.9–5.4° over three trials.
    const RIMU_FRACTION: f64 = 0.2;
    // The standstill start at least halves the final error of the zero start: seen 5×.
    const START_GAIN: f64 = 2.0;
    let setup = walks::Setup {
        rounds: 3,
        ..walks::Setup::default()
    };
    let case = |method, bias_start| Case {
        method,
        bias_start,
        standstill_s: 20.0,
        alignment_s: 1.0,
    };
    for trial in 1..=setup.trials {
        let run = |c: Case| heading::run_case(&setup, &c, trial).expect("walk");
        let fixed_zero = run(case(Method::Fixed, GyroBiasInit::Zero));
        let rimu_zero = run(case(Method::Rimu, GyroBiasInit::Zero));
        let fixed_mean = run(case(Method::Fixed, GyroBiasInit::Standstill));
        let (f, r) = (
            fixed_zero.start_heading_error_rad.abs(),
            rimu_zero.start_heading_error_rad.abs(),
        );
        assert!(
            r < RIMU_FRACTION * f,
            "trial {trial}: start heading error RIMU {}°, fixed {}°",
            r.to_degrees(),
            f.to_degrees()
        );
        assert!(
            fixed_mean.final_position_error_m * START_GAIN < fixed_zero.final_position_error_m,
            "trial {trial}: fixed final error {} m from the mean, {} m from zero",
            fixed_mean.final_position_error_m,
            fixed_zero.final_position_error_m
        );
    }
}
