//! Unitree Go1 high-level gait driver over UDP ([`crate::codec::go1`]).
//!
//! Every cycle ([`PERIOD_NS`]) one HighCmd: mode 2 (velocity walking, trot) with the ramped
//! velocity while moving or while a velocity command holds zero; mode 1 (force stand) when
//! stopped, standing on request, or while the link is being established. Every HighState
//! (checked with the configured CRC mode, default the SDK's) updates odometry: the robot's own
//! `position` and IMU yaw, in the robot's own odometry frame, with `velocity` / `yawSpeed` as
//! the twist. The robot keeps that frame while the driver restarts, so the odometry stays
//! continuous across a driver restart (re-expressing it in the frame of the driver's first
//! state, as this driver once did, made it jump back to the origin at every restart).
//! Each HighState is a complete, absolute state: a late, duplicated or reordered packet is an
//! older sample, never integrated, so it cannot accumulate an error. Faults: no valid HighState for
//! `heartbeat_timeout_s` → UDP silent (recovers when packets return). Shut-down: stand 0.5 s,
//! stand down 1 s, then damping.

use std::time::Duration;

use hw_config::RobotConfig;
use hw_config::robot::{DriverProtocol, Go1StateCrc};
use shared_types::faults::Faults;
use shared_types::geometry::wrap_angle_rad;
use shared_types::ipc::{MotionMode, OdometrySource};

use super::DriverError;
use super::link::GaitLink;
use super::motion::{Pose, Setpoint, Twist};
use super::platform::{LinkCounters, OdometrySample, Platform};
use crate::clock::Clock;
use crate::codec::go1::{
    GAIT_TROT, HIGH_STATE_LEN, HighCmd, HighState, MODE_DAMPING, MODE_FORCE_STAND, MODE_STAND_DOWN, MODE_VELOCITY_WALK, StateCrc,
};

/// Loop period, ns (100 Hz; the SDK's examples use 500 Hz, the high-level controller accepts
/// slower streams).
pub const PERIOD_NS: u64 = 10_000_000;

/// The codec's CRC mode for a robot file's setting.
pub fn state_crc_from_config(c: Go1StateCrc) -> StateCrc {
    match c {
        Go1StateCrc::Sdk => StateCrc::Sdk,
        Go1StateCrc::Plain => StateCrc::Plain,
        Go1StateCrc::None => StateCrc::None,
    }
}

/// The Go1 platform.
pub struct Go1Platform<L: GaitLink> {
    link: L,
    crc: StateCrc,
    heartbeat_timeout_ns: u64,
    last_state_ns: Option<u64>,
    counters: LinkCounters,
    crc_errors: u64,
    dry_run: bool,
    odom_out: Option<OdometrySample>,
    send_failing: bool,
}

impl<L: GaitLink> Go1Platform<L> {
    /// The platform for a robot whose driver protocol is `unitree-go1-udp`, on `link`.
    pub fn new(cfg: &RobotConfig, link: L) -> Result<Self, DriverError> {
        let DriverProtocol::UnitreeGo1Udp(c) = &cfg.driver.protocol else {
            return Err(DriverError::Config(format!("{}: driver.protocol is not unitree-go1-udp", cfg.source.display())));
        };
        Ok(Self {
            link,
            crc: state_crc_from_config(c.state_crc),
            heartbeat_timeout_ns: (cfg.safety.heartbeat_timeout_s * 1e9) as u64,
            last_state_ns: None,
            counters: LinkCounters::default(),
            crc_errors: 0,
            dry_run: cfg.driver.dry_run,
            odom_out: None,
            send_failing: false,
        })
    }

    /// HighStates refused for a bad CRC.
    pub fn crc_errors(&self) -> u64 {
        self.crc_errors
    }

    fn send(&mut self, cmd: &HighCmd) {
        match self.link.send(&cmd.encode()) {
            Ok(()) => {
                self.counters.sent += 1;
                self.send_failing = false;
            }
            Err(e) => {
                self.counters.io_errors += 1;
                if !self.send_failing {
                    tracing::warn!(error = %e, "go1: send failed");
                }
                self.send_failing = true;
            }
        }
    }

    fn fresh(&self, now_ns: u64) -> bool {
        self.last_state_ns.is_some_and(|t| now_ns.saturating_sub(t) <= self.heartbeat_timeout_ns)
    }

    fn on_state(&mut self, s: &HighState, now_ns: u64) {
        self.last_state_ns = Some(now_ns);
        let pose = Pose {
            x_m: f64::from(s.position_m[0]),
            y_m: f64::from(s.position_m[1]),
            yaw_rad: wrap_angle_rad(f64::from(s.rpy_rad[2])),
        };
        let twist = Twist {
            vx_m_s: f64::from(s.velocity_m_s[0]),
            vy_m_s: f64::from(s.velocity_m_s[1]),
            yaw_rate_rad_s: f64::from(s.yaw_speed_rad_s),
        };
        self.odom_out = Some(OdometrySample { t_ns: now_ns, pose, twist, source: OdometrySource::Platform });
    }
}

fn stand() -> HighCmd {
    HighCmd { mode: MODE_FORCE_STAND, ..HighCmd::default() }
}

impl<L: GaitLink> Platform for Go1Platform<L> {
    fn name(&self) -> &'static str {
        "unitree-go1-udp"
    }

    fn period_ns(&self) -> u64 {
        PERIOD_NS
    }

    fn poll(&mut self, now_ns: u64) {
        let mut buf = [0u8; 2048];
        for _ in 0..64 {
            match self.link.recv(&mut buf, Duration::ZERO) {
                Ok(Some(n)) => match HighState::decode(&buf[..n], self.crc) {
                    Ok(s) => {
                        self.counters.received += 1;
                        self.on_state(&s, now_ns);
                    }
                    Err(e) => {
                        self.counters.io_errors += 1;
                        if n == HIGH_STATE_LEN && matches!(e, crate::codec::go1::DecodeError::Crc { .. }) {
                            self.crc_errors += 1;
                            if self.crc_errors == 1 {
                                tracing::warn!(error = %e, "go1: HighState refused (check driver.state_crc)");
                            }
                        }
                    }
                },
                Ok(None) => break,
                Err(e) => {
                    self.counters.io_errors += 1;
                    tracing::debug!(error = %e, "go1: receive failed");
                    break;
                }
            }
        }
    }

    fn actuate(&mut self, _now_ns: u64, sp: &Setpoint) {
        let walking = !sp.twist.is_zero() || sp.mode == MotionMode::Velocity;
        let cmd = if self.ready() && walking {
            HighCmd {
                mode: MODE_VELOCITY_WALK,
                gait_type: GAIT_TROT,
                velocity_m_s: [sp.twist.vx_m_s as f32, sp.twist.vy_m_s as f32],
                yaw_speed_rad_s: sp.twist.yaw_rate_rad_s as f32,
                ..HighCmd::default()
            }
        } else {
            stand()
        };
        self.send(&cmd);
    }

    fn ready(&self) -> bool {
        // Start-up is done once the robot answered; silence later is a fault, not a restart.
        self.last_state_ns.is_some()
    }

    fn faults(&self, now_ns: u64) -> Faults {
        if self.fresh(now_ns) { Faults::NONE } else { Faults::UDP_SILENT }
    }

    fn take_odometry(&mut self) -> Option<OdometrySample> {
        self.odom_out.take()
    }

    fn counters(&self) -> LinkCounters {
        self.counters
    }

    fn dry_run(&self) -> bool {
        self.dry_run
    }

    fn shutdown(&mut self, clock: &dyn Clock) {
        let phases: [(HighCmd, u32); 3] = [
            (stand(), 50),
            (HighCmd { mode: MODE_STAND_DOWN, ..HighCmd::default() }, 100),
            (HighCmd { mode: MODE_DAMPING, ..HighCmd::default() }, 20),
        ];
        for (cmd, n) in phases {
            for _ in 0..n {
                self.send(&cmd);
                std::thread::sleep(Duration::from_nanos(PERIOD_NS));
            }
        }
        tracing::info!(t_ns = clock.now_ns(), "go1: damped");
    }
}
