//! Shimmer Consensys CSV exports (Shimmer3 IMU): a `"sep=;"` (or `"sep=,"`, `"sep=\t"`) line
//! for spreadsheets, a row of names `Shimmer_XXXX_Timestamp_Unix_CAL`,
//! `Shimmer_XXXX_Accel_LN_X_CAL`, … `Shimmer_XXXX_Gyro_X_CAL` (the prefix is the device's
//! name, `S_SeatHead_` when the user named it), an optional row of `CAL`/`UNCAL` markers, a
//! row of units (`ms`, `m/(s^2)`, `deg/s`), then the data; every row ends with the
//! delimiter, so each has an empty last field. This is the layout Consensys writes and the
//! public readers of its exports expect (a names row, a units row, the trailing delimiter's
//! empty column); the units are read from the units row, never assumed, and a unit pednav
//! does not know is refused naming its column.
//!
//! Channels: the low-noise accelerometer (`Accel_LN`) is preferred to the wide-range one
//! (`Accel_WR`); time is `Timestamp_Unix_CAL` (or `TimestampSync_Unix_CAL`, or the device
//! clock's `Timestamp_CAL`). Other channels (magnetometer, battery, pressure) are ignored.

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{LineReader, Split, TextLayout, next_nonblank};
use super::{AccelUnit, Format, GyroUnit, TimeUnit};

/// Time columns, by the end of their name, in order of preference.
const TIME_SUFFIXES: [&str; 3] = [
    "_Timestamp_Unix_CAL",
    "_TimestampSync_Unix_CAL",
    "_Timestamp_CAL",
];

/// Accelerometer channel sets, in order of preference.
const ACCEL_SETS: [[&str; 3]; 2] = [
    ["_Accel_LN_X_CAL", "_Accel_LN_Y_CAL", "_Accel_LN_Z_CAL"],
    ["_Accel_WR_X_CAL", "_Accel_WR_Y_CAL", "_Accel_WR_Z_CAL"],
];

const GYRO_SET: [&str; 3] = ["_Gyro_X_CAL", "_Gyro_Y_CAL", "_Gyro_Z_CAL"];

/// The delimiter a `sep=X` line announces (quoted or not).
pub(crate) fn sep_line(line: &str) -> Option<Split> {
    let l = line.trim().trim_matches('"').trim();
    let rest = l.strip_prefix("sep=").or_else(|| l.strip_prefix("SEP="))?;
    match rest {
        "," => Some(Split::Comma),
        ";" => Some(Split::Char(';')),
        "\t" | "\\t" => Some(Split::Char('\t')),
        "|" => Some(Split::Char('|')),
        _ => None,
    }
}

fn ends_with(name: &str, suffix: &str) -> bool {
    name.len() >= suffix.len()
        && name.is_char_boundary(name.len() - suffix.len())
        && name[name.len() - suffix.len()..].eq_ignore_ascii_case(suffix)
}

fn find(names: &[&str], suffix: &str) -> Option<usize> {
    names.iter().position(|n| ends_with(n, suffix))
}

/// Whether `line` is a Consensys names row: a time column and a gyro set.
pub(crate) fn is_names(line: &str, split: Split) -> bool {
    let names = split.names(line);
    TIME_SUFFIXES.iter().any(|s| find(&names, s).is_some()) && find(&names, GYRO_SET[0]).is_some()
}

fn time_unit(unit: &str) -> Option<TimeUnit> {
    match unit.to_ascii_lowercase().as_str() {
        "ms" | "msecs" | "msec" => Some(TimeUnit::Ms),
        "s" | "secs" | "sec" => Some(TimeUnit::S),
        "us" | "µs" => Some(TimeUnit::Us),
        _ => None,
    }
}

fn accel_unit(unit: &str) -> Option<AccelUnit> {
    let u: String = unit.chars().filter(|c| !c.is_whitespace()).collect();
    match u.to_ascii_lowercase().as_str() {
        "m/(s^2)" | "m/s^2" | "m/(sec^2)" | "m/sec^2" | "m/s²" => Some(AccelUnit::Mps2),
        "g" => Some(AccelUnit::G),
        _ => None,
    }
}

fn gyro_unit(unit: &str) -> Option<GyroUnit> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "deg/s" | "deg/sec" | "degrees/s" | "°/s" | "dps" => Some(GyroUnit::Deg),
        "rad/s" | "rad/sec" => Some(GyroUnit::Rad),
        _ => None,
    }
}

/// Read the rows after the names row (`names` at its line): the optional CAL row and the
/// units row. The header's line, its text and the layout.
pub(crate) fn after_names<R: std::io::BufRead>(
    lines: &mut LineReader<R>,
    names_line: (u64, String),
    split: Split,
) -> Result<(u64, String, TextLayout), IngestError> {
    let names = split.names(&names_line.1);
    let bad =
        |n: u64, m: String| IngestError::new(Location::Line(n), IngestErrorKind::BadHeader(m));
    let missing = |what: &str| {
        bad(
            names_line.0,
            format!(
                "a Shimmer Consensys export without {what} columns (looked for \
                 `…_Timestamp_Unix_CAL`, `…_Accel_LN_X_CAL` or `…_Accel_WR_X_CAL`, \
                 `…_Gyro_X_CAL`): {:?}",
                excerpt(&names_line.1, 120)
            ),
        )
    };
    let t = TIME_SUFFIXES
        .iter()
        .find_map(|s| find(&names, s))
        .ok_or_else(|| missing("time"))?;
    let accel = ACCEL_SETS
        .iter()
        .find_map(|set| {
            let f: Vec<usize> = set.iter().filter_map(|s| find(&names, s)).collect();
            (f.len() == 3).then(|| [f[0], f[1], f[2]])
        })
        .ok_or_else(|| missing("accelerometer"))?;
    let gyro: Vec<usize> = GYRO_SET.iter().filter_map(|s| find(&names, s)).collect();
    if gyro.len() != 3 {
        return Err(missing("gyro"));
    }
    let indices = [t, accel[0], accel[1], accel[2], gyro[0], gyro[1], gyro[2]];
    // The CAL/UNCAL row, if there is one, then the units row.
    let end = || {
        bad(
            names_line.0,
            "a Shimmer Consensys export ends before its units row".to_string(),
        )
    };
    let (mut n, mut row) = next_nonblank(lines)?.ok_or_else(end)?;
    let cells = |row: &str| -> Vec<String> {
        split
            .names(row)
            .into_iter()
            .map(|c| c.trim().to_string())
            .collect()
    };
    let mut cal = cells(&row);
    if cal
        .iter()
        .all(|c| c.is_empty() || c.eq_ignore_ascii_case("CAL") || c.eq_ignore_ascii_case("UNCAL"))
    {
        for &i in &indices {
            if cal.get(i).is_some_and(|c| c.eq_ignore_ascii_case("UNCAL")) {
                return Err(bad(
                    n,
                    format!(
                        "{} is marked UNCAL (raw sensor counts): export calibrated data from \
                         Consensys",
                        names[i]
                    ),
                ));
            }
        }
        (n, row) = next_nonblank(lines)?.ok_or_else(end)?;
        cal = cells(&row);
    }
    let units = cal;
    let unit_of = |i: usize| units.get(i).map(String::as_str).unwrap_or("");
    let refuse = |i: usize, what: &str, known: &str| {
        bad(
            n,
            format!(
                "{}: unit {:?} is not a {what} unit pednav reads (it reads {known})",
                names[i],
                excerpt(unit_of(i), 20)
            ),
        )
    };
    let tu = time_unit(unit_of(t)).ok_or_else(|| refuse(t, "time", "ms, s, us"))?;
    let mut au = None;
    for &i in &accel {
        let u = accel_unit(unit_of(i)).ok_or_else(|| refuse(i, "accelerometer", "m/(s^2), g"))?;
        if au.is_some_and(|a| a != u) {
            return Err(refuse(
                i,
                "consistent accelerometer",
                "one unit for x, y and z",
            ));
        }
        au = Some(u);
    }
    let mut gu = None;
    for &i in &gyro {
        let u = gyro_unit(unit_of(i)).ok_or_else(|| refuse(i, "gyro", "deg/s, rad/s"))?;
        if gu.is_some_and(|g| g != u) {
            return Err(refuse(i, "consistent gyro", "one unit for x, y and z"));
        }
        gu = Some(u);
    }
    let (Some(au), Some(gu)) = (au, gu) else {
        return Err(missing("accelerometer"));
    };
    let mut layout = TextLayout::from_indices(Format::Shimmer, split, &names, indices, (au, gu));
    layout.time_unit = tu;
    Ok((names_line.0, names_line.1, layout))
}

#[cfg(test)]
mod tests {
    use super::super::{Format, IngestOptions, SampleReader};

    /// A Consensys export's head, written from the layout Consensys documents and writes:
    /// the `sep=` line, names, CAL markers and units, each row ending with the delimiter.
    fn head(gyro_unit: &str) -> String {
        let id = "Shimmer_40AC";
        format!(
            "\"sep=;\"\n{id}_Timestamp_Unix_CAL;{id}_Accel_LN_X_CAL;{id}_Accel_LN_Y_CAL;\
             {id}_Accel_LN_Z_CAL;{id}_Accel_WR_X_CAL;{id}_Accel_WR_Y_CAL;{id}_Accel_WR_Z_CAL;\
             {id}_Battery_CAL;{id}_Gyro_X_CAL;{id}_Gyro_Y_CAL;{id}_Gyro_Z_CAL;\n\
             CAL;CAL;CAL;CAL;CAL;CAL;CAL;CAL;CAL;CAL;CAL;\n\
             ms;m/(s^2);m/(s^2);m/(s^2);m/(s^2);m/(s^2);m/(s^2);mV;{gyro_unit};{gyro_unit};{gyro_unit};\n"
        )
    }

    #[test]
    fn units_from_the_units_row_and_a_trailing_delimiter() {
        let mut input = head("deg/s");
        // 51.2 Hz, Consensys's default rate, in epoch milliseconds.
        for i in 0..60u32 {
            let t = 1_595_933_810_034.0 + f64::from(i) * 1000.0 / 51.2;
            input.push_str(&format!(
                "{t};0.12;-0.3;9.79;0.5;0.5;0.5;3712.5;1.5;-2.0;180.0;\n"
            ));
        }
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), Format::Shimmer);
        let s: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
        assert_eq!(s.len(), 60);
        assert!((s[0].t - 1_595_933_810.034).abs() < 1e-6);
        for p in s.windows(2) {
            assert!((p[1].t - p[0].t - 1.0 / 51.2).abs() < 1e-6, "{p:?}");
        }
        assert_eq!(s[0].accel.z, 9.79, "the low-noise accelerometer, in m/s²");
        assert!((s[0].gyro.z - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn an_unknown_unit_is_refused_naming_its_column() {
        let input = head("mV") + "1;0;0;9.8;0;0;9.8;3700;0;0;0;\n";
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert_eq!(
            e,
            "line 4: Shimmer_40AC_Gyro_X_CAL: unit \"mV\" is not a gyro unit pednav reads (it reads deg/s, rad/s)"
        );
    }
}
