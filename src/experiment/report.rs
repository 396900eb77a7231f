//! The Markdown reports and SVG figures of `pednav experiment … --out DIR`, with the paper's
//! published figures beside ours. What is compared is computed from the results here (an
//! ordering "holds" only if the numbers say so); nothing in a report is typed in by hand but
//! the paper's own numbers.

use super::data::{HeadingOut, RatesOut, SchemesOut, TtcOut, WalksOut};
use super::svg::{self, Line, PALETTE, Panel};
use nav::experiment::convergence::Convergence;
use nav::experiment::walks::{Method, WalkResult};
use std::fmt::Write;

pub const RATES_FIGURE: &str = "fig4-rates.svg";
pub const SCHEMES_FIGURE: &str = "fig5-schemes.svg";
pub const BIAS_FIGURE: &str = "fig6-z-bias.svg";
pub const TABLE_FIGURE: &str = "table1-max-hpe.svg";
pub const HEADING_FIGURE: &str = "heading-init.svg";

pub fn tracks_figure_name(trial: u32) -> String {
    format!("fig7-tracks-trial-{trial}.svg")
}

/// The paper's TTCs read from its text (§3.2: to 0.1 °/s; §3.3: to 0.01 °/s) [s].
const PAPER_RATE_TTC_0_1: [(f64, f64); 3] = [(0.6, 750.0), (1.0, 250.0), (6.0, 100.0)];
const PAPER_SCHEME_TTC_0_01: [(u8, f64); 5] =
    [(1, 100.0), (2, 100.0), (3, 100.0), (4, 300.0), (5, 1000.0)];

/// Table 1's MEAN rows: duration [min], distance, max PE N, E, RPE [m], mean HPE [m]; and
/// §4's maximum HPE of them [m].
const PAPER_MEAN_FIXED: [f64; 6] = [13.5, 469.8, 9.5, 9.10, 7.50, 3.50];
const PAPER_MEAN_RIMU: [f64; 6] = [13.4, 458.3, 1.6, 1.10, 0.74, 1.00];
const PAPER_MAX_HPE: (f64, f64) = (1.9, 13.2);

fn secs(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.0}"))
}

fn list(v: &[Option<f64>]) -> String {
    v.iter().map(|t| secs(*t)).collect::<Vec<_>>().join(", ")
}

fn max_f(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

/// `a < b` with "never" as the longest time.
fn faster(a: Option<f64>, b: Option<f64>) -> bool {
    a.unwrap_or(f64::INFINITY) < b.unwrap_or(f64::INFINITY)
}

fn verdict(ok: bool) -> &'static str {
    if ok { "**holds**" } else { "**does not hold**" }
}

fn setup_text(out: &super::data::ConvergenceSetupOut) -> String {
    format!(
        "A stationary IMU (the 3DM-GX3-25 error model, true gyro bias [{:.2}, {:.2}, {:.2}] °/s) \
         on a platform turning from the first sample, {:.0} s at {:.0} Hz, corrected by \
         zero-velocity updates alone; the filter knows the scheme and starts its gyro bias at \
         {} with 1σ = {:.1} °/s. TTC: from the first sample until the z-bias estimate is within \
         the tolerance of the true (wandering) bias and stays there to the end, held at least \
         {:.0} s. Each case is run with seeds 1–{} (the same biases, different noise); the table \
         gives the median and each seed.\n\n",
        out.gyro_bias_deg_s[0],
        out.gyro_bias_deg_s[1],
        out.gyro_bias_deg_s[2],
        out.duration_s,
        out.sample_rate_hz,
        out.gyro_bias_start,
        out.gyro_bias_start_sigma_deg_s,
        out.min_hold_s,
        out.seeds
    )
}

pub fn rates_markdown(out: &RatesOut) -> String {
    let mut md =
        String::from("# Rotation rate and the z-gyro bias at rest (paper §3.2, Fig. 4)\n\n");
    let _ = write!(
        md,
        "Made by `pednav experiment rates --seeds {} --duration-s {} --out DIR`.\n\n",
        out.setup.seeds, out.setup.duration_s
    );
    md += &setup_text(&out.setup);
    md += "| rate [°/s] | TTC 0.1 °/s, ours [s] | paper [s] | TTC 0.01 °/s, ours [s] | per seed, 0.1 °/s | per seed, 0.01 °/s | max final 1σ [°/s] |\n";
    md += "|---|---|---|---|---|---|---|\n";
    for r in &out.rates {
        let paper = PAPER_RATE_TTC_0_1
            .iter()
            .find(|(rate, _)| (rate - r.rate_deg_s).abs() < 1e-9)
            .map_or("–".into(), |(_, t)| format!("≈ {t:.0}"));
        let _ = writeln!(
            md,
            "| {} | {} | {paper} | {} | {} | {} | {:.4} |",
            r.rate_deg_s,
            secs(r.ttc_0_1_s),
            secs(r.ttc_0_01_s),
            list(&r.ttc_0_1_s_per_seed),
            list(&r.ttc_0_01_s_per_seed),
            max_f(&r.final_sigma_deg_s_per_seed)
        );
    }
    let by = |rate: f64| {
        out.rates
            .iter()
            .find(|r| (r.rate_deg_s - rate).abs() < 1e-9)
    };
    if let (Some(slow), Some(mid), Some(fast)) = (by(0.6), by(1.0), by(6.0)) {
        let order =
            |f: fn(&TtcOut) -> Option<f64>| faster(f(fast), f(mid)) && faster(f(mid), f(slow));
        let _ = write!(
            md,
            "\nThe paper's ordering TTC(6 °/s) < TTC(1 °/s) < TTC(0.6 °/s), on the medians: to \
             0.1 °/s (the tolerance of §3.2) it {}; to 0.01 °/s it {}.\n",
            verdict(order(|r| r.ttc_0_1_s)),
            verdict(order(|r| r.ttc_0_01_s))
        );
    }
    let _ = write!(
        md,
        "\n![z-gyro bias at rest for each rate]({RATES_FIGURE})\n"
    );
    md
}

pub fn schemes_markdown(out: &SchemesOut) -> String {
    let mut md =
        String::from("# Rotation scheme and the z-gyro bias at rest (paper §3.3, Fig. 5)\n\n");
    let _ = write!(
        md,
        "Made by `pednav experiment schemes --seeds {} --duration-s {} --out DIR`.\n\n",
        out.setup.seeds, out.setup.duration_s
    );
    md += &setup_text(&out.setup);
    md += "| scheme | rotation | TTC 0.01 °/s, ours [s] | paper [s] | TTC 0.1 °/s, ours [s] | per seed, 0.01 °/s | per seed, 0.1 °/s | max final 1σ [°/s] |\n";
    md += "|---|---|---|---|---|---|---|---|\n";
    for s in &out.schemes {
        let n = s.scheme.unwrap_or(0);
        let paper = PAPER_SCHEME_TTC_0_01
            .iter()
            .find(|(k, _)| *k == n)
            .map_or("–".into(), |(_, t)| format!("≈ {t:.0}"));
        let rotation = match s.span_deg.flatten() {
            Some(span) => format!("{span:.0}° back and forth, {} °/s", s.rate_deg_s),
            None => format!("continuous, {} °/s", s.rate_deg_s),
        };
        let _ = writeln!(
            md,
            "| {n} | {rotation} | {} | {paper} | {} | {} | {} | {:.4} |",
            secs(s.ttc_0_01_s),
            secs(s.ttc_0_1_s),
            list(&s.ttc_0_01_s_per_seed),
            list(&s.ttc_0_1_s_per_seed),
            max_f(&s.final_sigma_deg_s_per_seed)
        );
    }
    let ttc = |n: u8| {
        out.schemes
            .iter()
            .find(|s| s.scheme == Some(n))
            .and_then(|s| s.ttc_0_01_s)
    };
    let (t123, t4, t5) = ([ttc(1), ttc(2), ttc(3)], ttc(4), ttc(5));
    let all_faster = |a: &[Option<f64>], b: Option<f64>| a.iter().all(|x| faster(*x, b));
    let _ = write!(
        md,
        "\nThe paper's ordering on the medians to 0.01 °/s (its tolerance in §3.3): schemes 1, 2 \
         and 3 faster than 4 {}; 4 faster than 5 {}; 1, 2 and 3 faster than 5 {}.\n",
        verdict(all_faster(&t123, t4)),
        verdict(faster(t4, t5)),
        verdict(all_faster(&t123, t5)),
    );
    let _ = write!(
        md,
        "\n![z-gyro bias at rest for each scheme]({SCHEMES_FIGURE})\n"
    );
    md
}

/// Two panels: the estimates over the first minutes, and every run's error over the whole
/// run with the 0.01 °/s band.
fn convergence_figure(
    title: &str,
    runs: &[Vec<Convergence>],
    label: impl Fn(usize) -> String,
) -> String {
    let mut estimates = Vec::new();
    let mut errors = Vec::new();
    let mut truth = None;
    for (i, case) in runs.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let Some(first) = case.first() else { continue };
        estimates.push(Line::new(
            label(i),
            color,
            first
                .series
                .iter()
                .map(|p| (p.t, p.estimate.to_degrees()))
                .collect(),
        ));
        errors.push(Line::new(
            label(i),
            color,
            first
                .series
                .iter()
                .map(|p| (p.t, (p.estimate - p.truth).to_degrees()))
                .collect(),
        ));
        truth.get_or_insert_with(|| {
            first
                .series
                .iter()
                .map(|p| (p.t, p.truth.to_degrees()))
                .collect::<Vec<_>>()
        });
    }
    if let Some(t) = truth {
        estimates.push(Line::new("truth", PALETTE[6], t).dashed().width(1.0));
    }
    let seed = runs.first().and_then(|c| c.first()).map_or(0, |r| r.seed);
    let duration = runs
        .iter()
        .flatten()
        .map(|r| r.duration_s)
        .fold(0.0, f64::max);
    let panels = [
        Panel {
            title: format!("z-gyro bias estimate, first 300 s (seed {seed})"),
            x_label: "time [s]".into(),
            y_label: "z-gyro bias [°/s]".into(),
            x_range: Some((0.0, 300.0_f64.min(duration.max(1.0)))),
            y_range: Some((-0.05, 0.25)),
            lines: estimates,
            bands: vec![(0.05, 0.25, "within 0.1 °/s of 0.15 °/s".into())],
            ..Panel::default()
        },
        Panel {
            title: format!("estimate − truth, whole run, seed {seed} (band: ±0.01 °/s)"),
            x_label: "time [s]".into(),
            y_label: "error [°/s]".into(),
            x_range: Some((0.0, duration.max(1.0))),
            y_range: Some((-0.03, 0.03)),
            lines: errors,
            bands: vec![(-0.01, 0.01, "±0.01 °/s".into())],
            ..Panel::default()
        },
    ];
    svg::figure(title, &panels, 1)
}

pub fn rates_figure(runs: &[Vec<Convergence>]) -> String {
    convergence_figure(
        "Fig. 4 analogue: z-gyro bias at rest, continuous rotation",
        runs,
        |i| {
            runs[i]
                .first()
                .and_then(|r| r.rotation.rate())
                .map_or("?".into(), |r| format!("{:.1} °/s", r.to_degrees()))
        },
    )
}

pub fn schemes_figure(runs: &[Vec<Convergence>]) -> String {
    convergence_figure(
        "Fig. 5 analogue: z-gyro bias at rest, schemes 1–5 at 6 °/s",
        runs,
        |i| format!("scheme {}", i + 1),
    )
}

pub fn walks_markdown(out: &WalksOut) -> String {
    let s = &out.setup;
    let mut md = String::from("# RIMU against a fixed IMU on office walks (paper §4, Table 1)\n\n");
    let _ = write!(
        md,
        "Made by `pednav experiment walks --trials {} --out DIR`. Each trial is one simulated \
         unit (seed = trial) walked {} rounds of a {} m × {} m office ({} m strides, {} s stance, \
         {} s swing) after a {} s standstill, once with the IMU turning ({}) and once fixed; \
         both filters are `pednav process`'s (gyro bias from the standstill mean, smoothing {}), \
         compared with the true track at every sample.\n\n",
        s.trials,
        s.rounds,
        s.office_m[0],
        s.office_m[1],
        s.stride_m,
        s.stance_s,
        s.swing_s,
        s.standstill_s,
        s.rimu,
        if s.smoothing { "on" } else { "off" }
    );
    md += "| trial | method | duration [min] | distance [m] | max PE N [m] | max PE E [m] | RPE [m] | RPE [%] | mean HPE [m] | max HPE [m] |\n";
    md += "|---|---|---|---|---|---|---|---|---|---|\n";
    for t in &out.trials {
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2} | {:.2} |",
            t.trial,
            t.method,
            t.duration_s / 60.0,
            t.distance_m,
            t.max_pe_north_m,
            t.max_pe_east_m,
            t.rpe_m,
            t.rpe_percent.unwrap_or(f64::NAN),
            t.mean_hpe_m,
            t.max_hpe_m
        );
    }
    for (name, m) in [("fixed", &out.mean.fixed), ("rimu", &out.mean.rimu)] {
        let _ = writeln!(
            md,
            "| **mean** | {name} | {:.1} | {:.1} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2} | {:.2} |",
            m.duration_s / 60.0,
            m.distance_m,
            m.max_pe_north_m,
            m.max_pe_east_m,
            m.rpe_m,
            m.rpe_percent,
            m.mean_hpe_m,
            m.max_hpe_m
        );
    }
    for (name, p) in [("No-RIMU", PAPER_MEAN_FIXED), ("RIMU", PAPER_MEAN_RIMU)] {
        let _ = writeln!(
            md,
            "| paper mean | {name} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | – |",
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            100.0 * p[4] / p[1],
            p[5]
        );
    }
    let _ = write!(
        md,
        "\nMean max HPE: RIMU {:.2} m, fixed {:.2} m, a reduction of **{:.1} %** (per trial: {}). \
         With the paper's definition (§4: √(max PE N² + max PE E²) of the mean rows): RIMU {:.2} m, \
         fixed {:.2} m, **{:.1} %**; the paper: {} m and {} m, \"more than 85 %\". The RIMU's max \
         HPE is the smaller in every trial: {}.\n",
        out.mean.rimu.max_hpe_m,
        out.mean.fixed.max_hpe_m,
        out.max_hpe_reduction_percent,
        out.max_hpe_reduction_percent_per_trial
            .iter()
            .map(|r| format!("{r:.1} %"))
            .collect::<Vec<_>>()
            .join(", "),
        out.mean.rimu.paper_max_hpe_m,
        out.mean.fixed.paper_max_hpe_m,
        out.paper_max_hpe_reduction_percent,
        PAPER_MAX_HPE.0,
        PAPER_MAX_HPE.1,
        if out.rimu_smaller_max_hpe_in_every_trial {
            "yes"
        } else {
            "**no**"
        }
    );
    md += "\n| trial | method | final z-bias estimate [°/s] | true [°/s] | 1σ [°/s] |\n|---|---|---|---|---|\n";
    for t in &out.trials {
        let _ = writeln!(
            md,
            "| {} | {} | {:+.4} | {:+.4} | {:.4} |",
            t.trial,
            t.method,
            t.gyro_bias_deg_s[2],
            t.true_gyro_bias_deg_s[2],
            t.gyro_bias_sigma_deg_s[2]
        );
    }
    let _ = write!(
        md,
        "\n![max HPE per trial]({TABLE_FIGURE})\n\n![z-gyro bias during the walks]({BIAS_FIGURE})\n"
    );
    for t in 1..=s.trials {
        let _ = write!(md, "\n![tracks of trial {t}]({})\n", tracks_figure_name(t));
    }
    md
}

pub fn walks_figures(out: &WalksOut, results: &[WalkResult]) -> Vec<(String, String)> {
    let mut figures = Vec::new();
    let find = |t: u32, m: Method| results.iter().find(|r| r.trial == t && r.method == m);
    // Table 1's max HPE as bars, trial by trial and on average.
    let mut categories: Vec<String> = (1..=out.setup.trials)
        .map(|t| format!("trial {t}"))
        .collect();
    categories.push("mean".into());
    let column = |m: Method, mean: f64| {
        let mut v: Vec<f64> = (1..=out.setup.trials)
            .map(|t| find(t, m).map_or(f64::NAN, |r| r.reference.max_hpe_m))
            .collect();
        v.push(mean);
        v
    };
    figures.push((
        TABLE_FIGURE.to_string(),
        svg::bars(
            "Table 1 analogue: max HPE, RIMU against fixed",
            "max HPE [m]",
            &categories,
            &[
                (
                    "RIMU (scheme 2)".into(),
                    column(Method::Rimu, out.mean.rimu.max_hpe_m),
                ),
                (
                    "fixed".into(),
                    column(Method::Fixed, out.mean.fixed.max_hpe_m),
                ),
            ],
        ),
    ));
    // Fig. 6: the z-bias estimates during each trial.
    let panels: Vec<Panel> = (1..=out.setup.trials)
        .filter_map(|t| {
            let (r, f) = (find(t, Method::Rimu)?, find(t, Method::Fixed)?);
            let series = |w: &WalkResult, truth: bool| -> Vec<(f64, f64)> {
                w.bias
                    .iter()
                    .map(|p| (p.t, if truth { p.truth } else { p.estimate }.to_degrees()))
                    .collect()
            };
            Some(Panel {
                title: format!("trial {t}"),
                x_label: "time [s]".into(),
                y_label: "z-gyro bias [°/s]".into(),
                lines: vec![
                    Line::new("RIMU", PALETTE[0], series(r, false)),
                    Line::new("fixed", PALETTE[1], series(f, false)),
                    Line::new("truth", PALETTE[6], series(r, true))
                        .dashed()
                        .width(1.0),
                ],
                ..Panel::default()
            })
        })
        .collect();
    figures.push((
        BIAS_FIGURE.to_string(),
        svg::figure(
            "Fig. 6 analogue: z-gyro bias estimates during the walks",
            &panels,
            1,
        ),
    ));
    // Fig. 7: the tracks over the true loop, fixed left and RIMU right as in the paper.
    for t in 1..=out.setup.trials {
        let (Some(r), Some(f)) = (find(t, Method::Rimu), find(t, Method::Fixed)) else {
            continue;
        };
        let panel = |w: &WalkResult, name: &str, color: &'static str| {
            let en = |v: &[nav::experiment::walks::TrackPoint]| -> Vec<(f64, f64)> {
                v.iter().map(|p| (p.east, p.north)).collect()
            };
            Panel {
                title: format!("{name}: max HPE {:.2} m", w.reference.max_hpe_m),
                x_label: "east [m]".into(),
                y_label: "north [m]".into(),
                lines: vec![
                    Line::new("truth", PALETTE[6], en(&w.truth))
                        .dashed()
                        .width(1.0),
                    Line::new(name, color, en(&w.track)).width(1.0),
                ],
                equal_aspect: true,
                ..Panel::default()
            }
        };
        figures.push((
            tracks_figure_name(t),
            svg::figure(
                &format!("Fig. 7 analogue: trial {t}, {} rounds", out.setup.rounds),
                &[panel(f, "fixed", PALETTE[1]), panel(r, "RIMU", PALETTE[0])],
                2,
            ),
        ));
    }
    figures
}

pub fn heading_markdown(out: &HeadingOut) -> String {
    let mut md = String::from("# Heading initialisation (paper §4)\n\n");
    let _ = write!(
        md,
        "Made by `pednav experiment heading-init --trials {} --out DIR`. The office walks of \
         `pednav experiment walks` ({} rounds, seeds 1–{}), each after a standstill of the \
         given length of which the aligner uses the given part; the gyro bias starts at zero \
         (1σ {:.1} °/s, an uncalibrated GX3-25) or at the alignment's mean. Heading errors are \
         estimated minus true, at the first step and at the end; the position error is the \
         final estimate's distance from the true end point. Means over the trials (of the \
         absolute heading errors).\n\n",
        out.setup.trials, out.setup.rounds, out.setup.trials, out.setup.zero_start_sigma_deg_s
    );
    md += "| method | gyro bias start | standstill [s] | alignment [s] | heading error at the first step [°] | at the end [°] | final position error [m] | max HPE [m] |\n";
    md += "|---|---|---|---|---|---|---|---|\n";
    for c in &out.cases {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
            c.method,
            c.gyro_bias_start,
            c.standstill_s,
            c.alignment_s,
            c.mean_abs_start_heading_error_deg,
            c.mean_abs_final_heading_error_deg,
            c.mean_final_position_error_m,
            c.mean_max_hpe_m
        );
    }
    let _ = write!(md, "\n![final position error per case]({HEADING_FIGURE})\n");
    md
}

pub fn heading_figure(out: &HeadingOut) -> String {
    let key = |c: &super::data::HeadingCaseOut| {
        format!(
            "{} {}/{} s",
            c.gyro_bias_start, c.standstill_s, c.alignment_s
        )
    };
    let mut categories: Vec<String> = Vec::new();
    for c in &out.cases {
        let k = key(c);
        if !categories.contains(&k) {
            categories.push(k);
        }
    }
    let column = |method: &str| -> Vec<f64> {
        categories
            .iter()
            .map(|k| {
                out.cases
                    .iter()
                    .find(|c| c.method == method && &key(c) == k)
                    .map_or(f64::NAN, |c| c.mean_final_position_error_m)
            })
            .collect()
    };
    svg::bars(
        "§4 heading initialisation: final position error by bias start, standstill/alignment",
        "final position error [m]",
        &categories,
        &[
            ("RIMU (scheme 2)".into(), column("rimu")),
            ("fixed".into(), column("fixed")),
        ],
    )
}
