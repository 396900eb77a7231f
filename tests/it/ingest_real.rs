//! The three real walks in `tests/data/` (attribution in `tests/data/README.md`) read with
//! `Format::Auto`: the right format, every sample, the repeats x-io exports dropped, and gravity
//! at rest where it should be.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use pednav::ingest::{Format, G, IngestOptions, IngestStats, SampleReader, Warning};
use pednav::nav::ImuSample;

/// Uncalibrated accelerometers read 0.98–1.02 g at rest (field note 2), so a first sample
/// within 0.02 g of 1 g is what a correctly scaled file shows; a units mistake is off by ×9.8.
const REST_TOLERANCE_MPS2: f64 = 0.02 * G;

/// Time stamps are compared with the values in the files, which print 6 to 9 decimals.
const TIME_TOLERANCE_S: f64 = 1e-6;

struct Walk {
    format: Format,
    samples: Vec<ImuSample>,
    stats: IngestStats,
    warnings: Vec<Warning>,
}

fn read(relative: &str) -> Walk {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(relative);
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = SampleReader::new(BufReader::new(file), &IngestOptions::default())
        .unwrap_or_else(|e| panic!("{relative}: {e}"));
    let samples = reader
        .by_ref()
        .collect::<Result<Vec<_>, _>>()
        .unwrap_or_else(|e| panic!("{relative}: {e}"));
    Walk {
        format: reader.format(),
        stats: reader.stats().clone(),
        warnings: reader.take_warnings(),
        samples,
    }
}

fn assert_at_rest(name: &str, s: &ImuSample) {
    let m = s.accel.norm();
    assert!(
        (m - G).abs() < REST_TOLERANCE_MPS2,
        "{name}: first |accel| = {m} m/s², expected {G} ± {REST_TOLERANCE_MPS2}"
    );
}

fn assert_close(name: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() < TIME_TOLERANCE_S,
        "{name}: {got} != {want}"
    );
}

#[test]
fn openshoe_walk() {
    let w = read("openshoe/Measurement_100521_44_data_inert.txt");
    assert_eq!(w.format, Format::OpenShoe);
    assert_eq!(w.samples.len(), 12_239);
    assert_eq!(w.stats.samples, 12_239);
    assert_eq!(w.stats.duplicates_dropped, 0);
    // Epoch times are kept as they are (README: 49 s of walk).
    assert_close("first t", w.samples[0].t, 1_274_439_406.246974);
    assert_close("last t", w.samples[12_238].t, 1_274_439_455.246529);
    // z up at rest: z carries nearly all of gravity (+0.985 g in the file).
    assert_at_rest("openshoe", &w.samples[0]);
    assert!(w.samples[0].accel.z > 0.95 * G);
    // Its steps stay under 4.1 periods of 4 ms: no gap to report.
    assert_eq!(w.stats.gaps, 0, "{:?}", w.warnings);
}

#[test]
fn pyshoe_vicon_walk() {
    let w = read("pyshoe-vicon/2017-11-22-11-22-03.csv");
    assert_eq!(w.format, Format::Pyshoe);
    assert_eq!(w.samples.len(), 6_490);
    assert_eq!(w.stats.duplicates_dropped, 0);
    assert_close("first t", w.samples[0].t, 0.0051913);
    assert_close("last t", w.samples[6_489].t, 32.449892);
    assert_at_rest("pyshoe", &w.samples[0]);
    assert!(w.samples[0].accel.z < 0.0, "z axis down in this trial");
    assert_eq!(w.stats.gaps, 0, "{:?}", w.warnings);
    assert!(w.warnings.is_empty(), "{:?}", w.warnings);
}

#[test]
fn xio_walk_drops_its_repeated_rows() {
    let w = read("xio/short_walk.csv");
    assert_eq!(w.format, Format::Xio);
    // 16,539 rows, 205 of which repeat the previous row exactly.
    assert_eq!(w.stats.duplicates_dropped, 205);
    assert_eq!(w.samples.len(), 16_539 - 205);
    assert_eq!(w.stats.samples, 16_334);
    assert_close("last t", w.samples[16_333].t, 41.61802959);
    assert!(w.samples.windows(2).all(|p| p[1].t > p[0].t));
    assert_at_rest("xio", &w.samples[0]);
    // One warning says repeats were dropped; the rest are only counted. The longest step is
    // exactly 5.0 periods (four samples lost), below the gap threshold of 5.5.
    assert_eq!(w.stats.gaps, 0, "{:?}", w.warnings);
    assert_eq!(w.warnings.len(), 1, "{:?}", w.warnings);
    assert!(
        w.warnings[0]
            .to_string()
            .starts_with("line 4: dropped a row identical")
    );
    // Degrees per second became radians per second: the walk's peak is about 629 °/s.
    let peak = w.samples.iter().map(|s| s.gyro.norm()).fold(0.0, f64::max);
    assert!((9.0..15.0).contains(&peak), "peak rate {peak} rad/s");
}

#[test]
fn a_walk_in_g_read_as_canonical_si_is_refused_with_a_hint() {
    // The x-io walk's values with a canonical header: accel in g passed off as m/s².
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/xio/short_walk.csv"),
    )
    .unwrap();
    let body: String = text
        .lines()
        .skip(1)
        .take(200)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            format!(
                "{},{},{},{},{},{},{}\n",
                f[0], f[4], f[5], f[6], f[1], f[2], f[3]
            )
        })
        .collect();
    let input = format!("t,ax,ay,az,gx,gy,gz\n{body}");
    let err = SampleReader::new(input.as_bytes(), &IngestOptions::default())
        .unwrap()
        .find_map(Result::err)
        .unwrap();
    assert_eq!(
        format!("walk.csv: {err}"),
        "walk.csv: line 2: accelerometer magnitude 1.00 at rest looks like g; pass --accel-unit g"
    );
}
