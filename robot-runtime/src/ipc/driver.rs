//! [`DriverIpc`] over iceoryx2: `dtn/cmd` in, `dtn/odom` and `dtn/driver_status` out.

use std::time::Duration;

use crate::realtime::{DeadlineWaiter, Wake};
use shared_types::ipc::{DriverStatus, Odometry, VelocityCommand};

use super::{IpcContext, IpcError, Publisher, Subscriber, Topic, TopicCounters};
use crate::clock::monotonic_now_ns;
use crate::drivers::{DriverIpc, DriverIpcError};

/// The driver process's IPC.
///
/// Publications keep the timestamps the driver put in them (the driver stamps with its
/// injected clock); only the sequence numbers are renumbered per publisher.
///
/// [`DriverIpc::wait`] sleeps in a [`DeadlineWaiter`] with the `dtn/cmd` listener attached: the
/// driver's period ends at an exact absolute deadline (a timerfd, where the listener's own
/// timed wait rounded its `SO_RCVTIMEO` to scheduler ticks), and a command wakes it through
/// `epoll_wait`, after which reading the listener costs no blocking/non-blocking `fcntl` flips.
///
/// **Command spin** ([`IoxDriverIpc::set_command_spin`], `--cmd-spin-us`): the follower publishes on
/// absolute deadlines, so the next command is due one follower period after the last one's
/// stamp. With
/// a spin set, the wait sleeps until `spin` before that instant and then polls the queue (shared
/// memory, no system call) until `spin` after it: a command that arrives in the window is seen
/// without any wake-up latency. Outside the window, or when none comes, the event wakes it as
/// before. Cost: at most `2 × spin` per follower period of one core (counted in
/// [`IoxDriverIpc::spun_ns`]).
#[derive(Debug)]
pub struct IoxDriverIpc {
    cmd: Subscriber<VelocityCommand>,
    odom: Publisher<Odometry>,
    status: Publisher<DriverStatus>,
    receive_errors: u64,
    cmd_period_ns: u64,
    cmd_spin_ns: u64,
    last_cmd_ns: Option<u64>,
    spun_ns: u64,
    // Declared after `cmd`, whose listener it waits on (attached for its whole life).
    waiter: DeadlineWaiter,
}

impl IoxDriverIpc {
    /// Opens the three services.
    pub fn open(ctx: &IpcContext) -> Result<Self, IpcError> {
        let cmd: Subscriber<VelocityCommand> = ctx.subscriber(Topic::Cmd)?;
        let waiter_err =
            |e: crate::realtime::RealtimeError| IpcError::Port { port: "waitset", service: cmd.name().to_string(), detail: e.to_string() };
        let waiter = DeadlineWaiter::new(Duration::ZERO).map_err(waiter_err)?;
        waiter.attach_for_life(cmd.listener()).map_err(waiter_err)?;
        Ok(Self {
            cmd,
            odom: ctx.publisher(Topic::Odom)?,
            status: ctx.publisher(Topic::DriverStatus)?,
            receive_errors: 0,
            cmd_period_ns: 0,
            cmd_spin_ns: 0,
            last_cmd_ns: None,
            spun_ns: 0,
            waiter,
        })
    }

    /// Polls for the next command from `spin` before to `spin` after it is due, commands being
    /// `period_ns` apart (the follower's period). A zero spin or period turns it off.
    pub fn set_command_spin(&mut self, period_ns: u64, spin: Duration) {
        self.cmd_period_ns = period_ns;
        self.cmd_spin_ns = (spin.as_nanos() as u64).min(period_ns / 4);
    }

    /// Time spent polling for commands, ns (the CPU cost of the command spin).
    pub fn spun_ns(&self) -> u64 {
        self.spun_ns
    }

    /// With a command spin: poll while the next command is due; true if one came (or the wait
    /// is over). False: no window before `deadline`, or the window passed without a command.
    fn spin_for_command(&mut self, deadline: u64) -> bool {
        let (Some(last), period, spin) = (self.last_cmd_ns, self.cmd_period_ns, self.cmd_spin_ns) else {
            return false;
        };
        if spin == 0 || period == 0 {
            return false;
        }
        let now = monotonic_now_ns();
        let mut due = last.saturating_add(period);
        if due.saturating_add(spin) < now {
            // Commands were missed: the next slot on the same phase.
            due += (now - due - spin) / period * period + period;
        }
        let (from, until) = (due - spin.min(due), due.saturating_add(spin).min(deadline));
        if from >= deadline {
            return false;
        }
        if self.waiter.wait_until(from) == Wake::Early {
            return true;
        }
        let start = monotonic_now_ns();
        let mut t = start;
        let mut got = false;
        while t < until {
            if self.cmd.has_samples() {
                got = true;
                break;
            }
            std::hint::spin_loop();
            t = monotonic_now_ns();
        }
        self.spun_ns += t.saturating_sub(start);
        got || t >= deadline
    }

    /// Counters of the command subscriber.
    pub fn command_counters(&self) -> TopicCounters {
        self.cmd.counters()
    }

    /// Receive errors seen (each one read as "no command", which the watchdog turns into a stop).
    pub fn receive_errors(&self) -> u64 {
        self.receive_errors
    }
}

fn ts_or_now(ts: u64) -> u64 {
    if ts == 0 { monotonic_now_ns() } else { ts }
}

impl DriverIpc for IoxDriverIpc {
    fn take_command(&mut self) -> Option<VelocityCommand> {
        match self.cmd.take_latest() {
            Ok(c) => {
                if let Some(cmd) = &c {
                    // The follower's stamp (CLOCK_MONOTONIC, taken as it publishes on its
                    // deadline) places the next one better than our receive time; a stamp
                    // from another timeline falls back to the receive time.
                    let now = monotonic_now_ns();
                    let sane = cmd.timestamp_ns <= now && now - cmd.timestamp_ns < self.cmd_period_ns.max(1);
                    self.last_cmd_ns = Some(if sane { cmd.timestamp_ns } else { now });
                }
                c
            }
            Err(e) => {
                self.receive_errors += 1;
                tracing::warn!(error = %e, "driver ipc: command receive failed");
                None
            }
        }
    }

    fn publish_odometry(&mut self, odom: &Odometry) -> Result<(), DriverIpcError> {
        self.odom.publish(*odom, ts_or_now(odom.timestamp_ns)).map(|_| ()).map_err(|e| DriverIpcError(e.to_string()))
    }

    fn publish_status(&mut self, status: &DriverStatus) -> Result<(), DriverIpcError> {
        self.status
            .publish(*status, ts_or_now(status.timestamp_ns))
            .map(|_| ())
            .map_err(|e| DriverIpcError(e.to_string()))
    }

    fn wait(&mut self, timeout_ns: u64) {
        let deadline = monotonic_now_ns().saturating_add(timeout_ns);
        if self.spin_for_command(deadline) {
            return;
        }
        let _ = self.waiter.wait_until(deadline);
    }
}
