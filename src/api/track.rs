//! A done session's stored track, loaded once and read point by point: what the trajectory
//! routes (JSON, GeoJSON) and the exports (GPX, KML, CSV) all render from, with the checks
//! they share (the session is done, `every` is in range, a start point was given).

use super::AppState;
use super::error::{ApiError, ApiResult};
use crate::geo::{Geodetic, LocalFrame};
use crate::jobs::run::{StoredFootfall, decode_points};
use crate::store::{SessionRecord, SessionStatus, StoreError};
use axum::extract::Query;
use axum::extract::rejection::QueryRejection;
use axum::http::StatusCode;
use std::sync::Arc;

/// The largest `every` (as `openapi.yaml` says): beyond it, only the first and last anyway.
const MAX_EVERY: usize = 1_000_000_000;
/// Points rendered per chunk of a streamed body.
pub(super) const CHUNK_POINTS: usize = 4096;

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thin {
    every: Option<usize>,
}

/// What a body is rendered from (here and by the exports).
pub(super) struct Track {
    pub(super) row: SessionRecord,
    pub(super) every: usize,
    /// The stored blob: (t, north, east, down) at every sample.
    pub(super) blob: Vec<u8>,
    pub(super) footfalls: Vec<StoredFootfall>,
}

/// A done session's stored results, as a track to stream at every `every`-th point.
pub(super) async fn load_track(
    state: &AppState,
    owner: i64,
    row: SessionRecord,
    every: usize,
) -> ApiResult<Arc<Track>> {
    let (blob, footfalls) = state
        .store
        .results(owner, &row.id)
        .await
        .map_err(|e| match e {
            StoreError::NotFound => ApiError::no_session(&row.id),
            e => e.into(),
        })?;
    Ok(Arc::new(Track {
        footfalls: serde_json::from_str(&footfalls).map_err(ApiError::internal)?,
        row,
        every,
        blob,
    }))
}

impl Track {
    fn samples(&self) -> usize {
        self.blob.len() / crate::jobs::run::POINT_BYTES
    }

    /// The sample of the `k`-th point given: every `every`-th sample, then the last.
    pub(super) fn index(&self, k: usize) -> usize {
        k.saturating_mul(self.every)
            .min(self.samples().saturating_sub(1))
    }

    /// Points given: every `every`-th sample, and the last always.
    pub(super) fn count(&self) -> usize {
        let n = self.samples();
        n.div_ceil(self.every) + usize::from(n > 0 && !(n - 1).is_multiple_of(self.every))
    }

    pub(super) fn point(&self, i: usize) -> [f64; 4] {
        let at = i * crate::jobs::run::POINT_BYTES;
        decode_points(&self.blob[at..at + crate::jobs::run::POINT_BYTES])
            .next()
            .unwrap_or([f64::NAN; 4])
    }

    pub(super) fn frame(&self) -> LocalFrame {
        LocalFrame::new(Geodetic {
            lat_deg: self.row.latitude_deg,
            lon_deg: self.row.longitude_deg,
            height_m: self.row.height_m,
        })
    }
}

pub(super) fn parse_every(query: Result<Query<Thin>, QueryRejection>) -> ApiResult<usize> {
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
    Ok(every)
}

/// The session, if it is the owner's and done (409 with the reason otherwise).
pub(super) async fn done_session(
    state: &AppState,
    owner: i64,
    id: &str,
) -> ApiResult<SessionRecord> {
    let row = state.store.session(owner, id).await.map_err(|e| match e {
        StoreError::NotFound => ApiError::no_session(id),
        e => e.into(),
    })?;
    if row.status != SessionStatus::Done {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            match &row.error {
                Some(e) if row.status == SessionStatus::Failed => {
                    format!("session {id} failed, so it has no trajectory: {e}")
                }
                _ => format!(
                    "session {id} is {}; its trajectory exists once it is done (poll \
                     GET /v1/sessions/{id})",
                    row.status.as_str()
                ),
            },
        ));
    }
    Ok(row)
}

/// Did the upload give a start point? Latitude alone may be there for the Earth's rate, so
/// both it and longitude must have been given.
pub fn has_start_point(params: &str) -> bool {
    serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(params)
        .is_ok_and(|p| p.contains_key("latitude_deg") && p.contains_key("longitude_deg"))
}
