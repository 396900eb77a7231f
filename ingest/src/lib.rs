//! Reading IMU recordings: streaming parsers for the file formats pednav accepts, and the
//! checks every sample stream passes before it reaches [`nav`].
//!
//! # Use
//!
//! ```no_run
//! use std::{fs::File, io::BufReader};
//! use ingest::{IngestOptions, SampleReader};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let file = BufReader::new(File::open("walk.csv")?);
//! let mut reader = SampleReader::new(file, &IngestOptions::default())?;
//! for sample in reader.by_ref() {
//!     let sample = sample?; // nav::ImuSample, SI units; an error ends the stream
//!     # let _ = sample;
//! }
//! println!("{} samples as {}, {} duplicates dropped", reader.stats().samples,
//!          reader.format(), reader.stats().duplicates_dropped);
//! for warning in reader.take_warnings() {
//!     eprintln!("walk.csv: {warning}"); // "walk.csv: line 2457: gap of …"
//! }
//! # Ok(()) }
//! ```
//!
//! - [`SampleReader::new`]`(input: impl BufRead, &IngestOptions)` reads the header (or the
//!   first binary record) and fails early if the layout is unknown, quoting the header and
//!   listing the accepted layouts.
//! - The reader is an `Iterator<Item = Result<ImuSample, IngestError>>`; after an `Err` it
//!   returns `None`.
//! - [`SampleReader::stats`] counts samples, dropped duplicates, skipped binary bytes, gaps
//!   and warnings; [`SampleReader::take_warnings`] drains up to [`MAX_STORED_WARNINGS`] stored
//!   warnings (the rest are only counted in `warnings_total`).
//! - [`read_reference`] reads a reference track (`t,north,east[,down]`).
//! - [`write_canonical_csv_header`] / [`write_canonical_csv_row`] write the canonical CSV.
//!
//! # Formats ([`Format`])
//!
//! | name          | recognised by                                  | units (native)     |
//! |---------------|------------------------------------------------|--------------------|
//! | `csv`         | header `t,ax,ay,az,gx,gy,gz`, exactly 7 columns | s, m/s², rad/s     |
//! | `xio`         | x-io header `Time (s),Gyroscope X (deg/s),…`    | s, g, °/s          |
//! | `pyshoe`      | header `t_s,ax_mps2,…,gz_radps[,…]`             | s, m/s², rad/s     |
//! | `openshoe`    | `Inertial data.` / `Header:` lines, 0xcb rows   | epoch s, g, rad/s  |
//! | `microstrain` | first byte 0xC2/0xCB with a valid checksum      | 16 µs ticks, g, rad/s |
//! | `sensorconnect` | `Time,NODE:scaledAccelX,…` or `…:estCompensatedAccelX,…`, optional `DATA_START` preamble | s, g or m/s², rad/s |
//! | `px4`         | `timestamp,gyro_rad[0],…,accelerometer_m_s2[0],…` (ulog2csv `sensor_combined`) | µs, m/s², rad/s |
//! | `movella`     | `sep=,`/`DeviceTag:` preamble, `PacketCounter,SampleTimeFine,…,Acc_X,…,Gyr_X,…` | µs (u32, unwrapped), m/s², °/s |
//! | `xsens`       | `//` preamble and/or `PacketCounter,SampleTimeFine,…,Acc_X,…,Gyr_X,…` (tab, comma, semicolon or spaces) | 10 kHz ticks (u32, unwrapped) or counter ÷ stated rate, m/s², rad/s (°/s if the preamble says) |
//! | `shimmer`     | `"sep=;"`, `…_Timestamp_Unix_CAL;…_Accel_LN_X_CAL;…_Gyro_X_CAL;`, units row | from the units row (ms, m/(s²), °/s) |
//! | `sensorlogger` | a zip, directory or files with `TotalAcceleration.csv` and `Gyroscope.csv` (`time,seconds_elapsed,z,y,x`) | ns, m/s², rad/s |
//! | `phyphox`     | a zip, directory or files with `"Time (s)","Acceleration x (m/s^2)",…` and `"Gyroscope x (rad/s)",…` | s, m/s², rad/s |
//! | `metawear`    | a zip, directory or files with `epoch (ms),…,x-axis (g),…` and `…,x-axis (deg/s),…` | ms, g, °/s |
//! | `columns`     | declared by [`IngestOptions::columns`] (the `csv` crate)     | declared           |
//!
//! `auto` peeks at the first bytes: a valid binary record means `microstrain`, a zip a
//! multi-file export ([`SampleReader::from_parts`] takes one as its files), anything else is
//! read as text and told apart by its header. [`IngestOptions::accel_unit`] and
//! [`IngestOptions::gyro_unit`] override a format's own units (g = 9.80665 m/s²).
//!
//! # Checks (all formats; thresholds are the constants re-exported here)
//!
//! - exact repeats of the previous sample are dropped and counted (x-io exports have them);
//!   the same time with other values, or time going backwards, is an error;
//! - unparsable, empty, NaN or infinite numbers, missing or surplus columns are errors naming
//!   the line, the column and the text;
//! - the nominal period is the median of the first 50; a rate outside [`MIN_RATE_HZ`]–
//!   [`MAX_RATE_HZ`] (20 Hz–5 kHz) is an error, a step over [`GAP_PERIODS`] (5.5) periods a
//!   warning counted in `gaps`;
//! - |accel| > [`MAX_ACCEL_G`] (50 g) or |gyro| > [`MAX_GYRO_RAD_S`] (50 rad/s) is an error
//!   with a units hint, and a still start whose |accel| is ≈ 1 m/s² (or ≈ 9.8 g) is an error
//!   naming the option that fixes it.
//!
//! Memory stays flat: lines are capped at [`MAX_LINE_BYTES`], binary input is read in
//! 4 KiB chunks, and at most 51 samples are held back for the start-up checks (they are not
//! handed on if an error comes before the checks are done). No input makes the reader panic.
//!
//! # Features
//!
//! - `clap` (off by default): [`IngestOptions`] derives `clap::Args`, so a command line can
//!   flatten its flags (`--format`, `--accel-unit`, …), and `Named` is the value parser that
//!   lists a choice's names in `--help` and in its error. Without it the crate builds no clap.

#![forbid(unsafe_code)]

mod archive;
mod columns;
mod csv;
mod detect;
mod error;
mod mapping;
mod merge;
mod microstrain;
mod movella;
mod names;
mod openshoe;
mod options;
mod parts;
mod peek;
mod px4;
mod pyshoe;
mod reference;
mod sensorconnect;
mod shimmer;
mod stream;
mod text;
mod validate;
mod xio;
mod xsens;

use std::io::BufRead;

use nav::ImuSample;
use serde::Serialize;

use peek::Peeked;

pub use archive::{DEFAULT_MAX_DECODED, MAX_ENTRIES};
pub use csv::{CANONICAL_COLUMNS, write_canonical_csv_header, write_canonical_csv_row};
pub use error::{ACCEPTED_LAYOUTS, IngestError, IngestErrorKind, Location, TimePair, Warning};
pub use mapping::{ColumnMap, ColumnRef, Delimiter, ParseColumnsError, TimeUnit, VALUE_KEYS};
pub use merge::Part;
pub use microstrain::TICKS_PER_SECOND as MICROSTRAIN_TICKS_PER_SECOND;
pub use names::ParseNameError;
#[cfg(feature = "clap")]
pub use options::Named;
pub use options::{AccelUnit, Caller, Format, GyroUnit, IngestOptions};
pub use reference::{ReferencePoint, read_reference};
pub use stream::{BatchChecks, BatchRefused, Checked, Row};
pub use text::MAX_LINE_BYTES;
pub use validate::{
    GAP_PERIODS, MAX_ACCEL_G, MAX_FOOT_RATE_RAD_S, MAX_GYRO_AT_REST_RAD_S,
    MAX_GYRO_JITTER_AT_REST_RAD_S, MAX_GYRO_RAD_S, MAX_RATE_HZ, MIN_RATE_HZ,
    WINDOW as STARTUP_WINDOW,
};

/// Standard gravity, for converting g to m/s².
pub const G: f64 = 9.80665;

/// Bytes looked at under `--format microstrain` for a text header (SensorConnect's headers
/// run to a few kilobytes with several nodes).
const SNIFF_BYTES: usize = 16 * 1024;

/// Bytes looked at under `--format auto` before a decoder starts.
const HEAD_BYTES: usize = 4096;

/// Samples [`SampleReader::units_verdict`] reads on at most: a minute at 1 kHz, in a few
/// milliseconds.
pub const UNITS_LOOKAHEAD: usize = 60_000;

/// Warnings stored between calls to [`SampleReader::take_warnings`].
pub const MAX_STORED_WARNINGS: usize = 100;

/// What the reader did so far.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct IngestStats {
    /// Samples handed on.
    pub samples: u64,
    /// Rows or records identical to the previous one, dropped.
    pub duplicates_dropped: u64,
    /// Binary bytes skipped to resynchronise (including a truncated final record).
    pub bytes_skipped: u64,
    /// Steps longer than [`GAP_PERIODS`] nominal periods.
    pub gaps: u64,
    /// Every warning raised, stored or not.
    pub warnings_total: u64,
}

/// One sample as a decoder read it, in the format's own units.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Raw {
    pub location: Location,
    pub t: f64,
    pub accel: [f64; 3],
    pub gyro: [f64; 3],
}

/// Statistics and warnings, shared by the decoders and the checks.
#[derive(Debug, Clone, Default)]
pub(crate) struct Report {
    pub stats: IngestStats,
    pub warnings: Vec<Warning>,
}

impl Report {
    pub fn warn(&mut self, location: Location, message: String) {
        self.stats.warnings_total += 1;
        if self.warnings.len() < MAX_STORED_WARNINGS {
            self.warnings.push(Warning {
                location,
                message,
                entry: None,
            });
        }
    }
}

/// From a walk's units to SI: the one place where a sample's numbers become seconds, m/s² and
/// rad/s, for a file's samples and a live walk's alike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiScale {
    time: f64,
    accel: f64,
    gyro: f64,
}

impl SiScale {
    /// Samples read in `units`, timed in a unit of `time_si` seconds.
    pub fn new(units: (AccelUnit, GyroUnit), time_si: f64) -> Self {
        Self {
            time: time_si,
            accel: units.0.to_si(),
            gyro: units.1.to_si(),
        }
    }

    pub fn sample(&self, t: f64, accel: [f64; 3], gyro: [f64; 3]) -> ImuSample {
        ImuSample::new(
            t * self.time,
            accel.map(|a| a * self.accel),
            gyro.map(|w| w * self.gyro),
        )
    }

    /// A live row ([`Row`]: t, ax, ay, az, gx, gy, gz).
    pub fn row(&self, r: &Row) -> ImuSample {
        self.sample(r[0], [r[1], r[2], r[3]], [r[4], r[5], r[6]])
    }
}

enum Decoder<R> {
    // Boxed: the text layout is several times the binary decoder's size.
    Text(Box<text::TextDecoder<R>>),
    Binary(microstrain::BinaryDecoder<R>),
    Columns(Box<columns::ColumnsDecoder<R>>),
    /// A multi-file export's accelerometer and gyro files, merged.
    Multi(Box<merge::MergeDecoder>),
    /// A live walk's stored rows.
    Rows(stream::RowsDecoder),
}

/// IMU samples from any supported input, in SI units, checked. See the [module docs](self).
pub struct SampleReader<R> {
    decoder: Decoder<Peeked<R>>,
    format: Format,
    units: (AccelUnit, GyroUnit),
    /// Factor from the time column's unit to seconds.
    time_si: f64,
    validator: validate::Validator,
    report: Report,
    done: bool,
    /// Where the last sample handed out was read.
    last: Location,
    caller: Caller,
    /// The files of a multi-file export, by [`Location::Entry`]'s index (empty otherwise).
    entries: Vec<String>,
}

impl SampleReader<std::io::Empty> {
    /// A live walk's rows ([`Row`], in the units `opts` declares), read as its canonical CSV
    /// would be — the same units, checks, counts, warnings and errors, each sample located
    /// at the line it has in that CSV — without the text: no number is written or parsed.
    pub fn from_rows(
        rows: impl Iterator<Item = Row> + Send + 'static,
        opts: &IngestOptions,
    ) -> Result<Self, IngestError> {
        opts.check()
            .map_err(|m| IngestError::new(Location::Start, IngestErrorKind::BadOption(m)))
            .map_err(|e| e.for_caller(opts.caller))?;
        // The rows are the canonical layout: a setting that declares another (a reprocess may
        // carry one) is refused, as the walk's CSV would have refused it, not ignored.
        let layout = [
            ("format", !matches!(opts.format, Format::Auto | Format::Csv)),
            ("columns", opts.columns.is_some()),
            ("delimiter", opts.delimiter.is_some()),
            ("skip_rows", opts.skip_rows > 0),
        ];
        if let Some((name, _)) = layout.iter().find(|(_, set)| *set) {
            let m = format!(
                "{} does not apply to a live walk: its samples are stored as [t, ax, ay, az, \
                 gx, gy, gz] rows",
                opts.caller.name(name)
            );
            let e = IngestError::new(Location::Start, IngestErrorKind::BadOption(m));
            return Err(e.for_caller(opts.caller));
        }
        let units = (
            opts.accel_unit.unwrap_or(AccelUnit::Mps2),
            opts.gyro_unit.unwrap_or(GyroUnit::Rad),
        );
        let time_si = opts.time_unit.unwrap_or(TimeUnit::S).to_si();
        Ok(Self {
            decoder: Decoder::Rows(stream::RowsDecoder {
                rows: Box::new(rows),
                // The CSV's header.
                line: 1,
            }),
            format: Format::Csv,
            units,
            time_si,
            // As canonical CSV: no units stated.
            validator: validate::Validator::new(units, time_si),
            caller: opts.caller,
            report: Report::default(),
            done: false,
            last: Location::Start,
            entries: Vec::new(),
        })
    }
}

impl<R: BufRead> SampleReader<R> {
    /// Recognise (or check) the format and read the header. Fails on empty input, an unknown
    /// or mismatched header, or a read error. A zip (a multi-file export) may decode to
    /// [`DEFAULT_MAX_DECODED`] bytes.
    pub fn new(input: R, opts: &IngestOptions) -> Result<Self, IngestError> {
        Self::with_limit(input, opts, DEFAULT_MAX_DECODED)
    }

    /// [`SampleReader::new`], with a zip allowed to decode to `max_decoded` bytes at most
    /// (the server's upload limit), and to be that large itself.
    pub fn with_limit(
        input: R,
        opts: &IngestOptions,
        max_decoded: u64,
    ) -> Result<Self, IngestError> {
        Self::open(input, opts, max_decoded).map_err(|e| e.for_caller(opts.caller))
    }

    /// The walk of a multi-file export given as its files (a directory's, or several named
    /// on the command line): the accelerometer's and the gyro's are found by their headers
    /// (and, for Sensor Logger, their names), the others ignored.
    pub fn from_parts(parts: Vec<Part>, opts: &IngestOptions) -> Result<Self, IngestError> {
        Self::open_multi(parts, opts).map_err(|e| e.for_caller(opts.caller))
    }

    fn open_multi(parts: Vec<Part>, opts: &IngestOptions) -> Result<Self, IngestError> {
        opts.check()
            .map_err(|m| IngestError::new(Location::Start, IngestErrorKind::BadOption(m)))?;
        if opts.columns.is_some() || opts.skip_rows > 0 {
            let m = format!(
                "{} and {} are for one delimited file, not a multi-file export",
                opts.caller.name("columns"),
                opts.caller.name("skip_rows")
            );
            return Err(IngestError::new(
                Location::Start,
                IngestErrorKind::BadOption(m),
            ));
        }
        let mut report = Report::default();
        let (decoder, entries, app) = archive::open_parts(parts, &mut report)?;
        if !matches!(opts.format, Format::Auto) && opts.format != app {
            let m = format!(
                "this is {}; use {} or leave {}",
                app.with_article(),
                opts.caller.set("format", app.name()),
                opts.caller.set("format", "auto")
            );
            return Err(IngestError::new(
                Location::Start,
                IngestErrorKind::BadOption(m),
            ));
        }
        let (time, accel, gyro) = parts::PartLayout::units(app);
        let units = (
            opts.accel_unit.unwrap_or(accel),
            opts.gyro_unit.unwrap_or(gyro),
        );
        let time_si = opts.time_unit.unwrap_or(time).to_si();
        Ok(Self {
            decoder: Decoder::Multi(Box::new(decoder)),
            format: app,
            units,
            time_si,
            // Each app documents its units (see `parts`).
            validator: validate::Validator::new(units, time_si).units_stated(true),
            caller: opts.caller,
            report,
            done: false,
            last: Location::Start,
            entries,
        })
    }

    fn open(input: R, opts: &IngestOptions, max_decoded: u64) -> Result<Self, IngestError> {
        opts.check()
            .map_err(|m| IngestError::new(Location::Start, IngestErrorKind::BadOption(m)))?;
        // Enough bytes for the longest binary record decide whether the input starts with one;
        // under `--format microstrain`, enough to recognise a text header and say so.
        let peek = match opts.format {
            Format::MicroStrain => SNIFF_BYTES,
            // A header and a dozen rows, to tell a DOT export without its preamble from MT
            // Manager's by its time steps.
            Format::Auto => microstrain::LONGEST.max(HEAD_BYTES),
            _ => microstrain::LONGEST,
        };
        let peeked = Peeked::new(input, peek)
            .map_err(|e| IngestError::new(Location::Start, IngestErrorKind::Io(e)))?;
        if opts.format == Format::MicroStrain && !microstrain::starts_with_record(&peeked.head) {
            // Reading the head again (it is a copy) costs nothing if it is not text.
            if let Ok(d) = detect::open(&peeked.head[..], Format::Auto, 0) {
                let found = d.layout().format;
                return Err(IngestError::new(
                    d.header_location(),
                    IngestErrorKind::WrongFormat {
                        requested: Format::MicroStrain,
                        found,
                        header: d.header_excerpt(),
                        caller: opts.caller,
                    },
                ));
            }
        }
        let binary = match opts.format {
            Format::MicroStrain => true,
            // A declared layout or preamble is text.
            Format::Auto if opts.columns.is_none() && opts.skip_rows == 0 => {
                microstrain::starts_with_record(&peeked.head)
            }
            _ => false,
        };
        if peeked.head.is_empty() {
            return Err(IngestError::new(Location::Start, IngestErrorKind::Empty));
        }
        let multi = matches!(
            opts.format,
            Format::Auto | Format::SensorLogger | Format::Phyphox | Format::MetaWear
        );
        if archive::is_zip(&peeked.head) && (!multi || opts.columns.is_some()) {
            let m = format!(
                "this is a zip, which pednav reads as a multi-file export (Sensor Logger, \
                 phyphox, MetaWear): leave {}{}",
                opts.caller.set("format", "auto"),
                if opts.columns.is_some() {
                    format!(" and give no {}", opts.caller.name("columns"))
                } else {
                    String::new()
                }
            );
            return Err(IngestError::new(
                Location::Start,
                IngestErrorKind::BadOption(m),
            ));
        }
        if multi && archive::is_zip(&peeked.head) {
            // The zip's directory is at its end: it is read whole (as large as it may
            // decode to, at most), then its two files decoded.
            let mut bytes = Vec::new();
            let mut whole = std::io::Read::take(peeked, max_decoded.saturating_add(1));
            std::io::Read::read_to_end(&mut whole, &mut bytes)
                .map_err(|e| IngestError::new(Location::Start, IngestErrorKind::Io(e)))?;
            if bytes.len() as u64 > max_decoded {
                let kind = IngestErrorKind::TooLarge {
                    limit: max_decoded,
                    caller: opts.caller,
                };
                return Err(IngestError::new(Location::Start, kind));
            }
            let parts = archive::zip_parts(&bytes, max_decoded, opts.caller)?;
            return Self::open_multi(parts, opts);
        }
        // The time column's own unit, as the layout states it (seconds unless it says).
        let mut native_time = TimeUnit::S;
        let (decoder, format, native) = if binary {
            if opts.time_unit.is_some() {
                let m = format!(
                    "{} is for text files: a MicroStrain binary stream times itself",
                    opts.caller.name("time_unit")
                );
                let kind = IngestErrorKind::BadOption(m);
                return Err(IngestError::new(Location::Start, kind));
            }
            let d = microstrain::BinaryDecoder::new(peeked);
            (
                Decoder::Binary(d),
                Format::MicroStrain,
                (AccelUnit::G, GyroUnit::Rad),
            )
        } else if let Some(map) = &opts.columns {
            let d = columns::ColumnsDecoder::open(peeked, map, opts)?;
            let native = (AccelUnit::Mps2, GyroUnit::Rad);
            (Decoder::Columns(Box::new(d)), Format::Columns, native)
        } else {
            let requested = match opts.format {
                Format::Auto if opts.skip_rows == 0 && movella::preambleless_dot(&peeked.head) => {
                    Format::Movella
                }
                f => f,
            };
            let d = detect::open(peeked, requested, opts.skip_rows).map_err(|e| {
                // Text that is not UTF-8 under `Auto` is most likely binary with a bad start.
                match e.kind {
                    IngestErrorKind::NotText if opts.format == Format::Auto => IngestError::new(
                        Location::Start,
                        IngestErrorKind::UnknownBinary {
                            caller: opts.caller,
                        },
                    ),
                    _ => e,
                }
            })?;
            let layout = d.layout();
            let (format, native) = (layout.format, (layout.accel_unit, layout.gyro_unit));
            native_time = layout.time_unit;
            (Decoder::Text(Box::new(d)), format, native)
        };
        let units = (
            opts.accel_unit.unwrap_or(native.0),
            opts.gyro_unit.unwrap_or(native.1),
        );
        Ok(Self {
            decoder,
            format,
            units,
            time_si: opts.time_unit.unwrap_or(native_time).to_si(),
            // Canonical CSV and a declared layout state no units; every other layout documents
            // them (the at-rest guess is for the former).
            validator: validate::Validator::new(
                units,
                opts.time_unit.unwrap_or(native_time).to_si(),
            )
            .units_stated(!matches!(format, Format::Csv | Format::Columns)),
            caller: opts.caller,
            report: Report::default(),
            done: false,
            last: Location::Start,
            entries: Vec::new(),
        })
    }

    /// The format read (the detected one under `Auto`).
    pub fn format(&self) -> Format {
        self.format
    }

    /// The units the columns are read in (the format's own unless overridden).
    pub fn units(&self) -> (AccelUnit, GyroUnit) {
        self.units
    }

    /// Counts so far (final once the iterator has returned `None`).
    pub fn stats(&self) -> &IngestStats {
        &self.report.stats
    }

    /// Where the last sample handed out was read (its line, or its byte offset in a binary
    /// stream), so that a later stage refusing it can say where it is.
    pub fn last_location(&self) -> Location {
        self.last
    }

    /// The warnings stored since the last call (at most [`MAX_STORED_WARNINGS`]).
    pub fn take_warnings(&mut self) -> Vec<Warning> {
        let mut warnings = std::mem::take(&mut self.report.warnings);
        for w in &mut warnings {
            if let Location::Entry { entry, line } = w.location
                && let Some(name) = self.entries.get(usize::from(entry))
            {
                w.entry = Some(name.clone());
                w.location = Location::Line(line);
            }
        }
        warnings
    }

    /// Whether the walk's units look wrong, judged from the samples still to come: called
    /// when the filter found no initial standstill, which a gyro in °/s read as rad/s causes
    /// (its noise looks like motion) before any swing shows the mistake. Reads on at most
    /// [`UNITS_LOOKAHEAD`] samples: a swing above [`MAX_FOOT_RATE_RAD_S`] means °/s, and a
    /// sample the checks refuse with a unit hint is its own answer. `None`: the units are
    /// not to blame, as far as the walk shows.
    pub fn units_verdict(&mut self) -> Option<IngestError> {
        if self.units.1 != GyroUnit::Rad {
            return None;
        }
        let mut peak = (0.0_f64, self.last);
        for _ in 0..UNITS_LOOKAHEAD {
            match self.next()? {
                Ok(s) if s.gyro.norm() > peak.0 => peak = (s.gyro.norm(), self.last),
                Ok(_) => {}
                Err(e) => {
                    let hint = matches!(
                        e.kind,
                        IngestErrorKind::ImplausibleGyro { unit: Some(_), .. }
                            | IngestErrorKind::ImplausibleAccel { unit: Some(_), .. }
                    );
                    return hint.then_some(e);
                }
            }
        }
        (peak.0 > MAX_FOOT_RATE_RAD_S).then(|| {
            let evidence = format!(
                "they peak at {:.1} rad/s, and a foot turns at up to about 15 rad/s",
                peak.0
            );
            let kind = IngestErrorKind::GyroLooksLikeDeg {
                evidence,
                caller: self.caller,
            };
            IngestError::new(peak.1, kind)
        })
    }

    fn fail(&mut self, e: IngestError) -> Option<Result<ImuSample, IngestError>> {
        self.done = true;
        self.validator.clear();
        Some(Err(e.in_entry(&self.entries).for_caller(self.caller)))
    }
}

impl<R: BufRead> Iterator for SampleReader<R> {
    type Item = Result<ImuSample, IngestError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some((at, s)) = self.validator.pop() {
                self.report.stats.samples += 1;
                self.last = at;
                return Some(Ok(s));
            }
            if self.done {
                return None;
            }
            let next = match &mut self.decoder {
                Decoder::Text(d) => d.next_raw(&mut self.report),
                Decoder::Binary(d) => d.next_raw(&mut self.report),
                Decoder::Columns(d) => d.next_raw(&mut self.report),
                Decoder::Multi(d) => d.next_raw(&mut self.report),
                Decoder::Rows(d) => d.next_raw(),
            };
            match next {
                None => {
                    self.done = true;
                    if let Err(e) = self.validator.finish(&mut self.report) {
                        return self.fail(e);
                    }
                }
                Some(Err(e)) => return self.fail(e),
                Some(Ok(raw)) => {
                    let s =
                        SiScale::new(self.units, self.time_si).sample(raw.t, raw.accel, raw.gyro);
                    if let Err(e) = self.validator.push(raw.location, s, &mut self.report) {
                        return self.fail(e);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_and_blank_inputs_are_refused() {
        for input in [&b""[..], b"\n\r\n  \n"] {
            let e = SampleReader::new(input, &IngestOptions::default())
                .err()
                .unwrap();
            assert_eq!(e.to_string(), "input is empty");
        }
    }

    #[test]
    fn unknown_headers_are_quoted_with_the_accepted_layouts() {
        let e = SampleReader::new(&b"time,x,y\n1,2,3\n"[..], &IngestOptions::default())
            .err()
            .unwrap();
        let msg = e.to_string();
        assert!(
            msg.starts_with(
                "line 1: unrecognised header \"time,x,y\"; accepted layouts: canonical CSV"
            ),
            "{msg}"
        );
        assert!(msg.contains("MicroStrain 3DM-GX3-25 binary"), "{msg}");
    }

    #[test]
    fn binary_garbage_under_auto_says_so() {
        let e = SampleReader::new(&[0xC2u8, 0xFF, 0x00, 0x9F][..], &IngestOptions::default())
            .err()
            .unwrap();
        assert!(
            matches!(e.kind, IngestErrorKind::UnknownBinary { .. }),
            "{e}"
        );
    }

    /// A data row that is not UTF-8 ends the walk with an error naming its line, wherever the
    /// bad byte is in it (the one-pass row parser reads bytes, and leaves such a row to the
    /// checked path), and nothing after it is read.
    #[test]
    fn a_row_that_is_not_text_is_named_by_its_line() {
        for bad in [
            &b"0.010,0,0,9.8,0,0\xff,0"[..],
            b"0.010,0,0,9.8,0,0,0\xc3",
            b"\xa0",
        ] {
            let mut input = b"t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.005,0,0,9.8,0,0,0\n".to_vec();
            input.extend_from_slice(bad);
            input.extend_from_slice(b"\n0.015,0,0,9.8,0,0,0\n");
            let reader = SampleReader::new(&input[..], &IngestOptions::default()).unwrap();
            let got: Vec<_> = reader.collect();
            let (last, before) = got.split_last().unwrap();
            assert!(before.iter().all(Result::is_ok), "{bad:?}: {got:?}");
            let e = last.as_ref().unwrap_err();
            assert_eq!(e.to_string(), "line 4: not UTF-8 text", "{bad:?}");
        }
    }

    #[test]
    fn warnings_are_capped_but_counted() {
        let mut r = Report::default();
        for i in 0..150 {
            r.warn(Location::Line(i), "x".into());
        }
        assert_eq!(r.warnings.len(), MAX_STORED_WARNINGS);
        assert_eq!(r.stats.warnings_total, 150);
    }
}
