//! `/v1/sessions/{id}/trajectory.gpx`, `.kml` and `.csv`: a done session's track and
//! footfalls in the files other tools open (GPS viewers, Google Earth, spreadsheets).
//!
//! Each is also what `GET /trajectory` answers for its media type in `Accept`, and each takes
//! `?every=N` as `/trajectory` does (footfalls are never thinned). They are written in chunks
//! as they are sent, from the stored blob, so an hour-long walk costs its blob and one chunk
//! of memory, never a whole rendered file.
//!
//! GPX and KML are on the globe, so they need the walk's start point; a session uploaded
//! without one (no `latitude_deg` and `longitude_deg`) is answered 409 saying which settings
//! to give. The CSV is in local metres and needs none.

use super::AppState;
use super::auth::Owner;
use super::error::{ApiError, ApiResult};
use super::track::{
    CHUNK_POINTS, Thin, Track, done_session, has_start_point, load_track, parse_every,
};
use super::{Route, get};
use crate::geo::LocalFrame;
use crate::store::{parse_rfc3339, rfc3339};
use axum::body::{Body, Bytes};
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use std::fmt::Write as _;
use std::sync::Arc;

/// An export's file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Gpx,
    Kml,
    Csv,
}

impl Format {
    pub fn media_type(self) -> &'static str {
        match self {
            Format::Gpx => "application/gpx+xml",
            Format::Kml => "application/vnd.google-earth.kml+xml",
            Format::Csv => "text/csv; charset=utf-8",
        }
    }

    fn extension(self) -> &'static str {
        match self {
            Format::Gpx => "gpx",
            Format::Kml => "kml",
            Format::Csv => "csv",
        }
    }
}

/// The export routes, for the route table in `api/mod.rs`.
pub(super) fn routes() -> Vec<Route> {
    vec![
        get("/v1/sessions/{id}/trajectory.gpx", gpx),
        get("/v1/sessions/{id}/trajectory.kml", kml),
        get("/v1/sessions/{id}/trajectory.csv", csv),
    ]
}

/// The export `Accept` asks for, if any: the first media range naming one of the
/// trajectory's forms decides, so `Accept: application/json, text/csv` still gets JSON.
pub fn negotiated(headers: &HeaderMap) -> Option<Format> {
    let ranges = headers
        .get_all(header::ACCEPT)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(|r| {
            r.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        });
    for range in ranges {
        match range.as_str() {
            "application/gpx+xml" => return Some(Format::Gpx),
            "application/vnd.google-earth.kml+xml" => return Some(Format::Kml),
            "text/csv" => return Some(Format::Csv),
            "application/json" | "application/geo+json" => return None,
            _ => {}
        }
    }
    None
}

async fn gpx(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    respond(&state, owner, &id, parse_every(query)?, Format::Gpx).await
}

async fn kml(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    respond(&state, owner, &id, parse_every(query)?, Format::Kml).await
}

async fn csv(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    respond(&state, owner, &id, parse_every(query)?, Format::Csv).await
}

/// The whole answer for `format`, streamed.
pub async fn respond(
    state: &AppState,
    owner: i64,
    id: &str,
    every: usize,
    format: Format,
) -> ApiResult<Response> {
    let row = done_session(state, owner, id).await?;
    if format != Format::Csv && !has_start_point(&row.params) {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!(
                "session {id} has no start point, so its track cannot be put on the globe as \
                 {}: reprocess it with the settings latitude_deg and longitude_deg (and \
                 height_m), or take trajectory.csv, which is in local metres",
                format.extension().to_ascii_uppercase()
            ),
        ));
    }
    let track = load_track(state, owner, row, every).await?;
    let stream = futures_util::stream::iter(
        chunks(track, format).map(|c| Ok::<_, std::convert::Infallible>(Bytes::from(c))),
    );
    let mut resp = Body::from_stream(stream).into_response();
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(format.media_type()),
    );
    // The id is hex digits (store::new_id), so it needs no quoting beyond the quotes.
    if let Ok(v) = HeaderValue::from_str(&format!(
        "attachment; filename=\"{id}.{}\"",
        format.extension()
    )) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(resp)
}

/// The file in pieces: the head (with the footfalls for GPX and KML, whose schemas put
/// waypoints first), the points `CHUNK_POINTS` at a time, the tail.
fn chunks(track: Arc<Track>, format: Format) -> impl Iterator<Item = Vec<u8>> + Send {
    let n = track.count();
    let head = std::iter::once(head(&track, format).into_bytes());
    let t = track.clone();
    let body = (0..n.div_ceil(CHUNK_POINTS)).map(move |c| {
        let w = Writer::new(&t);
        let mut out = String::with_capacity(CHUNK_POINTS * 120);
        for k in c * CHUNK_POINTS..((c + 1) * CHUNK_POINTS).min(n) {
            let i = t.index(k);
            w.point(&mut out, format, i, t.point(i));
        }
        out.into_bytes()
    });
    let tail = std::iter::once(tail(&track, format).into_bytes());
    head.chain(body).chain(tail)
}

/// What every point is written with.
struct Writer {
    frame: LocalFrame,
    /// Unix ms that walk time 0 maps to (see [`Writer::time`]).
    epoch_ms: i64,
    /// The CSV's first three columns, already guarded and quoted.
    csv_labels: String,
}

impl Writer {
    fn new(track: &Track) -> Self {
        let r = &track.row;
        Self {
            frame: track.frame(),
            epoch_ms: parse_rfc3339(&r.created_at).unwrap_or(0),
            csv_labels: format!(
                "{},{},{}",
                csv_field(&r.id),
                csv_field(r.name.as_deref().unwrap_or("")),
                csv_field(r.device.as_deref().unwrap_or(""))
            ),
        }
    }

    /// GPX and KML times are absolute, and a recording carries walk time only: walk time is
    /// counted from the session's `created_at` (a live walk's start; an upload's arrival).
    fn time(&self, t: f64) -> String {
        rfc3339(self.epoch_ms.saturating_add((t * 1e3).round() as i64))
    }

    /// Point `i` of the blob (`[t, north, east, down]`), as one line of the file.
    fn point(&self, out: &mut String, format: Format, i: usize, [t, n, e, d]: [f64; 4]) {
        let g = self.frame.to_geodetic(n, e, d);
        // Writing into a String cannot fail. `{}` of an f64 is its shortest round-trip form,
        // the digits JSON's `/trajectory` gives.
        let _ = match format {
            Format::Gpx => writeln!(
                out,
                "<trkpt lat=\"{}\" lon=\"{}\"><ele>{}</ele><time>{}</time></trkpt>",
                g.lat_deg,
                g.lon_deg,
                g.height_m,
                self.time(t)
            ),
            // KML coordinates are `lon,lat,height` tuples separated by white space.
            Format::Kml => writeln!(out, "{},{},{}", g.lon_deg, g.lat_deg, g.height_m),
            Format::Csv => write!(out, "{},path,{i},{t},{n},{e},{d}\r\n", self.csv_labels),
        };
    }
}

const CSV_HEADER: &str = "session,name,device,kind,index,t,north,east,down\r\n";

fn head(track: &Track, format: Format) -> String {
    let r = &track.row;
    let w = Writer::new(track);
    let name = xml_text(r.name.as_deref().unwrap_or(&r.id));
    let mut out = String::new();
    let _ = match format {
        Format::Gpx => {
            let _ = write!(
                out,
                "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
                 <gpx version=\"1.1\" creator=\"pednav\" xmlns=\"http://www.topografix.com/GPX/1/1\">\n\
                 <metadata><name>{name}</name><desc>session {}; times are created_at plus walk time</desc><time>{}</time></metadata>\n",
                xml_text(&r.id),
                w.time(0.0)
            );
            for ff in &track.footfalls {
                let [n, e, d] = ff.position;
                let g = w.frame.to_geodetic(n, e, d);
                let _ = writeln!(
                    out,
                    "<wpt lat=\"{}\" lon=\"{}\"><ele>{}</ele><time>{}</time><name>footfall {}</name><type>footfall</type></wpt>",
                    g.lat_deg,
                    g.lon_deg,
                    g.height_m,
                    w.time(ff.t),
                    ff.index
                );
            }
            writeln!(out, "<trk><name>{name}</name><trkseg>")
        }
        Format::Kml => {
            let _ = write!(
                out,
                "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
                 <kml xmlns=\"http://www.opengis.net/kml/2.2\"><Document><name>{name}</name>\n\
                 <Folder><name>footfalls</name>\n"
            );
            for ff in &track.footfalls {
                let [n, e, d] = ff.position;
                let g = w.frame.to_geodetic(n, e, d);
                let _ = writeln!(
                    out,
                    "<Placemark><name>footfall {}</name><TimeStamp><when>{}</when></TimeStamp>\
                     <Point><coordinates>{},{},{}</coordinates></Point></Placemark>",
                    ff.index,
                    w.time(ff.t),
                    g.lon_deg,
                    g.lat_deg,
                    g.height_m
                );
            }
            // Heights are above the WGS84 ellipsoid and KML's `absolute` means above sea
            // level, so the default (clamped to the ground) is left: the less wrong picture.
            writeln!(
                out,
                "</Folder>\n<Placemark><name>track</name><LineString><coordinates>"
            )
        }
        Format::Csv => {
            out.push_str(CSV_HEADER);
            Ok(())
        }
    };
    out
}

fn tail(track: &Track, format: Format) -> String {
    match format {
        Format::Gpx => "</trkseg></trk>\n</gpx>\n".to_string(),
        Format::Kml => "</coordinates></LineString></Placemark>\n</Document></kml>\n".to_string(),
        Format::Csv => {
            let w = Writer::new(track);
            let mut out = String::new();
            for ff in &track.footfalls {
                let [n, e, d] = ff.position;
                let _ = write!(
                    out,
                    "{},footfall,{},{},{n},{e},{d}\r\n",
                    w.csv_labels, ff.index, ff.t
                );
            }
            out
        }
    }
}

/// Text for XML content or a quoted attribute.
fn xml_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 §2.2 has no place for other control characters, even escaped.
            c if c.is_control() && !matches!(c, '\t' | '\n' | '\r') => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// One CSV text field (RFC 4180), guarded against formula injection: a spreadsheet runs a
/// cell that starts with `=`, `+`, `-`, `@`, a tab or a carriage return as a formula, so
/// such a value gets a leading `'` (OWASP's advice), which the spreadsheet shows as text.
fn csv_field(s: &str) -> String {
    let guarded = if s.starts_with(['=', '+', '-', '@', '\t', '\r']) {
        format!("'{s}")
    } else {
        s.to_string()
    };
    if guarded.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", guarded.replace('"', "\"\""))
    } else {
        guarded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_guarded_and_quoted() {
        assert_eq!(csv_field("office"), "office");
        assert_eq!(csv_field("=1+2"), "'=1+2");
        assert_eq!(csv_field("+SUM(A1)"), "'+SUM(A1)");
        assert_eq!(csv_field("-2"), "'-2");
        assert_eq!(csv_field("@cmd"), "'@cmd");
        assert_eq!(csv_field("\tx"), "'\tx");
        assert_eq!(
            csv_field("=HYPERLINK(\"x\",\"y\")"),
            "\"'=HYPERLINK(\"\"x\"\",\"\"y\"\")\""
        );
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("line\nbreak"), "\"line\nbreak\"");
    }

    #[test]
    fn xml_text_escapes() {
        assert_eq!(xml_text("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&apos;");
        assert_eq!(xml_text("bell\u{7}"), "bell\u{FFFD}");
    }

    #[test]
    fn accept_picks_the_first_known_form() {
        let h = |v: &str| {
            let mut m = HeaderMap::new();
            m.insert(header::ACCEPT, HeaderValue::from_str(v).unwrap());
            m
        };
        assert_eq!(negotiated(&h("application/gpx+xml")), Some(Format::Gpx));
        assert_eq!(
            negotiated(&h("text/html, application/vnd.google-earth.kml+xml;q=0.9")),
            Some(Format::Kml)
        );
        assert_eq!(negotiated(&h("Text/CSV; charset=utf-8")), Some(Format::Csv));
        assert_eq!(negotiated(&h("application/json, text/csv")), None);
        assert_eq!(negotiated(&h("*/*")), None);
        assert_eq!(negotiated(&HeaderMap::new()), None);
    }

    #[test]
    fn start_point_needs_both_coordinates() {
        assert!(has_start_point(
            r#"{"latitude_deg":"51.5","longitude_deg":"-0.12"}"#
        ));
        assert!(!has_start_point(r#"{"latitude_deg":"51.5"}"#));
        assert!(!has_start_point("{}"));
    }
}
