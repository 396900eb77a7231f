//! Real walks recorded by other people (see `tests/data/README.md` for their sources and
//! licences), processed by the real binary with default settings, format and units aside.
//! Each figure stands beside what the issue asks and what published peers reach.

use std::path::{Path, PathBuf};
use std::process::Command;

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn process(file: &str, extra: &[&str]) -> serde_json::Value {
    let path = data(file);
    let out = Command::new(env!("CARGO_BIN_EXE_pednav"))
        .arg("process")
        .arg(&path)
        .args(extra)
        .arg("--json")
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key}: {v}"))
}

const OPENSHOE: &str = "openshoe/Measurement_100521_44_data_inert.txt";
const PYSHOE: &str = "pyshoe-vicon/2017-11-22-11-22-03.csv";
const PYSHOE_VICON: &str = "pyshoe-vicon/2017-11-22-11-22-03_vicon.csv";
const XIO: &str = "xio/short_walk.csv";

/// x-io's short walk, a closed loop of about 24 m. Issue target 0.08 m; x-io's own algorithm
/// ends 0.082 m from the start, PyShoe 0.55 m. Seen here: 0.046 m.
#[test]
fn xio_short_walk_closes_within_8_cm() {
    const TARGET_M: f64 = 0.08;
    let v = process(XIO, &[]);
    assert!(num(&v, "rpe_m") <= TARGET_M, "{v}");
    // The export repeats 205 rows; they are dropped and said so.
    assert_eq!(v["ingest"]["duplicates_dropped"], 205);
    assert_eq!(v["ingest"]["format"], "xio");
    assert_eq!(v["rotation"]["detected"], false);
    assert!((20.0..28.0).contains(&num(&v, "distance_m")), "{v}");
}

/// PyShoe's VICON trial: mean 2-D error against the VICON track after fitting the heading.
/// Issue target 0.040 m; PyShoe reaches 0.042 m. Seen here: 0.034 m smoothed, 0.035 m with the
/// forward filter alone (`--no-smoothing`, what live tracking gives). The reference leaves out
/// the 77 rows where VICON lost the marker (tests/data/README.md).
#[test]
fn pyshoe_vicon_mean_error_within_4_cm() {
    const TARGET_M: f64 = 0.040;
    let vicon = data(PYSHOE_VICON);
    let v = process(
        PYSHOE,
        &["--reference", vicon.to_str().unwrap(), "--fit-heading"],
    );
    assert_eq!(v["heading_fitted"], true);
    assert!(num(&v, "mean_hpe_m") <= TARGET_M, "{v}");
    assert!(num(&v, "max_hpe_m") < 0.15, "{v}");
    // The trial ends 0.06 m from its start (README): the return error is of that size.
    assert!(num(&v, "rpe_m") < 0.1, "{v}");
    assert_eq!(v["reference_points"], 6413);
}

/// OpenShoe's run 44, a closed loop of about 77 m (returned within ±1 cm). Issue target
/// 0.10 m; PyShoe reaches 0.16 m. Seen here: 0.043 m. The mean of a 1.8 s standstill carries
/// about ±0.015 °/s of vertical-bias error, worth about ±0.07 m on this loop, so 0.043 m
/// means "comfortably under 0.10 m", no more.
#[test]
fn openshoe_run_44_closes_within_10_cm() {
    const TARGET_M: f64 = 0.10;
    let v = process(OPENSHOE, &[]);
    assert!(num(&v, "rpe_m") <= TARGET_M, "{v}");
    assert_eq!(v["ingest"]["format"], "openshoe");
    assert_eq!(v["samples"], 12239);
    // 77 m walked (README): the footfall distance within 3 %.
    assert!((num(&v, "distance_m") - 77.0).abs() < 0.03 * 77.0, "{v}");
    // The standstill is cut where the foot starts to move, about a second before the motion
    // thresholds trip (at 2.7 s): what is left is about 1.8 s.
    let still = num(&v["alignment"], "duration_s");
    assert!((1.5..2.3).contains(&still), "{v}");
}

/// The same walks through the other detectors: each finds the stances and keeps the loop
/// closed to within 1 % of the distance (SHOE, the default, does far better above).
#[test]
fn every_detector_works_on_every_walk() {
    for file in [OPENSHOE, PYSHOE, XIO] {
        for detector in ["shoe", "ared", "mv", "mag"] {
            let v = process(file, &["--detector", detector]);
            let pct = num(&v, "rpe_percent");
            assert!(pct < 1.0, "{file} with {detector}: {pct} %");
        }
    }
}
