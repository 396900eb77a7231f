//! The room left in a SQLite database ([`super::super::Room`]): pages under its cap
//! (`max_page_count`, `serve --max-db-mib`) and free pages, and the disk's free space.

use super::SqliteStore;
use crate::store::{Room, Unwritable};

/// Room from SQLite's page counts: pages left under `max_page_count` plus free pages.
fn cap_room(page_size: i64, page_count: i64, freelist: i64, max_page_count: i64) -> u64 {
    let left = max_page_count.saturating_sub(page_count).max(0);
    (left.saturating_add(freelist.max(0)) as u64).saturating_mul(page_size.max(0) as u64)
}

impl SqliteStore {
    /// The room left, measured now. `max_page_count` is each connection's setting; every
    /// connection of the pool is opened with the same one (`SqliteStore::open`).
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
        let cap = match self.max_bytes {
            // The cap is shared with the upload files (`files`), whose bytes SQLite's page
            // counts do not see.
            Some(max) => max.saturating_sub(
                (page_count.saturating_sub(freelist).max(0) as u64)
                    .saturating_mul(page_size.max(0) as u64)
                    .saturating_add(self.files.bytes()),
            ),
            None => cap_room(page_size, page_count, freelist, max_page_count),
        };
        Ok(Room {
            cap,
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
}
