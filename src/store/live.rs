//! Live sessions' records: created by a device's `start`, fed batch by batch, ended with a
//! job like any other session. A batch is acknowledged only once its insert has committed.
//! The batches stay: they are the session's upload, read by its job as rows and by `/raw` as a
//! CSV rendered when asked, so ending a walk writes no sample again. (Walks ended before this
//! kept a copy in `uploads`, which is read first.)

use super::{Result, StoreError};
use ingest::Row;

/// A node of the service, as a live walk's lease names it: its id (random, per process) and
/// the URL it is reached at (`serve --public-url`), where watch tickets point.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Node {
    pub id: String,
    pub url: String,
}

/// Who holds a live walk (`live_leases`): a node, until `expires_ms` (Unix ms) unless it
/// heartbeats. `epoch` grows at each takeover; batches are stored only under the current one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveLease {
    pub node: Node,
    pub epoch: i64,
    pub expires_ms: i64,
}

impl LiveLease {
    /// Is it still held at `now_ms`?
    pub fn live_at(&self, now_ms: i64) -> bool {
        self.expires_ms > now_ms
    }
}

/// What a takeover of a live walk gives: the lease's new epoch, and the lease it replaced
/// (`None` for a walk no node held, as one started before leases).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Takeover {
    pub epoch: i64,
    pub before: Option<LiveLease>,
}

/// One batch for the live batch writer: whose, its number and samples, and the epoch of the
/// lease it was taken under. It is stored only while that epoch is the walk's (checked in the
/// transaction that stores it); otherwise it fails with [`super::StoreError::Conflict`].
#[derive(Debug, Clone)]
pub struct NewBatch {
    pub session_id: String,
    pub seq: i64,
    pub samples: Vec<u8>,
    pub epoch: i64,
}

/// The conflict a batch (or an end) of a walk fails with once another holder has it.
pub const NOT_HELD: &str = "this node no longer holds the live walk (another took it over)";

/// A live walk's batches that a fenced insert did not store: each gets its own result, in
/// order, `stored` holding the (session, seq) that went in. A set, not a search of `stored`
/// for each batch: a group of 500 batches was 250,000 comparisons of ids.
pub(super) fn fenced_results(batches: &[NewBatch], stored: &[(String, i64)]) -> Vec<Result<()>> {
    let stored: std::collections::HashSet<(&str, i64)> =
        stored.iter().map(|(id, seq)| (id.as_str(), *seq)).collect();
    batches
        .iter()
        .map(|b| {
            if stored.contains(&(b.session_id.as_str(), b.seq)) {
                Ok(())
            } else {
                Err(StoreError::Conflict(NOT_HELD.into()))
            }
        })
        .collect()
}

/// A watch ticket's hash as stored (the ticket itself is a secret, as a key is).
pub fn ticket_hash(ticket: &str) -> String {
    super::keys::hash(ticket)
}

/// What a live session starts with (as an upload's [`super::NewSession`], without a body).
#[derive(Debug, Clone)]
pub struct NewLive {
    pub owner_key_id: i64,
    pub name: Option<String>,
    pub device: Option<String>,
    pub settings: String,
    pub params: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub height_m: f64,
    /// The node that starts it, which holds its lease (epoch 1) for `lease` to begin with.
    pub holder: Node,
    pub lease: std::time::Duration,
}

/// A live session's stored batches in order: `(seq, samples)`, the samples as [`encode`]
/// writes them. They are its upload: the job reads them as rows ([`rows`]), and `/raw`
/// renders them as CSV ([`write_csv`]) when asked.
pub type Batches = Vec<(i64, Vec<u8>)>;

/// A walk's batches, or `NotFound` if it has none (an upload's session, or a walk that got
/// no batch): there is nothing to read.
pub(super) fn nonempty(batches: Batches) -> super::Result<Batches> {
    if batches.is_empty() {
        return Err(super::StoreError::NotFound);
    }
    Ok(batches)
}

/// Append `blob`'s rows to `out` as lines of the canonical CSV (ingest's own row writer), in
/// the units `start` declared, each number as the shortest text that reads back the same
/// (what `/raw` of a live walk has always given, after the canonical header).
pub fn write_csv(blob: &[u8], out: &mut Vec<u8>) {
    for r in rows_of(blob) {
        // The row's values as they are: no unit is converted here.
        let s = nav::imu::ImuSample::new(r[0], [r[1], r[2], r[3]], [r[4], r[5], r[6]]);
        // Writing to a Vec cannot fail.
        let _ = ingest::write_canonical_csv_row(&mut *out, &s);
    }
}

/// A whole walk's CSV, header first: [`write_csv`] over every batch.
pub fn csv(batches: &[(i64, Vec<u8>)]) -> Vec<u8> {
    let mut out = Vec::new();
    // Writing to a Vec cannot fail.
    let _ = ingest::write_canonical_csv_header(&mut out);
    for (_, blob) in batches {
        write_csv(blob, &mut out);
    }
    out
}

/// Values per stored sample: t, ax, ay, az, gx, gy, gz.
const ROW: usize = 7;
/// Bytes per stored sample.
const ROW_BYTES: usize = 8 * ROW;

/// Rows as little-endian f64 septuples, as a stored batch holds them (`samples` of SQLite's
/// `live_batch_log`, of Postgres' `live_batches`): the [`Row`]'s own binary form, in the units
/// its walk declared (every walk stored so far has this layout).
pub fn encode(rows: &[Row]) -> Vec<u8> {
    let mut out = Vec::with_capacity(rows.len() * ROW_BYTES);
    for r in rows {
        for v in r {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// The row at the start of `c` (at least [`ROW_BYTES`] long).
fn row(c: &[u8]) -> Row {
    let mut row = [0.0; ROW];
    for (v, b) in row.iter_mut().zip(c.chunks_exact(8)) {
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        *v = f64::from_le_bytes(a);
    }
    row
}

/// The rows of `blob` as they are read (a trailing partial row, which [`encode`] never
/// writes, is left out).
pub fn rows_of(blob: &[u8]) -> impl Iterator<Item = Row> + '_ {
    blob.chunks_exact(ROW_BYTES).map(row)
}

pub fn decode(blob: &[u8]) -> Vec<Row> {
    rows_of(blob).collect()
}

/// Every row of `batches`, in order, owning them: what a job feeds its reader.
pub fn rows(batches: Batches) -> impl Iterator<Item = Row> + Send + 'static {
    batches.into_iter().flat_map(|(_, blob)| {
        let n = blob.len() / ROW_BYTES;
        (0..n).map(move |i| row(&blob[i * ROW_BYTES..]))
    })
}
