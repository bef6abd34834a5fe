//! One conformance suite, run against every driver with its simulator:
//!
//! 1. tracks a commanded velocity (forward, then turning), with odometry close to the truth;
//! 2. stops on command timeout (the watchdog), through the deceleration limit;
//! 3. reports a lost link (sim silent, or the bus down), stops, and recovers when it returns;
//!    then the controller's own fault (error flags, e-stop) — stop, report, recover;
//! 4. shuts down cleanly (final status `Off`).
//!
//! Links: ODrive ASCII over a real pseudo-terminal and Go1 over loopback UDP (both through
//! `drivers::run`, the process entry point); ODrive CAN and AgileX over the in-memory CAN bus,
//! and over SocketCAN `vcan0` through `drivers::run` when the kernel has vcan. Without vcan
//! those cases report SKIPPED (run them with `tests/hil/vcan-vm.sh`, which provides vcan
//! natively or in a VM); under CI they run themselves through `tests/hil/vcan-vm.sh` and fail
//! when that cannot provide the interface. Real time, generous timeouts; figures are printed,
//! never asserted as maxima.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test harness code outside #[test] fns

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hw_config::RobotConfig;
use hw_config::profiles;
use hw_config::robot::DriverProtocol;
use robot_runtime::clock::{Clock, MonotonicClock};
use robot_runtime::drivers::link::{MemCanHub, MemSerial, Pty, SocketCanBus};
use robot_runtime::drivers::{self, DriverError, DriverIpc, DriverIpcError};
use robot_runtime::sim::{SimControl, TruthLog};
use shared_types::faults::Faults;
use shared_types::ipc::{DriverStatus, MotionMode, Odometry, VelocityCommand};
use shared_types::state::DriverState;

#[derive(Default)]
struct Shared {
    /// (vx, vy, yaw rate) streamed as fresh commands, or None (silence).
    streaming: Option<(f32, f32, f32)>,
    seq: u64,
    odom: Vec<Odometry>,
    status: Vec<DriverStatus>,
}

/// In-memory IPC: a follower stand-in that stamps a fresh command every time the driver asks.
#[derive(Clone, Default)]
struct TestIpc(Arc<Mutex<Shared>>);

impl TestIpc {
    fn stream(&self, v: Option<(f32, f32, f32)>) {
        self.0.lock().unwrap().streaming = v;
    }
    fn last_status(&self) -> Option<DriverStatus> {
        self.0.lock().unwrap().status.last().copied()
    }
    fn last_odom(&self) -> Option<Odometry> {
        self.0.lock().unwrap().odom.last().copied()
    }
}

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
        let mut s = self.0.lock().unwrap();
        if s.odom.len() > 20_000 {
            s.odom.drain(..10_000);
        }
        s.odom.push(*odom);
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

/// A driver and its simulator, running.
struct Pair {
    name: &'static str,
    ipc: TestIpc,
    sim: Arc<SimControl>,
    sim_thread: Option<JoinHandle<()>>,
    shutdown: Arc<AtomicBool>,
    driver: Option<JoinHandle<Result<(), DriverError>>>,
    /// Takes the link away (true) or gives it back (false).
    lose_link: Box<dyn Fn(bool) + Send>,
    /// Fault bits any one of which proves the loss was reported.
    lost_faults: Faults,
    /// The fault bit a controller-side fault (`SimControl::inject_fault`) must raise, if the
    /// protocol reports one.
    controller_fault: Option<Faults>,
}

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

fn speed(t: &robot_runtime::sim::Truth) -> f64 {
    (t.vx_m_s * t.vx_m_s + t.vy_m_s * t.vy_m_s).sqrt()
}

/// The suite.
fn conformance(mut p: Pair) {
    let n = p.name;
    let ready = |p: &Pair| p.ipc.last_status().is_some_and(|s| s.state() == DriverState::Ready);
    // Start-up: commands flow, the driver brings the platform up.
    p.ipc.stream(Some((0.0, 0.0, 0.0)));
    let t = wait_for("ready after start-up", Duration::from_secs(10), || ready(&p));
    println!("[{n}] start-up: ready after {:.2} s", t.as_secs_f64());

    // 1. Tracks a commanded velocity.
    p.ipc.stream(Some((0.3, 0.0, 0.0)));
    std::thread::sleep(Duration::from_secs(3));
    let truth = p.sim.truth();
    let odom = p.ipc.last_odom().expect("odometry published");
    println!(
        "[{n}] forward 0.3 m/s: true v {:.3} m/s, odom v {:.3} m/s; true x {:.3} m, odom x {:.3} m",
        truth.vx_m_s, odom.vx_m_s, truth.x_m, odom.pose.x_m
    );
    assert!((truth.vx_m_s - 0.3).abs() < 0.06, "[{n}] true speed {}", truth.vx_m_s);
    assert!((f64::from(odom.vx_m_s) - 0.3).abs() < 0.08, "[{n}] odom speed {}", odom.vx_m_s);
    assert!(truth.x_m > 0.6, "[{n}] moved only {} m", truth.x_m);
    let odom_err = ((f64::from(odom.pose.x_m) - truth.x_m).powi(2) + (f64::from(odom.pose.y_m) - truth.y_m).powi(2)).sqrt();
    println!("[{n}] odometry position error after ~3 s: {odom_err:.3} m");
    assert!(odom_err < 0.15, "[{n}] odometry error {odom_err}");
    p.ipc.stream(Some((0.2, 0.0, 0.5)));
    std::thread::sleep(Duration::from_secs(2));
    let truth = p.sim.truth();
    println!("[{n}] turn 0.5 rad/s: true yaw rate {:.3} rad/s", truth.yaw_rate_rad_s);
    assert!((truth.yaw_rate_rad_s - 0.5).abs() < 0.12, "[{n}] yaw rate {}", truth.yaw_rate_rad_s);
    assert_eq!(p.ipc.last_status().unwrap().state(), DriverState::Ready);

    // 2. Stops on command timeout.
    p.ipc.stream(None);
    let t_stop = wait_for("true speed < 0.02 after commands stop", Duration::from_secs(5), || {
        speed(&p.sim.truth()) < 0.02 && p.sim.truth().yaw_rate_rad_s.abs() < 0.05
    });
    let st = p.ipc.last_status().unwrap();
    println!("[{n}] commands stopped: robot at rest after {:.2} s; state {:?}, faults {}", t_stop.as_secs_f64(), st.state(), st.faults());
    assert!(st.watchdog_stops >= 1, "[{n}] watchdog_stops {}", st.watchdog_stops);
    assert!(st.faults().contains(Faults::COMMAND_STALE));
    wait_for("state Stopped", Duration::from_secs(2), || p.ipc.last_status().is_some_and(|s| s.state() == DriverState::Stopped));

    // 3. Reports a lost link, stops, recovers.
    p.ipc.stream(Some((0.3, 0.0, 0.0)));
    wait_for("moving again", Duration::from_secs(5), || p.sim.truth().vx_m_s > 0.2);
    (p.lose_link)(true);
    let lost = p.lost_faults;
    let t_rep = wait_for("loss reported", Duration::from_secs(5), || {
        p.ipc.last_status().is_some_and(|s| s.state() == DriverState::Fault && (s.faults().0 & lost.0) != 0)
    });
    println!("[{n}] link lost: reported after {:.3} s as {}", t_rep.as_secs_f64(), p.ipc.last_status().unwrap().faults());
    let t_rest = wait_for("robot stops without its link", Duration::from_secs(5), || speed(&p.sim.truth()) < 0.02);
    println!("[{n}] link lost: robot at rest after {:.2} s (controller's own timeout)", t_rest.as_secs_f64());
    (p.lose_link)(false);
    let t_rec = wait_for("ready after the link returns", Duration::from_secs(10), || ready(&p));
    wait_for("moving after recovery", Duration::from_secs(5), || p.sim.truth().vx_m_s > 0.2);
    println!("[{n}] link back: ready after {:.2} s", t_rec.as_secs_f64());

    // 3b. The controller's own fault (error flags / e-stop): stop and report, recover after.
    if let Some(bits) = p.controller_fault {
        p.sim.inject_fault.store(true, Ordering::SeqCst);
        let t_rep = wait_for("controller fault reported", Duration::from_secs(5), || {
            p.ipc.last_status().is_some_and(|s| s.state() == DriverState::Fault && s.faults().contains(bits))
        });
        wait_for("robot stops on a controller fault", Duration::from_secs(5), || speed(&p.sim.truth()) < 0.02);
        println!("[{n}] controller fault: reported after {:.3} s as {}", t_rep.as_secs_f64(), p.ipc.last_status().unwrap().faults());
        p.sim.inject_fault.store(false, Ordering::SeqCst);
        let t_rec = wait_for("ready after the fault clears", Duration::from_secs(10), || ready(&p));
        wait_for("moving after the fault clears", Duration::from_secs(5), || p.sim.truth().vx_m_s > 0.2);
        println!("[{n}] controller fault cleared: ready after {:.2} s", t_rec.as_secs_f64());
    }

    // 4. Shut-down.
    p.ipc.stream(None);
    p.shutdown.store(true, Ordering::SeqCst);
    let r = p.driver.take().unwrap().join().expect("driver thread");
    assert!(r.is_ok(), "[{n}] driver returned {r:?}");
    assert_eq!(p.ipc.last_status().unwrap().state(), DriverState::Off);
    let st = p.ipc.last_status().unwrap();
    println!("[{n}] counters: sent {} received {} io_errors {} commands {}", st.frames_sent, st.frames_received, st.io_errors, st.commands_received);
    p.sim.stop.store(true, Ordering::SeqCst);
    p.sim_thread.take().unwrap().join().expect("sim thread");
}

fn spawn_driver(
    cfg: RobotConfig,
    ipc: &TestIpc,
    shutdown: &Arc<AtomicBool>,
    f: impl FnOnce(&RobotConfig, &mut TestIpc, &AtomicBool) -> Result<(), DriverError> + Send + 'static,
) -> JoinHandle<Result<(), DriverError>> {
    let (mut ipc, shutdown) = (ipc.clone(), Arc::clone(shutdown));
    std::thread::spawn(move || f(&cfg, &mut ipc, &shutdown))
}

fn pause_fn(sim: &Arc<SimControl>) -> Box<dyn Fn(bool) + Send> {
    let sim = Arc::clone(sim);
    Box::new(move |lost| sim.paused.store(lost, Ordering::SeqCst))
}

fn load(text: &str, name: &str) -> RobotConfig {
    RobotConfig::from_toml_str(text, name).unwrap()
}

#[test]
fn conformance_odrive_serial_over_pty() {
    let mut cfg = load(profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml");
    let mut pty = match Pty::open() {
        Ok(p) => p,
        Err(e) => {
            println!("SKIPPED: no pseudo-terminal available ({e})");
            return;
        }
    };
    let DriverProtocol::OdriveSerial(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.device = pty.slave_path.clone();
    let sim_ctl = SimControl::new();
    let mut sim = robot_runtime::sim::odrive_serial::OdriveSerialSim::new(&cfg, 11, Some(0.5)).unwrap();
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&mut pty.master, &MonotonicClock, &ctl, &mut log).unwrap();
    });
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, |cfg, ipc, sd| drivers::run(cfg, ipc, &MonotonicClock, sd));
    conformance(Pair {
        name: "odrive-serial/pty",
        ipc,
        lose_link: pause_fn(&sim_ctl),
        sim: sim_ctl,
        sim_thread: Some(sim_thread),
        shutdown,
        driver: Some(driver),
        lost_faults: Faults::SERIAL_LOST,
        controller_fault: Some(Faults::CONTROLLER_ERROR),
    });
}

#[test]
fn conformance_odrive_serial_over_memory_cable_unplugged() {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml");
    let (mut sim_end, drv_end) = MemSerial::pair();
    let plug = drv_end.plug();
    let sim_ctl = SimControl::new();
    let mut sim = robot_runtime::sim::odrive_serial::OdriveSerialSim::new(&cfg, 13, Some(0.5)).unwrap();
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&mut sim_end, &MonotonicClock, &ctl, &mut log).unwrap();
    });
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, move |cfg, ipc, sd| {
        let p = drivers::odrive_serial::OdriveSerialPlatform::new(cfg, drv_end).unwrap();
        drivers::platform::run_platform(cfg, p, ipc, &MonotonicClock, sd)
    });
    conformance(Pair {
        name: "odrive-serial/mem (unplugged)",
        ipc,
        lose_link: Box::new(move |lost| plug.set_unplugged(lost)),
        sim: sim_ctl,
        sim_thread: Some(sim_thread),
        shutdown,
        driver: Some(driver),
        lost_faults: Faults::SERIAL_LOST,
        controller_fault: Some(Faults::CONTROLLER_ERROR),
    });
}

#[test]
fn conformance_go1_over_loopback_udp() {
    let mut cfg = load(profiles::ROBOT_GO1, "go1.toml");
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let DriverProtocol::UnitreeGo1Udp(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.robot_addr = sock.local_addr().unwrap();
    c.local_addr = "127.0.0.1:0".parse().unwrap();
    let crc = robot_runtime::drivers::go1::state_crc_from_config(c.state_crc);
    let sim_ctl = SimControl::new();
    let mut sim = robot_runtime::sim::go1::Go1Sim::new(cfg.limits.max_accel_m_s2, 5, crc);
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&sock, &MonotonicClock, &ctl, &mut log).unwrap();
    });
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, |cfg, ipc, sd| drivers::run(cfg, ipc, &MonotonicClock, sd));
    conformance(Pair {
        name: "go1/udp",
        ipc,
        lose_link: pause_fn(&sim_ctl),
        sim: sim_ctl,
        sim_thread: Some(sim_thread),
        shutdown,
        driver: Some(driver),
        lost_faults: Faults::UDP_SILENT,
        controller_fault: None,
    });
}

fn can_pair<S, P>(
    name: &'static str,
    cfg: RobotConfig,
    bus_down: bool,
    controller_fault: Faults,
    make_sim: impl FnOnce(&RobotConfig) -> S,
    run_sim: impl FnOnce(S, robot_runtime::drivers::link::MemCanBus, Arc<SimControl>) + Send + 'static,
    make_platform: impl FnOnce(&RobotConfig, robot_runtime::drivers::link::MemCanBus) -> P + Send + 'static,
) where
    S: Send + 'static,
    P: robot_runtime::drivers::platform::Platform + 'static,
{
    let hub = MemCanHub::new();
    let sim_ctl = SimControl::new();
    let sim = make_sim(&cfg);
    let (sim_bus, drv_bus) = (hub.endpoint(), hub.endpoint());
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || run_sim(sim, sim_bus, ctl));
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, move |cfg, ipc, sd| {
        let p = make_platform(cfg, drv_bus);
        drivers::platform::run_platform(cfg, p, ipc, &MonotonicClock, sd)
    });
    let (lose_link, lost_faults): (Box<dyn Fn(bool) + Send>, Faults) = if bus_down {
        let hub = hub.clone();
        (Box::new(move |lost| hub.set_down(lost)), Faults::BUS_DOWN)
    } else {
        (pause_fn(&sim_ctl), Faults::CONTROLLER_HEARTBEAT_LOST)
    };
    let controller_fault = Some(controller_fault);
    conformance(Pair { name, ipc, lose_link, sim: sim_ctl, sim_thread: Some(sim_thread), shutdown, driver: Some(driver), lost_faults, controller_fault });
}

fn odrive_can(name: &'static str, bus_down: bool) {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml");
    can_pair(
        name,
        cfg,
        bus_down,
        Faults::CONTROLLER_ERROR,
        |cfg| robot_runtime::sim::odrive_can::OdriveCanSim::new(cfg, 21, Some(0.5)).unwrap(),
        |mut sim, mut bus, ctl| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(&mut bus, &MonotonicClock, &ctl, &mut log).unwrap();
        },
        |cfg, bus| drivers::odrive_can::OdriveCanPlatform::new(cfg, bus).unwrap(),
    );
}

fn agilex(name: &'static str, bus_down: bool) {
    let cfg = load(profiles::ROBOT_SCOUT_MINI, "scout-mini.toml");
    can_pair(
        name,
        cfg,
        bus_down,
        Faults::EMERGENCY_STOP,
        |cfg| robot_runtime::sim::agilex_can::AgilexSim::new(cfg, 31).unwrap(),
        |mut sim, mut bus, ctl| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(&mut bus, &MonotonicClock, &ctl, &mut log).unwrap();
        },
        |cfg, bus| drivers::agilex_can::AgilexPlatform::new(cfg, bus).unwrap(),
    );
}

#[test]
fn conformance_odrive_can_over_memory_bus_heartbeat_lost() {
    odrive_can("odrive-can/mem (heartbeat lost)", false);
}

#[test]
fn conformance_odrive_can_over_memory_bus_down() {
    odrive_can("odrive-can/mem (bus down)", true);
}

#[test]
fn conformance_agilex_over_memory_bus_heartbeat_lost() {
    agilex("agilex/mem (heartbeat lost)", false);
}

#[test]
fn conformance_agilex_over_memory_bus_down() {
    agilex("agilex/mem (bus down)", true);
}

/// The virtual CAN runner of the HIL suite (natively where the kernel has vcan, else a VM).
fn vcan_runner() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/hil/vcan-vm.sh")
}

/// The interface, or None when the test `test` does not run here: skipped with the reason
/// outside CI; under CI (and not already inside the runner's VM) run again through
/// `tests/hil/vcan-vm.sh` with vcan0 and vcan1, where it must pass; inside the VM a missing
/// interface is a failure.
fn vcan(iface: &str, test: &str) -> Option<SocketCanBus> {
    let e = match SocketCanBus::open(iface) {
        Ok(b) => return Some(b),
        Err(e) => e,
    };
    let runner = vcan_runner();
    if !ci::ci() {
        println!("SKIPPED: no SocketCAN interface {iface} ({e}); run under {} (DTN_VCAN_IFACES=\"vcan0 vcan1\")", runner.display());
        return None;
    }
    assert!(std::env::var_os("DTN_IN_VCAN_VM").is_none(), "{test}: CI is set and {} provided no {iface} ({e})", runner.display());
    let exe = std::env::current_exe().unwrap();
    let status = std::process::Command::new("bash")
        .arg(&runner)
        .arg(&exe)
        .args(["--exact", test, "--nocapture", "--test-threads=1"])
        .env("DTN_VCAN_IFACES", "vcan0 vcan1")
        .status()
        .unwrap_or_else(|err| panic!("{test}: CI is set, no {iface} here ({e}), and {} cannot run: {err}", runner.display()));
    assert!(status.success(), "{test}: CI is set, no {iface} here ({e}), and the run under {} failed ({status})", runner.display());
    None
}

/// `ip link set <iface> up|down`, true when it worked.
fn ip_link(iface: &str, up: bool) -> bool {
    std::process::Command::new("ip")
        .args(["link", "set", iface, if up { "up" } else { "down" }])
        .status()
        .is_ok_and(|s| s.success())
}

#[allow(clippy::too_many_arguments)] // one per part of a vcan case
fn over_vcan<S: Send + 'static>(
    test: &'static str,
    name: &'static str,
    iface: &'static str,
    interface_down: bool,
    controller_fault: Faults,
    mut cfg: RobotConfig,
    sim: S,
    run_sim: impl FnOnce(S, SocketCanBus, Arc<SimControl>) + Send + 'static,
) {
    let Some(sim_bus) = vcan(iface, test) else { return };
    if interface_down && !(ip_link(iface, false) && ip_link(iface, true)) {
        assert!(!ci::ci(), "{test}: CI is set and {iface} cannot be taken down and up (needs root and iproute2)");
        println!("SKIPPED: cannot take {iface} down and up (needs root and iproute2)");
        return;
    }
    match &mut cfg.driver.protocol {
        DriverProtocol::OdriveCan(c) => c.interface = iface.into(),
        DriverProtocol::AgilexCan(c) => c.interface = iface.into(),
        _ => unreachable!(),
    }
    let sim_ctl = SimControl::new();
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || run_sim(sim, sim_bus, ctl));
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, |cfg, ipc, sd| drivers::run(cfg, ipc, &MonotonicClock, sd));
    let (lose_link, lost_faults): (Box<dyn Fn(bool) + Send>, Faults) = if interface_down {
        // The interface going down fails the driver's sends (bus down) and silences the
        // controller (heartbeat lost): either proves the loss was seen.
        (Box::new(move |lost| assert!(ip_link(iface, !lost))), Faults::BUS_DOWN | Faults::CONTROLLER_HEARTBEAT_LOST)
    } else {
        (pause_fn(&sim_ctl), Faults::CONTROLLER_HEARTBEAT_LOST)
    };
    let controller_fault = Some(controller_fault);
    conformance(Pair { name, ipc, lose_link, sim: sim_ctl, sim_thread: Some(sim_thread), shutdown, driver: Some(driver), lost_faults, controller_fault });
}

#[test]
fn conformance_odrive_can_over_vcan() {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml");
    let sim = robot_runtime::sim::odrive_can::OdriveCanSim::new(&cfg, 41, Some(0.5)).unwrap();
    over_vcan("conformance_odrive_can_over_vcan", "odrive-can/vcan0", "vcan0", false, Faults::CONTROLLER_ERROR, cfg, sim, |mut sim, mut bus, ctl| {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&mut bus, &MonotonicClock, &ctl, &mut log).unwrap();
    });
}

#[test]
fn conformance_agilex_over_vcan() {
    let cfg = load(profiles::ROBOT_SCOUT_MINI, "scout-mini.toml");
    let sim = robot_runtime::sim::agilex_can::AgilexSim::new(&cfg, 43).unwrap();
    over_vcan("conformance_agilex_over_vcan", "agilex/vcan0", "vcan0", false, Faults::EMERGENCY_STOP, cfg, sim, |mut sim, mut bus, ctl| {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&mut bus, &MonotonicClock, &ctl, &mut log).unwrap();
    });
}

#[test]
fn conformance_odrive_can_over_vcan1_interface_down() {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml");
    let sim = robot_runtime::sim::odrive_can::OdriveCanSim::new(&cfg, 47, Some(0.5)).unwrap();
    over_vcan("conformance_odrive_can_over_vcan1_interface_down", "odrive-can/vcan1 (interface down)", "vcan1", true, Faults::CONTROLLER_ERROR, cfg, sim, |mut sim, mut bus, ctl| {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&mut bus, &MonotonicClock, &ctl, &mut log).unwrap();
    });
}

// ---------------------------------------------------------------------------------------------
// Fault injection: the follower, the driver and the simulator in a closed loop over a link that
// delays, drops, duplicates or reorders what the controller sends (reply lines, frames,
// packets). A 1.5 m straight plan must end "Reached" within its tolerance by the simulator's
// truth, with the odometry agreeing with the truth within 1 cm at rest — or, where the driver
// could not trust its odometry, end in a fault (never "Reached").

use robot_runtime::follower::{Follower, FollowerParams, Se2};
use robot_runtime::sim::fault_link::{FaultSpec, FaultyCan, FaultyGait, FaultySerial};
use shared_types::ipc::{PLAN_CAPACITY, PathPoint, PlanBuffer};
use shared_types::state::FollowState;

/// The faults the evidence names, and a mix of all four.
const FAULT_PROFILES: [(&str, FaultSpec); 3] = [
    ("20 % of replies 25 ms late", FaultSpec { delay: 0.2, delay_ns: 25_000_000, seed: 101, ..FaultSpec::NONE }),
    ("5 % of replies dropped", FaultSpec { drop: 0.05, seed: 202, ..FaultSpec::NONE }),
    (
        "mixed: 5 % late, 2 % dropped, 5 % duplicated, 5 % reordered",
        FaultSpec { delay: 0.05, delay_ns: 25_000_000, drop: 0.02, duplicate: 0.05, reorder: 0.05, seed: 303 },
    ),
];

/// Plan length, m, and goal tolerance, m.
const PLAN_M: f64 = 1.5;
const TOLERANCE_M: f64 = 0.05;

#[derive(Default)]
struct LoopShared {
    cmd: Option<VelocityCommand>,
    odom: Vec<Odometry>,
    status: Vec<DriverStatus>,
}

/// In-memory IPC between the test's follower loop and the driver.
#[derive(Clone, Default)]
struct LoopIpc(Arc<Mutex<LoopShared>>);

impl DriverIpc for LoopIpc {
    fn take_command(&mut self) -> Option<VelocityCommand> {
        self.0.lock().unwrap().cmd.take()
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

struct LoopResult {
    state: FollowState,
    faults: Faults,
    /// Final distance from the goal by the simulator's truth, m.
    final_error_m: f64,
    /// Odometry's displacement against the truth's, at rest, m.
    odom_vs_truth_m: f64,
    io_errors: u64,
}

fn straight_plan(start: Se2) -> PlanBuffer {
    let mut b = PlanBuffer::EMPTY;
    b.plan_id = 17;
    b.start = start.to_pose();
    b.max_speed_m_s = 0.4;
    b.goal_tolerance_m = TOLERANCE_M as f32;
    let n = ((PLAN_M / 0.02).round() as usize).min(PLAN_CAPACITY);
    for i in 1..=n {
        let d = PLAN_M * i as f64 / n as f64;
        let p = start.compose(&Se2::new(d, 0.0, 0.0));
        b.points[i - 1] = PathPoint { x_m: p.x as f32, y_m: p.y as f32, speed_limit_m_s: 0.4 };
    }
    b.len = n as u32;
    b
}

fn se2_of_truth(t: &robot_runtime::sim::Truth) -> Se2 {
    Se2::new(t.x_m, t.y_m, t.yaw_rad)
}

/// Runs the follower at its rate against the driver through `ipc` until the plan ends, then
/// holds still for a second and measures.
fn closed_loop(cfg: &RobotConfig, ipc: &LoopIpc, sim: &SimControl) -> LoopResult {
    let params = FollowerParams::from_config(cfg);
    let period = Duration::from_nanos(params.period_ns());
    let mut f = Follower::new(params);
    let clock = MonotonicClock;
    let mut seq = 0u64;
    let mut last_odom: Option<Odometry> = None;
    let mut last_status: Option<DriverStatus> = None;
    let mut step = |f: &mut Follower, last_odom: &mut Option<Odometry>, last_status: &mut Option<DriverStatus>| {
        let (odom, status) = {
            let mut s = ipc.0.lock().unwrap();
            (std::mem::take(&mut s.odom), std::mem::take(&mut s.status))
        };
        for o in odom {
            f.on_odometry(o);
            *last_odom = Some(o);
        }
        for st in status {
            f.on_driver_status(st);
            *last_status = Some(st);
        }
        let now = clock.now_ns();
        let (cmd, report) = f.step(now);
        seq += 1;
        let mut c = cmd.to_ipc();
        c.seq = seq;
        c.timestamp_ns = now;
        ipc.0.lock().unwrap().cmd = Some(c);
        std::thread::sleep(period);
        report
    };
    // Until the driver is ready with fresh odometry.
    let t0 = Instant::now();
    loop {
        step(&mut f, &mut last_odom, &mut last_status);
        if last_status.is_some_and(|s| s.state() == DriverState::Ready || s.state() == DriverState::Stopped) && last_odom.is_some() {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "driver never ready: {:?}", last_status.map(|s| (s.state(), s.faults())));
    }
    for _ in 0..25 {
        step(&mut f, &mut last_odom, &mut last_status);
    }
    let odom0 = Se2::from_pose(&last_odom.unwrap().pose);
    let truth0 = se2_of_truth(&sim.truth());
    let plan = straight_plan(odom0);
    f.accept(&plan, clock.now_ns()).expect("plan taken on");
    let t0 = Instant::now();
    let (state, faults) = loop {
        let r = step(&mut f, &mut last_odom, &mut last_status);
        if r.state != FollowState::Following {
            break (r.state, r.faults);
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "plan still running after 60 s");
    };
    for _ in 0..50 {
        step(&mut f, &mut last_odom, &mut last_status);
    }
    let truth1 = se2_of_truth(&sim.truth());
    let odom1 = Se2::from_pose(&last_odom.unwrap().pose);
    let t_rel = truth0.inverse().compose(&truth1);
    let o_rel = odom0.inverse().compose(&odom1);
    LoopResult {
        state,
        faults,
        final_error_m: (t_rel.x - PLAN_M).hypot(t_rel.y),
        odom_vs_truth_m: (t_rel.x - o_rel.x).hypot(t_rel.y - o_rel.y),
        io_errors: last_status.map_or(0, |s| s.io_errors),
    }
}

/// How closely a platform's odometry follows the truth without any fault: wheel odometry
/// within 1 cm over the plan; the Go1's own estimate drifts (the simulator models leg-odometry
/// scale and yaw drift: several cm over 1.5 m), so there the faulted runs are held to the
/// fault-free run's figures instead (within 1 cm of them).
#[derive(Clone, Copy, PartialEq)]
enum OdometryModel {
    Wheel,
    Drifting,
}

/// One driver: a fault-free run, then every fault profile, each with a fresh simulator and
/// driver over a faulty link (`start` builds them and returns the sim's control, the driver's
/// shutdown flag and its thread), one plan, the figures and the checks.
fn faulted_closed_loops(
    name: &str,
    cfg: &RobotConfig,
    model: OdometryModel,
    mut start: impl FnMut(FaultSpec, &LoopIpc) -> (Arc<SimControl>, Arc<AtomicBool>, JoinHandle<Result<(), DriverError>>, JoinHandle<()>),
) {
    let mut final_errors = Vec::new();
    let mut baseline: Option<LoopResult> = None;
    for (what, spec) in std::iter::once(("no faults", FaultSpec::NONE)).chain(FAULT_PROFILES) {
        let ipc = LoopIpc::default();
        let (sim, shutdown, driver, sim_thread) = start(spec, &ipc);
        let r = closed_loop(cfg, &ipc, &sim);
        shutdown.store(true, Ordering::SeqCst);
        let _ = driver.join().expect("driver thread");
        sim.stop.store(true, Ordering::SeqCst);
        sim_thread.join().expect("sim thread");
        println!(
            "FAULT-FIGURE [{name}] {what}: {:?} ({}), final error by truth {:.4} m, odometry vs truth at rest {:.4} m, io_errors {}",
            r.state, r.faults, r.final_error_m, r.odom_vs_truth_m, r.io_errors
        );
        assert_eq!(r.state, FollowState::Reached, "[{name}] {what}: the plan did not end Reached ({})", r.faults);
        match (model, &baseline) {
            (OdometryModel::Wheel, _) => {
                assert!(r.final_error_m <= TOLERANCE_M, "[{name}] {what}: {:.4} m from the goal by truth", r.final_error_m);
                assert!(r.odom_vs_truth_m <= 0.01, "[{name}] {what}: odometry {:.4} m off the truth at rest", r.odom_vs_truth_m);
            }
            (OdometryModel::Drifting, Some(b)) => {
                assert!(
                    (r.final_error_m - b.final_error_m).abs() <= 0.01,
                    "[{name}] {what}: final error by truth {:.4} m, fault-free {:.4} m",
                    r.final_error_m,
                    b.final_error_m
                );
                assert!(
                    (r.odom_vs_truth_m - b.odom_vs_truth_m).abs() <= 0.01,
                    "[{name}] {what}: odometry off the truth by {:.4} m, fault-free {:.4} m",
                    r.odom_vs_truth_m,
                    b.odom_vs_truth_m
                );
            }
            (OdometryModel::Drifting, None) => {}
        }
        final_errors.push(r.final_error_m);
        if baseline.is_none() {
            baseline = Some(r);
        }
    }
    let mut sorted = final_errors.clone();
    sorted.sort_by(f64::total_cmp);
    let median = 0.5 * (sorted[(sorted.len() - 1) / 2] + sorted[sorted.len() / 2]);
    println!("FAULT-FIGURE [{name}] final errors by truth {final_errors:.4?}, median {median:.4} m");
    if model == OdometryModel::Wheel {
        assert!(median <= 0.02, "[{name}] median final error {median:.4} m (goal: <= 0.02 m with a {TOLERANCE_M} m tolerance)");
    }
}

fn spawn_sim<S: Send + 'static>(s: S, run: impl FnOnce(S) + Send + 'static) -> JoinHandle<()> {
    std::thread::spawn(move || run(s))
}

fn clock_arc() -> Arc<dyn Clock> {
    Arc::new(MonotonicClock)
}

#[test]
fn faulted_link_odrive_serial() {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml");
    let c2 = cfg.clone();
    faulted_closed_loops("odrive-serial", &cfg, OdometryModel::Wheel, move |spec, ipc| {
        let (sim_end, drv_end) = MemSerial::pair();
        let sim_ctl = SimControl::new();
        let mut sim = robot_runtime::sim::odrive_serial::OdriveSerialSim::new(&c2, 13, Some(0.5)).unwrap();
        let ctl = Arc::clone(&sim_ctl);
        let mut port = FaultySerial::new(sim_end, spec, clock_arc());
        let sim_thread = spawn_sim((), move |()| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(&mut port, &MonotonicClock, &ctl, &mut log).unwrap();
        });
        let shutdown = Arc::new(AtomicBool::new(false));
        let (cfg, mut ipc, sd) = (c2.clone(), ipc.clone(), Arc::clone(&shutdown));
        let driver = std::thread::spawn(move || {
            let p = drivers::odrive_serial::OdriveSerialPlatform::new(&cfg, drv_end).unwrap();
            drivers::platform::run_platform(&cfg, p, &mut ipc, &MonotonicClock, &sd)
        });
        (sim_ctl, shutdown, driver, sim_thread)
    });
}

fn faulted_can<S: Send + 'static, P: robot_runtime::drivers::platform::Platform + 'static>(
    name: &str,
    cfg: RobotConfig,
    make_sim: impl Fn(&RobotConfig) -> S,
    run_sim: impl Fn(S, &mut dyn robot_runtime::drivers::link::CanBus, &SimControl) + Send + Sync + Clone + 'static,
    make_platform: impl Fn(&RobotConfig, robot_runtime::drivers::link::MemCanBus) -> P + Send + Sync + Clone + 'static,
) {
    let c2 = cfg.clone();
    faulted_closed_loops(name, &cfg, OdometryModel::Wheel, move |spec, ipc| {
        let hub = MemCanHub::new();
        let (sim_bus, drv_bus) = (hub.endpoint(), hub.endpoint());
        let sim_ctl = SimControl::new();
        let sim = make_sim(&c2);
        let ctl = Arc::clone(&sim_ctl);
        let mut bus = FaultyCan::new(sim_bus, spec, clock_arc());
        let run_sim = run_sim.clone();
        let sim_thread = spawn_sim(sim, move |sim| run_sim(sim, &mut bus, &ctl));
        let shutdown = Arc::new(AtomicBool::new(false));
        let (cfg, mut ipc, sd, mk) = (c2.clone(), ipc.clone(), Arc::clone(&shutdown), make_platform.clone());
        let driver = std::thread::spawn(move || {
            let p = mk(&cfg, drv_bus);
            drivers::platform::run_platform(&cfg, p, &mut ipc, &MonotonicClock, &sd)
        });
        (sim_ctl, shutdown, driver, sim_thread)
    });
}

#[test]
fn faulted_link_odrive_can() {
    let cfg = load(profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml");
    faulted_can(
        "odrive-can",
        cfg,
        |cfg| robot_runtime::sim::odrive_can::OdriveCanSim::new(cfg, 21, Some(0.5)).unwrap(),
        |mut sim, bus, ctl| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(bus, &MonotonicClock, ctl, &mut log).unwrap();
        },
        |cfg, bus| drivers::odrive_can::OdriveCanPlatform::new(cfg, bus).unwrap(),
    );
}

#[test]
fn faulted_link_agilex() {
    let cfg = load(profiles::ROBOT_SCOUT_MINI, "scout-mini.toml");
    faulted_can(
        "agilex",
        cfg,
        |cfg| robot_runtime::sim::agilex_can::AgilexSim::new(cfg, 31).unwrap(),
        |mut sim, bus, ctl| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(bus, &MonotonicClock, ctl, &mut log).unwrap();
        },
        |cfg, bus| drivers::agilex_can::AgilexPlatform::new(cfg, bus).unwrap(),
    );
}

#[test]
fn faulted_link_go1() {
    let cfg = load(profiles::ROBOT_GO1, "go1.toml");
    let c2 = cfg.clone();
    faulted_closed_loops("go1", &cfg, OdometryModel::Drifting, move |spec, ipc| {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let sim_addr = sock.local_addr().unwrap();
        let DriverProtocol::UnitreeGo1Udp(c) = &c2.driver.protocol else { unreachable!() };
        let crc = robot_runtime::drivers::go1::state_crc_from_config(c.state_crc);
        let sim_ctl = SimControl::new();
        let mut sim = robot_runtime::sim::go1::Go1Sim::new(c2.limits.max_accel_m_s2, 5, crc);
        let ctl = Arc::clone(&sim_ctl);
        let sim_thread = spawn_sim((), move |()| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(&sock, &MonotonicClock, &ctl, &mut log).unwrap();
        });
        let link = robot_runtime::drivers::link::UdpGaitLink::bind("127.0.0.1:0".parse().unwrap(), sim_addr).unwrap();
        let link = FaultyGait::new(link, spec, clock_arc());
        let shutdown = Arc::new(AtomicBool::new(false));
        let (cfg, mut ipc, sd) = (c2.clone(), ipc.clone(), Arc::clone(&shutdown));
        let driver = std::thread::spawn(move || {
            let p = drivers::go1::Go1Platform::new(&cfg, link).unwrap();
            drivers::platform::run_platform(&cfg, p, &mut ipc, &MonotonicClock, &sd)
        });
        (sim_ctl, shutdown, driver, sim_thread)
    });
}

/// After a Go1 driver restart the odometry goes on from where it was (the robot keeps its own
/// odometry frame), so a follower aligned before the restart is not thrown back to the origin.
#[test]
fn go1_odometry_is_continuous_across_a_driver_restart() {
    let mut cfg = load(profiles::ROBOT_GO1, "go1.toml");
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let DriverProtocol::UnitreeGo1Udp(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.robot_addr = sock.local_addr().unwrap();
    c.local_addr = "127.0.0.1:0".parse().unwrap();
    let crc = robot_runtime::drivers::go1::state_crc_from_config(c.state_crc);
    let sim_ctl = SimControl::new();
    let mut sim = robot_runtime::sim::go1::Go1Sim::new(cfg.limits.max_accel_m_s2, 5, crc);
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        sim.run(&sock, &MonotonicClock, &ctl, &mut log).unwrap();
    });
    let run = |ipc: &TestIpc| {
        let shutdown = Arc::new(AtomicBool::new(false));
        (spawn_driver(cfg.clone(), ipc, &shutdown, |cfg, ipc, sd| drivers::run(cfg, ipc, &MonotonicClock, sd)), shutdown)
    };
    // First driver: walk forward, then stop.
    let ipc = TestIpc::default();
    let (driver, shutdown) = run(&ipc);
    ipc.stream(Some((0.3, 0.0, 0.2)));
    wait_for("walking", Duration::from_secs(10), || p_speed(&sim_ctl) > 0.2);
    std::thread::sleep(Duration::from_secs(2));
    ipc.stream(Some((0.0, 0.0, 0.0)));
    wait_for("at rest", Duration::from_secs(5), || p_speed(&sim_ctl) < 0.01 && sim_ctl.truth().yaw_rate_rad_s.abs() < 0.01);
    std::thread::sleep(Duration::from_millis(300));
    let before = ipc.last_odom().unwrap();
    ipc.stream(None);
    shutdown.store(true, Ordering::SeqCst);
    driver.join().unwrap().unwrap();
    // A new driver process on the same robot.
    let ipc2 = TestIpc::default();
    let (driver2, shutdown2) = run(&ipc2);
    ipc2.stream(Some((0.0, 0.0, 0.0)));
    wait_for("odometry from the new driver", Duration::from_secs(10), || ipc2.last_odom().is_some());
    let after = ipc2.last_odom().unwrap();
    let jump = (f64::from(after.pose.x_m - before.pose.x_m)).hypot(f64::from(after.pose.y_m - before.pose.y_m));
    let dyaw = f64::from(after.pose.yaw_rad - before.pose.yaw_rad).abs();
    println!(
        "[go1 restart] odometry before ({:.3}, {:.3}, {:.3}), after ({:.3}, {:.3}, {:.3}): jump {jump:.4} m, {dyaw:.4} rad",
        before.pose.x_m, before.pose.y_m, before.pose.yaw_rad, after.pose.x_m, after.pose.y_m, after.pose.yaw_rad
    );
    assert!(f64::from(before.pose.x_m) > 0.3, "the robot walked before the restart");
    assert!(jump < 0.01 && dyaw < 0.01, "odometry jumped by {jump} m / {dyaw} rad across the driver restart");
    ipc2.stream(None);
    shutdown2.store(true, Ordering::SeqCst);
    driver2.join().unwrap().unwrap();
    sim_ctl.stop.store(true, Ordering::SeqCst);
    sim_thread.join().unwrap();
}

fn p_speed(sim: &SimControl) -> f64 {
    speed(&sim.truth())
}

/// The AgileX driver checks the robot file's odometer signs against the motion state (0x221)
/// while moving: a wrong sign faults the driver with the field named; a right one (for the
/// base at hand, even one wired unlike AgileX's convention) does not.
#[test]
fn agilex_odometer_signs_are_checked_against_the_motion_state() {
    // `bursty`: the driver reads the bus at uneven intervals (5 ms, then 55 ms), so frames
    // arrive in bursts as on a loaded computer or in the HIL suite's emulated VM.
    fn drive(file_signs: (f64, f64), base_signs: (f64, f64), bursty: bool) -> (Option<&'static str>, Faults, f64) {
        let mut cfg = load(profiles::ROBOT_SCOUT_MINI, "scout-mini.toml");
        let DriverProtocol::AgilexCan(c) = &mut cfg.driver.protocol else { unreachable!() };
        (c.odometry_left_sign, c.odometry_right_sign) = file_signs;
        let hub = MemCanHub::new();
        let sim_ctl = SimControl::new();
        let mut sim = robot_runtime::sim::agilex_can::AgilexSim::new(&cfg, 7).unwrap().with_odometer_signs(base_signs.0, base_signs.1);
        let (mut sim_bus, drv_bus) = (hub.endpoint(), hub.endpoint());
        let ctl = Arc::clone(&sim_ctl);
        let sim_thread = std::thread::spawn(move || {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            sim.run(&mut sim_bus, &MonotonicClock, &ctl, &mut log).unwrap();
        });
        let mut p = drivers::agilex_can::AgilexPlatform::new(&cfg, drv_bus).unwrap();
        let mut lp = drivers::platform::DriverLoop::new(&cfg);
        let mut ipc = TestIpc::default();
        ipc.stream(Some((0.3, 0.0, 0.0)));
        let t0 = Instant::now();
        let mut k = 0u32;
        while t0.elapsed() < Duration::from_secs(4) && p.odometer_fault().is_none() {
            lp.cycle(&mut p, &mut ipc, MonotonicClock.now_ns());
            k += 1;
            let ms = if !bursty { 16 } else if k.is_multiple_of(2) { 5 } else { 55 };
            std::thread::sleep(Duration::from_millis(ms));
        }
        let st = ipc.last_status().unwrap();
        sim_ctl.stop.store(true, Ordering::SeqCst);
        sim_thread.join().unwrap();
        (p.odometer_fault(), st.faults(), sim_ctl.truth().x_m)
    }
    let (field, faults, x) = drive((1.0, -1.0), (1.0, 1.0), false);
    println!("[agilex sign] file right -1 on a +1 base: {field:?}, {faults}, after {x:.3} m");
    assert_eq!(field, Some("driver.odometry_right_sign"));
    assert!(faults.contains(Faults::ODOMETRY_UNTRUSTED) && faults.contains(Faults::CONFIG), "{faults}");
    let (field, _, _) = drive((-1.0, 1.0), (1.0, 1.0), true);
    assert_eq!(field, Some("driver.odometry_left_sign"));
    for bursty in [false, true] {
        let (field, faults, x) = drive((1.0, 1.0), (1.0, 1.0), bursty);
        println!("[agilex sign] the shipped +1/+1 on a +1 base (bursty reads: {bursty}): {field:?}, {faults}, after {x:.3} m");
        assert_eq!(field, None);
        assert!(x > 0.5, "moved only {x} m");
    }
    let (field, _, _) = drive((1.0, -1.0), (1.0, -1.0), true);
    assert_eq!(field, None, "a base wired with a reversed right odometer, described so");
}

/// A DDS domain for one test: other DDS programs on the host (and parallel tests) cross-talk
/// on a shared domain. Derived from the process id, so parallel test processes differ.
#[cfg(feature = "go2")]
fn go2_domain(offset: u16) -> u16 {
    (std::process::id() % 100) as u16 * 2 + 20 + offset
}

#[cfg(feature = "go2")]
#[test]
fn conformance_go2_over_dds_on_loopback() {
    let domain = go2_domain(0);
    let mut cfg = load(profiles::ROBOT_GO2, "go2.toml");
    let DriverProtocol::UnitreeGo2Dds(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.interface = "lo".into();
    c.domain_id = domain;
    let sim_ctl = SimControl::new();
    let mut robot = robot_runtime::sim::go2::Go2Robot::new(cfg.limits.max_accel_m_s2, 7, "mcf");
    let opts = robot_runtime::sim::go2::Go2SimOptions {
        domain_id: domain,
        interface: "lo".into(),
        service: "mcf".into(),
        state_rate_hz: 500.0,
        requests_csv: None,
    };
    let ctl = Arc::clone(&sim_ctl);
    let sim_thread = std::thread::spawn(move || {
        let mut log = TruthLog::create(None, 0.01).unwrap();
        robot_runtime::sim::go2::run(&mut robot, &opts, &MonotonicClock, &ctl, &mut log).unwrap();
    });
    let ipc = TestIpc::default();
    let shutdown = Arc::new(AtomicBool::new(false));
    let driver = spawn_driver(cfg, &ipc, &shutdown, |cfg, ipc, sd| drivers::run(cfg, ipc, &MonotonicClock, sd));
    conformance(Pair {
        name: "go2/dds",
        ipc,
        lose_link: pause_fn(&sim_ctl),
        sim: sim_ctl,
        sim_thread: Some(sim_thread),
        shutdown,
        driver: Some(driver),
        lost_faults: Faults::CONTROLLER_HEARTBEAT_LOST,
        controller_fault: Some(Faults::CONTROLLER_ERROR),
    });
}

/// The closed loops over a faulted link for the Go2 too: answers and states late, lost,
/// duplicated and reordered between the DDS reader and the driver (`FaultySport`), a DDS domain
/// per run.
#[cfg(feature = "go2")]
#[test]
fn faulted_link_go2() {
    let cfg = load(profiles::ROBOT_GO2, "go2.toml");
    let c2 = cfg.clone();
    let mut run = 0u16;
    faulted_closed_loops("go2", &cfg, OdometryModel::Drifting, move |spec, ipc| {
        run += 1;
        let domain = go2_domain(2 + 2 * run);
        let mut cfg = c2.clone();
        let DriverProtocol::UnitreeGo2Dds(c) = &mut cfg.driver.protocol else { unreachable!() };
        c.interface = "lo".into();
        c.domain_id = domain;
        let sim_ctl = SimControl::new();
        let mut robot = robot_runtime::sim::go2::Go2Robot::new(cfg.limits.max_accel_m_s2, 7, "mcf");
        let opts = robot_runtime::sim::go2::Go2SimOptions {
            domain_id: domain,
            interface: "lo".into(),
            service: "mcf".into(),
            state_rate_hz: 500.0,
            requests_csv: None,
        };
        let ctl = Arc::clone(&sim_ctl);
        let sim_thread = spawn_sim((), move |()| {
            let mut log = TruthLog::create(None, 0.01).unwrap();
            robot_runtime::sim::go2::run(&mut robot, &opts, &MonotonicClock, &ctl, &mut log).unwrap();
        });
        let shutdown = Arc::new(AtomicBool::new(false));
        let (mut ipc, sd) = (ipc.clone(), Arc::clone(&shutdown));
        let driver = std::thread::spawn(move || {
            let link = robot_runtime::drivers::dds::DdsSportLink::open(domain, "lo").unwrap();
            let link = robot_runtime::sim::fault_link::FaultySport::new(link, spec, clock_arc());
            let p = drivers::go2::Go2Platform::new(&cfg, link).unwrap();
            drivers::platform::run_platform(&cfg, p, &mut ipc, &MonotonicClock, &sd)
        });
        (sim_ctl, shutdown, driver, sim_thread)
    });
}
