//! The rig of a simulated run: the run's folder, a fresh key, free loopback ports, and the
//! loopback copy of the robot file (`execute/robot.toml`), edited through
//! [`hw_config::edit::TomlEdit`] with a typed [`DriverConfig`] and validated by loading it.
//!
//! In: the robot file and its [`RobotConfig`], the output folder. Out: a [`Rig`] — where the
//! gateway listens, the key, which simulator to start and how, and the files of the run.
//!
//! The loopback copy keeps body, limits and follower as given; the gateway goes on a free
//! loopback port with the fresh key; the watchdog timeouts are raised to at least
//! [`MIN_SIM_TIMEOUT_S`] (a shared desktop is not the robot's computer and a scheduling hiccup
//! must not fault the run). Its driver talks to the simulator over a link that needs no CAN
//! interface: a quadruped keeps its Unitree Go1 high-level UDP driver (`dtn-robot sim go1` on a
//! loopback port), or runs the Go2 sport service over DDS (`dtn-robot sim go2` on `lo`, a domain
//! of the run's own) when its robot file has the Go2 driver or the caller asks for it; a differential drive gets the closest such option, the same ODrive
//! controller over its serial ASCII protocol on a pseudo-terminal (`dtn-robot sim
//! odrive-serial`) — its CAN driver would need vcan.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use hw_config::edit::{EditError, TomlEdit};
use hw_config::robot::{DriverConfig, DriverProtocol, Go1StateCrc, OdriveSerial, RobotKind, UnitreeGo1Udp, UnitreeGo2Dds};
use hw_config::RobotConfig;

use super::{io, ExecuteError, QuadrupedSim};

/// The simulator that runs the robot.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Simulator {
    /// `dtn-robot sim go1 --listen ADDR`.
    Go1 {
        /// The simulator's UDP address.
        listen: SocketAddr,
    },
    /// `dtn-robot sim go2 --interface lo --domain-id N`.
    Go2 {
        /// The DDS domain of this run.
        domain_id: u16,
    },
    /// `dtn-robot sim odrive-serial --link PATH`.
    OdriveSerial {
        /// The pseudo-terminal's link.
        link: PathBuf,
    },
}

impl Simulator {
    /// What ran, and why that one (report.json's `execution.simulator`).
    pub fn describe(&self) -> &'static str {
        match self {
            Self::Go1 { .. } => "go1: the Unitree Go1 high-level UDP simulator on loopback (the quadruped's own protocol)",
            Self::Go2 { .. } => "go2: the Unitree Go2 sport-service simulator over DDS on loopback (a DDS domain of the run's own)",
            Self::OdriveSerial { .. } => {
                "odrive-serial: the ODrive ASCII-protocol simulator on a pseudo-terminal (the closest option without a CAN interface; the robot file's \
                 ODrive CAN driver would need vcan)"
            }
        }
    }
}

/// Everything a run needs before a process starts.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The run's folder (`OUT/execute`, absolute): the loopback robot file, the key, the logs.
    pub dir: PathBuf,
    /// The loopback robot file.
    pub robot_file: PathBuf,
    /// The key file.
    pub key_file: PathBuf,
    /// The gateway's address.
    pub listen: String,
    /// The simulator.
    pub simulator: Simulator,
    /// The simulator's true-pose log.
    pub truth_csv: PathBuf,
}

/// The robot file's watchdog timeouts that the loopback copy raises to at least
/// [`MIN_SIM_TIMEOUT_S`].
pub const RELAXED_TIMEOUTS: [&str; 3] = ["command_timeout_s", "odometry_timeout_s", "heartbeat_timeout_s"];
/// See [`RELAXED_TIMEOUTS`], s.
pub const MIN_SIM_TIMEOUT_S: f64 = 1.0;

fn free_tcp_port() -> Result<u16, ExecuteError> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(io("finding a free TCP port"))?.port())
}

fn free_udp_port() -> Result<u16, ExecuteError> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(io("finding a free UDP port"))?.port())
}

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn random_key_hex() -> Result<String, ExecuteError> {
    hw_config::key::random_key_hex().map_err(io("reading /dev/urandom for the run's key"))
}

/// The robot file's text with its `[driver]` section replaced by `driver`, the gateway on
/// `listen` with `key_file`, its replay guard in `state/` beside the key, and the watchdog
/// timeouts raised to at least [`MIN_SIM_TIMEOUT_S`]. Everything else stays as written.
pub fn loopback_text(original: &str, driver: &DriverConfig, listen: &str, key_file: &Path) -> Result<String, EditError> {
    let mut e = TomlEdit::parse(original)?;
    e.set_driver(driver)?;
    for key in RELAXED_TIMEOUTS {
        let path = format!("safety.{key}");
        if let Some(v) = e.get_f64(&path) {
            e.set_f64(&path, v.max(MIN_SIM_TIMEOUT_S))?;
        }
    }
    e.set_str("network.listen", listen)?;
    e.set_str("network.key_file", &key_file.display().to_string())?;
    if let Some(dir) = key_file.parent() {
        e.set_str("network.state_dir", &dir.join("state").display().to_string())?;
    }
    Ok(e.finish())
}

impl Rig {
    /// Makes the run's folder under `out`, the key, the loopback robot file (loaded back to
    /// validate it).
    pub fn build(robot_file: &Path, robot: &RobotConfig, out: &Path, quadruped: QuadrupedSim) -> Result<Self, ExecuteError> {
        let dir = out.join("execute");
        std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
        let dir = dir.canonicalize().map_err(io(format!("resolving {}", dir.display())))?;
        let original = std::fs::read_to_string(robot_file).map_err(io(format!("reading {}", robot_file.display())))?;
        let key_file = dir.join("robot.key");
        hw_config::key::write_key_file(&key_file, &random_key_hex()?).map_err(io(format!("writing {}", key_file.display())))?;
        let listen = format!("127.0.0.1:{}", free_tcp_port()?);
        let go2 = quadruped == QuadrupedSim::Go2 || matches!(robot.driver.protocol, DriverProtocol::UnitreeGo2Dds(_));
        let (simulator, protocol) = match robot.kind {
            RobotKind::Quadruped if go2 => {
                // A DDS domain of this run's own: other DDS programs on the host use 0.
                let domain_id = (std::process::id() % 100) as u16 * 2 + 30;
                let c = UnitreeGo2Dds { interface: "lo".into(), domain_id, motion_service: Some("mcf".into()) };
                (Simulator::Go2 { domain_id }, DriverProtocol::UnitreeGo2Dds(c))
            }
            RobotKind::Quadruped => {
                let (sim_port, local_port) = (free_udp_port()?, free_udp_port()?);
                let sim = loopback(sim_port);
                (Simulator::Go1 { listen: sim }, DriverProtocol::UnitreeGo1Udp(UnitreeGo1Udp { local_addr: loopback(local_port), robot_addr: sim, state_crc: Go1StateCrc::Sdk }))
            }
            RobotKind::DiffDrive => {
                let link = dir.join("odrive-tty");
                let protocol = DriverProtocol::OdriveSerial(OdriveSerial { device: link.clone(), baud: 115_200, left_axis: 0, right_axis: 1, checksum: true });
                (Simulator::OdriveSerial { link }, protocol)
            }
        };
        let driver = DriverConfig { dry_run: false, protocol };
        let copy = dir.join("robot.toml");
        let text = loopback_text(&original, &driver, &listen, &key_file).map_err(|e| ExecuteError::RobotFile { path: copy.clone(), message: e.to_string() })?;
        std::fs::write(&copy, &text).map_err(io(format!("writing {}", copy.display())))?;
        RobotConfig::load(&copy).map_err(|e| ExecuteError::RobotFile { path: copy.clone(), message: e.to_string() })?;
        let truth_csv = dir.join("truth.csv");
        let _ = std::fs::remove_file(&truth_csv);
        Ok(Self { dir, robot_file: copy, key_file, listen, simulator, truth_csv })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_file_replaces_the_driver_and_the_gateway() {
        let original = "name = \"x\"\n[driver]\nprotocol = \"odrive-can\"\ninterface = \"can0\"\n\n[network]\nlisten = \"0.0.0.0:7450\"\nkey_file = \"/etc/k\"\nmax_clients = 4\n";
        let serial = DriverConfig {
            dry_run: false,
            protocol: DriverProtocol::OdriveSerial(OdriveSerial { device: "/tmp/tty".into(), baud: 115_200, left_axis: 0, right_axis: 1, checksum: true }),
        };
        let t = loopback_text(original, &serial, "127.0.0.1:9", Path::new("/tmp/k")).unwrap();
        assert!(!t.contains("can0") && t.contains("odrive-serial"));
        assert!(t.contains("listen = \"127.0.0.1:9\"") && t.contains("key_file = \"/tmp/k\"") && t.contains("max_clients = 4"));
        // The watchdog timeouts are raised, never lowered.
        let t = loopback_text(&format!("{original}[safety]\ncommand_timeout_s = 0.2\nheartbeat_timeout_s = 3.0\n"), &serial, "x", Path::new("k")).unwrap();
        assert!(t.contains("command_timeout_s = 1.0") && t.contains("heartbeat_timeout_s = 3.0"), "{t}");
        assert!(loopback_text("name = ", &serial, "x", Path::new("k")).is_err());
    }
}
