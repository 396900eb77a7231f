//! Multi-file exports as their files arrive: a zip (recognised by its first bytes, read with
//! the `zip` crate, deflate only), or several files named on the command line. Each file's
//! header says what it is ([`super::parts`]); the accelerometer's and the gyro's are merged
//! ([`super::merge`]).
//!
//! A zip is bounded before it is trusted: at most [`MAX_ENTRIES`] entries, and every byte it
//! decodes (each entry's first line to recognise it, then the two files read) counts against
//! one limit, checked as the bytes come out (an entry's declared size is not believed), so a
//! zip bomb stops at the limit with an error saying so. Over HTTP the limit is the server's
//! upload limit. The two files are held decoded in memory while the walk is read.

use std::io::{Cursor, Read};

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::merge::{MergeDecoder, Part, PartLines};
use super::parts::{self, PartLayout};
use super::text::{LineReader, next_nonblank};
use super::{Caller, Format, Report};

/// Entries a zip may hold: an export has a few dozen at most (Sensor Logger writes one file
/// per sensor, phyphox one per export set and two of metadata).
pub const MAX_ENTRIES: usize = 256;

/// Decoded bytes a zip may expand to when the caller sets no limit (the command line): an
/// hour of a phone's 100 Hz accelerometer and gyro is about 50 MB.
pub const DEFAULT_MAX_DECODED: u64 = 1 << 30;

/// Bytes of each entry decoded to read its header.
const HEAD_BYTES: u64 = 4096;

/// A zip's local file header (an archive with entries) or its end record (an empty one).
pub(crate) fn is_zip(head: &[u8]) -> bool {
    head.starts_with(b"PK\x03\x04") || head.starts_with(b"PK\x05\x06")
}

/// An entry's name as messages quote it: control characters replaced, cut to a readable
/// length (it is the sender's text).
fn shown(name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    excerpt(&clean, 100)
}

fn archive_error(m: String) -> IngestError {
    IngestError::new(Location::Start, IngestErrorKind::BadArchive(m))
}

/// Why an entry cannot be read, if it cannot: pednav decodes stored and deflated entries
/// only (what every export app and `zip` tool writes by default), and no encrypted one.
fn undecodable(method: zip::CompressionMethod, encrypted: bool) -> Option<String> {
    if encrypted {
        return Some("is encrypted: zip the export again without a password".to_string());
    }
    match method {
        zip::CompressionMethod::Stored | zip::CompressionMethod::Deflated => None,
        other => Some(format!(
            "is compressed with {other} (method {}); pednav reads stored or deflated \
             entries only: zip the export again with the default compression",
            method_number(other)
        )),
    }
}

/// The method's number in the zip format (APPNOTE 4.4.5), as zip tools list it.
fn method_number(m: zip::CompressionMethod) -> u16 {
    // The crate's only public way to the number; it is not going away in this major version.
    #[allow(deprecated)]
    m.to_u16()
}

/// Counts decoded bytes against the limit.
struct Budget {
    left: u64,
    limit: u64,
    caller: Caller,
}

impl Budget {
    /// Read `r` to its end, or `max` bytes of it, into memory, counting them.
    fn read(&mut self, r: impl Read, max: u64, entry: &str) -> Result<Vec<u8>, IngestError> {
        let cap = max.min(self.left);
        let mut out = Vec::new();
        r.take(cap.saturating_add(1))
            .read_to_end(&mut out)
            .map_err(|e| {
                let mut err = archive_error(format!("cannot be decoded: {e}"));
                err.entry = Some(entry.to_string());
                err
            })?;
        if out.len() as u64 > self.left {
            let kind = IngestErrorKind::TooLarge {
                limit: self.limit,
                caller: self.caller,
            };
            let mut err = IngestError::new(Location::Start, kind);
            err.entry = Some(entry.to_string());
            return Err(err);
        }
        if out.len() as u64 > max {
            out.truncate(max as usize);
        }
        self.left -= out.len() as u64;
        Ok(out)
    }
}

/// The accelerometer's and the gyro's files of the export zipped in `bytes`, decoded.
pub(crate) fn zip_parts(
    bytes: &[u8],
    limit: u64,
    caller: Caller,
) -> Result<Vec<Part>, IngestError> {
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| archive_error(format!("a zip that cannot be read: {e}")))?;
    if zip.len() > MAX_ENTRIES {
        return Err(archive_error(format!(
            "the zip holds {} files, more than the {MAX_ENTRIES} an export has",
            zip.len()
        )));
    }
    let mut budget = Budget {
        left: limit,
        limit,
        caller,
    };
    let (mut names, mut found, mut indices) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..zip.len() {
        // The entry's record alone first (no decoder made): its name, and whether pednav
        // can decode it at all.
        let raw = zip
            .by_index_raw(i)
            .map_err(|e| archive_error(format!("zip entry {}: {e}", i + 1)))?;
        let name = shown(&String::from_utf8_lossy(raw.name_raw()));
        let csv = name.to_ascii_lowercase().ends_with(".csv");
        if raw.is_dir() || !csv {
            names.push(name);
            continue;
        }
        if let Some(why) = undecodable(raw.compression(), raw.encrypted()) {
            let mut err = archive_error(why);
            err.entry = Some(name);
            return Err(err);
        }
        drop(raw);
        let entry = zip.by_index(i).map_err(|e| {
            let mut err = archive_error(format!("cannot be opened: {e}"));
            err.entry = Some(name.clone());
            err
        })?;
        let head = budget.read(entry, HEAD_BYTES, &name)?;
        let line = head.split(|&b| b == b'\n').next().unwrap_or(&[]);
        let line = String::from_utf8_lossy(line);
        if let Some(layout) = parts::recognise(&name, line.trim_end_matches('\r')) {
            found.push((name.clone(), layout));
            indices.push(i);
        }
        names.push(name);
    }
    if names.is_empty() {
        return Err(archive_error("the zip holds no files".to_string()));
    }
    let (a, g) = parts::choose(&found, &names)?;
    let mut out = Vec::with_capacity(2);
    for k in [a, g] {
        let name = found[k].0.clone();
        let entry = zip.by_index(indices[k]).map_err(|e| {
            let mut err = archive_error(format!("cannot be opened: {e}"));
            err.entry = Some(name.clone());
            err
        })?;
        let bytes = budget.read(entry, u64::MAX, &name)?;
        out.push(Part {
            name,
            input: Box::new(Cursor::new(bytes)),
        });
    }
    Ok(out)
}

/// The merged walk of the export among `parts`: its decoder, the files' names (for
/// [`IngestError::in_entry`]) and the app that wrote it.
pub(crate) fn open_parts(
    parts: Vec<Part>,
    report: &mut Report,
) -> Result<(MergeDecoder, Vec<String>, Format), IngestError> {
    if parts.len() > MAX_ENTRIES {
        return Err(archive_error(format!(
            "{} files, more than the {MAX_ENTRIES} an export has",
            parts.len()
        )));
    }
    let names: Vec<String> = parts.iter().map(|p| p.name.clone()).collect();
    let mut opened: Vec<(u16, PartLines, PartLayout)> = Vec::new();
    let mut found = Vec::new();
    for (i, part) in parts.into_iter().enumerate() {
        let mut lines = LineReader::new(part.input);
        // A file that is not text, or empty, is not one of the export's sensors.
        let Ok(Some((_, header))) = next_nonblank(&mut lines) else {
            continue;
        };
        if let Some(layout) = parts::recognise(&part.name, &header) {
            found.push((part.name.clone(), layout.clone()));
            opened.push((i as u16, lines, layout));
        }
    }
    let (a, g) = parts::choose(&found, &names)?;
    let app = found[a].1.app;
    let mut take = |k: usize| {
        let (entry, lines, layout) = std::mem::replace(
            &mut opened[k],
            (
                0,
                LineReader::new(Box::new(std::io::empty())),
                found[k].1.clone(),
            ),
        );
        (lines, layout, entry)
    };
    let (accel, gyro) = (take(a), take(g));
    let decoder = MergeDecoder::open(accel, gyro, report).map_err(|e| e.in_entry(&names))?;
    Ok((decoder, names, app))
}
