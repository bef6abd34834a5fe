//! Fault injection on the real process tree: `dtn-robot up` with the Go1 driver against the
//! Go1 UDP simulator (loopback, no hardware). A plan gets the robot walking; `kill -9` of the
//! follower → the driver's command watchdog brings the platform to rest, the supervisor
//! restarts the follower (which cleans the dead node's IPC resources and comes up idle), and
//! SIGINT to the supervisor stops everything with a summary counting the restart.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "support/go1_loopback.rs"]
mod go1_loopback;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use robot_runtime::clock::monotonic_now_ns;
use robot_runtime::ipc::{IpcContext, IpcSettings, Topic};
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry};
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PlannerMessage, PoseMm, Waypoint};
use shared_types::robot_to_planner::{AckResult, RobotMessage};
use shared_types::state::FollowState;
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header};

const BIN: &str = env!("CARGO_BIN_EXE_dtn-robot");
const KEY_HEX: &str = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}
fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

struct Killer(Vec<Child>);
impl Drop for Killer {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn write_robot(dir: &Path, sim: u16, local: u16, listen: u16) -> PathBuf {
    hw_config::key::write_key_file(&dir.join("robot.key"), KEY_HEX).unwrap();
    let text = go1_loopback::go1_loopback_text(sim, local, listen);
    let p = dir.join("go1.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn pids_of(root: &str, role: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().filter_map(Result::ok) {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        if args.iter().any(|a| a == root) && args.iter().any(|a| a == role) && !args.iter().any(|a| a == "up") {
            out.push(pid);
        }
    }
    out
}

fn wait_until(what: &str, timeout: Duration, f: impl FnMut() -> bool) {
    assert!(wait_for(timeout, f), "timed out waiting for {what}");
}

/// Polls `f` until it holds (true) or `timeout` passes (false).
fn wait_for(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while !f() {
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    true
}

/// What the processes said, for a failure message.
fn diagnosis(dir: &Path, f: Option<FollowerStatus>, d: Option<DriverStatus>, odoms: &[Odometry]) -> String {
    let log = std::fs::read_to_string(dir.join("up.log")).unwrap_or_default();
    let tail: Vec<&str> = log.lines().rev().take(40).collect();
    let tail: Vec<&str> = tail.into_iter().rev().collect();
    format!(
        "follower status: {:?}\ndriver status: {:?}\nodometry samples: {} (last {:?})\nup.log (last 40 lines):\n{}",
        f.map(|f| (f.state(), f.faults(), f.commands_sent)),
        d.map(|d| (d.state(), d.faults(), d.watchdog_stops)),
        odoms.len(),
        odoms.last().map(|o| (o.pose.x_m, o.pose.y_m)),
        tail.join("\n")
    )
}

fn plan() -> Plan {
    let waypoints = (1..=150).map(|i| Waypoint::from_metres(i as f64 * 0.02, 0.0, None).unwrap()).collect();
    Plan {
        plan_id: PlanId(31),
        robot: RobotName::try_from("go1").unwrap(),
        created_unix_ms: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_millis() as u64,
        frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1000, camera_pitch_mrad: 0, camera_roll_mrad: 0 },
        start: PoseMm::default(),
        waypoints,
        goal_tolerance_mm: 20,
        max_speed_mm_s: 500,
    }
}

fn send_plan(port: u16) -> AckResult {
    let key = AuthKey::from_hex(KEY_HEX).unwrap();
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut seq = SequenceCounter::starting_now(SenderId(9));
    s.write_all(&PlannerMessage::Plan(plan()).encode(&mut seq, &key).unwrap()).unwrap();
    let mut guard = ReplayGuard::new();
    loop {
        let mut h = [0u8; HEADER_LEN];
        s.read_exact(&mut h).unwrap();
        let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
        buf[..HEADER_LEN].copy_from_slice(&h);
        s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
        if let RobotMessage::Ack(a) = RobotMessage::decode(&buf, &key, &mut guard).unwrap().message {
            return a.result;
        }
    }
}

#[test]
fn kill_9_follower_stops_the_platform_and_the_supervisor_restarts_it() {
    let dir = std::env::temp_dir().join(format!("dtn-sup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (sim_port, local_port, listen_port) = (free_udp_port(), free_udp_port(), free_port());
    let robot = write_robot(&dir, sim_port, local_port, listen_port);
    let settings = IpcSettings::unique_for_test("sup");
    let mut procs = Killer(Vec::new());
    procs.0.push(
        Command::new(BIN)
            .args(["sim", "go1", "--listen", &format!("127.0.0.1:{sim_port}")])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let log = std::fs::File::create(dir.join("up.log")).unwrap();
    let up = Command::new(BIN)
        .args(["--ipc-root", &settings.root, "--ipc-prefix", &settings.prefix, "up", "--config"])
        .arg(&robot)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let up_pid = up.id();
    procs.0.push(up);

    let ctx = IpcContext::open("observer", &settings).unwrap();
    let fs = ctx.subscriber::<FollowerStatus>(Topic::FollowerStatus).unwrap();
    let ds = ctx.subscriber::<DriverStatus>(Topic::DriverStatus).unwrap();
    let od = ctx.subscriber::<Odometry>(Topic::Odom).unwrap();
    let mut last_f: Option<FollowerStatus> = None;
    let mut last_d: Option<DriverStatus> = None;
    let mut odoms: Vec<Odometry> = Vec::new();
    let poll = |last_f: &mut Option<FollowerStatus>, last_d: &mut Option<DriverStatus>, odoms: &mut Vec<Odometry>| {
        if let Some(f) = fs.take_latest().unwrap() {
            *last_f = Some(f);
        }
        if let Some(d) = ds.take_latest().unwrap() {
            *last_d = Some(d);
        }
        od.drain(|o| odoms.push(o)).unwrap();
    };
    let fresh = |ts: u64| monotonic_now_ns().saturating_sub(ts) < 500_000_000;
    wait_until("follower and driver up", Duration::from_secs(60), || {
        poll(&mut last_f, &mut last_d, &mut odoms);
        last_f.is_some_and(|f| fresh(f.timestamp_ns)) && last_d.is_some_and(|d| fresh(d.timestamp_ns))
    });
    // The gateway listens a moment after the others.
    wait_until("gateway listening", Duration::from_secs(30), || TcpStream::connect(("127.0.0.1", listen_port)).is_ok());
    // Until the gateway has seen the driver and the follower it answers NotReady.
    let mut ack = send_plan(listen_port);
    let deadline = Instant::now() + Duration::from_secs(30);
    while matches!(ack, AckResult::Refused(shared_types::robot_to_planner::RefusalReason::NotReady { .. }))
        && Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(200));
        ack = send_plan(listen_port);
    }
    assert_eq!(ack, AckResult::Accepted);

    // Speed from odometry poses over the last ~100 ms.
    let speed = |odoms: &[Odometry]| -> f64 {
        let Some(last) = odoms.last() else { return 0.0 };
        let Some(prev) = odoms.iter().rev().find(|o| last.timestamp_ns - o.timestamp_ns >= 100_000_000) else { return 0.0 };
        let dt = (last.timestamp_ns - prev.timestamp_ns) as f64 * 1e-9;
        f64::from(last.pose.x_m - prev.pose.x_m).hypot(f64::from(last.pose.y_m - prev.pose.y_m)) / dt
    };
    let walking = wait_for(Duration::from_secs(30), || {
        poll(&mut last_f, &mut last_d, &mut odoms);
        speed(&odoms) > 0.2
    });
    assert!(walking, "timed out waiting for the robot walking\n{}", diagnosis(&dir, last_f, last_d, &odoms));
    let old = pids_of(&settings.root, "follower");
    assert_eq!(old.len(), 1, "one follower: {old:?}");
    let watchdog_stops_before = last_d.map_or(0, |d| d.watchdog_stops);
    let killed_at = Instant::now();
    assert!(Command::new("kill").args(["-9", &old[0].to_string()]).status().unwrap().success());

    wait_until("the platform at rest", Duration::from_secs(10), || {
        poll(&mut last_f, &mut last_d, &mut odoms);
        speed(&odoms) < 0.01 && odoms.last().is_some_and(|o| o.timestamp_ns > 0)
    });
    let stop_s = killed_at.elapsed().as_secs_f64();
    poll(&mut last_f, &mut last_d, &mut odoms);
    println!("platform at rest {stop_s:.3} s after kill -9 of the follower");
    wait_until("the driver to count a watchdog stop", Duration::from_secs(10), || {
        poll(&mut last_f, &mut last_d, &mut odoms);
        last_d.is_some_and(|d| d.watchdog_stops > watchdog_stops_before)
    });

    wait_until("a new follower", Duration::from_secs(30), || {
        let now = pids_of(&settings.root, "follower");
        now.len() == 1 && now[0] != old[0]
    });
    wait_until("the new follower publishing, idle", Duration::from_secs(30), || {
        poll(&mut last_f, &mut last_d, &mut odoms);
        last_f.is_some_and(|f| fresh(f.timestamp_ns) && f.state() == FollowState::Idle && f.commands_sent < 200)
    });

    // SIGINT: orderly shutdown with a summary.
    assert!(Command::new("kill").args(["-INT", &up_pid.to_string()]).status().unwrap().success());
    let mut up = procs.0.pop().unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = up.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "supervisor did not exit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    let text = std::fs::read_to_string(dir.join("up.log")).unwrap();
    assert!(text.contains("removed resources of dead nodes"), "the restarted follower cleaned up:\n{text}");
    let row = text.lines().find(|l| l.starts_with("follower ")).expect("summary row");
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!((cols[1], cols[2]), ("2", "1"), "starts / restarts: {row}");
    assert!(pids_of(&settings.root, "driver").is_empty() && pids_of(&settings.root, "gateway").is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
