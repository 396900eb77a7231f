//! The declared layout (`--columns`, `--delimiter`, `--skip-rows`): any delimited text file,
//! read with the `csv` crate (quoting, any one-byte delimiter), its values found where the
//! mapping says. Rows may have more fields than the mapping uses (they are ignored), not
//! fewer. Names need a header row, the first after the skipped rows; with indexes only every
//! row after the skipped ones is data.

use std::io::{self, BufRead, Read};

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::mapping::{ColumnMap, ColumnRef, Delimiter, VALUE_KEYS};
use super::text::{LineReader, MAX_LINE_BYTES, parse_number};
use super::{IngestOptions, Raw, Report};

/// Passes bytes on, refusing a line longer than [`MAX_LINE_BYTES`] (the `csv` crate would
/// grow its record buffer without bound) and counting lines for messages.
pub(crate) struct LineCap<R> {
    inner: R,
    since_newline: usize,
    /// Lines ended so far, counting the skipped ones.
    lines: u64,
    tripped: bool,
}

impl<R: Read> Read for LineCap<R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(out)?;
        for &b in &out[..n] {
            if b == b'\n' {
                self.lines += 1;
                self.since_newline = 0;
            } else {
                self.since_newline += 1;
                if self.since_newline > MAX_LINE_BYTES {
                    self.tripped = true;
                    return Err(io::Error::other("line too long"));
                }
            }
        }
        Ok(n)
    }
}

pub(crate) struct ColumnsDecoder<R> {
    reader: csv::Reader<LineCap<R>>,
    record: csv::ByteRecord,
    /// 0-based field of each value, in the order of [`VALUE_KEYS`].
    fields: [usize; 7],
    /// How each value is named in messages: `ax (Acc_X)` or `ax (field 2)`.
    names: [String; 7],
    /// Fields a row needs.
    width: usize,
    skipped: u64,
    /// Space-delimited files align columns with runs of spaces: empty fields are not fields.
    collapse: bool,
    fields_buf: Vec<(usize, usize)>,
}

impl<R: BufRead> ColumnsDecoder<R> {
    pub fn open(input: R, map: &ColumnMap, opts: &IngestOptions) -> Result<Self, IngestError> {
        let skip_rows = opts.skip_rows;
        let input = skip_lines(input, skip_rows)?;
        let delimiter = opts.delimiter.unwrap_or(Delimiter(b','));
        let cap = LineCap {
            inner: input,
            since_newline: 0,
            lines: skip_rows,
            tripped: false,
        };
        let reader = csv::ReaderBuilder::new()
            .delimiter(delimiter.0)
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(cap);
        let mut d = Self {
            reader,
            record: csv::ByteRecord::new(),
            fields: [0; 7],
            names: Default::default(),
            width: 0,
            skipped: skip_rows,
            collapse: delimiter.0 == b' ',
            fields_buf: Vec::new(),
        };
        let header = if map.by_name() {
            let at = match d.read()? {
                Some(at) => at,
                None => return Err(IngestError::new(Location::Start, IngestErrorKind::Empty)),
            };
            let names: Vec<String> = d
                .split()
                .map(|f| String::from_utf8_lossy(f).into_owned())
                .collect();
            Some((at, names))
        } else {
            None
        };
        for (slot, column) in map.columns.iter().enumerate() {
            let key = VALUE_KEYS[slot];
            let (field, label) = match column {
                ColumnRef::Index(i) => (i - 1, format!("{key} (field {i})")),
                ColumnRef::Name(name) => {
                    // `by_name` read a header for any name: there is one.
                    let Some((at, names)) = &header else {
                        let m = "a column name needs a header row".to_string();
                        return Err(IngestError::new(
                            Location::Start,
                            IngestErrorKind::BadOption(m),
                        ));
                    };
                    let field = names
                        .iter()
                        .position(|n| n.trim().eq_ignore_ascii_case(name.trim()))
                        .ok_or_else(|| {
                            IngestError::new(
                                *at,
                                IngestErrorKind::BadHeader(format!(
                                    "{} {key}={name}: the header has no column {name:?}; \
                                     it has {:?}",
                                    opts.caller.name("columns"),
                                    excerpt(&names.join(","), 200)
                                )),
                            )
                        })?;
                    (field, format!("{key} ({name})"))
                }
            };
            d.fields[slot] = field;
            d.names[slot] = label;
        }
        d.width = d.fields.iter().max().map_or(0, |m| m + 1);
        Ok(d)
    }

    /// Read the next non-empty record; where it starts.
    fn read(&mut self) -> Result<Option<Location>, IngestError> {
        loop {
            let line = self.reader.position().line() + self.skipped;
            let more = self
                .reader
                .read_byte_record(&mut self.record)
                .map_err(|e| {
                    let at = Location::Line(self.reader.get_ref().lines + 1);
                    let kind = match e.kind() {
                        _ if self.reader.get_ref().tripped => IngestErrorKind::LineTooLong {
                            limit: MAX_LINE_BYTES,
                        },
                        csv::ErrorKind::Io(_) => match e.into_kind() {
                            csv::ErrorKind::Io(io) => IngestErrorKind::Io(io),
                            _ => IngestErrorKind::NotText,
                        },
                        _ => IngestErrorKind::BadHeader(format!("unreadable CSV: {e}")),
                    };
                    IngestError::new(at, kind)
                })?;
            if !more {
                return Ok(None);
            }
            let line = self
                .record
                .position()
                .map_or(line, |p| p.line() + self.skipped);
            self.fields_buf.clear();
            for i in 0..self.record.len() {
                if let Some(r) = self.record.range(i)
                    && !(self.collapse && r.is_empty())
                {
                    self.fields_buf.push((r.start, r.end));
                }
            }
            if self.fields_buf.iter().any(|(s, e)| e > s) {
                return Ok(Some(Location::Line(line)));
            }
        }
    }

    /// The fields of the record just read.
    fn split(&self) -> impl Iterator<Item = &[u8]> {
        let bytes = self.record.as_slice();
        self.fields_buf.iter().map(move |&(s, e)| &bytes[s..e])
    }

    pub fn next_raw(&mut self, _report: &mut Report) -> Option<Result<Raw, IngestError>> {
        let at = match self.read() {
            Ok(Some(at)) => at,
            Ok(None) => return None,
            Err(e) => return Some(Err(e)),
        };
        Some(self.values(at).map_err(|kind| IngestError::new(at, kind)))
    }

    fn values(&self, at: Location) -> Result<Raw, IngestErrorKind> {
        let found = self.fields_buf.len();
        let bytes = self.record.as_slice();
        let mut v = [0.0; 7];
        for ((value, &field), name) in v.iter_mut().zip(&self.fields).zip(&self.names) {
            let Some(&(s, e)) = self.fields_buf.get(field) else {
                return Err(IngestErrorKind::MissingColumn {
                    column: name.clone(),
                    found,
                    expected: self.width,
                });
            };
            let text = std::str::from_utf8(&bytes[s..e]).map_err(|_| IngestErrorKind::NotText)?;
            *value = parse_number(name, text)?;
        }
        Ok(Raw {
            location: at,
            t: v[0],
            accel: [v[1], v[2], v[3]],
            gyro: [v[4], v[5], v[6]],
        })
    }
}

/// Drop the first `n` lines (a preamble the caller declared with `--skip-rows`).
pub(crate) fn skip_lines<R: BufRead>(mut input: R, n: u64) -> Result<R, IngestError> {
    for _ in 0..n {
        let mut lines = LineReader::new(input);
        match lines.next_line() {
            // Only its length is checked: a preamble need not be UTF-8.
            Some(Ok(_)) => {}
            Some(Err(e)) if matches!(e.kind, IngestErrorKind::NotText) => {}
            Some(Err(e)) => return Err(e),
            None => return Ok(lines.into_inner()),
        }
        input = lines.into_inner();
    }
    Ok(input)
}

#[cfg(test)]
mod tests {
    use super::super::{IngestOptions, SampleReader};
    use super::*;

    fn opts(columns: &str) -> IngestOptions {
        IngestOptions {
            columns: Some(columns.parse().unwrap()),
            ..Default::default()
        }
    }

    fn read(input: &str, o: &IngestOptions) -> Result<Vec<nav::ImuSample>, String> {
        let r = SampleReader::new(input.as_bytes(), o).map_err(|e| e.to_string())?;
        r.collect::<Result<_, _>>().map_err(|e| e.to_string())
    }

    #[test]
    fn names_find_their_columns_in_any_order_with_extra_ones() {
        let o = opts("t=time,ax=AX,ay=ay,az=az,gx=gx,gy=gy,gz=gz");
        let input = "gz,gy,gx,\"time\",extra,ax,ay,az\n0.3,0.2,0.1,0,x,1,2,9.8\n";
        let s = read(input, &o).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].gyro.x, 0.1);
        assert_eq!(s[0].gyro.z, 0.3);
        assert_eq!(s[0].accel.z, 9.8);
    }

    #[test]
    fn indexes_skip_rows_delimiters_and_time_units() {
        let mut o = opts("t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7");
        o.skip_rows = 2;
        o.delimiter = Some(Delimiter(b';'));
        o.time_unit = Some(super::super::TimeUnit::Ms);
        let input = "# exported by x\nms;ax;ay;az;gx;gy;gz\n10;0;0;9.8;0;0;0\n20;0;0;9.8;0;0;0\n";
        let s = read(input, &o).unwrap();
        assert_eq!(s[1].t, 0.02);
        o.delimiter = Some(Delimiter(b' '));
        let input = "a\nb\n10   0 0  9.8 0 0 0\n20 0 0 9.8 0 0 0\n";
        assert_eq!(read(input, &o).unwrap().len(), 2);
    }

    #[test]
    fn errors_name_the_line_and_the_declared_column() {
        let o = opts("t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7");
        let e = read("0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0\n", &o).unwrap_err();
        assert_eq!(
            e,
            "line 2: missing column gz (field 7) (row has 6 of 7 fields)"
        );
        let e = read("Time,a,b,c,d,e,f\n", &o).unwrap_err();
        assert_eq!(e, "line 1: t (field 1): \"Time\" is not a number");
        let o = opts("t=Time,ax=a,ay=b,az=c,gx=d,gy=e,gz=g");
        let e = read("Time,a,b,c,d,e,f\n", &o).unwrap_err();
        assert!(
            e.starts_with("line 1: --columns gz=g: the header has no column \"g\""),
            "{e}"
        );
        let long = format!("{}\n", "1".repeat(MAX_LINE_BYTES + 10));
        let e = read(&long, &opts("t=1,ax=2,ay=3,az=4,gx=5,gy=6,gz=7")).unwrap_err();
        assert_eq!(
            e,
            format!("line 1: line is longer than {MAX_LINE_BYTES} bytes")
        );
    }
}
