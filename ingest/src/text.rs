//! The text engine shared by the CSV-like formats and the OpenShoe log: a bounded line reader,
//! a column layout found from the header, and a row parser that names the bad field. The lower
//! layer: the format modules build their layouts on it, and [`super::detect`] picks among
//! them; nothing here knows a format.

use std::io::{BufRead, ErrorKind};

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::{AccelUnit, Format, GyroUnit, Raw, TimeUnit};

/// Longest line accepted. Real rows are under 300 bytes (OpenShoe's 17 fields are the widest);
/// a longer "line" is a binary file or a missing line end, and must not grow a buffer forever.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Reads lines of at most [`MAX_LINE_BYTES`], without the `\n` or `\r\n`, counting them from 1.
///
/// A line that lies whole in the input's buffer (all but about one in sixty of a CSV's) is
/// handed out where it lies, and consumed when the next is asked for; only a line split
/// across two fills of the buffer is copied.
pub(crate) struct LineReader<R> {
    inner: R,
    buf: Vec<u8>,
    /// Bytes of `inner`'s buffer the line last handed out took, not yet consumed.
    pending: usize,
    line_no: u64,
    /// After an error there are no more lines (the error did not consume its cause).
    failed: bool,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(inner: R) -> Self {
        Self {
            inner,
            buf: Vec::new(),
            pending: 0,
            line_no: 0,
            failed: false,
        }
    }

    /// The input, positioned after the last line read.
    pub fn into_inner(mut self) -> R {
        self.inner.consume(std::mem::take(&mut self.pending));
        self.inner
    }

    /// The next line, or `None` at the end of the input (or after an error).
    pub fn next_line(&mut self) -> Option<Result<(u64, &str), IngestError>> {
        self.line(|bytes| std::str::from_utf8(bytes).ok())
    }

    /// [`LineReader::next_line`] without the check that the line is UTF-8: for a caller that
    /// reads its bytes as ASCII and makes that check itself on any other line (a data row's
    /// numbers, see [`TextDecoder::next_raw`]). The check was 4 % of the reading thread.
    pub fn next_bytes(&mut self) -> Option<Result<(u64, &[u8]), IngestError>> {
        self.line(Some)
    }

    /// Mark the input failed: a caller found a line not to be text (no more lines after it).
    pub fn fail(&mut self) {
        self.failed = true;
    }

    /// The next line, as `text` takes it; `None` from `text` is a line that is not text.
    fn line<'a, T: 'a>(
        &'a mut self,
        text: impl FnOnce(&'a [u8]) -> Option<T>,
    ) -> Option<Result<(u64, T), IngestError>> {
        if self.failed {
            return None;
        }
        self.inner.consume(std::mem::take(&mut self.pending));
        let line_no = match self.read_line() {
            Ok(Some(n)) => n,
            Ok(None) => return None,
            Err(e) => {
                self.failed = true;
                return Some(Err(e));
            }
        };
        let line = if self.pending > 0 {
            // In place; `fill_buf` on a buffer not yet consumed returns it as it is.
            let at = Location::Line(line_no);
            match self.inner.fill_buf() {
                Ok(bytes) if bytes.len() >= self.pending => &bytes[..self.pending - 1],
                Ok(_) => {
                    self.failed = true;
                    let e = std::io::Error::other("the input's buffer changed between two reads");
                    return Some(Err(IngestError::new(at, IngestErrorKind::Io(e))));
                }
                Err(e) => {
                    self.failed = true;
                    return Some(Err(IngestError::new(at, IngestErrorKind::Io(e))));
                }
            }
        } else {
            &self.buf[..]
        };
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        match text(line) {
            Some(line) => Some(Ok((line_no, line))),
            None => {
                self.failed = true;
                let at = Location::Line(line_no);
                Some(Err(IngestError::new(at, IngestErrorKind::NotText)))
            }
        }
    }

    /// Find the next line: whole in the input's buffer (`pending` is then its length with
    /// its `\n`), or else copied into `buf` without its `\n`. Its number, or `None` at the
    /// end.
    fn read_line(&mut self) -> Result<Option<u64>, IngestError> {
        self.buf.clear();
        let at = Location::Line(self.line_no + 1);
        loop {
            let available = match self.inner.fill_buf() {
                Ok(bytes) => bytes,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(IngestError::new(at, IngestErrorKind::Io(e))),
            };
            if available.is_empty() {
                if self.buf.is_empty() {
                    return Ok(None);
                }
                break; // last line without a line end
            }
            let (take, found_end) = match memchr::memchr(b'\n', available) {
                Some(i) => (i, true),
                None => (available.len(), false),
            };
            if self.buf.len() + take > MAX_LINE_BYTES {
                let limit = MAX_LINE_BYTES;
                return Err(IngestError::new(at, IngestErrorKind::LineTooLong { limit }));
            }
            if found_end && self.buf.is_empty() {
                self.pending = take + 1;
                break;
            }
            self.buf.extend_from_slice(&available[..take]);
            self.inner.consume(take + usize::from(found_end));
            if found_end {
                break;
            }
        }
        self.line_no += 1;
        Ok(Some(self.line_no))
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

/// How a row splits into fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Split {
    Comma,
    /// Another one-character delimiter (tab, semicolon), fields trimmed as for commas.
    Char(char),
    Whitespace,
}

impl Split {
    /// The delimiter a header line uses: a tab, else a semicolon, else a comma, else runs of
    /// spaces (Xsens MT Manager offers all four).
    pub fn of_header(line: &str) -> Split {
        if line.contains('\t') {
            Split::Char('\t')
        } else if line.contains(';') {
            Split::Char(';')
        } else if line.contains(',') {
            Split::Comma
        } else {
            Split::Whitespace
        }
    }

    /// The header's names, split as the rows are (surrounding quotes dropped).
    pub fn names(self, line: &str) -> Vec<&str> {
        Fields::new(self, line)
            .map(|n| n.trim_matches('"'))
            .collect()
    }
}

/// Which field of a row holds which value, as the header says.
#[derive(Debug, Clone)]
pub(crate) struct TextLayout {
    pub format: Format,
    pub split: Split,
    /// Fields every row must have (the header's count).
    pub columns: usize,
    /// For each field, the value it holds: 0 = t, 1..4 = accel x y z, 4..7 = gyro x y z.
    pub slots: Vec<Option<usize>>,
    /// Column names of the seven values, as the header spells them, for messages.
    pub names: [String; 7],
    pub accel_unit: AccelUnit,
    pub gyro_unit: GyroUnit,
    /// The time column's unit (seconds but for PX4's µs and Movella's µs).
    pub time_unit: TimeUnit,
    /// A counter time that wraps: the span (in the time column's raw counts) it wraps after.
    pub time_wraps: Option<f64>,
    /// Factor from the time column's raw counts to [`TextLayout::time_unit`] (1 but for
    /// counters: Xsens's 10 kHz `SampleTimeFine`, a packet counter at a stated rate).
    pub time_scale: f64,
    /// Rows whose used values are empty or `NaN` are skipped with a warning rather than
    /// refused (Xsens exports leave them so for packets without that data).
    pub skip_missing: bool,
    /// A second time source, used when the first data row's time field is empty or `NaN`
    /// (Xsens `SampleTimeFine` left empty): its field, scale and wrap span.
    pub fallback_time: Option<FallbackTime>,
    /// A field that must hold a fixed tag (OpenShoe's record type `0xcb`).
    pub tag: Option<(usize, &'static str)>,
    /// Empty, or for each field the value whose validity flag it holds (SensorConnect's
    /// `…:valid` columns): such a field must read `1`.
    pub flags: Vec<Option<usize>>,
}

impl TextLayout {
    /// A layout from the header's column names: `find(value)` gives the field index of each of
    /// the seven values (t, ax, ay, az, gx, gy, gz).
    pub fn from_indices(
        format: Format,
        split: Split,
        header_names: &[&str],
        indices: [usize; 7],
        units: (AccelUnit, GyroUnit),
    ) -> Self {
        let mut slots = vec![None; header_names.len()];
        for (value, &field) in indices.iter().enumerate() {
            slots[field] = Some(value);
        }
        Self {
            format,
            split,
            columns: header_names.len(),
            slots,
            names: indices.map(|i| header_names[i].to_string()),
            accel_unit: units.0,
            gyro_unit: units.1,
            time_unit: TimeUnit::S,
            time_wraps: None,
            time_scale: 1.0,
            skip_missing: false,
            fallback_time: None,
            tag: None,
            flags: Vec::new(),
        }
    }
}

/// The time source a layout falls back to (see [`TextLayout::fallback_time`]).
#[derive(Debug, Clone)]
pub(crate) struct FallbackTime {
    pub field: usize,
    pub name: String,
    pub scale: f64,
    pub wraps: Option<f64>,
    /// Why it cannot be used, if it cannot (no stated rate): the error for a row without time.
    pub unusable: Option<String>,
}

/// Fields of a line, split as the layout says.
pub(crate) enum Fields<'a> {
    /// At a one-byte (ASCII) delimiter: the rest of the line, `None` after the last field.
    Byte(Option<&'a str>, u8),
    Char(std::str::Split<'a, char>),
    Whitespace(std::str::SplitWhitespace<'a>),
}

impl<'a> Fields<'a> {
    pub fn new(split: Split, line: &'a str) -> Self {
        match split {
            Split::Comma => Fields::Byte(Some(line), b','),
            Split::Char(c) if c.is_ascii() => Fields::Byte(Some(line), c as u8),
            Split::Char(c) => Fields::Char(line.split(c)),
            Split::Whitespace => Fields::Whitespace(line.split_whitespace()),
        }
    }
}

impl<'a> Iterator for Fields<'a> {
    type Item = &'a str;
    fn next(&mut self) -> Option<&'a str> {
        match self {
            Fields::Byte(rest, delimiter) => {
                let line = (*rest)?;
                // An ASCII byte never falls inside a UTF-8 character: both slices are text.
                Some(trim(match memchr::memchr(*delimiter, line.as_bytes()) {
                    Some(i) => {
                        *rest = Some(&line[i + 1..]);
                        &line[..i]
                    }
                    None => {
                        *rest = None;
                        line
                    }
                }))
            }
            Fields::Char(it) => it.next().map(trim),
            Fields::Whitespace(it) => it.next(),
        }
    }
}

/// `str::trim`, which a field that starts and ends with a visible ASCII character (nearly
/// every one) is spared: every character `trim` removes is ASCII at or below the space, or
/// not ASCII.
fn trim(field: &str) -> &str {
    let visible = |b: Option<&u8>| b.is_some_and(|&b| b > b' ' && b.is_ascii());
    let bytes = field.as_bytes();
    if visible(bytes.first()) && visible(bytes.last()) {
        field
    } else {
        field.trim()
    }
}

/// Parse one field as a finite number, naming the column if it is not.
pub(crate) fn parse_number(column: &str, text: &str) -> Result<f64, IngestErrorKind> {
    let text = trim(text);
    if text.is_empty() {
        return Err(IngestErrorKind::EmptyField {
            column: column.to_string(),
        });
    }
    match parse_f64(text) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(IngestErrorKind::NotFinite {
            column: column.to_string(),
            text: excerpt(text, 40),
        }),
        Err(_) => Err(IngestErrorKind::NotANumber {
            column: column.to_string(),
            text: excerpt(text, 40),
        }),
    }
}

/// `str::parse::<f64>`, by `fast-float2` first: both give the correctly rounded value, and
/// a text the crate refuses goes to the standard library, whose verdict stands.
fn parse_f64(text: &str) -> Result<f64, std::num::ParseFloatError> {
    fast_float2::parse::<f64, _>(text).or_else(|_| text.parse::<f64>())
}

/// Parse a data row into `[t, ax, ay, az, gx, gy, gz]` in the file's own units.
///
/// A plain row (see [`parse_plain_row`]) is read in one pass over its bytes; any other in one
/// pass over the fields (splitting a line costs about as much as parsing its numbers):
/// the first bad field's error is held until the count is known, because a wrong field count
/// is the error to report before any field's.
pub(crate) fn parse_row(layout: &TextLayout, line: &str) -> Result<[f64; 7], IngestErrorKind> {
    match parse_plain_row(layout, line.as_bytes()) {
        Some(values) => Ok(values),
        None => parse_fields(layout, line),
    }
}

/// [`parse_row`] for any row: field by field, each trimmed, checked and parsed.
fn parse_fields(layout: &TextLayout, line: &str) -> Result<[f64; 7], IngestErrorKind> {
    let mut values = [0.0; 7];
    let mut found = 0;
    let mut first_error = None;
    for (i, field) in Fields::new(layout.split, line).enumerate() {
        found = i + 1;
        if first_error.is_none()
            && i < layout.columns
            && let Err(e) = parse_field(layout, i, field, &mut values)
        {
            first_error = Some(e);
        }
    }
    if found < layout.columns {
        // Name the first of the seven values that is missing, if one is.
        let missing = (found..layout.columns).find_map(|i| layout.slots[i]);
        return Err(match missing {
            Some(value) => IngestErrorKind::MissingColumn {
                column: layout.names[value].clone(),
                found,
                expected: layout.columns,
            },
            None => IngestErrorKind::FieldCount {
                found,
                expected: layout.columns,
            },
        });
    }
    if found > layout.columns {
        return Err(IngestErrorKind::FieldCount {
            found,
            expected: layout.columns,
        });
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(values),
    }
}

/// [`parse_row`] for the row nearly every file is made of: one ASCII delimiter, the header's
/// count of fields, and each of the seven values a bare number (no space around it, finite)
/// that ends at its delimiter. It reads each number where it starts and steps over the
/// delimiter it ends at, rather than finding the field's end first and then reading it:
/// that search cost as much as the numbers (a third of the reading thread in callgrind).
/// Any other row gives `None`, and [`parse_row`]'s general path reads it (and names what is
/// wrong), so both give the same values for every row this takes (a property test holds
/// them to that). A row it takes is UTF-8 (its numbers and delimiters ASCII, any field it
/// does not read checked), so its caller need not check the line first.
fn parse_plain_row(layout: &TextLayout, line: &[u8]) -> Option<[f64; 7]> {
    let delimiter = match layout.split {
        Split::Comma => b',',
        Split::Char(c) if c.is_ascii() => c as u8,
        _ => return None,
    };
    if layout.tag.is_some() || !layout.flags.is_empty() || layout.slots.len() != layout.columns {
        return None;
    }
    let mut values = [0.0; 7];
    let mut rest = line;
    for (i, slot) in layout.slots.iter().enumerate() {
        let end = match *slot {
            // The same parser as the general path's first, over the same bytes: a number's
            // text ends at the first byte that cannot continue it.
            Some(value) => {
                let (v, n) = fast_float2::parse_partial::<f64, _>(rest).ok()?;
                if !v.is_finite() {
                    return None;
                }
                values[value] = v;
                n
            }
            // A field not read must still be text (the caller checks no more than this).
            None => {
                let end = memchr::memchr(delimiter, rest).unwrap_or(rest.len());
                std::str::from_utf8(&rest[..end]).ok()?;
                end
            }
        };
        let after = &rest[end..];
        if i + 1 == layout.slots.len() {
            // The last field ends the line; a delimiter here is one field too many.
            return after.is_empty().then_some(values);
        }
        match after.split_first() {
            Some((&b, next)) if b == delimiter => rest = next,
            _ => return None,
        }
    }
    // No fields at all (a layout is never so).
    None
}

/// Check field `i` of a row (its record tag, its validity flag) and parse it into `values` if
/// it holds one of the seven.
fn parse_field(
    layout: &TextLayout,
    i: usize,
    field: &str,
    values: &mut [f64; 7],
) -> Result<(), IngestErrorKind> {
    if let Some((tag_field, tag)) = layout.tag
        && tag_field == i
        && !field.eq_ignore_ascii_case(tag)
    {
        return Err(IngestErrorKind::UnexpectedRecord {
            text: excerpt(field, 20),
            expected: tag,
        });
    }
    if let Some(value) = layout.slots[i] {
        values[value] = parse_number(&layout.names[value], field)?;
    }
    if let Some(&Some(value)) = layout.flags.get(i)
        && field != "1"
    {
        return Err(IngestErrorKind::FlaggedInvalid {
            column: layout.names[value].clone(),
            text: excerpt(field, 20),
        });
    }
    Ok(())
}

/// Rows of a text file whose header has been read.
pub(crate) struct TextDecoder<R> {
    lines: LineReader<R>,
    layout: TextLayout,
    /// Where the header line is, and its text cut for quoting.
    header_at: Location,
    header: String,
    /// For a time that wraps: the last raw time, and the wraps added so far.
    wrap: (Option<f64>, f64),
}

impl<R: BufRead> TextDecoder<R> {
    /// Rows of `lines` after the header, which `layout` describes; `header_at` is where the
    /// header is, and `header` its text cut for quoting.
    pub fn new(
        lines: LineReader<R>,
        layout: TextLayout,
        header_at: Location,
        header: String,
    ) -> Self {
        Self {
            lines,
            layout,
            header_at,
            header,
            wrap: (None, 0.0),
        }
    }

    pub fn layout(&self) -> &TextLayout {
        &self.layout
    }

    pub fn header_location(&self) -> Location {
        self.header_at
    }

    /// The header line, cut to a readable length.
    pub fn header_excerpt(&self) -> String {
        self.header.clone()
    }

    /// A counter time that went back by more than half its span has wrapped once more. Time
    /// going back by less is left alone, for the checks to refuse.
    fn unwrap_time(&mut self, t: f64) -> f64 {
        let Some(span) = self.layout.time_wraps else {
            return t;
        };
        if let Some(last) = self.wrap.0
            && t < last - span / 2.0
        {
            self.wrap.1 += span;
        }
        self.wrap.0 = Some(t);
        t + self.wrap.1
    }

    /// Switch `layout` to its fallback time source; why that source cannot be used, if it
    /// cannot.
    fn fall_back(layout: &mut TextLayout) -> Option<String> {
        let fb = layout.fallback_time.take()?;
        for slot in layout.slots.iter_mut() {
            if *slot == Some(0) {
                *slot = None;
            }
        }
        layout.slots[fb.field] = Some(0);
        layout.names[0] = fb.name;
        layout.time_scale = fb.scale;
        layout.time_wraps = fb.wraps;
        fb.unusable
    }

    /// The next data row, in the file's own units.
    pub fn next_raw(&mut self, report: &mut super::Report) -> Option<Result<Raw, IngestError>> {
        loop {
            let (line_no, bytes) = match self.lines.next_bytes()? {
                Ok(next) => next,
                Err(e) => return Some(Err(e)),
            };
            let location = Location::Line(line_no);
            // A plain row is text (see `parse_plain_row`), so only any other line is checked,
            // as `next_line` checks every line.
            let (line, mut parsed) = match parse_plain_row(&self.layout, bytes) {
                Some(values) => (None, Ok(values)),
                None => {
                    let Ok(line) = std::str::from_utf8(bytes) else {
                        self.lines.fail();
                        let kind = IngestErrorKind::NotText;
                        return Some(Err(IngestError::new(location, kind)));
                    };
                    if line.trim().is_empty() {
                        continue; // blank lines (trailing ones, mostly) carry nothing
                    }
                    (Some(line), parse_fields(&self.layout, line))
                }
            };
            // The first row decides the time source: an empty or NaN time there means the
            // export did not fill it, and the fallback (a counter at the stated rate) is read.
            if self.layout.fallback_time.is_some() {
                let time_missing = match &parsed {
                    Err(
                        IngestErrorKind::EmptyField { column }
                        | IngestErrorKind::NotFinite { column, .. },
                    ) => *column == self.layout.names[0],
                    _ => false,
                };
                if let Some(line) = line
                    && time_missing
                {
                    // A row with no other values either is a packet without data (skipped
                    // below), not a sign that the export has no time.
                    let mut other = self.layout.clone();
                    let unusable = Self::fall_back(&mut other);
                    let reparsed = parse_row(&other, line);
                    if reparsed.is_ok() {
                        if let Some(m) = unusable {
                            let kind = IngestErrorKind::BadHeader(m);
                            return Some(Err(IngestError::new(location, kind)));
                        }
                        self.layout = other;
                        parsed = reparsed;
                    }
                } else {
                    self.layout.fallback_time = None;
                }
            }
            return Some(match parsed {
                Ok(v) => Ok(Raw {
                    location,
                    t: self.unwrap_time(v[0]) * self.layout.time_scale,
                    accel: [v[1], v[2], v[3]],
                    gyro: [v[4], v[5], v[6]],
                }),
                Err(
                    IngestErrorKind::EmptyField { column }
                    | IngestErrorKind::NotFinite { column, .. },
                ) if self.layout.skip_missing => {
                    report.warn(location, format!("row skipped: {column} is empty or NaN"));
                    continue;
                }
                Err(kind) => Err(IngestError::new(location, kind)),
            });
        }
    }
}

pub(crate) fn next_nonblank<R: BufRead>(
    lines: &mut LineReader<R>,
) -> Result<Option<(u64, String)>, IngestError> {
    while let Some(next) = lines.next_line() {
        let (n, line) = next?;
        if !line.trim().is_empty() {
            return Ok(Some((n, line.to_string())));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines_of(input: &[u8]) -> Vec<Result<(u64, String), String>> {
        let mut r = LineReader::new(input);
        let mut out = Vec::new();
        while let Some(next) = r.next_line() {
            out.push(
                next.map(|(n, l)| (n, l.to_string()))
                    .map_err(|e| e.to_string()),
            );
        }
        out
    }

    #[test]
    fn lines_strip_lf_and_crlf_and_keep_a_last_line_without_end() {
        let got = lines_of(b"a\r\nb\n\nc");
        let want: Vec<Result<(u64, String), String>> = vec![
            Ok((1, "a".into())),
            Ok((2, "b".into())),
            Ok((3, "".into())),
            Ok((4, "c".into())),
        ];
        assert_eq!(got, want);
    }

    /// Lines handed out in place and lines copied across two fills of a small buffer (a
    /// `\r\n` split between them too) read the same, and the input is left after the last
    /// line read.
    #[test]
    fn lines_read_the_same_whatever_the_buffer_splits() {
        let input = b"t,ax\r\n0.005,1.5\r\n\n0.010,-2\r\nlast \xc3\xa9";
        let whole = lines_of(input);
        assert_eq!(whole.len(), 5);
        assert_eq!(whole[4], Ok((5, "last \u{e9}".into())));
        for capacity in 1..=input.len() + 1 {
            let mut r = LineReader::new(std::io::BufReader::with_capacity(capacity, &input[..]));
            let mut got = Vec::new();
            for _ in 0..2 {
                let (n, l) = r.next_line().expect("a line").expect("text");
                got.push(Ok((n, l.to_string())));
            }
            let mut rest = String::new();
            std::io::Read::read_to_string(&mut r.into_inner(), &mut rest).unwrap();
            assert_eq!(got[..], whole[..2], "buffer of {capacity}");
            assert_eq!(rest, "\n0.010,-2\r\nlast \u{e9}", "buffer of {capacity}");
            let mut r = LineReader::new(std::io::BufReader::with_capacity(capacity, &input[..]));
            let mut all = Vec::new();
            while let Some(next) = r.next_line() {
                all.push(
                    next.map(|(n, l)| (n, l.to_string()))
                        .map_err(|e| e.to_string()),
                );
            }
            assert_eq!(all, whole, "buffer of {capacity}");
        }
    }

    /// Fields split at an ASCII delimiter or another character are trimmed as `str::trim`
    /// trims them (Unicode spaces too).
    #[test]
    fn fields_are_split_and_trimmed() {
        let fields = |split, line| Fields::new(split, line).collect::<Vec<_>>();
        assert_eq!(
            fields(Split::Comma, " a ,b,\u{a0}c\u{2003},,\td\x0b"),
            ["a", "b", "c", "", "d"]
        );
        assert_eq!(fields(Split::Char(';'), "1;2 ; 3"), ["1", "2", "3"]);
        assert_eq!(
            fields(Split::Char('\u{a6}'), "1\u{a6} 2\u{a6}"),
            ["1", "2", ""]
        );
        assert_eq!(fields(Split::Comma, ""), [""]);
        assert_eq!(fields(Split::Comma, "\u{e9},x"), ["\u{e9}", "x"]);
    }

    proptest::proptest! {
        /// The faster parse takes exactly the texts `str::parse::<f64>` takes, to the same
        /// bits: decimals, exponents, signs, `inf`/`nan` spellings and near misses of each.
        #[test]
        fn numbers_parse_as_the_standard_library_parses_them(
            text in "[+-]?([0-9]{0,20}(\\.[0-9]{0,20})?([eE][+-]?[0-9]{0,4})?|(?i:inf|infinity|nan|in|nana|infinit))[ ,x]?",
        ) {
            let want = text.parse::<f64>().map(f64::to_bits).ok();
            proptest::prop_assert_eq!(parse_f64(&text).map(f64::to_bits).ok(), want);
            proptest::prop_assert_eq!(
                fast_float2::parse::<f64, _>(&text).map(f64::to_bits).ok(),
                want,
                "the crate alone"
            );
        }
    }

    /// A layout of `names.len()` fields split at `split`, the seven values in the fields
    /// `indices` gives.
    fn layout_of(split: Split, names: &[&str], indices: [usize; 7]) -> TextLayout {
        let units = (AccelUnit::Mps2, GyroUnit::Rad);
        TextLayout::from_indices(Format::Csv, split, names, indices, units)
    }

    /// The canonical file's rows, and rows with fields beside the seven, take the one-pass
    /// path (were it never taken, the property below would hold of nothing).
    #[test]
    fn plain_rows_are_read_in_one_pass() {
        let canonical = layout_of(
            Split::Comma,
            &["t", "ax", "ay", "az", "gx", "gy", "gz"],
            [0, 1, 2, 3, 4, 5, 6],
        );
        let row = "0.005,-0.017154541163535687,-0.12,-9.8e0,1E-3,0,-4";
        let want = [0.005, -0.017154541163535687, -0.12, -9.8, 1e-3, 0.0, -4.0];
        assert_eq!(parse_plain_row(&canonical, row.as_bytes()), Some(want));
        let wider = layout_of(
            Split::Char(';'),
            &["n", "gz", "gy", "gx", "note", "az", "ay", "ax", "t"],
            [8, 7, 6, 5, 3, 2, 1],
        );
        let row = "17;-4;0;1E-3;walk, fast;-9.8e0;-0.12;-0.017154541163535687;0.005";
        assert_eq!(parse_plain_row(&wider, row.as_bytes()), Some(want));
        // A field it does not read is still checked for text (its caller does not check).
        let row = b"17;-4;0;1E-3;walk\xff;-9.8e0;-0.12;-0.017154541163535687;0.005";
        assert_eq!(parse_plain_row(&wider, row), None);
        // What it leaves to the general path, which names the fault.
        for row in [
            "0.005,1,2,3,4,5",
            "0.005,1,2,3,4,5,6,7",
            "0.005, 1,2,3,4,5,6",
            "0.005,1 ,2,3,4,5,6",
            "0.005,1,2,3,4,5,",
            "0.005,1,2,3,4,5,nan",
            "0.005,1,2,3,4,5,1e999",
            "0.005,1,2,3,4,5,6x",
            "0.005,1,2,3,4,5,1e",
        ] {
            assert_eq!(parse_plain_row(&canonical, row.as_bytes()), None, "{row}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(2048))]
        /// Every row the one-pass path reads, the field-by-field path reads to the same bits;
        /// the rows are made of numbers in every spelling, near misses, spaces and junk.
        #[test]
        fn a_plain_row_reads_as_the_general_path_reads_it(
            // Nineteen in twenty fields a number as files spell them, so that most rows take
            // the one-pass path; the rest near misses, with spaces and junk around them.
            fields in proptest::collection::vec(
                proptest::prop_oneof![
                    19 => "[+-]?[0-9]{1,20}(\\.[0-9]{0,20})?([eE][+-]?[0-9]{1,3})?",
                    1 => "[ ]?([+-]?[0-9]{0,20}(\\.[0-9]{0,20})?([eE][+-]?[0-9]{0,4})?|(?i:inf|nan))[ x;eE.+-]?",
                    // A decimal comma, two numbers in one field.
                    1 => "[0-9]{1,3}[ x,;][0-9]{1,3}",
                ],
                7..10,
            ),
            order in proptest::strategy::Strategy::prop_shuffle(
                proptest::strategy::Just((0..9).collect::<Vec<usize>>()),
            ),
            semicolon in proptest::prelude::any::<bool>(),
            // One row in five has a field fewer than the header.
            short in proptest::prop_oneof![4 => proptest::strategy::Just(None), 1 => proptest::strategy::Strategy::prop_map(0..10usize, Some)],
        ) {
            let n = fields.len();
            // Seven distinct fields of the n for the seven values, in an order of their own.
            let indices: Vec<usize> = order.into_iter().filter(|&i| i < n).take(7).collect();
            let indices: [usize; 7] = indices.try_into().unwrap();
            let names: Vec<String> = (0..n).map(|i| format!("c{i}")).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            let (split, sep) = if semicolon { (Split::Char(';'), ";") } else { (Split::Comma, ",") };
            let layout = layout_of(split, &names, indices);
            let mut fields = fields;
            if let Some(k) = short {
                fields.remove(k % n);
            }
            let line = fields.join(sep);
            if let Some(got) = parse_plain_row(&layout, line.as_bytes()) {
                let want = parse_fields(&layout, &line);
                proptest::prop_assert!(want.is_ok(), "{line}: {want:?}");
                proptest::prop_assert_eq!(
                    got.map(f64::to_bits),
                    want.unwrap().map(f64::to_bits),
                    "{}", line
                );
            }
        }
    }

    #[test]
    fn an_overlong_line_is_an_error_not_a_growing_buffer() {
        let mut input = b"t\n".to_vec();
        input.extend(std::iter::repeat_n(b'x', MAX_LINE_BYTES + 1));
        let got = lines_of(&input);
        assert_eq!(got[0], Ok((1, "t".into())));
        assert_eq!(
            got[1],
            Err(format!(
                "line 2: line is longer than {MAX_LINE_BYTES} bytes"
            ))
        );
        assert_eq!(got.len(), 2, "no lines after an error");
    }

    #[test]
    fn invalid_utf8_is_named() {
        let got = lines_of(b"ok\n\xff\xfe\n");
        assert_eq!(got[1], Err("line 2: not UTF-8 text".into()));
    }
}
