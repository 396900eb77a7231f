//! Live sessions' records: created by a device's `start`, fed batch by batch, ended with a
//! job like any other session. A batch is acknowledged only once its insert has committed.
//! The batches stay: they are the session's upload (`upload` and `/raw` read them as a CSV),
//! so ending a walk writes no sample again. (Walks ended before this kept a copy in
//! `uploads`, which is read first.)

use super::{Result, StoreError};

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
