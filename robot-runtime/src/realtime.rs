//! Real-time set-up of the control processes and the absolute-deadline wait of their loops.
//!
//! In: [`RealtimeOptions`] from the command line (`--realtime off|try|require`, `--rt-priority`,
//! `--spin-us`, `--cmd-spin-us`). Out: [`apply_to_current_thread`] (SCHED_FIFO for the calling thread, all pages
//! locked) and [`DeadlineWaiter`], which the follower's fixed-rate loop sleeps in.
//!
//! **Why a timerfd.** The follower waits for its next period *and* for a plan or control event.
//! iceoryx2's [`WaitSet`] waits in `epoll_wait`, whose timeout is in whole milliseconds (rounded
//! up): a loop that asked it for "the 9.93 ms left" woke up to 1 ms late, which was the 100 Hz loop's
//! p99 jitter of 0.88 ms. [`DeadlineWaiter`] attaches a `timerfd` armed at the *absolute*
//! `CLOCK_MONOTONIC` deadline (`TFD_TIMER_ABSTIME`, no timer slack, no drift) next to the event
//! listeners and waits without a timeout, so the period and the wake-ups share one `epoll_wait`.
//! Optionally the timer fires `spin` early and the last stretch is a busy-wait on the clock (it
//! hides the wake-up latency of an idle CPU; the cost is `spin / period` of one core, counted in
//! [`DeadlineWaiter::spun_ns`]).
//!
//! **Why per thread.** Linux's scheduling policy belongs to a thread: the loop thread asks for
//! SCHED_FIFO itself (the gateway and the supervisor stay SCHED_OTHER — a flooding TCP client must
//! never run at real-time priority). The driver runs one step above the follower, so a command
//! wakes it even on the follower's CPU.
//!
//! All code here is safe Rust: `thread-priority` wraps `pthread_setschedparam`, `rustix` wraps
//! `mlockall`, `timerfd` and `clock_nanosleep`, and iceoryx2-bb-posix's owned `FileDescriptor`
//! lets the timerfd join iceoryx2's [`WaitSet`].

use std::cell::Cell;
use std::fmt;
use std::os::fd::{IntoRawFd, OwnedFd};
use std::time::Duration;

use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSet, WaitSetBuilder};
use iceoryx2::waitset::WaitSetGuard;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use rustix::time::{Itimerspec, TimerfdClockId, TimerfdFlags, TimerfdTimerFlags, Timespec};

use crate::clock::monotonic_now_ns;
use crate::ipc::Ipc;

/// Whether a control process asks for real-time scheduling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RealtimeMode {
    /// Stay SCHED_OTHER, lock nothing.
    #[default]
    Off,
    /// Ask for SCHED_FIFO and locked memory; log a warning and go on without when not permitted.
    Try,
    /// Ask for both; refuse to start when either is not permitted.
    Require,
}

impl RealtimeMode {
    /// The value as written on the command line.
    pub fn as_arg(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Try => "try",
            Self::Require => "require",
        }
    }
}

/// The real-time options of the follower and driver processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeOptions {
    /// Scheduling and memory locking.
    pub mode: RealtimeMode,
    /// SCHED_FIFO priority of the follower's loop (1..=98); the driver runs at one above.
    pub priority: u8,
    /// Busy-wait this long before each loop deadline (0: none).
    pub spin: Duration,
    /// The driver's command spin (see `IoxDriverIpc::set_command_spin`; 0: none).
    pub command_spin: Duration,
}

impl Default for RealtimeOptions {
    fn default() -> Self {
        Self { mode: RealtimeMode::Off, priority: DEFAULT_PRIORITY, spin: Duration::ZERO, command_spin: Duration::ZERO }
    }
}

/// The follower's default SCHED_FIFO priority (below the kernel's threaded IRQs at 50).
pub const DEFAULT_PRIORITY: u8 = 40;

/// Why the real-time set-up failed (only returned in [`RealtimeMode::Require`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RealtimeError {
    /// SCHED_FIFO was refused.
    #[error("--realtime require: cannot set SCHED_FIFO priority {priority}: {detail} (run with CAP_SYS_NICE or LimitRTPRIO, or use --realtime try)")]
    Scheduler {
        /// The priority asked for.
        priority: u8,
        /// The system's answer.
        detail: String,
    },
    /// `mlockall` was refused.
    #[error("--realtime require: cannot lock memory: {detail} (run with CAP_IPC_LOCK or LimitMEMLOCK=infinity, or use --realtime try)")]
    LockMemory {
        /// The system's answer.
        detail: String,
    },
    /// The deadline timer could not be created or armed.
    #[error("deadline timer: {0}")]
    Timer(String),
}

/// What [`apply_to_current_thread`] obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RealtimeReport {
    /// The SCHED_FIFO priority the thread runs at, if any.
    pub fifo_priority: Option<u8>,
    /// Whether memory is locked (current pages; future ones too when `LimitMEMLOCK` is unlimited).
    pub memory_locked: bool,
}

/// Applies `opts` to the calling thread at `priority` (the follower passes `opts.priority`, the
/// driver one more). Call it from the loop's thread after the IPC ports exist, so their shared
/// memory is among the locked pages. With [`RealtimeMode::Try`] a refusal is a logged warning.
pub fn apply_to_current_thread(process: &str, opts: &RealtimeOptions, priority: u8) -> Result<RealtimeReport, RealtimeError> {
    let mut report = RealtimeReport::default();
    // The loop's own fallback sleeps should not be stretched by the default 50 µs timer slack.
    let _ = rustix::thread::set_current_timer_slack(std::num::NonZeroU64::new(1));
    if opts.mode == RealtimeMode::Off {
        return Ok(report);
    }
    let priority = priority.clamp(1, 99);
    let fifo = thread_priority::ThreadPriorityValue::try_from(priority)
        .map_err(|e| e.to_string())
        .and_then(|value| {
            thread_priority::set_thread_priority_and_policy(
                thread_priority::thread_native_id(),
                thread_priority::ThreadPriority::Crossplatform(value),
                thread_priority::ThreadSchedulePolicy::Realtime(thread_priority::RealtimeThreadSchedulePolicy::Fifo),
            )
            .map_err(|e| format!("{e:?}"))
        });
    match fifo {
        Ok(()) => report.fifo_priority = Some(priority),
        Err(detail) if opts.mode == RealtimeMode::Require => return Err(RealtimeError::Scheduler { priority, detail }),
        Err(detail) => tracing::warn!(process, priority, %detail, "realtime: SCHED_FIFO not permitted; running SCHED_OTHER"),
    }
    // MCL_FUTURE only when the limit cannot make a later mmap fail (a limited LimitMEMLOCK with
    // MCL_FUTURE turns the next allocation that crosses it into ENOMEM).
    use rustix::mm::MlockAllFlags;
    let unlimited = rustix::process::getrlimit(rustix::process::Resource::Memlock).current.is_none();
    let flags = if unlimited { MlockAllFlags::CURRENT | MlockAllFlags::FUTURE } else { MlockAllFlags::CURRENT };
    match rustix::mm::mlockall(flags) {
        Ok(()) => report.memory_locked = true,
        Err(e) if opts.mode == RealtimeMode::Require => return Err(RealtimeError::LockMemory { detail: e.to_string() }),
        Err(e) => tracing::warn!(process, error = %e, "realtime: mlockall not permitted; memory may be paged"),
    }
    tracing::info!(process, fifo_priority = ?report.fifo_priority, memory_locked = report.memory_locked, future_pages = unlimited, "realtime: applied");
    Ok(report)
}

/// A `timerfd` on `CLOCK_MONOTONIC`, armed at absolute deadlines, attachable to a [`WaitSet`].
pub struct DeadlineTimer {
    timer: OwnedFd,
    // A duplicate of `timer` owned by iceoryx2's file-descriptor type, for the WaitSet.
    attachable: FileDescriptor,
}

impl fmt::Debug for DeadlineTimer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DeadlineTimer").finish_non_exhaustive()
    }
}

impl FileDescriptorBased for DeadlineTimer {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.attachable
    }
}

impl SynchronousMultiplexing for DeadlineTimer {}

impl DeadlineTimer {
    /// A disarmed timer.
    pub fn new() -> Result<Self, RealtimeError> {
        let timer = rustix::time::timerfd_create(TimerfdClockId::Monotonic, TimerfdFlags::CLOEXEC | TimerfdFlags::NONBLOCK)
            .map_err(|e| RealtimeError::Timer(format!("timerfd_create: {e}")))?;
        let dup = rustix::io::dup(&timer).map_err(|e| RealtimeError::Timer(format!("dup: {e}")))?;
        let attachable = FileDescriptor::new(dup.into_raw_fd())
            .ok_or_else(|| RealtimeError::Timer("the duplicated timerfd is not a valid descriptor".into()))?;
        Ok(Self { timer, attachable })
    }

    /// Arms the timer to fire once at `deadline_ns` (CLOCK_MONOTONIC); clears an earlier expiry.
    pub fn arm_at(&self, deadline_ns: u64) -> Result<(), RealtimeError> {
        let value = timespec(deadline_ns.max(1));
        let spec = Itimerspec { it_interval: Timespec { tv_sec: 0, tv_nsec: 0 }, it_value: value };
        rustix::time::timerfd_settime(&self.timer, TimerfdTimerFlags::ABSTIME, &spec)
            .map(|_| ())
            .map_err(|e| RealtimeError::Timer(format!("timerfd_settime: {e}")))
    }
}

fn timespec(ns: u64) -> Timespec {
    Timespec { tv_sec: (ns / 1_000_000_000) as i64, tv_nsec: (ns % 1_000_000_000) as i64 }
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`: no drift,
/// no rounding, restarted after a signal.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = timespec(deadline_ns);
    while let Err(rustix::io::Errno::INTR) = rustix::thread::clock_nanosleep_absolute(rustix::thread::ClockId::Monotonic, &ts) {}
}

/// Why a [`DeadlineWaiter::wait_until`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The deadline passed.
    Deadline,
    /// An attached listener (or a signal) woke it before the deadline.
    Early,
}

/// A [`WaitSet`] with a [`DeadlineTimer`]: waits for the next absolute deadline or an attached
/// listener, whichever comes first.
pub struct DeadlineWaiter {
    // Attachments are guards that borrow the waiter, so waiting takes `&self` (counters in Cells).
    timer: DeadlineTimer,
    waitset: WaitSet<Ipc>,
    spin_ns: u64,
    spun_ns: Cell<u64>,
    waitset_failures: Cell<u64>,
}

impl fmt::Debug for DeadlineWaiter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DeadlineWaiter").field("spin_ns", &self.spin_ns).field("spun_ns", &self.spun_ns.get()).finish_non_exhaustive()
    }
}

impl DeadlineWaiter {
    /// A waiter (its timer attached) that busy-waits the last `spin` before each deadline.
    pub fn new(spin: Duration) -> Result<Self, RealtimeError> {
        let timer = DeadlineTimer::new()?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| RealtimeError::Timer(format!("waitset: {e:?}")))?;
        let guard = waitset.attach_notification(&timer).map_err(|e| RealtimeError::Timer(format!("attach: {e:?}")))?;
        // Timer and WaitSet live and die together in `Self`; the guard would only detach the
        // timer (epoll_ctl DEL), which closing its descriptors does as well.
        std::mem::forget(guard);
        Ok(Self { timer, waitset, spin_ns: spin.as_nanos() as u64, spun_ns: Cell::new(0), waitset_failures: Cell::new(0) })
    }

    /// Attaches something that wakes the wait early (an event listener), for the guard's life.
    pub fn attach<'w, 'a, T: SynchronousMultiplexing + fmt::Debug>(
        &'w self,
        what: &'a T,
    ) -> Result<WaitSetGuard<'w, 'a, Ipc>, RealtimeError> {
        self.waitset.attach_notification(what).map_err(|e| RealtimeError::Timer(format!("attach: {e:?}")))
    }

    /// Attaches `what` for the rest of the waiter's life, for an owner that holds both (a guard
    /// would borrow them). Keep `what` alive as long as the waiter: once its descriptor is
    /// closed the kernel drops it from the wait by itself.
    pub fn attach_for_life<T: SynchronousMultiplexing + fmt::Debug>(&self, what: &T) -> Result<(), RealtimeError> {
        std::mem::forget(self.attach(what)?);
        Ok(())
    }

    /// Waits until `deadline_ns` (CLOCK_MONOTONIC) or an attached listener fires. With a spin
    /// configured, the timer fires that much early and the rest is a busy-wait on the clock.
    /// Should the WaitSet fail, it falls back to `clock_nanosleep` (counted, logged once).
    pub fn wait_until(&self, deadline_ns: u64) -> Wake {
        let wake_at = deadline_ns.saturating_sub(self.spin_ns);
        if monotonic_now_ns() < wake_at {
            let waited = self
                .timer
                .arm_at(wake_at)
                .map_err(|e| format!("{e}"))
                .and_then(|()| self.waitset.wait_and_process_once(|_| CallbackProgression::Stop).map_err(|e| format!("{e:?}")));
            if let Err(detail) = waited {
                self.waitset_failures.set(self.waitset_failures.get() + 1);
                if self.waitset_failures.get() == 1 {
                    tracing::warn!(%detail, "deadline wait failed; sleeping instead (events wait for the deadline)");
                }
                sleep_until_ns(wake_at);
            }
            if monotonic_now_ns() < wake_at {
                return Wake::Early;
            }
        }
        let spin_from = monotonic_now_ns();
        let mut now = spin_from;
        while now < deadline_ns {
            std::hint::spin_loop();
            now = monotonic_now_ns();
        }
        self.spun_ns.set(self.spun_ns.get() + (now - spin_from));
        Wake::Deadline
    }

    /// Total time spent busy-waiting, ns (the CPU cost of the spin).
    pub fn spun_ns(&self) -> u64 {
        self.spun_ns.get()
    }

    /// WaitSet failures (each one fell back to a plain sleep).
    pub fn waitset_failures(&self) -> u64 {
        self.waitset_failures.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadline_waiter_wakes_at_an_absolute_deadline_and_spins_the_last_stretch() {
        let w = DeadlineWaiter::new(Duration::from_micros(200)).unwrap();
        let mut deadline = monotonic_now_ns() + 2_000_000;
        for _ in 0..5 {
            assert_eq!(w.wait_until(deadline), Wake::Deadline);
            let now = monotonic_now_ns();
            assert!(now >= deadline, "woke {} ns before the deadline", deadline - now);
            deadline += 2_000_000;
        }
        assert!(w.spun_ns() > 0);
        assert_eq!(w.waitset_failures(), 0);
    }

    #[test]
    fn a_past_deadline_returns_at_once_and_sleep_until_does_not_return_early() {
        let w = DeadlineWaiter::new(Duration::ZERO).unwrap();
        assert_eq!(w.wait_until(monotonic_now_ns().saturating_sub(1_000)), Wake::Deadline);
        let d = monotonic_now_ns() + 1_000_000;
        sleep_until_ns(d);
        assert!(monotonic_now_ns() >= d);
    }

    #[test]
    fn off_mode_changes_nothing_but_the_timer_slack() {
        let r = apply_to_current_thread("test", &RealtimeOptions::default(), DEFAULT_PRIORITY).unwrap();
        assert_eq!(r, RealtimeReport::default());
    }
}
