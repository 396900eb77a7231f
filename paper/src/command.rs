//! `pednav experiment`: the paper's experiments on simulated data, run in-process through the
//! same pipeline as `pednav process` ([the harness](crate) holds the experiments themselves),
//! printed as tables or JSON, and with `--out DIR` written as a Markdown report with SVG
//! figures. The cases of an experiment are independent, so they run on every core.
//!
//! `docs/paper-reproduction.md` puts the results beside the paper's.

use crate::args::{ExperimentArgs, ExperimentKind, ExperimentOutput, ExperimentRuns};
use crate::data::{self, HeadingOut, RatesOut, SchemesOut, WalksOut};
use crate::report;
use crate::{convergence, heading, parallel, walks};
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;

/// Every run of the stationary experiment: each case with each seed.
fn convergence_runs(
    setup: &convergence::Setup,
    rotations: &[nav::Rotation],
) -> Result<Vec<Vec<convergence::Convergence>>> {
    let jobs: Vec<(usize, u64)> = (0..rotations.len())
        .flat_map(|c| (1..=u64::from(setup.seeds)).map(move |s| (c, s)))
        .collect();
    let runs = parallel(&jobs, |&(c, seed)| {
        convergence::run_case(setup, rotations[c], seed)
    });
    let mut by_case: Vec<Vec<convergence::Convergence>> = vec![Vec::new(); rotations.len()];
    for (&(c, seed), run) in jobs.iter().zip(runs) {
        // Too much gyro noise (about 0.5 °/√s at 100 Hz) makes the aligner take it for motion.
        let run = run.with_context(|| {
            format!(
                "the stationary run of {} with seed {seed} failed",
                describe(&rotations[c])
            )
        })?;
        by_case[c].push(run);
    }
    Ok(by_case)
}

/// A stationary case in words, for an error message.
fn describe(rotation: &nav::Rotation) -> String {
    // Degrees from radians from degrees: round off the last bits (6.000000000000001).
    let deg = |rad: f64| (rad.to_degrees() * 1e6).round() / 1e6;
    match *rotation {
        nav::Rotation::Continuous { rate_rad_s } => {
            format!("continuous rotation at {} °/s", deg(rate_rad_s))
        }
        nav::Rotation::BackAndForth {
            rate_rad_s,
            span_rad,
        } => format!(
            "{}° back and forth at {} °/s",
            deg(span_rad),
            deg(rate_rad_s)
        ),
        nav::Rotation::None | nav::Rotation::Auto => "a fixed IMU".into(),
    }
}

/// Fig. 4: scheme 1 at 0.6, 1 and 6 °/s.
pub fn rates(setup: &convergence::Setup) -> Result<(RatesOut, Vec<Vec<convergence::Convergence>>)> {
    let runs = convergence_runs(setup, &convergence::rate_cases())?;
    Ok((data::rates(setup, &runs), runs))
}

/// Fig. 5: schemes 1 to 5 at 6 °/s.
pub fn schemes(
    setup: &convergence::Setup,
) -> Result<(SchemesOut, Vec<Vec<convergence::Convergence>>)> {
    let cases = convergence::scheme_cases();
    let rotations: Vec<_> = cases.iter().map(|(_, r)| *r).collect();
    let runs = convergence_runs(setup, &rotations)?;
    Ok((data::schemes(setup, &cases, &runs), runs))
}

/// Table 1: every trial walked turning and fixed.
pub fn walks(setup: &walks::Setup) -> Result<(WalksOut, Vec<walks::WalkResult>)> {
    let jobs: Vec<(u32, walks::Method)> = (1..=setup.trials)
        .flat_map(|t| walks::Method::BOTH.map(|m| (t, m)))
        .collect();
    let results = parallel(&jobs, |&(t, m)| walks::run_trial(setup, t, m))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .context("a walk failed")?;
    Ok((data::walks(setup, &results), results))
}

/// §4's heading initialisation: every case on every trial.
pub fn heading_init(setup: &walks::Setup) -> Result<HeadingOut> {
    let cases = heading::cases();
    let jobs: Vec<(usize, u32)> = (0..cases.len())
        .flat_map(|c| (1..=setup.trials).map(move |t| (c, t)))
        .collect();
    let outcomes = parallel(&jobs, |&(c, t)| heading::run_case(setup, &cases[c], t))
        .into_iter()
        .collect::<Result<Vec<_>, _>>()
        .context("a walk failed")?;
    Ok(data::heading(setup, &cases, &outcomes))
}

/// A report: its files (name, contents) and the text printed without `--json`.
struct Output<'a, T: serde::Serialize> {
    name: &'a str,
    json: &'a T,
    markdown: String,
    figures: Vec<(String, String)>,
}

fn emit<T: serde::Serialize>(opts: &ExperimentOutput, out: Output<'_, T>) -> Result<()> {
    if let Some(dir) = &opts.out {
        write_files(dir, &out)?;
    }
    let mut stdout = std::io::stdout().lock();
    if opts.json {
        serde_json::to_writer(&mut stdout, out.json)?;
        writeln!(stdout)?;
    } else {
        stdout.write_all(out.markdown.as_bytes())?;
    }
    Ok(())
}

fn write_files<T: serde::Serialize>(dir: &Path, out: &Output<'_, T>) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output directory {}", dir.display()))?;
    let write = |name: &str, text: &str| -> Result<()> {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    write(&format!("{}.md", out.name), &out.markdown)?;
    write(
        &format!("{}.json", out.name),
        &(serde_json::to_string_pretty(out.json)? + "\n"),
    )?;
    for (name, svg) in &out.figures {
        write(name, svg)?;
    }
    Ok(())
}

fn convergence_setup(r: &ExperimentRuns) -> Result<convergence::Setup> {
    if !(r.duration_s.is_finite() && r.duration_s > 0.0) {
        anyhow::bail!("--duration-s must be a positive number of seconds");
    }
    if !(r.gyro_noise_deg_rt_s.is_finite() && r.gyro_noise_deg_rt_s > 0.0) {
        anyhow::bail!("--gyro-noise-deg-rt-s must be a positive number of °/√s");
    }
    Ok(convergence::Setup {
        seeds: r.seeds,
        duration_s: r.duration_s,
        gyro_noise_rad_rt_s: r.gyro_noise_deg_rt_s.to_radians(),
        ..convergence::Setup::default()
    })
}

/// `pednav experiment …`.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    match &args.which {
        ExperimentKind::Rates(r) => {
            let (json, runs) = rates(&convergence_setup(r)?)?;
            let out = Output {
                name: "rates",
                markdown: report::rates_markdown(&json),
                figures: vec![(report::RATES_FIGURE.into(), report::rates_figure(&runs))],
                json: &json,
            };
            emit(&r.output, out)
        }
        ExperimentKind::Schemes(r) => {
            let (json, runs) = schemes(&convergence_setup(r)?)?;
            let out = Output {
                name: "schemes",
                markdown: report::schemes_markdown(&json),
                figures: vec![(report::SCHEMES_FIGURE.into(), report::schemes_figure(&runs))],
                json: &json,
            };
            emit(&r.output, out)
        }
        ExperimentKind::Walks(w) => {
            let setup = walks::Setup {
                trials: w.trials,
                ..walks::Setup::default()
            };
            let (json, results) = walks(&setup)?;
            let out = Output {
                name: "walks",
                markdown: report::walks_markdown(&json),
                figures: report::walks_figures(&json, &results),
                json: &json,
            };
            emit(&w.output, out)
        }
        ExperimentKind::HeadingInit(w) => {
            let setup = walks::Setup {
                trials: w.trials,
                ..walks::Setup::default()
            };
            let json = heading_init(&setup)?;
            let out = Output {
                name: "heading-init",
                markdown: report::heading_markdown(&json),
                figures: vec![(report::HEADING_FIGURE.into(), report::heading_figure(&json))],
                json: &json,
            };
            emit(&w.output, out)
        }
    }
}
