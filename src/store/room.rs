//! How much more the database can hold: `/healthz`'s answer to "is the database full?"
//! (issue 14). A write probe alone cannot tell: its own row is rewritten in place, or takes
//! back the page it freed a second ago, so it succeeds on a database with no room for one more
//! upload chunk. The room is counted instead, from SQLite's own figures and the disk's.

use super::{CHUNK, Store, Unwritable};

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

/// Room from SQLite's page counts: pages left under `max_page_count` plus free pages.
fn cap_room(page_size: i64, page_count: i64, freelist: i64, max_page_count: i64) -> u64 {
    let left = max_page_count.saturating_sub(page_count).max(0);
    (left.saturating_add(freelist.max(0)) as u64).saturating_mul(page_size.max(0) as u64)
}

impl Store {
    /// The room left, measured now. `max_page_count` is each connection's setting; every
    /// connection of the pool is opened with the same one (`Store::open_capped`).
    pub async fn room(&self) -> Result<Room, Unwritable> {
        let mut conn = self
            .pool
            .acquire()
            .await
            .map_err(|e| Unwritable::from(&e))?;
        // One statement, so that the four figures are of one moment.
        let (page_size, page_count, freelist, max_page_count): (i64, i64, i64, i64) =
            sqlx::query_as(
                "SELECT page_size, page_count, freelist_count, max_page_count \
                 FROM pragma_page_size, pragma_page_count, pragma_freelist_count, \
                 pragma_max_page_count",
            )
            .fetch_one(&mut *conn)
            .await
            .map_err(|e| Unwritable::from(&e))?;
        drop(conn);
        let free_pages = (freelist.max(0) as u64).saturating_mul(page_size.max(0) as u64);
        Ok(Room {
            cap: cap_room(page_size, page_count, freelist, max_page_count),
            disk: self.disk_free().await.map(|d| d.saturating_add(free_pages)),
        })
    }

    /// Bytes free to this process on the filesystem holding the database.
    #[cfg(target_os = "linux")]
    async fn disk_free(&self) -> Option<u64> {
        let path = self.options.get_filename().to_path_buf();
        tokio::task::spawn_blocking(move || {
            // The directory: the WAL and the journal are created beside the file.
            let dir = path.parent().filter(|p| !p.as_os_str().is_empty())?;
            let s = rustix::fs::statvfs(dir).ok()?;
            Some(s.f_bavail.saturating_mul(s.f_frsize))
        })
        .await
        .ok()
        .flatten()
    }

    #[cfg(not(target_os = "linux"))]
    async fn disk_free(&self) -> Option<u64> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cap_room_counts_pages_left_and_free_pages() {
        assert_eq!(cap_room(4096, 100, 0, 356), 256 * 4096);
        assert_eq!(cap_room(4096, 100, 10, 100), 10 * 4096);
        // A cap below what the file already holds (lowered after it grew): no room but its
        // free pages, never a negative count.
        assert_eq!(cap_room(4096, 200, 3, 100), 3 * 4096);
    }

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
