//! MicroStrain SensorConnect exports, both layouts, read unmodified with `Format::Auto` from
//! the real excerpts in `tests/data/sensorconnect/` (attribution in `tests/data/README.md`),
//! and through the binary: defaults alone, and a clear answer to `--format microstrain`.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::Command;

use pednav::ingest::{Format, G, IngestOptions, SampleReader};
use pednav::nav::ImuSample;

/// The files print up to 9 decimals; parsing and the g → m/s² factor lose nothing near that.
const VALUE_TOLERANCE: f64 = 1e-9;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/sensorconnect")
        .join(name)
}

fn read(name: &str) -> (Format, Vec<ImuSample>) {
    let file = File::open(data(name)).unwrap();
    let reader = SampleReader::new(BufReader::new(file), &IngestOptions::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let format = reader.format();
    let samples = reader
        .collect::<Result<Vec<_>, _>>()
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    (format, samples)
}

fn close(what: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() < VALUE_TOLERANCE,
        "{what}: {got} != {want}"
    );
}

#[test]
fn scaled_layout_reads_g_and_rad_s() {
    let (format, s) = read("SensorConnectData_31_first400.csv");
    assert_eq!(format, Format::SensorConnect);
    assert_eq!(s.len(), 400, "every data row");
    // Row 2 of the file: 0,0.580411494,0.159624532,-0.801277399,0.003722398,-0.002670883,…
    close("t0", s[0].t, 0.0);
    close("ax0", s[0].accel.x, 0.580411494 * G);
    close("az0", s[0].accel.z, -0.801277399 * G);
    close("gx0", s[0].gyro.x, 0.003722398);
    close("gy0", s[0].gyro.y, -0.002670883);
    close("t1", s[1].t, 0.00499712);
    close("t_last", s[399].t, 1.994997025);
    // g became m/s²: at rest the magnitude is about 1 g.
    assert!(
        (s[0].accel.norm() / G - 1.0).abs() < 0.02,
        "{}",
        s[0].accel.norm()
    );
}

#[test]
fn estimated_layout_reads_m_s2_and_rad_s_and_its_flags() {
    let (format, s) = read("SensorConnectData_43_first400.csv");
    assert_eq!(format, Format::SensorConnect);
    assert_eq!(s.len(), 400);
    // Row 2: 0,-4.516490459,1,-1.869551539,1,-8.540779114,1,0.005204532,1,-0.005297759,1,…
    close("ax0", s[0].accel.x, -4.516490459);
    close("ay0", s[0].accel.y, -1.869551539);
    close("az0", s[0].accel.z, -8.540779114);
    close("gx0", s[0].gyro.x, 0.005204532);
    close("gy0", s[0].gyro.y, -0.005297759);
    close("t_last", s[399].t, 1.595802069);
    assert!((s[0].accel.norm() / G - 1.0).abs() < 0.02);
}

#[test]
fn the_binary_processes_an_export_with_defaults_and_explains_format_microstrain() {
    let file = data("SensorConnectData_31_first400.csv");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_pednav"))
            .arg("process")
            .arg(&file)
            .args(extra)
            .arg("--json")
            .output()
            .unwrap()
    };
    let out = run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ingest"]["format"], "sensorconnect");
    assert_eq!(v["samples"], 400);

    let out = run(&["--format", "microstrain"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(
            "line 1: this is a SensorConnect CSV export; use --format sensorconnect or leave \
             --format auto"
        ),
        "{err}"
    );
}
