//! Real walks recorded by other people (see `tests/data/README.md` for their sources and
//! licences), processed by the real binary with default settings, format and units aside.
//! Each figure stands beside what the issue asks and what published peers reach.

use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn process(file: &str, extra: &[&str]) -> serde_json::Value {
    let path = data(file);
    crate::common::cli_json(path.to_str().expect("a UTF-8 path"), extra)
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key}: {v}"))
}

/// `pednav evaluate --gcp WALK=GCP --json` of a SensorConnect walk and its control points
/// (`NAME.csv` beside `NAME.gcp.csv`).
fn evaluate_gcp(walk: &str) -> serde_json::Value {
    let path = data(walk);
    let gcp = path.with_extension("gcp.csv");
    let pair = format!("{}={}", path.display(), gcp.display());
    crate::common::json(&crate::common::pednav(&[
        "evaluate", "--gcp", &pair, "--json",
    ]))
}

const OPENSHOE: &str = "openshoe/Measurement_100521_44_data_inert.txt";
const PYSHOE: &str = "pyshoe-vicon/2017-11-22-11-22-03.csv";
const PYSHOE_VICON: &str = "pyshoe-vicon/2017-11-22-11-22-03_vicon.csv";
const XIO: &str = "xio/short_walk.csv";

/// x-io's short walk, a closed loop of about 24 m. Issue target 0.08 m; x-io's own algorithm
/// ends 0.082 m from the start, PyShoe 0.55 m. Seen here: 0.053 m (0.054 m with a ZUPT at every
/// stance sample, 0.071 m before the swing-peak threshold, the measured angle random walk and
/// the lower full ZUPT weight level, 0.046 m before issue 12's stance updates).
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
/// 0.10 m; PyShoe reaches 0.16 m. Seen here: 0.082 m (0.087 m before the swing-peak
/// threshold, the measured angle random walk and the lower full ZUPT weight level, 0.043 m before issue 12, partly luck). The mean of a 1.8 s standstill carries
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

/// Issue 12, heading: OpenShoe's run 38, the same 78 m loop as 44, was its worst (0.67 % of
/// the distance at main 196a9b7; issue: none above 0.50 %). Its heading wandered with what
/// each ZUPT made of a gyro assumed 2.5 times noisier than the GX2 shows at rest
/// (0.05 against 0.020 °/√s); with the filter's angle random walk the gyro's own, measured in
/// the first standstill, it returns within 0.33 %.
#[test]
fn openshoe_run_38_closes_within_half_a_percent() {
    const TARGET_PERCENT: f64 = 0.50;
    let v = process("openshoe/Measurement_100521_38_data_inert.txt", &[]);
    assert!(num(&v, "rpe_percent") <= TARGET_PERCENT, "{v}");
    let arw = num(&v["alignment"], "gyro_noise_deg_s")
        * (1.0 / num(&v["alignment"], "sample_rate_hz")).sqrt();
    assert!((0.015..0.025).contains(&arw), "{v}");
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

/// Issue 12, start-up: VICON trial 2017-11-22-11-51-23 (its first 12 s) gives only about
/// 0.2 s of quiet before the foot moves. Main refused it ("no initial standstill": 0.3 s were
/// needed, and one sample of motion ended the standstill). Now 0.1 s is enough to level, and
/// the trial follows VICON: 0.062 m mean after the heading fit (issue target for VICON: none
/// above 0.40 m, mean 0.10 m).
#[test]
fn a_walk_with_a_fifth_of_a_second_of_quiet_is_aligned() {
    let vicon = data("pyshoe-vicon/2017-11-22-11-51-23_first12s_vicon.csv");
    let v = process(
        "pyshoe-vicon/2017-11-22-11-51-23_first12s.csv",
        &["--reference", vicon.to_str().unwrap(), "--fit-heading"],
    );
    assert!(num(&v, "mean_hpe_m") <= 0.10, "{v}");
    assert!(num(&v, "max_hpe_m") <= 0.40, "{v}");
}

/// Issue 12, gait: VICON trial 2017-12-15-18-03-05 is a run. At the fixed SHOE threshold of
/// 10^5 a running stance, whose statistic bottoms out at 10^4.9–10^6, is mostly missed (main:
/// metres of error on the running trials, up to 10.6 m). The threshold now follows the
/// stride's floor, and the swing's peak: 27 footfalls, 0.189 m mean after the heading fit
/// (issue: none above 0.40 m).
#[test]
fn a_running_trial_keeps_its_stances() {
    let vicon = data("pyshoe-vicon/2017-12-15-18-03-05_vicon.csv");
    let v = process(
        "pyshoe-vicon/2017-12-15-18-03-05.csv",
        &["--reference", vicon.to_str().unwrap(), "--fit-heading"],
    );
    assert!(num(&v, "mean_hpe_m") <= 0.40, "{v}");
    assert!(num(&v, "steps") >= 24.0, "{v}");
}

/// Issue 12, gait: VICON trial 2017-11-27-11-13-41 is a run whose first strides come before
/// the stride floor has left the quiet start behind. With the threshold following the floor
/// alone (main at 196a9b7) it found 16 strides and scored 0.228 m after the heading fit; with
/// the swing's peak raising it too, 18 strides and 0.150 m (0.143 m with the full ZUPT weight
/// below 5·10^2). The bound sits between the two.
#[test]
fn a_run_is_followed_from_its_first_strides() {
    let path = data("pyshoe-vicon/2017-11-27-11-13-41.csv");
    let pair = format!("{}={}", path.display(), path.display());
    let v = crate::common::json(&crate::common::pednav(&[
        "evaluate",
        "--reference",
        &pair,
        "--json",
    ]));
    let s = &v["walks"][0]["scores"];
    assert!(num(s, "armse_m") <= 0.19, "{s}");
    assert!(num(s, "strides") >= 18.0, "{s}");
}

/// Issue 12, steps: SensorConnect walk 31 has 33 strides. At 21.3 s the foot rolls in a stance
/// and the detector breaks the stance in two for 0.11 s; counted as a new step whenever the
/// break outlasted 0.1 s (main at 196a9b7: 34 strides, the control points then compared with
/// the nearest track point), it is one step now that two stances closer than 0.2 s are one,
/// and the footfalls pair with the control points one to one (0.23 m).
#[test]
fn a_stance_broken_by_a_roll_is_one_step() {
    let v = evaluate_gcp("sensorconnect/SensorConnectData_31.csv");
    let s = &v["walks"][0]["scores"];
    assert_eq!(num(s, "strides"), 33.0, "{s}");
    assert_eq!(s["control_points"]["pairing"], "matched", "{s}");
    assert!(num(&s["control_points"], "footfall_error_m") <= 0.4, "{s}");
}

/// Issue 12, a fast walk (SensorConnect 43: 60 strides of 1.3–2.2 m, 99.9 m between its
/// control points). In some swings the foot turns over at about 1.8 m/s with little rotation
/// and the statistic dips for 20–30 ms below the threshold; main at a2a71ee took each dip for a
/// stance and zeroed the velocity there (strides up to 0.9 m short, 91.8 m, and one dip
/// counted as a step: 61 strides, the control points then compared with the nearest track
/// point, 0.86 m; the end 2.0 m off). A stance's first ZUPT now waits for a velocity its
/// covariance makes plausible. The sensor's compensated gyro output also passes its clipping
/// ceiling in single samples, which hid the clipping from the saturation watch; with both,
/// every stride is counted and paired (0.58 m), the walk is 97.1 m long and ends 0.33 m off
/// (issue 12's target for the median end error of such walks is 0.6 m).
#[test]
fn a_dip_in_a_fast_swing_is_no_stance() {
    let v = evaluate_gcp("sensorconnect/SensorConnectData_43.csv");
    let s = &v["walks"][0]["scores"];
    assert_eq!(num(s, "strides"), 60.0, "{s}");
    assert_eq!(s["control_points"]["pairing"], "matched", "{s}");
    // The control points' path, stride to stride.
    let gcp = data("sensorconnect/SensorConnectData_43.gcp.csv");
    let points: Vec<(f64, f64)> = std::fs::read_to_string(gcp)
        .expect("control points")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().expect("a number")).collect();
            (f[1], f[2])
        })
        .collect();
    let truth: f64 = points
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum();
    // Within 5 % of the footprints' path (the track's footfalls are 2.8 % short of it: the
    // control points are footprint centres, the track the sensor's).
    let distance = num(s, "distance_m");
    assert!(
        (distance / truth - 1.0).abs() <= 0.05,
        "{distance} m for {truth} m: {s}"
    );
    assert!(num(s, "end_error_m") <= 0.6, "{s}");
    assert!(num(&s["control_points"], "footfall_error_m") <= 0.7, "{s}");
}

/// A copy of a walk file with some of its rows changed, in the test's own temporary folder.
fn edited(file: &str, name: &str, edit: impl Fn(&mut Vec<String>)) -> (tempfile::TempDir, PathBuf) {
    let text = std::fs::read_to_string(data(file)).expect("test data");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    edit(&mut lines);
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, lines.join("\n") + "\n").expect("write");
    (dir, path)
}

/// Issue 12, start-up: a knock in the standstill. x-io's long walk stands still for 10 s but
/// one accelerometer sample 0.28 s in (a 7.5 ms knock) ended main's standstill, leaving
/// 0.18 s, and the walk was refused. The same knock (three samples at 2.5 times the specific
/// force) is put into the short walk's standstill: motion must now last 30 ms to end a
/// standstill, so the walk aligns on its standstill and closes as without the knock
/// (0.046 m; 0.053 m unknocked; x-io's own 0.082 m).
#[test]
fn a_knock_in_the_standstill_does_not_end_it() {
    let (_dir, path) = edited(XIO, "knocked.csv", |lines| {
        for line in lines.iter_mut().skip(1) {
            let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
            let t: f64 = f[0].parse().expect("time");
            if (0.28..0.2875).contains(&t) {
                for x in &mut f[4..7] {
                    *x = (x.parse::<f64>().expect("accel") * 2.5).to_string();
                }
            }
            *line = f.join(",");
        }
    });
    let v = process(path.to_str().unwrap(), &[]);
    assert!(num(&v["alignment"], "duration_s") > 10.0, "{v}");
    assert!(num(&v, "rpe_m") <= 0.08, "{v}");
}

const SC35: &str = "sensorconnect/SensorConnectData_35.csv";

/// Issue 12, the GX5-25 walk that varies its speed (SensorConnect 35). Its standstill rocks
/// heel to toe at 0.4 °/s in fits and starts, which main took for a turning platform, and its
/// fast strides clip the lateral gyro at 500 °/s, which main charged to the gyro bias (−5 °/s
/// about y by the end): it ended 5.98 m from the last control point. Now the platform must
/// turn steadily to be one, and a clipped sample is attitude noise, not bias evidence: the y
/// bias −0.19 °/s, the end 0.47 m off (0.72 m before a stance's first ZUPT waited for a
/// plausible velocity; issue 12 asks for a median of 0.6 m and none beyond 10 %). Of its 28 strides 27 are counted, within one as the issue
/// asks: the first, a 0.9 m step off the standstill whose stance stays above 10^5, is missed,
/// and a 0.06 s dip in a swing 0.15 s after a stance is no longer a step of its own (28 were
/// counted while it was, with the footfalls then paired one to one but one stride apart:
/// 1.19 m); each control point is 0.15 m from the track.
#[test]
fn a_clipping_gyro_and_a_rocking_start_keep_the_heading() {
    let v = evaluate_gcp(SC35);
    let w = &v["walks"][0];
    let p = &w["process"];
    assert_eq!(p["rotation"]["detected"], false, "{p}");
    let bias_y = p["gyro_bias_deg_s"][1].as_f64().expect("bias");
    assert!(bias_y.abs() < 1.0, "y bias {bias_y} °/s");
    let s = &w["scores"];
    assert!((27.0..=29.0).contains(&num(s, "strides")), "{s}");
    assert!(num(s, "end_error_m") <= 1.0, "{s}");
    assert!(num(&s["control_points"], "footfall_error_m") <= 0.4, "{s}");
}
