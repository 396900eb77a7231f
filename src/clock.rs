//! The service's one source of wall-clock time: what the store stamps rows with, and what job
//! leases, live walks' owner leases and watch tickets expire by. The system's clock by default;
//! a [`ManualClock`] that a test moves by hand, so that no test sleeps to pass a lease or to
//! keep two time stamps apart. (Timers that pace work, such as heartbeats and pings, run on
//! tokio's clock: they say how often, this says what time it is.)

use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// What time it is, in Unix milliseconds. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct Clock(Option<ManualClock>);

impl Clock {
    /// The system's clock.
    pub fn system() -> Self {
        Self(None)
    }

    /// Now, in milliseconds since the Unix epoch.
    pub fn now_ms(&self) -> i64 {
        match &self.0 {
            None => system_ms(),
            Some(m) => m.now_ms(),
        }
    }

    /// Is it a manual clock (a test's)?
    pub fn is_manual(&self) -> bool {
        self.0.is_some()
    }

    /// The manual clock it is, if it is one: for a test holding only the store to move it.
    pub fn manual(&self) -> Option<&ManualClock> {
        self.0.as_ref()
    }
}

impl From<ManualClock> for Clock {
    fn from(m: ManualClock) -> Self {
        Self(Some(m))
    }
}

/// A clock that stands still until it is moved: a test's. Clones share one time.
#[derive(Debug, Clone)]
pub struct ManualClock(Arc<AtomicI64>);

impl ManualClock {
    /// A clock standing at the system's time now (so that stamps read as plausible dates).
    pub fn new() -> Self {
        Self::at(system_ms())
    }

    /// A clock standing at `ms` (Unix milliseconds).
    pub fn at(ms: i64) -> Self {
        Self(Arc::new(AtomicI64::new(ms)))
    }

    pub fn now_ms(&self) -> i64 {
        self.0.load(Ordering::SeqCst)
    }

    /// Move the clock on by `by` (whole milliseconds; at least one if `by` is not zero, so
    /// that a step always separates two stamps).
    pub fn advance(&self, by: Duration) {
        let ms = i64::try_from(by.as_millis()).unwrap_or(i64::MAX);
        let ms = if ms == 0 && !by.is_zero() { 1 } else { ms };
        self.0.fetch_add(ms, Ordering::SeqCst);
    }

    /// The same clock, as the service takes it.
    pub fn clock(&self) -> Clock {
        Clock::from(self.clone())
    }
}

impl Default for ManualClock {
    fn default() -> Self {
        Self::new()
    }
}

fn system_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manual_clock_moves_only_when_moved_and_clones_share_it() {
        let m = ManualClock::at(1_000);
        let c = m.clock();
        assert_eq!(c.now_ms(), 1_000);
        assert!(c.is_manual());
        m.advance(Duration::from_secs(2));
        assert_eq!(c.now_ms(), 3_000);
        m.advance(Duration::from_micros(10));
        assert_eq!(
            c.now_ms(),
            3_001,
            "a step below a millisecond still moves it"
        );
        assert!(!Clock::system().is_manual());
        assert!(Clock::system().now_ms() > 1_700_000_000_000);
    }
}
