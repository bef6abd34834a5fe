//! Simulators: the controller side of each platform protocol, with believable dynamics, so the
//! drivers (and everything above them) run and are tested without hardware.
//!
//! | kind            | link                                  | plant |
//! |-----------------|---------------------------------------|-------|
//! | `odrive-can`    | SocketCAN (`vcan0`)                   | two axes, watchdog, position mode at power-up, [`plant::DiffDrivePlant`] |
//! | `agilex-can`    | SocketCAN (`vcan0`)                   | standby until 0x421, 500 ms command timeout, odometers |
//! | `odrive-serial` | a pseudo-terminal (symlinked at `--link`) | ASCII protocol, watchdog, empty-line quirk |
//! | `go1`           | UDP (`127.0.0.1:8082`)                | [`plant::QuadrupedPlant`]: tracking lag, drift |
//! | `go2`           | DDS on `lo` (feature `go2`)           | sport service, motion switcher, StandUp joint lock, ~1 s Move hold, [`plant::QuadrupedPlant`] |
//!
//! The plants model motor velocity lag and acceleration limits, encoder quantisation, wheel
//! slip noise (seeded), the quadruped's velocity-tracking lag and drift, and the controllers'
//! own timeouts. Each writes the **true** pose as CSV (`--truth-csv`; the stand-in for motion
//! capture), separate from what it reports over the protocol.
//!
//! ```text
//! dtn-robot sim odrive-serial --link /tmp/dtn-odrive-tty --truth-csv truth.csv
//! dtn-robot driver --robot robots/ugv-odrive-serial.toml   # with driver.device = that link
//! ```
//!
//! Fault injection from outside (the hardware-in-the-loop suite): `SIGUSR1` toggles the
//! controller's heartbeats (ODrive 0x001, AgileX 0x211; everything else goes on), `SIGUSR2`
//! toggles a silent controller (nothing answered, nothing sent). `SIGINT` / `SIGTERM` end the
//! simulator cleanly (the truth log is flushed). The CAN simulators take only the frames
//! addressed to them (kernel receive filters), as a controller's hardware filters do.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context as _;
use hw_config::RobotConfig;
use hw_config::robot::Go1StateCrc;

use crate::clock::MonotonicClock;
use crate::drivers::link::{Pty, SocketCanBus};

pub mod agilex_can;
mod can_io;
pub mod fault_link;
pub mod go1;
pub mod go2;
pub mod odrive_axis;
pub mod odrive_can;
pub mod odrive_serial;
pub mod plant;

pub use plant::{SimControl, Truth, TruthLog};

/// Options every simulator takes.
#[derive(Debug, Clone, clap::Args)]
pub struct SimOptions {
    /// Robot file for kinematics, limits, node ids / axes (default: the shipped profile of
    /// this protocol).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Write the true pose here as CSV (t_s,x_m,y_m,yaw_rad,vx_m_s,vy_m_s,yaw_rate_rad_s).
    #[arg(long)]
    pub truth_csv: Option<PathBuf>,
    /// Seed of the slip and drift noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

/// `dtn-robot sim <kind>`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SimCommand {
    /// ODrive CAN Simple: two axes on a SocketCAN interface.
    OdriveCan {
        /// SocketCAN interface.
        #[arg(long, default_value = "vcan0")]
        interface: String,
        /// Axis watchdog timeout, s (0 disables it).
        #[arg(long, default_value_t = odrive_can::WATCHDOG_S)]
        watchdog_s: f64,
        /// Common options.
        #[command(flatten)]
        opts: SimOptions,
    },
    /// AgileX CAN protocol v2 base on a SocketCAN interface.
    AgilexCan {
        /// SocketCAN interface.
        #[arg(long, default_value = "vcan0")]
        interface: String,
        /// Common options.
        #[command(flatten)]
        opts: SimOptions,
    },
    /// ODrive ASCII protocol on a pseudo-terminal.
    OdriveSerial {
        /// Create this symlink to the pseudo-terminal (point driver.device at it).
        #[arg(long, default_value = "/tmp/dtn-odrive-tty")]
        link: PathBuf,
        /// Axis watchdog timeout, s (0 disables it).
        #[arg(long, default_value_t = odrive_can::WATCHDOG_S)]
        watchdog_s: f64,
        /// Common options.
        #[command(flatten)]
        opts: SimOptions,
    },
    /// Unitree Go1 high-level UDP.
    Go1 {
        /// Address to listen on (the driver's driver.robot_addr).
        #[arg(long, default_value = "127.0.0.1:8082")]
        listen: SocketAddr,
        /// How to write HighState's crc: sdk | plain.
        #[arg(long, default_value = "sdk")]
        state_crc: String,
        /// Common options.
        #[command(flatten)]
        opts: SimOptions,
    },
    /// Unitree Go2 sport service over DDS (the robot side: sport service, motion switcher, state).
    Go2 {
        /// DDS domain id (the driver's driver.domain_id).
        #[arg(long, default_value_t = 0)]
        domain_id: u16,
        /// Network interface (the driver's driver.interface).
        #[arg(long, default_value = "lo")]
        interface: String,
        /// The motion service running at start; "" for none (the sport topics stay silent
        /// until a SelectMode).
        #[arg(long, default_value = "mcf")]
        service: String,
        /// rt/sportmodestate rate, Hz.
        #[arg(long, default_value_t = 500.0)]
        state_rate_hz: f64,
        /// Log every request received as CSV (unix_s,api_id,noreply,code).
        #[arg(long)]
        requests_csv: Option<PathBuf>,
        /// Common options.
        #[command(flatten)]
        opts: SimOptions,
    },
}

fn load_robot(path: Option<&Path>, default: &str, default_name: &str) -> anyhow::Result<RobotConfig> {
    match path {
        Some(p) => RobotConfig::load(p).with_context(|| format!("loading {}", p.display())),
        None => RobotConfig::from_toml_str(default, default_name).map_err(anyhow::Error::from),
    }
}

fn watchdog(s: f64) -> Option<f64> {
    (s > 0.0).then_some(s)
}

/// Starts a thread that sets `ctl.stop` after `duration_s`.
fn stop_after(ctl: &Arc<SimControl>, duration_s: Option<f64>) {
    if let Some(d) = duration_s {
        let ctl = Arc::clone(ctl);
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d.max(0.0)));
            ctl.stop.store(true, Ordering::SeqCst);
        });
    }
}

/// Starts a thread that turns signals into [`SimControl`] changes: SIGUSR1 toggles
/// `heartbeat_silent`, SIGUSR2 toggles `paused`, SIGINT / SIGTERM set `stop`.
fn control_signals(ctl: &Arc<SimControl>) -> anyhow::Result<()> {
    let ctl = Arc::clone(ctl);
    let rt = tokio::runtime::Builder::new_current_thread().enable_io().build().context("signal runtime")?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::Builder::new().name("sim-signals".into()).spawn(move || {
        rt.block_on(async move {
            use tokio::signal::unix::{SignalKind, signal};
            let kinds = [SignalKind::user_defined1(), SignalKind::user_defined2(), SignalKind::interrupt(), SignalKind::terminate()];
            let mut sigs = Vec::new();
            for k in kinds {
                match signal(k) {
                    Ok(s) => sigs.push(s),
                    Err(_) => {
                        let _ = ready_tx.send(false);
                        return;
                    }
                }
            }
            let _ = ready_tx.send(true);
            let [usr1, usr2, int, term] = &mut sigs[..] else { return };
            loop {
                let toggle = |flag: &std::sync::atomic::AtomicBool, what: &str| {
                    let on = !flag.fetch_xor(true, Ordering::SeqCst);
                    tracing::info!(on, "sim: {what}");
                };
                tokio::select! {
                    _ = usr1.recv() => toggle(&ctl.heartbeat_silent, "heartbeats silent (SIGUSR1)"),
                    _ = usr2.recv() => toggle(&ctl.paused, "controller silent (SIGUSR2)"),
                    _ = int.recv() => break,
                    _ = term.recv() => break,
                }
            }
            tracing::info!("sim: stopping");
            ctl.stop.store(true, Ordering::SeqCst);
        });
    })?;
    match ready_rx.recv_timeout(Duration::from_secs(5)) {
        Ok(true) => Ok(()),
        _ => anyhow::bail!("cannot install the simulator's signal handlers"),
    }
}

/// Runs a simulator until `--duration-s` passes (or SIGINT / SIGTERM).
pub fn run(cmd: SimCommand) -> anyhow::Result<()> {
    use hw_config::profiles;
    let ctl = SimControl::new();
    control_signals(&ctl)?;
    let clock = MonotonicClock;
    match cmd {
        SimCommand::OdriveCan { interface, watchdog_s, opts } => {
            let cfg = load_robot(opts.robot.as_deref(), profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml")?;
            let filters = match &cfg.driver.protocol {
                hw_config::robot::DriverProtocol::OdriveCan(c) => Some(crate::drivers::odrive_can::receive_filters(c)),
                _ => None,
            };
            let mut bus = SocketCanBus::open_filtered(&interface, filters).with_context(|| format!("opening CAN interface {interface}"))?;
            let mut log = TruthLog::create(opts.truth_csv.as_deref(), 0.01)?;
            let mut sim = odrive_can::OdriveCanSim::new(&cfg, opts.seed, watchdog(watchdog_s))?;
            stop_after(&ctl, opts.duration_s);
            tracing::info!(%interface, "sim odrive-can: running");
            sim.run(&mut bus, &clock, &ctl, &mut log)?;
        }
        SimCommand::AgilexCan { interface, opts } => {
            let cfg = load_robot(opts.robot.as_deref(), profiles::ROBOT_SCOUT_MINI, "scout-mini.toml")?;
            let mut bus = SocketCanBus::open_filtered(&interface, Some(agilex_can::receive_filters()))
                .with_context(|| format!("opening CAN interface {interface}"))?;
            let mut log = TruthLog::create(opts.truth_csv.as_deref(), 0.01)?;
            let mut sim = agilex_can::AgilexSim::new(&cfg, opts.seed)?;
            stop_after(&ctl, opts.duration_s);
            tracing::info!(%interface, "sim agilex-can: running");
            sim.run(&mut bus, &clock, &ctl, &mut log)?;
        }
        SimCommand::OdriveSerial { link, watchdog_s, opts } => {
            let cfg = load_robot(opts.robot.as_deref(), profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml")?;
            let mut pty = Pty::open()?;
            let _ = std::fs::remove_file(&link);
            std::os::unix::fs::symlink(&pty.slave_path, &link)
                .with_context(|| format!("linking {} to {}", link.display(), pty.slave_path.display()))?;
            crate::cli::write_stdout(&format!("odrive-serial sim on {} (linked at {})\n", pty.slave_path.display(), link.display()));
            let mut log = TruthLog::create(opts.truth_csv.as_deref(), 0.01)?;
            let mut sim = odrive_serial::OdriveSerialSim::new(&cfg, opts.seed, watchdog(watchdog_s))?;
            stop_after(&ctl, opts.duration_s);
            let r = sim.run(&mut pty.master, &clock, &ctl, &mut log);
            let _ = std::fs::remove_file(&link);
            r?;
        }
        SimCommand::Go1 { listen, state_crc, opts } => {
            let cfg = load_robot(opts.robot.as_deref(), profiles::ROBOT_GO1, "go1.toml")?;
            let crc = match state_crc.as_str() {
                "sdk" => Go1StateCrc::Sdk,
                "plain" => Go1StateCrc::Plain,
                other => anyhow::bail!("--state-crc must be sdk or plain, got {other:?}"),
            };
            let sock = std::net::UdpSocket::bind(listen).with_context(|| format!("binding {listen}"))?;
            crate::cli::write_stdout(&format!("go1 sim listening on {listen}\n"));
            let mut log = TruthLog::create(opts.truth_csv.as_deref(), 0.01)?;
            let mut sim = go1::Go1Sim::new(cfg.limits.max_accel_m_s2, opts.seed, crate::drivers::go1::state_crc_from_config(crc));
            stop_after(&ctl, opts.duration_s);
            sim.run(&sock, &clock, &ctl, &mut log)?;
        }
        SimCommand::Go2 { domain_id, interface, service, state_rate_hz, requests_csv, opts } => {
            let cfg = load_robot(opts.robot.as_deref(), profiles::ROBOT_GO2, "go2.toml")?;
            let mut log = TruthLog::create(opts.truth_csv.as_deref(), 0.01)?;
            let mut robot = go2::Go2Robot::new(cfg.limits.max_accel_m_s2, opts.seed, &service);
            let o = go2::Go2SimOptions { domain_id, interface, service, state_rate_hz, requests_csv };
            stop_after(&ctl, opts.duration_s);
            run_go2(&mut robot, &o, &clock, &ctl, &mut log)?;
        }
    }
    Ok(())
}

#[cfg(feature = "go2")]
fn run_go2(robot: &mut go2::Go2Robot, o: &go2::Go2SimOptions, clock: &MonotonicClock, ctl: &SimControl, log: &mut TruthLog) -> anyhow::Result<()> {
    println!("go2 sim on DDS domain {} interface {} (motion service {:?})", o.domain_id, o.interface, o.service);
    go2::run(robot, o, clock, ctl, log)?;
    Ok(())
}

#[cfg(not(feature = "go2"))]
fn run_go2(_robot: &mut go2::Go2Robot, _o: &go2::Go2SimOptions, _clock: &MonotonicClock, _ctl: &SimControl, _log: &mut TruthLog) -> anyhow::Result<()> {
    anyhow::bail!("dtn-robot sim go2 needs the `go2` feature (the default)")
}
