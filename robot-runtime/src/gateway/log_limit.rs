//! Rate-limited logging of what peers cause: a peer without the key must not be able to fill the
//! disk with refusal lines.
//!
//! * In: the time of each event (monotonic ns, passed in).
//! * Out: whether to log it, and how many were suppressed since the last line that was logged.
//!
//! At most `burst` lines per `window`; the rest are counted and reported on the next line
//! logged (in a later window).

/// What to do with one event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Log it; `suppressed` events were not logged since the previous line.
    Log {
        /// Events dropped since the last line logged.
        suppressed: u64,
    },
    /// Count it, do not log it.
    Suppress,
}

/// A fixed-window line budget.
#[derive(Debug, Clone)]
pub struct LogLimiter {
    window_ns: u64,
    burst: u32,
    window_start_ns: u64,
    in_window: u32,
    suppressed: u64,
}

impl LogLimiter {
    /// At most `burst` lines per `window_ns`.
    pub fn new(burst: u32, window_ns: u64) -> Self {
        Self { window_ns: window_ns.max(1), burst: burst.max(1), window_start_ns: 0, in_window: 0, suppressed: 0 }
    }

    /// Decides for an event at `now_ns`.
    pub fn check(&mut self, now_ns: u64) -> Verdict {
        if now_ns.saturating_sub(self.window_start_ns) >= self.window_ns {
            self.window_start_ns = now_ns;
            self.in_window = 0;
        }
        if self.in_window < self.burst {
            self.in_window += 1;
            let suppressed = std::mem::take(&mut self.suppressed);
            Verdict::Log { suppressed }
        } else {
            self.suppressed += 1;
            Verdict::Suppress
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bursts_are_capped_and_the_dropped_count_is_reported() {
        let mut l = LogLimiter::new(3, 1_000);
        let v: Vec<Verdict> = (0..5).map(|i| l.check(10 + i)).collect();
        assert_eq!(v[..3], [Verdict::Log { suppressed: 0 }; 3]);
        assert_eq!(v[3..], [Verdict::Suppress; 2]);
        assert_eq!(l.check(2_000), Verdict::Log { suppressed: 2 });
        assert_eq!(l.check(2_001), Verdict::Log { suppressed: 0 });
    }
}
