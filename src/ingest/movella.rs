//! Movella (Xsens) DOT CSV exports, as the Movella DOT app and SDK write them: an optional
//! `sep=,` line and a preamble of `Key:,value` lines (`DeviceTag:`, `FirmwareVersion:`,
//! `OutputRate:`, `FilterProfile:`, …), then a header with `PacketCounter`,
//! `SampleTimeFine`, … `Acc_X,Acc_Y,Acc_Z`, … `Gyr_X,Gyr_Y,Gyr_Z` among other channels
//! (orientation, free acceleration, magnetometer: ignored). `SampleTimeFine` is the sensor's
//! clock in µs, a u32 that wraps after 2³² µs (71.6 minutes); `Acc` is in m/s² and `Gyr` in
//! °/s (Movella DOT User Manual, "Data output"). Recognised by its preamble, since Xsens MT
//! Manager exports share the column names with another time base (10 kHz ticks).

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{LineReader, Split, TextLayout, next_nonblank};
use super::{AccelUnit, Format, GyroUnit, TimeUnit};

/// The seven columns, in the order t, accel, gyro.
pub const MOVELLA_COLUMNS: [&str; 7] = [
    "SampleTimeFine",
    "Acc_X",
    "Acc_Y",
    "Acc_Z",
    "Gyr_X",
    "Gyr_Y",
    "Gyr_Z",
];

/// `SampleTimeFine` wraps after this many µs.
pub const SAMPLE_TIME_FINE_WRAP_US: f64 = 4_294_967_296.0;

/// Preamble lines read at most before the header (the app writes about ten).
const MAX_PREAMBLE_LINES: usize = 100;

/// The first line of a Movella DOT export after its optional `sep=,`: `DeviceTag:,…`.
pub(crate) fn is_preamble(line: &str) -> bool {
    line.trim().trim_matches('"').starts_with("DeviceTag:")
}

pub(crate) fn recognise(names: &[&str]) -> Option<TextLayout> {
    if !names
        .iter()
        .any(|n| n.trim().eq_ignore_ascii_case("PacketCounter"))
    {
        return None;
    }
    let indices = super::find_columns(names, &MOVELLA_COLUMNS)?;
    let mut layout = TextLayout::from_indices(
        Format::Movella,
        Split::Comma,
        names,
        indices,
        (AccelUnit::Mps2, GyroUnit::Deg),
    );
    layout.time_unit = TimeUnit::Us;
    layout.time_wraps = Some(SAMPLE_TIME_FINE_WRAP_US);
    Some(layout)
}

/// Read the preamble (whose first line, at `first`, was read) up to the header: its line,
/// its text and its layout. `pending` is a line already read that comes next.
pub(crate) fn after_preamble<R: std::io::BufRead>(
    lines: &mut LineReader<R>,
    first: Location,
    mut pending: Option<(u64, String)>,
) -> Result<(u64, String, TextLayout), IngestError> {
    for _ in 0..MAX_PREAMBLE_LINES {
        let next = match pending.take() {
            Some(p) => Some(p),
            None => next_nonblank(lines)?,
        };
        let Some((n, line)) = next else {
            break;
        };
        // A trailing delimiter leaves an empty last name, as it leaves an empty last field
        // in every row: both are counted.
        let names: Vec<&str> = line.split(',').map(str::trim).collect();
        if let Some(layout) = recognise(&names) {
            return Ok((n, line, layout));
        }
        if !names.first().is_some_and(|k| k.ends_with(':')) {
            let m = format!(
                "a Movella DOT export's preamble ends here, but this is not its header \
                 (PacketCounter, SampleTimeFine, Acc_X…Acc_Z, Gyr_X…Gyr_Z): {:?}",
                excerpt(&line, 120)
            );
            return Err(IngestError::new(
                Location::Line(n),
                IngestErrorKind::BadHeader(m),
            ));
        }
    }
    let m = format!("a Movella DOT preamble with no header within {MAX_PREAMBLE_LINES} lines");
    Err(IngestError::new(first, IngestErrorKind::BadHeader(m)))
}

#[cfg(test)]
mod tests {
    use super::super::{Format, IngestOptions, SampleReader};

    /// The preamble and header of a Movella DOT app export (Custom Mode 1 with inertial data),
    /// written from the layout the user manual documents.
    const HEAD: &str = "sep=,\nDeviceTag:,DOT 1\nFirmwareVersion:,2.4.0\n\
        AppVersion:,2023.0\nSyncStatus:,Unsynced\nOutputRate:,60Hz\nFilterProfile:,General\n\
        Measurement Mode:,Custom Mode 1\nStartTime:,1702900000000\n\
        PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,\n";

    #[test]
    fn microsecond_time_that_wraps_and_degrees_per_second() {
        let mut input = HEAD.to_string();
        // 60 Hz across the u32 wrap of SampleTimeFine.
        let start = u32::MAX - 20 * 16_667;
        for i in 0..60u32 {
            let t = start.wrapping_add(i * 16_667);
            input.push_str(&format!(
                "{},{t},1.0,2.0,3.0,0.05,-0.10,9.81,0.5,-1.0,180.0,\n",
                100 + i
            ));
        }
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
        assert_eq!(r.format(), Format::Movella);
        let s: Vec<_> = r.by_ref().collect::<Result<_, _>>().unwrap();
        assert_eq!(s.len(), 60);
        assert_eq!(s[0].t, f64::from(start) * 1e-6);
        for p in s.windows(2) {
            assert!((p[1].t - p[0].t - 0.016_667).abs() < 1e-9, "{p:?}");
        }
        assert_eq!(s[0].accel.z, 9.81);
        assert!((s[0].gyro.z - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn a_preamble_without_its_header_is_named() {
        let input = "sep=,\nDeviceTag:,DOT 1\nTime,Acc\n1,2\n";
        let e = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .err()
            .unwrap();
        assert!(
            e.to_string()
                .starts_with("line 3: a Movella DOT export's preamble ends here"),
            "{e}"
        );
    }
}
