//! Black-box tests of the `pednav` binary: simulate a walk, process it, and feed it bad input.

use crate::common::{json, pednav};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn simulate(dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.to_str().expect("utf-8 path");
    let mut args = vec!["simulate", "--out", out, "--rounds", "1"];
    args.extend_from_slice(extra);
    let o = pednav(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["imu.csv", "truth.csv", "meta.json"] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    dir.join("imu.csv")
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number: {v}"))
}

/// The keys the issue lists for `--json`, each present (the reference ones as null).
#[test]
fn process_json_has_every_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let imu = simulate(dir.path(), &[]);
    let v = json(&pednav(&["process", imu.to_str().unwrap(), "--json"]));
    for key in [
        "samples",
        "duration_s",
        "distance_m",
        "rpe_m",
        "rpe_percent",
        "zupt_fraction",
        "gyro_bias_deg_s",
        "rotation",
    ] {
        assert!(!v[key].is_null(), "{key} missing: {v}");
    }
    for key in ["mean_hpe_m", "max_hpe_m", "max_pe_north_m", "max_pe_east_m"] {
        assert!(
            v.get(key).is_some_and(|x| x.is_null()),
            "{key} must be null without a reference"
        );
    }
    assert_eq!(v["gyro_bias_deg_s"].as_array().map(|a| a.len()), Some(3));
    assert_eq!(v["rotation"]["mode"], "none");
    assert_eq!(v["rotation"]["detected"], false);
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("meta.json")).unwrap()).unwrap();
    assert_eq!(v["samples"].as_u64(), meta["samples"].as_u64());
}

/// The simulated walk processed by the binary: the distance matches the truth, the loop
/// closes, and `--reference truth.csv` gives errors of the same size as the return error.
#[test]
fn a_simulated_rotating_walk_end_to_end() {
    let dir = tempfile::tempdir().expect("tempdir");
    let imu = simulate(
        dir.path(),
        &["--scheme", "2", "--rate-deg-s", "6", "--seed", "3"],
    );
    let truth = dir.path().join("truth.csv");
    let traj = dir.path().join("traj.csv");
    let full = dir.path().join("full");
    let v = json(&pednav(&[
        "process",
        imu.to_str().unwrap(),
        "--reference",
        truth.to_str().unwrap(),
        "--trajectory",
        traj.to_str().unwrap(),
        "--out",
        full.to_str().unwrap(),
        "--json",
    ]));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("meta.json")).unwrap()).unwrap();
    let true_distance = meta["distance_m"].as_f64().unwrap();
    // Distance from footfalls within 1 % of the truth; the loop closes within 0.2 %.
    assert!(
        (num(&v, "distance_m") - true_distance).abs() < 0.01 * true_distance,
        "{v}"
    );
    assert!(num(&v, "rpe_percent") < 0.2, "{v}");
    assert!(num(&v, "mean_hpe_m") < 0.1, "{v}");
    assert!(num(&v, "max_hpe_m") >= num(&v, "mean_hpe_m"));
    assert_eq!(v["heading_fitted"], false);
    // `auto` found the platform turning at about 6 °/s.
    assert_eq!(v["rotation"]["detected"], true);
    assert!(
        (v["rotation"]["rate_deg_s"].as_f64().unwrap() - 6.0).abs() < 0.5,
        "{v}"
    );

    // --trajectory: a row per sample.
    let rows = std::fs::read_to_string(&traj).unwrap();
    let mut lines = rows.lines();
    assert_eq!(lines.next(), Some("t,north,east,down"));
    assert_eq!(lines.count() as u64, v["samples"].as_u64().unwrap());
    // --out: the full output files.
    for f in [
        "trajectory.csv",
        "biases.csv",
        "stances.csv",
        "footfalls.csv",
    ] {
        assert!(full.join(f).is_file(), "{f}");
    }
    let footfalls = std::fs::read_to_string(full.join("footfalls.csv")).unwrap();
    assert_eq!(
        footfalls.lines().count() as u64 - 1,
        v["steps"].as_u64().unwrap()
    );
}

/// Fitting the heading undoes a wrong initial heading: with `--heading-deg 30` the raw errors
/// are large, the fitted ones small, and the fit reports about −30°.
#[test]
fn fit_heading_undoes_a_wrong_start_heading() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Error-free, so what the fit undoes is the wrong start heading alone.
    let imu = simulate(dir.path(), &["--seed", "5", "--perfect"]);
    let truth = dir.path().join("truth.csv");
    let args = |fit: bool| {
        let mut a = vec![
            "process".to_string(),
            imu.to_str().unwrap().to_string(),
            "--reference".into(),
            truth.to_str().unwrap().to_string(),
            "--heading-deg".into(),
            "30".into(),
            "--json".into(),
        ];
        if fit {
            a.push("--fit-heading".into());
        }
        a
    };
    let raw = json(
        &Command::new(env!("CARGO_BIN_EXE_pednav"))
            .args(args(false))
            .output()
            .unwrap(),
    );
    let fitted = json(
        &Command::new(env!("CARGO_BIN_EXE_pednav"))
            .args(args(true))
            .output()
            .unwrap(),
    );
    assert!(num(&raw, "mean_hpe_m") > 1.0, "{raw}");
    assert_eq!(fitted["heading_fitted"], true);
    assert!(
        (num(&fitted, "heading_fit_deg") + 30.0).abs() < 0.1,
        "{fitted}"
    );
    // Error-free, what is left is the stance edges the detector still takes for stance (the
    // weighted ZUPT keeps them to a few mm: seen 1.9 mm mean, 4.3 mm max).
    assert!(num(&fitted, "mean_hpe_m") < 0.01, "{fitted}");
}

fn expect_bad_input(out: &Output, file: &Path, needles: &[&str]) {
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err.trim_end();
    assert!(!line.contains('\n'), "one line: {err:?}");
    assert!(
        line.contains(&file.display().to_string()),
        "names the file: {line}"
    );
    for n in needles {
        assert!(line.contains(n), "{n:?} in {line:?}");
    }
    assert!(out.stdout.is_empty(), "nothing on stdout");
}

/// Bad input exits 2 with one line naming the file, the line and the problem.
#[test]
fn bad_input_names_file_line_and_problem() {
    let dir = tempfile::tempdir().expect("tempdir");
    let write = |name: &str, body: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let ok_rows = "0,0,0,9.81,0,0,0\n0.005,0,0,9.81,0,0,0\n";
    let cases: Vec<(PathBuf, Vec<&str>)> = vec![
        (
            write(
                "nan.csv",
                &format!("t,ax,ay,az,gx,gy,gz\n{ok_rows}0.01,NaN,0,9.81,0,0,0\n"),
            ),
            vec!["line 4"],
        ),
        (
            write(
                "back.csv",
                &format!("t,ax,ay,az,gx,gy,gz\n{ok_rows}0.001,0,0,9.81,0,0,0\n"),
            ),
            vec!["line 4"],
        ),
        (
            write(
                "short.csv",
                &format!("t,ax,ay,az,gx,gy,gz\n{ok_rows}0.01,0,0,9.81,0\n"),
            ),
            vec!["line 4"],
        ),
        (
            write(
                "text.csv",
                &format!("t,ax,ay,az,gx,gy,gz\n{ok_rows}0.01,0,zero,9.81,0,0,0\n"),
            ),
            vec!["line 4"],
        ),
        (write("header.csv", "time,a,b\n1,2,3\n"), vec!["line 1"]),
        (write("empty.csv", ""), vec![]),
    ];
    for (path, needles) in cases {
        let out = pednav(&["process", path.to_str().unwrap(), "--json"]);
        expect_bad_input(&out, &path, &needles);
    }
    let missing = dir.path().join("missing.csv");
    expect_bad_input(
        &pednav(&["process", missing.to_str().unwrap()]),
        &missing,
        &[],
    );
}

/// What the navigation core refuses is named by the line it came from too.
#[test]
fn a_gap_the_strapdown_cannot_bridge_names_its_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    let mut t = 0.0;
    for k in 0..500 {
        t += if k == 400 { 1.0 } else { 0.005 };
        csv.push_str(&format!("{t:.3},0,0,9.81,0,0,0\n"));
    }
    let path = dir.path().join("gap.csv");
    std::fs::write(&path, csv).unwrap();
    let out = pednav(&["process", path.to_str().unwrap()]);
    // Row 401 (line 402) comes a second after the one before it.
    expect_bad_input(&out, &path, &["line 402", "gap of 1.000 s"]);
}

/// A walk that never stands still cannot be aligned: bad input, and the message says why and
/// over which span it searched. (A walk that merely starts moving aligns at its first stance:
/// nav's `start` tests.) Here the sensor turns at 1 rad/s and shakes (±3 m/s² at 2 Hz) the
/// whole time: a steady turn with the accelerometer still would read as a °/s gyro at rest,
/// which the unit check names instead (`ingest::validate`).
#[test]
fn a_walk_without_a_standstill_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for k in 0..400 {
        let t = k as f64 * 0.005;
        let az = 9.81 + 3.0 * (std::f64::consts::TAU * 2.0 * t).sin();
        csv += &format!("{t},0,0,{az},0,0,1\n");
    }
    let path = dir.path().join("turning.csv");
    std::fs::write(&path, csv).unwrap();
    let out = pednav(&["process", path.to_str().unwrap()]);
    expect_bad_input(
        &out,
        &path,
        &["standstill", "between t = 0.000 s and t = 1.995 s"],
    );
}

/// The human-readable summary names the walk and its main figures.
#[test]
fn the_summary_reads_well() {
    let dir = tempfile::tempdir().expect("tempdir");
    let imu = simulate(dir.path(), &[]);
    let out = pednav(&["process", imu.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "samples",
        "distance",
        "end point",
        "m from the start",
        "gyro bias",
        "rotation none",
    ] {
        assert!(text.contains(needle), "{needle:?} in\n{text}");
    }
    assert!(!text.contains("return position error"), "{text}");
    // Declared a loop, the same figure is its return error, and the JSON says which.
    let out = pednav(&["process", imu.to_str().unwrap(), "--loop"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("return position error"), "{text}");
    for (args, closed) in [(&[][..], false), (&["--loop"][..], true)] {
        let mut a = vec!["process", imu.to_str().unwrap(), "--json"];
        a.extend_from_slice(args);
        let v: serde_json::Value = serde_json::from_slice(&pednav(&a).stdout).unwrap();
        assert_eq!(v["closed_loop"], closed, "{args:?}");
    }
}

/// The paper's own sensor format end to end: a simulated walk written as a MicroStrain
/// 3DM-GX3-25 binary stream of 0xC2 records (accel in g and rates in rad/s as big-endian f32,
/// a u32 timer at 62,500 ticks per second, a u16 sum of the preceding bytes) gives the same
/// walk as its CSV, up to the f32 rounding of the record.
#[test]
fn a_microstrain_binary_stream_gives_the_same_walk_as_its_csv() {
    let dir = tempfile::tempdir().expect("tempdir");
    let imu = simulate(dir.path(), &["--scheme", "2", "--seed", "2"]);
    let csv = std::fs::read_to_string(&imu).unwrap();
    let mut bin = Vec::new();
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let mut rec = vec![0xC2u8];
        for a in &v[1..4] {
            rec.extend_from_slice(&((a / 9.80665) as f32).to_be_bytes());
        }
        for w in &v[4..7] {
            rec.extend_from_slice(&(*w as f32).to_be_bytes());
        }
        // The simulator samples at 200 Hz: 312.5 ticks, so round to the nearest tick.
        rec.extend_from_slice(&((v[0] * 62_500.0).round() as u32).to_be_bytes());
        let sum: u16 = rec.iter().fold(0u16, |s, b| s.wrapping_add(u16::from(*b)));
        rec.extend_from_slice(&sum.to_be_bytes());
        assert_eq!(rec.len(), 31);
        bin.extend_from_slice(&rec);
    }
    let path = dir.path().join("walk.bin");
    std::fs::write(&path, &bin).unwrap();
    let from_bin = json(&pednav(&["process", path.to_str().unwrap(), "--json"]));
    let from_csv = json(&pednav(&["process", imu.to_str().unwrap(), "--json"]));
    assert_eq!(from_bin["ingest"]["format"], "microstrain");
    assert_eq!(from_bin["samples"], from_csv["samples"]);
    assert_eq!(from_bin["steps"], from_csv["steps"]);
    assert_eq!(from_bin["rotation"]["mode"], from_csv["rotation"]["mode"]);
    // f32 keeps 7 digits and the timer 16 µs: the two walks agree to a few mm.
    let d = num(&from_bin, "distance_m") - num(&from_csv, "distance_m");
    assert!(d.abs() < 0.01, "distance differs by {d} m");
    let e = num(&from_bin, "rpe_m") - num(&from_csv, "rpe_m");
    assert!(e.abs() < 0.01, "return error differs by {e} m");
}
