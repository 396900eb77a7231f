//! Multi-file exports: Sensor Logger, phyphox and MetaWear, each written here from its
//! documented layout (no public recording of these apps with a licence that allows a copy was
//! found; the layouts and their sources are in `ingest/src/parts.rs` and
//! `tests/data/README.md`), read from a zip, a directory or the files themselves, merged on
//! one time base, bounded against zip bombs, and uploaded over HTTP.

use crate::common::{self, Server, accepted, json, pednav};
use pednav::ingest::{Format, G, IngestOptions, MAX_ENTRIES, Part, SampleReader, Warning};
use pednav::nav::ImuSample;
use reqwest::StatusCode;
use std::io::Write;

/// Samples on a whole-millisecond grid (MetaWear's `epoch (ms)` keeps them exactly), still
/// for the checks' window, then swinging smoothly: every axis different, so that an axis
/// read in the wrong order shows.
fn walk(n: usize, period_ms: u64) -> Vec<ImuSample> {
    (0..n)
        .map(|i| {
            let t = (1_700_000_000_000 + i as u64 * period_ms) as f64 * 1e-3;
            let k = if i < 60 { 0.0 } else { (i - 60) as f64 * 0.01 };
            ImuSample::new(
                t,
                [
                    0.11 + 0.5 * k.sin(),
                    -0.23 + 0.4 * k.cos(),
                    9.79 + 0.3 * k.sin(),
                ],
                [
                    0.003 + 0.8 * k.sin(),
                    -0.002 + 0.5 * (1.0 - k.cos()),
                    0.001 - 0.6 * k.sin(),
                ],
            )
        })
        .collect()
}

/// Sensor Logger's header and row: `time` in ns, then `z,y,x`.
fn sensor_logger(s: &[ImuSample], pick: fn(&ImuSample) -> [f64; 3]) -> String {
    let t0 = s[0].t;
    let mut out = String::from("time,seconds_elapsed,z,y,x\n");
    for x in s {
        let v = pick(x);
        // Whole µs (an epoch time in ns is past what an f64 holds exactly).
        let ns = (x.t * 1e6).round() as u64 * 1000;
        out.push_str(&format!("{ns},{},{},{},{}\n", x.t - t0, v[2], v[1], v[0]));
    }
    out
}

fn accel(s: &ImuSample) -> [f64; 3] {
    [s.accel.x, s.accel.y, s.accel.z]
}

fn gyro(s: &ImuSample) -> [f64; 3] {
    [s.gyro.x, s.gyro.y, s.gyro.z]
}

/// phyphox's number format (`0.000000000E0`), with a decimal comma if asked.
fn phyphox_number(x: f64, comma: bool) -> String {
    let e = format!("{x:.9E}");
    if comma { e.replace('.', ",") } else { e }
}

/// A phyphox export set: quoted names, `Time (s)`, three axes and the magnitude.
fn phyphox(s: &[ImuSample], gyro_set: bool, sep: char) -> String {
    let (name, unit, abs) = if gyro_set {
        ("Gyroscope", "rad/s", "Absolute (rad/s)")
    } else {
        ("Acceleration", "m/s^2", "Absolute acceleration (m/s^2)")
    };
    let q = |n: String| format!("\"{n}\"");
    let mut out = [
        q("Time (s)".into()),
        q(format!("{name} x ({unit})")),
        q(format!("{name} y ({unit})")),
        q(format!("{name} z ({unit})")),
        q(abs.into()),
    ]
    .join(&sep.to_string());
    out.push('\n');
    for x in s {
        let v = if gyro_set { gyro(x) } else { accel(x) };
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        // Experiment time from 0 s, on the walk's ms grid (the epoch's difference in f64
        // is off by its 2.4e-7 s quantum).
        let t = ((x.t - s[0].t) * 1e3).round() * 1e-3;
        let row: Vec<String> = [t, v[0], v[1], v[2], n]
            .iter()
            .map(|&y| phyphox_number(y, sep == ';'))
            .collect();
        out.push_str(&row.join(&sep.to_string()));
        out.push('\n');
    }
    out
}

/// A MetaBase CSV: `epoch (ms)`, the local time, `elapsed (s)`, then g or °/s.
fn metawear(s: &[ImuSample], gyro_file: bool) -> String {
    let unit = if gyro_file { "deg/s" } else { "g" };
    let mut out = format!(
        "epoch (ms),time (-05:00),elapsed (s),x-axis ({unit}),y-axis ({unit}),z-axis ({unit})\n"
    );
    for x in s {
        let v = if gyro_file {
            gyro(x).map(f64::to_degrees)
        } else {
            accel(x).map(|a| a / G)
        };
        let ms = (x.t * 1e3).round() as u64;
        out.push_str(&format!(
            "{ms},2023-11-14T17.13.20.000,{:.3},{},{},{}\n",
            x.t - s[0].t,
            v[0],
            v[1],
            v[2]
        ));
    }
    out
}

fn zip_of(files: &[(&str, &str)]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, text) in files {
        w.start_file(*name, opts).expect("zip entry");
        w.write_all(text.as_bytes()).expect("zip write");
    }
    w.finish().expect("zip finish").into_inner()
}

type Read = (Format, Vec<ImuSample>, Vec<Warning>);

fn read_zip(bytes: &[u8]) -> Result<Read, String> {
    let mut r = SampleReader::new(bytes, &IngestOptions::default()).map_err(|e| e.to_string())?;
    let s: Vec<ImuSample> = r
        .by_ref()
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    Ok((r.format(), s, r.take_warnings()))
}

/// Relative error of a unit round trip through text (g, °/s: a divide, the shortest decimal,
/// a multiply).
const UNIT_ROUND_TRIP: f64 = 1e-14;
/// phyphox writes ten significant digits.
const PHYPHOX_DIGITS: f64 = 1e-9;

fn assert_close(got: &[ImuSample], want: &[ImuSample], rel: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: sample count");
    for (g, w) in got.iter().zip(want) {
        for (a, b) in g
            .accel
            .iter()
            .chain(g.gyro.iter())
            .zip(w.accel.iter().chain(w.gyro.iter()))
        {
            assert!(
                (a - b).abs() <= rel * b.abs().max(1.0),
                "{what}: {g:?} vs {w:?}"
            );
        }
    }
}

#[test]
fn sensor_logger_zip_reads_total_acceleration_and_the_gyro_in_z_y_x_order() {
    let s = walk(200, 10);
    let zip = zip_of(&[
        (
            "2023-11-14_17-13-20/Metadata.csv",
            "version,device name,recording time,platform\n3,Pixel 7,2023-11-14_17-13-20,android\n",
        ),
        (
            "2023-11-14_17-13-20/Accelerometer.csv",
            &sensor_logger(&s, |_| [0.0; 3]),
        ),
        (
            "2023-11-14_17-13-20/Magnetometer.csv",
            &sensor_logger(&s, |_| [40.0, 1.0, -3.0]),
        ),
        (
            "2023-11-14_17-13-20/TotalAcceleration.csv",
            &sensor_logger(&s, accel),
        ),
        (
            "2023-11-14_17-13-20/Gyroscope.csv",
            &sensor_logger(&s, gyro),
        ),
    ]);
    let (format, got, warnings) = read_zip(&zip).unwrap();
    assert_eq!(format, Format::SensorLogger);
    assert!(warnings.is_empty(), "{warnings:?}");
    // ns since the epoch, to seconds: the file's own first time.
    assert!((got[0].t - 1_700_000_000.0).abs() < 1e-6, "{}", got[0].t);
    assert!((got[1].t - got[0].t - 0.010).abs() < 1e-6);
    assert_close(&got, &s, 0.0, "Sensor Logger");
}

#[test]
fn phyphox_sets_in_every_separator_and_the_decimal_comma() {
    let s = walk(150, 5);
    for sep in [',', '\t', ';'] {
        let mut acc = phyphox(&s, false, sep);
        // A set whose columns are shorter than the longest is padded with NaN.
        acc.push_str(&["NaN"; 5].join(&sep.to_string()));
        acc.push('\n');
        let zip = zip_of(&[
            ("Accelerometer.csv", &acc),
            ("Gyroscope.csv", &phyphox(&s, true, sep)),
            (
                "meta/device.csv",
                "\"property\",\"value\"\n\"deviceModel\",\"Pixel 7\"\n",
            ),
            (
                "meta/time.csv",
                "\"event\",\"experiment time\",\"system time\",\"system time text\"\n",
            ),
        ]);
        let (format, got, warnings) = read_zip(&zip).unwrap();
        assert_eq!(format, Format::Phyphox);
        assert_eq!(warnings.len(), 1, "the padding row: {warnings:?}");
        assert!(
            warnings[0]
                .to_string()
                .starts_with("Accelerometer.csv: line 152: row skipped"),
            "{}",
            warnings[0]
        );
        // Experiment time, from 0 s.
        assert_eq!(got[0].t, 0.0);
        assert!((got[1].t - 0.005).abs() < 1e-12);
        assert_close(&got, &s, PHYPHOX_DIGITS, &format!("phyphox {sep:?}"));
    }
}

#[test]
fn metawear_files_in_g_and_degrees_are_si_on_the_epoch_time_base() {
    let s = walk(150, 10);
    let zip = zip_of(&[
        (
            "MetaWear_2023-11-14T17.13.20.000_C42732BE255C_Accelerometer_100.000Hz_1.4.4.csv",
            &metawear(&s, false),
        ),
        (
            "MetaWear_2023-11-14T17.13.20.000_C42732BE255C_Gyroscope_100.000Hz_1.4.4.csv",
            &metawear(&s, true),
        ),
    ]);
    let (format, got, _) = read_zip(&zip).unwrap();
    assert_eq!(format, Format::MetaWear);
    assert!((got[0].t - 1_700_000_000.0).abs() < 1e-9);
    assert_close(&got, &s, UNIT_ROUND_TRIP, "MetaWear");
}

/// The faster stream sets the times; the slower is interpolated onto them (exactly, for a
/// signal linear between its samples); a gap in the slower drops the faster's samples inside
/// it rather than drawing a line across, and the merged walk shows and counts the gap.
#[test]
fn the_slower_stream_is_interpolated_and_its_gaps_are_kept() {
    let fast = walk(400, 5);
    let mut slow: Vec<ImuSample> = fast.iter().step_by(2).copied().collect();
    // Linear accelerometer between its samples: the interpolation is then exact.
    for (i, x) in slow.iter_mut().enumerate() {
        x.accel = [0.1, -0.2 + 0.001 * i as f64, 9.8].into();
    }
    // phyphox's experiment time from 0 s keeps the periods exact enough for an exact check
    // (an epoch in ns as an f64 is quantised to 256 ns).
    let zip = |slow: &[ImuSample]| {
        zip_of(&[
            ("Accelerometer.csv", &phyphox(slow, false, ',')),
            ("Gyroscope.csv", &phyphox(&fast, true, ',')),
        ])
    };
    let (_, got, warnings) = read_zip(&zip(&slow)).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    // The last gyro sample comes after the last accelerometer one: nothing to interpolate.
    assert_eq!(got.len(), fast.len() - 1);
    for (i, g) in got.iter().enumerate() {
        let d = (g.gyro - fast[i].gyro).norm();
        assert!(
            d < PHYPHOX_DIGITS,
            "the faster stream's values as they are: {i} {d}"
        );
        let want_y = -0.2 + 0.0005 * i as f64;
        assert!(
            (g.accel.y - want_y).abs() < PHYPHOX_DIGITS,
            "{i}: {} vs {want_y}",
            g.accel.y
        );
    }
    // Ten accelerometer samples lost after the window: about 20 gyro samples in the gap.
    let gapped: Vec<ImuSample> = slow
        .iter()
        .enumerate()
        .filter(|(i, _)| !(100..110).contains(i))
        .map(|(_, x)| *x)
        .collect();
    let bytes = zip(&gapped);
    let mut r = SampleReader::new(&bytes[..], &IngestOptions::default()).unwrap();
    let got: Vec<ImuSample> = r.by_ref().collect::<Result<_, _>>().unwrap();
    let w: Vec<String> = r.take_warnings().iter().map(ToString::to_string).collect();
    assert_eq!(r.stats().gaps, 1, "{w:?}");
    assert!(
        w.iter()
            .any(|m| m.starts_with("Accelerometer.csv: line 102: gap of 0.1100 s in this file")),
        "{w:?}"
    );
    let step = got.windows(2).map(|p| p[1].t - p[0].t).fold(0.0, f64::max);
    assert!(
        (step - 0.110).abs() < 1e-6,
        "the merged walk has the gap: {step}"
    );
    // The samples inside the gap are gone, none invented: 21 fewer (t = 0.995 … 1.095 s).
    assert_eq!(got.len(), fast.len() - 1 - 21);
}

#[test]
fn a_bad_row_names_its_file_and_line() {
    let s = walk(120, 10);
    let mut acc = sensor_logger(&s, accel);
    acc.push_str("1700000001200000000,1.2,9.8,abc,0.1\n");
    let zip = zip_of(&[
        ("rec/TotalAcceleration.csv", &acc),
        ("rec/Gyroscope.csv", &sensor_logger(&s, gyro)),
    ]);
    let e = read_zip(&zip).unwrap_err();
    assert_eq!(
        e,
        "rec/TotalAcceleration.csv: line 122: y: \"abc\" is not a number"
    );
    // Time that goes back in one file.
    let mut gy = sensor_logger(&s, gyro);
    gy.push_str("1700000000500000000,0.5,0,0,0\n");
    let zip = zip_of(&[
        ("TotalAcceleration.csv", &sensor_logger(&s, accel)),
        ("Gyroscope.csv", &gy),
    ]);
    let e = read_zip(&zip).unwrap_err();
    assert!(
        e.starts_with("Gyroscope.csv: line 122: time goes backwards"),
        "{e}"
    );
}

#[test]
fn exports_that_cannot_make_a_walk_say_why() {
    let s = walk(80, 10);
    let sl = |p| sensor_logger(&s, p);
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (
            zip_of(&[
                ("Accelerometer.csv", &sl(accel)),
                ("Gravity.csv", &sl(accel)),
                ("Gyroscope.csv", &sl(gyro)),
            ]),
            "this Sensor Logger export has no TotalAcceleration.csv (iOS writes none)",
        ),
        (
            zip_of(&[("TotalAcceleration.csv", &sl(accel))]),
            "a Sensor Logger export without its gyroscope file (files: TotalAcceleration.csv)",
        ),
        (
            zip_of(&[("notes.txt", "hello"), ("walk.csv", "t,x\n1,2\n")]),
            "no accelerometer or gyroscope file of a Sensor Logger, phyphox or MetaWear export among 2 files (notes.txt, walk.csv)",
        ),
        (
            zip_of(&[
                ("Accelerometer.csv", &phyphox(&s, false, ',')),
                ("Gyroscope.csv", &sl(gyro)),
            ]),
            "the files come from two apps (a phyphox export and a Sensor Logger export)",
        ),
        (zip_of(&[]), "the zip holds no files"),
        (
            b"PK\x03\x04 not really a zip".to_vec(),
            "a zip that cannot be read",
        ),
    ];
    for (bytes, want) in cases {
        let e = read_zip(&bytes).unwrap_err();
        assert!(e.starts_with(want), "{e}\nwanted: {want}");
    }
    // One file of an export given alone is not an unknown header.
    let e = read_zip(sl(gyro).as_bytes()).unwrap_err();
    assert!(e.starts_with("line 1: this is one file of a Sensor Logger export, which writes each sensor to a file of its own"), "{e}");
    // A zip under a format that reads one text file.
    let opts = IngestOptions {
        format: Format::Xio,
        ..Default::default()
    };
    let zip = zip_of(&[
        ("TotalAcceleration.csv", &sl(accel)),
        ("Gyroscope.csv", &sl(gyro)),
    ]);
    let e = SampleReader::new(&zip[..], &opts)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.starts_with("this is a zip, which pednav reads as a multi-file export"),
        "{e}"
    );
    let opts = IngestOptions {
        format: Format::Phyphox,
        ..Default::default()
    };
    let e = SampleReader::new(&zip[..], &opts)
        .err()
        .unwrap()
        .to_string();
    assert_eq!(
        e,
        "this is a Sensor Logger export; use --format sensorlogger or leave --format auto"
    );
}

/// A zip bomb stops at the limit, counted as the bytes come out (the entry's declared size
/// is not what is trusted), and a zip of thousands of entries is refused before any is read.
#[test]
fn zip_bombs_and_zips_of_thousands_of_files_are_refused() {
    const LIMIT: u64 = 1 << 20;
    let header = "time,seconds_elapsed,z,y,x\n";
    let zeros = format!("{header}{}", "0".repeat(4 << 20));
    let bomb = zip_of(&[("TotalAcceleration.csv", &zeros), ("Gyroscope.csv", header)]);
    assert!(bomb.len() < 64 << 10, "a bomb: {} bytes", bomb.len());
    let e = SampleReader::with_limit(&bomb[..], &IngestOptions::default(), LIMIT)
        .err()
        .unwrap()
        .to_string();
    assert_eq!(
        e,
        format!(
            "TotalAcceleration.csv: decoded, the zip's files pass the limit of {LIMIT} bytes; \
             a zip that expands so far is refused as a zip bomb would be"
        )
    );
    let names: Vec<String> = (0..3000).map(|i| format!("f{i}.csv")).collect();
    let many: Vec<(&str, &str)> = names.iter().map(|n| (n.as_str(), "a\n")).collect();
    let e = read_zip(&zip_of(&many)).unwrap_err();
    assert_eq!(
        e,
        format!("the zip holds 3000 files, more than the {MAX_ENTRIES} an export has")
    );
}

/// The command line reads an export as its zip, its directory or its files, alike.
#[test]
fn the_cli_reads_a_zip_a_directory_and_the_files_alike() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sim");
    let sim = pednav(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--rounds",
        "2",
        "--seed",
        "5",
    ]);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let csv = std::fs::read(out.join("imu.csv")).unwrap();
    let s: Vec<ImuSample> = SampleReader::new(&csv[..], &IngestOptions::default())
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let export = dir.path().join("export");
    std::fs::create_dir(&export).unwrap();
    let (a, g) = (sensor_logger(&s, accel), sensor_logger(&s, gyro));
    std::fs::write(export.join("TotalAcceleration.csv"), &a).unwrap();
    std::fs::write(export.join("Gyroscope.csv"), &g).unwrap();
    std::fs::write(export.join("Metadata.csv"), "version\n3\n").unwrap();
    let zip = dir.path().join("export.zip");
    std::fs::write(
        &zip,
        zip_of(&[("TotalAcceleration.csv", &a), ("Gyroscope.csv", &g)]),
    )
    .unwrap();
    let run = |args: &[&str]| {
        let mut all = vec!["process"];
        all.extend_from_slice(args);
        all.push("--json");
        let mut v = json(&pednav(&all));
        assert_eq!(v["ingest"]["format"], "sensorlogger");
        v["ingest"].take();
        v
    };
    let by_zip = run(&[zip.to_str().unwrap()]);
    let by_dir = run(&[export.to_str().unwrap()]);
    let files = [
        export.join("Gyroscope.csv"),
        export.join("TotalAcceleration.csv"),
    ];
    let by_files = run(&[files[0].to_str().unwrap(), files[1].to_str().unwrap()]);
    assert_eq!(by_zip, by_dir);
    assert_eq!(by_zip, by_files);
    assert_eq!(by_zip["samples"].as_u64(), Some(s.len() as u64));
    // A file of the export alone exits 2 naming what to give.
    let alone = pednav(&["process", files[0].to_str().unwrap()]);
    assert_eq!(alone.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&alone.stderr).contains("give the export's zip, its directory")
    );
}

/// Over HTTP a zip is an upload like any other: processed as the CLI processes it, `/raw`
/// gives the zip back byte for byte, and reprocessing reads it again; a zip bomb small
/// enough to be checked at once is 413 at the upload limit.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_zip_upload_is_processed_kept_and_reprocessed() {
    const LIMIT: usize = 4 << 20;
    let walk: Vec<ImuSample> =
        SampleReader::new(&common::short_walk()[..], &IngestOptions::default())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
    let zip = zip_of(&[
        ("TotalAcceleration.csv", &sensor_logger(&walk, accel)),
        ("Gyroscope.csv", &sensor_logger(&walk, gyro)),
    ]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("walk.zip");
    std::fs::write(&path, &zip).unwrap();
    let cli = common::cli_json(path.to_str().unwrap(), &[]);

    let server = Server::start_with(|c| c.body_limit = LIMIT).await;
    let key = server.key("zip");
    let post = |body: Vec<u8>| {
        server
            .client
            .post(server.url("/v1/sessions"))
            .bearer_auth(&key)
            .header("content-type", "application/zip")
            .body(body)
            .send()
    };
    let (id, _) = accepted(post(zip.clone()).await.unwrap()).await;
    let done = server.wait(&key, &id).await;
    assert_eq!(done["status"], "done", "{done}");
    assert_eq!(done["metrics"], cli, "service and CLI disagree");
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&key))
        .await
        .unwrap();
    assert_eq!(raw.bytes().await.unwrap().as_ref(), &zip[..]);
    let again = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .send()
        .await
        .unwrap();
    accepted(again).await;
    let redone = server.wait(&key, &id).await;
    assert_eq!(redone["metrics"], cli);

    let header = "time,seconds_elapsed,z,y,x\n";
    let zeros = format!("{header}{}", "0".repeat(2 * LIMIT));
    let bomb = zip_of(&[("TotalAcceleration.csv", &zeros), ("Gyroscope.csv", header)]);
    let resp = post(bomb).await.unwrap();
    assert_eq!(resp.status(), StatusCode::PAYLOAD_TOO_LARGE);
    let body: serde_json::Value = resp.json().await.unwrap();
    let detail = body["detail"].as_str().unwrap_or_default();
    assert!(
        detail.contains(&format!(
            "decoded, the zip's files pass the limit of {LIMIT} bytes (serve --max-upload-mib)"
        )),
        "{detail}"
    );
    server.stop().await;
}

/// Parts given by hand (as the CLI gives a directory's files) are told apart by their
/// headers, whatever their order; the names only matter for Sensor Logger.
#[test]
fn parts_are_found_by_their_headers_in_any_order() {
    let s = walk(100, 10);
    let part = |name: &str, text: String| Part {
        name: name.to_string(),
        input: Box::new(std::io::Cursor::new(text.into_bytes())),
    };
    let parts = vec![
        part("b.csv", metawear(&s, true)),
        part("readme.txt", "not a sensor".into()),
        part("a.csv", metawear(&s, false)),
    ];
    let mut r = SampleReader::<&[u8]>::from_parts(parts, &IngestOptions::default()).unwrap();
    let got: Vec<ImuSample> = r.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(r.format(), Format::MetaWear);
    assert_close(&got, &s, UNIT_ROUND_TRIP, "MetaWear parts");
}

/// `bytes` with the compression method of every entry set to `method` and, if `encrypt`,
/// the encryption bit set: in each local header (method at offset 8, flags at 6) and in the
/// central directory (method at 10, flags at 8), as a zip tool would write them.
fn patch_entries(bytes: &[u8], method: u16, encrypt: bool) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let mut i = 0;
    while i + 4 <= out.len() {
        let at = match &out[i..i + 4] {
            b"PK\x03\x04" => Some((i + 6, i + 8)),
            b"PK\x01\x02" => Some((i + 8, i + 10)),
            _ => None,
        };
        if let Some((flags, m)) = at {
            if encrypt {
                out[flags] |= 1;
            }
            out[m..m + 2].copy_from_slice(&method.to_le_bytes());
        }
        i += 1;
    }
    out
}

fn zip_stored(files: &[(&str, &str)]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, text) in files {
        w.start_file(*name, opts).expect("zip entry");
        w.write_all(text.as_bytes()).expect("zip write");
    }
    w.finish().expect("zip finish").into_inner()
}

/// Stored and deflated entries are read; any other method (bzip2 here, as some archivers
/// offer) or an encrypted entry is refused naming the file and what to do.
#[test]
fn only_stored_or_deflated_entries_are_read_and_none_encrypted() {
    let s = walk(100, 10);
    let files = [
        ("rec/TotalAcceleration.csv", sensor_logger(&s, accel)),
        ("rec/Gyroscope.csv", sensor_logger(&s, gyro)),
    ];
    let files: Vec<(&str, &str)> = files.iter().map(|(n, t)| (*n, t.as_str())).collect();
    let stored = zip_stored(&files);
    let (format, got, _) = read_zip(&stored).unwrap();
    assert_eq!(format, Format::SensorLogger);
    assert_close(&got, &s, 0.0, "stored entries");
    // Stored entries patched to bzip2 (method 12): the names are read, the data is not.
    let e = read_zip(&patch_entries(&stored, 12, false)).unwrap_err();
    assert_eq!(
        e,
        "rec/TotalAcceleration.csv: is compressed with Bzip2 (method 12); pednav reads stored \
         or deflated entries only: zip the export again with the default compression"
    );
    let e = read_zip(&patch_entries(&stored, 0, true)).unwrap_err();
    assert_eq!(
        e,
        "rec/TotalAcceleration.csv: is encrypted: zip the export again without a password"
    );
}

/// A valid export zip, for the property below to damage.
fn small_export() -> Vec<u8> {
    let s = walk(70, 10);
    zip_of(&[
        ("TotalAcceleration.csv", &sensor_logger(&s, accel)),
        ("Gyroscope.csv", &sensor_logger(&s, gyro)),
    ])
}

/// Decoded bytes the property's readers may produce: enough for `small_export`, small
/// enough that a case stays fast.
const PROP_LIMIT: u64 = 256 << 10;

/// Read `bytes` to its end or first error: whatever the bytes, an answer and no panic.
fn read_any(bytes: &[u8]) -> Result<usize, String> {
    let r = SampleReader::with_limit(bytes, &IngestOptions::default(), PROP_LIMIT)
        .map_err(|e| e.to_string())?;
    let mut n = 0;
    for s in r {
        s.map_err(|e| e.to_string())?;
        n += 1;
    }
    Ok(n)
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config {
        cases: 256,
        ..Default::default()
    })]

    /// Arbitrary bytes after a zip's signature, and a real export zip with bytes
    /// overwritten, cut short or both: the reader answers (samples or an error that says
    /// something), it never panics or hangs.
    #[test]
    fn any_bytes_read_as_a_zip_give_an_answer_not_a_panic(
        tail in proptest::collection::vec(proptest::num::u8::ANY, 0..2048),
        damage in proptest::collection::vec((0usize..4096, proptest::num::u8::ANY), 0..8),
        cut in 0usize..4096,
    ) {
        let mut junk = b"PK\x03\x04".to_vec();
        junk.extend_from_slice(&tail);
        if let Err(e) = read_any(&junk) {
            proptest::prop_assert!(!e.is_empty());
        }
        let mut zip = small_export();
        for (at, byte) in &damage {
            let i = at % zip.len();
            zip[i] = *byte;
        }
        if !damage.is_empty() {
            let _ = read_any(&zip);
        }
        zip.truncate(cut.min(zip.len()).max(4));
        if let Err(e) = read_any(&zip) {
            proptest::prop_assert!(!e.is_empty());
        }
    }
}

/// Over HTTP a zip that holds no walk is 422 at once, naming the files it holds or the
/// file inside it that is wrong, in the caller's terms.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_zip_upload_without_a_walk_is_422_naming_the_file() {
    let s = walk(80, 10);
    let server = Server::start().await;
    let key = server.key("nowalk");
    let cases: Vec<(Vec<u8>, String)> = vec![
        (
            zip_of(&[("notes.txt", "hello"), ("Metadata.csv", "version\n3\n")]),
            "no accelerometer or gyroscope file of a Sensor Logger, phyphox or MetaWear export \
             among 2 files (notes.txt, Metadata.csv)"
                .to_string(),
        ),
        (
            zip_of(&[("rec/TotalAcceleration.csv", &sensor_logger(&s, accel))]),
            "a Sensor Logger export without its gyroscope file (files: \
             rec/TotalAcceleration.csv)"
                .to_string(),
        ),
        (
            zip_of(&[
                ("TotalAcceleration.csv", &sensor_logger(&s, accel)),
                ("Gyroscope.csv", "time,seconds_elapsed,z,y,x\n1,0,0,0,0\n"),
            ]),
            "Gyroscope.csv: 1 rows: too few to merge with the other sensor's file".to_string(),
        ),
        (
            zip_of(&[
                ("TotalAcceleration.csv", &sensor_logger(&s, accel)),
                ("Gyroscope.csv", &sensor_logger(&s, gyro)),
            ]),
            "this is a Sensor Logger export; use format=sensorlogger or leave format=auto"
                .to_string(),
        ),
    ];
    for (i, (zip, want)) in cases.into_iter().enumerate() {
        let query = if i == 3 { "?format=phyphox" } else { "" };
        let resp = server
            .client
            .post(server.url(&format!("/v1/sessions{query}")))
            .bearer_auth(&key)
            .header("content-type", "application/zip")
            .body(zip)
            .send()
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::UNPROCESSABLE_ENTITY, "case {i}");
        let body: serde_json::Value = resp.json().await.unwrap();
        let detail = body["detail"].as_str().unwrap_or_default();
        assert!(
            detail.starts_with(&format!("the walk file cannot be read: {want}")),
            "case {i}: {detail}"
        );
    }
    server.stop().await;
}

/// An epoch time near 1.7e9 s is held by an f64 to 2^-22 s (2.4e-7 s); read back from ns
/// text (held to 256 ns) or ms text, then scaled, it may land one such step off plus the ns
/// text's half quantum: 2.4e-7 + 1.3e-7 s, rounded up.
const EPOCH_TIME_S: f64 = 4e-7;

/// A walk on a whole-millisecond grid at 50-200 Hz (every app's time base holds it), still
/// for the checks' window, then swinging, with noise on every axis.
fn any_walk() -> impl proptest::strategy::Strategy<Value = Vec<ImuSample>> {
    use proptest::prelude::*;
    (
        5u64..=20,
        proptest::collection::vec(
            (
                prop::array::uniform3(-1.0f64..1.0),
                prop::array::uniform3(-1.0f64..1.0),
            ),
            70..140,
        ),
    )
        .prop_map(|(period_ms, noise)| {
            let base = walk(noise.len(), period_ms);
            base.into_iter()
                .zip(noise)
                .enumerate()
                .map(|(i, (mut s, (a, w)))| {
                    let k = if i < 60 { 0.001 } else { 0.5 };
                    for j in 0..3 {
                        s.accel[j] += k * a[j];
                        s.gyro[j] += k * w[j];
                    }
                    s
                })
                .collect()
        })
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config {
        cases: 24,
        ..Default::default()
    })]

    /// The same samples written as each app's export (Sensor Logger's ns and `z,y,x`,
    /// phyphox's ten digits in each separator, MetaWear's g and °/s on the ms epoch) read
    /// back as the same samples, within what each layout keeps.
    #[test]
    fn every_multi_file_export_gives_the_same_samples_back(s in any_walk()) {
        // Each export, the time it gives a sample (from the epoch, or from 0 s on the
        // ms grid for phyphox), how close that time is kept, and the values' precision.
        let from_zero = |t: f64| ((t - s[0].t) * 1e3).round() * 1e-3;
        let epoch = |t: f64| t;
        type TimeOf<'a> = &'a dyn Fn(f64) -> f64;
        let mut cases: Vec<(String, Vec<u8>, TimeOf, f64, f64)> = vec![(
            "sensorlogger".into(),
            zip_of(&[
                ("TotalAcceleration.csv", &sensor_logger(&s, accel)),
                ("Gyroscope.csv", &sensor_logger(&s, gyro)),
            ]),
            &epoch,
            EPOCH_TIME_S,
            0.0,
        )];
        for sep in [',', '\t', ';'] {
            cases.push((
                format!("phyphox {sep:?}"),
                zip_of(&[
                    ("Accelerometer.csv", &phyphox(&s, false, sep)),
                    ("Gyroscope.csv", &phyphox(&s, true, sep)),
                ]),
                &from_zero,
                // Ten significant digits of a time under 3 s.
                3.0 * PHYPHOX_DIGITS,
                PHYPHOX_DIGITS,
            ));
        }
        cases.push((
            "metawear".into(),
            zip_of(&[
                ("Accelerometer.csv", &metawear(&s, false)),
                ("Gyroscope.csv", &metawear(&s, true)),
            ]),
            &epoch,
            EPOCH_TIME_S,
            UNIT_ROUND_TRIP,
        ));
        for (name, bytes, time_of, t_tol, rel) in cases {
            let (_, got, _) = read_zip(&bytes).map_err(|e| {
                proptest::test_runner::TestCaseError::fail(format!("{name}: {e}"))
            })?;
            assert_close(&got, &s, rel, &name);
            for (g, w) in got.iter().zip(&s) {
                let want = time_of(w.t);
                proptest::prop_assert!(
                    (g.t - want).abs() <= t_tol,
                    "{}: t {} vs {}", name, g.t, want
                );
            }
        }
    }
}
