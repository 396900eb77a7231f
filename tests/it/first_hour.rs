//! A new user's first hour: the README's steps with the real binary, where they went wrong.

#![cfg(unix)]

use crate::common::{BIN, pednav};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Fresh databases opened by `serve` and `keys create` started together. Before the open
/// lock, 11 of 20 such runs failed with the built binary; each run takes a fraction of a
/// second.
const RACE_RUNS: usize = 20;
/// How long the binary may take to start or stop on a loaded machine.
const PATIENCE: Duration = Duration::from_secs(30);

fn serve(db: &Path) -> Child {
    Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--workers", "1", "--db"])
        .arg(db)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav serve")
}

fn keys_create(db: &Path) -> Child {
    Command::new(BIN)
        .args(["keys", "create", "--name", "alice", "--db"])
        .arg(db)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav keys create")
}

/// The server's stderr lines, as they come.
fn lines(child: &mut Child) -> mpsc::Receiver<String> {
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The address the server says it listens on, or everything it said before it exited.
fn listening(rx: &mpsc::Receiver<String>) -> Result<String, String> {
    let mut said = Vec::new();
    let deadline = Instant::now() + PATIENCE;
    while let Ok(line) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        if let Some(rest) = line.split("listening on http://").nth(1) {
            return Ok(rest.split(',').next().unwrap_or_default().to_string());
        }
        said.push(line);
    }
    Err(said.join("\n"))
}

fn stop(child: &mut Child) -> std::process::ExitStatus {
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(killed.success());
    child.wait().expect("wait for pednav serve")
}

fn text(o: &Output) -> String {
    format!(
        "status {}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_and_keys_create_on_a_fresh_database_both_succeed() {
    for run in 0..RACE_RUNS {
        let dir = tempfile::tempdir().expect("temporary directory");
        let db = dir.path().join("pednav.db");
        // Either one first, as a shell starting `serve &` and then `keys create` may.
        let (mut server, keys) = if run % 2 == 0 {
            let s = serve(&db);
            (s, keys_create(&db))
        } else {
            let k = keys_create(&db);
            (serve(&db), k)
        };
        let rx = lines(&mut server);
        let keys = keys.wait_with_output().expect("keys create");
        assert!(
            keys.status.success(),
            "run {run}: keys create: {}",
            text(&keys)
        );
        let stdout = String::from_utf8_lossy(&keys.stdout);
        let key = stdout.lines().last().unwrap_or_default();
        assert!(
            key.len() >= 32 && !key.contains(' '),
            "run {run}: the last line is not a key: {stdout:?}"
        );
        let addr = listening(&rx).unwrap_or_else(|said| {
            let _ = server.kill();
            panic!("run {run}: the server did not listen; it said:\n{said}")
        });
        let sessions = reqwest::Client::new()
            .get(format!("http://{addr}/v1/sessions"))
            .bearer_auth(key)
            .send()
            .await
            .expect("request");
        assert_eq!(
            sessions.status(),
            reqwest::StatusCode::OK,
            "run {run}: the new key is not taken"
        );
        let status = stop(&mut server);
        let rest: Vec<String> = rx.try_iter().collect();
        assert!(
            status.success(),
            "run {run}: serve exited {status}:\n{}",
            rest.join("\n")
        );
    }
}

#[test]
fn serve_on_a_missing_directory_says_why_once_and_never_listens() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let db = dir.path().join("missing").join("x.db");
    let out = Command::new(BIN)
        .args(["serve", "--listen", "127.0.0.1:0", "--db"])
        .arg(&db)
        .output()
        .expect("run pednav serve");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(!stderr.contains("listening"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains("--db") && stderr.contains("no directory"),
        "names the flag and the reason: {stderr}"
    );
    let missing = dir.path().join("missing");
    assert_eq!(
        stderr.matches(&*missing.to_string_lossy()).count(),
        2,
        "the path, then the directory, each once: {stderr}"
    );
    assert!(!missing.exists(), "nothing was created");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_resolves_a_host_name() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let mut server = Command::new(BIN)
        .args(["serve", "--listen", "localhost:0", "--workers", "1", "--db"])
        .arg(dir.path().join("pednav.db"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav serve");
    let rx = lines(&mut server);
    let addr = listening(&rx).unwrap_or_else(|said| {
        let _ = server.kill();
        panic!("`--listen localhost:0` was refused:\n{said}")
    });
    let health = reqwest::get(format!("http://{addr}/healthz"))
        .await
        .expect("request");
    assert_eq!(health.status(), reqwest::StatusCode::OK);
    assert!(stop(&mut server).success());
}

/// `--help` lists the values a named choice takes, shows the simulator's defaults, and says
/// that a unit flag overrides the format's own units (it does, for every format).
#[test]
fn help_lists_the_values_and_the_defaults() {
    let help = String::from_utf8(pednav(&["process", "--help"]).stdout).expect("UTF-8");
    let flag = |name: &str| -> String {
        // The flag's entry: its line and the indented ones after it.
        let at = help
            .find(&format!("--{name} <"))
            .unwrap_or_else(|| panic!("--{name} in\n{help}"));
        let rest = &help[at..];
        let end = rest[1..].find("\n  -").map_or(rest.len(), |e| e + 1);
        rest[..end].split_whitespace().collect::<Vec<_>>().join(" ")
    };
    for (name, values) in [
        (
            "format",
            "auto, csv, xio, pyshoe, openshoe, microstrain, sensorconnect, px4, movella, xsens, shimmer, sensorlogger, phyphox, metawear, columns",
        ),
        ("accel-unit", "mps2, g"),
        ("gyro-unit", "rad, deg"),
        ("detector", "shoe, ared, mv, mag"),
    ] {
        let entry = flag(name);
        assert!(
            entry.contains(&format!("[possible values: {values}]")),
            "--{name}: {entry}"
        );
    }
    let accel = flag("accel-unit");
    assert!(
        accel.contains("overrides") && !accel.contains("know their own"),
        "{accel}"
    );

    let help = String::from_utf8(pednav(&["simulate", "--help"]).stdout).expect("UTF-8");
    let sim = nav::sim::SimConfig::default();
    for (name, default) in [
        ("rounds", sim.rounds.to_string()),
        ("seed", sim.seed.to_string()),
        ("rate-hz", sim.rate_hz.to_string()),
        ("standstill-s", sim.initial_standstill_s.to_string()),
    ] {
        let at = help.find(&format!("--{name} <")).expect("the flag");
        let entry: String = help[at..].lines().take(2).collect();
        assert!(
            entry.contains(&format!("[default: --config's, else {default}]")),
            "--{name}: {entry}"
        );
    }
}

/// `--fit-heading` needs `--reference`, as `fit_heading` needs a reference track in the API:
/// refused, exit 2, naming the flag it needs.
#[test]
fn fit_heading_without_a_reference_is_refused() {
    let out = pednav(&["process", crate::common::SHORT_WALK, "--fit-heading"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(stderr.contains("--reference"), "{stderr}");
    assert!(out.stdout.is_empty(), "nothing processed: {}", text(&out));
}

/// One duplicate row: "1 duplicate row dropped, 1 warning", not "1 warnings".
#[test]
fn counts_of_one_are_singular() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let sim = dir.path().join("sim");
    let out = pednav(&[
        "simulate",
        "--out",
        sim.to_str().expect("UTF-8"),
        "--rounds",
        "1",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    // A simulated walk has no duplicate rows and no warnings of its own.
    let walk = std::fs::read_to_string(sim.join("imu.csv")).expect("the walk");
    let mut lines: Vec<&str> = walk.lines().collect();
    lines.insert(500, lines[499]);
    let file = dir.path().join("walk.csv");
    std::fs::write(&file, lines.join("\n") + "\n").expect("write");
    let out = pednav(&["process", file.to_str().expect("UTF-8 path")]);
    assert!(out.status.success(), "{}", text(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("input: 1 duplicate row dropped, 1 warning\n"),
        "{stdout}"
    );
}

/// A `--config` file that is missing or not a simulation config is bad input (exit 2), as a
/// missing walk is for `process`.
#[test]
fn simulate_with_a_bad_config_exits_2() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let bad = dir.path().join("sim.json");
    std::fs::write(&bad, "{\"rounds\": \"ten\"}").expect("write");
    let missing = dir.path().join("none.json");
    for config in [&missing, &bad] {
        let out = pednav(&[
            "simulate",
            "--out",
            dir.path().join("out").to_str().expect("UTF-8"),
            "--config",
            config.to_str().expect("UTF-8"),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}", text(&out));
        assert!(stderr.contains(&*config.to_string_lossy()), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
    }
    let out = pednav(&[
        "simulate",
        "--out",
        dir.path().join("out").to_str().expect("UTF-8"),
        "--rate-hz=-5",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
}

/// The request log gives its duration in milliseconds to the microsecond, not as f64's
/// seventeen digits (`ms=10.934308999999999`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_request_log_rounds_its_duration() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let mut server = serve(&dir.path().join("pednav.db"));
    let rx = lines(&mut server);
    let addr = listening(&rx).unwrap_or_else(|said| {
        let _ = server.kill();
        panic!("the server did not listen; it said:\n{said}")
    });
    for _ in 0..5 {
        let health = reqwest::get(format!("http://{addr}/healthz"))
            .await
            .expect("request");
        assert_eq!(health.status(), reqwest::StatusCode::OK);
    }
    let deadline = Instant::now() + PATIENCE;
    let mut seen = Vec::new();
    while seen.len() < 5 {
        let line = rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("a request logged");
        if let Some(ms) = line.split(" ms=").nth(1) {
            seen.push(ms.split_whitespace().next().unwrap_or_default().to_string());
        }
    }
    for ms in &seen {
        let (whole, frac) = ms.split_once('.').unwrap_or((ms, ""));
        assert!(
            whole.parse::<u64>().is_ok() && frac.len() == 3 && frac.parse::<u64>().is_ok(),
            "ms={ms}: milliseconds to three decimals"
        );
    }
    assert!(stop(&mut server).success());
}

/// `pednav process … --json | head -c 100`: the reader leaves early, and pednav stops quietly
/// (it said "pednav: Broken pipe (os error 32)" and exited 1).
#[test]
fn a_reader_that_leaves_early_is_no_error() {
    let mut child = Command::new(BIN)
        .args(["process", crate::common::SHORT_WALK, "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start pednav process");
    // Gone before the walk is processed (it prints only at the end).
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait for pednav process");
    assert!(out.status.success(), "{}", text(&out));
    assert!(out.stderr.is_empty(), "{}", text(&out));
}
