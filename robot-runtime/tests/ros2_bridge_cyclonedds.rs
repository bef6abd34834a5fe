//! `dtn-robot ros2-bridge` against an independent DDS implementation: Eclipse Cyclone DDS
//! (PyPI `cyclonedds`, `tests/support/ros2_cyclone_listen.py`) subscribes to the rmw topic and type
//! names (`rt/odom`, `nav_msgs::msg::dds_::Odometry_`, …) with the ROS 2 message layouts
//! declared in Python and rclcpp's default QoS, on loopback, while the bridge (RustDDS) relays
//! what this test publishes on IPC. A mismatch in names, layout or QoS shows as no samples or
//! wrong values; the plan, published before the subscriber exists, must still arrive (latched).
//!
//! Needs python3 with cyclonedds (`pip install -r .ci/requirements.txt`); without it the test
//! prints `SKIPPED: <reason>` and passes, unless CI is set.

#![cfg(feature = "ros2-bridge")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;
#[path = "../../tests/support/cyclone.rs"]
mod cyclone;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hw_config::{RobotConfig, profiles};
use robot_runtime::clock::monotonic_now_ns;
use robot_runtime::ipc::{IpcContext, IpcSettings, Topic};
use robot_runtime::ros2_bridge::{BridgeOptions, run};
use shared_types::geometry::Pose2;
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry, PathPoint, PlanBuffer, VelocityCommand};

#[test]
fn cyclone_dds_reads_the_bridge_s_ros2_topics() {
    if !cyclone::available(ci::ci()) {
        return;
    }
    let settings = IpcSettings::unique_for_test("ros2br");
    let domain = (std::process::id() % 50) as u16 * 2 + 131;
    let cfg = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
    let stop = Arc::new(AtomicBool::new(false));

    // The bridge.
    let (s2, st2) = (settings.clone(), stop.clone());
    let bridge = std::thread::spawn(move || {
        let opts = BridgeOptions { domain_id: domain, interface: Some("lo".into()), tf: true, duration: None };
        run(&cfg, &s2, &opts, &st2).unwrap()
    });
    // The robot's side of IPC: a plan once (before any ROS 2 subscriber exists), then odometry,
    // commands and status at 50 Hz.
    let ctx = IpcContext::open("test_robot", &settings).unwrap();
    let mut plan_pub = ctx.publisher::<PlanBuffer>(Topic::Plan).unwrap();
    let mut odom_pub = ctx.publisher::<Odometry>(Topic::Odom).unwrap();
    let mut cmd_pub = ctx.publisher::<VelocityCommand>(Topic::Cmd).unwrap();
    let mut drv_pub = ctx.publisher::<DriverStatus>(Topic::DriverStatus).unwrap();
    let mut fol_pub = ctx.publisher::<FollowerStatus>(Topic::FollowerStatus).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let mut plan = PlanBuffer::EMPTY;
    plan.plan_id = 21;
    plan.start = Pose2::new(1.5, -0.25, 0.0);
    plan.len = 3;
    plan.points[0] = PathPoint { x_m: 2.0, y_m: -0.25, speed_limit_m_s: 0.4 };
    plan.points[1] = PathPoint { x_m: 2.5, y_m: 0.0, speed_limit_m_s: 0.4 };
    plan.points[2] = PathPoint { x_m: 3.0, y_m: 0.5, speed_limit_m_s: 0.4 };
    plan_pub.publish(plan, monotonic_now_ns()).unwrap();
    std::thread::sleep(Duration::from_millis(300));

    let script = cyclone::listener();
    let mut child = Command::new("python3")
        .arg(&script)
        .args([domain.to_string(), "8".into()])
        .env("CYCLONEDDS_URI", cyclone::LOOPBACK)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let lines = std::thread::spawn(move || BufReader::new(out).lines().map_while(Result::ok).inspect(|l| println!("cyclone: {l}")).collect::<Vec<String>>());
    let end = Instant::now() + Duration::from_secs(9);
    let mut k = 0u32;
    while Instant::now() < end && child.try_wait().unwrap().is_none() {
        k += 1;
        let x = 0.01 * k as f32;
        odom_pub.publish(Odometry { pose: Pose2::new(x, 0.5, 0.25), vx_m_s: 0.3, yaw_rate_rad_s: -0.125, ..Odometry::default() }, monotonic_now_ns()).unwrap();
        cmd_pub.publish(VelocityCommand { vx_m_s: 0.3, yaw_rate_rad_s: -0.125, mode: 1, ..VelocityCommand::default() }, monotonic_now_ns()).unwrap();
        drv_pub.publish(DriverStatus { state: 1, commands_received: u64::from(k), battery_v: 24.5, ..DriverStatus::default() }, monotonic_now_ns()).unwrap();
        fol_pub.publish(FollowerStatus { state: 1, has_plan: 1, plan_id: 21, progress: 0.5, ..FollowerStatus::default() }, monotonic_now_ns()).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = child.wait().unwrap();
    stop.store(true, Ordering::Relaxed);
    let counts = bridge.join().unwrap();
    println!("bridge published {counts:?}");
    assert!(status.success(), "the Cyclone listener failed: {status}");
    let lines = lines.join().unwrap();
    let summary = lines.iter().find_map(|l| l.strip_prefix("SUMMARY ")).expect("no SUMMARY from the Cyclone listener");
    let v: serde_json::Value = serde_json::from_str(summary).unwrap();
    for topic in ["/dreamtonav/plan", "/odom", "/tf", "/cmd_vel", "/dreamtonav/driver_status", "/dreamtonav/follower_status"] {
        assert!(v["counts"][topic].as_u64().unwrap_or(0) > 0, "no {topic} samples reached Cyclone: {v}");
    }
    assert!(v["counts"]["/odom"].as_u64().unwrap() > 100, "{v}");
    let last = &v["last"];
    // The plan: the start and the three waypoints, in map, as published (f32 → f64 exactly).
    assert_eq!(last["/dreamtonav/plan"]["frame"], "map");
    let pts: Vec<(f64, f64)> = last["/dreamtonav/plan"]["points"].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect();
    assert_eq!(pts, [(1.5, -0.25), (2.0, -0.25), (2.5, 0.0), (3.0, 0.5)]);
    let o = &last["/odom"];
    assert_eq!((o["frame"].as_str(), o["child"].as_str()), (Some("odom"), Some("base_link")));
    assert_eq!(o["y"].as_f64(), Some(0.5));
    assert!((o["vx"].as_f64().unwrap() - 0.3).abs() < 1e-6 && o["wz"].as_f64() == Some(-0.125), "{o}");
    assert!(o["stamp_sec"].as_i64().unwrap() > 1_600_000_000, "the stamp is Unix time: {o}");
    assert_eq!((last["/tf"]["parent"].as_str(), last["/tf"]["child"].as_str()), (Some("odom"), Some("base_link")));
    assert!((last["/cmd_vel"]["vx"].as_f64().unwrap() - 0.3).abs() < 1e-6, "{v}");
    assert_eq!(last["/dreamtonav/driver_status"]["state"], "Ready");
    assert_eq!(last["/dreamtonav/driver_status"]["battery_v"].as_f64(), Some(24.5));
    assert_eq!((last["/dreamtonav/follower_status"]["state"].as_str(), last["/dreamtonav/follower_status"]["plan_id"].as_u64()), (Some("Following"), Some(21)));
}
