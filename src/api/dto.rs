//! What the API sends: JSON shapes, built from store rows.

use super::error::ApiError;
use crate::store::SessionRecord;
use serde::Serialize;
use serde_json::Value;

/// Where the walk started on the globe (the origin of its local NED frame).
#[derive(Debug, Serialize)]
pub struct Start {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
    /// Did the upload give the start (latitude and longitude)? Else the above are defaults.
    pub given: bool,
}

#[derive(Debug, Serialize)]
pub struct Session {
    pub id: String,
    pub name: Option<String>,
    pub device: Option<String>,
    /// `queued`, `running`, `done` or `failed`.
    pub status: String,
    /// Why a failed session failed.
    pub error: Option<String>,
    /// Times queued: 1 for the upload, one more per reprocess.
    pub runs: i64,
    /// Every walk setting the job runs with, named like the query parameters.
    pub settings: Value,
    pub start: Start,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// What `pednav process --json` prints for the same file and settings; `null` until done.
    pub metrics: Value,
}

impl TryFrom<SessionRecord> for Session {
    type Error = ApiError;
    fn try_from(r: SessionRecord) -> Result<Self, ApiError> {
        let parse = |s: &str| serde_json::from_str::<Value>(s).map_err(ApiError::internal);
        Ok(Self {
            settings: parse(&r.settings)?,
            metrics: match &r.metrics {
                Some(m) => parse(m)?,
                None => Value::Null,
            },
            id: r.id,
            name: r.name,
            device: r.device,
            status: r.status.as_str().to_string(),
            error: r.error,
            runs: r.runs,
            start: Start {
                latitude_deg: r.latitude_deg,
                longitude_deg: r.longitude_deg,
                height_m: r.height_m,
                given: super::track::has_start_point(&r.params),
            },
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
        })
    }
}

#[derive(Debug, Serialize)]
pub struct SessionList {
    pub sessions: Vec<Session>,
    /// Pass as `cursor` for the next page; `null` on the last.
    pub next_cursor: Option<String>,
}

/// One trajectory point: local NED from the start [m] and WGS84.
#[derive(Debug, Serialize)]
pub struct Point {
    pub t: f64,
    pub north: f64,
    pub east: f64,
    pub down: f64,
    pub lat: f64,
    pub lon: f64,
    pub height: f64,
}
