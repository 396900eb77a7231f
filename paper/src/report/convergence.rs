//! Figs. 4 and 5: the stationary runs' tables and figures.

use super::{RATES_FIGURE, SCHEMES_FIGURE, faster, list, max_f, secs, verdict};
use crate::convergence::Convergence;
use crate::data::{ConvergenceSetupOut, RatesOut, SchemesOut, TtcOut};
use crate::svg::{self, Line, PALETTE, Panel};
use std::fmt::Write;

/// The paper's TTCs read from its text (§3.2: to 0.1 °/s; §3.3: to 0.01 °/s) [s].
const PAPER_RATE_TTC_0_1: [(f64, f64); 3] = [(0.6, 750.0), (1.0, 250.0), (6.0, 100.0)];
const PAPER_SCHEME_TTC_0_01: [(u8, f64); 5] =
    [(1, 100.0), (2, 100.0), (3, 100.0), (4, 300.0), (5, 1000.0)];

fn setup_text(out: &ConvergenceSetupOut) -> String {
    format!(
        "A stationary IMU (the 3DM-GX3-25's turn-on biases, true gyro bias [{:.2}, {:.2}, {:.2}] \
         °/s, held constant; white noise {} °/√s on the gyros and {:.1e} m/s/√s on the \
         accelerometers, no bias walk or scale factor: the filter's own model, and the filter \
         is told it) on a platform turning from the first sample, {:.0} s at {:.0} Hz, \
         corrected by zero-velocity updates alone; the filter knows the scheme and starts its \
         gyro bias at {} with 1σ = {:.1} °/s. TTC: from the first sample until the z-bias \
         estimate is within the tolerance of the true bias and stays there to the end, held at \
         least {:.0} s. Each case is run with seeds 1–{} (the same biases, different noise); \
         the table gives the median and each seed.\n\n",
        out.gyro_bias_deg_s[0],
        out.gyro_bias_deg_s[1],
        out.gyro_bias_deg_s[2],
        out.gyro_noise_deg_rt_s,
        out.accel_noise_m_s_rt_s,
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
        "Made by `pednav experiment rates --seeds {} --duration-s {} --gyro-noise-deg-rt-s {} \
         --out DIR`.\n\n",
        out.setup.seeds, out.setup.duration_s, out.setup.gyro_noise_deg_rt_s
    );
    md += &setup_text(&out.setup);
    md += "| rate [°/s] | TTC 0.1 °/s, ours [s] | paper [s] | TTC 0.01 °/s, ours [s] | per seed, 0.1 °/s | per seed, 0.01 °/s | 1σ below 0.1 / 0.01 °/s [s] | max final 1σ [°/s] |\n";
    md += "|---|---|---|---|---|---|---|---|\n";
    for r in &out.rates {
        let paper = PAPER_RATE_TTC_0_1
            .iter()
            .find(|(rate, _)| (rate - r.rate_deg_s).abs() < 1e-9)
            .map_or("–".into(), |(_, t)| format!("≈ {t:.0}"));
        let _ = writeln!(
            md,
            "| {} | {} | {paper} | {} | {} | {} | {} / {} | {:.4} |",
            r.rate_deg_s,
            secs(r.ttc_0_1_s),
            secs(r.ttc_0_01_s),
            list(&r.ttc_0_1_s_per_seed),
            list(&r.ttc_0_01_s_per_seed),
            secs(r.sigma_below_0_1_s),
            secs(r.sigma_below_0_01_s),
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
        "Made by `pednav experiment schemes --seeds {} --duration-s {} --gyro-noise-deg-rt-s {} \
         --out DIR`.\n\n",
        out.setup.seeds, out.setup.duration_s, out.setup.gyro_noise_deg_rt_s
    );
    md += &setup_text(&out.setup);
    md += "| scheme | rotation | TTC 0.01 °/s, ours [s] | paper [s] | TTC 0.1 °/s, ours [s] | per seed, 0.01 °/s | per seed, 0.1 °/s | 1σ below 0.01 °/s [s] | max final 1σ [°/s] |\n";
    md += "|---|---|---|---|---|---|---|---|---|\n";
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
            "| {n} | {rotation} | {} | {paper} | {} | {} | {} | {} | {:.4} |",
            secs(s.ttc_0_01_s),
            secs(s.ttc_0_1_s),
            list(&s.ttc_0_01_s_per_seed),
            list(&s.ttc_0_1_s_per_seed),
            secs(s.sigma_below_0_01_s),
            max_f(&s.final_sigma_deg_s_per_seed)
        );
    }
    // A figure of scheme `n`'s medians.
    let of = |n: u8, f: fn(&TtcOut) -> Option<f64>| {
        out.schemes.iter().find(|s| s.scheme == Some(n)).and_then(f)
    };
    let ttc = |n: u8| of(n, |s| s.ttc_0_01_s);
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
    let sigma = |n: u8| of(n, |s| s.sigma_below_0_01_s);
    let (s123, s4, s5) = ([sigma(1), sigma(2), sigma(3)], sigma(4), sigma(5));
    let _ = write!(
        md,
        "\nThe same ordering on when the filter's own 1σ stays below 0.01 °/s (the information \
         the rotation gives, whatever the noise drawn; not the paper's measure): schemes 1, 2 \
         and 3 faster than 4 {}; 4 faster than 5 {}.\n",
        verdict(all_faster(&s123, s4)),
        verdict(faster(s4, s5)),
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
