//! The seam between the protocol-independent driver loop and each platform's protocol.
//!
//! [`run_platform`] is the driver process's loop, the same for every platform: take the newest
//! command from IPC, advance the [`CommandShaper`] (limits, ramps, watchdog), let the
//! [`Platform`] read its feedback and send its set-point (or its start-up sequence), publish
//! odometry and status, and on shutdown stop the platform and leave it idle / damped.

use std::sync::atomic::{AtomicBool, Ordering};

use hw_config::RobotConfig;
use hw_config::robot::Platform as Kinds;
use shared_types::faults::Faults;
use shared_types::geometry::Pose2;
use shared_types::ipc::{DriverStatus, MotionMode, Odometry, OdometrySource};
use shared_types::state::DriverState;

use super::motion::{CommandShaper, Pose, Setpoint, Twist};
use super::{DriverError, DriverIpc};
use crate::clock::Clock;

/// An odometry sample in the driver's odometry frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometrySample {
    /// When it was measured, ns (the driver's clock).
    pub t_ns: u64,
    /// Pose.
    pub pose: Pose,
    /// Body velocity.
    pub twist: Twist,
    /// Where it comes from.
    pub source: OdometrySource,
}

/// Link counters for the status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkCounters {
    /// Frames / lines / packets sent.
    pub sent: u64,
    /// Frames / lines / packets received and decoded.
    pub received: u64,
    /// Send or receive failures, and undecodable input.
    pub io_errors: u64,
}

/// One platform's protocol, driven once per cycle by [`run_platform`].
pub trait Platform {
    /// Name for logs.
    fn name(&self) -> &'static str;
    /// The loop period, ns.
    fn period_ns(&self) -> u64;
    /// Reads everything that arrived (without blocking), updating feedback, health and
    /// odometry; reopens a link that is down.
    fn poll(&mut self, now_ns: u64);
    /// Sends this cycle's output: the start-up sequence while not ready, else the set-point.
    /// `sp.twist` is zero (and `sp.mode` is Stop or Stand) whenever the platform must not move.
    fn actuate(&mut self, now_ns: u64, sp: &Setpoint);
    /// Whether start-up finished and the platform accepts motion.
    fn ready(&self) -> bool;
    /// Active faults at `now_ns` (heartbeat lost, error flags, link down, …).
    fn faults(&self, now_ns: u64) -> Faults;
    /// A new odometry sample since the last call, if any.
    fn take_odometry(&mut self) -> Option<OdometrySample>;
    /// Battery voltage, V (NaN when unknown).
    fn battery_v(&self) -> f32 {
        f32::NAN
    }
    /// Counters.
    fn counters(&self) -> LinkCounters;
    /// Whether transmissions are suppressed (dry run).
    fn dry_run(&self) -> bool;
    /// Stops, then leaves the platform idle / damped. Called once; may block briefly.
    fn shutdown(&mut self, clock: &dyn Clock);
}

/// Status is published every this many ns (and whenever state or faults change).
pub const STATUS_PERIOD_NS: u64 = 100_000_000;

/// The per-cycle logic of [`run_platform`], separate so tests can step it with a manual clock.
#[derive(Debug)]
pub struct DriverLoop {
    shaper: CommandShaper,
    state: DriverState,
    faults: Faults,
    status_seq: u64,
    odom_seq: u64,
    last_status_ns: Option<u64>,
}

impl DriverLoop {
    /// The loop for a robot.
    pub fn new(cfg: &RobotConfig) -> Self {
        let lateral = match cfg.platform {
            Kinds::DiffDrive(_) => 0.0,
            Kinds::Quadruped { max_lateral_m_s } => max_lateral_m_s,
        };
        Self {
            shaper: CommandShaper::new(&cfg.limits, lateral, cfg.safety.command_timeout_s),
            state: DriverState::Starting,
            faults: Faults::NONE,
            status_seq: 0,
            odom_seq: 0,
            last_status_ns: None,
        }
    }

    /// The state after the last cycle.
    pub fn state(&self) -> DriverState {
        self.state
    }

    /// One cycle at `now_ns`.
    pub fn cycle<P: Platform + ?Sized>(&mut self, p: &mut P, ipc: &mut dyn DriverIpc, now_ns: u64) {
        if let Some(cmd) = ipc.take_command() {
            self.shaper.on_command(&cmd, now_ns);
        }
        p.poll(now_ns);
        let platform_faults = p.faults(now_ns);
        let mut sp = self.shaper.step(now_ns);
        let blocked = !platform_faults.is_empty() || !p.ready();
        if blocked {
            // The platform stopped (or never started): hold zero, restart ramps from zero.
            self.shaper.reset_to_zero();
            sp = Setpoint { twist: Twist::ZERO, mode: if sp.mode == MotionMode::Stand { MotionMode::Stand } else { MotionMode::Stop }, stale: sp.stale };
        }
        p.actuate(now_ns, &sp);
        let mut faults = platform_faults;
        if sp.stale && self.shaper.commands_received > 0 {
            faults = faults.with(Faults::COMMAND_STALE);
        }
        let state = if p.dry_run() {
            DriverState::DryRun
        } else if !platform_faults.is_empty() {
            DriverState::Fault
        } else if !p.ready() {
            DriverState::Starting
        } else if sp.stale || sp.mode != MotionMode::Velocity {
            if sp.twist.is_zero() { DriverState::Stopped } else { DriverState::Stopping }
        } else {
            DriverState::Ready
        };
        if let Some(o) = p.take_odometry() {
            self.odom_seq += 1;
            let odom = Odometry {
                seq: self.odom_seq,
                timestamp_ns: o.t_ns,
                pose: Pose2::new(o.pose.x_m as f32, o.pose.y_m as f32, o.pose.yaw_rad as f32),
                vx_m_s: o.twist.vx_m_s as f32,
                vy_m_s: o.twist.vy_m_s as f32,
                yaw_rate_rad_s: o.twist.yaw_rate_rad_s as f32,
                source: o.source as u8,
                _reserved: [0; 7],
            };
            if let Err(e) = ipc.publish_odometry(&odom) {
                tracing::warn!(error = %e, "driver: odometry not published");
            }
        }
        let changed = state != self.state || faults != self.faults;
        if changed {
            tracing::info!(platform = p.name(), ?state, faults = %faults, "driver: state");
        }
        self.state = state;
        self.faults = faults;
        let due = self.last_status_ns.is_none_or(|t| now_ns.saturating_sub(t) >= STATUS_PERIOD_NS);
        if changed || due {
            self.publish_status(p, ipc, now_ns);
        }
    }

    fn publish_status<P: Platform + ?Sized>(&mut self, p: &P, ipc: &mut dyn DriverIpc, now_ns: u64) {
        self.last_status_ns = Some(now_ns);
        self.status_seq += 1;
        let c = p.counters();
        let st = DriverStatus {
            seq: self.status_seq,
            timestamp_ns: now_ns,
            commands_received: self.shaper.commands_received,
            watchdog_stops: self.shaper.watchdog_stops,
            frames_sent: c.sent,
            frames_received: c.received,
            io_errors: c.io_errors,
            faults: self.faults.0,
            battery_v: p.battery_v(),
            state: self.state as u8,
            _reserved: [0; 7],
        };
        if let Err(e) = ipc.publish_status(&st) {
            tracing::warn!(error = %e, "driver: status not published");
        }
    }

    /// Publishes the final `Off` status.
    pub fn finish<P: Platform + ?Sized>(&mut self, p: &P, ipc: &mut dyn DriverIpc, now_ns: u64) {
        self.state = DriverState::Off;
        self.publish_status(p, ipc, now_ns);
    }
}

/// The deadline of the cycle after one that was due at `deadline_ns` and started at
/// `start_ns`: one period after the deadline (a fixed rate, no drift from wake-up latency), but
/// never more than one period after the cycle's start. A command event wakes the loop early,
/// and that cycle runs at once; without the cap each early cycle would push the schedule a
/// period ahead, so the platform would hear from the driver only as often as the follower
/// publishes (at the follower's overruns, below the protocol's minimum rate: AgileX wants
/// 0x111 at ≥ 50 Hz). With it, consecutive cycles are at most one period apart.
pub fn next_deadline_ns(deadline_ns: u64, start_ns: u64, period_ns: u64) -> u64 {
    deadline_ns.saturating_add(period_ns).min(start_ns.saturating_add(period_ns))
}

/// Runs `platform` until `shutdown` is set, then shuts it down (see [`Platform::shutdown`]).
pub fn run_platform<P: Platform>(
    cfg: &RobotConfig,
    mut platform: P,
    ipc: &mut dyn DriverIpc,
    clock: &dyn Clock,
    shutdown: &AtomicBool,
) -> Result<(), DriverError> {
    let mut lp = DriverLoop::new(cfg);
    let period = platform.period_ns();
    tracing::info!(platform = platform.name(), robot = cfg.name.as_str(), period_ms = period / 1_000_000, "driver: running");
    let mut next = clock.now_ns();
    while !shutdown.load(Ordering::SeqCst) {
        let start = clock.now_ns();
        lp.cycle(&mut platform, ipc, start);
        next = next_deadline_ns(next, start, period);
        let now = clock.now_ns();
        if next <= now {
            // Overran: skip the missed cycles rather than bursting.
            next = now;
        } else {
            ipc.wait(next - now);
        }
    }
    tracing::info!(platform = platform.name(), "driver: shutting down");
    platform.shutdown(clock);
    lp.finish(&platform, ipc, clock.now_ns());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::next_deadline_ns;

    #[test]
    fn schedule_keeps_a_fixed_rate_and_never_leaves_more_than_a_period() {
        let p = 20;
        // On time (woken at the deadline, a little late): the next one a period after the deadline.
        assert_eq!(next_deadline_ns(100, 101, p), 120);
        // Woken early by a command at 105: the next cycle a period after it, not at 140.
        assert_eq!(next_deadline_ns(120, 105, p), 125);
        // Cycles woken early over and over stay at most a period apart.
        let (mut deadline, mut t) = (0u64, 0u64);
        for _ in 0..100 {
            t += 7; // a command every 7 ns wakes the loop
            deadline = next_deadline_ns(deadline, t, p);
            assert!(deadline <= t + p);
        }
        // Overran (started after the deadline): the caller skips to now.
        assert_eq!(next_deadline_ns(100, 150, p), 120);
    }
}
