//! MicroStrain SensorConnect CSV exports (3DM-GX5 and other inertial nodes): a `Time` column in
//! seconds, then one column per channel named `NODE:channel`, for example
//! `inertial-6253.76535:scaledAccelX`. The node prefix is the device's name and serial, so it
//! varies; columns are found by the channel name after the last `:`.
//!
//! Two channel sets carry what pednav needs (both seen in the MIT-licensed
//! `gait-driven-inertial-navigation-dataset` exports, `tests/data/sensorconnect/`):
//!
//! | channels                                        | units        | validity            |
//! |-------------------------------------------------|--------------|---------------------|
//! | `scaledAccelX/Y/Z`, `scaledGyroX/Y/Z`           | g, rad/s     | none                |
//! | `estCompensatedAccelX/Y/Z`, `estAngularRateX/Y/Z` | m/s², rad/s | `…:valid` after each |
//!
//! The raw `scaled…` channels are preferred when both are present: the `est…` ones are the
//! sensor's own filter output. Magnetometer, attitude and other channels are ignored. A row
//! whose used value is flagged invalid (`:valid` not `1`) is refused, naming the column.
//! Some exports open with metadata up to a `DATA_START` line, followed by the header.

use super::error::{IngestError, IngestErrorKind, Location};
use super::text::{LineReader, Split, TextLayout, next_nonblank};
use super::{AccelUnit, Format, GyroUnit};

/// Lines of metadata read while looking for `DATA_START` before giving up on the preamble.
/// Real exports have a few dozen (one per node and channel); the bound keeps a file with an
/// unknown header from being read to its end before it is refused.
pub(crate) const MAX_PREAMBLE_LINES: u64 = 500;

/// Accelerometer channel sets in order of preference, with their units.
const ACCEL_SETS: [([&str; 3], AccelUnit); 2] = [
    (
        ["scaledAccelX", "scaledAccelY", "scaledAccelZ"],
        AccelUnit::G,
    ),
    (
        [
            "estCompensatedAccelX",
            "estCompensatedAccelY",
            "estCompensatedAccelZ",
        ],
        AccelUnit::Mps2,
    ),
];

/// Gyro channel sets in order of preference (both in rad/s).
const GYRO_SETS: [([&str; 3], GyroUnit); 2] = [
    (["scaledGyroX", "scaledGyroY", "scaledGyroZ"], GyroUnit::Rad),
    (
        ["estAngularRateX", "estAngularRateY", "estAngularRateZ"],
        GyroUnit::Rad,
    ),
];

const VALID_SUFFIX: &str = ":valid";

/// `(node prefix, channel)` of a column name: `inertial-1.2:scaledAccelX` gives
/// `("inertial-1.2", "scaledAccelX")`, a name without a colon has an empty prefix.
fn split_name(name: &str) -> (&str, &str) {
    match name.rfind(':') {
        Some(i) => (&name[..i], &name[i + 1..]),
        None => ("", name),
    }
}

fn is_flag(name: &str) -> bool {
    name.len() > VALID_SUFFIX.len()
        && name.is_char_boundary(name.len() - VALID_SUFFIX.len())
        && name[name.len() - VALID_SUFFIX.len()..].eq_ignore_ascii_case(VALID_SUFFIX)
}

/// The SensorConnect layout of a header, if it has a `Time` column and, for one node, a full
/// accelerometer and gyro channel set.
pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    let t = names.iter().position(|n| n.eq_ignore_ascii_case("time"))?;
    let channels: Vec<Option<(&str, &str)>> = names
        .iter()
        .map(|n| (!is_flag(n)).then(|| split_name(n)))
        .collect();
    let find = |prefix: &str, channel: &str| {
        channels
            .iter()
            .position(|c| c.is_some_and(|(p, ch)| p == prefix && ch.eq_ignore_ascii_case(channel)))
    };
    // Nodes in the order their columns appear; the first with a full set is read.
    let mut prefixes: Vec<&str> = Vec::new();
    for (p, _) in channels.iter().flatten() {
        if !prefixes.contains(p) {
            prefixes.push(p);
        }
    }
    for (accel, accel_unit) in ACCEL_SETS {
        for (gyro, gyro_unit) in GYRO_SETS {
            for prefix in &prefixes {
                let mut indices = [t, 0, 0, 0, 0, 0, 0];
                let wanted = accel.iter().chain(gyro.iter());
                let found = wanted.enumerate().all(|(k, ch)| match find(prefix, ch) {
                    Some(i) => {
                        indices[k + 1] = i;
                        true
                    }
                    None => false,
                });
                if found {
                    return Some(layout(names, indices, (accel_unit, gyro_unit)));
                }
            }
        }
    }
    None
}

fn layout(names: &[&str], indices: [usize; 7], units: (AccelUnit, GyroUnit)) -> TextLayout {
    let mut layout =
        TextLayout::from_indices(Format::SensorConnect, Split::Comma, names, indices, units);
    let mut flags = vec![None; names.len()];
    let mut any = false;
    for (value, &field) in indices.iter().enumerate().skip(1) {
        let flag_name = format!("{}{VALID_SUFFIX}", names[field]);
        if let Some(f) = names
            .iter()
            .position(|n| n.eq_ignore_ascii_case(&flag_name))
        {
            flags[f] = Some(value);
            any = true;
        }
    }
    if any {
        layout.flags = flags;
    }
    layout
}

fn is_data_start(line: &str) -> bool {
    line.split(',')
        .next()
        .is_some_and(|f| f.trim().eq_ignore_ascii_case("DATA_START"))
}

/// After a first line that is no known header: skip a SensorConnect metadata preamble up to
/// its `DATA_START` line and read the line after it, the header, for the caller to recognise
/// (its line number and text). `Err(None)` when there is no such line within
/// [`MAX_PREAMBLE_LINES`] (the caller reports the first line's header instead);
/// `Err(Some(_))` when there is one but no header follows it.
pub(crate) fn after_preamble<R: std::io::BufRead>(
    lines: &mut LineReader<R>,
    first: &str,
) -> Result<(u64, String), Option<IngestError>> {
    let mut marker = is_data_start(first).then_some(0);
    let mut read = 0;
    while marker.is_none() && read < MAX_PREAMBLE_LINES {
        match lines.next_line() {
            Some(Ok((n, line))) if is_data_start(line) => marker = Some(n),
            Some(Ok(_)) => read += 1,
            // A read error or the end before `DATA_START`: this was not a preamble.
            Some(Err(_)) | None => return Err(None),
        }
    }
    let marker_line = marker.ok_or(None)?;
    next_nonblank(lines)?.ok_or_else(|| {
        let at = Location::Line(marker_line.max(1));
        let msg = "SensorConnect export ends after its DATA_START line, before the header";
        Some(IngestError::new(at, IngestErrorKind::BadHeader(msg.into())))
    })
}

#[cfg(test)]
mod tests {
    use super::super::{G, IngestOptions, SampleReader};
    use super::*;

    const N: &str = "inertial-6253.76535";

    fn scaled_header() -> String {
        let ch = [
            "scaledAccelX",
            "scaledAccelY",
            "scaledAccelZ",
            "scaledGyroX",
            "scaledGyroY",
            "scaledGyroZ",
            "scaledMagX",
            "roll",
        ];
        let cols: Vec<String> = ch.iter().map(|c| format!("{N}:{c}")).collect();
        format!("Time,{}\n", cols.join(","))
    }

    fn read(input: &str) -> Result<(Format, Vec<nav::ImuSample>), String> {
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .map_err(|e| e.to_string())?;
        let f = r.format();
        let s = r
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        Ok((f, s))
    }

    #[test]
    fn scaled_channels_are_g_and_rad_s_with_any_node_prefix() {
        for header in [
            scaled_header(),
            scaled_header().replace(N, "imu-1.2"),
            scaled_header().replace(&format!("{N}:"), ""),
        ] {
            let input = format!("{header}0,0.5,0,-1,0.1,0,0.2,9,9\n0.005,0,0,-1,0,0,0,9,9\n");
            let (f, s) = read(&input).unwrap();
            assert_eq!(f, Format::SensorConnect);
            assert_eq!(s.len(), 2);
            assert_eq!(s[0].accel.x, 0.5 * G);
            assert_eq!(s[0].accel.z, -G);
            assert_eq!(s[0].gyro.x, 0.1);
            assert_eq!(s[0].gyro.z, 0.2);
            assert_eq!(s[1].t, 0.005);
        }
    }

    fn est_header() -> String {
        let mut cols = vec!["Time".to_string()];
        for c in [
            "estCompensatedAccelX",
            "estCompensatedAccelY",
            "estCompensatedAccelZ",
            "estAngularRateX",
            "estAngularRateY",
            "estAngularRateZ",
            "estRoll",
        ] {
            cols.push(format!("{N}:{c}"));
            cols.push(format!("{N}:{c}:valid"));
        }
        cols.join(",") + "\n"
    }

    #[test]
    fn estimated_channels_are_m_s2_and_their_flags_are_checked() {
        let row = |valid_gz: &str| format!("0,1,1,2,1,-9.8,1,0.1,1,0,1,0.3,{valid_gz},0.2,0\n");
        let (f, s) = read(&format!("{}{}", est_header(), row("1"))).unwrap();
        assert_eq!(f, Format::SensorConnect);
        assert_eq!(s[0].accel.z, -9.8);
        assert_eq!(s[0].gyro.z, 0.3);
        // The roll flag (0) is not one pednav reads; the gyro z flag is.
        let e = read(&format!("{}{}", est_header(), row("0"))).unwrap_err();
        assert_eq!(
            e,
            format!(
                "line 2: {N}:estAngularRateZ: the sensor flagged this value invalid \
                 ({N}:estAngularRateZ:valid = 0)"
            )
        );
    }

    #[test]
    fn a_data_start_preamble_is_skipped() {
        let input = format!(
            "FILE_INFO\nExport Version,1\n\nDATA_START\n{}0,0,0,1,0,0,0,0,0\n",
            scaled_header()
        );
        let (f, s) = read(&input).unwrap();
        assert_eq!(f, Format::SensorConnect);
        assert_eq!(s[0].accel.z, G);
        let e = read("FILE_INFO\nDATA_START\nTime,x\n").unwrap_err();
        assert!(
            e.starts_with("line 3: unrecognised header \"Time,x\""),
            "{e}"
        );
        // Without DATA_START, the first line's header is what the error quotes.
        let e = read("FILE_INFO\nx\n").unwrap_err();
        assert!(
            e.starts_with("line 1: unrecognised header \"FILE_INFO\""),
            "{e}"
        );
    }

    #[test]
    fn a_node_without_gyro_channels_is_not_enough() {
        let e = read(&format!(
            "Time,{N}:scaledAccelX,{N}:scaledAccelY,{N}:scaledAccelZ\n"
        ));
        assert!(e.unwrap_err().contains("unrecognised header"));
    }
}
