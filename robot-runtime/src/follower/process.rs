//! The follower process: the pure [`Follower`] on a fixed-rate loop over IPC.
//!
//! Each period (the robot file's `follower.rate_hz`, 50–100 Hz): drain `dtn/control` and
//! `dtn/driver_status` (every driver status counts: a fault ends the plan), take the newest
//! `dtn/odom`, `dtn/pose` and `dtn/plan`, step, publish one `dtn/cmd` (a stop
//! when idle, so the driver's watchdog sees a live follower) and one `dtn/follower_status`.
//! The loop sleeps to absolute `CLOCK_MONOTONIC` deadlines (a timerfd in the same wait as the
//! event listeners, see [`crate::realtime`]), so it neither drifts nor rounds its sleep to
//! epoll's milliseconds; a plan or control request wakes it early (a new plan starts within
//! microseconds, not a period). Deadlines are kept on the injected clock and translated to the
//! host's monotonic clock only to sleep, so a simulated clock still drives the schedule.
//! With [`RealtimeOptions`] the loop thread runs SCHED_FIFO with locked memory and may busy-wait
//! the last microseconds before each deadline. On shutdown it publishes a final stop.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hw_config::RobotConfig;
use shared_types::ipc::{Control, ControlRequest, DriverStatus, FollowerStatus, Odometry, PlanBuffer, VelocityCommand};
use shared_types::names::PlanId;

use super::{Follower, FollowerParams};
use crate::clock::{Clock, monotonic_now_ns};
use crate::ipc::{IpcContext, IpcError, IpcSettings, Topic};
use crate::realtime::{DeadlineWaiter, RealtimeError, RealtimeOptions, Wake};

/// Loop statistics, reported at exit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopStats {
    /// Iterations.
    pub iterations: u64,
    /// Iterations that started more than one period late.
    pub overruns: u64,
    /// Commands published.
    pub commands: u64,
    /// Plans accepted.
    pub plans: u64,
    /// Time spent busy-waiting before deadlines (`RealtimeOptions::spin`), ns.
    pub spun_ns: u64,
}

/// Why the follower process stopped with an error.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FollowerRunError {
    /// IPC failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The real-time set-up was required and refused, or the deadline timer failed.
    #[error(transparent)]
    Realtime(#[from] RealtimeError),
}

/// Runs the follower until `stop` is set (SCHED_OTHER, no spin).
pub fn run(cfg: &RobotConfig, settings: &IpcSettings, clock: &dyn Clock, stop: &AtomicBool) -> Result<LoopStats, FollowerRunError> {
    run_with(cfg, settings, clock, stop, &RealtimeOptions::default())
}

/// Runs the follower until `stop` is set, with the real-time options `rt` applied to the calling
/// thread (which runs the loop).
pub fn run_with(
    cfg: &RobotConfig,
    settings: &IpcSettings,
    clock: &dyn Clock,
    stop: &AtomicBool,
    rt: &RealtimeOptions,
) -> Result<LoopStats, FollowerRunError> {
    let ctx = IpcContext::open("follower", settings)?;
    let plans = ctx.subscriber::<PlanBuffer>(Topic::Plan)?;
    let control = ctx.subscriber::<Control>(Topic::Control)?;
    let odom = ctx.subscriber::<Odometry>(Topic::Odom)?;
    let pose = ctx.subscriber::<Odometry>(Topic::Pose)?;
    let driver = ctx.subscriber::<DriverStatus>(Topic::DriverStatus)?;
    let mut cmd_pub = ctx.publisher::<VelocityCommand>(Topic::Cmd)?;
    let mut status_pub = ctx.publisher::<FollowerStatus>(Topic::FollowerStatus)?;

    let params = FollowerParams::from_config(cfg);
    let period = params.period_ns();
    let mut follower = Follower::new(params);
    let mut stats = LoopStats::default();
    // The deadline timer, and a plan or a control request that wakes the loop before it.
    let waiter = DeadlineWaiter::new(rt.spin)?;
    let _plan_guard = waiter.attach(plans.listener())?;
    let _control_guard = waiter.attach(control.listener())?;
    // After the ports exist, so their shared memory is locked too.
    let realtime = crate::realtime::apply_to_current_thread("follower", rt, rt.priority)?;
    tracing::info!(rate_hz = params.rate_hz, root = %settings.root, fifo_priority = ?realtime.fifo_priority,
        memory_locked = realtime.memory_locked, spin_us = rt.spin.as_micros() as u64, "follower running");

    let mut next = clock.now_ns() + period;
    while !stop.load(Ordering::Relaxed) {
        let now = clock.now_ns();
        // Inputs.
        let mut ctl = Vec::new();
        control.drain(|c| ctl.push(c))?;
        for c in ctl {
            match c.request() {
                ControlRequest::Stop => {
                    tracing::info!("follower: stop requested");
                    follower.stop();
                }
                ControlRequest::Cancel => {
                    let hit = follower.cancel(PlanId(c.plan_id));
                    tracing::info!(plan = c.plan_id, active = hit, "follower: cancel requested");
                }
                ControlRequest::None => {}
            }
        }
        // Before a plan, so a plan is never taken on over a driver fault already received.
        driver.drain(|d| follower.on_driver_status(d))?;
        if let Some(o) = odom.take_latest()? {
            follower.on_odometry(o);
        }
        if let Some(p) = pose.take_latest()? {
            follower.on_external_pose(p);
        }
        if let Some(plan) = plans.take_latest()? {
            match follower.accept(&plan, now) {
                Ok(()) => {
                    stats.plans += 1;
                    tracing::info!(plan = plan.plan_id, points = plan.len, "follower: plan accepted");
                }
                Err(e) => tracing::warn!(plan = plan.plan_id, error = %e, "follower: plan not taken on"),
            }
        }
        // Step and publish.
        let (cmd, report) = follower.step(now);
        let stamp = clock.now_ns();
        cmd_pub.publish(cmd.to_ipc(), stamp)?;
        stats.commands += 1;
        let mut status = report.to_ipc(&cmd);
        status.commands_sent = stats.commands;
        status.overruns = stats.overruns;
        status_pub.publish(status, stamp)?;
        stats.iterations += 1;

        // Sleep to the next absolute deadline; a plan or control request wakes us early.
        let now = clock.now_ns();
        if now > next + period {
            stats.overruns += 1;
            next = now + period;
        } else if now < next {
            // The deadline on the host's monotonic clock (the same instant when `clock` is it).
            let host_deadline = monotonic_now_ns().saturating_add(next - now);
            // Early (a plan or control request): run an extra step, keep the deadline.
            let _: Wake = waiter.wait_until(host_deadline);
            if clock.now_ns() >= next {
                next += period;
            }
        } else {
            next += period;
        }
    }
    stats.spun_ns = waiter.spun_ns();
    // Final stop, so the driver does not have to wait for its watchdog.
    cmd_pub.publish(VelocityCommand::stop(0, 0), clock.now_ns())?;
    // A dropped publisher's unread samples may go with it: give the driver a moment to read it.
    std::thread::sleep(Duration::from_millis(30));
    tracing::info!(?stats, plan_counters = ?plans.counters(), odom_counters = ?odom.counters(),
        driver_status_counters = ?driver.counters(), "follower stopped");
    Ok(stats)
}
