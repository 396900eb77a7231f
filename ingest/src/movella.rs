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

/// The seven columns, in the order t, accel, gyro: Xsens' names (one list, in
/// [`super::xsens`]), with `SampleTimeFine` in µs here.
pub const MOVELLA_COLUMNS: [&str; 7] = super::xsens::XSENS_COLUMNS;

/// `SampleTimeFine` wraps after this many µs.
pub const SAMPLE_TIME_FINE_WRAP_US: f64 = 4_294_967_296.0;

/// Preamble lines read at most before the header (the app writes about ten).
const MAX_PREAMBLE_LINES: usize = 100;

/// Lines of a preamble-less export's head looked at to tell a DOT from MT Manager.
const STEP_ROWS: usize = 12;

/// Whether `head`, the first bytes of an input, is a Movella DOT export whose preamble was
/// cut off: a `PacketCounter,SampleTimeFine,…,Acc_X,…,Gyr_X` header first, as MT Manager
/// writes it too, but `SampleTimeFine` stepping in µs, not in 10 kHz ticks. The step tells
/// them apart where the rate bounds do (the same step is a hundred times the rate in µs as
/// in ticks): a DOT at 60 Hz steps by 16,667, which as ticks would be 0.6 Hz, and an MTi at
/// 100 Hz by 100, which as µs would be 10 kHz. Only steps of 200–500 read as a plausible
/// rate both ways (20–50 Hz in ticks, 2–5 kHz in µs): they are left to MT Manager, whose
/// MTw Awinda streams at such rates, and `--format movella` reads them as a DOT.
pub(crate) fn preambleless_dot(head: &[u8]) -> bool {
    use super::validate::{MAX_RATE_HZ, MIN_RATE_HZ};
    let text = String::from_utf8_lossy(head);
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let Some(header) = lines.next() else {
        return false;
    };
    let header = header.strip_prefix('\u{feff}').unwrap_or(header);
    if !super::xsens::is_header(header) {
        return false;
    }
    let split = Split::of_header(header);
    let names = split.names(header);
    let Some(fine) = names
        .iter()
        .position(|n| n.trim().eq_ignore_ascii_case("SampleTimeFine"))
    else {
        return false;
    };
    let times: Vec<f64> = lines
        .take(STEP_ROWS)
        .filter_map(|l| {
            super::text::Fields::new(split, l)
                .nth(fine)?
                .parse::<f64>()
                .ok()
        })
        .filter(|t| t.is_finite())
        .collect();
    let mut steps: Vec<f64> = times
        .windows(2)
        .map(|p| (p[1] - p[0]).rem_euclid(SAMPLE_TIME_FINE_WRAP_US))
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return false;
    }
    steps.sort_by(f64::total_cmp);
    let step = steps[steps.len() / 2];
    let plausible = |hz: f64| (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&hz);
    plausible(1e6 / step) && !plausible(super::xsens::SAMPLE_TIME_FINE_HZ / step)
}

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
    let indices = super::text::find_columns(names, &MOVELLA_COLUMNS)?;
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

    /// Without its preamble a DOT export has MT Manager's header; its µs steps tell it apart
    /// (60 Hz: 16,667 µs, which as 10 kHz ticks would be 0.6 Hz), an MTi's 100 Hz ticks
    /// stay MT Manager's (as µs, 10 kHz), and a step plausible both ways (250: 40 Hz in ticks,
    /// 4 kHz in µs) is left to MT Manager.
    #[test]
    fn a_dot_export_without_its_preamble_is_told_by_its_time_steps() {
        let header = "PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,\n";
        let file = |step: u32| {
            let mut input = header.to_string();
            for i in 0..60u32 {
                let t = 1_000_000 + i * step;
                input.push_str(&format!("{i},{t},1,2,3,0.05,-0.10,9.81,0.5,-1.0,18.0,\n"));
            }
            input
        };
        let read = |input: String| {
            let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default()).unwrap();
            let s: Vec<nav::ImuSample> = r.by_ref().collect::<Result<_, _>>().unwrap();
            (r.format(), s[1].t - s[0].t, s[0].gyro.z)
        };
        let (format, dt, gz) = read(file(16_667));
        assert_eq!(format, Format::Movella);
        assert!((dt - 0.016_667).abs() < 1e-9, "{dt}");
        assert!(
            (gz - 18f64.to_radians()).abs() < 1e-12,
            "°/s, as a DOT writes"
        );
        let (format, dt, _) = read(file(100));
        assert_eq!(format, Format::Xsens);
        assert!((dt - 0.01).abs() < 1e-9, "{dt}");
        assert_eq!(read(file(250)).0, Format::Xsens);
        // Told to, the reader takes the ambiguous step as a DOT's µs.
        let opts = IngestOptions {
            format: Format::Movella,
            gyro_unit: Some(super::super::GyroUnit::Deg),
            ..Default::default()
        };
        let ambiguous = file(250);
        let r = SampleReader::new(ambiguous.as_bytes(), &opts).unwrap();
        assert_eq!(r.format(), Format::Movella);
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
