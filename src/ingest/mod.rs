//! Reading IMU recordings: streaming parsers for the file formats pednav accepts, and the
//! checks every sample stream passes before it reaches [`nav`].
//!
//! # Use
//!
//! ```no_run
//! use std::{fs::File, io::BufReader};
//! use pednav::ingest::{IngestOptions, SampleReader};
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
//!
//! `auto` peeks at the first bytes: a valid binary record means `microstrain`, anything else is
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

mod csv;
mod error;
mod microstrain;
mod openshoe;
mod options;
mod peek;
mod pyshoe;
mod reference;
mod sensorconnect;
mod text;
mod validate;
mod xio;

use std::io::BufRead;

use nav::ImuSample;
use serde::Serialize;

use peek::Peeked;

pub use csv::{CANONICAL_COLUMNS, write_canonical_csv_header, write_canonical_csv_row};
pub use error::{ACCEPTED_LAYOUTS, IngestError, IngestErrorKind, Location, TimePair, Warning};
pub use microstrain::TICKS_PER_SECOND as MICROSTRAIN_TICKS_PER_SECOND;
pub use options::{AccelUnit, Format, GyroUnit, IngestOptions, ParseNameError};
pub use reference::{ReferencePoint, read_reference};
pub use text::MAX_LINE_BYTES;
pub use validate::{
    GAP_PERIODS, MAX_ACCEL_G, MAX_GYRO_RAD_S, MAX_RATE_HZ, MIN_RATE_HZ, WINDOW as STARTUP_WINDOW,
};

/// Standard gravity, for converting g to m/s².
pub const G: f64 = 9.80665;

/// Bytes looked at under `--format microstrain` for a text header (SensorConnect's headers
/// run to a few kilobytes with several nodes).
const SNIFF_BYTES: usize = 16 * 1024;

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
#[derive(Debug, Default)]
pub(crate) struct Report {
    pub stats: IngestStats,
    pub warnings: Vec<Warning>,
}

impl Report {
    pub fn warn(&mut self, location: Location, message: String) {
        self.stats.warnings_total += 1;
        if self.warnings.len() < MAX_STORED_WARNINGS {
            self.warnings.push(Warning { location, message });
        }
    }
}

/// Field indices of the `wanted` column names (whitespace and letter case aside), in order.
pub(crate) fn find_columns(names: &[&str], wanted: &[&str; 7]) -> Option<[usize; 7]> {
    let mut indices = [0; 7];
    for (slot, want) in wanted.iter().enumerate() {
        indices[slot] = names
            .iter()
            .position(|n| n.trim().eq_ignore_ascii_case(want))?;
    }
    Some(indices)
}

enum Decoder<R> {
    // Boxed: the text layout is several times the binary decoder's size.
    Text(Box<text::TextDecoder<R>>),
    Binary(microstrain::BinaryDecoder<R>),
}

/// IMU samples from any supported input, in SI units, checked. See the [module docs](self).
pub struct SampleReader<R> {
    decoder: Decoder<Peeked<R>>,
    format: Format,
    units: (AccelUnit, GyroUnit),
    validator: validate::Validator,
    report: Report,
    done: bool,
    /// Where the last sample handed out was read.
    last: Location,
}

impl<R: BufRead> SampleReader<R> {
    /// Recognise (or check) the format and read the header. Fails on empty input, an unknown
    /// or mismatched header, or a read error.
    pub fn new(input: R, opts: &IngestOptions) -> Result<Self, IngestError> {
        // Enough bytes for the longest binary record decide whether the input starts with one;
        // under `--format microstrain`, enough to recognise a text header and say so.
        let peek = match opts.format {
            Format::MicroStrain => SNIFF_BYTES,
            _ => microstrain::LONGEST,
        };
        let peeked = Peeked::new(input, peek)
            .map_err(|e| IngestError::new(Location::Start, IngestErrorKind::Io(e)))?;
        if opts.format == Format::MicroStrain && !microstrain::starts_with_record(&peeked.head) {
            // Reading the head again (it is a copy) costs nothing if it is not text.
            if let Ok(d) = text::TextDecoder::open(&peeked.head[..], Format::Auto) {
                let found = d.layout().format;
                return Err(IngestError::new(
                    d.header_location(),
                    IngestErrorKind::WrongFormat {
                        requested: Format::MicroStrain,
                        found,
                        header: d.header_excerpt(),
                    },
                ));
            }
        }
        let binary = match opts.format {
            Format::MicroStrain => true,
            Format::Auto => microstrain::starts_with_record(&peeked.head),
            _ => false,
        };
        if peeked.head.is_empty() {
            return Err(IngestError::new(Location::Start, IngestErrorKind::Empty));
        }
        let (decoder, format, native) = if binary {
            let d = microstrain::BinaryDecoder::new(peeked);
            (
                Decoder::Binary(d),
                Format::MicroStrain,
                (AccelUnit::G, GyroUnit::Rad),
            )
        } else {
            let d = text::TextDecoder::open(peeked, opts.format).map_err(|e| {
                // Text that is not UTF-8 under `Auto` is most likely binary with a bad start.
                match e.kind {
                    IngestErrorKind::NotText if opts.format == Format::Auto => {
                        IngestError::new(Location::Start, IngestErrorKind::UnknownBinary)
                    }
                    _ => e,
                }
            })?;
            let layout = d.layout();
            let (format, native) = (layout.format, (layout.accel_unit, layout.gyro_unit));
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
            validator: validate::Validator::new(units),
            report: Report::default(),
            done: false,
            last: Location::Start,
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
        std::mem::take(&mut self.report.warnings)
    }

    fn fail(&mut self, e: IngestError) -> Option<Result<ImuSample, IngestError>> {
        self.done = true;
        self.validator.clear();
        Some(Err(e))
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
                Decoder::Text(d) => d.next_raw(),
                Decoder::Binary(d) => d.next_raw(&mut self.report),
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
                    let (ka, kg) = (self.units.0.to_si(), self.units.1.to_si());
                    let s =
                        ImuSample::new(raw.t, raw.accel.map(|a| a * ka), raw.gyro.map(|w| w * kg));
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
        assert!(matches!(e.kind, IngestErrorKind::UnknownBinary), "{e}");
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
