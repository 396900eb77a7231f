//! How much more the database can hold: `/healthz`'s answer to "is the database full?"
//! (issue 14). A write probe alone cannot tell: its own row is rewritten in place, or takes
//! back the page it freed a second ago, so it succeeds on a database with no room for one more
//! upload chunk. The room is counted instead (`Backend::room`): on SQLite from its own page
//! figures and the disk's; on Postgres the disk is the database server's, out of this
//! process's sight, and a full one shows as a failing write probe (SQLSTATE 53100).

use super::{CHUNK, Unwritable};

/// The least room [bytes] a database that can accept work has: one upload chunk. With less,
/// no upload past its first megabyte can be stored, and a live walk's batches soon fail.
pub const MIN_ROOM: u64 = CHUNK as u64;

/// What the database may still grow by [bytes], and what limits it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Room {
    /// Pages it may still add before `max_page_count` (`serve --max-db-mib`), plus its free
    /// pages, in bytes.
    pub cap: u64,
    /// Bytes free on the disk for this process (statvfs's `f_bavail`), plus the free pages
    /// inside the file; `None` where the platform does not say.
    pub disk: Option<u64>,
}

impl Room {
    /// The tighter of the two limits.
    pub fn bytes(&self) -> u64 {
        self.disk.map_or(self.cap, |d| d.min(self.cap))
    }

    /// Ready, or why the database counts as full.
    pub fn check(&self) -> Result<(), Unwritable> {
        let left = self.bytes();
        if left >= MIN_ROOM {
            return Ok(());
        }
        let limit = if Some(left) == self.disk {
            "on its disk"
        } else {
            "under its size cap (--max-db-mib)"
        };
        Err(Unwritable::Full(format!(
            "{} KiB left {limit}, at least {} KiB needed",
            left >> 10,
            MIN_ROOM >> 10
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_is_the_tighter_limit_and_names_it() {
        let disk_tight = Room {
            cap: 1 << 40,
            disk: Some(4096),
        };
        let e = disk_tight.check().unwrap_err().to_string();
        assert!(e.contains("4 KiB left on its disk"), "{e}");
        assert!(e.contains("full"), "{e}");
        let cap_tight = Room {
            cap: 512 << 10,
            disk: Some(1 << 40),
        };
        let e = cap_tight.check().unwrap_err().to_string();
        assert!(e.contains("512 KiB left under its size cap"), "{e}");
        assert!(
            Room {
                cap: MIN_ROOM,
                disk: None
            }
            .check()
            .is_ok()
        );
    }
}
