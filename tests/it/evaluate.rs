//! `pednav evaluate`: the control-point maths on constructed tracks with known answers, the
//! truth readers, discovery on a small development set built from `tests/data/`, and the
//! binary's table and `--json` against `pednav process` on the same walks.

use crate::common::{json, pednav};
use nav::nalgebra::{Rotation2, Vector2};
use pednav::evaluate::discover::{self, Found};
use pednav::evaluate::gcp::{self, Pairing, TrackFrame};
use pednav::evaluate::truth::{self, ControlPoint};
use pednav::evaluate::{Truth, Walk};
use std::path::{Path, PathBuf};

/// Closed-form answers computed in f64 over a few dozen points: agreement to 1e-9 m.
const EXACT_M: f64 = 1e-9;
/// The recovered rotation, from exact pairs: 1e-6° is far below any error worth reporting.
const EXACT_DEG: f64 = 1e-6;
/// A track sampled every 1 cm passes within 5 mm of any point on it: the nearest sample is
/// that close, not closer.
const SAMPLE_SPACING_M: f64 = 0.01;

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

fn points(xy: &[(f64, f64)]) -> Vec<ControlPoint> {
    xy.iter()
        .enumerate()
        .map(|(i, &(x, y))| ControlPoint {
            stride: i as u64,
            x,
            y,
        })
        .collect()
}

/// A polyline through `corners`, sampled every [`SAMPLE_SPACING_M`].
fn polyline(corners: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut out = vec![corners[0]];
    for w in corners.windows(2) {
        let n = ((w[1] - w[0]).norm() / SAMPLE_SPACING_M).ceil().max(1.0) as usize;
        out.extend((1..=n).map(|k| w[0] + (w[1] - w[0]) * (k as f64 / n as f64)));
    }
    out
}

/// A zig-zag walk of footprints in the z-up floor frame.
const FLOOR: [(f64, f64); 8] = [
    (0.0, 0.0),
    (0.7, 0.1),
    (1.4, -0.1),
    (2.1, 0.3),
    (2.6, 0.9),
    (2.9, 1.6),
    (2.7, 2.3),
    (2.2, 2.8),
];

/// The floor walk as a NED track would show it: mirrored (z down), turned by `deg` about the
/// start, and shifted so the start is elsewhere.
fn as_ned(deg: f64) -> Vec<Vector2<f64>> {
    let rot = Rotation2::new(deg.to_radians());
    FLOOR
        .iter()
        .map(|&(x, y)| v(5.0, -3.0) + rot * v(x, -y))
        .collect()
}

#[test]
fn matched_footfalls_recover_rotation_and_mirror_exactly() {
    let feet = as_ned(37.0);
    let track = polyline(&feet);
    let s = gcp::score(&track, &feet, &points(&FLOOR), TrackFrame::ZDown).unwrap();
    assert_eq!(s.pairing, Pairing::Matched);
    assert!(s.mirrored);
    // Turning by +37° in NED is turning by -37° once mirrored into the floor frame: the fit
    // turns it back by +37°.
    assert!(
        (s.rotation_deg - 37.0).abs() < EXACT_DEG,
        "{}",
        s.rotation_deg
    );
    assert!(
        s.footfall_error_m < EXACT_M && s.footfall_max_error_m < EXACT_M,
        "{s:?}"
    );
    assert!(s.end_error_m < EXACT_M, "{s:?}");
    let length: f64 = FLOOR
        .windows(2)
        .map(|w| (v(w[1].0, w[1].1) - v(w[0].0, w[0].1)).norm())
        .sum();
    assert!((s.true_length_m - length).abs() < EXACT_M);

    // The twin: the same track taken as z-up is not mirrored, and no rotation fits it.
    let wrong = gcp::score(&track, &feet, &points(&FLOOR), TrackFrame::ZUp).unwrap();
    assert!(!wrong.mirrored);
    assert!(wrong.footfall_error_m > 0.3, "{wrong:?}");
}

#[test]
fn matched_errors_are_the_pairs_distances() {
    // Every footfall 10 % farther out than its control point: no rotation helps (Σ e×r = 0),
    // so each error is 0.1 |g| and the mean is 0.1 × the mean radius.
    let feet: Vec<Vector2<f64>> = FLOOR.iter().map(|&(x, y)| v(x, y) * 1.1).collect();
    let track = polyline(&feet);
    let s = gcp::score(&track, &feet, &points(&FLOOR), TrackFrame::ZUp).unwrap();
    assert_eq!(s.pairing, Pairing::Matched);
    assert!(s.rotation_deg.abs() < EXACT_DEG, "{}", s.rotation_deg);
    let radii: Vec<f64> = FLOOR.iter().map(|&(x, y)| v(x, y).norm()).collect();
    let mean = 0.1 * radii.iter().sum::<f64>() / radii.len() as f64;
    let max = 0.1 * radii.iter().copied().fold(0.0, f64::max);
    assert!(
        (s.footfall_error_m - mean).abs() < EXACT_M,
        "{s:?} vs {mean}"
    );
    assert!((s.footfall_max_error_m - max).abs() < EXACT_M);
    let last = FLOOR[FLOOR.len() - 1];
    assert!((s.end_error_m - 0.1 * v(last.0, last.1).norm()).abs() < EXACT_M);
}

#[test]
fn nearest_is_used_when_the_counts_differ_and_finds_the_rotation() {
    let feet = as_ned(-120.0);
    let track = polyline(&feet);
    // One footfall missed: the pairing cannot be trusted, each point takes the nearest sample.
    let missed: Vec<Vector2<f64>> = feet.iter().copied().take(feet.len() - 2).collect();
    let s = gcp::score(&track, &missed, &points(&FLOOR), TrackFrame::ZDown).unwrap();
    assert_eq!(s.pairing, Pairing::Nearest);
    assert!((s.rotation_deg + 120.0).abs() < 0.5, "{}", s.rotation_deg);
    assert!(s.footfall_max_error_m < SAMPLE_SPACING_M, "{s:?}");
}

#[test]
fn nearest_error_is_the_distance_to_the_track() {
    // A straight track along x from 0 to 5 m, control points 0.2 m either side of it; their
    // Σ x·y is 0, so the best rotation is none and every point is 0.2 m off, stride 0 on it.
    let track = polyline(&[v(0.0, 0.0), v(5.0, 0.0)]);
    let cps = [(0.0, 0.0), (1.0, 0.2), (2.0, -0.2), (3.0, -0.2), (4.0, 0.2)];
    let s = gcp::score(&track, &[v(0.0, 0.0)], &points(&cps), TrackFrame::ZUp).unwrap();
    assert_eq!(s.pairing, Pairing::Nearest);
    assert!(s.rotation_deg.abs() < EXACT_DEG, "{}", s.rotation_deg);
    assert!((s.footfall_error_m - 0.16).abs() < EXACT_M, "{s:?}");
    assert!((s.footfall_max_error_m - 0.2).abs() < EXACT_M, "{s:?}");
    assert!((s.end_error_m - 1.04f64.sqrt()).abs() < EXACT_M, "{s:?}");
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn in_file_truth_leaves_out_a_held_marker() {
    let dir = tempfile::tempdir().unwrap();
    let mut csv =
        String::from("t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,gt_x_m,gt_y_m\n");
    // 5 ms rows; rows 10-19 hold one position for 45 ms (lost), rows 30-31 repeat once
    // (5 ms: the export's resampling, kept).
    for k in 0..40 {
        let (x, y) = match k {
            10..=19 => (9.0, 9.0),
            31 => (0.30, 0.0),
            _ => (k as f64 * 0.01, 0.0),
        };
        csv += &format!("{},0,0,-9.8,0,0,0,{x},{y}\n", k as f64 * 0.005);
    }
    let track = truth::read_track(&write(dir.path(), "walk.csv", &csv)).unwrap();
    assert_eq!(track.left_out, 10);
    assert_eq!(track.points.len(), 30);
    assert!(track.points.iter().all(|p| p.north != 9.0));
    assert_eq!(track.points[0].east, 0.0);

    let header = csv.lines().next().unwrap();
    let bad = format!(
        "{header}\n0,0,0,-9.8,0,0,0,0,0\n0.01,0,0,-9.8,0,0,0,0,0\n0.005,0,0,-9.8,0,0,0,0,0\n"
    );
    let e = truth::read_track(&write(dir.path(), "bad.csv", &bad)).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("line 4: time does not increase (0.005 s after 0.01 s)"),
        "{e}"
    );
}

#[test]
fn control_point_errors_name_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "w.gcp.csv", "stride,x_m,y_m\n0,0,0\n2,1,0\n");
    let e = truth::read_control_points(&p).unwrap_err().to_string();
    assert!(
        e.starts_with(&p.display().to_string()) && e.ends_with("line 3: stride 2, expected 1"),
        "{e}"
    );
    let p = write(dir.path(), "x.gcp.csv", "stride,x_m,y_m\n0,0,0\n1,abc,0\n");
    let e = truth::read_control_points(&p).unwrap_err().to_string();
    assert!(
        e.ends_with("line 3: x_m: \"abc\" is not a finite number"),
        "{e}"
    );
    let p = write(dir.path(), "y.gcp.csv", "stride,x,y\n");
    let e = truth::read_control_points(&p).unwrap_err().to_string();
    assert!(
        e.contains("line 1: header \"stride,x,y\" is not `stride,x_m,y_m`"),
        "{e}"
    );
    let p = write(dir.path(), "z.gcp.csv", "stride,x_m,y_m\n0,0,0\n");
    let e = truth::read_control_points(&p).unwrap_err().to_string();
    assert!(
        e.ends_with("1 control points; at least two are needed"),
        "{e}"
    );
}

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

const XIO: &str = "xio/short_walk.csv";
const OPENSHOE: &str = "openshoe/Measurement_100521_44_data_inert.txt";
const VICON: &str = "pyshoe-vicon/2017-11-22-11-22-03.csv";
const VICON_REF: &str = "pyshoe-vicon/2017-11-22-11-22-03_vicon.csv";

/// A development set in the shared layout, from `tests/data/`: loops in `openshoe/` and
/// `xio/`, in-file truth in `pyshoe-vicon/`, a separate reference in `vicon-ref/`, control
/// points in `gcp/` (the x-io walk with footprints made up for it), a walk without truth in
/// `other/`, a broken walk in `xio/`, and READMEs.
fn dev_set() -> tempfile::TempDir {
    let root = tempfile::tempdir().unwrap();
    let copy = |from: &str, to: &str| {
        let dst = root.path().join(to);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(data(from), dst).unwrap();
    };
    copy(OPENSHOE, "openshoe/Measurement_100521_44_data_inert.txt");
    copy(XIO, "xio/short_walk.csv");
    copy(VICON, "pyshoe-vicon/2017-11-22-11-22-03.csv");
    copy(VICON, "vicon-ref/trial.csv");
    copy(VICON_REF, "vicon-ref/trial_vicon.csv");
    copy(XIO, "gcp/walk.csv");
    copy(XIO, "other/walk.csv");
    std::fs::write(root.path().join("README.md"), "notes\n").unwrap();
    std::fs::write(root.path().join("xio/README.md"), "notes\n").unwrap();
    std::fs::write(
        root.path().join("gcp/walk.gcp.csv"),
        "stride,x_m,y_m\n0,0,0\n1,1,0\n",
    )
    .unwrap();
    std::fs::write(
        root.path().join("xio/broken.csv"),
        "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n0,0,0,0,0,0,1\n0.0025,0,zero,0,0,0,1\n",
    )
    .unwrap();
    root
}

#[test]
fn discovery_follows_the_layout() {
    let root = dev_set();
    let mut found = Found::default();
    discover::discover(root.path(), &mut found).unwrap();
    let r = |p: &str| root.path().join(p);
    let walk = |p: &str, truth: Truth| Walk {
        file: r(p),
        source: p.split('/').next().unwrap().to_string(),
        truth,
    };
    assert_eq!(
        found.walks,
        vec![
            walk("gcp/walk.csv", Truth::ControlPoints(r("gcp/walk.gcp.csv"))),
            walk("openshoe/Measurement_100521_44_data_inert.txt", Truth::Loop),
            walk(
                "pyshoe-vicon/2017-11-22-11-22-03.csv",
                Truth::Track(r("pyshoe-vicon/2017-11-22-11-22-03.csv"))
            ),
            walk(
                "vicon-ref/trial.csv",
                Truth::Track(r("vicon-ref/trial_vicon.csv"))
            ),
            walk("xio/broken.csv", Truth::Loop),
            walk("xio/short_walk.csv", Truth::Loop),
        ]
    );
    assert_eq!(found.skipped.len(), 1);
    assert_eq!(found.skipped[0].file, r("other/walk.csv"));
    assert!(
        found.skipped[0].reason.starts_with("no truth found"),
        "{:?}",
        found.skipped
    );

    // A source directory alone, and a file alone, find the same.
    let mut one = Found::default();
    discover::discover(&r("vicon-ref"), &mut one).unwrap();
    assert_eq!(one.walks, vec![found.walks[3].clone()]);
    let mut one = Found::default();
    discover::discover(&r("gcp/walk.csv"), &mut one).unwrap();
    assert_eq!(one.walks, vec![found.walks[0].clone()]);
    let e = discover::discover(&r("nowhere"), &mut one).unwrap_err();
    assert!(e.ends_with("nowhere: no such file or directory"), "{e}");
}

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

#[test]
fn json_rows_and_summaries_agree_with_process() {
    let root = dev_set();
    let v = json(&pednav(&[
        "evaluate",
        root.path().to_str().unwrap(),
        "--json",
    ]));
    let walks = v["walks"].as_array().unwrap();
    assert_eq!(walks.len(), 6);
    let row = |suffix: &str| {
        walks
            .iter()
            .find(|w| w["file"].as_str().unwrap().ends_with(suffix))
            .unwrap_or_else(|| panic!("{suffix} in {v}"))
    };

    // The loop's return error is exactly what `process` reports.
    let xio = row("xio/short_walk.csv");
    let p = json(&pednav(&["process", data(XIO).to_str().unwrap(), "--json"]));
    assert_eq!(xio["truth"]["kind"], "loop");
    assert!(xio["error"].is_null());
    assert_eq!(xio["scores"]["return_error_percent"], p["rpe_percent"]);
    assert_eq!(xio["scores"]["end_error_m"], p["rpe_m"]);
    assert_eq!(xio["scores"]["steps"], p["steps"]);
    assert_eq!(num(&xio["scores"]["strides"]), num(&p["steps"]) - 1.0);
    assert!(xio["scores"]["armse_m"].is_null() && xio["scores"]["control_points"].is_null());
    assert_eq!(xio["process"], p);

    // The separate reference's ARMSE is `process --reference --fit-heading`'s mean HPE.
    let vr = row("vicon-ref/trial.csv");
    let p = json(&pednav(&[
        "process",
        data(VICON).to_str().unwrap(),
        "--reference",
        data(VICON_REF).to_str().unwrap(),
        "--fit-heading",
        "--json",
    ]));
    assert_eq!(vr["scores"]["armse_m"], p["mean_hpe_m"]);
    assert_eq!(vr["scores"]["heading_fit_deg"], p["heading_fit_deg"]);
    assert_eq!(vr["scores"]["truth_rows_left_out"], 0);
    // In-file truth: the 77 rows of the lost marker at 13.24 s (which the derived reference
    // leaves out by hand) and a 45 ms hold at 9.52 s.
    let inf = row("pyshoe-vicon/2017-11-22-11-22-03.csv");
    assert_eq!(inf["scores"]["truth_rows_left_out"], 77 + 9);
    assert!(num(&inf["scores"]["armse_m"]) < 0.1, "{inf}");

    let g = row("gcp/walk.csv");
    let cp = &g["scores"]["control_points"];
    assert_eq!(g["scores"]["true_strides"], 1);
    assert_eq!(cp["pairing"], "nearest");
    assert_eq!(cp["mirrored"], true);
    for key in [
        "rotation_deg",
        "footfall_error_m",
        "footfall_max_error_m",
        "end_error_percent",
        "true_length_m",
    ] {
        num(&cp[key]);
    }
    assert_eq!(g["scores"]["end_error_m"], cp["end_error_m"]);

    // A refused walk is a row with its error, not a failed run.
    let broken = row("xio/broken.csv");
    assert!(broken["scores"].is_null() && broken["process"].is_null());
    let e = broken["error"].as_str().unwrap();
    assert!(
        e.contains("broken.csv: line 3") && e.contains("zero"),
        "{e}"
    );

    let sources = v["sources"].as_array().unwrap();
    let src = |name: &str| sources.iter().find(|s| s["source"] == name).unwrap();
    let x = src("xio");
    assert_eq!(
        (
            x["truth"].as_str(),
            x["walks"].as_u64(),
            x["refused"].as_u64()
        ),
        (Some("loop"), Some(2), Some(1))
    );
    assert_eq!(
        x["return_percent"][0],
        xio["scores"]["return_error_percent"]
    );
    assert_eq!(
        src("pyshoe-vicon")["mean_armse_m"],
        inf["scores"]["armse_m"]
    );
    let gs = src("gcp");
    assert_eq!(gs["truth"], "control-points");
    assert_eq!(gs["median_end_error_m"], cp["end_error_m"]);
    assert_eq!(
        v["skipped"][0]["file"].as_str().unwrap(),
        root.path().join("other/walk.csv").to_str().unwrap()
    );
}

#[test]
fn table_and_explicit_flags() {
    let root = dev_set();
    let f = |p: &str| root.path().join(p).to_str().unwrap().to_string();
    let out = pednav(&[
        "evaluate",
        "--loop",
        &f("xio/broken.csv"),
        "--reference",
        &format!(
            "{}={}",
            f("vicon-ref/trial.csv"),
            f("vicon-ref/trial_vicon.csv")
        ),
        "--gcp",
        &format!("{}={}", f("gcp/walk.csv"), f("gcp/walk.gcp.csv")),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].starts_with("source") && lines[0].contains("ARMSE"),
        "{text}"
    );
    assert!(
        lines[1].starts_with("xio") && lines[1].contains("refused: "),
        "{text}"
    );
    assert!(
        lines[2].starts_with("vicon-ref") && lines[2].contains(" m "),
        "{text}"
    );
    assert!(
        lines[3].starts_with("gcp") && lines[3].contains(" m n"),
        "{text}"
    );
    assert!(text.contains("xio (loops, 1 walk, 1 refused)"), "{text}");
    assert!(
        text.contains("gcp (control points, 1 walk, 0 refused): strides within one"),
        "{text}"
    );

    // A missing file is bad input naming the flag (exit 2); so is a pair without `=`.
    let out = pednav(&[
        "evaluate",
        "--gcp",
        &format!("{}=nowhere.gcp.csv", f("gcp/walk.csv")),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--gcp: nowhere.gcp.csv: no such file"));
    let out = pednav(&["evaluate", "--reference", "walk.csv"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected FILE=TRUTH"));
    let out = pednav(&["evaluate"]);
    assert_eq!(out.status.code(), Some(2));
}
