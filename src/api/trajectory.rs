//! `/v1/sessions/{id}/trajectory` (JSON points) and `/trajectory.geojson` (RFC 7946).

use super::AppState;
use super::auth::Owner;
use super::dto::{Point, Trajectory};
use super::error::{ApiError, ApiResult};
use crate::geo::{Geodetic, LocalFrame};
use crate::jobs::run::{StoredFootfall, decode_points};
use crate::store::{SessionRow, StoreError};
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

pub const GEO_JSON: &str = "application/geo+json";
/// The largest `every` (as `openapi.yaml` says): beyond it, only the first and last anyway.
const MAX_EVERY: usize = 1_000_000_000;

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thin {
    every: Option<usize>,
}

struct Loaded {
    row: SessionRow,
    every: usize,
    /// (t, north, east, down), thinned.
    points: Vec<[f64; 4]>,
    footfalls: Vec<StoredFootfall>,
}

async fn load(
    state: &AppState,
    owner: i64,
    id: &str,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Loaded> {
    let Query(thin) = query.map_err(|e| {
        ApiError::bad_request(format!(
            "the query string cannot be read: {}",
            e.body_text()
        ))
    })?;
    let every = thin.every.unwrap_or(1);
    if !(1..=MAX_EVERY).contains(&every) {
        return Err(ApiError::bad_request(format!(
            "query parameter every: must be 1 to {MAX_EVERY} (1 gives every sample)"
        )));
    }
    let not_found = |e: StoreError| match e {
        StoreError::NotFound => ApiError::no_session(id),
        e => e.into(),
    };
    let row = state.store.session(owner, id).await.map_err(not_found)?;
    if row.status != "done" {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            match &row.error {
                Some(e) if row.status == "failed" => {
                    format!("session {id} failed, so it has no trajectory: {e}")
                }
                _ => format!(
                    "session {id} is {}; its trajectory exists once it is done (poll \
                     GET /v1/sessions/{id})",
                    row.status
                ),
            },
        ));
    }
    let (blob, footfalls) = state.store.results(owner, id).await.map_err(not_found)?;
    let all: Vec<[f64; 4]> = decode_points(&blob).collect();
    let mut points: Vec<[f64; 4]> = all.iter().step_by(every).copied().collect();
    if let Some(last) = all.last()
        && !(all.len() - 1).is_multiple_of(every)
    {
        points.push(*last);
    }
    let footfalls = serde_json::from_str(&footfalls).map_err(ApiError::internal)?;
    Ok(Loaded {
        row,
        every,
        points,
        footfalls,
    })
}

fn frame(row: &SessionRow) -> LocalFrame {
    LocalFrame::new(Geodetic {
        lat_deg: row.latitude_deg,
        lon_deg: row.longitude_deg,
        height_m: row.height_m,
    })
}

fn wants_geojson(headers: &HeaderMap) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|a| a.split(',').any(|m| m.trim().starts_with(GEO_JSON)))
}

/// `GET /v1/sessions/{id}/trajectory`: JSON points, or GeoJSON for
/// `Accept: application/geo+json`.
pub async fn points(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    headers: HeaderMap,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    let l = load(&state, owner, &id, query).await?;
    if wants_geojson(&headers) {
        return Ok(geojson_response(&l));
    }
    let f = frame(&l.row);
    let points = l
        .points
        .iter()
        .map(|&[t, north, east, down]| {
            let g = f.to_geodetic(north, east, down);
            Point {
                t,
                north,
                east,
                down,
                lat: g.lat_deg,
                lon: g.lon_deg,
                height: g.height_m,
            }
        })
        .collect();
    Ok(Json(Trajectory {
        session_id: l.row.id,
        every: l.every,
        points,
    })
    .into_response())
}

/// `GET /v1/sessions/{id}/trajectory.geojson`.
pub async fn geojson(
    State(state): State<AppState>,
    Owner(owner): Owner,
    Path(id): Path<String>,
    query: Result<Query<Thin>, QueryRejection>,
) -> ApiResult<Response> {
    let l = load(&state, owner, &id, query).await?;
    Ok(geojson_response(&l))
}

/// An RFC 7946 FeatureCollection: the path as a LineString, then a Point per footfall.
/// Positions are `[longitude, latitude, height]` (§3.1.1), WGS84, no `crs` member (§4).
fn geojson_response(l: &Loaded) -> Response {
    let f = frame(&l.row);
    let position = |n: f64, e: f64, d: f64| {
        let g = f.to_geodetic(n, e, d);
        json!([g.lon_deg, g.lat_deg, g.height_m])
    };
    let line: Vec<Value> = l
        .points
        .iter()
        .map(|p| position(p[1], p[2], p[3]))
        .collect();
    let (t_start, t_end) = match (l.points.first(), l.points.last()) {
        (Some(a), Some(b)) => (json!(a[0]), json!(b[0])),
        _ => (Value::Null, Value::Null),
    };
    let mut features = vec![json!({
        "type": "Feature",
        // A LineString needs two or more positions (RFC 7946 §3.1.4).
        "geometry": if line.len() >= 2 {
            json!({"type": "LineString", "coordinates": line})
        } else {
            Value::Null
        },
        "properties": {
            "kind": "path",
            "session_id": l.row.id,
            "t_start": t_start,
            "t_end": t_end,
            "every": l.every,
            "points": l.points.len(),
        },
    })];
    features.extend(l.footfalls.iter().map(|ff| {
        let [n, e, d] = ff.position;
        json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": position(n, e, d)},
            "properties": {"kind": "footfall", "index": ff.index, "t": ff.t},
        })
    }));
    let body = json!({"type": "FeatureCollection", "features": features});
    let mut resp = Json(body).into_response();
    resp.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(GEO_JSON));
    resp
}
