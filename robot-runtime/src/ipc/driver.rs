//! [`DriverIpc`] over iceoryx2: `dtn/cmd` in, `dtn/odom` and `dtn/driver_status` out.

use std::time::Duration;

use crate::realtime::DeadlineWaiter;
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
#[derive(Debug)]
pub struct IoxDriverIpc {
    cmd: Subscriber<VelocityCommand>,
    odom: Publisher<Odometry>,
    status: Publisher<DriverStatus>,
    receive_errors: u64,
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
            waiter,
        })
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
            Ok(c) => c,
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
        let _ = self.waiter.wait_until(monotonic_now_ns().saturating_add(timeout_ns));
    }
}
