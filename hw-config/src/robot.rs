//! Robot files (`robots/*.toml`).
//!
//! ```toml
//! name = "ugv-odrive"              # 1..=32 of [a-z0-9_-]; plans must name it
//! kind = "diff_drive"              # or "quadruped"
//! description = "free text"        # optional
//!
//! [body]                           # the robot's bounding body box (pose estimation uses it)
//! length_m = 0.60
//! width_m = 0.45
//! height_m = 0.30
//! base_height_m = 0.05             # height of the box's bottom above the ground
//! # footprint_length_m = 0.37       # optional: the ground contacts' rectangle (a legged
//! # footprint_width_m = 0.26        #   robot's feet), its centre footprint_offset_x_m ahead
//! # footprint_offset_x_m = 0.0      #   of the box's; the visible shape is then the hull of
//! #                                 #   the box's top face and this rectangle
//! # outline_m = [[0.30, 0.20, 0.0], ...] # optional: the robot's convex outline, points in the
//! #                                 #   robot frame (x forward, y left, z up from the ground,
//! #                                 #   origin under the box's centre), 4..=256 of them within
//! #                                 #   the body box (+20 % + 2 cm); when given, the pose fit and the built-in
//! #                                 #   dreamer project these instead of the box (and footprint)
//! # reference_x_m = 0.0             # optional: the point the robot's odometry tracks (e.g. a
//! # reference_y_m = 0.0             #   quadruped's trunk origin), ahead (+x) and left (+y) of the
//! #                                 #   body box's centre, m, inside the box; extracted paths
//! #                                 #   and plans are of this point (default 0: the box's centre)
//!
//! [kinematics]                     # diff_drive only
//! wheel_radius_m = 0.085
//! track_width_m = 0.40
//! gear_ratio = 1.0                 # motor turns per wheel turn
//! left_direction = "forward"       # "forward" | "reversed": motor sign for forward motion
//! right_direction = "reversed"
//!
//! [limits]
//! max_linear_m_s = 1.0
//! max_angular_rad_s = 2.0
//! max_accel_m_s2 = 0.8
//! max_decel_m_s2 = 1.5
//! max_angular_accel_rad_s2 = 3.0
//! # max_lateral_m_s = 0.4          # quadruped only (required there)
//!
//! [driver]
//! protocol = "odrive-can"          # odrive-can | agilex-can | odrive-serial | unitree-go1-udp | unitree-go2-dds
//! dry_run = false                  # decode and log, never transmit
//! interface = "can0"               # odrive-can / agilex-can
//! left_node_id = 0                 # odrive-can: CAN Simple node ids (0..=63)
//! right_node_id = 1
//! # agilex-can: odometry_left_sign = 1, odometry_right_sign = 1, command_rate_hz = 50   (+1, +1: ugv_sdk's convention)
//! # odrive-serial: device = "/dev/ttyACM0", baud = 115200, left_axis = 0, right_axis = 1, checksum = true
//! # unitree-go1-udp: local_addr = "0.0.0.0:8090", robot_addr = "192.168.123.161:8082", state_crc = "sdk"
//! # unitree-go2-dds: interface = "eth0" (the robot's network; "lo" for the simulator),
//! #   domain_id = 0 (0..=232), motion_service = "mcf" (optional: select it when another or none runs);
//! #   limits within the sport API's ranges (max_linear_m_s <= 2.5, max_lateral_m_s <= 1.0,
//! #   max_angular_rad_s <= 4.0)
//!
//! [follower]
//! rate_hz = 50.0
//! lookahead_min_m = 0.15
//! lookahead_max_m = 0.60
//! lookahead_time_s = 1.0
//! rotate_to_heading_rad = 0.8      # rotate in place first when the heading error exceeds this
//! approach_distance_m = 0.4        # slow down over the last metres
//! min_approach_speed_m_s = 0.05
//! curvature_min_radius_m = 0.5     # regulate speed on curves tighter than this
//! abort_off_path_m = 0.5           # give up when farther than this from the path
//!
//! [safety]
//! command_timeout_s = 0.2          # driver: stop when commands are older than this
//! odometry_timeout_s = 0.2         # follower: stop when odometry is older than this
//! heartbeat_timeout_s = 0.3        # driver: controller heartbeat / state
//! start_check = "off"              # gateway: "external_pose" | "odometry" | "off" (see StartCheck)
//! max_start_offset_m = 0.5         # gateway: plan start must be this close to the robot
//! max_path_length_m = 50.0         # gateway: longest path accepted
//!
//! [network]
//! listen = "0.0.0.0:7450"
//! key_file = "keys/robot.key"      # hex pre-shared key, mode 0600; relative to this file
//! state_dir = "state"              # the replay guard's record (fsynced); relative to this file
//! clock = "synchronized"           # "synchronized" (RTC or NTP) | "unsynchronized" (see WallClock)
//! max_plan_age_s = 30.0            # with a synchronized clock: plans older (or newer) are refused
//! status_rate_hz = 10.0
//! max_clients = 4
//! ```

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use shared_types::names::RobotName;

use crate::error::ConfigError;
use crate::validate::{fmt_f, Validator};

/// What kind of platform the robot is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotKind {
    /// A differential (or skid-steer) drive.
    DiffDrive,
    /// A legged robot driven by high-level gait commands.
    Quadruped,
}

impl RobotKind {
    /// The name used in robot files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::DiffDrive => "diff_drive",
            Self::Quadruped => "quadruped",
        }
    }
}

/// The robot's bounding body box.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Length along the robot's x (forward), m.
    pub length_m: f64,
    /// Width along y, m.
    pub width_m: f64,
    /// Height of the box, m.
    pub height_m: f64,
    /// Height of the box's bottom above the ground, m.
    pub base_height_m: f64,
    /// Ground footprint along x, m: the extent of the rectangle spanned by the robot's ground
    /// contacts (a legged robot's feet). Optional; when given, the robot's visible shape is
    /// modelled as the hull of the box's top face and this rectangle on the ground, instead of
    /// the whole box — for robots whose body does not reach down to its contacts' outline
    /// (a quadruped's feet stand inside its envelope). Leave it out for a box-like body.
    #[serde(default)]
    pub footprint_length_m: Option<f64>,
    /// Ground footprint along y, m (see `footprint_length_m`; default the body's width when
    /// only the length is given).
    #[serde(default)]
    pub footprint_width_m: Option<f64>,
    /// How far the footprint's centre lies ahead (+x) of the body box's centre, m (default 0).
    #[serde(default)]
    pub footprint_offset_x_m: Option<f64>,
    /// The robot's convex outline: points `[x, y, z]` in the robot frame (m; x forward, y left,
    /// z up from the ground, origin on the ground under the body box's centre) whose convex hull
    /// is the robot as a camera sees it — e.g. the hull vertices of its meshes
    /// (`host-planner/scripts/examples/robot_outline.py` makes them from a URDF). Optional; when
    /// given, the pose fit and the built-in dreamer take the robot's image box as the box of
    /// these points' projections instead of the body box's (and footprint's) corners. A box's
    /// corners are not a wheeled body's outline: at oblique headings the box of a cuboid's
    /// projection is several pixels wider than a rounded robot's, and the fit pays for it.
    #[serde(default)]
    pub outline_m: Option<Vec<[f64; 3]>>,
    /// The point the robot's odometry tracks (e.g. a quadruped's trunk origin, a UGV's axle
    /// centre), ahead (+x) of the body box's centre in the robot frame, m (default 0). Extracted
    /// trajectories and plans are of this point.
    #[serde(default)]
    pub reference_x_m: Option<f64>,
    /// The reference point's offset to the left (+y) of the body box's centre, m (default 0).
    #[serde(default)]
    pub reference_y_m: Option<f64>,
}

/// Outline points a robot file may give (each costs a projection per fit iteration).
pub const OUTLINE_POINTS: std::ops::RangeInclusive<usize> = 4..=256;

impl Body {
    /// The reference point `(x_m, y_m)` in the robot frame, relative to the body box's centre
    /// (`(0, 0)` unless the file gives one).
    pub fn reference_m(&self) -> (f64, f64) {
        (self.reference_x_m.unwrap_or(0.0), self.reference_y_m.unwrap_or(0.0))
    }

    /// The ground footprint `(length_m, width_m, offset_x_m)` when the file gives one.
    pub fn footprint(&self) -> Option<(f64, f64, f64)> {
        if self.footprint_length_m.is_none() && self.footprint_width_m.is_none() {
            return None;
        }
        Some((
            self.footprint_length_m.unwrap_or(self.length_m),
            self.footprint_width_m.unwrap_or(self.width_m),
            self.footprint_offset_x_m.unwrap_or(0.0),
        ))
    }
}

/// Motor sign for forward motion of a side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Positive motor velocity drives the wheel forward.
    Forward,
    /// Negative motor velocity drives the wheel forward (mirrored mounting).
    Reversed,
}

impl Direction {
    /// +1 or -1.
    pub fn sign(self) -> f64 {
        match self {
            Self::Forward => 1.0,
            Self::Reversed => -1.0,
        }
    }
}

/// Differential-drive kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffDriveKinematics {
    /// Wheel radius, m.
    pub wheel_radius_m: f64,
    /// Distance between the wheel contact lines, m.
    pub track_width_m: f64,
    /// Motor turns per wheel turn.
    pub gear_ratio: f64,
    /// Left motor sign.
    pub left_direction: Direction,
    /// Right motor sign.
    pub right_direction: Direction,
}

/// Kind-specific description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Platform {
    /// A differential drive and its kinematics.
    DiffDrive(DiffDriveKinematics),
    /// A quadruped; holonomic in the plane.
    Quadruped {
        /// Largest sideways speed, m/s.
        max_lateral_m_s: f64,
    },
}

/// Motion limits.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Largest forward speed, m/s.
    pub max_linear_m_s: f64,
    /// Largest yaw rate, rad/s.
    pub max_angular_rad_s: f64,
    /// Largest acceleration, m/s².
    pub max_accel_m_s2: f64,
    /// Largest deceleration (a positive number), m/s².
    pub max_decel_m_s2: f64,
    /// Largest yaw acceleration, rad/s².
    pub max_angular_accel_rad_s2: f64,
    /// Largest sideways speed, m/s (quadruped only).
    pub max_lateral_m_s: Option<f64>,
}

/// How the driver checks the CRC of Go1 HighState packets (see the Go1 codec, `robot-runtime/src/codec/go1.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Go1StateCrc {
    /// As the SDK's receive path: `ror32(crc ^ 0xEDCAB9DE, 8)` of the plain CRC.
    Sdk,
    /// The plain CRC32 (as HighCmd).
    Plain,
    /// Do not check.
    None,
}

/// ODrive CAN Simple driver settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OdriveCan {
    /// SocketCAN interface.
    pub interface: String,
    /// Node id of the left axis (0..=63).
    pub left_node_id: u8,
    /// Node id of the right axis (0..=63).
    pub right_node_id: u8,
}

/// AgileX CAN v2 driver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct AgilexCan {
    /// SocketCAN interface.
    pub interface: String,
    /// Sign applied to the left 0x311 odometer (+1 or -1) so that forward travel of the left
    /// side counts up. +1 on AgileX bases: ugv_sdk's parser applies no per-side sign. The
    /// driver checks it against 0x221 while moving.
    pub odometry_left_sign: f64,
    /// Sign applied to the right 0x311 odometer (+1 or -1); +1 on AgileX bases, as the left.
    pub odometry_right_sign: f64,
    /// 0x111 command rate, Hz (≥ 50).
    pub command_rate_hz: f64,
}

/// ODrive ASCII (serial) driver settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OdriveSerial {
    /// Serial device.
    pub device: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Axis index of the left wheel (0 or 1).
    pub left_axis: u8,
    /// Axis index of the right wheel (0 or 1).
    pub right_axis: u8,
    /// Append `*checksum` to every command.
    pub checksum: bool,
}

/// Unitree Go1 high-level UDP driver settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnitreeGo1Udp {
    /// Local address to bind.
    pub local_addr: SocketAddr,
    /// The robot's high-level controller.
    pub robot_addr: SocketAddr,
    /// HighState CRC check.
    pub state_crc: Go1StateCrc,
}

/// Unitree Go2 sport service over DDS settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnitreeGo2Dds {
    /// Network interface the DDS participant uses (`eth0`, `lo`, ...).
    pub interface: String,
    /// DDS domain id (the robot uses 0).
    pub domain_id: u16,
    /// The motion service to select when the motion switcher reports another one or none
    /// (current firmware: `mcf`); `None`: only check that one runs.
    pub motion_service: Option<String>,
}

/// The Go2 sport API's documented Move ranges: forward 3.8 m/s, backward 2.5 m/s (the limits
/// are symmetric, so 2.5), sideways 1.0 m/s, yaw 4 rad/s.
pub const GO2_MAX_LINEAR_M_S: f64 = 2.5;
/// See [`GO2_MAX_LINEAR_M_S`].
pub const GO2_MAX_LATERAL_M_S: f64 = 1.0;
/// See [`GO2_MAX_LINEAR_M_S`].
pub const GO2_MAX_ANGULAR_RAD_S: f64 = 4.0;

/// The protocol the driver speaks and its settings.
#[derive(Debug, Clone, PartialEq)]
pub enum DriverProtocol {
    /// ODrive CAN Simple.
    OdriveCan(OdriveCan),
    /// AgileX CAN protocol v2.
    AgilexCan(AgilexCan),
    /// ODrive ASCII over serial.
    OdriveSerial(OdriveSerial),
    /// Unitree Go1 high-level UDP.
    UnitreeGo1Udp(UnitreeGo1Udp),
    /// Unitree Go2 sport service over DDS.
    UnitreeGo2Dds(UnitreeGo2Dds),
}

impl DriverProtocol {
    /// The name used in robot files.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::OdriveCan(_) => "odrive-can",
            Self::AgilexCan(_) => "agilex-can",
            Self::OdriveSerial(_) => "odrive-serial",
            Self::UnitreeGo1Udp(_) => "unitree-go1-udp",
            Self::UnitreeGo2Dds(_) => "unitree-go2-dds",
        }
    }
}

/// The `[driver]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverConfig {
    /// Decode and log, never transmit.
    pub dry_run: bool,
    /// Protocol and settings.
    pub protocol: DriverProtocol,
}

/// Path follower tuning.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowerConfig {
    /// Control loop rate, Hz.
    pub rate_hz: f64,
    /// Smallest lookahead distance, m.
    pub lookahead_min_m: f64,
    /// Largest lookahead distance, m.
    pub lookahead_max_m: f64,
    /// Lookahead = speed × this, clamped, s.
    pub lookahead_time_s: f64,
    /// Rotate in place first when the heading error exceeds this, rad.
    pub rotate_to_heading_rad: f64,
    /// Slow down over this distance before the goal, m.
    pub approach_distance_m: f64,
    /// Slowest approach speed, m/s.
    pub min_approach_speed_m_s: f64,
    /// Regulate speed on curves tighter than this radius, m.
    pub curvature_min_radius_m: f64,
    /// Abort when farther than this from the path, m.
    pub abort_off_path_m: f64,
}

/// What the gateway compares a plan's start pose with.
///
/// A plan is in the plan frame (the ground under the camera that took the scene photo), while
/// odometry is in the frame the driver started in; the two agree only when something registers
/// them. Choose what holds for this robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartCheck {
    /// An external pose source (motion capture, localisation) registered to the plan frame
    /// publishes on `dtn/pose`: the plan's start must be within `max_start_offset_m` of it, and
    /// plans are refused while it is stale.
    ExternalPose,
    /// Odometry is in the plan frame (e.g. the robot is localised in the camera's frame): the
    /// plan's start must be within `max_start_offset_m` of the odometry pose.
    Odometry,
    /// No position check: the scene photo was taken with the robot where it stands, and the
    /// follower aligns the plan's start with the robot's current pose (the paper's workflow).
    Off,
}

/// Safety timeouts and acceptance bounds.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Driver: stop when the newest command is older than this, s.
    pub command_timeout_s: f64,
    /// Follower: stop when odometry is older than this, s.
    pub odometry_timeout_s: f64,
    /// Driver: fault when the controller's heartbeat / state is older than this, s.
    pub heartbeat_timeout_s: f64,
    /// Gateway: what a plan's start is compared with.
    pub start_check: StartCheck,
    /// Gateway: a plan's start must be within this distance of the robot, m.
    pub max_start_offset_m: f64,
    /// Gateway: longest path accepted, m.
    pub max_path_length_m: f64,
}

/// Whether the robot's wall clock can be trusted: `network.clock`.
///
/// The gateway refuses a recorded plan after a restart with its persisted replay guard
/// (`network.state_dir`) whatever the clock. With a synchronized clock it also refuses plans
/// whose `created_unix_ms` is more than `network.max_plan_age_s` away from its own time (either
/// way), and sequence numbers above its time in microseconds plus that allowance, which also
/// covers a robot whose state directory was wiped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallClock {
    /// The clock is set at boot (a real-time clock, or NTP/chrony before the runtime starts).
    Synchronized,
    /// No trustworthy wall clock (no RTC and no time sync before start): plan ages are not checked.
    Unsynchronized,
}

/// The gateway's network settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkConfig {
    /// TCP listen address.
    pub listen: SocketAddr,
    /// Pre-shared key file (hex), resolved against the robot file's folder.
    pub key_file: PathBuf,
    /// Where the gateway keeps its replay guard (one file per robot), resolved against the robot
    /// file's folder.
    pub state_dir: PathBuf,
    /// Whether the wall clock is trusted for plan freshness.
    pub clock: WallClock,
    /// With a synchronized clock: the most a plan's creation time may differ from the robot's, s.
    pub max_plan_age_s: f64,
    /// Status stream rate, Hz.
    pub status_rate_hz: f64,
    /// Most simultaneous planner connections.
    pub max_clients: u32,
}

/// A validated robot file.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    /// The file it came from.
    pub source: PathBuf,
    /// The robot's name.
    pub name: RobotName,
    /// Optional free text.
    pub description: Option<String>,
    /// Kind.
    pub kind: RobotKind,
    /// Body box.
    pub body: Body,
    /// Kind-specific description.
    pub platform: Platform,
    /// Limits.
    pub limits: Limits,
    /// Driver.
    pub driver: DriverConfig,
    /// Follower tuning.
    pub follower: FollowerConfig,
    /// Safety.
    pub safety: SafetyConfig,
    /// Network.
    pub network: NetworkConfig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    name: String,
    kind: RobotKind,
    description: Option<String>,
    body: Body,
    kinematics: Option<DiffDriveKinematics>,
    limits: Limits,
    driver: RawDriver,
    follower: FollowerConfig,
    safety: SafetyConfig,
    network: RawNetwork,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNetwork {
    listen: String,
    key_file: PathBuf,
    state_dir: PathBuf,
    clock: WallClock,
    max_plan_age_s: f64,
    status_rate_hz: f64,
    max_clients: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDriver {
    protocol: String,
    dry_run: bool,
    interface: Option<String>,
    left_node_id: Option<i64>,
    right_node_id: Option<i64>,
    odometry_left_sign: Option<f64>,
    odometry_right_sign: Option<f64>,
    command_rate_hz: Option<f64>,
    device: Option<PathBuf>,
    baud: Option<i64>,
    left_axis: Option<i64>,
    right_axis: Option<i64>,
    checksum: Option<bool>,
    local_addr: Option<String>,
    robot_addr: Option<String>,
    state_crc: Option<Go1StateCrc>,
    domain_id: Option<i64>,
    motion_service: Option<String>,
}

/// The protocols and the kinds they drive.
const PROTOCOLS: &[(&str, RobotKind)] = &[
    ("odrive-can", RobotKind::DiffDrive),
    ("agilex-can", RobotKind::DiffDrive),
    ("odrive-serial", RobotKind::DiffDrive),
    ("unitree-go1-udp", RobotKind::Quadruped),
    ("unitree-go2-dds", RobotKind::Quadruped),
];

impl RobotConfig {
    /// Reads and validates a robot file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { file: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates robot TOML; `source` names it in errors and anchors a relative
    /// `network.key_file`.
    pub fn from_toml_str(text: &str, source: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let source = source.as_ref().to_path_buf();
        let raw: RawRobot =
            toml::from_str(text).map_err(|e| ConfigError::from_toml(source.clone(), text, &e))?;
        let mut v = Validator::new();

        let name = match RobotName::try_from(raw.name.as_str()) {
            Ok(n) => Some(n),
            Err(e) => {
                v.fail("name", "1..=32 characters of a-z, 0-9, '-', '_'", format!("{:?} ({e})", raw.name));
                None
            }
        };

        let b = &raw.body;
        v.above_at_most("body.length_m", b.length_m, 0.0, 10.0);
        v.above_at_most("body.width_m", b.width_m, 0.0, 10.0);
        v.above_at_most("body.height_m", b.height_m, 0.0, 10.0);
        v.within("body.base_height_m", b.base_height_m, 0.0, 5.0);
        if let Some(fl) = b.footprint_length_m {
            v.above_at_most("body.footprint_length_m", fl, 0.0, b.length_m.max(0.0));
        }
        if let Some(fw) = b.footprint_width_m {
            v.above_at_most("body.footprint_width_m", fw, 0.0, b.width_m.max(0.0));
        }
        if let Some((fl, _, off)) = b.footprint() {
            // The footprint lies inside the body box's outline.
            let room = ((b.length_m - fl) / 2.0).max(0.0);
            v.within("body.footprint_offset_x_m", off, -room, room);
        } else if b.footprint_offset_x_m.is_some() {
            v.fail("body.footprint_offset_x_m", "only together with body.footprint_length_m or footprint_width_m", "an offset alone");
        }
        if let Some(outline) = &b.outline_m {
            validate_outline(&mut v, b, outline);
        }
        // The reference point lies inside the body box.
        if let Some(x) = b.reference_x_m {
            v.within("body.reference_x_m", x, -b.length_m.max(0.0) / 2.0, b.length_m.max(0.0) / 2.0);
        }
        if let Some(y) = b.reference_y_m {
            v.within("body.reference_y_m", y, -b.width_m.max(0.0) / 2.0, b.width_m.max(0.0) / 2.0);
        }

        let l = &raw.limits;
        v.above_at_most("limits.max_linear_m_s", l.max_linear_m_s, 0.0, 10.0);
        v.above_at_most("limits.max_angular_rad_s", l.max_angular_rad_s, 0.0, 20.0);
        v.above_at_most("limits.max_accel_m_s2", l.max_accel_m_s2, 0.0, 20.0);
        v.above_at_most("limits.max_decel_m_s2", l.max_decel_m_s2, 0.0, 20.0);
        v.above_at_most("limits.max_angular_accel_rad_s2", l.max_angular_accel_rad_s2, 0.0, 50.0);

        let platform = match raw.kind {
            RobotKind::DiffDrive => {
                if l.max_lateral_m_s.is_some() {
                    v.fail("limits.max_lateral_m_s", "absent for kind = \"diff_drive\"", "a value");
                }
                match raw.kinematics {
                    Some(k) => {
                        v.above_at_most("kinematics.wheel_radius_m", k.wheel_radius_m, 0.0, 2.0);
                        v.above_at_most("kinematics.track_width_m", k.track_width_m, 0.0, 5.0);
                        v.above_at_most("kinematics.gear_ratio", k.gear_ratio, 0.0, 1000.0);
                        Some(Platform::DiffDrive(k))
                    }
                    None => {
                        v.fail("kinematics", "a [kinematics] section for kind = \"diff_drive\"", "missing");
                        None
                    }
                }
            }
            RobotKind::Quadruped => {
                if raw.kinematics.is_some() {
                    v.fail("kinematics", "absent for kind = \"quadruped\" (gait commands carry no wheel kinematics)", "a [kinematics] section");
                }
                match l.max_lateral_m_s {
                    Some(lat) => {
                        v.above_at_most("limits.max_lateral_m_s", lat, 0.0, 10.0);
                        Some(Platform::Quadruped { max_lateral_m_s: lat })
                    }
                    None => {
                        v.fail("limits.max_lateral_m_s", "a value for kind = \"quadruped\"", "missing");
                        None
                    }
                }
            }
        };

        let driver = parse_driver(&raw.driver, raw.kind, &mut v);
        if matches!(driver, Some(DriverProtocol::UnitreeGo2Dds(_))) {
            // The sport API's documented Move ranges.
            v.above_at_most("limits.max_linear_m_s", l.max_linear_m_s, 0.0, GO2_MAX_LINEAR_M_S);
            v.above_at_most("limits.max_angular_rad_s", l.max_angular_rad_s, 0.0, GO2_MAX_ANGULAR_RAD_S);
            if let Some(lat) = l.max_lateral_m_s {
                v.above_at_most("limits.max_lateral_m_s", lat, 0.0, GO2_MAX_LATERAL_M_S);
            }
        }

        let f = &raw.follower;
        v.within("follower.rate_hz", f.rate_hz, 10.0, 1000.0);
        v.above_at_most("follower.lookahead_min_m", f.lookahead_min_m, 0.0, 10.0);
        v.above_at_most("follower.lookahead_max_m", f.lookahead_max_m, 0.0, 10.0);
        if f.lookahead_max_m.is_finite() && f.lookahead_min_m.is_finite() && f.lookahead_max_m < f.lookahead_min_m {
            v.fail("follower.lookahead_max_m", format!(">= follower.lookahead_min_m ({})", f.lookahead_min_m), f.lookahead_max_m.to_string());
        }
        v.within("follower.lookahead_time_s", f.lookahead_time_s, 0.0, 10.0);
        v.within("follower.rotate_to_heading_rad", f.rotate_to_heading_rad, 0.0, std::f64::consts::PI);
        v.within("follower.approach_distance_m", f.approach_distance_m, 0.0, 10.0);
        v.within("follower.min_approach_speed_m_s", f.min_approach_speed_m_s, 0.0, 1.0);
        v.above_at_most("follower.curvature_min_radius_m", f.curvature_min_radius_m, 0.0, 100.0);
        v.above_at_most("follower.abort_off_path_m", f.abort_off_path_m, 0.0, 100.0);

        let s = &raw.safety;
        v.above_at_most("safety.command_timeout_s", s.command_timeout_s, 0.0, 5.0);
        v.above_at_most("safety.odometry_timeout_s", s.odometry_timeout_s, 0.0, 5.0);
        v.above_at_most("safety.heartbeat_timeout_s", s.heartbeat_timeout_s, 0.0, 5.0);
        v.above_at_most("safety.max_start_offset_m", s.max_start_offset_m, 0.0, 100.0);
        v.above_at_most("safety.max_path_length_m", s.max_path_length_m, 0.0, 2000.0);

        let n = &raw.network;
        let listen = match n.listen.parse::<SocketAddr>() {
            Ok(a) => Some(a),
            Err(_) => {
                v.fail("network.listen", "an address like \"0.0.0.0:7450\"", format!("{:?}", n.listen));
                None
            }
        };
        if n.key_file.as_os_str().is_empty() {
            v.fail("network.key_file", "a path", "\"\"");
        }
        if n.state_dir.as_os_str().is_empty() {
            v.fail("network.state_dir", "a path", "\"\"");
        }
        v.within("network.max_plan_age_s", n.max_plan_age_s, 1.0, 3600.0);
        v.within("network.status_rate_hz", n.status_rate_hz, 0.1, 100.0);
        v.int_within("network.max_clients", i64::from(n.max_clients), 1, 64);

        v.finish(&source)?;
        // Every `None` above recorded an error, so finish() returned early.
        let (Some(name), Some(platform), Some(protocol), Some(listen)) = (name, platform, driver, listen) else {
            return Err(ConfigError::Invalid { file: source, errors: Vec::new() });
        };
        let beside = |p: &Path| if p.is_relative() { source.parent().unwrap_or(Path::new("")).join(p) } else { p.to_path_buf() };
        let key_file = beside(&n.key_file);
        let state_dir = beside(&n.state_dir);
        Ok(RobotConfig {
            source,
            name,
            description: raw.description,
            kind: raw.kind,
            body: raw.body,
            platform,
            limits: raw.limits,
            driver: DriverConfig { dry_run: raw.driver.dry_run, protocol },
            follower: raw.follower,
            safety: raw.safety,
            network: NetworkConfig {
                listen,
                key_file,
                state_dir,
                clock: n.clock,
                max_plan_age_s: n.max_plan_age_s,
                status_rate_hz: n.status_rate_hz,
                max_clients: n.max_clients,
            },
        })
    }

    /// The diff-drive kinematics, if this is a differential drive.
    pub fn diff_drive(&self) -> Option<&DiffDriveKinematics> {
        match &self.platform {
            Platform::DiffDrive(k) => Some(k),
            Platform::Quadruped { .. } => None,
        }
    }
}

/// How far outline points may stand outside the body box: this many metres plus
/// [`OUTLINE_TOLERANCE_FRACTION`] of the box's size along that axis. The box is a hand-measured
/// or collision-shape envelope and a mesh's nose or antenna may pass it by a few centimetres
/// (the pybullet A1's trunk mesh reaches 5 cm ahead of its collision box); the check is there
/// to catch millimetres typed as metres or a point from another robot.
const OUTLINE_TOLERANCE_M: f64 = 0.02;
/// See [`OUTLINE_TOLERANCE_M`].
const OUTLINE_TOLERANCE_FRACTION: f64 = 0.2;

/// The outline has 4..=256 finite points inside the (tolerantly grown) body box that span a
/// volume; the first few offending points are reported.
fn validate_outline(v: &mut Validator, b: &Body, outline: &[[f64; 3]]) {
    if !OUTLINE_POINTS.contains(&outline.len()) {
        v.fail("body.outline_m", format!("{}..={} points [x, y, z]", OUTLINE_POINTS.start(), OUTLINE_POINTS.end()), format!("{} points", outline.len()));
        return;
    }
    let grow = |d: f64| OUTLINE_TOLERANCE_M + OUTLINE_TOLERANCE_FRACTION * d.max(0.0);
    let (hl, hw, top) = (b.length_m / 2.0 + grow(b.length_m), b.width_m / 2.0 + grow(b.width_m), b.base_height_m + b.height_m + grow(b.height_m));
    let bottom = -OUTLINE_TOLERANCE_M;
    let mut bad = 0;
    for (i, p) in outline.iter().enumerate() {
        let inside = p.iter().all(|c| c.is_finite()) && p[0].abs() <= hl && p[1].abs() <= hw && (bottom..=top).contains(&p[2]);
        if !inside {
            bad += 1;
            if bad <= 3 {
                v.fail(
                    format!("body.outline_m[{i}]"),
                    format!(
                        "a finite point within the body box grown by {:.0} % + {:.0} cm (|x| <= {hl:.3}, |y| <= {hw:.3}, {bottom:.3} <= z <= {top:.3}; m, robot frame)",
                        100.0 * OUTLINE_TOLERANCE_FRACTION,
                        100.0 * OUTLINE_TOLERANCE_M
                    ),
                    format!("[{}, {}, {}]", fmt_f(p[0]), fmt_f(p[1]), fmt_f(p[2])),
                );
            }
        }
    }
    if bad > 3 {
        v.fail("body.outline_m", "every point within the grown body box", format!("{bad} points outside it (the first 3 named above)"));
    }
    if bad == 0 {
        let span = |k: usize| {
            let (lo, hi) = outline.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
            hi - lo
        };
        let spans = [span(0), span(1), span(2)];
        if spans.iter().any(|&s| s < 0.01) {
            v.fail(
                "body.outline_m",
                "points spanning at least 1 cm along each of x, y and z",
                format!("spans {} x {} x {} m", fmt_f(spans[0]), fmt_f(spans[1]), fmt_f(spans[2])),
            );
        }
    }
}

fn parse_driver(d: &RawDriver, kind: RobotKind, v: &mut Validator) -> Option<DriverProtocol> {
    let Some(&(proto, drives)) = PROTOCOLS.iter().find(|(p, _)| *p == d.protocol) else {
        let names: Vec<String> = PROTOCOLS.iter().map(|(p, _)| format!("{p:?}")).collect();
        v.fail("driver.protocol", format!("one of {}", names.join(", ")), format!("{:?}", d.protocol));
        return None;
    };
    if drives != kind {
        v.fail(
            "driver.protocol",
            format!("a protocol for kind = {:?} (\"{proto}\" drives a {} robot)", kind.as_str(), drives.as_str()),
            format!("{proto:?}"),
        );
    }
    // Which optional fields each protocol uses; any other present field is an error.
    let present: [(&str, bool); 16] = [
        ("interface", d.interface.is_some()),
        ("left_node_id", d.left_node_id.is_some()),
        ("right_node_id", d.right_node_id.is_some()),
        ("odometry_left_sign", d.odometry_left_sign.is_some()),
        ("odometry_right_sign", d.odometry_right_sign.is_some()),
        ("command_rate_hz", d.command_rate_hz.is_some()),
        ("device", d.device.is_some()),
        ("baud", d.baud.is_some()),
        ("left_axis", d.left_axis.is_some()),
        ("right_axis", d.right_axis.is_some()),
        ("checksum", d.checksum.is_some()),
        ("local_addr", d.local_addr.is_some()),
        ("robot_addr", d.robot_addr.is_some()),
        ("state_crc", d.state_crc.is_some()),
        ("domain_id", d.domain_id.is_some()),
        ("motion_service", d.motion_service.is_some()),
    ];
    let used: &[&str] = match proto {
        "odrive-can" => &["interface", "left_node_id", "right_node_id"],
        "agilex-can" => &["interface", "odometry_left_sign", "odometry_right_sign", "command_rate_hz"],
        "odrive-serial" => &["device", "baud", "left_axis", "right_axis", "checksum"],
        "unitree-go2-dds" => &["interface", "domain_id"],
        _ => &["local_addr", "robot_addr", "state_crc"],
    };
    // Fields a protocol takes but does not require.
    let optional: &[&str] = if proto == "unitree-go2-dds" { &["motion_service"] } else { &[] };
    for (field, is_present) in present {
        if is_present && !used.contains(&field) && !optional.contains(&field) {
            v.fail(format!("driver.{field}"), format!("absent for protocol \"{proto}\""), "a value");
        }
    }
    for field in used {
        if !present.iter().any(|(f, p)| f == field && *p) {
            v.fail(format!("driver.{field}"), format!("set for protocol \"{proto}\""), "missing");
        }
    }
    let node = |field: &str, id: Option<i64>, v: &mut Validator| -> u8 {
        let id = id.unwrap_or(0);
        v.int_within(&format!("driver.{field}"), id, 0, 0x3F);
        id.clamp(0, 0x3F) as u8
    };
    let sign = |field: &str, s: Option<f64>, v: &mut Validator| -> f64 {
        let s = s.unwrap_or(1.0);
        if s != 1.0 && s != -1.0 {
            v.fail(format!("driver.{field}"), "1 or -1", fmt_f(s));
        }
        s
    };
    let addr = |field: &str, a: &Option<String>, v: &mut Validator| -> Option<SocketAddr> {
        let a = a.as_deref()?;
        match a.parse() {
            Ok(x) => Some(x),
            Err(_) => {
                v.fail(format!("driver.{field}"), "an address like \"192.168.123.161:8082\"", format!("{a:?}"));
                None
            }
        }
    };
    let protocol = match proto {
        "odrive-can" => {
            let left = node("left_node_id", d.left_node_id, v);
            let right = node("right_node_id", d.right_node_id, v);
            if d.left_node_id.is_some() && left == right {
                v.fail("driver.right_node_id", format!("different from driver.left_node_id ({left})"), right.to_string());
            }
            DriverProtocol::OdriveCan(OdriveCan {
                interface: d.interface.clone().unwrap_or_default(),
                left_node_id: left,
                right_node_id: right,
            })
        }
        "agilex-can" => {
            let rate = d.command_rate_hz.unwrap_or(50.0);
            // The base stops after 500 ms without 0x111; the manual asks for >= 50 Hz.
            v.within("driver.command_rate_hz", rate, 50.0, 500.0);
            DriverProtocol::AgilexCan(AgilexCan {
                interface: d.interface.clone().unwrap_or_default(),
                odometry_left_sign: sign("odometry_left_sign", d.odometry_left_sign, v),
                odometry_right_sign: sign("odometry_right_sign", d.odometry_right_sign, v),
                command_rate_hz: rate,
            })
        }
        "odrive-serial" => {
            let baud = d.baud.unwrap_or(115_200);
            v.int_within("driver.baud", baud, 1200, 4_000_000);
            let la = d.left_axis.unwrap_or(0);
            let ra = d.right_axis.unwrap_or(1);
            v.int_within("driver.left_axis", la, 0, 1);
            v.int_within("driver.right_axis", ra, 0, 1);
            if d.left_axis.is_some() && d.right_axis.is_some() && la == ra {
                v.fail("driver.right_axis", format!("different from driver.left_axis ({la})"), ra.to_string());
            }
            DriverProtocol::OdriveSerial(OdriveSerial {
                device: d.device.clone().unwrap_or_default(),
                baud: baud.clamp(0, i64::from(u32::MAX)) as u32,
                left_axis: la.clamp(0, 1) as u8,
                right_axis: ra.clamp(0, 1) as u8,
                checksum: d.checksum.unwrap_or(true),
            })
        }
        "unitree-go2-dds" => {
            let interface = d.interface.clone().unwrap_or_default();
            if d.interface.is_some() && (interface.is_empty() || interface.len() > 15 || interface.contains(['/', ' ', '\0'])) {
                v.fail("driver.interface", "a network interface name like \"eth0\" or \"lo\" (1..=15 characters)", format!("{interface:?}"));
            }
            let domain = d.domain_id.unwrap_or(0);
            // RTPS port mapping: 7400 + 250 * domain + offsets must stay below 65536.
            v.int_within("driver.domain_id", domain, 0, 232);
            let motion_service = d.motion_service.clone();
            if let Some(m) = &motion_service
                && (m.is_empty() || m.len() > 32 || !m.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'))
            {
                v.fail("driver.motion_service", "a service name like \"mcf\" (1..=32 of [A-Za-z0-9_-])", format!("{m:?}"));
            }
            DriverProtocol::UnitreeGo2Dds(UnitreeGo2Dds { interface, domain_id: domain.clamp(0, 232) as u16, motion_service })
        }
        _ => {
            let local = addr("local_addr", &d.local_addr, v);
            let robot = addr("robot_addr", &d.robot_addr, v);
            match (local, robot) {
                (Some(local_addr), Some(robot_addr)) => DriverProtocol::UnitreeGo1Udp(UnitreeGo1Udp {
                    local_addr,
                    robot_addr,
                    state_crc: d.state_crc.unwrap_or(Go1StateCrc::Sdk),
                }),
                _ => return None,
            }
        }
    };
    // Missing or bad fields were recorded in `v`; the caller refuses the file then.
    Some(protocol)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profiles;

    #[test]
    fn every_shipped_robot_parses() {
        for (name, text) in profiles::ROBOTS {
            let r = RobotConfig::from_toml_str(text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!r.name.as_str().is_empty());
        }
    }
}
