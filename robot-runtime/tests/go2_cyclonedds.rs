//! Interop beyond our own simulator: the Go2 driver (RustDDS) against a robot stand-in on
//! Eclipse Cyclone DDS — the robot's DDS — from PyPI `cyclonedds`, with the SDK's type names
//! and layout declared in Python and serialized by Cyclone (`scripts/go2_cyclone_robot.py`).
//! A mismatch in type names, layout or QoS fails here: no match (start-up never finishes) or
//! wrong values (odometry, Move parameters).
//!
//! Needs python3 with cyclonedds (`pip install -r .ci/requirements.txt`). Without it the test
//! prints `SKIPPED: <reason>` and passes — unless the environment variable `CI` is set, where a
//! missing package is a failure. Cyclone is restricted to the loopback interface
//! (`CYCLONEDDS_URI`), on a domain id of this test's own.

#![cfg(feature = "go2")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test harness code outside #[test] fns

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hw_config::RobotConfig;
use hw_config::profiles;
use hw_config::robot::DriverProtocol;
use robot_runtime::clock::{Clock, MonotonicClock};
use robot_runtime::drivers::{self, DriverIpc, DriverIpcError};
use shared_types::ipc::{DriverStatus, MotionMode, Odometry, VelocityCommand};
use shared_types::state::DriverState;

#[derive(Default)]
struct Shared {
    streaming: Option<(f32, f32, f32)>,
    seq: u64,
    odom: Vec<Odometry>,
    status: Vec<DriverStatus>,
}

#[derive(Clone, Default)]
struct TestIpc(Arc<Mutex<Shared>>);

impl DriverIpc for TestIpc {
    fn take_command(&mut self) -> Option<VelocityCommand> {
        let mut s = self.0.lock().unwrap();
        let (vx, vy, w) = s.streaming?;
        s.seq += 1;
        Some(VelocityCommand {
            seq: s.seq,
            timestamp_ns: MonotonicClock.now_ns(),
            vx_m_s: vx,
            vy_m_s: vy,
            yaw_rate_rad_s: w,
            mode: MotionMode::Velocity as u8,
            _reserved: [0; 3],
        })
    }
    fn publish_odometry(&mut self, odom: &Odometry) -> Result<(), DriverIpcError> {
        self.0.lock().unwrap().odom.push(*odom);
        Ok(())
    }
    fn publish_status(&mut self, status: &DriverStatus) -> Result<(), DriverIpcError> {
        self.0.lock().unwrap().status.push(*status);
        Ok(())
    }
    fn wait(&mut self, timeout_ns: u64) {
        std::thread::sleep(Duration::from_nanos(timeout_ns));
    }
}

/// Whether python3 can import cyclonedds; prints SKIPPED (or fails under CI) otherwise.
fn cyclonedds_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cyclonedds.domain"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        let reason = "python3 with cyclonedds not found (pip install -r .ci/requirements.txt)";
        if std::env::var_os("CI").is_some() {
            panic!("{reason}, and CI is set");
        }
        println!("SKIPPED: {reason}");
    }
    ok
}

/// Cyclone on loopback only; unicast discovery to this host (loopback has no multicast flag).
const CYCLONE_LOOPBACK: &str = "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces></General>\
    <Discovery><Peers><Peer address=\"127.0.0.1\"/></Peers><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>";

fn wait_for(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) -> Duration {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if cond() {
            return t0.elapsed();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("timed out after {timeout:?} waiting for: {what}");
}

type Lines = Arc<Mutex<Vec<String>>>;

/// Starts the Cyclone stand-in (`extra`: its mode argument); returns it, its output lines and
/// the thread reading them, once its endpoints exist.
fn spawn_robot(domain: u16, extra: &[&str]) -> (std::process::Child, Lines, std::thread::JoinHandle<()>) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/go2_cyclone_robot.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .args([domain.to_string(), "25".into()])
        .args(extra)
        .env("CYCLONEDDS_URI", CYCLONE_LOOPBACK)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let out = child.stdout.take().unwrap();
    let l2 = Arc::clone(&lines);
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            println!("robot: {line}");
            l2.lock().unwrap().push(line);
        }
    });
    wait_for("the Cyclone robot's endpoints", Duration::from_secs(30), || lines.lock().unwrap().iter().any(|l| l.starts_with("READY")));
    (child, lines, reader)
}

#[test]
fn go2_driver_interoperates_with_a_cyclone_dds_robot() {
    if !cyclonedds_available() {
        return;
    }
    let domain = (std::process::id() % 100) as u16 * 2 + 21;
    let (mut child, lines, reader) = spawn_robot(domain, &[]);
    let has = |prefix: &str| lines.lock().unwrap().iter().any(|l| l.starts_with(prefix));

    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_GO2, "go2.toml").unwrap();
    let DriverProtocol::UnitreeGo2Dds(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.interface = "lo".into();
    c.domain_id = domain;
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let (mut ipc2, sd) = (ipc.clone(), Arc::clone(&shutdown));
    let driver = std::thread::spawn(move || drivers::run(&cfg, &mut ipc2, &MonotonicClock, &sd));
    let last_status = || ipc.0.lock().unwrap().status.last().copied();

    ipc.0.lock().unwrap().streaming = Some((0.0, 0.0, 0.0));
    let t = wait_for("driver ready (CheckMode, StandUp, BalanceStand over Cyclone)", Duration::from_secs(40), || {
        last_status().is_some_and(|s| s.state() == DriverState::Ready)
    });
    println!("ready after {:.2} s", t.as_secs_f64());
    assert!(has("REQ 1001 0 {}"), "CheckMode reached Cyclone");
    assert!(has("REQ 1004 0 {}") && has("REQ 1002 0 {}"), "StandUp then BalanceStand");

    // Walk: the Moves decode on Cyclone's side, and Cyclone's state decodes on ours.
    ipc.0.lock().unwrap().streaming = Some((0.3, 0.0, 0.0));
    std::thread::sleep(Duration::from_secs(3));
    let o = *ipc.0.lock().unwrap().odom.last().unwrap();
    println!("odometry after 3 s at 0.3 m/s: {o:?}");
    // Relative to the robot's first state (1.0, -0.5, yaw 0.3): straight ahead.
    assert!(o.pose.x_m > 0.5 && o.pose.x_m < 1.0, "{o:?}");
    assert!(o.pose.y_m.abs() < 0.02 && o.pose.yaw_rad.abs() < 0.01, "{o:?}");
    assert!((o.vx_m_s - 0.3).abs() < 0.02 && o.vy_m_s.abs() < 0.02, "body-frame velocity {o:?}");

    // Commands stop: StopMove on the wire (answered: the driver does not resend it).
    ipc.0.lock().unwrap().streaming = None;
    wait_for("StopMove at the Cyclone robot", Duration::from_secs(5), || has("REQ 1003 0 {}"));
    wait_for("driver stopped", Duration::from_secs(5), || last_status().is_some_and(|s| s.state() == DriverState::Stopped));
    shutdown.store(true, Ordering::SeqCst);
    assert!(driver.join().unwrap().is_ok());
    assert_eq!(last_status().unwrap().state(), DriverState::Off);

    drop(child.stdin.take()); // the stand-in ends and prints its summary
    reader.join().unwrap();
    let _ = child.wait();
    let summary = lines.lock().unwrap().iter().find_map(|l| l.strip_prefix("SUMMARY ").map(String::from)).expect("the stand-in's summary");
    println!("Cyclone robot: {summary}");
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!((v["check_mode"].as_i64(), v["stand_up"].as_i64(), v["balance_stand"].as_i64()), (Some(1), Some(1), Some(1)));
    assert!(v["moves"].as_i64().unwrap() > 100, "Moves decoded by Cyclone: {v}");
    assert_eq!(v["moves_ignored"].as_i64(), Some(0), "no Move reached the robot in joint lock");
    assert_eq!(v["decode_errors"].as_i64(), Some(0));
    assert!((v["max_vx"].as_f64().unwrap() - 0.3).abs() < 1e-6, "{v}");
    assert_eq!(v["stop_moves"].as_i64(), Some(2), "one StopMove on stale commands, one at shut-down, each answered once");
}

/// The trap of PROTOCOLS.md: a state writer with the ROS 2 `.msg` layout under the same type
/// name (no `path_point`, `int8 temperature`). Cyclone matches it to our reader by name (RustDDS
/// sends no type information), so the codec must refuse the samples: the driver counts them as
/// errors, never takes the robot for standing, never sends StandUp, and reports why.
#[test]
fn go2_driver_refuses_the_ros2_layout_of_sportmodestate() {
    if !cyclonedds_available() {
        return;
    }
    let domain = (std::process::id() % 100) as u16 * 2 + 23;
    let (mut child, lines, reader) = spawn_robot(domain, &["ros-layout"]);
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_GO2, "go2.toml").unwrap();
    let DriverProtocol::UnitreeGo2Dds(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.interface = "lo".into();
    c.domain_id = domain;
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let (mut ipc2, sd) = (ipc.clone(), Arc::clone(&shutdown));
    let driver = std::thread::spawn(move || drivers::run(&cfg, &mut ipc2, &MonotonicClock, &sd));
    ipc.0.lock().unwrap().streaming = Some((0.0, 0.0, 0.0));
    let last_status = || ipc.0.lock().unwrap().status.last().copied();
    wait_for("start-up to fail for want of a decodable state", Duration::from_secs(30), || {
        last_status().is_some_and(|s| s.state() == DriverState::Fault && s.faults().contains(shared_types::faults::Faults::CONTROLLER_ERROR))
    });
    let st = last_status().unwrap();
    println!("ROS-layout state: {} undecodable samples counted, faults {}", st.io_errors, st.faults());
    assert!(st.io_errors > 10, "the samples were refused: {st:?}");
    assert!(ipc.0.lock().unwrap().odom.is_empty(), "no odometry from misread samples");
    assert!(lines.lock().unwrap().iter().any(|l| l.starts_with("REQ 1001 ")), "CheckMode went through");
    assert!(!lines.lock().unwrap().iter().any(|l| l.starts_with("REQ 1004 ")), "no StandUp without a state");
    shutdown.store(true, Ordering::SeqCst);
    assert!(driver.join().unwrap().is_ok());
    drop(child.stdin.take());
    reader.join().unwrap();
    let _ = child.wait();
}
