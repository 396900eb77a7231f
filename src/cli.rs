//! Command-line arguments and their translation into the core's settings. The display units
//! of the flags (degrees, g) end here.

use crate::ingest::{
    AccelUnit, Caller, ColumnMap, Delimiter, Format, GyroUnit, IngestOptions, TimeUnit,
};
use crate::process::Settings;
use clap::{ArgAction, Args, FromArgMatches, Parser, Subcommand, ValueEnum};
use nav::config::{Config, GyroBiasInit};
use nav::rotation::Rotation;
use nav::zupt::DetectorKind;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "pednav",
    version,
    about = "Positioning for people walking with a foot-mounted IMU, fixed or rotating"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Process a recorded walk and print its metrics.
    Process(ProcessArgs),
    /// Simulate a walk: writes imu.csv, truth.csv and meta.json.
    Simulate(SimulateArgs),
    /// Run the HTTP service: uploads, the job queue and the results, in one SQLite file.
    Serve(ServeArgs),
    /// Create, list and revoke the service's API keys.
    Keys(KeysArgs),
    /// Reproduce the rotating-IMU paper's experiments on simulated data.
    Experiment(ExperimentArgs),
    /// Stream a recorded walk to the service's live endpoint as a device would, and print the
    /// positions it sends back.
    Replay(ReplayArgs),
    /// Run walks whose truth is known (closed loops, reference tracks, ground control points)
    /// and score them: a table per walk and a summary per data source.
    Evaluate(EvaluateArgs),
}

#[derive(Debug, Args)]
#[command(after_help = crate::evaluate::METRICS_HELP)]
pub struct EvaluateArgs {
    /// Walk files, source directories, or a directory of sources such as ../shared/data; each
    /// walk's truth is found by the layout described below.
    pub paths: Vec<PathBuf>,
    /// A walk that is a closed loop (repeatable).
    #[arg(long = "loop", value_name = "FILE")]
    pub loops: Vec<PathBuf>,
    /// A walk and its reference track (repeatable): REF is a `t,north,east[,down]` CSV or a
    /// file with `t_s, gt_x_m, gt_y_m` columns, which may be FILE itself.
    #[arg(long, value_name = "FILE=REF", value_parser = parse_pair)]
    pub reference: Vec<(PathBuf, PathBuf)>,
    /// A walk and its ground control points, `stride,x_m,y_m` (repeatable).
    #[arg(long, value_name = "FILE=GCP", value_parser = parse_pair)]
    pub gcp: Vec<(PathBuf, PathBuf)>,
    #[command(flatten)]
    pub settings: WalkSettings,
    /// Print one JSON object (`walks`, `sources`, `skipped`) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `FILE=TRUTH`, split at the first `=`.
fn parse_pair(s: &str) -> Result<(PathBuf, PathBuf), String> {
    match s.split_once('=') {
        Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a.into(), b.into())),
        _ => Err(format!("expected FILE=TRUTH, got {s:?}")),
    }
}

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The SQLite database (created, and its schema applied, at start).
    #[arg(long, default_value = "pednav.db")]
    pub db: PathBuf,
    /// Address to listen on, `HOST:PORT`; a host name is resolved (`localhost:8080`), port 0
    /// takes a free one.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Jobs processed at once.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub workers: u32,
    /// Largest upload accepted [MiB]; a larger body is answered 413.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub max_upload_mib: u32,
    /// Largest the database may grow to [MiB], a quota below the disk's size: past it, an
    /// upload is answered 507 and a live walk is closed with 4507, as on a full disk.
    /// Unset: as large as the disk allows.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=16_777_216))]
    pub max_db_mib: Option<u64>,
    /// How long a running job is its worker's between heartbeats [s]: a job whose server
    /// died runs again this long after its last heartbeat.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub job_lease_s: u64,
    /// How long a live walk whose device has gone waits for a resume [s]; then it is ended
    /// as if the device had sent `end`, and what was acknowledged becomes the session.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=86400))]
    pub live_abandon_s: u64,
    /// Time a client has to send a request's headers [s], counted from the connection's
    /// opening or the end of the answer before (so also how long an idle keep-alive
    /// connection is kept); then the connection is closed.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub header_timeout_s: u64,
    /// Time a request body has to bring 16 KiB more (or its end) [s]; then it is answered 408,
    /// and nothing of it is stored.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub body_timeout_s: u64,
    /// Connections at once, WebSockets included; one more is answered 503 and closed. Keep
    /// it below the open-file limit (`ulimit -n`), with room for the database's files.
    #[arg(long, default_value_t = 960, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_connections: u32,
    /// WebSockets (devices and watchers) one key may have open at once; one more is
    /// answered 429.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_sockets_per_key: u32,
    /// Serve the web page's files from this folder instead of the copies built in (for
    /// working on the page).
    #[arg(long)]
    pub assets_dir: Option<PathBuf>,
    /// Map tiles for the web page, a URL template with {z}, {x} and {y}
    /// (e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png); off by default, and the page
    /// then draws walks in local metres.
    #[arg(long, value_parser = parse_tiles_url)]
    pub tiles_url: Option<String>,
}

fn parse_tiles_url(s: &str) -> Result<String, String> {
    if !(s.starts_with("http://") || s.starts_with("https://")) {
        return Err("expected an http:// or https:// URL".into());
    }
    if let Some(missing) = ["{z}", "{x}", "{y}"].iter().find(|p| !s.contains(*p)) {
        return Err(format!("the template has no {missing}"));
    }
    Ok(s.to_string())
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The walk, in any format `process` reads (its units are converted to m/s² and rad/s).
    pub file: PathBuf,
    /// The server, `ws://HOST:PORT` (the path /v1/live is added), or the endpoint itself,
    /// `ws://HOST:PORT/v1/live`.
    #[arg(long)]
    pub url: String,
    /// An API key from `pednav keys create`.
    #[arg(long)]
    pub key: String,
    /// Walk time per wall-clock time: 1 is real time, 10 ten times faster, 0 as fast as the
    /// server acknowledges.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Samples per batch.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=2000))]
    pub batch: u32,
    /// Longitude of the start [°] (latitude and height are among the walk settings).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub longitude_deg: f64,
    #[command(flatten)]
    pub settings: WalkSettings,
}

#[derive(Debug, Args)]
pub struct KeysArgs {
    /// The SQLite database.
    #[arg(long, default_value = "pednav.db", global = true)]
    pub db: PathBuf,
    #[command(subcommand)]
    pub action: KeysAction,
}

#[derive(Debug, Subcommand)]
pub enum KeysAction {
    /// Create a key and print it (the last line of output is the key alone; it is shown once).
    Create {
        /// Who the key is for.
        #[arg(long, value_parser = parse_label)]
        name: String,
    },
    /// List the keys (ids, names, when created and revoked; never the keys).
    List,
    /// Revoke a key: its requests are refused from now on.
    Revoke {
        /// The key's id, as `keys list` shows it.
        id: i64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RotationMode {
    None,
    Auto,
    Continuous,
    BackAndForth,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BiasStart {
    Standstill,
    Zero,
}

/// The processing settings a walk takes, shared by `process` and, by name, the service's
/// query parameters ([`WalkSettings::from_params`]). Serialized, it is what a session shows
/// and what its job runs with.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct WalkSettings {
    /// Input format; `auto` recognises each by content.
    #[arg(long, default_value = "auto", value_parser = Named::new(&Format::ALL.map(Format::name), parse_format))]
    pub format: Format,
    /// Accelerometer unit of the samples [default: the format's own, m/s² for canonical
    /// CSV]; given, it overrides the unit any format reads in.
    #[arg(long, value_parser = Named::new(&AccelUnit::ALL.map(AccelUnit::name), parse_accel))]
    pub accel_unit: Option<AccelUnit>,
    /// Gyro unit of the samples [default: the format's own, rad/s for canonical CSV];
    /// given, it overrides the unit any format reads in.
    #[arg(long, value_parser = Named::new(&GyroUnit::ALL.map(GyroUnit::name), parse_gyro))]
    pub gyro_unit: Option<GyroUnit>,
    /// Declare the layout of a file no known layout matches: `t=Time,ax=Acc_X,ay=…,az=…,
    /// gx=…,gy=…,gz=…`, header names or 1-based field indexes.
    #[arg(long, value_parser = parse_columns)]
    #[serde(default)]
    pub columns: Option<ColumnMap>,
    /// Unit of the time column: s, ms, us or ns (every known text layout is in seconds).
    #[arg(long, value_parser = parse_time_unit)]
    #[serde(default)]
    pub time_unit: Option<TimeUnit>,
    /// Field delimiter of a `--columns` layout: comma (the default), semicolon, tab, space,
    /// pipe or one character.
    #[arg(long, value_parser = parse_delimiter)]
    #[serde(default)]
    pub delimiter: Option<Delimiter>,
    /// Lines to drop before the header (a preamble); with `--columns` of indexes only, before
    /// the first data row.
    #[arg(long, default_value_t = 0)]
    #[serde(default)]
    pub skip_rows: u64,
    /// How the IMU's platform turns about the sensor y axis.
    #[arg(long, value_enum, default_value = "auto")]
    pub rotation: RotationMode,
    /// Platform turn rate [°/s] for `continuous` and `back-and-forth`.
    #[arg(long, default_value_t = 6.0)]
    pub rotation_rate_deg_s: f64,
    /// Platform sweep [°] for `back-and-forth` (the paper's scheme 2 is 360).
    #[arg(long, default_value_t = 360.0)]
    pub rotation_span_deg: f64,
    /// Heading of the sensor x axis at the start [°] from north.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub heading_deg: f64,
    /// Latitude for gravity and Earth rate [°].
    #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
    pub latitude_deg: f64,
    /// Ellipsoidal height for gravity [m].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub height_m: f64,
    /// Leave Earth rate out of the mechanization (it is modelled by default).
    #[arg(long)]
    pub no_earth_rate: bool,
    /// Zero-velocity detector.
    #[arg(long, default_value = "shoe", value_parser = Named::new(&DETECTORS, parse_detector))]
    pub detector: DetectorKind,
    /// Detector threshold (statistic on the reference noise scale; each detector has its own
    /// default).
    #[arg(long)]
    pub detector_threshold: Option<f64>,
    /// Statistic below which a ZUPT has its full weight (above it, less and less).
    #[arg(long)]
    pub detector_full_weight_below: Option<f64>,
    /// Detector window [s].
    #[arg(long)]
    pub detector_window_s: Option<f64>,
    /// Give the forward filter's track, not the smoothed one (live tracking gives this one).
    #[arg(long)]
    pub no_smoothing: bool,
    /// The walk ends where it started: `rpe_m` is then its return error (a closed loop's
    /// figure); otherwise it is only where the walk ended, as far from the start.
    #[arg(long = "loop", id = "loop")]
    #[serde(default, rename = "loop")]
    pub closed_loop: bool,
    /// Where the gyro bias estimate starts: the mean of the first standstill (its still part),
    /// or zero (trusting a factory calibration).
    #[arg(long, value_enum, default_value = "standstill")]
    pub gyro_bias_start: BiasStart,
    /// 1σ of a gyro bias that starts at zero [°/s] (default 0.02, a calibrated gyro's residual;
    /// the paper's specification for the GX3-25 is 0.2).
    #[arg(long, value_parser = parse_sigma, allow_negative_numbers = true)]
    pub gyro_bias_sigma_deg_s: Option<f64>,
}

#[derive(Debug, Args)]
pub struct ProcessArgs {
    /// The walk, in any layout below; a multi-file export (Sensor Logger, phyphox, MetaWear)
    /// as its zip, its directory, or its accelerometer and gyroscope files.
    #[arg(value_name = "FILE", required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub settings: WalkSettings,
    /// Reference track, CSV `t,north,east[,down]`, to compute position errors against.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Fit the initial heading (one rotation about the start) before comparing; it needs
    /// `--reference`, the track to fit against.
    #[arg(long, requires = "reference")]
    pub fit_heading: bool,
    /// Write `t,north,east,down` at every sample to this CSV file.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Write the full output (trajectory with velocity and attitude, bias estimates with
    /// their 1σ, stance intervals, footfalls) as CSV files into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Directory to write imu.csv, truth.csv and meta.json into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, help = sim_help("Rounds of the office loop", SIM.rounds))]
    pub rounds: Option<u32>,
    /// The paper's rotation schemes: 0 none, 1 continuous, 2/3/4/5 back and forth over
    /// 360/180/90/45°.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=5))]
    pub scheme: u8,
    /// Platform turn rate [°/s].
    #[arg(long, default_value_t = 6.0)]
    pub rate_deg_s: f64,
    #[arg(long, help = sim_help("Seed of every random draw", SIM.seed))]
    pub seed: Option<u64>,
    #[arg(long, help = sim_help("Sample rate [Hz]", SIM.rate_hz))]
    pub rate_hz: Option<f64>,
    #[arg(long, help = sim_help("Standstill before the first step [s]", SIM.initial_standstill_s))]
    pub standstill_s: Option<f64>,
    /// The gyro turn-on bias [°/s] as `x,y,z`, instead of a draw.
    #[arg(long, value_parser = parse_triple, allow_negative_numbers = true)]
    pub gyro_bias_deg_s: Option<[f64; 3]>,
    /// An error-free IMU.
    #[arg(long)]
    pub perfect: bool,
    /// Start from a JSON simulation config (any field may be left out); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// A value parser for a named choice that parses with the type's own `FromStr` (so its error
/// lists the names, in the CLI and in the API alike) and shows the names in `--help`.
#[derive(Clone)]
struct Named<T> {
    names: Vec<&'static str>,
    parse: fn(&str) -> Result<T, String>,
}

impl<T> Named<T> {
    fn new(names: &[&'static str], parse: fn(&str) -> Result<T, String>) -> Self {
        Self {
            names: names.to_vec(),
            parse,
        }
    }
}

impl<T: Clone + Send + Sync + 'static> clap::builder::TypedValueParser for Named<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        self.parse.parse_ref(cmd, arg, value)
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(
            self.names.iter().map(clap::builder::PossibleValue::new),
        ))
    }
}

/// The detectors' names (`nav` knows no CLI; a test checks that each names a different one).
const DETECTORS: [&str; 4] = ["shoe", "ared", "mv", "mag"];

/// The simulation's defaults, which `--config` may change and the flags override.
static SIM: std::sync::LazyLock<nav::sim::SimConfig> =
    std::sync::LazyLock::new(nav::sim::SimConfig::default);

/// Help for a simulation setting whose default is the config file's, else the simulator's.
fn sim_help(what: &str, default: impl std::fmt::Display) -> String {
    format!("{what} [default: --config's, else {default}]")
}

fn parse_format(s: &str) -> Result<Format, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_accel(s: &str) -> Result<AccelUnit, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_gyro(s: &str) -> Result<GyroUnit, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_columns(s: &str) -> Result<ColumnMap, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_time_unit(s: &str) -> Result<TimeUnit, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_delimiter(s: &str) -> Result<Delimiter, String> {
    s.parse().map_err(|e| format!("{e}"))
}
fn parse_detector(s: &str) -> Result<DetectorKind, String> {
    s.parse()
}
/// A label (a key's name) as the service takes one: see `crate::label`.
fn parse_label(s: &str) -> Result<String, String> {
    match crate::label::problem(s) {
        Some(p) => Err(p),
        None => Ok(s.to_string()),
    }
}

/// A standard deviation: finite and not negative. Checked here, where the flag is read, so
/// that the message names the flag (or query parameter), not the filter's field it sets.
fn parse_sigma(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(_) => Err("must be a finite number ≥ 0".into()),
        Err(e) => Err(e.to_string()),
    }
}

fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|a| a.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("expected three finite numbers x,y,z, got {s:?}")),
    }
}

impl WalkSettings {
    /// The core's settings, in SI and radians.
    pub fn to_settings(&self, fit_heading: bool) -> Settings {
        let mut nav = Config {
            heading: self.heading_deg.to_radians(),
            latitude: self.latitude_deg.to_radians(),
            height: self.height_m,
            earth_rate: !self.no_earth_rate,
            smoothing: !self.no_smoothing,
            rotation: match self.rotation {
                RotationMode::None => Rotation::None,
                RotationMode::Auto => Rotation::Auto,
                RotationMode::Continuous => Rotation::Continuous {
                    rate_rad_s: self.rotation_rate_deg_s.to_radians(),
                },
                RotationMode::BackAndForth => Rotation::BackAndForth {
                    rate_rad_s: self.rotation_rate_deg_s.to_radians(),
                    span_rad: self.rotation_span_deg.to_radians(),
                },
            },
            ..Config::default()
        };
        nav.detector = nav::zupt::DetectorConfig::for_kind(self.detector);
        if let Some(t) = self.detector_full_weight_below {
            nav.detector.full_weight_below = t;
        }
        if let Some(t) = self.detector_threshold {
            nav.detector.threshold = t;
        }
        if let Some(w) = self.detector_window_s {
            nav.detector.window_s = w;
        }
        if let Some(s) = self.gyro_bias_sigma_deg_s {
            nav.filter.gyro_bias_calibrated = s.to_radians();
        }
        nav.filter.gyro_bias_init = match self.gyro_bias_start {
            BiasStart::Standstill => GyroBiasInit::Standstill,
            BiasStart::Zero => GyroBiasInit::Zero,
        };
        Settings {
            ingest: IngestOptions {
                format: self.format,
                accel_unit: self.accel_unit,
                gyro_unit: self.gyro_unit,
                columns: self.columns.clone(),
                time_unit: self.time_unit,
                delimiter: self.delimiter,
                skip_rows: self.skip_rows,
                caller: Caller::Cli,
            },
            nav,
            fit_heading,
            closed_loop: self.closed_loop,
        }
    }
}

/// A query parameter the service cannot take as a walk setting.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("query parameter {name}: {message}")]
pub struct ParamError {
    pub name: String,
    pub message: String,
}

/// The clap command that holds exactly the walk settings.
fn settings_command() -> clap::Command {
    WalkSettings::augment_args(clap::Command::new("pednav").no_binary_name(true))
}

impl WalkSettings {
    /// The names of the walk settings as query parameters: the CLI flags with `_` for `-`.
    pub fn param_names() -> Vec<String> {
        settings_command()
            .get_arguments()
            .map(|a| a.get_id().as_str().to_string())
            .collect()
    }

    /// The settings the service's query parameters give, parsed by the CLI's own flag
    /// definitions so the two cannot drift apart: `rotation=continuous` means
    /// `--rotation continuous`, a switch takes `true` or `false`, and what is not given takes
    /// the CLI's default. Unknown names are the caller's to refuse first.
    pub fn from_params<'a>(
        params: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<Self, ParamError> {
        let cmd = settings_command();
        let mut argv: Vec<String> = Vec::new();
        for (name, value) in params {
            let err = |message: String| ParamError {
                name: name.to_string(),
                message,
            };
            let arg = cmd
                .get_arguments()
                .find(|a| a.get_id().as_str() == name)
                .ok_or_else(|| err("is not a walk setting".into()))?;
            let flag = format!("--{}", arg.get_long().unwrap_or(name));
            if matches!(arg.get_action(), ArgAction::SetTrue) {
                match value {
                    "true" | "1" => argv.push(flag),
                    "false" | "0" => {}
                    _ => return Err(err(format!("expected true or false, got {value:?}"))),
                }
            } else {
                argv.push(format!("{flag}={value}"));
            }
        }
        let matches = cmd.try_get_matches_from(&argv).map_err(param_error)?;
        WalkSettings::from_arg_matches(&matches).map_err(param_error)
    }
}

/// Clap's message without its `error: ` and help lines, naming the parameter as the query
/// spells it.
fn param_error(e: clap::Error) -> ParamError {
    use clap::error::{ContextKind, ContextValue};
    let name = match e.get(ContextKind::InvalidArg) {
        Some(ContextValue::String(s)) => s
            .trim_start_matches("--")
            .split([' ', '='])
            .next()
            .unwrap_or_default()
            .replace('-', "_"),
        _ => String::new(),
    };
    let text = e.to_string();
    let first = text.lines().next().unwrap_or_default();
    let message = first
        .trim_start_matches("error: ")
        .split(" for '--")
        .next()
        .unwrap_or(first)
        .to_string();
    let reason = first.split_once("': ").map(|(_, r)| r.to_string());
    ParamError {
        name,
        message: match reason {
            Some(r) => format!("{message}: {r}"),
            None => message,
        },
    }
}

/// `pednav experiment`: its flags are the paper crate's.
pub use paper::args::{
    ExperimentArgs, ExperimentKind, ExperimentOutput, ExperimentRuns, ExperimentTrials,
};

#[cfg(test)]
mod tests {
    use super::*;

    fn cli_settings(args: &[&str]) -> WalkSettings {
        let mut argv = vec!["pednav", "process", "walk.csv"];
        argv.extend_from_slice(args);
        match Cli::parse_from(argv).command {
            Command::Process(p) => p.settings,
            _ => unreachable!("parsed a process command"),
        }
    }

    #[test]
    fn params_mean_what_the_flags_mean() {
        assert_eq!(WalkSettings::from_params([]).unwrap(), cli_settings(&[]));
        let params = [
            ("format", "xio"),
            ("rotation", "back-and-forth"),
            ("rotation_rate_deg_s", "3"),
            ("heading_deg", "-20"),
            ("no_smoothing", "true"),
            ("no_earth_rate", "false"),
        ];
        assert_eq!(
            WalkSettings::from_params(params).unwrap(),
            cli_settings(&[
                "--format",
                "xio",
                "--rotation",
                "back-and-forth",
                "--rotation-rate-deg-s",
                "3",
                "--heading-deg",
                "-20",
                "--no-smoothing",
            ])
        );
    }

    #[test]
    fn bad_params_are_named() {
        let e = WalkSettings::from_params([("format", "fancy")]).unwrap_err();
        assert_eq!(e.name, "format");
        assert!(e.message.contains("fancy"), "{e}");
        let e = WalkSettings::from_params([("rotation_rate_deg_s", "fast")]).unwrap_err();
        assert_eq!(e.name, "rotation_rate_deg_s", "{e}");
        let e = WalkSettings::from_params([("colour", "red")]).unwrap_err();
        assert_eq!(e.name, "colour");
        let e = WalkSettings::from_params([("no_smoothing", "yes")]).unwrap_err();
        assert_eq!(e.name, "no_smoothing");
    }

    /// The detector names `--help` lists are those the parser takes, one detector each.
    #[test]
    fn each_detector_name_is_a_detector() {
        let kinds: Vec<DetectorKind> = DETECTORS.iter().map(|n| n.parse().unwrap()).collect();
        for (i, a) in kinds.iter().enumerate() {
            assert!(!kinds[i + 1..].contains(a), "{} twice", DETECTORS[i]);
        }
        let e = "fancy".parse::<DetectorKind>().unwrap_err();
        for n in DETECTORS {
            assert!(e.contains(n), "{n} not among {e}");
        }
    }

    #[test]
    fn settings_round_trip_through_json() {
        let s =
            WalkSettings::from_params([("rotation", "continuous"), ("detector", "ared")]).unwrap();
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<WalkSettings>(&json).unwrap(), s);
    }
}
