//! Invalid robot and camera files: every error names the file, the field, what was expected
//! and what was found. Valid files: every shipped profile parses.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::path::Path;

use hw_config::robot::{DriverProtocol, Go1StateCrc, Platform, RobotKind};
use hw_config::{profiles, CameraConfig, ConfigError, RobotConfig};

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn robot_err(text: &str) -> ConfigError {
    RobotConfig::from_toml_str(text, "robots/ugv.toml").unwrap_err()
}

#[test]
fn fixture_errors_name_file_field_expected_and_found() {
    let e = RobotConfig::load(fixture("bad-track-width.toml")).unwrap_err();
    let msg = e.to_string();
    let file = fixture("bad-track-width.toml").display().to_string();
    for line in [
        format!("{file}: kinematics.track_width_m must be > 0 and <= 5, got -0.3"),
        format!("{file}: limits.max_decel_m_s2 must be a finite number, got nan"),
        format!("{file}: driver.right_node_id must be within 0..=63, got 64"),
    ] {
        assert!(msg.lines().any(|l| l == line), "missing {line:?} in:\n{msg}");
    }
    assert_eq!(e.field_errors().len(), 3, "{msg}");
}

#[test]
fn unknown_and_missing_fields_are_parse_errors_with_line_numbers() {
    let typo = profiles::ROBOT_UGV_ODRIVE.replace("wheel_radius_m", "wheel_radius");
    match robot_err(&typo) {
        ConfigError::Parse { file, line, message, .. } => {
            assert_eq!(file, Path::new("robots/ugv.toml"));
            assert!(message.contains("unknown field `wheel_radius`"), "{message}");
            assert_eq!(line, 14, "{message}"); // the line of `wheel_radius` in ugv-odrive.toml
        }
        other => panic!("expected a parse error, got {other}"),
    }
    let missing = profiles::ROBOT_UGV_ODRIVE.replace("command_timeout_s = 0.2\n", "");
    let msg = robot_err(&missing).to_string();
    assert!(msg.starts_with("robots/ugv.toml:") && msg.contains("missing field `command_timeout_s`"), "{msg}");
}

#[test]
fn driver_fields_must_match_the_protocol_and_kind() {
    let wrong = profiles::ROBOT_UGV_ODRIVE.replace("protocol = \"odrive-can\"", "protocol = \"unitree-go1-udp\"");
    let msg = robot_err(&wrong).to_string();
    assert!(msg.contains("robots/ugv.toml: driver.protocol must be a protocol for kind = \"diff_drive\""), "{msg}");
    assert!(msg.contains("driver.interface must be absent for protocol \"unitree-go1-udp\", got a value"), "{msg}");
    assert!(msg.contains("driver.robot_addr must be set for protocol \"unitree-go1-udp\", got missing"), "{msg}");

    let unknown = profiles::ROBOT_UGV_ODRIVE.replace("protocol = \"odrive-can\"", "protocol = \"odrive-usb\"");
    let msg = robot_err(&unknown).to_string();
    assert!(msg.contains("driver.protocol must be one of \"odrive-can\", \"agilex-can\", \"odrive-serial\", \"unitree-go1-udp\", \"unitree-go2-dds\", got \"odrive-usb\""), "{msg}");

    let same = profiles::ROBOT_UGV_ODRIVE.replace("right_node_id = 1", "right_node_id = 0");
    assert!(robot_err(&same).to_string().contains("driver.right_node_id must be different from driver.left_node_id (0), got 0"));

    let slow = profiles::ROBOT_SCOUT_MINI.replace("command_rate_hz = 50.0", "command_rate_hz = 20.0");
    assert!(robot_err(&slow).to_string().contains("driver.command_rate_hz must be within 50..=500, got 20"));
}

#[test]
fn kind_specific_sections() {
    let no_kin = profiles::ROBOT_UGV_ODRIVE.replace("[kinematics]", "[unused]");
    // `[unused]` is an unknown section: a parse error naming it.
    assert!(robot_err(&no_kin).to_string().contains("unknown field `unused`"));

    let quad_lat = profiles::ROBOT_GO1.replace("max_lateral_m_s = 0.4\n", "");
    assert!(robot_err(&quad_lat).to_string().contains("limits.max_lateral_m_s must be a value for kind = \"quadruped\", got missing"));

    let bad_name = profiles::ROBOT_GO1.replace("name = \"go1\"", "name = \"Go 1\"");
    assert!(robot_err(&bad_name).to_string().contains("robots/ugv.toml: name must be 1..=32 characters"));
}

#[test]
fn body_outline_is_parsed_and_checked_against_the_body_box() {
    // ugv-odrive's body box: 0.60 x 0.45 x 0.30 m, bottom 0.05 m up.
    let with = |outline: &str| profiles::ROBOT_UGV_ODRIVE.replace("base_height_m = 0.05\n", &format!("base_height_m = 0.05\noutline_m = {outline}\n"));
    let good = "[[0.3, 0.2, 0.05], [0.3, -0.2, 0.05], [-0.3, -0.2, 0.05], [-0.3, 0.2, 0.35], [0.1, 0.0, 0.35]]";
    let r = RobotConfig::from_toml_str(&with(good), "robots/ugv.toml").unwrap();
    let o = r.body.outline_m.as_deref().unwrap();
    assert_eq!(o.len(), 5);
    assert_eq!(o[3], [-0.3, 0.2, 0.35]);
    assert!(RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "robots/ugv.toml").unwrap().body.outline_m.is_none());

    let few = robot_err(&with("[[0.3, 0.2, 0.0], [0.3, -0.2, 0.0], [-0.3, 0.0, 0.3]]")).to_string();
    assert!(few.contains("robots/ugv.toml: body.outline_m must be 4..=256 points [x, y, z], got 3 points"), "{few}");
    // Millimetres typed as metres, a point under the ground: named by index, with the bounds.
    let mm = robot_err(&with("[[300.0, 0.2, 0.05], [0.3, -0.2, 0.05], [-0.3, -0.2, -0.1], [-0.3, 0.2, 0.35]]")).to_string();
    assert!(mm.contains("body.outline_m[0] must be a finite point within the body box grown by 20 % + 2 cm (|x| <= 0.440, |y| <= 0.335, -0.020 <= z <= 0.430; m, robot frame), got [300, 0.2, 0.05]"), "{mm}");
    assert!(mm.contains("got [300, 0.2, 0.05]"), "{mm}");
    assert!(mm.contains("body.outline_m[2] must be") && mm.contains("got [-0.3, -0.2, -0.1]"), "{mm}");
    assert!(!mm.contains("body.outline_m[1]"), "{mm}");
    let nan = robot_err(&with("[[nan, 0.2, 0.05], [0.3, -0.2, 0.05], [-0.3, -0.2, 0.05], [-0.3, 0.2, 0.35]]")).to_string();
    assert!(nan.contains("body.outline_m[0] must be a finite point") && nan.contains("got [nan, 0.2, 0.05]"), "{nan}");
    // Points on one plane are not a shape.
    let flat = robot_err(&with("[[0.3, 0.2, 0.1], [0.3, -0.2, 0.1], [-0.3, -0.2, 0.1], [-0.3, 0.2, 0.1]]")).to_string();
    assert!(flat.contains("body.outline_m must be points spanning at least 1 cm along each of x, y and z, got spans 0.6 x 0.4 x 0 m"), "{flat}");
    let short = robot_err(&with("[[0.3, 0.2], [0.3, -0.2, 0.1]]")).to_string();
    assert!(short.starts_with("robots/ugv.toml:12:") && short.contains("expected an array of length 3"), "{short}");
}

#[test]
fn shipped_profiles_parse_to_the_expected_platforms() {
    let ugv = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "robots/ugv-odrive.toml").unwrap();
    assert_eq!(ugv.kind, RobotKind::DiffDrive);
    assert!(matches!(ugv.driver.protocol, DriverProtocol::OdriveCan(ref c) if c.left_node_id == 0 && c.right_node_id == 1));
    assert_eq!(ugv.network.key_file, Path::new("/etc/dreamtonav/robot.key"));

    let go1 = RobotConfig::from_toml_str(profiles::ROBOT_GO1, "robots/go1.toml").unwrap();
    assert!(matches!(go1.platform, Platform::Quadruped { max_lateral_m_s } if (max_lateral_m_s - 0.4).abs() < 1e-12));
    assert!(matches!(go1.driver.protocol, DriverProtocol::UnitreeGo1Udp(ref c) if c.state_crc == Go1StateCrc::Sdk && c.robot_addr.port() == 8082));

    let scout = RobotConfig::from_toml_str(profiles::ROBOT_SCOUT_MINI, "robots/scout-mini.toml").unwrap();
    assert!(matches!(scout.driver.protocol, DriverProtocol::AgilexCan(ref c) if c.odometry_right_sign == 1.0));

    let serial = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE_SERIAL, "robots/ugv-odrive-serial.toml").unwrap();
    assert!(matches!(serial.driver.protocol, DriverProtocol::OdriveSerial(ref c) if c.checksum && c.baud == 115_200));

    // Files on disk match the embedded copies, and a relative key file resolves next to the robot file.
    for (name, text) in profiles::ROBOTS {
        let on_disk = std::fs::read_to_string(profiles::source_dir().join(name)).unwrap();
        assert_eq!(&on_disk, text, "{name}");
    }
    let rel = RobotConfig::load(fixture("bad-track-width.toml").with_file_name("none.toml"));
    assert!(matches!(rel, Err(ConfigError::Io { .. })));
    let ok_rel = profiles::ROBOT_GO1.replace("/etc/dreamtonav/robot.key", "keys/go1.key");
    let r = RobotConfig::from_toml_str(&ok_rel, "/opt/robots/go1.toml").unwrap();
    assert_eq!(r.network.key_file, Path::new("/opt/robots/keys/go1.key"));
}

#[test]
fn camera_errors() {
    let text = profiles::CAMERA_ELEVATED_1280X704.replace("cx = 640.0", "cx = 1300.0").replace("height_m = 1.6", "height_m = 0.0");
    let msg = CameraConfig::from_toml_str(&text, "cameras/c.toml").unwrap_err().to_string();
    assert!(msg.contains("cameras/c.toml: intrinsics.cx must be within 0..=1280, got 1300"), "{msg}");
    assert!(msg.contains("cameras/c.toml: mount.height_m must be > 0 and <= 100, got 0"), "{msg}");
    let short = profiles::CAMERA_ELEVATED_1280X704.replace("distortion = [0.0, 0.0, 0.0, 0.0, 0.0]", "distortion = [0.0, 0.0]");
    assert!(matches!(CameraConfig::from_toml_str(&short, "c.toml"), Err(ConfigError::Parse { .. })));
}

#[test]
fn network_rates_ages_and_state_dir_are_validated() {
    for (from, to, field) in [
        ("status_rate_hz = 10.0", "status_rate_hz = 1e-300", "network.status_rate_hz"),
        ("status_rate_hz = 10.0", "status_rate_hz = nan", "network.status_rate_hz"),
        ("max_plan_age_s = 30.0", "max_plan_age_s = 0.0", "network.max_plan_age_s"),
        ("max_plan_age_s = 30.0", "max_plan_age_s = inf", "network.max_plan_age_s"),
        ("state_dir = \"/var/lib/dreamtonav\"", "state_dir = \"\"", "network.state_dir"),
    ] {
        let text = profiles::ROBOT_UGV_ODRIVE.replace(from, to);
        assert_ne!(text, profiles::ROBOT_UGV_ODRIVE, "{from}");
        let e = RobotConfig::from_toml_str(&text, "robots/ugv.toml").unwrap_err();
        assert!(e.field_errors().iter().any(|f| f.field == field), "{to}: {e}");
    }
    let bad_clock = profiles::ROBOT_UGV_ODRIVE.replace("clock = \"synchronized\"", "clock = \"gps\"");
    let e = RobotConfig::from_toml_str(&bad_clock, "robots/ugv.toml").unwrap_err();
    assert!(e.to_string().contains("unknown variant `gps`, expected `synchronized` or `unsynchronized`"), "{e}");
    let rel = profiles::ROBOT_UGV_ODRIVE.replace("state_dir = \"/var/lib/dreamtonav\"", "state_dir = \"state\"");
    let r = RobotConfig::from_toml_str(&rel, "/opt/robots/ugv.toml").unwrap();
    assert_eq!(r.network.state_dir, Path::new("/opt/robots/state"));
}

#[test]
fn go2_dds_driver_is_validated() {
    let go2 = RobotConfig::from_toml_str(profiles::ROBOT_GO2, "robots/go2.toml").unwrap();
    assert_eq!(go2.kind, RobotKind::Quadruped);
    let DriverProtocol::UnitreeGo2Dds(c) = &go2.driver.protocol else { panic!("{:?}", go2.driver.protocol) };
    assert_eq!((c.interface.as_str(), c.domain_id, c.motion_service.as_deref()), ("eth0", 0, Some("mcf")));

    // motion_service is optional.
    let plain = profiles::ROBOT_GO2.replace("motion_service = \"mcf\"", "");
    let r = RobotConfig::from_toml_str(&plain, "robots/go2.toml").unwrap();
    assert!(matches!(r.driver.protocol, DriverProtocol::UnitreeGo2Dds(ref c) if c.motion_service.is_none()));

    let err = |text: String| RobotConfig::from_toml_str(&text, "robots/go2.toml").unwrap_err().to_string();
    let msg = err(profiles::ROBOT_GO2.replace("domain_id = 0", "domain_id = 233"));
    assert!(msg.contains("robots/go2.toml: driver.domain_id must be within 0..=232, got 233"), "{msg}");
    let msg = err(profiles::ROBOT_GO2.replace("domain_id = 0\n", ""));
    assert!(msg.contains("driver.domain_id must be set for protocol \"unitree-go2-dds\", got missing"), "{msg}");
    let msg = err(profiles::ROBOT_GO2.replace("interface = \"eth0\"", "interface = \"\""));
    assert!(msg.contains("driver.interface must be a network interface name"), "{msg}");
    let msg = err(profiles::ROBOT_GO2.replace("motion_service = \"mcf\"", "motion_service = \"m c f\""));
    assert!(msg.contains("driver.motion_service must be a service name"), "{msg}");
    let msg = err(profiles::ROBOT_GO2.replace("domain_id = 0", "domain_id = 0\nstate_crc = \"sdk\""));
    assert!(msg.contains("driver.state_crc must be absent for protocol \"unitree-go2-dds\", got a value"), "{msg}");
    // The sport API's documented Move ranges.
    let fast = profiles::ROBOT_GO2
        .replace("max_linear_m_s = 1.0", "max_linear_m_s = 3.0")
        .replace("max_lateral_m_s = 0.4", "max_lateral_m_s = 1.5")
        .replace("max_angular_rad_s = 1.5", "max_angular_rad_s = 5.0");
    let msg = err(fast);
    assert!(msg.contains("limits.max_linear_m_s must be > 0 and <= 2.5, got 3"), "{msg}");
    assert!(msg.contains("limits.max_lateral_m_s must be > 0 and <= 1, got 1.5"), "{msg}");
    assert!(msg.contains("limits.max_angular_rad_s must be > 0 and <= 4, got 5"), "{msg}");
    // A diff drive cannot use it.
    let msg = err(profiles::ROBOT_UGV_ODRIVE.replace("protocol = \"odrive-can\"", "protocol = \"unitree-go2-dds\""));
    assert!(msg.contains("driver.protocol must be a protocol for kind = \"diff_drive\""), "{msg}");
}

#[test]
fn body_reference_point_defaults_to_the_box_centre_and_stays_inside_it() {
    // ugv-odrive's body box: 0.60 x 0.45 m.
    let with = |lines: &str| profiles::ROBOT_UGV_ODRIVE.replace("base_height_m = 0.05\n", &format!("base_height_m = 0.05\n{lines}\n"));
    let plain = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "robots/ugv.toml").unwrap();
    assert_eq!(plain.body.reference_m(), (0.0, 0.0));
    let r = RobotConfig::from_toml_str(&with("reference_x_m = -0.12\nreference_y_m = 0.02"), "robots/ugv.toml").unwrap();
    assert_eq!(r.body.reference_m(), (-0.12, 0.02));
    let out = robot_err(&with("reference_x_m = 0.5")).to_string();
    assert!(out.contains("robots/ugv.toml: body.reference_x_m must be within -0.3..=0.3, got 0.5"), "{out}");
    let out = robot_err(&with("reference_y_m = -0.3")).to_string();
    assert!(out.contains("body.reference_y_m must be within -0.225..=0.225, got -0.3"), "{out}");
}
