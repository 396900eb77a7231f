//! Errors and warnings of the readers, each naming where in the input it arose.
//!
//! `Display` is written to follow a path prefix: the CLI prints `"{path}: {err}"`, which reads
//! `walk.csv: line 1043: gx: "abc" is not a number`.

use std::fmt;

use super::{Caller, Format, TimeUnit};

/// Where in the input something was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// Before any line or record: the input as a whole (empty input, for example).
    Start,
    /// A text line, counted from 1.
    Line(u64),
    /// A byte offset into a binary stream, counted from 0 (the first byte of the record).
    Byte(u64),
    /// A live walk's sample, counted from 1 over all its batches.
    Sample(u64),
    /// A line of one file of a multi-file export (its index among the files; the reader
    /// names it in its errors and warnings, see [`IngestError::entry`]).
    Entry { entry: u16, line: u64 },
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Start => f.write_str("start of input"),
            Location::Line(n) => write!(f, "line {n}"),
            Location::Byte(n) => write!(f, "byte {n}"),
            Location::Sample(n) => write!(f, "sample {n}"),
            Location::Entry { entry, line } => write!(f, "line {line} of file {}", entry + 1),
        }
    }
}

/// Something the reader accepted but the user should hear about (a gap, skipped bytes, a
/// dropped duplicate).
#[derive(Debug, Clone, PartialEq)]
pub struct Warning {
    pub location: Location,
    pub message: String,
    /// The file of a multi-file export it is about (a zip entry, or a path).
    pub entry: Option<String>,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(entry) = &self.entry {
            write!(f, "{entry}: ")?;
        }
        write!(f, "{}: {}", self.location, self.message)
    }
}

/// Why the input was refused, and where. An error ends the sample stream.
///
/// `Display` is written by hand: "walk.csv: input is empty" reads better than
/// "walk.csv: start of input: input is empty".
#[derive(Debug, thiserror::Error)]
pub struct IngestError {
    pub location: Location,
    pub kind: IngestErrorKind,
    /// The file of a multi-file export it is in (a zip entry, or a path): `location` is then
    /// a line of that file.
    pub entry: Option<String>,
}

impl fmt::Display for IngestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(entry) = &self.entry {
            write!(f, "{entry}: ")?;
        }
        match self.location {
            Location::Start => write!(f, "{}", self.kind),
            loc => write!(f, "{loc}: {}", self.kind),
        }
    }
}

impl IngestError {
    pub fn new(location: Location, kind: IngestErrorKind) -> Self {
        Self {
            location,
            kind,
            entry: None,
        }
    }

    /// The same error, named as in the file `names[entry]` if its location is a line of one.
    pub(crate) fn in_entry(mut self, names: &[String]) -> Self {
        if let Location::Entry { entry, line } = self.location
            && let Some(name) = names.get(usize::from(entry))
        {
            self.entry = Some(name.clone());
            self.location = if line == 0 {
                Location::Start
            } else {
                Location::Line(line)
            };
        }
        self
    }

    /// The same error, naming the options that fix it the way `caller` gives them. The
    /// decoders build their errors in the CLI's words; the reader says whose they are.
    pub fn for_caller(mut self, caller: Caller) -> Self {
        use IngestErrorKind as K;
        match &mut self.kind {
            K::WrongFormat { caller: c, .. }
            | K::UnknownBinary { caller: c }
            | K::ImplausibleRate { caller: c, .. }
            | K::ImplausibleAccel { caller: c, .. }
            | K::ImplausibleGyro { caller: c, .. }
            | K::AccelLooksLikeG { caller: c, .. }
            | K::AccelLooksLikeMps2 { caller: c, .. }
            | K::GyroLooksLikeDeg { caller: c, .. } => *c = caller,
            _ => {}
        }
        self
    }
}

/// ", pass --accel-unit g" and the like, when there is a fix to name.
fn fix(caller: &Caller, name: &str, value: Option<&str>) -> String {
    match value {
        Some(v) => format!("; pass {}", caller.set(name, v)),
        None => String::new(),
    }
}

/// The layouts `Format::Auto` recognises, quoted in the message for an unknown header.
pub const ACCEPTED_LAYOUTS: &str = "canonical CSV with header `t,ax,ay,az,gx,gy,gz` (s, m/s², rad/s); \
     x-io export with header `Time (s),Gyroscope X (deg/s),…,Accelerometer Z (g)`; \
     PyShoe CSV with header `t_s,ax_mps2,…,gz_radps[,…]`; \
     MicroStrain SensorConnect CSV export with header `Time,NODE:scaledAccelX,…,NODE:scaledGyroZ` \
     or `…:estCompensatedAccelX,…,:estAngularRateZ` (optionally after a `DATA_START` preamble); \
     PX4 sensor_combined CSV (ulog2csv) with `timestamp,gyro_rad[0],…,accelerometer_m_s2[2]` (µs, m/s², rad/s); \
     Movella DOT CSV export with its `sep=,`/`DeviceTag:` preamble and `PacketCounter,SampleTimeFine,…,Acc_X,…,Gyr_Z` (µs, m/s², °/s); \
     Xsens MT Manager text export with its `//` preamble and `PacketCounter,SampleTimeFine,…,Acc_X,…,Gyr_Z` (10 kHz ticks, m/s², rad/s); \
     Shimmer Consensys CSV export with `\"sep=;\"`, `…_Timestamp_Unix_CAL;…_Accel_LN_X_CAL;…;…_Gyro_Z_CAL;` and a units row; \
     OpenShoe/MicroStrain text log with a `Header:` line; \
     a multi-file export (Sensor Logger, phyphox, MetaWear: one CSV per sensor) as its zip, its directory or its files; \
     MicroStrain 3DM-GX3-25 binary stream of 0xC2/0xCB records";

/// What was wrong. Messages name the column and quote the offending text where there is one.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IngestErrorKind {
    #[error("read failed: {0}")]
    Io(#[source] std::io::Error),
    #[error("line is longer than {limit} bytes")]
    LineTooLong { limit: usize },
    #[error("not UTF-8 text")]
    NotText,
    #[error("input is empty")]
    Empty,
    #[error("unrecognised header {header:?}{hint}; accepted layouts: {ACCEPTED_LAYOUTS}")]
    UnknownHeader { header: String, hint: String },
    #[error(
        "this is {}; use {} or leave {} ({} reads {}; the header is {header:?})",
        found.with_article(),
        caller.set("format", found.name()),
        caller.set("format", "auto"),
        caller.set("format", requested.name()),
        requested.with_article()
    )]
    WrongFormat {
        requested: Format,
        found: Format,
        header: String,
        caller: Caller,
    },
    #[error("{0}")]
    BadHeader(String),
    /// Options that do not go together (`--delimiter` without `--columns`, for example).
    #[error("{0}")]
    BadOption(String),
    #[error(
        "binary data that does not start with a valid MicroStrain 0xC2/0xCB record; \
         pass {} to skip leading bytes, or see the accepted layouts: {ACCEPTED_LAYOUTS}",
        caller.set("format", "microstrain")
    )]
    UnknownBinary { caller: Caller },
    #[error("no valid MicroStrain 0xC2/0xCB record in {bytes} bytes")]
    NoRecord { bytes: u64 },
    #[error("{column}: {text:?} is not a number")]
    NotANumber { column: String, text: String },
    #[error("{column}: the sensor flagged this value invalid ({column}:valid = {text})")]
    FlaggedInvalid { column: String, text: String },
    #[error("{column}: empty field")]
    EmptyField { column: String },
    #[error("{column}: {text} is not a finite number")]
    NotFinite { column: String, text: String },
    #[error("missing column {column} (row has {found} of {expected} fields)")]
    MissingColumn {
        column: String,
        found: usize,
        expected: usize,
    },
    #[error("row has {found} fields, expected {expected}")]
    FieldCount { found: usize, expected: usize },
    #[error("record type {text:?} is not supported (expected {expected})")]
    UnexpectedRecord {
        text: String,
        expected: &'static str,
    },
    #[error("time goes backwards ({0})")]
    TimeBackwards(TimePair),
    #[error("time does not increase (t = {} s twice{detail})", nav::error::Num(*t))]
    TimeRepeated { t: f64, detail: &'static str },
    /// `time_unit`: the unit that brings the rate into the bounds, if one does.
    #[error(
        "sample rate {rate_hz:.1} Hz (median of the first {periods} sample periods) is outside \
         {min_hz} Hz to {max_hz} Hz{}",
        match time_unit {
            Some(u) => format!("; is the time column in {u}? pass {}", caller.set("time_unit", u.name())),
            None if *rate_hz < *min_hz => "; a foot-mounted IMU must sample at least that fast to see each stance".to_string(),
            None => "; is the time column in seconds?".to_string(),
        }
    )]
    ImplausibleRate {
        rate_hz: f64,
        periods: usize,
        min_hz: f64,
        max_hz: f64,
        time_unit: Option<TimeUnit>,
        caller: Caller,
    },
    /// `unit`: the unit the file is most likely in, when the reader assumed the other.
    #[error("accelerometer magnitude {mps2:.1} m/s² ({:.1} g) exceeds {limit_g} g{}", mps2 / super::G,
        match unit { Some(u) => format!("; is the file in m/s²? (pass {})", caller.set("accel_unit", u)), None => String::new() })]
    ImplausibleAccel {
        mps2: f64,
        limit_g: f64,
        unit: Option<&'static str>,
        caller: Caller,
    },
    #[error("angular rate magnitude {rad_s:.1} rad/s exceeds {limit} rad/s{}",
        match unit { Some(u) => format!("; is the file in °/s? (pass {})", caller.set("gyro_unit", u)), None => String::new() })]
    ImplausibleGyro {
        rad_s: f64,
        limit: f64,
        unit: Option<&'static str>,
        caller: Caller,
    },
    #[error(
        "accelerometer magnitude {magnitude:.2} at rest looks like g{}",
        fix(caller, "accel_unit", Some("g"))
    )]
    AccelLooksLikeG { magnitude: f64, caller: Caller },
    #[error(
        "accelerometer magnitude {magnitude:.2} g at rest looks like m/s²{}",
        fix(caller, "accel_unit", Some("mps2"))
    )]
    AccelLooksLikeMps2 { magnitude: f64, caller: Caller },
    /// A gyro in °/s read as rad/s: what gave it away.
    #[error(
        "the angular rates look like °/s, not rad/s: {evidence}{}",
        fix(caller, "gyro_unit", Some("deg"))
    )]
    GyroLooksLikeDeg { evidence: String, caller: Caller },
    #[error("no reference points after the header")]
    NoPoints,
    /// A zip whose entries decode to more than the reader may hold.
    #[error(
        "decoded, the zip's files pass the limit of {limit} bytes{}; a zip that expands so \
         far is refused as a zip bomb would be",
        match caller {
            Caller::Cli => String::new(),
            _ => " (serve --max-upload-mib): the decoded size is what counts".to_string(),
        }
    )]
    TooLarge { limit: u64, caller: Caller },
    /// A zip that cannot be read, or holds too many files.
    #[error("{0}")]
    BadArchive(String),
}

/// Two times, printed with as many decimals as it takes to tell them apart (OpenShoe's epoch
/// times agree to the millisecond in their first ten digits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimePair {
    pub t: f64,
    pub prev: f64,
}

impl fmt::Display for TimePair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use nav::error::Num;
        if [self.t, self.prev]
            .iter()
            .any(|v| v.abs() >= Num::EXPONENT_FROM)
        {
            return write!(f, "{} s after {} s", Num(self.t), Num(self.prev));
        }
        for decimals in [3, 6, 9] {
            let (a, b) = (
                format!("{:.*}", decimals, self.t),
                format!("{:.*}", decimals, self.prev),
            );
            if a != b {
                return write!(f, "{a} s after {b} s");
            }
        }
        write!(f, "{} s after {} s", self.t, self.prev)
    }
}

/// Cut user text quoted in a message to a readable length (on a character boundary).
pub(crate) fn excerpt(text: &str, max_chars: usize) -> String {
    match text.char_indices().nth(max_chars) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_reads_after_a_path_prefix() {
        let e = IngestError::new(
            Location::Line(1043),
            IngestErrorKind::NotANumber {
                column: "gx".into(),
                text: "abc".into(),
            },
        );
        assert_eq!(
            format!("walk.csv: {e}"),
            r#"walk.csv: line 1043: gx: "abc" is not a number"#
        );
        let e = IngestError::new(Location::Start, IngestErrorKind::Empty);
        assert_eq!(e.to_string(), "input is empty");
    }

    #[test]
    fn time_pair_shows_enough_decimals() {
        let p = TimePair {
            t: 1.234,
            prev: 1.24,
        };
        assert_eq!(p.to_string(), "1.234 s after 1.240 s");
        let p = TimePair {
            t: 1274439406.2460,
            prev: 1274439406.2462,
        };
        assert_eq!(
            p.to_string(),
            "1274439406.246000 s after 1274439406.246200 s"
        );
    }

    #[test]
    fn excerpt_cuts_on_char_boundaries() {
        assert_eq!(excerpt("héllo", 2), "hé…");
        assert_eq!(excerpt("hi", 5), "hi");
    }
}
