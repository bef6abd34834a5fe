//! The robot and camera profiles shipped with the project (files under `hw-config/robots/`
//! and `hw-config/cameras/`), embedded so tools and tests can use them without a path.

/// A generic ODrive-driven differential-drive UGV (two hub motors on one ODrive over CAN).
pub const ROBOT_UGV_ODRIVE: &str = include_str!("../robots/ugv-odrive.toml");
/// The same UGV with its ODrive on USB serial (ASCII protocol).
pub const ROBOT_UGV_ODRIVE_SERIAL: &str = include_str!("../robots/ugv-odrive-serial.toml");
/// AgileX Scout Mini (CAN protocol v2).
pub const ROBOT_SCOUT_MINI: &str = include_str!("../robots/scout-mini.toml");
/// Unitree Go1 (high-level UDP).
pub const ROBOT_GO1: &str = include_str!("../robots/go1.toml");
/// Unitree Go2 (sport service over DDS).
pub const ROBOT_GO2: &str = include_str!("../robots/go2.toml");
/// An elevated third-person camera at the video model's native 1280×704.
pub const CAMERA_ELEVATED_1280X704: &str = include_str!("../cameras/elevated-1280x704.toml");

/// Every shipped robot profile as (file name, text).
pub const ROBOTS: &[(&str, &str)] = &[
    ("robots/ugv-odrive.toml", ROBOT_UGV_ODRIVE),
    ("robots/ugv-odrive-serial.toml", ROBOT_UGV_ODRIVE_SERIAL),
    ("robots/scout-mini.toml", ROBOT_SCOUT_MINI),
    ("robots/go1.toml", ROBOT_GO1),
    ("robots/go2.toml", ROBOT_GO2),
];

/// Every shipped camera profile as (file name, text).
pub const CAMERAS: &[(&str, &str)] = &[("cameras/elevated-1280x704.toml", CAMERA_ELEVATED_1280X704)];

/// The folder holding the shipped profiles in a source checkout.
pub fn source_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}
