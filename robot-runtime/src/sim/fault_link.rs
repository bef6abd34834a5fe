//! Fault injection on a link: what one side sends (reply lines on serial, frames on CAN,
//! packets on UDP) is delayed, dropped, duplicated or reordered before the other side sees it.
//!
//! * In: a [`FaultSpec`] (probabilities per unit, the delay, a seed), the wrapped link, and a
//!   [`Clock`] for the release times.
//! * Out: the same link trait ([`SerialLink`], [`CanBus`], [`GaitLink`]), so a simulator (or a
//!   driver) runs over it unchanged.
//!
//! Each unit the wrapped side *sends* (a serial line up to and including its `\n`, one CAN
//! frame, one UDP packet) draws, from a seeded generator, in this order: dropped (`drop`);
//! else sent twice or once (`duplicate`), and held back by `delay_ns` (`delay`; later units
//! overtake it, the harshest reading of a latency spike on one reply), or else swapped with
//! the next unit (`reorder`). A unit is released once
//! its time has come, at the next call on the link (simulators poll their links every few ms).
//! Seeded, so a failing run replays.
//!
//! [`FaultySerial`] and [`FaultyCan`] wrap the *simulator's* end (they fault what the
//! controller answers); [`FaultyGait`] wraps the *driver's* end of a UDP link (it faults the
//! states the driver receives).

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Duration;

use crate::clock::Clock;
use crate::codec::CanFrame;
use crate::drivers::link::{CanBus, GaitLink, LinkError, SerialLink};

/// What to do to the units one side sends. Probabilities are per unit, in `0..=1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultSpec {
    /// Probability that a unit is held back by [`FaultSpec::delay_ns`].
    pub delay: f64,
    /// How long a delayed unit is held back, ns.
    pub delay_ns: u64,
    /// Probability that a unit is lost.
    pub drop: f64,
    /// Probability that a unit is delivered twice.
    pub duplicate: f64,
    /// Probability that a unit is swapped with the next one.
    pub reorder: f64,
    /// Seed of the generator.
    pub seed: u64,
}

impl FaultSpec {
    /// No faults.
    pub const NONE: FaultSpec = FaultSpec { delay: 0.0, delay_ns: 0, drop: 0.0, duplicate: 0.0, reorder: 0.0, seed: 1 };
}

/// SplitMix64: small, seeded, good enough to draw fault decisions.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Counts of what was done, for the test's report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultCounts {
    /// Units passed in.
    pub units: u64,
    /// Units delayed.
    pub delayed: u64,
    /// Units dropped.
    pub dropped: u64,
    /// Units duplicated.
    pub duplicated: u64,
    /// Units swapped with their successor.
    pub reordered: u64,
}

/// The queue of units on their way, with their release times.
#[derive(Debug)]
struct FaultQueue<T> {
    spec: FaultSpec,
    rng: Rng,
    /// (release time, order, unit), kept sorted by (release, order).
    queue: VecDeque<(u64, u64, T)>,
    /// A unit waiting to be sent after the next one (reorder).
    held: Option<T>,
    order: u64,
    counts: FaultCounts,
}

impl<T: Clone> FaultQueue<T> {
    fn new(spec: FaultSpec) -> Self {
        Self { spec, rng: Rng(spec.seed), queue: VecDeque::new(), held: None, order: 0, counts: FaultCounts::default() }
    }

    fn enqueue(&mut self, release_ns: u64, unit: T) {
        self.order += 1;
        let key = (release_ns, self.order);
        let at = self.queue.iter().position(|(r, o, _)| (*r, *o) > key).unwrap_or(self.queue.len());
        self.queue.insert(at, (release_ns, self.order, unit));
    }

    fn push(&mut self, now_ns: u64, unit: T) {
        self.counts.units += 1;
        let s = self.spec;
        if self.rng.next_f64() < s.drop {
            self.counts.dropped += 1;
            return;
        }
        let copies = if self.rng.next_f64() < s.duplicate {
            self.counts.duplicated += 1;
            2
        } else {
            1
        };
        if self.rng.next_f64() < s.delay {
            self.counts.delayed += 1;
            for _ in 0..copies {
                self.enqueue(now_ns.saturating_add(s.delay_ns), unit.clone());
            }
            return;
        }
        if self.held.is_none() && self.rng.next_f64() < s.reorder {
            self.counts.reordered += 1;
            self.held = Some(unit);
            return;
        }
        for _ in 0..copies {
            self.enqueue(now_ns, unit.clone());
        }
        if let Some(h) = self.held.take() {
            self.enqueue(now_ns, h);
        }
    }

    fn pop_due(&mut self, now_ns: u64) -> Option<T> {
        if self.queue.front().is_some_and(|(r, _, _)| *r <= now_ns) {
            return self.queue.pop_front().map(|(_, _, u)| u);
        }
        None
    }
}

/// A [`SerialLink`] whose *written* lines are faulted (wrap a simulator's end).
pub struct FaultySerial<S: SerialLink> {
    inner: S,
    clock: Arc<dyn Clock>,
    q: FaultQueue<Vec<u8>>,
    partial: Vec<u8>,
}

impl<S: SerialLink> FaultySerial<S> {
    /// Wraps `inner`.
    pub fn new(inner: S, spec: FaultSpec, clock: Arc<dyn Clock>) -> Self {
        Self { inner, clock, q: FaultQueue::new(spec), partial: Vec::new() }
    }

    /// What was done so far.
    pub fn counts(&self) -> FaultCounts {
        self.q.counts
    }

    fn release(&mut self) -> Result<(), LinkError> {
        let now = self.clock.now_ns();
        while let Some(line) = self.q.pop_due(now) {
            self.inner.write_all(&line)?;
        }
        Ok(())
    }
}

impl<S: SerialLink> SerialLink for FaultySerial<S> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let now = self.clock.now_ns();
        for &b in bytes {
            self.partial.push(b);
            if b == b'\n' {
                let line = std::mem::take(&mut self.partial);
                self.q.push(now, line);
            }
        }
        self.release()
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        self.release()?;
        self.inner.read(buf, timeout)
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        self.inner.reopen()
    }
}

/// A [`CanBus`] whose *sent* frames are faulted (wrap a simulator's end).
pub struct FaultyCan<B: CanBus> {
    inner: B,
    clock: Arc<dyn Clock>,
    q: FaultQueue<CanFrame>,
}

impl<B: CanBus> FaultyCan<B> {
    /// Wraps `inner`.
    pub fn new(inner: B, spec: FaultSpec, clock: Arc<dyn Clock>) -> Self {
        Self { inner, clock, q: FaultQueue::new(spec) }
    }

    /// What was done so far.
    pub fn counts(&self) -> FaultCounts {
        self.q.counts
    }

    fn release(&mut self) -> Result<(), LinkError> {
        let now = self.clock.now_ns();
        while let Some(f) = self.q.pop_due(now) {
            self.inner.send(&f)?;
        }
        Ok(())
    }
}

impl<B: CanBus> CanBus for FaultyCan<B> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError> {
        let now = self.clock.now_ns();
        self.q.push(now, *frame);
        self.release()
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError> {
        self.release()?;
        self.inner.recv(timeout)
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        self.inner.reopen()
    }
}

/// A [`GaitLink`] whose *received* packets are faulted (wrap a driver's end).
pub struct FaultyGait<L: GaitLink> {
    inner: L,
    clock: Arc<dyn Clock>,
    q: FaultQueue<Vec<u8>>,
    buf: Vec<u8>,
}

impl<L: GaitLink> FaultyGait<L> {
    /// Wraps `inner`.
    pub fn new(inner: L, spec: FaultSpec, clock: Arc<dyn Clock>) -> Self {
        Self { inner, clock, q: FaultQueue::new(spec), buf: vec![0; 2048] }
    }

    /// What was done so far.
    pub fn counts(&self) -> FaultCounts {
        self.q.counts
    }
}

impl<L: GaitLink> GaitLink for FaultyGait<L> {
    fn send(&mut self, packet: &[u8]) -> Result<(), LinkError> {
        self.inner.send(packet)
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, LinkError> {
        let deadline = self.clock.now_ns().saturating_add(timeout.as_nanos() as u64);
        loop {
            // Take in what arrived, fault it, then hand out what is due.
            while let Some(n) = self.inner.recv(&mut self.buf, Duration::ZERO)? {
                let now = self.clock.now_ns();
                let unit = self.buf[..n.min(self.buf.len())].to_vec();
                self.q.push(now, unit);
            }
            let now = self.clock.now_ns();
            if let Some(p) = self.q.pop_due(now) {
                let n = p.len().min(buf.len());
                buf[..n].copy_from_slice(&p[..n]);
                return Ok(Some(n));
            }
            if now >= deadline {
                return Ok(None);
            }
            let left = Duration::from_nanos(deadline - now).min(Duration::from_millis(1));
            if let Some(n) = self.inner.recv(&mut self.buf, left)? {
                let unit = self.buf[..n.min(self.buf.len())].to_vec();
                self.q.push(self.clock.now_ns(), unit);
            }
        }
    }
}

/// A Go2 [`crate::drivers::go2::SportLink`] whose *received* answers and states are faulted
/// (wrap the driver's end: DDS has no simulator-side byte stream to wrap). Answers and states
/// go through queues of their own (the state's seed is the spec's plus one).
pub struct FaultySport<L: crate::drivers::go2::SportLink> {
    inner: L,
    clock: Arc<dyn Clock>,
    answers: FaultQueue<(crate::drivers::go2::Service, crate::codec::go2::Response)>,
    states: FaultQueue<crate::codec::go2::SportModeState>,
}

impl<L: crate::drivers::go2::SportLink> FaultySport<L> {
    /// Wraps `inner`.
    pub fn new(inner: L, spec: FaultSpec, clock: Arc<dyn Clock>) -> Self {
        let states = FaultQueue::new(FaultSpec { seed: spec.seed.wrapping_add(1), ..spec });
        Self { inner, clock, answers: FaultQueue::new(spec), states }
    }

    /// What was done to the answers and to the states so far.
    pub fn counts(&self) -> (FaultCounts, FaultCounts) {
        (self.answers.counts, self.states.counts)
    }
}

impl<L: crate::drivers::go2::SportLink> crate::drivers::go2::SportLink for FaultySport<L> {
    fn send(&mut self, service: crate::drivers::go2::Service, request: &crate::codec::go2::Request) -> Result<(), LinkError> {
        self.inner.send(service, request)
    }

    fn recv_response(&mut self) -> Result<Option<(crate::drivers::go2::Service, crate::codec::go2::Response)>, LinkError> {
        while let Some(a) = self.inner.recv_response()? {
            self.answers.push(self.clock.now_ns(), a);
        }
        Ok(self.answers.pop_due(self.clock.now_ns()))
    }

    fn recv_state(&mut self) -> Result<Option<crate::codec::go2::SportModeState>, LinkError> {
        if let Some(s) = self.inner.recv_state()? {
            self.states.push(self.clock.now_ns(), s);
        }
        let now = self.clock.now_ns();
        let mut newest = None;
        while let Some(s) = self.states.pop_due(now) {
            newest = Some(s);
        }
        Ok(newest)
    }

    fn request_matched(&mut self, service: crate::drivers::go2::Service) -> bool {
        self.inner.request_matched(service)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn without_faults_units_pass_in_order_at_once() {
        let mut q = FaultQueue::new(FaultSpec::NONE);
        for i in 0..10u8 {
            q.push(5, i);
        }
        let out: Vec<u8> = std::iter::from_fn(|| q.pop_due(5)).collect();
        assert_eq!(out, (0..10).collect::<Vec<_>>());
    }

    #[test]
    fn delayed_units_are_overtaken_and_released_later() {
        let mut q = FaultQueue::new(FaultSpec { delay: 1.0, delay_ns: 100, ..FaultSpec::NONE });
        q.push(0, 1u8);
        assert_eq!(q.pop_due(99), None);
        assert_eq!(q.pop_due(100), Some(1));
        let mut q = FaultQueue::new(FaultSpec { delay: 0.5, delay_ns: 100, seed: 3, ..FaultSpec::NONE });
        for i in 0..200u32 {
            q.push(u64::from(i), i);
        }
        let out: Vec<u32> = std::iter::from_fn(|| q.pop_due(10_000)).collect();
        assert_eq!(out.len(), 200);
        assert!(out.windows(2).any(|w| w[0] > w[1]), "some delayed unit was overtaken");
        let d = q.counts.delayed as f64 / 200.0;
        assert!((0.35..0.65).contains(&d), "delayed fraction {d}");
    }

    #[test]
    fn drop_duplicate_and_reorder_happen_at_their_rates() {
        let mut q = FaultQueue::new(FaultSpec { drop: 0.1, duplicate: 0.1, reorder: 0.1, seed: 9, ..FaultSpec::NONE });
        for i in 0..1000u32 {
            q.push(0, i);
        }
        let out: Vec<u32> = std::iter::from_fn(|| q.pop_due(0)).collect();
        let c = q.counts;
        assert!((60..140).contains(&c.dropped), "{c:?}");
        assert!((60..140).contains(&c.duplicated), "{c:?}");
        assert!(c.reordered > 40, "{c:?}");
        assert!(out.windows(2).any(|w| w[0] > w[1]));
        assert!(out.windows(2).any(|w| w[0] == w[1]));
    }
}
