//! Time as the algorithms see it: a [`Clock`] the caller injects.
//!
//! Algorithms (follower, filters, watchdogs) never read the system clock themselves, so tests
//! replay them deterministically with a [`ManualClock`]. Processes use [`MonotonicClock`], whose
//! nanoseconds are `CLOCK_MONOTONIC` — the same timeline in every process on the host, which is
//! what IPC payload timestamps are stamped with.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// A source of monotonic time in nanoseconds.
pub trait Clock: Send + Sync {
    /// Now, ns on a monotonic timeline.
    fn now_ns(&self) -> u64;

    /// Seconds elapsed since `earlier_ns` (0 if `earlier_ns` is in the future).
    fn seconds_since(&self, earlier_ns: u64) -> f64 {
        self.now_ns().saturating_sub(earlier_ns) as f64 * 1e-9
    }
}

/// The host's `CLOCK_MONOTONIC`, shared by all processes.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_now_ns()
    }
}

/// `CLOCK_MONOTONIC` in nanoseconds (the timeline of every IPC timestamp).
pub fn monotonic_now_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

/// The wall clock (`CLOCK_REALTIME`) in microseconds since the Unix epoch (0 before 1970). Used
/// only where the robot file says the wall clock is trusted (`network.clock`).
pub fn unix_now_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// A clock that moves only when told to (tests, replays, simulations).
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: AtomicU64,
}

impl ManualClock {
    /// A clock reading `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self { now_ns: AtomicU64::new(start_ns) }
    }

    /// Moves the clock forward.
    pub fn advance(&self, d: Duration) {
        self.now_ns.fetch_add(d.as_nanos() as u64, Ordering::SeqCst);
    }

    /// Sets the clock.
    pub fn set_ns(&self, ns: u64) {
        self.now_ns.store(ns, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_advances_and_manual_clock_obeys() {
        let a = MonotonicClock.now_ns();
        std::thread::sleep(Duration::from_millis(2));
        let b = MonotonicClock.now_ns();
        assert!(a > 0 && b > a, "{a} {b}");
        let m = ManualClock::new(5);
        m.advance(Duration::from_nanos(10));
        assert_eq!(m.now_ns(), 15);
        assert!((m.seconds_since(5) - 1e-8).abs() < 1e-15);
    }
}
