//! `/v1/sessions/{id}/trajectory` (JSON points) and `/trajectory.geojson` (RFC 7946).
//!
//! A done session's track does not change until it is reprocessed, so a rendered body is kept
//! in a small byte-bounded cache keyed by the session, its run and the request's form; a
//! repeated GET then costs the key and session lookups only. A track too large to keep (an
//! hour-long walk is ~140 MB of JSON) is written out in chunks as it is sent, so memory per
//! request stays at the stored blob (32 bytes a sample) plus a chunk.

use super::AppState;
use super::auth::Owner;
use super::dto::Point;
use super::error::ApiResult;
use super::track::{CHUNK_POINTS, Thin, Track, done_session, load_track, parse_every};
use crate::geo::LocalFrame;
use axum::body::{Body, Bytes};
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Response};
use lru::LruCache;
use serde_json::json;
use std::io::Write;
use std::sync::{Arc, Mutex};

pub const GEO_JSON: &str = "application/geo+json";
/// Bodies larger than this are streamed, not cached.
const MAX_CACHED_BODY: usize = 16 << 20;
/// Bytes of rendered bodies kept, by default (`serve` keeps this much).
pub const CACHE_BYTES: usize = 128 << 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Form {
    Points,
    GeoJson,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Key {
    session: String,
    /// A reprocess makes a new run, so its old bodies are never served again.
    runs: i64,
    form: Form,
    every: usize,
    /// The gzip-compressed body (`Content-Encoding: gzip`), or the body itself.
    gzip: bool,
}

/// Rendered trajectory bodies, least recently used out first, bounded in bytes.
#[derive(Debug)]
pub struct BodyCache {
    inner: Mutex<(LruCache<Key, Bytes>, usize)>,
    capacity: usize,
}

impl BodyCache {
    /// A cache of `capacity` bytes; 0 keeps nothing, and every body is then streamed.
    pub fn new(capacity: usize) -> Self {
        Self {
            inner: Mutex::new((LruCache::unbounded(), 0)),
            capacity,
        }
    }

    fn get(&self, key: &Key) -> Option<Bytes> {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.0.get(key).cloned()
    }

    fn put(&self, key: Key, body: Bytes) {
        if body.len() > self.capacity {
            return;
        }
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let (lru, used) = &mut *g;
        *used += body.len();
        if let Some(old) = lru.put(key, body) {
            *used -= old.len();
        }
        while *used > self.capacity {
            match lru.pop_lru() {
                Some((_, b)) => *used -= b.len(),
                None => break,
            }
        }
    }

    /// Forget every body of `session` (it was deleted).
    pub fn forget(&self, session: &str) {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        let (lru, used) = &mut *g;
        let stale: Vec<Key> = lru
            .iter()
            .filter(|(k, _)| k.session == session)
            .map(|(k, _)| k.clone())
            .collect();
        for k in stale {
            if let Some(b) = lru.pop(&k) {
                *used -= b.len();
            }
        }
    }
}

/// Does the client take `gzip` (RFC 9110 §12.5.3: a coding, or `*`, without `q=0`)?
pub fn accepts_gzip(headers: &HeaderMap) -> bool {
    headers
        .get_all(header::ACCEPT_ENCODING)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|item| {
            let mut parts = item.split(';').map(str::trim);
            let coding = parts.next().unwrap_or("");
            let q_zero = parts.any(|p| {
                p.strip_prefix("q=")
                    .is_some_and(|q| q.trim().parse::<f64>().is_ok_and(|q| q <= 0.0))
            });
            (coding.eq_ignore_ascii_case("gzip") || coding == "*") && !q_zero
        })
}

/// The body gzip-compressed, once per run and form: the compressed copy is what is kept.
pub fn gzip(body: &[u8]) -> Bytes {
    use flate2::write::GzEncoder;
    let mut enc = GzEncoder::new(
        Vec::with_capacity(body.len() / 3),
        flate2::Compression::default(),
    );
    // Writing into a Vec cannot fail.
    let _ = enc.write_all(body);
    enc.finish().unwrap_or_default().into()
}

fn wants_geojson(headers: &HeaderMap) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.split(',').any(|m| m.trim().starts_with(GEO_JSON)))
}

/// `GET /v1/sessions/{id}/trajectory`: JSON points, or GeoJSON for
/// `Accept: application/geo+json`, or an export for its media type (`export::negotiated`).
pub async fn points(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    headers: HeaderMap,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    if let Some(format) = super::export::negotiated(&headers) {
        let mut resp =
            super::export::respond(&state, owner, &id, parse_every(query)?, format).await?;
        resp.headers_mut()
            .insert(header::VARY, HeaderValue::from_static("accept"));
        return Ok(resp);
    }
    let form = if wants_geojson(&headers) {
        Form::GeoJson
    } else {
        Form::Points
    };
    let mut resp = respond(
        &state,
        owner,
        id,
        parse_every(query)?,
        form,
        accepts_gzip(&headers),
    )
    .await?;
    // The answer depends on Accept here, as well as on Accept-Encoding.
    resp.headers_mut().insert(
        header::VARY,
        HeaderValue::from_static("accept, accept-encoding"),
    );
    Ok(resp)
}

/// `GET /v1/sessions/{id}/trajectory.geojson`.
pub async fn geojson(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    headers: HeaderMap,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    let mut resp = respond(
        &state,
        owner,
        id,
        parse_every(query)?,
        Form::GeoJson,
        accepts_gzip(&headers),
    )
    .await?;
    resp.headers_mut()
        .insert(header::VARY, HeaderValue::from_static("accept-encoding"));
    Ok(resp)
}

async fn respond(
    state: &AppState,
    owner: i64,
    id: String,
    every: usize,
    form: Form,
    take_gzip: bool,
) -> ApiResult<Response> {
    let row = done_session(state, owner, &id).await?;
    let runs = row.runs;
    let key = |gzip: bool| Key {
        session: id.clone(),
        runs,
        form,
        every,
        gzip,
    };
    let content_type = match form {
        Form::Points => "application/json",
        Form::GeoJson => GEO_JSON,
    };
    let with_type = |body: Body, gzipped: bool| {
        let mut resp = body.into_response();
        let h = resp.headers_mut();
        h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
        if gzipped {
            h.insert(header::CONTENT_ENCODING, HeaderValue::from_static("gzip"));
        }
        resp
    };
    let cache = &state.trajectories;
    if take_gzip && let Some(body) = cache.get(&key(true)) {
        return Ok(with_type(Body::from(body), true));
    }
    if let Some(body) = cache.get(&key(false)) {
        if take_gzip {
            let z = gzip(&body);
            cache.put(key(true), z.clone());
            return Ok(with_type(Body::from(z), true));
        }
        return Ok(with_type(Body::from(body), false));
    }
    let track = load_track(state, owner, row, every).await?;
    // About 190 bytes a point as JSON, 60 as GeoJSON.
    let estimate = track.count() * if form == Form::Points { 190 } else { 60 };
    if estimate <= MAX_CACHED_BODY.min(cache.capacity) {
        let body: Bytes = chunks(track, form).flatten().collect::<Vec<u8>>().into();
        cache.put(key(false), body.clone());
        if take_gzip {
            let z = gzip(&body);
            cache.put(key(true), z.clone());
            return Ok(with_type(Body::from(z), true));
        }
        return Ok(with_type(Body::from(body), false));
    }
    // Too large to keep: streamed as it is written, uncompressed.
    let stream = futures_util::stream::iter(
        chunks(track, form).map(|c| Ok::<_, std::convert::Infallible>(Bytes::from(c))),
    );
    Ok(with_type(Body::from_stream(stream), false))
}

/// The body in pieces: the head, the points `CHUNK_POINTS` at a time, the tail.
fn chunks(track: Arc<Track>, form: Form) -> impl Iterator<Item = Vec<u8>> + Send {
    let n = track.count();
    // A path of fewer than two positions has no LineString, so its points are not written.
    let written = if form == Form::GeoJson && n < 2 { 0 } else { n };
    let head = std::iter::once(head(&track, form));
    let t = track.clone();
    let body = (0..written.div_ceil(CHUNK_POINTS)).map(move |c| {
        let frame = t.frame();
        let mut out = Vec::with_capacity(CHUNK_POINTS * 200);
        for k in c * CHUNK_POINTS..((c + 1) * CHUNK_POINTS).min(written) {
            if k > 0 {
                out.push(b',');
            }
            write_point(&mut out, &frame, t.point(t.index(k)), form);
        }
        out
    });
    head.chain(body).chain(std::iter::once(tail(&track, form)))
}

fn write_point(
    out: &mut Vec<u8>,
    frame: &LocalFrame,
    [t, north, east, down]: [f64; 4],
    form: Form,
) {
    let g = frame.to_geodetic(north, east, down);
    // Writing into a Vec cannot fail; serde_json writes finite floats (the filter refuses
    // non-finite states), and a non-finite one becomes null rather than an error.
    let _ = match form {
        Form::Points => serde_json::to_writer(
            &mut *out,
            &Point {
                t,
                north,
                east,
                down,
                lat: g.lat_deg,
                lon: g.lon_deg,
                height: g.height_m,
            },
        ),
        // RFC 7946 §3.1.1: longitude, latitude, height.
        Form::GeoJson => serde_json::to_writer(&mut *out, &[g.lon_deg, g.lat_deg, g.height_m]),
    };
}

fn head(track: &Track, form: Form) -> Vec<u8> {
    let mut out = Vec::new();
    let id = serde_json::to_string(&track.row.id).unwrap_or_default();
    match form {
        Form::Points => {
            let _ = write!(
                out,
                "{{\"session_id\":{id},\"every\":{},\"points\":[",
                track.every
            );
        }
        Form::GeoJson => {
            let n = track.count();
            let (first, last) = if n > 0 {
                (
                    json!(track.point(0)[0]),
                    json!(track.point(track.index(n - 1))[0]),
                )
            } else {
                (json!(null), json!(null))
            };
            let properties = json!({
                "kind": "path",
                "session_id": track.row.id,
                "t_start": first,
                "t_end": last,
                "every": track.every,
                "points": n,
            });
            // A LineString needs two or more positions (RFC 7946 §3.1.4); with fewer the
            // path has no geometry.
            let geometry = if n >= 2 {
                "{\"type\":\"LineString\",\"coordinates\":["
            } else {
                "null"
            };
            let _ = write!(
                out,
                "{{\"type\":\"FeatureCollection\",\"features\":[{{\"type\":\"Feature\",\
                 \"properties\":{properties},\"geometry\":{geometry}"
            );
        }
    }
    out
}

fn tail(track: &Track, form: Form) -> Vec<u8> {
    match form {
        Form::Points => b"]}".to_vec(),
        Form::GeoJson => {
            // Close the coordinates, the geometry and the path feature; or only the feature.
            let mut out: Vec<u8> = if track.count() >= 2 {
                b"]}}".to_vec()
            } else {
                b"}".to_vec()
            };
            let frame = track.frame();
            for ff in &track.footfalls {
                let [n, e, d] = ff.position;
                let g = frame.to_geodetic(n, e, d);
                let feature = json!({
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [g.lon_deg, g.lat_deg, g.height_m]},
                    "properties": {"kind": "footfall", "index": ff.index, "t": ff.t},
                });
                out.push(b',');
                let _ = serde_json::to_writer(&mut out, &feature);
            }
            out.extend_from_slice(b"]}");
            out
        }
    }
}
