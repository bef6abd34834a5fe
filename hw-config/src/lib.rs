//! # hw-config
//!
//! Typed, validated descriptions of robots and cameras, read from TOML files:
//!
//! * [`robot::RobotConfig`] — `robots/*.toml`: name, kind, body box, kinematics, limits, the
//!   driver and its protocol, follower tuning, safety timeouts, network;
//! * [`camera::CameraConfig`] — `cameras/*.toml`: image size, pinhole intrinsics with
//!   Brown–Conrady distortion, and the camera's mount (height, pitch, roll);
//! * [`profiles`] — the profiles shipped with the project.
//! * [`scenario::Scenario`] — `scenario.toml` of `dreamtonav eval`: the command, the robot's
//!   true start, the goal and the objects' true footprints;
//! * [`key`] — pre-shared key files: read with permission, size and strength checks; written 0600.
//! * [`edit`] — section-aware edits of a file's text that keep the rest as written (derived
//!   copies: a loopback rig's or a simulated run's robot file).
//!
//! Parsing is strict (unknown fields are errors, safety-relevant values have no silent
//! defaults) and is followed by a validation pass. Every error names the file, the field path,
//! what was expected and what was found:
//!
//! ```text
//! robots/ugv.toml: kinematics.track_width_m must be > 0, got -0.3
//! ```
//!
//! ```
//! let robot = hw_config::robot::RobotConfig::from_toml_str(
//!     hw_config::profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
//! assert_eq!(robot.name.as_str(), "ugv-odrive");
//! ```
#![forbid(unsafe_code)]

pub mod camera;
pub mod error;
pub mod edit;
pub mod key;
pub mod profiles;
pub mod robot;
pub mod scenario;
mod validate;

pub use camera::CameraConfig;
pub use error::{ConfigError, FieldError};
pub use robot::RobotConfig;
