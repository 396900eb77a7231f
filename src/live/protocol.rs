//! The `pednav.v1` messages and close codes.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The WebSocket subprotocol both endpoints speak.
pub const SUBPROTOCOL: &str = "pednav.v1";

/// Samples in one batch at most (10 s at 200 Hz).
pub const MAX_BATCH: usize = 2000;
/// Largest message accepted [bytes]: a full batch as JSON with room to spare.
pub const MAX_MESSAGE: usize = 1 << 20;
/// Read buffer per connection [bytes]. tungstenite zero-fills the buffer's whole capacity
/// before every socket read (128 KiB by default), which was 7.6 % of the server's CPU at
/// 200 devices; a batch of 20 is about 2.5 KiB, and a longer frame still grows the buffer
/// to its length.
pub const READ_BUFFER: usize = 8 * 1024;

/// Close codes (RFC 6455 §7.4.2 leaves 4000–4999 to applications).
pub mod close {
    /// The filter refused the walk (a gap longer than it bridges, a diverged state): the
    /// session is `failed` with the reason.
    pub const WALK_FAILED: u16 = 4001;
    /// Another connection resumed this session (on this node, or on another one).
    pub const TAKEN_OVER: u16 = 4003;
    /// A watcher's walk is on another node (or moved there): ask any node for a new ticket,
    /// whose `url` is the node that holds the walk.
    pub const MOVED: u16 = 4004;
    /// A watcher fell too far behind the walk.
    pub const TOO_SLOW: u16 = 4008;
    /// Nothing heard from the peer (not even a pong) for too long.
    pub const IDLE: u16 = 4010;
    /// Too many bad messages in a row.
    pub const TOO_MANY_ERRORS: u16 = 4029;
    /// The server could not store what the device sent (its disk is full, or another
    /// storage fault): not the device's fault. The walk waits for a resume.
    pub const STORAGE_FAULT: u16 = 4507;
    /// The connection's API key was revoked (`pednav keys revoke`).
    pub const REVOKED: u16 = 4401;
}

/// Device → server.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMsg {
    /// Begin a walk with the settings an upload takes.
    Start {
        #[serde(default)]
        settings: Map<String, Value>,
    },
    /// One batch: `[t, ax, ay, az, gx, gy, gz]` rows in the units `start` declared.
    Samples { seq: i64, samples: Vec<Vec<f64>> },
    /// The walk is over. Before any sample it cancels the walk, as `cancel` does (there is
    /// nothing to process). (Braces, not a unit variant: serde's `deny_unknown_fields` does
    /// not reach a tagged unit variant, and `{"type":"end","x":1}` would pass.)
    End {},
    /// Drop the walk: the session fails with "cancelled by its device" (its batches stay, as
    /// `/raw`), nothing is processed, and the connection closes with 1000.
    Cancel {},
    /// Take up a walk after a dropped connection. With `after_t` (the time of the last
    /// position the device received), the positions after it are sent again.
    Resume {
        session_id: String,
        #[serde(default)]
        after_t: Option<f64>,
    },
}

/// Bytes of a binary batch's header (its seq) and of each of its samples.
pub const BINARY_SEQ: usize = 8;
pub const BINARY_SAMPLE: usize = 7 * 8;

/// A batch as a binary frame: `seq` as a little-endian i64, then each sample as seven
/// little-endian f64 (t, ax, ay, az, gx, gy, gz). A third of the JSON's size, and no text to
/// parse into numbers.
pub fn binary_batch(frame: &[u8]) -> Result<(i64, Vec<Vec<f64>>), String> {
    let len = frame.len();
    if len <= BINARY_SEQ || !(len - BINARY_SEQ).is_multiple_of(BINARY_SAMPLE) {
        return Err(format!(
            "binary batch of {len} bytes: a batch is its seq (8 bytes, little-endian i64) and \
             then 56 bytes a sample (seven little-endian f64: t, ax, ay, az, gx, gy, gz)"
        ));
    }
    let (head, body) = frame.split_at(BINARY_SEQ);
    let mut seq = [0u8; 8];
    seq.copy_from_slice(head);
    // The samples are laid out as a stored batch is.
    let rows = crate::store::decode_batch(body)
        .iter()
        .map(|r| r.to_vec())
        .collect();
    Ok((i64::from_le_bytes(seq), rows))
}

/// One position: at every footfall, and ten times a second of walk time while moving.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Position {
    pub t: f64,
    pub north: f64,
    pub east: f64,
    pub down: f64,
    pub lat: f64,
    pub lon: f64,
    pub stationary: bool,
    pub steps: u64,
}

/// Server → device and watchers.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMsg<'a> {
    Started {
        session_id: &'a str,
    },
    /// `dropped`: rows of the batch identical to the one before them, left out as an
    /// upload leaves them out.
    Ack {
        seq: i64,
        dropped: usize,
    },
    Position(Position),
    Ended {
        session_id: &'a str,
    },
    /// The walk was cancelled by its device, or its session deleted: nothing more comes.
    Cancelled {
        session_id: &'a str,
        reason: &'a str,
    },
    Resumed {
        session_id: &'a str,
        last_seq: i64,
    },
    Error {
        detail: &'a str,
    },
}

impl ServerMsg<'_> {
    pub fn text(&self) -> String {
        // These are plain structs of numbers and strings: serialising cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// The query parameter that carries a watch ticket.
pub const TICKET_PARAM: &str = "ticket";
