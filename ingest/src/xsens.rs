//! Xsens MT Manager text exports (MTi, MTw Awinda): a preamble of `//` comment lines
//! (`// Update Rate: 100.0Hz`, `//  Filter Profile: human(46.1)`, device information), then a
//! header `PacketCounter`, `SampleTimeFine`, …, `Acc_X,Acc_Y,Acc_Z`, …, `Gyr_X,Gyr_Y,Gyr_Z`,
//! among other channels (orientation, magnetometer, UTC time: ignored). MT Manager separates
//! the fields by a tab, a comma, a semicolon or spaces, as the user picks, and leaves a cell
//! empty or `NaN` where a packet lacks that data.
//!
//! Units: `Acc_*` in m/s² and `Gyr_*` in rad/s; the counter is 16 bits and wraps at 65535
//! (the MTw Awinda User Manual's table of exported data, "Acc_X Acceleration x-axis m/s²,
//! Gyr_X Angular rate x-axis rad/s, Counter: sample counter, wraps at 65535", p. 39). A
//! preamble that names °/s for the rate of turn is read as °/s. `SampleTimeFine` counts
//! 10 kHz ticks in a u32 (MT Low Level Communication Protocol, `SampleTimeFine`), so it
//! wraps after 2³² ticks (119 hours); when an export leaves it empty, time is the packet
//! counter over the stated update rate, and without a stated rate the file is refused.
//!
//! Movella DOT exports share the column names with another time base (µs): they are told
//! apart by their `sep=,`/`DeviceTag:` preamble ([`super::movella`]).

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{FallbackTime, LineReader, Split, TextLayout, next_nonblank};
use super::{AccelUnit, Format, GyroUnit, TimeUnit};

/// The seven columns, in the order t, accel, gyro: Xsens' names, which Movella DOT exports
/// share ([`super::movella`] takes them from here, so the dependency runs one way).
pub const XSENS_COLUMNS: [&str; 7] = [
    "SampleTimeFine",
    "Acc_X",
    "Acc_Y",
    "Acc_Z",
    "Gyr_X",
    "Gyr_Y",
    "Gyr_Z",
];

/// `SampleTimeFine` ticks per second.
pub const SAMPLE_TIME_FINE_HZ: f64 = 10_000.0;

/// `SampleTimeFine` wraps after this many ticks (a u32).
pub const SAMPLE_TIME_FINE_WRAP: f64 = 4_294_967_296.0;

/// `PacketCounter` wraps after this many packets (a u16).
pub const PACKET_COUNTER_WRAP: f64 = 65_536.0;

/// Comment lines read at most before the header (MT Manager writes a dozen or two).
const MAX_PREAMBLE_LINES: usize = 200;

/// What the preamble states.
#[derive(Debug, Clone, Default)]
struct Preamble {
    rate_hz: Option<f64>,
    gyro_deg: bool,
}

impl Preamble {
    fn read(&mut self, line: &str) {
        let body = line.trim_start_matches('/').trim();
        let lower = body.to_ascii_lowercase();
        if let Some(rest) = lower.strip_prefix("update rate:") {
            let number: String = rest
                .trim()
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            self.rate_hz = number.parse::<f64>().ok().filter(|r| *r > 0.0);
        }
        let mentions_gyro = lower.contains("gyr") || lower.contains("rate of turn");
        if mentions_gyro && (lower.contains("deg/s") || lower.contains("dps")) {
            self.gyro_deg = true;
        }
    }
}

/// A header line of an MT Manager export (with or without its preamble).
pub(crate) fn is_header(line: &str) -> bool {
    let names = Split::of_header(line).names(line);
    let has = |n: &str| names.iter().any(|x| x.trim().eq_ignore_ascii_case(n));
    has("PacketCounter") && has("Acc_X") && has("Gyr_X")
}

/// An MT Manager preamble's first line.
pub(crate) fn is_preamble(line: &str) -> bool {
    line.trim_start().starts_with("//")
}

/// The layout of an MT Manager header, `None` if it is not one; `Err` if it is one with no
/// usable time.
fn layout(line: &str, pre: &Preamble) -> Result<Option<TextLayout>, String> {
    let split = Split::of_header(line);
    let names = split.names(line);
    let find = |n: &str| names.iter().position(|x| x.trim().eq_ignore_ascii_case(n));
    let Some(counter) = find("PacketCounter") else {
        return Ok(None);
    };
    let gyro = if pre.gyro_deg {
        GyroUnit::Deg
    } else {
        GyroUnit::Rad
    };
    let no_rate = "the export has no time: SampleTimeFine is empty or absent and the preamble \
                   states no `// Update Rate:` for the packet counter";
    let has_fine = find("SampleTimeFine").is_some();
    let mut wanted = XSENS_COLUMNS;
    if !has_fine {
        wanted[0] = "PacketCounter";
    }
    let Some(indices) = super::text::find_columns(&names, &wanted) else {
        return Ok(None);
    };
    let mut layout = TextLayout::from_indices(
        Format::Xsens,
        split,
        &names,
        indices,
        (AccelUnit::Mps2, gyro),
    );
    layout.time_unit = TimeUnit::S;
    layout.skip_missing = true;
    let counter_time = FallbackTime {
        field: counter,
        name: names[counter].to_string(),
        scale: pre.rate_hz.map_or(1.0, |r| 1.0 / r),
        wraps: Some(PACKET_COUNTER_WRAP),
        unusable: pre.rate_hz.is_none().then(|| no_rate.to_string()),
    };
    if has_fine {
        layout.time_scale = 1.0 / SAMPLE_TIME_FINE_HZ;
        layout.time_wraps = Some(SAMPLE_TIME_FINE_WRAP);
        layout.fallback_time = Some(counter_time);
    } else if pre.rate_hz.is_none() {
        return Err(no_rate.to_string());
    } else {
        layout.time_scale = counter_time.scale;
        layout.time_wraps = counter_time.wraps;
    }
    Ok(Some(layout))
}

/// Read the header at `first` (a `//` line, or the header itself): its line, text and layout.
pub(crate) fn after_preamble<R: std::io::BufRead>(
    lines: &mut LineReader<R>,
    first: (u64, String),
) -> Result<(u64, String, TextLayout), IngestError> {
    let mut pre = Preamble::default();
    let mut line = first;
    for _ in 0..MAX_PREAMBLE_LINES {
        if !is_preamble(&line.1) {
            let at = Location::Line(line.0);
            return match layout(&line.1, &pre) {
                Ok(Some(l)) => Ok((line.0, line.1, l)),
                Err(m) => Err(IngestError::new(at, IngestErrorKind::BadHeader(m))),
                Ok(None) => Err(IngestError::new(
                    at,
                    IngestErrorKind::BadHeader(format!(
                        "an Xsens MT Manager export's preamble ends here, but this is not its \
                         header (PacketCounter, SampleTimeFine, Acc_X…Acc_Z, Gyr_X…Gyr_Z): {:?}",
                        excerpt(&line.1, 120)
                    )),
                )),
            };
        }
        pre.read(&line.1);
        match next_nonblank(lines)? {
            Some(next) => line = next,
            None => break,
        }
    }
    let m = format!("an Xsens `//` preamble with no header within {MAX_PREAMBLE_LINES} lines");
    Err(IngestError::new(
        Location::Line(1),
        IngestErrorKind::BadHeader(m),
    ))
}

#[cfg(test)]
mod tests {
    use super::super::{Format, IngestOptions, SampleReader};

    /// The preamble MT Manager 2022 writes for an MTw Awinda (written from the layout of its
    /// exports; the device lines are its own words).
    const PREAMBLE: &str = "// General information:\n//  MT Manager version: 2022.2.0\n\
        // Device information:\n//  DeviceId: 00B42D4F\n//  ProductCode: MTW2-3A7G6\n\
        // Device settings:\n//  Filter Profile: human(46.1)\n//  Update Rate: 40.0Hz\n\
        // Coordinate system: ENU\n";

    fn read(input: &str) -> Result<Vec<nav::ImuSample>, String> {
        let mut r = SampleReader::new(input.as_bytes(), &IngestOptions::default())
            .map_err(|e| e.to_string())?;
        assert_eq!(r.format(), Format::Xsens);
        r.by_ref()
            .collect::<Result<_, _>>()
            .map_err(|e| e.to_string())
    }

    #[test]
    fn sample_time_fine_in_ticks_that_wrap_with_si_units() {
        let mut input = format!(
            "{PREAMBLE}PacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\tRoll\n"
        );
        // 40 Hz = 250 ticks, across the u32 wrap.
        let start = u32::MAX - 20 * 250;
        for i in 0..60u32 {
            let t = start.wrapping_add(i * 250);
            input.push_str(&format!(
                "{}\t{t}\t0.07\t-0.01\t9.78\t0.002\t-0.0004\t0.006\tNaN\n",
                51_400 + i
            ));
        }
        let s = read(&input).unwrap();
        assert_eq!(s.len(), 60);
        assert!((s[0].t - f64::from(start) * 1e-4).abs() < 1e-9);
        for p in s.windows(2) {
            assert!((p[1].t - p[0].t - 0.025).abs() < 1e-9, "{p:?}");
        }
        assert_eq!(s[0].accel.z, 9.78);
        assert_eq!(s[0].gyro.z, 0.006, "Gyr is rad/s, unconverted");
    }

    #[test]
    fn empty_time_falls_back_to_the_counter_at_the_stated_rate() {
        let mut input =
            format!("{PREAMBLE}PacketCounter;SampleTimeFine;Acc_X;Acc_Y;Acc_Z;Gyr_X;Gyr_Y;Gyr_Z\n");
        // A packet without data first, then 60 packets across the u16 counter's wrap.
        input.push_str("65500;;;;;;;\n");
        for i in 0..60u32 {
            let c = (65_510 + i) % 65_536;
            input.push_str(&format!("{c};NaN;0.07;-0.01;9.78;0.002;-0.0004;0.006\n"));
        }
        let s = read(&input).unwrap();
        assert_eq!(s.len(), 60);
        assert!((s[0].t - 65_510.0 / 40.0).abs() < 1e-9);
        for p in s.windows(2) {
            assert!((p[1].t - p[0].t - 0.025).abs() < 1e-9, "{p:?}");
        }
    }

    #[test]
    fn no_time_and_no_rate_is_named() {
        let mut input = String::from(
            "// Filter Profile: human(46.1)\nPacketCounter SampleTimeFine Acc_X Acc_Y Acc_Z Gyr_X Gyr_Y Gyr_Z\n",
        );
        for i in 0..5 {
            input.push_str(&format!("{i} NaN 0.07 -0.01 9.78 0.002 -0.0004 0.006\n"));
        }
        let e = read(&input).unwrap_err();
        assert!(
            e.starts_with("line 3: the export has no time: SampleTimeFine is empty"),
            "{e}"
        );
    }

    #[test]
    fn a_preamble_naming_degrees_reads_degrees() {
        let mut input = String::from(
            "// Update Rate: 100.0Hz\n// Rate of turn unit: deg/s\n\
             PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n",
        );
        for i in 0..60 {
            input.push_str(&format!("{i},{},0,0,9.8,0,0,180\n", 1000 + 100 * i));
        }
        let s = read(&input).unwrap();
        assert!((s[0].gyro.z - std::f64::consts::PI).abs() < 1e-12);
    }
}
