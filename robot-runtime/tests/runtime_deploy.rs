//! Deployment files: the systemd unit passes `systemd-analyze verify` without a single
//! warning (skipped, with the reason, where systemd-analyze is missing; a failure under CI,
//! where `.ci/setup` installs it), a deliberately broken
//! copy does not (so the check can fail), and the unit keeps the properties the runtime relies
//! on. `dtn-robot check-config` accepts a good robot file and names the field of a bad one.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::process::Command;

const UNIT: &str = include_str!("../deploy/dtn-robot.service");
const BIN: &str = env!("CARGO_BIN_EXE_dtn-robot");

fn verify(text: &str, name: &str) -> Option<(bool, String)> {
    let dir = std::env::temp_dir().join(format!("dtn-unit-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dtn-robot.service");
    // The unit names /usr/local/bin/dtn-robot; verify checks that it is executable.
    std::fs::write(&path, text.replace("/usr/local/bin/dtn-robot", BIN)).unwrap();
    let out = match Command::new("systemd-analyze").arg("verify").arg(&path).output() {
        Ok(o) => o,
        Err(e) => {
            assert!(!ci::ci(), "CI is set and systemd-analyze is not available ({e}); apt-get install systemd");
            println!("SKIPPED: systemd-analyze is not available here ({e})");
            return None;
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // Only complaints about our unit count (a host may warn about its own units).
    let ours: Vec<&str> = stderr.lines().filter(|l| l.contains("dtn-robot.service")).collect();
    Some((out.status.success() && ours.is_empty(), ours.join("\n")))
}

#[test]
fn systemd_unit_verifies_cleanly() {
    let Some((ok, msg)) = verify(UNIT, "good") else { return };
    assert!(ok, "systemd-analyze verify complained:\n{msg}");
    let broken = UNIT.replace("Type=notify", "Type=notifyy").replace("WatchdogSec=5", "WatchdogSecs=5");
    let (ok, msg) = verify(&broken, "bad").unwrap();
    assert!(!ok, "a broken unit must be reported");
    assert!(msg.contains("notifyy") && msg.contains("WatchdogSecs"), "{msg}");
}

#[test]
fn unit_keeps_the_runtime_contract() {
    for line in [
        "Type=notify",
        "User=dreamtonav",
        "ExecStart=/usr/local/bin/dtn-robot up --config /etc/dreamtonav/robot.toml --realtime try --cmd-spin-us 200",
        "LimitRTPRIO=50",
        "LimitMEMLOCK=infinity",
        "Restart=on-failure",
        "RestartPreventExitStatus=78",
        "KillMode=mixed",
        "StandardError=journal",
        "PrivateTmp=no",
        "StateDirectory=dreamtonav",
    ] {
        assert!(UNIT.lines().any(|l| l.trim() == line), "missing {line}");
    }
    let wd = UNIT.lines().find_map(|l| l.strip_prefix("WatchdogSec=")).unwrap();
    assert!(wd.parse::<u32>().unwrap() >= 2);
    assert_eq!(robot_runtime::cli::EXIT_CONFIG, 78);
}

#[test]
fn check_config_accepts_good_files_and_names_the_bad_field() {
    let dir = std::env::temp_dir().join(format!("dtn-cc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    hw_config::key::write_key_file(&dir.join("robot.key"), "00112233445566778899aabbccddeeff").unwrap();
    let good = hw_config::profiles::ROBOT_UGV_ODRIVE
        .lines()
        .map(|l| {
            if l.starts_with("key_file") {
                "key_file = \"robot.key\"".to_string()
            } else if l.starts_with("state_dir") {
                "state_dir = \"state\"".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("good.toml"), &good).unwrap();
    let out = Command::new(BIN).args(["check-config", "--config"]).arg(dir.join("good.toml")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("ugv-odrive"));

    let bad = good.replace("track_width_m = 0.40", "track_width_m = -0.3");
    std::fs::write(dir.join("bad.toml"), bad).unwrap();
    let out = Command::new(BIN).args(["check-config", "--config"]).arg(dir.join("bad.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("field   : kinematics.track_width_m"), "{err}");
    assert!(err.contains("bad.toml"), "{err}");

    let nokey = good.replace("key_file = \"robot.key\"", "key_file = \"missing.key\"");
    std::fs::write(dir.join("nokey.toml"), nokey).unwrap();
    let out = Command::new(BIN).args(["check-config", "--config"]).arg(dir.join("nokey.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("field   : network.key_file"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
