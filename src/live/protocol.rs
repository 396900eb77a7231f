//! The `pednav.v1` messages and close codes.

use ingest::Row;
use serde::de::{Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::fmt;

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
    Samples { seq: i64, samples: Batch },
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

impl ClientMsg {
    /// A device's text message. A `samples` message is read straight into its batch: the
    /// derive for the tagged enum above first buffers the whole message as a tree of values
    /// (each number boxed, each row a vector of its own) and reads that again, which was 13 %
    /// of the server's CPU at 600 devices. Anything the direct read does not take (another
    /// type, a bad batch) is read as before, so every message means and fails as it did.
    pub fn parse(text: &str) -> Result<Self, serde_json::Error> {
        if let Ok(SamplesMsg { seq, samples, .. }) = serde_json::from_str(text) {
            return Ok(ClientMsg::Samples { seq, samples });
        }
        serde_json::from_str(text)
    }
}

/// A `samples` message and nothing else, as [`ClientMsg::Samples`] reads it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SamplesMsg {
    #[serde(rename = "type")]
    _kind: SamplesType,
    seq: i64,
    samples: Batch,
}

/// The only `type` a [`SamplesMsg`] has.
#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum SamplesType {
    Samples,
}

/// A batch as a device sent it, decoded once (from JSON or a binary frame) into the rows the
/// checks take, the store keeps and the job reads back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    /// Its rows, up to the first without seven values.
    pub rows: Vec<Row>,
    /// How many values that row had, if there is one: the batch is refused there, naming it
    /// (the rows after it are counted, not kept).
    pub misshapen: Option<usize>,
    /// Rows in the batch, every one counted.
    pub len: usize,
}

impl<'de> Deserialize<'de> for Batch {
    /// Straight from the message's arrays into rows: no row is a vector of its own. A value
    /// that is not a number is the same error as before (the parser's, with its position).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Rows;
        impl<'de> Visitor<'de> for Rows {
            type Value = Batch;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a sequence")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Batch, A::Error> {
                let mut batch = Batch::default();
                while let Some(Values { row, n }) = seq.next_element()? {
                    batch.len += 1;
                    if batch.misshapen.is_some() {
                        continue;
                    }
                    if n == row.len() {
                        batch.rows.push(row);
                    } else {
                        batch.misshapen = Some(n);
                    }
                }
                Ok(batch)
            }
        }
        d.deserialize_seq(Rows)
    }
}

/// One row of a JSON batch: its first seven values, and how many it had.
struct Values {
    row: Row,
    n: usize,
}

impl<'de> Deserialize<'de> for Values {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Numbers;
        impl<'de> Visitor<'de> for Numbers {
            type Value = Values;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a sequence")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Values, A::Error> {
                let mut v = Values {
                    row: [0.0; 7],
                    n: 0,
                };
                while let Some(x) = seq.next_element::<f64>()? {
                    if let Some(slot) = v.row.get_mut(v.n) {
                        *slot = x;
                    }
                    v.n += 1;
                }
                Ok(v)
            }
        }
        d.deserialize_seq(Numbers)
    }
}

/// Bytes of a binary batch's header (its seq) and of each of its samples.
pub const BINARY_SEQ: usize = 8;
pub const BINARY_SAMPLE: usize = 7 * 8;

/// A batch as a binary frame: `seq` as a little-endian i64, then each sample as seven
/// little-endian f64 (t, ax, ay, az, gx, gy, gz). A third of the JSON's size, and no text to
/// parse into numbers.
pub fn binary_batch(frame: &[u8]) -> Result<(i64, Batch), String> {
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
    let rows = crate::store::decode_batch(body);
    let batch = Batch {
        len: rows.len(),
        rows,
        misshapen: None,
    };
    Ok((i64::from_le_bytes(seq), batch))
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The message as it was read before a batch decoded straight into rows.
    #[derive(Debug, Deserialize)]
    #[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
    #[allow(dead_code)]
    enum Vectors {
        Samples { seq: i64, samples: Vec<Vec<f64>> },
    }

    fn batch(text: &str) -> Batch {
        match serde_json::from_str(text) {
            Ok(ClientMsg::Samples { samples, .. }) => samples,
            other => panic!("{text}: {other:?}"),
        }
    }

    /// The direct read of a `samples` message gives what the tagged enum gives, and every
    /// other message (or a bad one) is read by the enum itself: same value, same words.
    #[test]
    fn parse_reads_every_message_as_the_tagged_enum_does() {
        for text in [
            r#"{"type":"samples","seq":3,"samples":[[0,1,2,3,4,5,6],[0.005,1e-3,-2.5,3,4,5,6]]}"#,
            r#"{"samples":[[0,1,2,3,4,5,6]],"seq":1,"type":"samples"}"#,
            r#"{"type":"samples","seq":1,"samples":[[0,1,2,3,4,5,6],[7,8,9]]}"#,
            r#"{"type":"samples","seq":1,"samples":[]}"#,
            r#"{"type":"samples","seq":1,"seq":2,"samples":[]}"#,
            r#"{"type":"samples","seq":1.5,"samples":[]}"#,
            r#"{"type":"samples","seq":1,"samples":[],"extra":1}"#,
            r#"{"type":"samples","samples":[]}"#,
            r#"{"type":"samples","seq":1,"samples":[[1,2],[true]]}"#,
            r#"{"type":"samples","seq":1,"samples":[[1,2]"#,
            r#"{"type":"start","settings":{"accel_unit":"g"}}"#,
            r#"{"type":"end"}"#,
            r#"{"type":"end","x":1}"#,
            r#"{"type":"resume","session_id":"s","after_t":1.5}"#,
            r#"{"type":"nope"}"#,
            r#"[1,2]"#,
            "",
        ] {
            let direct = ClientMsg::parse(text).map_err(|e| e.to_string());
            let tagged = serde_json::from_str::<ClientMsg>(text).map_err(|e| e.to_string());
            assert_eq!(format!("{direct:?}"), format!("{tagged:?}"), "{text}");
        }
    }

    #[test]
    fn a_batch_decodes_into_rows_and_is_refused_in_the_same_words_as_vectors_were() {
        let b = batch(r#"{"type":"samples","seq":1,"samples":[[0,1,2,3,4,5,6],[7,8,9]]}"#);
        assert_eq!(b.rows, [[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]);
        assert_eq!((b.misshapen, b.len), (Some(3), 2));
        // A long row is misshapen too; the rows after the first are counted, not kept.
        let b = batch(r#"{"type":"samples","seq":1,"samples":[[0,1,2,3,4,5,6,7],[1],[]]}"#);
        assert_eq!((b.rows.len(), b.misshapen, b.len), (0, Some(8), 3));
        let b = batch(r#"{"type":"samples","seq":1,"samples":[]}"#);
        assert_eq!((b.rows.len(), b.misshapen, b.len), (0, None, 0));
        for text in [
            r#"{"type":"samples","seq":1,"samples":5}"#,
            r#"{"type":"samples","seq":1,"samples":[5]}"#,
            r#"{"type":"samples","seq":1,"samples":[["a",0,0,0,0,0,0]]}"#,
            r#"{"type":"samples","seq":1,"samples":[[0,0,0,0,0,0,null]]}"#,
            r#"{"type":"samples","seq":1,"samples":{"a":[1]}}"#,
            r#"{"type":"samples","seq":1,"samples":[[1,2],[true]]}"#,
            r#"{"type":"samples","seq":1,"samples":[[1,2]"#,
        ] {
            let before = serde_json::from_str::<Vectors>(text).expect_err(text);
            let now = serde_json::from_str::<ClientMsg>(text).expect_err(text);
            assert_eq!(now.to_string(), before.to_string(), "{text}");
        }
    }
}
