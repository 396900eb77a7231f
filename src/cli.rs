//! Command-line arguments. The walk settings' flags are [`Settings`]'s, flattened into the
//! commands that take them.

use crate::settings::Settings;
use clap::{Args, Parser, Subcommand};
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
    pub settings: Settings,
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
    /// The database: a SQLite file (a path or `sqlite:PATH`; created, and its schema applied,
    /// at start) or a PostgreSQL URL (`postgres://USER@HOST/DB`; its schema applied at start).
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
    /// Largest the database and its upload files (`<db>-uploads`) may grow to together
    /// [MiB], a quota below the disk's size: past it, an upload is answered 507 and a live
    /// walk is closed with 4507, as on a full disk.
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
    /// The URL this node is reached at, `http://HOST:PORT` or `https://…` (as clients see it,
    /// through any proxy): with several nodes on one database, a watch ticket asked of
    /// another node points at the node that holds the walk, by this URL. Default: `http://`
    /// and the address listened on (set it when listening on 0.0.0.0 or behind a proxy).
    #[arg(long, value_parser = parse_public_url)]
    pub public_url: Option<String>,
    /// How long this node's hold on a live walk lasts without a heartbeat [s] (it renews it
    /// three times as often): watchers are sent to a node that died for this long at most.
    #[arg(long, default_value_t = 15, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub live_lease_s: u64,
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

fn parse_public_url(s: &str) -> Result<String, String> {
    let rest = s
        .strip_prefix("http://")
        .or_else(|| s.strip_prefix("https://"))
        .ok_or("expected an http:// or https:// URL, such as http://10.0.0.5:8080")?;
    let rest = rest.trim_end_matches('/');
    if rest.is_empty() {
        return Err("no host after the scheme".into());
    }
    if rest.contains(['/', '?', '#', '@']) || rest.chars().any(char::is_whitespace) {
        return Err("expected a scheme and HOST[:PORT] only, no path, query or user".into());
    }
    rest.parse::<axum::http::uri::Authority>()
        .map_err(|e| format!("not a host[:port]: {e}"))?;
    Ok(s.trim_end_matches('/').to_string())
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
    pub settings: Settings,
}

#[derive(Debug, Args)]
pub struct KeysArgs {
    /// The database: a SQLite file (a path or `sqlite:PATH`) or a PostgreSQL URL
    /// (`postgres://USER@HOST/DB`).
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

#[derive(Debug, Args)]
pub struct ProcessArgs {
    /// The walk, in any layout `--format` names (recognised by content under `auto`); a
    /// multi-file export (Sensor Logger, phyphox, MetaWear) as its zip, its directory, or its
    /// accelerometer and gyroscope files.
    #[arg(value_name = "FILE", required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub settings: Settings,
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

/// The simulation's defaults, which `--config` may change and the flags override.
static SIM: std::sync::LazyLock<nav::sim::SimConfig> =
    std::sync::LazyLock::new(nav::sim::SimConfig::default);

/// Help for a simulation setting whose default is the config file's, else the simulator's.
fn sim_help(what: &str, default: impl std::fmt::Display) -> String {
    format!("{what} [default: --config's, else {default}]")
}

/// A label (a key's name) as the service takes one: see `crate::label`.
fn parse_label(s: &str) -> Result<String, String> {
    match crate::label::problem(s) {
        Some(p) => Err(p),
        None => Ok(s.to_string()),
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

/// `pednav experiment`: its flags are the paper crate's.
pub use paper::args::{
    ExperimentArgs, ExperimentKind, ExperimentOutput, ExperimentRuns, ExperimentTrials,
};
