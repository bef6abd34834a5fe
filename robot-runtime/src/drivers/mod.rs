//! Platform drivers: velocity commands in, hardware protocol out, odometry and status back.
//!
//! The driver process is [`run`]: it takes the newest [`VelocityCommand`] from IPC, applies the
//! robot's limits and kinematics, runs the command watchdog (stale command → controlled stop
//! through the deceleration limit), talks to the platform through its protocol, and publishes
//! [`Odometry`] and [`DriverStatus`].
//!
//! IPC is behind [`DriverIpc`] so drivers never see iceoryx2: the runtime's `ipc` module
//! implements it over the `dtn/cmd`, `dtn/odom` and `dtn/driver_status` services, and tests
//! implement it in memory.
//!
//! Layout:
//! * [`motion`] — the protocol-independent part: [`motion::CommandShaper`] (limits, acceleration
//!   ramps, watchdog), [`motion::DiffDrive`] kinematics and [`motion::DiffOdometry`];
//! * [`link`] — the hardware behind small traits ([`link::CanBus`], [`link::SerialLink`],
//!   [`link::GaitLink`]), each with a real implementation (socketcan, a termios tty, UDP) and an
//!   in-memory one for tests; [`link::DryRun`] wraps any of them to decode-and-log only;
//! * [`platform`] — the [`platform::Platform`] trait each protocol implements and the generic
//!   loop [`platform::run_platform`] that joins a platform, the shaper and IPC;
//! * [`odrive_can`], [`agilex_can`], [`odrive_serial`], [`go1`] — four platforms; [`go2`] — the
//!   Unitree Go2 over DDS ([`dds`], cargo feature `go2`).

use std::sync::atomic::AtomicBool;

use hw_config::robot::DriverProtocol;
use shared_types::ipc::{DriverStatus, Odometry, VelocityCommand};

use crate::clock::Clock;

pub mod agilex_can;
pub mod can_port;
#[cfg(feature = "go2")]
pub mod dds;
pub mod motion;
pub mod go1;
pub mod go2;
pub mod link;
pub mod odrive_can;
pub mod odrive_serial;
pub mod platform;

/// Why a publication failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ipc: {0}")]
pub struct DriverIpcError(pub String);

/// What the driver process needs from IPC.
pub trait DriverIpc {
    /// The newest command received since the last call, if any (older ones are dropped and
    /// counted by the implementation).
    fn take_command(&mut self) -> Option<VelocityCommand>;
    /// Publishes odometry.
    fn publish_odometry(&mut self, odom: &Odometry) -> Result<(), DriverIpcError>;
    /// Publishes the driver's status.
    fn publish_status(&mut self, status: &DriverStatus) -> Result<(), DriverIpcError>;
    /// Blocks until a command may be available or `timeout_ns` passes (an implementation may
    /// simply sleep).
    fn wait(&mut self, timeout_ns: u64);
}

/// Why the driver process could not run.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The robot file does not fit the protocol (e.g. a quadruped protocol on a diff drive).
    #[error("driver config: {0}")]
    Config(String),
    /// The hardware link could not be opened at start.
    #[error("driver link: {0}")]
    Link(#[from] link::LinkError),
    /// IPC failed persistently.
    #[error(transparent)]
    Ipc(#[from] DriverIpcError),
}

/// The driver process: opens the link the robot file names, then runs the platform loop until
/// `shutdown` is set, and shuts the platform down (stop, then idle / damp) before returning.
///
/// A link that is down at start is not an error (the loop reports the fault and retries); only
/// a configuration that cannot work is.
pub fn run(
    cfg: &hw_config::RobotConfig,
    ipc: &mut dyn DriverIpc,
    clock: &dyn Clock,
    shutdown: &AtomicBool,
) -> Result<(), DriverError> {
    let dry = cfg.driver.dry_run;
    match &cfg.driver.protocol {
        DriverProtocol::OdriveCan(c) => {
            let bus = link::maybe_dry_can(link::SocketCanBus::with_filters(&c.interface, Some(odrive_can::receive_filters(c))), dry);
            let p = odrive_can::OdriveCanPlatform::new(cfg, bus)?;
            platform::run_platform(cfg, p, ipc, clock, shutdown)
        }
        DriverProtocol::AgilexCan(c) => {
            let bus = link::maybe_dry_can(link::SocketCanBus::with_filters(&c.interface, Some(agilex_can::receive_filters())), dry);
            let p = agilex_can::AgilexPlatform::new(cfg, bus)?;
            platform::run_platform(cfg, p, ipc, clock, shutdown)
        }
        DriverProtocol::OdriveSerial(c) => {
            let port = link::maybe_dry_serial(link::TtySerial::new(&c.device, c.baud), dry);
            let p = odrive_serial::OdriveSerialPlatform::new(cfg, port)?;
            platform::run_platform(cfg, p, ipc, clock, shutdown)
        }
        DriverProtocol::UnitreeGo1Udp(c) => {
            let l = link::maybe_dry_gait(Box::new(link::UdpGaitLink::bind(c.local_addr, c.robot_addr)?), dry);
            let p = go1::Go1Platform::new(cfg, l)?;
            platform::run_platform(cfg, p, ipc, clock, shutdown)
        }
        DriverProtocol::UnitreeGo2Dds(c) => run_go2(cfg, c, ipc, clock, shutdown, dry),
    }
}

#[cfg(feature = "go2")]
fn run_go2(
    cfg: &hw_config::RobotConfig,
    c: &hw_config::robot::UnitreeGo2Dds,
    ipc: &mut dyn DriverIpc,
    clock: &dyn Clock,
    shutdown: &AtomicBool,
    dry: bool,
) -> Result<(), DriverError> {
    let dds: Box<dyn go2::SportLink> = Box::new(dds::DdsSportLink::open(c.domain_id, &c.interface)?);
    let l: Box<dyn go2::SportLink> = if dry { Box::new(go2::DrySportLink::new(dds)) } else { dds };
    let p = go2::Go2Platform::new(cfg, l)?;
    platform::run_platform(cfg, p, ipc, clock, shutdown)
}

#[cfg(not(feature = "go2"))]
fn run_go2(
    cfg: &hw_config::RobotConfig,
    _c: &hw_config::robot::UnitreeGo2Dds,
    _ipc: &mut dyn DriverIpc,
    _clock: &dyn Clock,
    _shutdown: &AtomicBool,
    _dry: bool,
) -> Result<(), DriverError> {
    Err(DriverError::Config(format!(
        "{}: driver.protocol \"unitree-go2-dds\" needs dtn-robot built with the `go2` feature (the default)",
        cfg.source.display()
    )))
}
