//! Reading the truth a walk is scored against: a reference track (a `t,north,east[,down]` CSV,
//! or the `gt_x_m, gt_y_m` columns a PyShoe/VICON walk carries in its own file) and ground
//! control points (`stride,x_m,y_m`). Every error names the file and the line.

use ingest::{MAX_LINE_BYTES, ReferencePoint, read_reference};
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// A truth file that cannot be used, and why (the message names the line).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct TruthError {
    pub path: PathBuf,
    pub message: String,
}

impl TruthError {
    fn new(path: &Path, message: impl Into<String>) -> Self {
        Self {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// One footprint of the walk, measured on the floor: `x_m, y_m` in a z-up floor frame, stride 0
/// the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlPoint {
    pub stride: u64,
    pub x: f64,
    pub y: f64,
}

/// The truth columns a PyShoe/VICON walk file carries beside its samples.
const IN_FILE_COLUMNS: [&str; 3] = ["t_s", "gt_x_m", "gt_y_m"];
const CONTROL_POINT_COLUMNS: [&str; 3] = ["stride", "x_m", "y_m"];

/// Lines of a text file, each at most [`MAX_LINE_BYTES`] (as the walk readers cap them), with
/// their 1-based numbers; CR, LF and a leading byte-order mark removed.
fn lines(
    path: &Path,
) -> Result<impl Iterator<Item = Result<(u64, String), TruthError>>, TruthError> {
    let file = File::open(path).map_err(|e| TruthError::new(path, e.to_string()))?;
    let mut reader = BufReader::new(file);
    let path = path.to_path_buf();
    let mut line_no = 0u64;
    let mut done = false;
    Ok(std::iter::from_fn(move || {
        if done {
            return None;
        }
        line_no += 1;
        let mut buf = Vec::new();
        let read = (&mut reader)
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut buf);
        let fail = |done: &mut bool, m: String| {
            *done = true;
            Some(Err(TruthError::new(&path, format!("line {line_no}: {m}"))))
        };
        match read {
            Err(e) => fail(&mut done, e.to_string()),
            Ok(0) => None,
            Ok(_) if buf.len() > MAX_LINE_BYTES => {
                fail(&mut done, format!("longer than {MAX_LINE_BYTES} bytes"))
            }
            Ok(_) => match String::from_utf8(buf) {
                Err(_) => fail(&mut done, "not UTF-8 text".into()),
                Ok(s) => {
                    let s = s.trim_end_matches(['\n', '\r']);
                    let s = s.strip_prefix('\u{feff}').unwrap_or(s);
                    Some(Ok((line_no, s.to_string())))
                }
            },
        }
    }))
}

/// The first line of a file (its header), or `None` when it cannot be read.
pub fn header(path: &Path) -> Option<String> {
    lines(path).ok()?.next()?.ok().map(|(_, l)| l)
}

/// The start of a header, for a message.
fn excerpt(s: &str) -> String {
    s.chars().take(120).collect()
}

fn column_indices(header: &str, wanted: &[&str; 3]) -> Option<[usize; 3]> {
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut out = [0; 3];
    for (slot, want) in wanted.iter().enumerate() {
        out[slot] = names.iter().position(|n| n.eq_ignore_ascii_case(want))?;
    }
    Some(out)
}

/// Whether a walk file carries its own truth (`t_s, gt_x_m, gt_y_m` columns).
pub fn has_in_file_truth(header: &str) -> bool {
    column_indices(header, &IN_FILE_COLUMNS).is_some()
}

fn is_reference_header(header: &str) -> bool {
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    names.len() >= 3
        && ["t", "north", "east"]
            .iter()
            .zip(&names)
            .all(|(w, n)| n.eq_ignore_ascii_case(w))
}

/// Three numbers of a row, from the given columns, each finite.
fn row_numbers(line: &str, indices: &[usize; 3], names: &[&str; 3]) -> Result<[f64; 3], String> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    let mut v = [0.0; 3];
    for (slot, (&i, name)) in indices.iter().zip(names).enumerate() {
        let field = fields
            .get(i)
            .ok_or_else(|| format!("missing column {name} (row has {} fields)", fields.len()))?;
        v[slot] = field
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{name}: {field:?} is not a finite number"))?;
    }
    Ok(v)
}

/// A reference track as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub points: Vec<ReferencePoint>,
    /// Rows left out as a lost marker (in-file motion-capture truth only; see
    /// [`HELD_TRUTH_S`]).
    pub left_out: usize,
}

/// A reference track from `path`: a `t,north,east[,down]` CSV, taken whole, or a walk file
/// with motion-capture truth columns `t_s, gt_x_m, gt_y_m`, read as north = x, east = y (as
/// `tests/data/pyshoe-vicon/*_vicon.csv` were written from the same columns: the mirrored
/// assignment leaves metres that no rotation removes), without its held positions.
pub fn read_track(path: &Path) -> Result<Track, TruthError> {
    let head = header(path).unwrap_or_default();
    if is_reference_header(&head) {
        let file = File::open(path).map_err(|e| TruthError::new(path, e.to_string()))?;
        let points = read_reference(BufReader::new(file))
            .map_err(|e| TruthError::new(path, e.to_string()))?;
        return Ok(Track {
            points,
            left_out: 0,
        });
    }
    let Some(indices) = column_indices(&head, &IN_FILE_COLUMNS) else {
        return Err(TruthError::new(
            path,
            format!(
                "line 1: header {:?} is neither a reference track `t,north,east[,down]` nor a \
                 walk with truth columns `t_s, gt_x_m, gt_y_m`",
                excerpt(&head)
            ),
        ));
    };
    let mut points: Vec<ReferencePoint> = Vec::new();
    for line in lines(path)?.skip(1) {
        let (line_no, line) = line?;
        if line.trim().is_empty() {
            continue;
        }
        let at = |m: String| TruthError::new(path, format!("line {line_no}: {m}"));
        let [t, x, y] = row_numbers(&line, &indices, &IN_FILE_COLUMNS).map_err(at)?;
        if let Some(prev) = points.last()
            && t <= prev.t
        {
            return Err(at(format!(
                "time does not increase ({t} s after {} s)",
                prev.t
            )));
        }
        points.push(ReferencePoint {
            t,
            north: x,
            east: y,
            down: 0.0,
        });
    }
    let before = points.len();
    let points = drop_held(points);
    if points.is_empty() {
        return Err(TruthError::new(
            path,
            format!("no usable truth rows after the header ({before} held, left out)"),
        ));
    }
    Ok(Track {
        left_out: before - points.len(),
        points,
    })
}

/// A motion-capture position repeated exactly for this long [s] is a marker the cameras lost,
/// not the foot: held values jump in and out (2017-11-22-11-22-03 holds 0.38 s at 13.24 s,
/// entered by a 0.13 m jump in 5 ms, left by 0.83 m). A tracked marker at sub-millimetre
/// resolution repeats a value for at most 15 ms in these trials (the export's resampling).
pub const HELD_TRUTH_S: f64 = 0.02;

/// The points without the runs of an exactly repeated position that last [`HELD_TRUTH_S`] or
/// more.
fn drop_held(points: Vec<ReferencePoint>) -> Vec<ReferencePoint> {
    let mut out = Vec::with_capacity(points.len());
    let mut i = 0;
    while i < points.len() {
        let same = |p: &ReferencePoint| p.north == points[i].north && p.east == points[i].east;
        let run = points[i..].iter().take_while(|p| same(p)).count();
        if points[i + run - 1].t - points[i].t < HELD_TRUTH_S {
            out.extend_from_slice(&points[i..i + run]);
        }
        i += run;
    }
    out
}

/// Ground control points from a `stride,x_m,y_m` CSV: strides 0, 1, 2, … in order, at least
/// two of them.
pub fn read_control_points(path: &Path) -> Result<Vec<ControlPoint>, TruthError> {
    let mut it = lines(path)?;
    let head = match it.next() {
        None => return Err(TruthError::new(path, "the file is empty")),
        Some(h) => h?.1,
    };
    let Some(indices) = column_indices(&head, &CONTROL_POINT_COLUMNS) else {
        return Err(TruthError::new(
            path,
            format!(
                "line 1: header {:?} is not `stride,x_m,y_m`",
                excerpt(&head)
            ),
        ));
    };
    let mut points: Vec<ControlPoint> = Vec::new();
    for line in it {
        let (line_no, line) = line?;
        if line.trim().is_empty() {
            continue;
        }
        let at = |m: String| TruthError::new(path, format!("line {line_no}: {m}"));
        let [stride, x, y] = row_numbers(&line, &indices, &CONTROL_POINT_COLUMNS).map_err(at)?;
        let expected = points.len() as u64;
        if stride != expected as f64 {
            return Err(at(format!("stride {stride}, expected {expected}")));
        }
        points.push(ControlPoint {
            stride: expected,
            x,
            y,
        });
    }
    if points.len() < 2 {
        return Err(TruthError::new(
            path,
            format!("{} control points; at least two are needed", points.len()),
        ));
    }
    Ok(points)
}
