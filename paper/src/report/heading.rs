//! §4's heading initialisation: its table and figure.

use super::HEADING_FIGURE;
use crate::data::{HeadingCaseOut, HeadingOut};
use crate::svg;
use std::fmt::Write;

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
    let key = |c: &HeadingCaseOut| {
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
