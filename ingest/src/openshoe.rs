//! OpenShoe / MicroStrain text logs (OpenShoe's `data_inert.txt`): a title line
//! `Inertial data.`, a `Header:` line of colon-terminated column names, then one row per 0xCB
//! record of 17 whitespace-separated fields:
//!
//! ```text
//! Header:  a_x [g]: a_y [g]: a_z [g]: ar_x [rad/s]: … Counter: Checksum: Nr: Filtered ts[s]: …
//!    0xcb   -0.01671940   +0.15964182   +0.98543072   -0.00176886 … 1274439406.246974 …
//! ```
//!
//! The first field is the record type (`Header:` names it), accel is in g, rates in rad/s, and
//! time is taken from `Filtered ts[s]` (Unix epoch seconds, kept as they are: an `f64` holds
//! them to about 0.2 µs). Columns are found by their header names; CRLF line ends are normal.

use super::error::{IngestErrorKind, excerpt};
use super::text::{Split, TextLayout};
use super::{AccelUnit, Format, GyroUnit};

/// Column names (spaces removed, lower case) of t, accel x y z, gyro x y z.
const WANTED: [&str; 7] = [
    "filteredts[s]",
    "a_x[g]",
    "a_y[g]",
    "a_z[g]",
    "ar_x[rad/s]",
    "ar_y[rad/s]",
    "ar_z[rad/s]",
];

/// The record type every row must carry in its first field.
const RECORD_TAG: &str = "0xcb";

/// The title line some logs open with.
pub(crate) fn is_preamble(line: &str) -> bool {
    line.trim()
        .trim_end_matches('.')
        .eq_ignore_ascii_case("inertial data")
}

/// The line of column names.
pub(crate) fn is_header_line(line: &str) -> bool {
    line.trim_start().starts_with("Header:")
}

fn normalise(name: &str) -> String {
    name.chars()
        .filter(|c| !c.is_whitespace())
        .flat_map(char::to_lowercase)
        .collect()
}

/// The layout of a `Header:` line.
pub(crate) fn layout(line: &str) -> Result<TextLayout, IngestErrorKind> {
    if !is_header_line(line) {
        return Err(IngestErrorKind::BadHeader(format!(
            "OpenShoe log: expected a `Header:` line, found {:?}",
            excerpt(line, 120)
        )));
    }
    // `Header:      a_x [g]:      a_y [g]: …      m_z [G]:` — each name ends with a colon; the
    // first, `Header`, names the record-type field.
    let mut names: Vec<&str> = line.split(':').map(str::trim).collect();
    while names.last() == Some(&"") {
        names.pop();
    }
    let normalised: Vec<String> = names.iter().map(|n| normalise(n)).collect();
    let mut indices = [0; 7];
    for (slot, wanted) in WANTED.iter().enumerate() {
        indices[slot] = normalised.iter().position(|n| n == wanted).ok_or_else(|| {
            IngestErrorKind::BadHeader(format!(
                "OpenShoe header has no column {wanted:?} (accel must be in g, rates in rad/s); \
                 it has {:?}",
                excerpt(&names.join(", "), 200)
            ))
        })?;
    }
    let mut layout = TextLayout::from_indices(
        Format::OpenShoe,
        Split::Whitespace,
        &names,
        indices,
        (AccelUnit::G, GyroUnit::Rad),
    );
    layout.tag = Some((0, RECORD_TAG));
    Ok(layout)
}

#[cfg(test)]
mod tests {
    use super::super::{G, IngestOptions, SampleReader};
    use super::*;

    const HEAD: &str = "\r\nInertial data.\r\n\r\nHeader:      a_x [g]:      a_y [g]:      a_z [g]: ar_x [rad/s]: ar_y [rad/s]: ar_z [rad/s]:      Counter: Checksum:     Nr:   Filtered ts[s]: Unfiltered ts[s]:      Pred. ts[s]: Freq. [Hz]:      m_x [G]:      m_y [G]:      m_z [G]:\r\n";
    const ROW1: &str = "   0xcb   -0.01671940   +0.15964182   +0.98543072   -0.00176886   +0.00231870   +0.01471149      22658603    0x1377       1 1274439406.246974 1274439406.246974 1274439406.250974  250.000000   -0.12193213   -0.01433237   -0.46171623 \r\n";
    const ROW2: &str = "   0xcb   -0.01595895   +0.15599182   +0.98542964   +0.00421978   +0.00066168   +0.00215802      22737323    0x1308       2 1274439406.261811 1274439406.261879 1274439406.265812  249.914604   -0.12310548   -0.01618547   -0.46215588 \r\n";

    #[test]
    fn reads_the_decoded_0xcb_rows() {
        let input = format!("{HEAD}{ROW1}{ROW2}");
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), Format::OpenShoe);
        let s = r.next().unwrap().unwrap();
        assert_eq!(s.t, 1274439406.246974);
        assert_eq!(s.accel.z, 0.98543072 * G);
        assert_eq!(s.gyro.x, -0.00176886);
        let s = r.next().unwrap().unwrap();
        assert_eq!(s.t, 1274439406.261811);
        assert!(r.next().is_none());
    }

    #[test]
    fn the_header_alone_is_recognised_and_columns_are_found_by_name() {
        let l = layout(HEAD.lines().nth(3).unwrap()).unwrap();
        assert_eq!(l.columns, 17);
        // `Filtered ts[s]` is field 10 counting from 0 (the eleventh field) of this log.
        assert_eq!(l.slots[10], Some(0));
        assert_eq!(l.names[0], "Filtered ts[s]");
    }

    #[test]
    fn other_record_types_and_short_rows_are_refused() {
        let input = format!("{HEAD}{}", ROW1.replace("0xcb", "0xc2"));
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(
            e.to_string(),
            "line 5: record type \"0xc2\" is not supported (expected 0xcb)"
        );
        let short: String = ROW1
            .split_whitespace()
            .take(12)
            .collect::<Vec<_>>()
            .join(" ");
        let input = format!("{HEAD}{short}\r\n");
        let r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        let e = r.filter_map(Result::err).next().unwrap();
        assert_eq!(e.to_string(), "line 5: row has 12 fields, expected 17");
    }

    #[test]
    fn a_header_without_the_time_column_is_refused() {
        let head = HEAD.replace("Filtered ts[s]", "Filtered");
        let e = SampleReader::new(head.as_bytes(), &IngestOptions::default())
            .err()
            .unwrap();
        assert!(
            e.to_string()
                .starts_with("line 4: OpenShoe header has no column \"filteredts[s]\""),
            "{e}"
        );
    }
}
