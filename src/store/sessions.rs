//! Sessions (one uploaded walk each), their raw uploads and their results: the records both
//! backends read and write.

use super::{Result, Staged, hex, random_bytes};

/// Where a session is in its life, as the API shows it. (A job's state is [`JobState`]:
/// a live walk under way has a status but no job.)
///
/// [`JobState`]: super::JobState
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionStatus {
    /// A live walk under way: its device is streaming it (no job yet).
    Live,
    Queued,
    Running,
    Done,
    Failed,
}

impl SessionStatus {
    pub const ALL: [SessionStatus; 5] = [
        SessionStatus::Live,
        SessionStatus::Queued,
        SessionStatus::Running,
        SessionStatus::Done,
        SessionStatus::Failed,
    ];

    /// Its name in the API (and in the store's `status` column, `live` aside: see
    /// [`STATUS`]).
    pub fn as_str(self) -> &'static str {
        match self {
            SessionStatus::Live => "live",
            SessionStatus::Queued => "queued",
            SessionStatus::Running => "running",
            SessionStatus::Done => "done",
            SessionStatus::Failed => "failed",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        SessionStatus::ALL.into_iter().find(|v| v.as_str() == s)
    }
}

/// A session's status as the API shows it, in SQL both backends run. The table keeps a live
/// walk under way as `running` (SQLite's CHECK constraint predates live walks); it is `live`
/// until its walk ends and its job is queued, which is what tells it from a job being run.
pub(super) const STATUS: &str = "CASE WHEN live = 1 AND status = 'running' AND NOT EXISTS \
    (SELECT 1 FROM jobs j WHERE j.session_id = sessions.id) THEN 'live' ELSE status END";

/// An upload's body: already in chunks (as the API streams it), or bytes to store so.
#[derive(Debug)]
pub enum UploadBody {
    Staged(Box<Staged>),
    Bytes(Vec<u8>),
}

impl From<Vec<u8>> for UploadBody {
    fn from(b: Vec<u8>) -> Self {
        UploadBody::Bytes(b)
    }
}

/// A stored upload's body, as `/raw` reads it.
#[derive(Debug)]
pub enum Raw {
    /// Stored whole (before migration 0005).
    Whole(Vec<u8>),
    /// In chunks: read them with [`super::Backend::blob_chunk`].
    Chunks { blob: i64, size: u64 },
    /// A live walk's batches, as samples: `/raw` renders them as CSV
    /// ([`super::live::write_csv`]).
    Live(super::live::Batches),
}

/// What a session's job reads: an upload's file, or a live walk's batches.
#[derive(Debug)]
pub enum Upload {
    /// The file as uploaded, and its reference track if one came with it.
    File {
        body: Vec<u8>,
        reference: Option<Vec<u8>>,
    },
    /// A live walk's stored batches, in order (never empty).
    Live(super::live::Batches),
}

impl Upload {
    /// The uploaded file and its reference track; `None` for a live walk's batches.
    pub fn file(self) -> Option<(Vec<u8>, Option<Vec<u8>>)> {
        match self {
            Upload::File { body, reference } => Some((body, reference)),
            Upload::Live(_) => None,
        }
    }
}

/// What an upload brings, its body aside ([`UploadBody`]).
#[derive(Debug)]
pub struct NewSession {
    pub owner_key_id: i64,
    pub name: Option<String>,
    pub device: Option<String>,
    /// The processing settings as given, a JSON object.
    pub settings: String,
    /// The settings as given (JSON object of strings), for a reprocess to start from.
    pub params: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
    /// A reference track uploaded with the walk.
    pub reference: Option<Vec<u8>>,
    /// The `Idempotency-Key` and the hash of the request it came with.
    pub idempotency: Option<Idempotency>,
}

/// An upload's `Idempotency-Key` (unique per owner) and a hash of everything it carried.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Idempotency {
    pub key: String,
    pub request_hash: String,
}

/// What [`super::Store::create_session`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Created {
    /// A new session, with its upload and its job.
    New(SessionRecord),
    /// The same `Idempotency-Key` and the same request came before: that session, as it is now.
    Replayed(SessionRecord),
    /// The key came before with a different request (session `id`); nothing was stored.
    KeyReused { id: String },
}

/// New settings for a session being processed again.
#[derive(Debug, Clone)]
pub struct Reprocess {
    pub name: Option<String>,
    pub device: Option<String>,
    pub settings: String,
    pub params: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
}

/// A stored session, without its upload and results.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionRecord {
    pub id: String,
    pub name: Option<String>,
    pub device: Option<String>,
    pub settings: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
    pub status: SessionStatus,
    pub error: Option<String>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    /// JSON, once done.
    pub metrics: Option<String>,
    /// Times queued: 1 for the upload, one more per reprocess.
    pub runs: i64,
    /// The upload's settings as given (JSON object of strings).
    pub params: String,
}

/// A [`SessionRecord`] as the [`COLUMNS`] read it, with its status as text: the one place
/// the text becomes a [`SessionStatus`].
#[derive(Debug, sqlx::FromRow)]
pub(super) struct SessionRow {
    id: String,
    name: Option<String>,
    device: Option<String>,
    settings: String,
    latitude_deg: f64,
    longitude_deg: f64,
    height_m: f64,
    status: String,
    error: Option<String>,
    created_at: String,
    started_at: Option<String>,
    finished_at: Option<String>,
    metrics: Option<String>,
    runs: i64,
    params: String,
}

impl TryFrom<SessionRow> for SessionRecord {
    type Error = super::StoreError;
    fn try_from(r: SessionRow) -> Result<Self> {
        let status = SessionStatus::parse(&r.status).ok_or_else(|| {
            super::StoreError::Other(
                format!("session {}: unknown status {:?} stored", r.id, r.status).into(),
            )
        })?;
        Ok(SessionRecord {
            id: r.id,
            name: r.name,
            device: r.device,
            settings: r.settings,
            latitude_deg: r.latitude_deg,
            longitude_deg: r.longitude_deg,
            height_m: r.height_m,
            status,
            error: r.error,
            created_at: r.created_at,
            started_at: r.started_at,
            finished_at: r.finished_at,
            metrics: r.metrics,
            runs: r.runs,
            params: r.params,
        })
    }
}

/// Rows read as records.
pub(super) fn records(rows: Vec<SessionRow>) -> Result<Vec<SessionRecord>> {
    rows.into_iter().map(SessionRecord::try_from).collect()
}

/// Which of an owner's sessions to list.
#[derive(Debug, Clone, Default)]
pub struct SessionFilter {
    pub status: Option<SessionStatus>,
    /// Only sessions with exactly this device or name.
    pub device: Option<String>,
    pub name: Option<String>,
    /// Only sessions older than this id (the previous page's last).
    pub before: Option<String>,
    /// Only sessions created at or after this time, and before this one [Unix ms].
    pub created_after_ms: Option<i64>,
    pub created_before_ms: Option<i64>,
    pub limit: u32,
}

/// Time-ordered unique id: 12 hex digits of Unix milliseconds (sorts as text until the year
/// 10889), then 64 random bits so two uploads in the same millisecond do not collide.
pub(super) fn new_id(now_ms: i64) -> Result<String> {
    Ok(format!(
        "{}{}",
        id_prefix(now_ms),
        hex(&random_bytes::<8>()?)
    ))
}

/// The id prefix of time `ms`: every session created at `ms` or later has an id `>=` it, every
/// one created before has an id `<` it. So a time range is an id range, on the primary key.
pub(super) fn id_prefix(ms: i64) -> String {
    format!("{:012x}", ms.clamp(0, 0xffff_ffff_ffff))
}

/// The columns of a [`SessionRow`], `status` as the API shows it ([`STATUS`]).
pub(super) static COLUMNS: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    format!(
        "id, name, device, settings, latitude_deg, longitude_deg, height_m, {STATUS} AS status, \
         error, created_at, started_at, finished_at, metrics, runs, params"
    )
});
