//! Sequence numbers: the sender's counter and the receiver's replay guard.
//!
//! The guard refuses a frame whose sequence number is not above the last one accepted from
//! its sender. Three rules keep it from being turned against honest senders:
//!
//! * **A ceiling.** A number above the ceiling the receiver passes (at most
//!   [`MAX_SEQUENCE`], and with a trusted clock the receiver's Unix time in microseconds plus
//!   its allowed skew) is refused as [`FrameError::SequenceAhead`] and not recorded, so one
//!   frame numbered `u64::MAX` cannot lock a sender out.
//! * **Safe eviction.** The guard tracks at most `capacity` senders. When a new sender arrives
//!   at a full table, the least recently accepted sender is forgotten and its last number
//!   raises the guard's *floor*: every sender the guard does not know must start above the
//!   floor. A forgotten sender's recorded frames therefore stay refused, and filling the table
//!   cannot lock new senders out (an honest new session starts at the current time in
//!   microseconds, above any number used before).
//! * **Persistence.** [`ReplayGuard::entries`], [`ReplayGuard::floor`] and
//!   [`ReplayGuard::restore`] let the receiver keep the guard on disk so that a restart does
//!   not forget what was accepted (the robot's gateway writes it before it accepts a frame).

use alloc::collections::BTreeMap;

use super::FrameError;

/// Who sent a frame: a planner instance or a robot. Chosen by configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SenderId(pub u32);

/// The largest sequence number any receiver accepts (2^62: the year 148,000 as Unix
/// microseconds), so that the guard's floor and every sender's last number can always grow.
pub const MAX_SEQUENCE: u64 = 1 << 62;

/// A sender's strictly increasing sequence numbers.
#[derive(Debug, Clone)]
pub struct SequenceCounter {
    sender: SenderId,
    next: u64,
}

impl SequenceCounter {
    /// A counter whose first number is `first`.
    pub fn new(sender: SenderId, first: u64) -> Self {
        Self { sender, next: first }
    }

    /// A counter starting at the current Unix time in microseconds, so that a restarted sender
    /// continues above any number its previous session used (as long as the clock does not go
    /// backwards).
    #[cfg(feature = "std")]
    pub fn starting_now(sender: SenderId) -> Self {
        let micros = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(1);
        Self::new(sender, micros.max(1))
    }

    /// The sender id.
    pub fn sender(&self) -> SenderId {
        self.sender
    }

    /// The number the next frame will carry.
    pub fn peek(&self) -> u64 {
        self.next
    }

    /// Takes the next number. Saturates at `u64::MAX` (which the receiver then refuses).
    pub fn take(&mut self) -> u64 {
        let n = self.next;
        self.next = self.next.saturating_add(1);
        n
    }

    /// Moves the counter to just above `last` if it is not above it already: what a sender
    /// does when the receiver, in an authenticated refusal, says it has accepted `last`
    /// (e.g. after this sender's clock was set back). Returns whether the counter moved.
    pub fn resync_above(&mut self, last: u64) -> bool {
        if self.next <= last {
            self.next = last.saturating_add(1);
            true
        } else {
            false
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Entry {
    last: u64,
    /// The guard's acceptance count when this sender was last accepted (for eviction).
    touched: u64,
}

/// The receiver's memory of the last sequence number accepted from each sender.
///
/// Bounded: it tracks at most `capacity` senders; see the [module docs](self) for eviction,
/// the floor and the ceiling.
#[derive(Debug, Clone)]
pub struct ReplayGuard {
    senders: BTreeMap<u32, Entry>,
    capacity: usize,
    floor: u64,
    accepted: u64,
}

impl Default for ReplayGuard {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplayGuard {
    /// Default number of senders tracked.
    pub const DEFAULT_CAPACITY: usize = 256;

    /// An empty guard with the default capacity.
    pub fn new() -> Self {
        Self::with_capacity(Self::DEFAULT_CAPACITY)
    }

    /// An empty guard tracking at most `capacity` senders (at least one).
    pub fn with_capacity(capacity: usize) -> Self {
        Self { senders: BTreeMap::new(), capacity: capacity.max(1), floor: 0, accepted: 0 }
    }

    /// Pre-loads the last accepted sequence of a sender (e.g. restored from disk after a restart).
    /// Numbers above [`MAX_SEQUENCE`] are clamped to it.
    pub fn remember(&mut self, sender: SenderId, last: u64) {
        let last = last.min(MAX_SEQUENCE);
        match self.senders.get_mut(&sender.0) {
            Some(e) => e.last = e.last.max(last),
            None => self.insert(sender.0, last),
        }
    }

    /// Restores a saved guard: its floor and its senders' last numbers.
    pub fn restore(&mut self, floor: u64, entries: impl IntoIterator<Item = (SenderId, u64)>) {
        self.floor = self.floor.max(floor.min(MAX_SEQUENCE));
        for (sender, last) in entries {
            self.remember(sender, last);
        }
    }

    /// The last sequence accepted from `sender`.
    pub fn last(&self, sender: SenderId) -> Option<u64> {
        self.senders.get(&sender.0).map(|e| e.last)
    }

    /// The number every unknown sender must start above (raised by evictions).
    pub fn floor(&self) -> u64 {
        self.floor
    }

    /// Every tracked sender and its last accepted number, in sender order.
    pub fn entries(&self) -> impl Iterator<Item = (SenderId, u64)> + '_ {
        self.senders.iter().map(|(s, e)| (SenderId(*s), e.last))
    }

    /// Number of senders tracked.
    pub fn len(&self) -> usize {
        self.senders.len()
    }

    /// Whether no sender is tracked.
    pub fn is_empty(&self) -> bool {
        self.senders.is_empty()
    }

    /// Checks `seq` from `sender` without recording it: above the sender's last number (or,
    /// for a sender the guard does not know, above the floor), and at most `ceiling` (itself
    /// capped at [`MAX_SEQUENCE`]).
    pub fn check(&self, sender: SenderId, seq: u64, ceiling: u64) -> Result<(), FrameError> {
        let max = ceiling.min(MAX_SEQUENCE);
        if seq > max {
            return Err(FrameError::SequenceAhead { sender: sender.0, got: seq, max });
        }
        let last = self.senders.get(&sender.0).map_or(self.floor, |e| e.last);
        if seq <= last {
            return Err(FrameError::Replay { sender: sender.0, last, got: seq });
        }
        Ok(())
    }

    /// Records `seq` as accepted from `sender` (after [`check`](Self::check) passed). A new
    /// sender at a full table evicts the least recently accepted one, raising the floor.
    pub fn record(&mut self, sender: SenderId, seq: u64) {
        let seq = seq.min(MAX_SEQUENCE);
        self.accepted += 1;
        let touched = self.accepted;
        if let Some(e) = self.senders.get_mut(&sender.0) {
            e.last = e.last.max(seq);
            e.touched = touched;
            return;
        }
        self.insert(sender.0, seq);
    }

    fn insert(&mut self, sender: u32, last: u64) {
        if self.senders.len() >= self.capacity {
            let oldest = self.senders.iter().min_by_key(|(_, e)| e.touched).map(|(s, e)| (*s, e.last));
            if let Some((s, l)) = oldest {
                self.senders.remove(&s);
                self.floor = self.floor.max(l);
            }
        }
        self.senders.insert(sender, Entry { last, touched: self.accepted });
    }

    /// [`check`](Self::check) with the ceiling [`MAX_SEQUENCE`], then [`record`](Self::record).
    pub fn check_and_record(&mut self, sender: SenderId, seq: u64) -> Result<(), FrameError> {
        self.check(sender, seq, MAX_SEQUENCE)?;
        self.record(sender, seq);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guard_refuses_old_and_equal_sequences_per_sender() {
        let mut g = ReplayGuard::with_capacity(4);
        assert_eq!(g.check_and_record(SenderId(1), 10), Ok(()));
        assert_eq!(
            g.check_and_record(SenderId(1), 10),
            Err(FrameError::Replay { sender: 1, last: 10, got: 10 })
        );
        assert_eq!(
            g.check_and_record(SenderId(1), 9),
            Err(FrameError::Replay { sender: 1, last: 10, got: 9 })
        );
        assert_eq!(g.check_and_record(SenderId(2), 1), Ok(()));
        assert_eq!(g.check_and_record(SenderId(1), 11), Ok(()));
    }

    #[test]
    fn a_frame_above_the_ceiling_is_refused_and_not_recorded() {
        let mut g = ReplayGuard::new();
        assert_eq!(g.check_and_record(SenderId(1), 100), Ok(()));
        assert_eq!(
            g.check_and_record(SenderId(1), u64::MAX),
            Err(FrameError::SequenceAhead { sender: 1, got: u64::MAX, max: MAX_SEQUENCE })
        );
        assert_eq!(g.check(SenderId(1), 5_000, 1_000), Err(FrameError::SequenceAhead { sender: 1, got: 5_000, max: 1_000 }));
        // The honest sender goes on.
        assert_eq!(g.check_and_record(SenderId(1), 101), Ok(()));
        assert_eq!(g.last(SenderId(1)), Some(101));
    }

    #[test]
    fn eviction_forgets_the_oldest_sender_without_reopening_its_replays() {
        let mut g = ReplayGuard::with_capacity(2);
        assert_eq!(g.check_and_record(SenderId(1), 50), Ok(()));
        assert_eq!(g.check_and_record(SenderId(2), 60), Ok(()));
        assert_eq!(g.check_and_record(SenderId(1), 51), Ok(())); // 2 is now the oldest
        // A third sender evicts 2; the floor rises to 2's last number.
        assert_eq!(g.check_and_record(SenderId(3), 70), Ok(()));
        assert_eq!((g.len(), g.last(SenderId(2)), g.floor()), (2, None, 60));
        // 2's recorded frames stay refused; a new session of 2 above the floor is accepted.
        assert_eq!(g.check_and_record(SenderId(2), 60), Err(FrameError::Replay { sender: 2, last: 60, got: 60 }));
        assert_eq!(g.check_and_record(SenderId(2), 61), Ok(()));
        // Filling the table with many senders never locks a fresh sender out.
        for s in 10..300 {
            assert_eq!(g.check_and_record(SenderId(s), 1_000 + u64::from(s)), Ok(()));
        }
        assert_eq!(g.check_and_record(SenderId(9_999), 1_000_000), Ok(()));
    }

    #[test]
    fn restore_keeps_floor_and_senders() {
        let mut a = ReplayGuard::new();
        a.check_and_record(SenderId(7), 1_000).unwrap();
        let mut b = ReplayGuard::new();
        b.restore(a.floor().max(20), a.entries());
        assert_eq!(b.check_and_record(SenderId(7), 1_000), Err(FrameError::Replay { sender: 7, last: 1_000, got: 1_000 }));
        assert_eq!(b.check_and_record(SenderId(8), 20), Err(FrameError::Replay { sender: 8, last: 20, got: 20 }));
        assert_eq!(b.check_and_record(SenderId(8), 21), Ok(()));
    }

    #[test]
    fn counter_is_strictly_increasing_and_resyncs_upwards_only() {
        let mut c = SequenceCounter::new(SenderId(5), 7);
        assert_eq!((c.take(), c.take(), c.peek()), (7, 8, 9));
        assert!(!c.resync_above(3));
        assert!(c.resync_above(100));
        assert_eq!(c.take(), 101);
    }
}
