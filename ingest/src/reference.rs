//! Reference tracks: the true path of a walk, to score an estimate against. CSV with header
//! `t,north,east[,down]` (seconds and metres in the local NED frame; `down` is 0 when absent),
//! times strictly increasing.

use std::io::BufRead;

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{Fields, LineReader, Split, parse_number};

/// One point of a reference track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferencePoint {
    /// Time in seconds, on the same clock as the IMU samples.
    pub t: f64,
    /// Position in metres, local North-East-Down.
    pub north: f64,
    pub east: f64,
    pub down: f64,
}

const COLUMNS: [&str; 4] = ["t", "north", "east", "down"];

/// Read a whole reference track. The header is required; rows must have as many fields as it.
pub fn read_reference<R: BufRead>(input: R) -> Result<Vec<ReferencePoint>, IngestError> {
    let mut lines = LineReader::new(input);
    let mut columns = None;
    let mut points: Vec<ReferencePoint> = Vec::new();
    while let Some(next) = lines.next_line() {
        let (line_no, line) = next?;
        let at = Location::Line(line_no);
        let line = line.strip_prefix('\u{feff}').unwrap_or(line);
        if line.trim().is_empty() {
            continue;
        }
        let Some(n) = columns else {
            columns = Some(header_columns(line).map_err(|kind| IngestError::new(at, kind))?);
            continue;
        };
        let found = Fields::new(Split::Comma, line).count();
        if found != n {
            let kind = if found < n {
                IngestErrorKind::MissingColumn {
                    column: COLUMNS[found].to_string(),
                    found,
                    expected: n,
                }
            } else {
                IngestErrorKind::FieldCount { found, expected: n }
            };
            return Err(IngestError::new(at, kind));
        }
        let mut v = [0.0; 4];
        for (i, field) in Fields::new(Split::Comma, line).enumerate() {
            v[i] = parse_number(COLUMNS[i], field).map_err(|kind| IngestError::new(at, kind))?;
        }
        let p = ReferencePoint {
            t: v[0],
            north: v[1],
            east: v[2],
            down: v[3],
        };
        if let Some(prev) = points.last() {
            if p.t == prev.t {
                return Err(IngestError::new(
                    at,
                    IngestErrorKind::TimeRepeated { t: p.t, detail: "" },
                ));
            }
            if p.t < prev.t {
                let times = super::TimePair {
                    t: p.t,
                    prev: prev.t,
                };
                return Err(IngestError::new(at, IngestErrorKind::TimeBackwards(times)));
            }
        }
        points.push(p);
    }
    match columns {
        None => Err(IngestError::new(Location::Start, IngestErrorKind::Empty)),
        Some(_) if points.is_empty() => {
            Err(IngestError::new(Location::Start, IngestErrorKind::NoPoints))
        }
        Some(_) => Ok(points),
    }
}

/// The number of columns a reference header declares (3 or 4).
fn header_columns(line: &str) -> Result<usize, IngestErrorKind> {
    let names: Vec<&str> = Fields::new(Split::Comma, line).collect();
    let matches = |n: usize| {
        names.len() == n
            && names
                .iter()
                .zip(COLUMNS)
                .all(|(got, want)| got.eq_ignore_ascii_case(want))
    };
    if matches(3) || matches(4) {
        Ok(names.len())
    } else {
        Err(IngestErrorKind::BadHeader(format!(
            "reference track header {:?} is not `t,north,east` or `t,north,east,down`",
            excerpt(line, 120)
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(s: &str) -> Result<Vec<ReferencePoint>, String> {
        read_reference(s.as_bytes()).map_err(|e| e.to_string())
    }

    #[test]
    fn down_is_optional() {
        let got = read("t,north,east\n0,0,0\n1,2.5,-1\n").unwrap();
        assert_eq!(
            got[1],
            ReferencePoint {
                t: 1.0,
                north: 2.5,
                east: -1.0,
                down: 0.0
            }
        );
        let got = read("t,north,east,down\r\n0,0,0,0.1\r\n\r\n").unwrap();
        assert_eq!(got[0].down, 0.1);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            read("t,x,y\n").unwrap_err(),
            "line 1: reference track header \"t,x,y\" is not `t,north,east` or `t,north,east,down`"
        );
        assert_eq!(
            read("t,north,east\n1,0,0\n0.5,0,0\n").unwrap_err(),
            "line 3: time goes backwards (0.500 s after 1.000 s)"
        );
        assert_eq!(
            read("t,north,east\n1,0,0\n1,0,0\n").unwrap_err(),
            "line 3: time does not increase (t = 1 s twice)"
        );
        assert_eq!(
            read("t,north,east\n1,0\n").unwrap_err(),
            "line 2: missing column east (row has 2 of 3 fields)"
        );
        assert_eq!(
            read("t,north,east\n1,0,0,0\n").unwrap_err(),
            "line 2: row has 4 fields, expected 3"
        );
        assert_eq!(
            read("t,north,east\n1,0,inf\n").unwrap_err(),
            "line 2: east: inf is not a finite number"
        );
        assert_eq!(read("").unwrap_err(), "input is empty");
        assert_eq!(
            read("t,north,east\n").unwrap_err(),
            "no reference points after the header"
        );
    }
}
