//! The gateway end to end over loopback TCP, with the real follower loop and a simulated
//! driver (a kinematic plant) on an isolated IPC root: a good plan is accepted and tracked;
//! bad tag, replay, oversize, out-of-bounds and too many waypoints, far start, speed, length,
//! wrong robot and unknown cancel are refused with the right reason — and while only refused
//! plans were sent, not one non-zero velocity command was published. Connection limit and a
//! stalled client do not block others. A driver fault mid-plan (a lost controller heartbeat)
//! ends the plan with the fault in the status, and the plan is not resumed when it clears.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hw_config::{RobotConfig, profiles};
use robot_runtime::clock::{Clock, MonotonicClock};
use robot_runtime::follower::plant::KinematicPlant;
use robot_runtime::follower::{FollowerParams, Se2};
use robot_runtime::gateway::{self, GatewayOptions};
use robot_runtime::ipc::{IpcContext, IpcSettings, Topic};
use serde::Serialize;
use shared_types::faults::Faults;
use shared_types::ipc::{DriverStatus, Odometry, VelocityCommand};
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{
    Cancel, KIND_PLAN, Ping, Plan, PlanFrame, PlanFrameKind, PlannerMessage, PoseMm, Stop, Waypoint,
};
use shared_types::robot_to_planner::{AckResult, RefusalReason, RobotMessage};
use shared_types::state::{DriverState, FollowState};
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, encode_frame, frame_len_from_header};

const KEY: [u8; 32] = [0x5a; 32];

/// A fresh state folder for one gateway (its replay guard).
fn state_dir(tag: &str) -> std::path::PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let d = std::env::temp_dir().join(format!("dtn-gw-state-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_millis() as u64
}

fn cfg(max_clients: u32) -> RobotConfig {
    let mut c = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap();
    c.network.state_dir = state_dir("cfg");
    c.network.max_clients = max_clients;
    c.network.status_rate_hz = 20.0;
    // The simulated robot's odometry starts at the plan frame's origin: check starts against it.
    c.safety.start_check = hw_config::robot::StartCheck::Odometry;
    c
}

/// A simulated driver: integrates commands on a kinematic plant, publishes odometry at 100 Hz
/// and status at 10 Hz, and records every command it receives. With fault bits set (`faults`)
/// it reports `Fault` and holds zero, as the real driver does.
struct FakeDriver {
    stop: Arc<AtomicBool>,
    faults: Arc<AtomicU32>,
    commands: Arc<Mutex<Vec<VelocityCommand>>>,
    join: Option<std::thread::JoinHandle<()>>,
}

impl FakeDriver {
    fn start(settings: &IpcSettings, cfg: &RobotConfig, start: Se2) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(Mutex::new(Vec::new()));
        let faults = Arc::new(AtomicU32::new(0));
        let (s, c, st, cmds, fl) = (settings.clone(), cfg.clone(), stop.clone(), commands.clone(), faults.clone());
        let join = std::thread::spawn(move || {
            let ctx = IpcContext::open("fake_driver", &s).unwrap();
            let sub = ctx.subscriber::<VelocityCommand>(Topic::Cmd).unwrap();
            let mut odom = ctx.publisher::<Odometry>(Topic::Odom).unwrap();
            let mut status = ctx.publisher::<DriverStatus>(Topic::DriverStatus).unwrap();
            let mut plant = KinematicPlant::new(start, &FollowerParams::from_config(&c));
            let mut cmd = VelocityCommand::default();
            let mut i = 0u64;
            while !st.load(Ordering::Relaxed) {
                sub.drain(|v| {
                    cmds.lock().unwrap().push(v);
                    cmd = v;
                })
                .unwrap();
                let f = fl.load(Ordering::Relaxed);
                let (state, held) = if f == 0 { (DriverState::Ready, cmd) } else { (DriverState::Fault, VelocityCommand::default()) };
                plant.advance(&held, 0.01);
                let now = MonotonicClock.now_ns();
                odom.publish(plant.odometry(now), now).unwrap();
                if i.is_multiple_of(10) {
                    let d = DriverStatus { state: state as u8, faults: f, battery_v: f32::NAN, ..Default::default() };
                    status.publish(d, now).unwrap();
                }
                i += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        });
        Self { stop, faults, commands, join: Some(join) }
    }

    fn set_faults(&self, f: Faults) {
        self.faults.store(f.0, Ordering::Relaxed);
    }

    fn any_nonzero(&self) -> bool {
        self.commands.lock().unwrap().iter().any(|c| c.vx_m_s != 0.0 || c.vy_m_s != 0.0 || c.yaw_rate_rad_s != 0.0)
    }

    fn count(&self) -> usize {
        self.commands.lock().unwrap().len()
    }
}

impl Drop for FakeDriver {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

struct Robot {
    gateway: Option<gateway::GatewayHandle>,
    follower_stop: Arc<AtomicBool>,
    follower: Option<std::thread::JoinHandle<()>>,
    driver: FakeDriver,
}

impl Robot {
    fn start(tag: &str, cfg: &RobotConfig, opts: GatewayOptions) -> Self {
        let settings = IpcSettings::unique_for_test(tag);
        let driver = FakeDriver::start(&settings, cfg, Se2::new(0.0, 0.0, 0.0));
        let follower_stop = Arc::new(AtomicBool::new(false));
        let (c, s, st) = (cfg.clone(), settings.clone(), follower_stop.clone());
        let follower = std::thread::spawn(move || {
            robot_runtime::follower::process::run(&c, &s, &MonotonicClock, &st).unwrap();
        });
        let key = AuthKey::new(KEY).unwrap();
        let gateway = gateway::start(cfg, key, &settings, opts, "127.0.0.1:0".parse().unwrap()).unwrap();
        let r = Self { gateway: Some(gateway), follower_stop, follower: Some(follower), driver };
        // Wait until the gateway sees a live driver and follower.
        let mut c = Client::connect(r.addr(), &KEY);
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let st = c.next_status();
            if st.driver == DriverState::Ready && st.faults.0 == 0 {
                break;
            }
            assert!(Instant::now() < deadline, "robot never became ready: {st:?}");
        }
        r
    }

    fn addr(&self) -> SocketAddr {
        self.gateway.as_ref().unwrap().local_addr()
    }
}

impl Drop for Robot {
    fn drop(&mut self) {
        if let Some(g) = self.gateway.take() {
            g.stop();
        }
        self.follower_stop.store(true, Ordering::Relaxed);
        if let Some(j) = self.follower.take() {
            let _ = j.join();
        }
    }
}

static NEXT_SENDER: AtomicU32 = AtomicU32::new(0);

/// A minimal synchronous planner client.
struct Client {
    stream: TcpStream,
    key: AuthKey,
    seq: SequenceCounter,
    guard: ReplayGuard,
}

impl Client {
    /// Connects and authenticates with a ping (the gateway streams status only then).
    fn connect(addr: SocketAddr, key: &[u8]) -> Self {
        let mut c = Self::connect_raw(addr, key);
        c.send(&PlannerMessage::Ping(Ping { nonce: 1 }));
        match c.next_reply() {
            RobotMessage::Pong(_) => c,
            other => panic!("expected a pong, got {other:?}"),
        }
    }

    /// Connects without authenticating.
    fn connect_raw(addr: SocketAddr, key: &[u8]) -> Self {
        let stream = TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        Self {
            stream,
            key: AuthKey::new(key).unwrap(),
            // Each client its own sender id: two connections of one sender would interleave
            // their numbers (the replay guard is per sender, shared by every connection).
            seq: SequenceCounter::starting_now(SenderId(42 + NEXT_SENDER.fetch_add(1, Ordering::Relaxed))),
            guard: ReplayGuard::new(),
        }
    }

    fn send(&mut self, m: &PlannerMessage) -> Vec<u8> {
        let bytes = m.encode(&mut self.seq, &self.key).unwrap();
        self.stream.write_all(&bytes).unwrap();
        bytes
    }

    fn send_raw(&mut self, bytes: &[u8]) {
        self.stream.write_all(bytes).unwrap();
    }

    fn read(&mut self) -> Option<RobotMessage> {
        let mut header = [0u8; HEADER_LEN];
        self.stream.read_exact(&mut header).ok()?;
        let len = frame_len_from_header(&header).unwrap();
        let mut buf = vec![0u8; len];
        buf[..HEADER_LEN].copy_from_slice(&header);
        self.stream.read_exact(&mut buf[HEADER_LEN..]).unwrap();
        Some(RobotMessage::decode(&buf, &AuthKey::new(KEY).unwrap(), &mut self.guard).unwrap().message)
    }

    fn next_status(&mut self) -> shared_types::robot_to_planner::Status {
        loop {
            if let Some(RobotMessage::Status(s)) = self.read() {
                return s;
            }
        }
    }

    fn next_reply(&mut self) -> RobotMessage {
        loop {
            match self.read() {
                Some(RobotMessage::Status(_)) => continue,
                Some(m) => return m,
                None => panic!("connection closed"),
            }
        }
    }

    fn result(&mut self) -> AckResult {
        match self.next_reply() {
            RobotMessage::Ack(a) => a.result,
            other => panic!("expected an ack, got {other:?}"),
        }
    }
}

fn frame() -> PlanFrame {
    PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1500, camera_pitch_mrad: 500, camera_roll_mrad: 0 }
}

fn straight_plan(id: u32, robot: &str, start: (f64, f64), length_m: f64, speed_mm_s: u16) -> Plan {
    let n = (length_m / 0.02).round() as usize;
    let waypoints = (1..=n).map(|i| Waypoint::from_metres(start.0 + i as f64 * 0.02, start.1, None).unwrap()).collect();
    Plan {
        plan_id: PlanId(id),
        robot: RobotName::try_from(robot).unwrap(),
        created_unix_ms: unix_ms(),
        frame: frame(),
        start: PoseMm::from_metres(start.0, start.1, 0.0).unwrap(),
        waypoints,
        goal_tolerance_mm: 10,
        max_speed_mm_s: speed_mm_s,
    }
}

/// The Plan body's wire layout, to build bodies the encoder would refuse.
#[derive(Serialize)]
struct RawPlan {
    plan_id: u32,
    robot: String,
    created_unix_ms: u64,
    frame: PlanFrame,
    start: PoseMm,
    deltas: Vec<[i32; 3]>,
    goal_tolerance_mm: u16,
    max_speed_mm_s: u16,
}

fn raw_plan_frame(c: &mut Client, deltas: Vec<[i32; 3]>) -> Vec<u8> {
    let body = postcard::to_allocvec(&RawPlan {
        plan_id: 9,
        robot: "ugv-odrive".into(),
        created_unix_ms: unix_ms(),
        frame: frame(),
        start: PoseMm::default(),
        deltas,
        goal_tolerance_mm: 10,
        max_speed_mm_s: 300,
    })
    .unwrap();
    encode_frame(KIND_PLAN, c.seq.sender(), c.seq.take(), &body, &c.key).unwrap()
}

fn refused(r: AckResult) -> RefusalReason {
    match r {
        AckResult::Refused(reason) => reason,
        AckResult::Accepted => panic!("accepted, expected a refusal"),
    }
}

#[test]
fn bad_plans_are_refused_and_the_robot_never_moves() {
    let cfg = cfg(4);
    let robot = Robot::start("refuse", &cfg, GatewayOptions::default());
    let mut c = Client::connect(robot.addr(), &KEY);

    // Ping.
    c.send(&PlannerMessage::Ping(Ping { nonce: 77 }));
    assert!(matches!(c.next_reply(), RobotMessage::Pong(p) if p.nonce == 77));

    // Bad tag: the wrong key.
    let mut wrong = Client::connect_raw(robot.addr(), &[0x11; 32]);
    wrong.key = AuthKey::new([0x11; 32]).unwrap();
    wrong.send(&PlannerMessage::Plan(straight_plan(1, "ugv-odrive", (0.0, 0.0), 1.0, 300)));
    wrong.key = AuthKey::new(KEY).unwrap();
    assert_eq!(refused(wrong.result()), RefusalReason::BadTag);

    // Replay: the same bytes twice (the first is refused for its far start, so nothing moves).
    let far = straight_plan(2, "ugv-odrive", (5.0, 0.0), 1.0, 300);
    let bytes = c.send(&PlannerMessage::Plan(far));
    assert_eq!(refused(c.result()), RefusalReason::StartTooFar { distance_mm: 5000, max_mm: 500 });
    c.send_raw(&bytes);
    assert!(matches!(refused(c.result()), RefusalReason::Replay { .. }));

    // Speed above the robot's limit (1.0 m/s).
    c.send(&PlannerMessage::Plan(straight_plan(3, "ugv-odrive", (0.0, 0.0), 1.0, 2000)));
    assert_eq!(refused(c.result()), RefusalReason::SpeedAboveLimit { limit_mm_s: 1000, requested_mm_s: 2000 });

    // Wrong robot.
    c.send(&PlannerMessage::Plan(straight_plan(4, "go1", (0.0, 0.0), 1.0, 300)));
    assert_eq!(refused(c.result()), RefusalReason::WrongRobot);

    // Path too long (60 m > 50 m).
    let mut long = straight_plan(5, "ugv-odrive", (0.0, 0.0), 0.02, 300);
    long.waypoints = vec![Waypoint::from_metres(30.0, 0.0, None).unwrap(), Waypoint::from_metres(0.0, 0.0, None).unwrap()];
    c.send(&PlannerMessage::Plan(long));
    assert_eq!(refused(c.result()), RefusalReason::PathTooLong { length_mm: 60_000, max_mm: 50_000 });

    // Out-of-bounds waypoint (beyond ±1000 m) and too many waypoints, built by hand.
    let f = raw_plan_frame(&mut c, vec![[20, 0, 0], [1_000_000, 0, 0]]);
    c.send_raw(&f);
    assert_eq!(
        refused(c.result()),
        RefusalReason::FieldOutOfRange {
            field: shared_types::robot_to_planner::PlanField::WaypointX,
            index: Some(1),
            value: 1_000_020,
            min: -1_000_000,
            max: 1_000_000
        }
    );
    let f = raw_plan_frame(&mut c, vec![[1, 0, 0]; 4097]);
    c.send_raw(&f);
    assert_eq!(refused(c.result()), RefusalReason::TooManyWaypoints { max: 4096, actual: 4097 });

    // Cancel of a plan that is not active.
    c.send(&PlannerMessage::Cancel(Cancel { plan_id: PlanId(123) }));
    assert_eq!(refused(c.result()), RefusalReason::UnknownPlan { plan_id: PlanId(123) });

    // Oversize: a header announcing more than 64 KiB is refused before its body is read and
    // the connection is closed.
    let mut header = raw_plan_frame(&mut c, vec![[1, 0, 0]])[..HEADER_LEN].to_vec();
    header[16] = 0xff;
    header[17] = 0xff;
    let mut o = Client::connect_raw(robot.addr(), &KEY);
    o.send_raw(&header);
    assert!(matches!(refused(o.result()), RefusalReason::Oversize { .. }));
    assert!(o.read().is_none(), "closed after an oversize header");

    // Let the follower run a while: it published (stop) commands all along, none moving.
    std::thread::sleep(Duration::from_millis(300));
    assert!(robot.driver.count() > 10, "the follower publishes commands while idle");
    assert!(!robot.driver.any_nonzero(), "a refused plan never moves the robot");
    let counters = robot.gateway.as_ref().unwrap().counters();
    assert_eq!(counters.plans.load(Ordering::Relaxed), 0);
    assert!(counters.refusals.load(Ordering::Relaxed) >= 10);
}

#[test]
fn good_plan_is_accepted_tracked_and_reported() {
    let cfg = cfg(4);
    let robot = Robot::start("accept", &cfg, GatewayOptions::default());
    let mut c = Client::connect(robot.addr(), &KEY);
    c.send(&PlannerMessage::Plan(straight_plan(11, "ugv-odrive", (0.1, 0.0), 0.6, 400)));
    assert_eq!(c.result(), AckResult::Accepted);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut saw_following = false;
    loop {
        let st = c.next_status();
        saw_following |= st.state == FollowState::Following;
        if st.state == FollowState::Reached {
            assert_eq!(st.plan_id, Some(PlanId(11)));
            assert!((st.progress - 1.0).abs() < 1e-6);
            assert!((st.pose.x_m - 0.7).abs() < 0.02, "{:?}", st.pose);
            break;
        }
        assert!(!matches!(st.state, FollowState::Aborted | FollowState::Fault), "{st:?}");
        assert!(Instant::now() < deadline, "never reached: {st:?}");
    }
    assert!(saw_following);
    assert!(robot.driver.any_nonzero());
    // Stop is always accepted; a cancel of the finished plan is refused.
    c.send(&PlannerMessage::Stop(Stop {}));
    assert_eq!(c.result(), AckResult::Accepted);
    c.send(&PlannerMessage::Cancel(Cancel { plan_id: PlanId(11) }));
    assert!(matches!(refused(c.result()), RefusalReason::UnknownPlan { .. }));
}

#[test]
fn connection_limit_and_stalled_clients_do_not_block_others() {
    let cfg = cfg(2);
    let opts = GatewayOptions { auth_timeout: Duration::from_secs(3), ..GatewayOptions::default() };
    let robot = Robot::start("limits", &cfg, opts);
    // Robot::start's own client is gone; wait until the gateway has freed its slot.
    let counters = robot.gateway.as_ref().unwrap().counters();
    let deadline = Instant::now() + Duration::from_secs(30);
    while counters.authenticated_connections.load(Ordering::Relaxed) > 0 {
        assert!(Instant::now() < deadline, "Robot::start's client never released its slot");
        std::thread::sleep(Duration::from_millis(10));
    }
    // A stalled client (half a header) holds no authenticated slot.
    let mut stalled = TcpStream::connect(robot.addr()).unwrap();
    stalled.write_all(b"DT\x01").unwrap();
    let mut a = Client::connect(robot.addr(), &KEY);
    let _b = Client::connect(robot.addr(), &KEY);
    // A third planner with the key is refused, by name, and closed.
    let mut third = Client::connect_raw(robot.addr(), &KEY);
    third.send(&PlannerMessage::Ping(Ping { nonce: 3 }));
    assert_eq!(refused(third.result()), RefusalReason::TooManyClients { max: 2 });
    assert!(third.read().is_none(), "closed after the refusal");
    // The good client is served while the other one stalls.
    a.send(&PlannerMessage::Ping(Ping { nonce: 5 }));
    assert!(matches!(a.next_reply(), RobotMessage::Pong(p) if p.nonce == 5));
    // The stalled one is cut off: it never authenticated.
    stalled.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut sink = Vec::new();
    let _ = stalled.read_to_end(&mut sink);
    assert!(counters.auth_timeouts.load(Ordering::Relaxed) >= 1);
    // A slot frees when a planner leaves.
    drop(a);
    let deadline = Instant::now() + Duration::from_secs(30);
    while counters.authenticated_connections.load(Ordering::Relaxed) > 1 {
        assert!(Instant::now() < deadline, "the slot was never released");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut again = Client::connect(robot.addr(), &KEY);
    again.send(&PlannerMessage::Ping(Ping { nonce: 6 }));
    assert!(matches!(again.next_reply(), RobotMessage::Pong(p) if p.nonce == 6));
    assert!(counters.refused_connections.load(Ordering::Relaxed) >= 1);
}

/// The follower watches the driver: a fault mid-plan (odometry fresh all along) ends the plan
/// with the fault in the status; when it clears the robot stays put until a new plan.
#[test]
fn driver_fault_ends_the_plan_and_it_is_not_resumed() {
    let cfg = cfg(4);
    let robot = Robot::start("driverfault", &cfg, GatewayOptions::default());
    let mut c = Client::connect(robot.addr(), &KEY);
    c.send(&PlannerMessage::Plan(straight_plan(21, "ugv-odrive", (0.0, 0.0), 2.0, 300)));
    assert_eq!(c.result(), AckResult::Accepted);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let st = c.next_status();
        if st.state == FollowState::Following && st.progress > 0.1 {
            break;
        }
        assert!(Instant::now() < deadline, "never under way: {st:?}");
    }
    robot.driver.set_faults(Faults::CONTROLLER_HEARTBEAT_LOST);
    let deadline = Instant::now() + Duration::from_secs(10);
    let st = loop {
        let st = c.next_status();
        if st.state != FollowState::Following {
            break st;
        }
        assert!(Instant::now() < deadline, "the plan went on through the driver fault: {st:?}");
    };
    assert_eq!(st.state, FollowState::Fault, "{st:?}");
    assert_eq!(st.plan_id, Some(PlanId(21)));
    assert!(st.faults.contains(Faults::CONTROLLER_HEARTBEAT_LOST), "{st:?}");
    // Give the last in-flight command a moment, then count from here: nothing but zeros.
    std::thread::sleep(Duration::from_millis(200));
    let from = robot.driver.count();
    robot.driver.set_faults(Faults::NONE);
    let until = Instant::now() + Duration::from_secs(2);
    let mut cleared = false;
    while Instant::now() < until {
        let st = c.next_status();
        assert_ne!(st.state, FollowState::Following, "resumed after the fault cleared: {st:?}");
        cleared |= st.faults.is_empty() && st.driver == DriverState::Ready;
    }
    assert!(cleared, "the driver fault cleared");
    let after: Vec<VelocityCommand> = robot.driver.commands.lock().unwrap()[from..].to_vec();
    assert!(after.len() > 20, "the follower kept publishing ({} commands)", after.len());
    assert!(after.iter().all(|v| v.vx_m_s == 0.0 && v.vy_m_s == 0.0 && v.yaw_rate_rad_s == 0.0), "a non-zero command after the fault");
    // A new plan (from where the robot stopped) is driven to its end.
    let st = c.next_status();
    let start = (f64::from(st.pose.x_m), f64::from(st.pose.y_m));
    c.send(&PlannerMessage::Plan(straight_plan(22, "ugv-odrive", start, 0.4, 300)));
    assert_eq!(c.result(), AckResult::Accepted);
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let st = c.next_status();
        if st.plan_id == Some(PlanId(22)) && st.state == FollowState::Reached {
            break;
        }
        assert!(!(st.plan_id == Some(PlanId(22)) && matches!(st.state, FollowState::Aborted | FollowState::Fault)), "{st:?}");
        assert!(Instant::now() < deadline, "the new plan never reached: {st:?}");
    }
}

/// A plan frame recorded while the robot ran is refused after a restart of the gateway (the
/// replay guard is on disk), and the robot does not move.
#[test]
fn a_recorded_plan_is_refused_after_a_restart() {
    let cfg = cfg(4);
    let robot = Robot::start("restart1", &cfg, GatewayOptions::default());
    let mut c = Client::connect(robot.addr(), &KEY);
    let recorded = c.send(&PlannerMessage::Plan(straight_plan(31, "ugv-odrive", (0.0, 0.0), 0.3, 300)));
    assert_eq!(c.result(), AckResult::Accepted);
    let deadline = Instant::now() + Duration::from_secs(60);
    while c.next_status().state != FollowState::Reached {
        assert!(Instant::now() < deadline, "never reached");
    }
    drop(c);
    drop(robot);
    // The same state folder, a new gateway, follower and driver.
    let robot = Robot::start("restart2", &cfg, GatewayOptions::default());
    let mut attacker = Client::connect_raw(robot.addr(), &KEY);
    attacker.send_raw(&recorded);
    assert!(matches!(refused(attacker.result()), RefusalReason::Replay { .. }));
    std::thread::sleep(Duration::from_millis(300));
    assert!(!robot.driver.any_nonzero(), "a replayed plan moved the robot after a restart");
    let counters = robot.gateway.as_ref().unwrap().counters();
    assert_eq!(counters.plans.load(Ordering::Relaxed), 0);
    println!("ATTACK-FIGURE replay_after_gateway_restart accepted=0 refused=1");
}

/// Age and sequence bounds: a validly signed plan from 10 minutes ago or from the future is
/// refused with a synchronized clock; a frame numbered u64::MAX is refused without locking its
/// sender out.
#[test]
fn stale_plans_and_runaway_sequence_numbers_are_refused_without_locking_out() {
    let cfg = cfg(4);
    let robot = Robot::start("fresh", &cfg, GatewayOptions::default());
    let mut c = Client::connect(robot.addr(), &KEY);
    let mut old = straight_plan(41, "ugv-odrive", (0.0, 0.0), 0.3, 300);
    old.created_unix_ms = unix_ms() - 600_000;
    c.send(&PlannerMessage::Plan(old));
    assert!(matches!(refused(c.result()), RefusalReason::PlanNotFresh { max_age_ms: 30_000, .. }));
    let mut future = straight_plan(42, "ugv-odrive", (0.0, 0.0), 0.3, 300);
    future.created_unix_ms = 4_102_444_800_000; // 2100
    c.send(&PlannerMessage::Plan(future));
    assert!(matches!(refused(c.result()), RefusalReason::PlanNotFresh { .. }));
    // One signed frame numbered u64::MAX from this client's sender.
    let sender = c.seq.sender();
    let body = postcard::to_allocvec(&Ping { nonce: 9 }).unwrap();
    let f = encode_frame(shared_types::planner_to_robot::KIND_PING, sender, u64::MAX, &body, &c.key).unwrap();
    c.send_raw(&f);
    assert!(matches!(refused(c.result()), RefusalReason::SequenceAhead { got: u64::MAX, .. }));
    // The sender goes on.
    c.send(&PlannerMessage::Ping(Ping { nonce: 10 }));
    assert!(matches!(c.next_reply(), RobotMessage::Pong(p) if p.nonce == 10));
    assert!(!robot.driver.any_nonzero());
}

/// Resource attacks without the key: 500 idle connections, a slow sender and a flood of
/// bad frames at once; a planner with the key still pings, and the robot never moves.
#[test]
fn peers_without_the_key_cannot_starve_the_planner() {
    let cfg = cfg(4);
    let robot = Robot::start("starve", &cfg, GatewayOptions::default());
    let addr = robot.addr();
    let stop = Arc::new(AtomicBool::new(false));
    let frames_tried = Arc::new(std::sync::atomic::AtomicU64::new(0));
    // 500 connections that send nothing.
    let idle: Vec<TcpStream> = (0..500).filter_map(|_| TcpStream::connect(addr).ok()).collect();
    // A slow sender: one byte of a header every 500 ms, reconnecting when cut off.
    let slow = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let Ok(mut s) = TcpStream::connect(addr) else { continue };
                for b in b"DT\x01\x01" {
                    if stop.load(Ordering::Relaxed) || s.write_all(&[*b]).is_err() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(500));
                }
            }
        })
    };
    // A flood: new connections sending frames with a wrong key and garbage, as fast as it can.
    let flood = {
        let (stop, tried) = (stop.clone(), frames_tried.clone());
        std::thread::spawn(move || {
            let wrong = AuthKey::new([0x33; 32]).unwrap();
            let mut seq = SequenceCounter::new(SenderId(7), 1);
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) && i < 200_000 {
                let Ok(mut s) = TcpStream::connect(addr) else { continue };
                for _ in 0..20 {
                    let f = PlannerMessage::Ping(Ping { nonce: i }).encode(&mut seq, &wrong).unwrap();
                    if s.write_all(&f).is_err() {
                        break;
                    }
                    i += 1;
                }
                tried.fetch_add(20, Ordering::Relaxed);
            }
        })
    };
    std::thread::sleep(Duration::from_millis(500));
    let mut worst = Duration::ZERO;
    for n in 0..10u64 {
        let t0 = Instant::now();
        let mut c = Client::connect(addr, &KEY);
        c.send(&PlannerMessage::Ping(Ping { nonce: 100 + n }));
        assert!(matches!(c.next_reply(), RobotMessage::Pong(p) if p.nonce == 100 + n));
        worst = worst.max(t0.elapsed());
    }
    stop.store(true, Ordering::Relaxed);
    let _ = (slow.join(), flood.join());
    drop(idle);
    let counters = robot.gateway.as_ref().unwrap().counters();
    println!(
        "ATTACK-FIGURE starvation: planner connect+ping ok 10/10, worst {:.1} ms, under 500 idle connections, a slow sender and {} flooded frames; displaced {}, auth timeouts {}, log lines suppressed {}",
        worst.as_secs_f64() * 1e3,
        frames_tried.load(Ordering::Relaxed),
        counters.displaced_connections.load(Ordering::Relaxed),
        counters.auth_timeouts.load(Ordering::Relaxed),
        counters.log_suppressed.load(Ordering::Relaxed),
    );
    assert!(counters.displaced_connections.load(Ordering::Relaxed) > 0, "the idle connections were displaced");
    assert_eq!(counters.plans.load(Ordering::Relaxed), 0);
    assert!(!robot.driver.any_nonzero());
}

/// A seeded mutation run over the live gateway: signed frames with bytes flipped, truncated,
/// extended, re-signed with random bodies, split across writes. No panic, no accepted plan,
/// no movement; a valid ping is answered afterwards.
#[test]
fn mutated_frames_over_many_connections_never_move_the_robot() {
    use rand::{Rng, SeedableRng};
    let cfg = cfg(4);
    let robot = Robot::start("mutate", &cfg, GatewayOptions { auth_timeout: Duration::from_millis(500), ..GatewayOptions::default() });
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xD716);
    let key = AuthKey::new(KEY).unwrap();
    let mut seq = SequenceCounter::starting_now(SenderId(900));
    let mut frames = 0u64;
    for _conn in 0..300 {
        let Ok(mut s) = TcpStream::connect(robot.addr()) else { continue };
        s.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
        for _ in 0..10 {
            // A far-start plan: even if a mutation kept it valid, it would be refused.
            let plan = straight_plan(rng.random(), "ugv-odrive", (50.0, 0.0), 0.2, 300);
            let mut f = PlannerMessage::Plan(plan).encode(&mut seq, &key).unwrap();
            match rng.random_range(0..5) {
                0 => {
                    let i = rng.random_range(0..f.len());
                    f[i] ^= 1 << rng.random_range(0..8);
                }
                1 => f.truncate(rng.random_range(0..f.len())),
                2 => f.extend((0..rng.random_range(1..64)).map(|_| rng.random::<u8>())),
                3 => {
                    let body: Vec<u8> = (0..rng.random_range(0..200)).map(|_| rng.random::<u8>()).collect();
                    f = encode_frame(rng.random_range(0..8), SenderId(900), seq.take(), &body, &key).unwrap();
                }
                _ => {
                    let i = rng.random_range(HEADER_LEN..f.len());
                    f[i] = rng.random();
                }
            }
            frames += 1;
            if s.write_all(&f).is_err() {
                break;
            }
            let mut sink = [0u8; 512];
            let _ = s.read(&mut sink);
        }
    }
    let mut c = Client::connect(robot.addr(), &KEY);
    c.send(&PlannerMessage::Ping(Ping { nonce: 1234 }));
    assert!(matches!(c.next_reply(), RobotMessage::Pong(p) if p.nonce == 1234));
    let counters = robot.gateway.as_ref().unwrap().counters();
    assert_eq!(counters.plans.load(Ordering::Relaxed), 0);
    assert!(!robot.driver.any_nonzero());
    println!("ATTACK-FIGURE mutation: {frames} mutated frames over 300 connections, accepted plans 0, the robot never moved");
}
