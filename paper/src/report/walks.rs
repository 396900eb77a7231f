//! Table 1 and Figs. 6 and 7: the walks' table and figures.

use super::{BIAS_FIGURE, TABLE_FIGURE};
use crate::data::WalksOut;
use crate::svg::{self, Line, PALETTE, Panel};
use crate::walks::{Method, TrackPoint, WalkResult};
use std::fmt::Write;

pub fn tracks_figure_name(trial: u32) -> String {
    format!("fig7-tracks-trial-{trial}.svg")
}

/// Table 1's MEAN rows: duration [min], distance, max PE N, E, RPE [m], mean HPE [m]; and
/// §4's maximum HPE of them [m].
const PAPER_MEAN_FIXED: [f64; 6] = [13.5, 469.8, 9.5, 9.10, 7.50, 3.50];
const PAPER_MEAN_RIMU: [f64; 6] = [13.4, 458.3, 1.6, 1.10, 0.74, 1.00];
const PAPER_MAX_HPE: (f64, f64) = (1.9, 13.2);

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
            let en = |v: &[TrackPoint]| -> Vec<(f64, f64)> {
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
