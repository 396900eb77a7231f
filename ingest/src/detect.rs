//! Which text format a file is: its first lines (a preamble, a `sep=` hint, the header) decide
//! the layout, each format module recognising its own. This is the layer above the formats;
//! they build on the reading primitives in [`super::text`] and never call back here.

use std::io::BufRead;

use super::error::{IngestError, IngestErrorKind, Location, excerpt};
use super::text::{LineReader, Split, TextDecoder, TextLayout, next_nonblank};
use super::{Caller, Format};

/// Read the header (line by line, skipping blank lines and a UTF-8 byte-order mark) and
/// find the layout; `requested` is the format the caller asked for, or `Auto`.
pub(crate) fn open<R: BufRead>(
    input: R,
    requested: Format,
    skip_rows: u64,
) -> Result<TextDecoder<R>, IngestError> {
    let mut lines = LineReader::new(input);
    for _ in 0..skip_rows {
        if lines.next_line().transpose()?.is_none() {
            break;
        }
    }
    let (line_no, header) = next_nonblank(&mut lines)?
        .ok_or_else(|| IngestError::new(Location::Start, IngestErrorKind::Empty))?;
    let mut header = header
        .strip_prefix('\u{feff}')
        .unwrap_or(&header)
        .to_string();
    let mut at = Location::Line(line_no);
    let layout = if let Some(split) = super::shimmer::sep_line(&header) {
        // A spreadsheet's `sep=` hint: Shimmer Consensys names follow, or a Movella DOT
        // preamble.
        let next = next_nonblank(&mut lines)?;
        let (line_no, names, layout) = match next {
            Some(n) if super::shimmer::is_names(&n.1, split) => {
                super::shimmer::after_names(&mut lines, n, split)?
            }
            next if split == Split::Comma => super::movella::after_preamble(&mut lines, at, next)?,
            _ => {
                let m = format!(
                    "{header:?} opens a Shimmer Consensys export, but the next line is not \
                     its names row (…_Timestamp_Unix_CAL, …_Accel_LN_X_CAL, …_Gyro_X_CAL)"
                );
                return Err(IngestError::new(at, IngestErrorKind::BadHeader(m)));
            }
        };
        (at, header) = (Location::Line(line_no), names);
        layout
    } else if super::movella::is_preamble(&header) {
        let (line_no, names, layout) = super::movella::after_preamble(&mut lines, at, None)?;
        (at, header) = (Location::Line(line_no), names);
        layout
    } else if requested == Format::Movella && super::xsens::is_header(&header) {
        // A DOT export without its preamble (told from MT Manager's by the caller).
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        super::movella::recognise(&names).ok_or_else(|| {
            let m = "a Movella DOT header needs PacketCounter, SampleTimeFine, Acc_X…Acc_Z \
                     and Gyr_X…Gyr_Z, comma-separated";
            IngestError::new(at, IngestErrorKind::BadHeader(m.to_string()))
        })?
    } else if super::xsens::is_preamble(&header) || super::xsens::is_header(&header) {
        let (line_no, names, layout) =
            super::xsens::after_preamble(&mut lines, (line_no, header.clone()))?;
        (at, header) = (Location::Line(line_no), names);
        layout
    } else if super::openshoe::is_preamble(&header) {
        // OpenShoe logs open with a title line; the column names follow on a `Header:` line.
        let (line_no, names) = next_nonblank(&mut lines)?.ok_or_else(|| {
            IngestError::new(
                at,
                IngestErrorKind::BadHeader(
                    "OpenShoe log ends before its `Header:` line".to_string(),
                ),
            )
        })?;
        super::openshoe::layout(&names)
            .map_err(|kind| IngestError::new(Location::Line(line_no), kind))?
    } else {
        match recognise(&header) {
            Ok(layout) => layout,
            // SensorConnect may put metadata before a `DATA_START` line and its header.
            Err(kind) => match super::sensorconnect::after_preamble(&mut lines, &header) {
                Ok((line_no, names)) => {
                    let layout = recognise(&names)
                        .map_err(|kind| IngestError::new(Location::Line(line_no), kind))?;
                    (at, header) = (Location::Line(line_no), names);
                    layout
                }
                Err(Some(e)) => return Err(e),
                Err(None) => return Err(IngestError::new(at, kind)),
            },
        }
    };
    let header = excerpt(&header, 120);
    if requested != Format::Auto && requested != layout.format {
        return Err(IngestError::new(
            at,
            IngestErrorKind::WrongFormat {
                requested,
                found: layout.format,
                header,
                caller: Caller::Cli,
            },
        ));
    }
    Ok(TextDecoder::new(lines, layout, at, header))
}

/// Find the layout of a one-line header (every text format but OpenShoe's).
pub(crate) fn recognise(header: &str) -> Result<TextLayout, IngestErrorKind> {
    if super::openshoe::is_header_line(header) {
        return super::openshoe::layout(header);
    }
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    if let Some(layout) = super::csv::recognise(&names)
        .or_else(|| super::xio::recognise(&names))
        .or_else(|| super::pyshoe::recognise(&names))
        .or_else(|| super::sensorconnect::recognise(&names))
        .or_else(|| super::px4::recognise(&names))
    {
        return Ok(layout);
    }
    // One file of a multi-file export, given alone: say what the export needs.
    if let Some(kind) = super::parts::alone(header) {
        return Err(kind);
    }
    let looks_like_data = names.iter().all(|f| f.parse::<f64>().is_ok());
    let hint = if looks_like_data {
        " (it looks like a data row: the file needs a header line)".to_string()
    } else {
        String::new()
    };
    Err(IngestErrorKind::UnknownHeader {
        header: excerpt(header, 120),
        hint,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headerless_data_gets_a_hint() {
        let e = open(&b"0.1,0,0,9.8,0,0,0\n"[..], Format::Auto, 0)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.starts_with(
                "line 1: unrecognised header \"0.1,0,0,9.8,0,0,0\" (it looks like a data row"
            ),
            "{e}"
        );
        assert!(e.contains("accepted layouts: canonical CSV"), "{e}");
    }
}
