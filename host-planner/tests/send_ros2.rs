//! `dreamtonav send --ros2 TOPIC` against an independent DDS implementation: Eclipse Cyclone DDS
//! (PyPI `cyclonedds`, `tests/support/ros2_cyclone_listen.py`, the ROS 2 message layouts declared
//! in Python) subscribes to `rt/<topic>` as `nav_msgs::msg::dds_::Path_`, reliable and transient
//! local, on loopback. The listener starts a second after the plan is written, so the plan must
//! reach it as latched (historical) data; the path must equal plan.json (start then waypoints,
//! within 1 mm: the wire's quantisation), in frame `map`, and `send` must report the
//! acknowledgement. Then with no subscriber `send` must say the plan was not delivered.
//!
//! Needs python3 with cyclonedds (`pip install -r .ci/requirements.txt`); without it the test
//! prints `SKIPPED: <reason>` and passes, unless CI is set.
#![cfg(feature = "ros2")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;
#[path = "../../tests/support/cyclone.rs"]
mod cyclone;

use std::process::{Command, Stdio};
use std::time::Duration;

const PLAN: &str = r#"{
  "plan_id": 4242,
  "robot": "ugv-odrive",
  "start": { "x_m": 1.6, "y_m": -0.2, "yaw_rad": 0.3 },
  "waypoints": [ { "x_m": 2.0, "y_m": 0.0 }, { "x_m": 2.5, "y_m": 0.3, "speed_cap_m_s": 0.3 }, { "x_m": 3.1234, "y_m": 0.3 } ],
  "goal_tolerance_m": 0.05,
  "max_speed_m_s": 0.4
}"#;

#[test]
fn cyclone_dds_gets_the_plan_as_a_latched_nav_msgs_path() {
    if !cyclone::available(ci::ci()) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("dtn-send-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan = dir.join("plan.json");
    std::fs::write(&plan, PLAN).unwrap();
    let domain = (std::process::id() % 50) as u16 * 2 + 130;
    let bin = env!("CARGO_BIN_EXE_dreamtonav");

    let send = Command::new(bin)
        .args(["send", "--ros2", "/dtn_test/plan", "--interface", "lo", "--timeout-s", "60", "--domain-id", &domain.to_string()])
        .arg(&plan)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let script = cyclone::listener();
    let listen = Command::new("python3")
        .arg(&script)
        .args([domain.to_string().as_str(), "45", "--plan-topic", "/dtn_test/plan", "--only-plan"])
        .env("CYCLONEDDS_URI", cyclone::LOOPBACK)
        .output()
        .unwrap();
    let sent = send.wait_with_output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&sent.stdout), String::from_utf8_lossy(&sent.stderr));
    println!("send: {out}{err}");
    let lines = String::from_utf8_lossy(&listen.stdout).to_string();
    println!("cyclone: {lines}{}", String::from_utf8_lossy(&listen.stderr));
    assert!(listen.status.success(), "the Cyclone listener failed");
    assert!(sent.status.success(), "send --ros2 failed: {out}{err}");
    assert!(out.contains("acknowledged by 1 subscriber(s)") && out.contains("rt/dtn_test/plan"), "{out}");

    let summary = lines.lines().find_map(|l| l.strip_prefix("SUMMARY ")).expect("no SUMMARY from the Cyclone listener");
    let v: serde_json::Value = serde_json::from_str(summary).unwrap();
    assert_eq!(v["counts"]["/dreamtonav/plan"], 1, "{v}");
    let p = &v["last"]["/dreamtonav/plan"];
    assert_eq!(p["frame"], "map");
    assert_eq!(p["pose_frames"], serde_json::json!(["map"]));
    let want = [(1.6, -0.2), (2.0, 0.0), (2.5, 0.3), (3.1234, 0.3)];
    let got: Vec<(f64, f64)> = p["points"].as_array().unwrap().iter().map(|q| (q[0].as_f64().unwrap(), q[1].as_f64().unwrap())).collect();
    assert_eq!(got.len(), want.len(), "{p}");
    for (g, w) in got.iter().zip(want) {
        assert!((g.0 - w.0).abs() <= 0.001 && (g.1 - w.1).abs() <= 0.001, "{g:?} vs {w:?}");
    }
    let yaw: Vec<f64> = p["yaw"].as_array().unwrap().iter().map(|y| y.as_f64().unwrap()).collect();
    assert!((yaw[0] - 0.3).abs() < 2e-3, "the first pose has the start's yaw: {yaw:?}");
    assert!((yaw[1] - 0.3f64.atan2(0.5)).abs() < 1e-2 && yaw[3].abs() < 1e-6, "the others face along the path: {yaw:?}");
    assert!(p["stamp_sec"].as_i64().unwrap() > 1_600_000_000, "wall-clock stamp: {p}");

    // Nobody listening: not delivered, said, and a failing exit code.
    let alone = Command::new(bin)
        .args(["send", "--ros2", "/dtn_test/nobody", "--interface", "lo", "--timeout-s", "2", "--domain-id", &(domain + 1).to_string()])
        .arg(&plan)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&alone.stdout);
    assert_eq!(alone.status.code(), Some(10), "{out}");
    assert!(out.contains("NOT DELIVERED: 0 subscriber(s) matched"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
