//! `pednav`: wires the command line to the library. Exit status, the same rule for every
//! command: 0 on success; 2 when what the command was given is wrong (a flag's value, an input
//! file missing, unreadable or malformed, a `--db` with no directory, a key the server
//! refuses), with one line naming it; 1 on any other failure.

use anyhow::Context;
use clap::Parser;
use ingest::{SampleReader, read_reference};
use nav::pipeline::{Estimate, Sink};
use pednav::cli::{
    Cli, Command, EvaluateArgs, KeysAction, KeysArgs, ProcessArgs, ServeArgs, SimulateArgs,
};
use pednav::output::{FullOutput, TrajectoryCsv};
use pednav::process::{self, ProcessError, Summary};
use pednav::settings::{Settings, Source};
use std::fs::File;
use std::io::{self, BufReader, IsTerminal, Read, Write};
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Bad input: the user can act on the message.
struct BadInput(String);

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Process(args) => run_process(&args),
        Command::Simulate(args) => run_simulate(&args),
        Command::Serve(args) => run_serve(&args),
        Command::Keys(args) => run_keys(&args),
        Command::Experiment(args) => paper::command::run(&args).map_err(Failure::Other),
        Command::Evaluate(args) => run_evaluate(&args),
        Command::Replay(args) => runtime()
            .and_then(|rt| rt.block_on(pednav::replay::run(&args)))
            .map_err(|e| match e.downcast::<pednav::replay::BadInput>() {
                Ok(b) => Failure::Bad(BadInput(b.0)),
                Err(e) => Failure::Other(e),
            }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Bad(BadInput(msg))) => {
            eprintln!("pednav: {msg}");
            ExitCode::from(2)
        }
        // The reader of stdout has gone (`pednav process --json | head -c 100`): what it
        // wanted it has, so stop quietly, as other command-line tools do.
        Err(Failure::Other(e)) if broken_pipe(&e) => ExitCode::SUCCESS,
        Err(Failure::Other(e)) => {
            eprintln!("pednav: {}", causes(&e));
            ExitCode::from(1)
        }
    }
}

fn broken_pipe(e: &anyhow::Error) -> bool {
    e.chain()
        .filter_map(|c| c.downcast_ref::<io::Error>())
        .any(|io| io.kind() == io::ErrorKind::BrokenPipe)
}

/// The error and its causes as one line, each cause once: many errors print their source in
/// their own text as well (the database driver's, tungstenite's), which `{:#}` would then
/// repeat.
fn causes(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

enum Failure {
    Bad(BadInput),
    Other(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Other(e)
    }
}

/// Counts the bytes read, for the progress line (shared: the file is read on its own thread).
struct Counting<R> {
    inner: R,
    count: Arc<AtomicU64>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// A progress line on stderr, at most twice a second, for files of more than a few MB when
/// stderr is a terminal.
struct Progress {
    read: Arc<AtomicU64>,
    total: u64,
    started: Instant,
    last: Instant,
    samples: u64,
    shown: bool,
}

impl Sink for Progress {
    fn estimate(&mut self, _e: &Estimate) {
        self.samples += 1;
        if !self.samples.is_multiple_of(4096) {
            return;
        }
        let now = Instant::now();
        if now - self.last >= Duration::from_millis(500)
            && now - self.started >= Duration::from_secs(1)
        {
            self.last = now;
            self.shown = true;
            let pct = 100.0 * self.read.load(Ordering::Relaxed) as f64 / self.total.max(1) as f64;
            eprint!("\r{pct:5.1} %  {} samples", self.samples);
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if self.shown {
            eprintln!();
        }
    }
}

fn bad(path: &Path, e: impl std::fmt::Display) -> Failure {
    Failure::Bad(BadInput(format!("{}: {e}", path.display())))
}

/// The files of a multi-file export given as `paths`: a directory's regular files (named
/// within it), or the files named. At most [`ingest::MAX_ENTRIES`] of them.
fn parts_of(paths: &[std::path::PathBuf]) -> Result<Vec<ingest::Part>, Failure> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut inside = Vec::new();
            for entry in std::fs::read_dir(p).map_err(|e| bad(p, e))? {
                let path = entry.map_err(|e| bad(p, e))?.path();
                if path.is_file() {
                    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
                    inside.push((name.unwrap_or_default(), path));
                }
                if inside.len() > ingest::MAX_ENTRIES {
                    let m = format!("more than {} files: not one export", ingest::MAX_ENTRIES);
                    return Err(bad(p, m));
                }
            }
            inside.sort();
            files.extend(inside);
        } else {
            files.push((p.display().to_string(), p.clone()));
        }
    }
    files
        .into_iter()
        .map(|(name, path)| {
            let f = File::open(&path).map_err(|e| bad(&path, e))?;
            let input: Box<dyn io::BufRead + Send> = Box::new(BufReader::new(f));
            Ok(ingest::Part { name, input })
        })
        .collect()
}

fn run_process(args: &ProcessArgs) -> Result<(), Failure> {
    let settings = Settings {
        fit_heading: args.fit_heading,
        ..args.settings.clone()
    };
    settings
        .validate(Source::Cli)
        .map_err(|e| Failure::Bad(BadInput(e.to_string())))?;
    // One file (a zip among them) is read as it streams; several, or a directory, are the
    // files of one multi-file export.
    let label = std::path::PathBuf::from(
        args.files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" + "),
    );
    let read = Arc::new(AtomicU64::new(0));
    let (reader, total) = match &args.files[..] {
        [one] if !one.is_dir() => {
            let file = File::open(one).map_err(|e| bad(one, e))?;
            let total = file.metadata().map(|m| m.len()).unwrap_or(0);
            let input: Box<dyn io::BufRead + Send> = Box::new(BufReader::with_capacity(
                1 << 16,
                Counting {
                    inner: file,
                    count: read.clone(),
                },
            ));
            let r = SampleReader::new(input, &settings.ingest).map_err(|e| bad(one, e))?;
            (r, total)
        }
        paths => {
            let parts = parts_of(paths)?;
            let r =
                SampleReader::from_parts(parts, &settings.ingest).map_err(|e| bad(&label, e))?;
            (r, 0)
        }
    };
    let file = &label;

    let reference = match &args.reference {
        Some(path) => {
            let f = File::open(path).map_err(|e| bad(path, e))?;
            Some(read_reference(BufReader::new(f)).map_err(|e| bad(path, e))?)
        }
        None => None,
    };

    let mut trajectory = match &args.trajectory {
        Some(p) => Some(TrajectoryCsv::create(p).map_err(|e| Failure::Other(e.into()))?),
        None => None,
    };
    let mut full = match &args.out {
        Some(dir) => Some(FullOutput::create(dir).map_err(|e| Failure::Other(e.into()))?),
        None => None,
    };
    let show_progress = io::stderr().is_terminal() && total > 8 << 20;
    let mut progress = show_progress.then(|| Progress {
        read,
        total,
        started: Instant::now(),
        last: Instant::now(),
        samples: 0,
        shown: false,
    });

    let result = {
        let mut sink = ((trajectory.as_mut(), full.as_mut()), progress.as_mut());
        process::run(reader, &settings, reference.as_deref(), &mut sink)
    };
    drop(progress);
    let summary = match result {
        Ok(s) => s,
        Err(ProcessError::Ingest(e)) => return Err(bad(file, e)),
        Err(e @ (ProcessError::Nav(_) | ProcessError::NavAt { .. })) => {
            return Err(bad(file, e));
        }
        Err(ProcessError::Settings(e)) => {
            let path = args.reference.as_deref().unwrap_or(file);
            return Err(bad(path, e));
        }
    };
    if let Some(t) = trajectory {
        t.close().map_err(|e| Failure::Other(e.into()))?;
    }
    if let Some(f) = full {
        f.close().map_err(|e| Failure::Other(e.into()))?;
    }
    print_summary(file, &summary, args.json).map_err(|e| Failure::Other(e.into()))?;
    Ok(())
}

fn run_evaluate(args: &EvaluateArgs) -> Result<(), Failure> {
    use pednav::evaluate::{self, discover, report};
    // Every walk is compared with its truth after the heading fit (as `process --fit-heading`).
    let settings = Settings {
        fit_heading: true,
        ..args.settings.clone()
    };
    settings
        .validate(Source::Cli)
        .map_err(|e| Failure::Bad(BadInput(e.to_string())))?;
    let found = discover::from_args(&args.paths, &args.loops, &args.reference, &args.gcp)
        .map_err(|e| Failure::Bad(BadInput(e)))?;
    let walks = evaluate::evaluate_all(&found.walks, &settings);
    let evaluation = report::Evaluation {
        sources: report::summarise(&walks),
        walks,
        skipped: found.skipped,
    };
    let mut out = io::stdout().lock();
    let written = if args.json {
        serde_json::to_writer(&mut out, &evaluation)
            .map_err(io::Error::from)
            .and_then(|()| writeln!(out))
    } else {
        report::print_table(&mut out, &evaluation)
    };
    written.map_err(|e| Failure::Other(e.into()))
}

fn print_summary(file: &Path, s: &Summary, json: bool) -> io::Result<()> {
    let mut out = io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, s)?;
        return writeln!(out);
    }
    let opt = |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |x| format!("{x:.3} {unit}"));
    writeln!(out, "{}", file.display())?;
    writeln!(
        out,
        "  {} samples ({}), {:.1} s, {} steps, ZUPT on {:.0} % of samples",
        s.samples,
        s.ingest.format,
        s.duration_s,
        s.steps,
        100.0 * s.zupt_fraction
    )?;
    let percent = s.rpe_percent.map_or("-".into(), |p| format!("{p:.2} %"));
    if s.closed_loop {
        writeln!(
            out,
            "  distance {:.2} m, return position error {:.3} m ({percent})",
            s.distance_m, s.rpe_m
        )?;
    } else {
        // Only a loop's end is known to be its start: elsewhere this is no error.
        writeln!(
            out,
            "  distance {:.2} m, end point {:.3} m from the start ({percent} of the distance; \
             pass --loop for a walk that returns to its start)",
            s.distance_m, s.rpe_m
        )?;
    }
    if s.mean_hpe_m.is_some() {
        writeln!(
            out,
            "  against the reference ({} points{}): mean HPE {}, max HPE {}, max PE north {}, east {}",
            s.reference_points.unwrap_or(0),
            match (s.heading_fitted, s.heading_fit_deg) {
                (Some(true), Some(d)) => format!(", heading fitted by {d:.2}°"),
                _ => ", heading not fitted".into(),
            },
            opt(s.mean_hpe_m, "m"),
            opt(s.max_hpe_m, "m"),
            opt(s.max_pe_north_m, "m"),
            opt(s.max_pe_east_m, "m"),
        )?;
    }
    let r = &s.rotation;
    writeln!(
        out,
        "  rotation {}{}{}{}",
        r.mode,
        r.rate_deg_s
            .map_or(String::new(), |x| format!(" at {x:.2} °/s")),
        r.span_deg
            .map_or(String::new(), |x| format!(" over {x:.0}°")),
        match r.detected {
            Some(true) => " (detected)",
            Some(false) => " (none detected)",
            None => "",
        }
    )?;
    let b = s.gyro_bias_deg_s;
    let sg = s.gyro_bias_sigma_deg_s;
    writeln!(
        out,
        "  gyro bias [°/s] x {:+.4} ± {:.4}, y {:+.4} ± {:.4}, z {:+.4} ± {:.4} (started from {})",
        b[0], sg[0], b[1], sg[1], b[2], sg[2], s.alignment.gyro_bias_start
    )?;
    if s.ingest.duplicates_dropped > 0 || s.ingest.warnings_total > 0 {
        writeln!(
            out,
            "  input: {} dropped, {}",
            count(s.ingest.duplicates_dropped, "duplicate row"),
            count(s.ingest.warnings_total, "warning")
        )?;
        for w in &s.ingest.warnings {
            writeln!(out, "    {w}")?;
        }
    }
    Ok(())
}

/// `n` and the noun, plural but for one: "1 warning", "2 warnings".
fn count(n: u64, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

fn run_simulate(args: &SimulateArgs) -> Result<(), Failure> {
    let mut cfg: nav::sim::SimConfig = match &args.config {
        Some(p) => {
            let f = File::open(p).map_err(|e| bad(p, e))?;
            serde_json::from_reader(BufReader::new(f)).map_err(|e| bad(p, e))?
        }
        None => nav::sim::SimConfig::default(),
    };
    if let Some(n) = args.rounds {
        cfg.rounds = n;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(r) = args.rate_hz {
        cfg.rate_hz = r;
    }
    if let Some(s) = args.standstill_s {
        cfg.initial_standstill_s = s;
    }
    if args.scheme != 0 || args.config.is_none() {
        cfg.rotation = nav::Rotation::scheme(args.scheme, args.rate_deg_s.to_radians())
            .context("scheme must be 0 to 5")?;
    }
    if args.perfect {
        cfg.errors = nav::sim::ImuErrorModel::perfect();
    }
    if let Some(b) = args.gyro_bias_deg_s {
        cfg.errors.gyro_bias = Some(b.map(f64::to_radians));
    }
    // Settings the simulator refuses are the flags' (or the config file's) fault.
    if let Err(e) = nav::sim::Simulator::new(cfg.clone()) {
        let from = args
            .config
            .as_deref()
            .map_or(String::new(), |p| format!(" (with {})", p.display()));
        return Err(Failure::Bad(BadInput(format!(
            "simulation settings{from}: {e}"
        ))));
    }
    let meta = pednav::simulate::write_simulation(&cfg, &args.out)?;
    let mut out = io::stdout().lock();
    writeln!(
        out,
        "{}: {} samples, {:.1} s, {} steps, {:.2} m; gyro bias [°/s] {:?}",
        args.out.display(),
        meta.samples,
        meta.duration_s,
        meta.steps,
        meta.distance_m,
        meta.gyro_bias_deg_s
    )
    .map_err(|e| Failure::Other(e.into()))?;
    Ok(())
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// A future that resolves on SIGINT (Ctrl-C) or SIGTERM. The handlers are installed here,
/// not when the future is first polled: the server says "listening" before its accept loop
/// first polls it, and a SIGTERM in between (a test stopping a server it has just used, on a
/// loaded machine) would otherwise meet the default action and kill the process unclean.
fn shutdown_signal() -> io::Result<impl Future<Output = ()> + Send + 'static> {
    #[cfg(unix)]
    let stop = {
        use tokio::signal::unix::{SignalKind, signal};
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        async move {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        }
    };
    #[cfg(not(unix))]
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    Ok(async move {
        stop.await;
        tracing::info!("shutting down: finishing requests, handing running jobs back");
    })
}

/// How long `serve` waits at start for its write check (another process may hold the lock:
/// `pednav keys create` at the same moment).
const WRITE_CHECK_WAIT: Duration = Duration::from_secs(10);

/// `--db`'s value: `sqlite:PATH`, a bare path (SQLite) or `postgres://…`.
fn db_location(db: &std::path::Path) -> Result<pednav::store::Location, Failure> {
    pednav::store::Location::parse(db.as_os_str())
        .map_err(|e| Failure::Bad(BadInput(format!("--db {e}"))))
}

/// A database that visibly cannot be made (no directory for the file) is the flag's fault.
fn check_location(db: &pednav::store::Location) -> Result<(), Failure> {
    match db.problem() {
        Some(problem) => Err(Failure::Bad(BadInput(format!("--db {problem}")))),
        None => Ok(()),
    }
}

fn run_serve(args: &ServeArgs) -> Result<(), Failure> {
    // Said before anything else.
    let db = db_location(&args.db)?;
    check_location(&db)?;
    if args.max_db_mib.is_some() && matches!(db, pednav::store::Location::Postgres(_)) {
        return Err(Failure::Bad(BadInput(
            "--max-db-mib caps a SQLite database; on Postgres use the database server's own \
             limits"
                .into(),
        )));
    }
    tracing_subscriber::fmt()
        .with_writer(io::stderr)
        .with_max_level(tracing::Level::INFO)
        .with_ansi(io::stderr().is_terminal())
        .init();
    let config = pednav::Config {
        workers: args.workers,
        body_limit: (args.max_upload_mib as usize) << 20,
        max_db_bytes: args.max_db_mib.map(|m| m << 20),
        lease: std::time::Duration::from_secs(args.job_lease_s),
        live_abandon: std::time::Duration::from_secs(args.live_abandon_s),
        live_lease: std::time::Duration::from_secs(args.live_lease_s),
        public_url: args.public_url.clone(),
        web: pednav::web::WebConfig {
            assets_dir: args.assets_dir.clone(),
            tiles_url: args.tiles_url.clone(),
        },
        limits: pednav::limits::Limits {
            header_timeout: std::time::Duration::from_secs(args.header_timeout_s),
            body_timeout: std::time::Duration::from_secs(args.body_timeout_s),
            max_connections: args.max_connections as usize,
            sockets_per_key: args.max_sockets_per_key as usize,
        },
        ..pednav::Config::new(db.clone())
    };
    runtime()?.block_on(async {
        // The database first: "listening" is said only by a server that can answer.
        let store =
            match pednav::store::Store::open_capped(db.clone(), args.max_db_mib.map(|m| m << 20))
                .await
            {
                Ok(s) => s,
                Err(e) => {
                    return Err(match pednav::store::Unwritable::of_open(&e) {
                        // A file that is not a database, or cannot be opened to write, is the
                        // flag's fault; anything else (a full disk) is the machine's.
                        Some(u) if u.is_the_files() => {
                            Failure::Bad(BadInput(format!("--db {db}: {u}")))
                        }
                        _ => Failure::Other(anyhow::Error::new(e).context(format!("{db}"))),
                    });
                }
            };
        // A server that cannot write is not ready for anything: say why before listening.
        if let Err(u) = store.writable(WRITE_CHECK_WAIT).await {
            store.close().await;
            let line = format!("--db {db}: {u}; the server needs a database it can write");
            return Err(if u.is_the_files() {
                Failure::Bad(BadInput(line))
            } else {
                Failure::Other(anyhow::anyhow!(line))
            });
        }
        // A full one is still served (its walks can be read and deleted to make room), but
        // not ready for new work: `/healthz` says 503 until there is room.
        if let Err(u) = store.room().await.and_then(|r| r.check()) {
            tracing::warn!(
                "--db {}: {u}; /healthz answers 503 until there is room",
                args.db.display()
            );
        }
        let shutdown = shutdown_signal().context("installing the signal handlers")?;
        let listener = match tokio::net::TcpListener::bind(args.listen.as_str()).await {
            Ok(l) => l,
            Err(e) => {
                store.close().await;
                return Err(Failure::Bad(BadInput(format!(
                    "--listen {}: {e}",
                    args.listen
                ))));
            }
        };
        tracing::info!(
            "pednav listening on http://{}, database {db}",
            listener.local_addr().context("the listening address")?,
        );
        pednav::server::serve_store(config, store, listener, shutdown)
            .await
            .context("serving")?;
        Ok(())
    })
}

fn run_keys(args: &KeysArgs) -> Result<(), Failure> {
    let db = db_location(&args.db)?;
    // Only `create` may make a SQLite database: listing or revoking in a mistyped path would
    // otherwise leave an empty database there and report no keys.
    if let pednav::store::Location::Sqlite(path) = &db
        && !matches!(args.action, KeysAction::Create { .. })
        && !path.exists()
    {
        return Err(Failure::Bad(BadInput(format!(
            "{}: no database there (`pednav keys create` makes one)",
            path.display()
        ))));
    }
    check_location(&db)?;
    runtime()?.block_on(async {
        let store = pednav::store::Store::open(db.clone())
            .await
            .with_context(|| format!("{db}"))?;
        let mut out = io::stdout().lock();
        let result = match &args.action {
            KeysAction::Create { name } => {
                let (key, secret) = store.create_key(name).await.context("creating the key")?;
                writeln!(
                    out,
                    "created key {} ({}); it is shown only once:",
                    key.id, key.name
                )
                .and_then(|()| writeln!(out, "{secret}"))
                .map_err(|e| Failure::Other(e.into()))
            }
            KeysAction::List => {
                let keys = store.list_keys().await.context("listing the keys")?;
                keys.iter()
                    .try_for_each(|k| {
                        writeln!(
                            out,
                            "{}\t{}\tcreated {}\t{}",
                            k.id,
                            k.name,
                            k.created_at,
                            k.revoked_at
                                .as_ref()
                                .map_or("active".to_string(), |r| format!("revoked {r}"))
                        )
                    })
                    .map_err(|e| Failure::Other(e.into()))
            }
            KeysAction::Revoke { id } => match store.revoke_key(*id).await {
                Ok(()) => writeln!(out, "revoked key {id}").map_err(|e| Failure::Other(e.into())),
                Err(pednav::store::StoreError::NotFound) => {
                    Err(Failure::Bad(BadInput(format!("no key {id}"))))
                }
                Err(pednav::store::StoreError::Conflict(m)) => Err(Failure::Bad(BadInput(m))),
                Err(e) => Err(Failure::Other(e.into())),
            },
        };
        store.close().await;
        result
    })
}
