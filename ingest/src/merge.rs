//! One walk from two files: an accelerometer's and a gyro's (see [`super::parts`]), merged on
//! one time base as they are read.
//!
//! The faster stream (the smaller median period of its first rows) sets the times; the
//! other is interpolated linearly onto them. Each stream passes the checks one file does
//! (exact repeats dropped and counted, time that repeats with other values or goes back
//! refused, naming its file and line), and the merge keeps their gap rule: a sample of the
//! faster stream that falls in a gap of the slower one (a step over [`GAP_PERIODS`] of its
//! periods) is dropped rather than bridged by a straight line, so the merged walk has the
//! gap, which the checks then count and name as for one file. Samples before both streams
//! have begun, or after either has ended, have nothing to interpolate from and are dropped
//! with a warning. Memory is flat: each stream holds at most [`PRIME_ROWS`] rows.

use std::collections::VecDeque;
use std::io::BufRead;

use super::error::{IngestError, IngestErrorKind, Location, TimePair};
use super::parts::{PartLayout, Sensor};
use super::text::LineReader;
use super::validate::{GAP_PERIODS, WINDOW};
use super::{Raw, Report};

/// Rows of each stream read before the merge starts, to judge which is faster.
pub const PRIME_ROWS: usize = WINDOW;

/// One file of a multi-file export, not yet read: its name (as the zip or the command line
/// gives it, for messages) and its bytes.
pub struct Part {
    pub name: String,
    pub input: Box<dyn BufRead + Send>,
}

/// The lines of one file of an export.
pub(crate) type PartLines = LineReader<Box<dyn BufRead + Send>>;

#[derive(Debug, Clone, Copy)]
struct Row {
    line: u64,
    t: f64,
    v: [f64; 3],
}

/// One sensor's rows, checked as one file's are.
struct Stream {
    lines: PartLines,
    layout: PartLayout,
    /// Its index among the parts, for [`Location::Entry`].
    entry: u16,
    buf: VecDeque<Row>,
    last: Option<Row>,
    done: bool,
    period: f64,
    warned_duplicate: bool,
}

impl Stream {
    fn at(&self, line: u64) -> Location {
        Location::Entry {
            entry: self.entry,
            line,
        }
    }

    /// The next data row, checked against the last: `None` at the end.
    fn read(&mut self, report: &mut Report) -> Result<Option<Row>, IngestError> {
        let entry = self.entry;
        let at = |line| Location::Entry { entry, line };
        loop {
            let Some(next) = self.lines.next_line() else {
                self.done = true;
                return Ok(None);
            };
            let (line_no, line) = next.map_err(|e| IngestError::new(at(line_of(&e)), e.kind))?;
            if line.trim().is_empty() {
                continue;
            }
            let at = at(line_no);
            let Some((t, v)) = self
                .layout
                .parse(line)
                .map_err(|kind| IngestError::new(at, kind))?
            else {
                report.warn(at, "row skipped: a value is empty or NaN".to_string());
                continue;
            };
            let row = Row {
                line: line_no,
                t,
                v,
            };
            if let Some(prev) = self.last {
                if t == prev.t && v == prev.v {
                    report.stats.duplicates_dropped += 1;
                    if !self.warned_duplicate {
                        self.warned_duplicate = true;
                        let m = "dropped a row identical to the previous one (later repeats are \
                                 only counted)";
                        report.warn(at, m.to_string());
                    }
                    continue;
                }
                if t == prev.t {
                    let detail = ", with different values";
                    return Err(IngestError::new(
                        at,
                        IngestErrorKind::TimeRepeated { t, detail },
                    ));
                }
                if t < prev.t {
                    let pair = TimePair { t, prev: prev.t };
                    return Err(IngestError::new(at, IngestErrorKind::TimeBackwards(pair)));
                }
            }
            self.last = Some(row);
            return Ok(Some(row));
        }
    }

    /// Read until `n` rows are held or the file ends.
    fn fill(&mut self, n: usize, report: &mut Report) -> Result<(), IngestError> {
        while self.buf.len() < n && !self.done {
            match self.read(report)? {
                Some(r) => self.buf.push_back(r),
                None => break,
            }
        }
        Ok(())
    }
}

fn line_of(e: &IngestError) -> u64 {
    match e.location {
        Location::Line(n) => n,
        _ => 0,
    }
}

fn median_period(rows: &VecDeque<Row>) -> Option<f64> {
    let mut p: Vec<f64> = rows
        .iter()
        .zip(rows.iter().skip(1))
        .map(|(a, b)| b.t - a.t)
        .collect();
    if p.is_empty() {
        return None;
    }
    p.sort_by(f64::total_cmp);
    Some(p[p.len() / 2])
}

/// The merged walk of an accelerometer file and a gyro file.
pub(crate) struct MergeDecoder {
    /// `[accel, gyro]`.
    streams: [Stream; 2],
    /// Which of the two sets the times (the faster).
    base: usize,
    /// Samples of the faster stream dropped before the slower one began.
    dropped_before: u64,
    /// The start of the slower stream's gap last warned of.
    gap_warned: Option<f64>,
    ended: bool,
}

impl MergeDecoder {
    /// `accel` and `gyro`: each file's lines after its header, its layout and its index
    /// among the parts.
    pub fn open(
        accel: (PartLines, PartLayout, u16),
        gyro: (PartLines, PartLayout, u16),
        report: &mut Report,
    ) -> Result<Self, IngestError> {
        let stream = |(lines, layout, entry): (LineReader<_>, PartLayout, u16)| Stream {
            lines,
            layout,
            entry,
            buf: VecDeque::with_capacity(PRIME_ROWS),
            last: None,
            done: false,
            period: 0.0,
            warned_duplicate: false,
        };
        let mut streams = [stream(accel), stream(gyro)];
        for s in &mut streams {
            s.fill(PRIME_ROWS, report)?;
            s.period = match median_period(&s.buf) {
                Some(p) => p,
                None => {
                    let m = format!(
                        "{} rows: too few to merge with the other sensor's file",
                        s.buf.len()
                    );
                    return Err(IngestError::new(s.at(0), IngestErrorKind::BadHeader(m)));
                }
            };
        }
        debug_assert!(streams[0].layout.sensor == Sensor::Accel);
        let base = usize::from(streams[1].period < streams[0].period);
        Ok(Self {
            streams,
            base,
            dropped_before: 0,
            gap_warned: None,
            ended: false,
        })
    }

    pub fn next_raw(&mut self, report: &mut Report) -> Option<Result<Raw, IngestError>> {
        match self.step(report) {
            Ok(r) => r.map(Ok),
            Err(e) => {
                self.ended = true;
                Some(Err(e))
            }
        }
    }

    fn step(&mut self, report: &mut Report) -> Result<Option<Raw>, IngestError> {
        let (base, other) = (self.base, 1 - self.base);
        loop {
            if self.ended {
                return Ok(None);
            }
            self.streams[base].fill(1, report)?;
            let Some(row) = self.streams[base].buf.pop_front() else {
                self.ended = true;
                return Ok(None);
            };
            // Bring the slower stream's two rows around `row.t`.
            let o = &mut self.streams[other];
            o.fill(2, report)?;
            while o.buf.len() >= 2 && o.buf[1].t <= row.t {
                o.buf.pop_front();
                o.fill(2, report)?;
            }
            let Some(&a) = o.buf.front() else {
                return self.end(report, row);
            };
            if a.t > row.t {
                self.dropped_before += 1;
                continue;
            }
            let value = if a.t == row.t {
                a.v
            } else {
                let Some(&b) = o.buf.get(1) else {
                    return self.end(report, row);
                };
                if b.t - a.t > GAP_PERIODS * o.period {
                    if self.gap_warned != Some(a.t) {
                        self.gap_warned = Some(a.t);
                        let at = o.at(b.line);
                        report.warn(
                            at,
                            format!(
                                "gap of {:.4} s in this file: the other file's samples inside \
                                 it are dropped, not interpolated across",
                                nav::error::Num(b.t - a.t)
                            ),
                        );
                    }
                    continue;
                }
                let w = (row.t - a.t) / (b.t - a.t);
                std::array::from_fn(|i| a.v[i] + w * (b.v[i] - a.v[i]))
            };
            if self.dropped_before > 0 {
                let n = std::mem::take(&mut self.dropped_before);
                let at = self.streams[base].at(row.line);
                report.warn(
                    at,
                    format!("{n} earlier samples dropped: the other file had not begun"),
                );
            }
            let (accel, gyro) = if base == 0 {
                (row.v, value)
            } else {
                (value, row.v)
            };
            return Ok(Some(Raw {
                location: self.streams[base].at(row.line),
                t: row.t,
                accel,
                gyro,
            }));
        }
    }

    /// The slower stream has ended: so does the walk.
    fn end(&mut self, report: &mut Report, row: Row) -> Result<Option<Raw>, IngestError> {
        self.ended = true;
        // Both ending together (the faster one a sample later) is the usual end: no news.
        self.streams[self.base].fill(1, report)?;
        if self.streams[self.base].buf.is_empty() {
            return Ok(None);
        }
        let other = &self.streams[1 - self.base];
        let last = other.last.map_or(0, |r| r.line);
        let at = self.streams[self.base].at(row.line);
        report.warn(
            at,
            format!(
                "the walk ends here: the other file ends at its line {last}, and later samples \
                 have nothing to interpolate from"
            ),
        );
        Ok(None)
    }
}
