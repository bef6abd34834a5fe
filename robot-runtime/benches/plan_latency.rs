//! TCP receive → follower start: a planner on loopback sends a plan to the real gateway; the
//! real follower loop (50 Hz, woken by the plan's event) takes it on; a simulated driver
//! watches `dtn/cmd`. Measured: client send → first non-zero command on `dtn/cmd`, over
//! `DTN_BENCH_TRIALS` (default 50) plans, each followed by a Stop. Prints p50 / p99 / max.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hw_config::{RobotConfig, profiles};
use robot_runtime::clock::{MonotonicClock, monotonic_now_ns};
use robot_runtime::gateway::{self, GatewayOptions};
use robot_runtime::ipc::{IpcContext, IpcSettings, Topic};
use shared_types::ipc::{DriverStatus, Odometry, VelocityCommand};
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PlannerMessage, PoseMm, Stop, Waypoint};
use shared_types::robot_to_planner::{AckResult, RobotMessage};
use shared_types::state::DriverState;
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header};

fn read_ack(s: &mut TcpStream, key: &AuthKey, guard: &mut ReplayGuard) -> AckResult {
    loop {
        let mut h = [0u8; HEADER_LEN];
        s.read_exact(&mut h).unwrap();
        let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
        buf[..HEADER_LEN].copy_from_slice(&h);
        s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
        if let RobotMessage::Ack(a) = RobotMessage::decode(&buf, key, guard).unwrap().message {
            return a.result;
        }
    }
}

fn main() {
    let trials: usize = std::env::var("DTN_BENCH_TRIALS").ok().and_then(|v| v.parse().ok()).unwrap_or(50);
    let s = IpcSettings::unique_for_test("plan");
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
    cfg.network.state_dir = std::env::temp_dir().join(format!("dtn-bench-plan-latency-{}", std::process::id()));
    let stop = Arc::new(AtomicBool::new(false));
    let (c, ss, st) = (cfg.clone(), s.clone(), stop.clone());
    let follower = std::thread::spawn(move || robot_runtime::follower::process::run(&c, &ss, &MonotonicClock, &st).unwrap());
    // Simulated driver: odometry at 100 Hz at the origin, status at 10 Hz.
    let (ss, st) = (s.clone(), stop.clone());
    let driver = std::thread::spawn(move || {
        let ctx = IpcContext::open("bench_driver", &ss).unwrap();
        let mut o = ctx.publisher::<Odometry>(Topic::Odom).unwrap();
        let mut d = ctx.publisher::<DriverStatus>(Topic::DriverStatus).unwrap();
        let mut i = 0u64;
        while !st.load(Ordering::Relaxed) {
            let now = monotonic_now_ns();
            o.publish(Odometry::default(), now).unwrap();
            if i.is_multiple_of(10) {
                d.publish(DriverStatus { state: DriverState::Ready as u8, ..Default::default() }, now).unwrap();
            }
            i += 1;
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    let key = AuthKey::new([1u8; 32]).unwrap();
    let gw = gateway::start(&cfg, key.clone(), &s, GatewayOptions::default(), "127.0.0.1:0".parse().unwrap()).unwrap();
    let ctx = IpcContext::open("bench_cmd_watch", &s).unwrap();
    let cmds = ctx.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
    std::thread::sleep(Duration::from_millis(1500));

    let mut sock = TcpStream::connect(gw.local_addr()).unwrap();
    sock.set_nodelay(true).unwrap();
    let mut seq = SequenceCounter::starting_now(SenderId(3));
    let mut guard = ReplayGuard::new();
    let mut lat = Vec::new();
    for t in 0..trials {
        let waypoints = (1..=100).map(|i| Waypoint::from_metres(i as f64 * 0.02, 0.0, None).unwrap()).collect();
        let plan = Plan {
            plan_id: PlanId(t as u32 + 1),
            robot: RobotName::try_from("ugv-odrive").unwrap(),
            created_unix_ms: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_millis() as u64,
            frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1000, camera_pitch_mrad: 0, camera_roll_mrad: 0 },
            start: PoseMm::default(),
            waypoints,
            goal_tolerance_mm: 20,
            max_speed_mm_s: 500,
        };
        let bytes = PlannerMessage::Plan(plan).encode(&mut seq, &key).unwrap();
        let _ = cmds.take_latest();
        let t0 = monotonic_now_ns();
        sock.write_all(&bytes).unwrap();
        let mut started = None;
        while started.is_none() && monotonic_now_ns() - t0 < 2_000_000_000 {
            cmds.wait(Duration::from_millis(100));
            cmds.drain(|c| {
                if started.is_none() && (c.vx_m_s != 0.0 || c.yaw_rate_rad_s != 0.0) {
                    started = Some(monotonic_now_ns());
                }
            })
            .unwrap();
        }
        assert_eq!(read_ack(&mut sock, &key, &mut guard), AckResult::Accepted);
        lat.push(started.expect("follower started") - t0);
        sock.write_all(&PlannerMessage::Stop(Stop {}).encode(&mut seq, &key).unwrap()).unwrap();
        assert_eq!(read_ack(&mut sock, &key, &mut guard), AckResult::Accepted);
        std::thread::sleep(Duration::from_millis(100));
    }
    gw.stop();
    stop.store(true, Ordering::Relaxed);
    let _ = follower.join();
    let _ = driver.join();
    lat.sort_unstable();
    let p = |q: f64| lat[((lat.len() as f64 - 1.0) * q).round() as usize] as f64 / 1e3;
    println!(
        "plan_latency TCP send -> first non-zero dtn/cmd (gateway + follower 50 Hz): n={} p50={:.0} us p99={:.0} us max={:.0} us",
        lat.len(),
        p(0.5),
        p(0.99),
        p(1.0)
    );
}
