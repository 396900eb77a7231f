//! `pednav experiment`'s flags: the experiments to run and where their results go.

use clap::{Args, Subcommand};
use std::path::PathBuf;

/// `pednav experiment`: the paper's experiments (see `docs/paper-reproduction.md`).
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    pub which: ExperimentKind,
}

#[derive(Debug, Subcommand)]
pub enum ExperimentKind {
    /// Fig. 4: the z-gyro bias at rest with the platform turning at 0.6, 1 and 6 °/s.
    Rates(ExperimentRuns),
    /// Fig. 5: the z-gyro bias at rest for rotation schemes 1 to 5 at 6 °/s.
    Schemes(ExperimentRuns),
    /// Table 1, Figs. 6 and 7: office walks with the IMU turning (scheme 2) and fixed.
    Walks(ExperimentTrials),
    /// §4: how the alignment and the gyro bias start set the heading, turning and fixed.
    HeadingInit(ExperimentTrials),
}

#[derive(Debug, Args)]
pub struct ExperimentOutput {
    /// Write a Markdown report, its results as JSON and SVG figures into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the results as one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// The stationary experiments' runs; the defaults are the reported ones.
#[derive(Debug, Args)]
pub struct ExperimentRuns {
    /// Runs per case (seeds 1 to N); the TTCs reported are their medians.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=200))]
    pub seeds: u32,
    /// Length of each run [s].
    #[arg(long, default_value_t = 1800.0)]
    pub duration_s: f64,
    /// Gyro white noise of the simulated sensor and the filter alike [°/√s]; it sets how long
    /// convergence takes (the default is fitted to the paper's ≈ 100 s for schemes 1–3; the
    /// GX3-25's data sheet gives 0.03; from about 0.5 the aligner takes the noise for motion).
    #[arg(long, default_value_t = 0.06)]
    pub gyro_noise_deg_rt_s: f64,
    #[command(flatten)]
    pub output: ExperimentOutput,
}

#[derive(Debug, Args)]
pub struct ExperimentTrials {
    /// Trials (seeds 1 to N), each walked turning and fixed.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub trials: u32,
    #[command(flatten)]
    pub output: ExperimentOutput,
}
