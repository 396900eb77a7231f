//! Live sessions' records: created by a device's `start`, fed batch by batch, ended with a
//! job like any other session. A batch is acknowledged only once its insert has committed.
//! The batches stay: they are the session's upload (`upload` and `/raw` read them as a CSV),
//! so ending a walk writes no sample again. (Walks ended before this kept a copy in
//! `uploads`, which is read first.)

use super::{Result, StoreError};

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
/// order, `stored` holding the (session, seq) that went in.
pub(super) fn fenced_results(batches: &[NewBatch], stored: &[(String, i64)]) -> Vec<Result<()>> {
    batches
        .iter()
        .map(|b| {
            if stored
                .iter()
                .any(|(id, seq)| *id == b.session_id && *seq == b.seq)
            {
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

/// A live session's upload: its stored batches as a canonical CSV in the units `start`
/// declared (numbers written as the shortest text that reads back the same); `None` for
/// a session without batches (an upload's, or a walk that got none).
pub(super) async fn csv(batches: Vec<(i64, Vec<u8>)>) -> Result<Option<Vec<u8>>> {
    if batches.is_empty() {
        return Ok(None);
    }
    // An hour's walk is 720,000 rows to format: not on the runtime's threads.
    let csv = tokio::task::spawn_blocking(move || {
        use std::fmt::Write;
        let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
        for (_, blob) in batches {
            for r in decode(&blob) {
                let _ = writeln!(
                    csv,
                    "{},{},{},{},{},{},{}",
                    r[0], r[1], r[2], r[3], r[4], r[5], r[6]
                );
            }
        }
        csv.into_bytes()
    })
    .await
    .map_err(|e| StoreError::Other(e.to_string().into()))?;
    Ok(Some(csv))
}

/// Values per stored sample: t, ax, ay, az, gx, gy, gz.
const ROW: usize = 7;

/// Rows as little-endian f64 septuples, as `live_batches.samples` holds them.
pub fn encode(rows: &[[f64; ROW]]) -> Vec<u8> {
    rows.iter()
        .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

pub fn decode(blob: &[u8]) -> Vec<[f64; ROW]> {
    blob.chunks_exact(8 * ROW)
        .map(|c| {
            let mut row = [0.0; ROW];
            for (v, b) in row.iter_mut().zip(c.chunks_exact(8)) {
                let mut a = [0u8; 8];
                a.copy_from_slice(b);
                *v = f64::from_le_bytes(a);
            }
            row
        })
        .collect()
}
