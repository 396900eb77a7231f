//! Properties of the readers: no input makes them panic or run on, what the canonical writer
//! writes reads back bit for bit, and MicroStrain records survive a round trip through a
//! test-only encoder (timer wrap-around included) and corruption.

use pednav::ingest::{
    Format, G, IngestOptions, MICROSTRAIN_TICKS_PER_SECOND, SampleReader,
    write_canonical_csv_header, write_canonical_csv_row,
};
use pednav::nav::ImuSample;
use proptest::prelude::*;

/// Read everything, checking that the stream ends within `limit` items and stays ended after
/// an error. Returns the samples and whether an error came.
fn drain(bytes: &[u8], format: Format) -> (usize, bool) {
    let opts = IngestOptions {
        format,
        ..Default::default()
    };
    let Ok(mut reader) = SampleReader::new(bytes, &opts) else {
        return (0, true);
    };
    // Every sample or error consumes at least one byte, so more items than bytes means a loop.
    let limit = bytes.len() + 2;
    let (mut samples, mut failed) = (0, false);
    for _ in 0..limit {
        match reader.next() {
            None => return (samples, failed),
            Some(Ok(_)) => {
                assert!(!failed, "a sample after an error");
                samples += 1;
            }
            Some(Err(_)) => {
                assert!(!failed, "two errors");
                failed = true;
            }
        }
    }
    panic!("no end after {limit} items from {} bytes", bytes.len());
}

/// Text that gets past the header: a known header, then lines of number-like characters.
fn texty() -> impl Strategy<Value = Vec<u8>> {
    let header = prop_oneof![
        Just("t,ax,ay,az,gx,gy,gz\n"),
        Just(
            "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n"
        ),
        Just("t_s,ax_mps2,ay_mps2,az_mps2,gx_radps,gy_radps,gz_radps,gt_x_m,gt_y_m\n"),
        Just(
            "\r\nInertial data.\r\n\r\nHeader: a_x [g]: a_y [g]: a_z [g]: ar_x [rad/s]: ar_y [rad/s]: ar_z [rad/s]: Counter: Checksum: Nr: Filtered ts[s]: Unfiltered ts[s]: Pred. ts[s]: Freq. [Hz]: m_x [G]: m_y [G]: m_z [G]:\r\n"
        ),
    ];
    (header, "[0-9.,+eE \r\nNaIif-x]{0,600}")
        .prop_map(|(h, body)| format!("{h}{body}").into_bytes())
}

/// A test-only MicroStrain encoder: 0xC2 (accel, rate) or 0xCB (accel, rate, mag) with a
/// big-endian timer and the 16-bit sum checksum.
fn encode(mag: bool, accel_g: [f32; 3], gyro: [f32; 3], timer: u32) -> Vec<u8> {
    let mut r = vec![if mag { 0xCB } else { 0xC2 }];
    for v in accel_g.iter().chain(&gyro) {
        r.extend(v.to_be_bytes());
    }
    if mag {
        for v in [0.21f32, -0.05, 0.43] {
            r.extend(v.to_be_bytes());
        }
    }
    r.extend(timer.to_be_bytes());
    let sum = r.iter().fold(0u16, |s, &b| s.wrapping_add(u16::from(b)));
    r.extend(sum.to_be_bytes());
    r
}

#[derive(Debug, Clone)]
struct Record {
    mag: bool,
    accel_g: [f32; 3],
    gyro: [f32; 3],
    step: u32,
}

/// Records a plausible sensor could send: 20.8 Hz–4.8 kHz (steps of 13 to 3000 ticks, each
/// within 20 % above a base step so none is a gap), |accel| ≤ 17.3 g, |gyro| ≤ 43.3 rad/s.
fn records() -> impl Strategy<Value = (u32, Vec<Record>)> {
    (any::<u32>(), 13u32..2500, 1usize..120).prop_flat_map(|(start, base, n)| {
        let record = (
            any::<bool>(),
            prop::array::uniform3(-10.0f32..10.0),
            prop::array::uniform3(-25.0f32..25.0),
            base..=base + base / 5,
        )
            .prop_map(|(mag, accel_g, gyro, step)| Record {
                mag,
                accel_g,
                gyro,
                step,
            });
        (Just(start), prop::collection::vec(record, n))
    })
}

fn stream(start: u32, recs: &[Record]) -> (Vec<u8>, Vec<ImuSample>) {
    let (mut bytes, mut want) = (Vec::new(), Vec::new());
    let (mut timer, mut ticks) = (start, i64::from(start));
    for (i, r) in recs.iter().enumerate() {
        if i > 0 {
            timer = timer.wrapping_add(r.step);
            ticks += i64::from(r.step);
        }
        bytes.extend(encode(r.mag, r.accel_g, r.gyro, timer));
        want.push(ImuSample::new(
            ticks as f64 / MICROSTRAIN_TICKS_PER_SECOND,
            r.accel_g.map(|a| f64::from(a) * G),
            r.gyro.map(f64::from),
        ));
    }
    (bytes, want)
}

/// Sample sequences a valid canonical file could hold: 25 Hz–4 kHz with ±20 % jitter (no
/// gaps), |accel| ≤ 173 m/s² (< 50 g), |gyro| ≤ 43.3 rad/s.
fn samples() -> impl Strategy<Value = Vec<ImuSample>> {
    (-1e5f64..1e5, 1.0 / 4000.0..1.0 / 25.0, 0usize..120).prop_flat_map(|(t0, period, n)| {
        let row = (
            0.8f64..1.2,
            prop::array::uniform3(-100.0f64..100.0),
            prop::array::uniform3(-25.0f64..25.0),
        );
        prop::collection::vec(row, n).prop_map(move |rows| {
            let mut t = t0;
            rows.into_iter()
                .map(|(jitter, a, g)| {
                    t += period * jitter;
                    ImuSample::new(t, a, g)
                })
                .collect()
        })
    })
}

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..4096)) {
        for format in Format::ALL {
            drain(&bytes, format);
        }
    }

    #[test]
    fn header_then_arbitrary_text_never_panics(bytes in texty()) {
        for format in Format::ALL {
            drain(&bytes, format);
        }
    }

    #[test]
    fn canonical_csv_round_trips(want in samples()) {
        let mut file = Vec::new();
        write_canonical_csv_header(&mut file).unwrap();
        for s in &want {
            write_canonical_csv_row(&mut file, s).unwrap();
        }
        let mut reader = SampleReader::new(&file[..], &IngestOptions::default()).unwrap();
        let got: Vec<ImuSample> = reader.by_ref().collect::<Result<_, _>>().unwrap();
        prop_assert_eq!(got, want);
        prop_assert_eq!(reader.stats().warnings_total, 0);
    }

    #[test]
    fn microstrain_records_round_trip((start, recs) in records()) {
        let (bytes, want) = stream(start, &recs);
        let mut reader = SampleReader::new(&bytes[..], &IngestOptions::default()).unwrap();
        prop_assert_eq!(reader.format(), Format::MicroStrain);
        let got: Vec<ImuSample> = reader.by_ref().collect::<Result<_, _>>().unwrap();
        prop_assert_eq!(got, want);
        prop_assert_eq!(reader.stats().bytes_skipped, 0);
    }

    #[test]
    fn corrupted_microstrain_streams_never_panic(
        (start, recs) in records(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0u8..3), 0..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let (mut bytes, want) = stream(start, &recs);
        for (at, byte, op) in edits {
            let i = at.index(bytes.len());
            match op {
                0 => bytes[i] ^= byte | 1,
                1 => bytes.insert(i, byte),
                _ => { bytes.remove(i); }
            }
            if bytes.is_empty() {
                break;
            }
        }
        let keep = cut.index(bytes.len() + 1);
        bytes.truncate(keep.max(bytes.len().saturating_sub(60)));
        let (samples, _) = drain(&bytes, Format::MicroStrain);
        // Resynchronising never invents records (a false match needs a checksum collision,
        // which a few edits do not make likely enough to see here).
        prop_assert!(samples <= want.len() + 1);
    }
}
