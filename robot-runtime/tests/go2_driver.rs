//! The Go2 driver under a manual clock, against an in-memory robot (the simulator's
//! `Go2Robot` behind a `SportLink`, or a scripted one): the start-up sequence (CheckMode,
//! SelectMode, StandUp → joint lock → BalanceStand), Move streaming, StopMove on a stale command
//! and a stale state stream with its answer checked, shut-down, the errors start-up gives, the
//! faults (non-zero answer code, `error_code`, unexpected mode), and dry run never writing.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test harness code outside #[test] fns

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hw_config::RobotConfig;
use hw_config::profiles;
use hw_config::robot::DriverProtocol;
use robot_runtime::clock::{Clock, ManualClock};
use robot_runtime::codec::go2::{
    API_BALANCE_STAND, API_CHECK_MODE, API_MOVE, API_SELECT_MODE, API_STAND_UP, API_STOP_MOVE, CODE_NOT_AVAILABLE, MODE_DAMPING, Request,
    Response, SportModeState,
};
use robot_runtime::drivers::go2::{DrySportLink, Go2Platform, Service, SportLink};
use robot_runtime::drivers::link::LinkError;
use robot_runtime::drivers::platform::{DriverLoop, Platform};
use robot_runtime::drivers::{DriverIpc, DriverIpcError};
use robot_runtime::sim::go2::Go2Robot;
use shared_types::faults::Faults;
use shared_types::ipc::{DriverStatus, MotionMode, Odometry, VelocityCommand};
use shared_types::state::DriverState;

#[derive(Default)]
struct Ipc {
    next: Option<VelocityCommand>,
    status: Vec<DriverStatus>,
    odom: Vec<Odometry>,
}

impl DriverIpc for Ipc {
    fn take_command(&mut self) -> Option<VelocityCommand> {
        self.next.take()
    }
    fn publish_odometry(&mut self, o: &Odometry) -> Result<(), DriverIpcError> {
        self.odom.push(*o);
        Ok(())
    }
    fn publish_status(&mut self, s: &DriverStatus) -> Result<(), DriverIpcError> {
        self.status.push(*s);
        Ok(())
    }
    fn wait(&mut self, _: u64) {}
}

/// The in-memory robot: what the driver wrote, and the robot model answering it.
struct World {
    robot: Go2Robot,
    t_s: f64,
    /// Every request the driver wrote, with the time.
    log: Vec<(f64, Service, Request)>,
    answers: VecDeque<(Service, Response)>,
    /// The robot is silent (no state, no answers).
    silent: bool,
    /// Answer every sport request with this code instead.
    force_code: Option<i32>,
    last_state_t_s: Option<f64>,
}

#[derive(Clone)]
struct MemLink(Arc<Mutex<World>>);

impl SportLink for MemLink {
    fn send(&mut self, service: Service, request: &Request) -> Result<(), LinkError> {
        let mut w = self.0.lock().unwrap();
        // Through the codec, as on the wire.
        let req = Request::decode(&request.encode()).unwrap();
        let t = w.t_s;
        w.log.push((t, service, req.clone()));
        if w.silent {
            return Ok(());
        }
        let a = match service {
            Service::MotionSwitcher => w.robot.motion_switcher(&req, t),
            Service::Sport if w.robot.sport_running() => w.robot.sport(&req, t),
            Service::Sport => None,
        };
        if let Some(mut a) = a {
            if let (Service::Sport, Some(code)) = (service, w.force_code) {
                a.code = code;
            }
            w.answers.push_back((service, a));
        }
        Ok(())
    }
    fn recv_response(&mut self) -> Result<Option<(Service, Response)>, LinkError> {
        Ok(self.0.lock().unwrap().answers.pop_front())
    }
    fn recv_state(&mut self) -> Result<Option<SportModeState>, LinkError> {
        let mut w = self.0.lock().unwrap();
        // One state per robot step, as a stream would deliver it (the newest since the last call).
        if w.silent || !w.robot.sport_running() || w.last_state_t_s == Some(w.t_s) {
            return Ok(None);
        }
        w.last_state_t_s = Some(w.t_s);
        Ok(Some(SportModeState::decode(&w.robot.state(w.t_s).encode()).unwrap()))
    }
}

struct Rig {
    world: Arc<Mutex<World>>,
    clock: ManualClock,
    lp: DriverLoop,
    p: Go2Platform<MemLink>,
    ipc: Ipc,
    cfg: RobotConfig,
}

fn cfg(motion_service: Option<&str>) -> RobotConfig {
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_GO2, "go2.toml").unwrap();
    let DriverProtocol::UnitreeGo2Dds(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.motion_service = motion_service.map(String::from);
    cfg
}

impl Rig {
    fn new(cfg: RobotConfig, service: &str) -> Self {
        let world = Arc::new(Mutex::new(World {
            robot: Go2Robot::new(cfg.limits.max_accel_m_s2, 3, service),
            t_s: 0.0,
            log: Vec::new(),
            answers: VecDeque::new(),
            silent: false,
            force_code: None,
            last_state_t_s: None,
        }));
        let p = Go2Platform::new(&cfg, MemLink(Arc::clone(&world))).unwrap();
        Self { world, clock: ManualClock::new(1_000_000_000), lp: DriverLoop::new(&cfg), p, ipc: Ipc::default(), cfg }
    }

    /// Runs `s` seconds of driver cycles (20 ms) and robot steps (2 ms), streaming `cmd` as a
    /// fresh velocity command every cycle when given.
    fn run(&mut self, s: f64, cmd: Option<(f32, f32, f32)>) {
        let cycles = (s / 0.02).round() as usize;
        for _ in 0..cycles {
            if let Some((vx, vy, w)) = cmd {
                self.ipc.next = Some(VelocityCommand {
                    seq: 1,
                    timestamp_ns: self.clock.now_ns(),
                    vx_m_s: vx,
                    vy_m_s: vy,
                    yaw_rate_rad_s: w,
                    mode: MotionMode::Velocity as u8,
                    _reserved: [0; 3],
                });
            }
            let now = self.clock.now_ns();
            self.lp.cycle(&mut self.p, &mut self.ipc, now);
            for _ in 0..10 {
                let mut w = self.world.lock().unwrap();
                w.t_s += 0.002;
                let t = w.t_s;
                w.robot.step(t, 0.002);
            }
            self.clock.advance(Duration::from_millis(20));
        }
    }

    fn status(&self) -> DriverStatus {
        *self.ipc.status.last().unwrap()
    }

    fn apis(&self) -> Vec<i64> {
        self.world.lock().unwrap().log.iter().map(|(_, _, r)| r.header.api_id).filter(|&a| a != API_MOVE).collect()
    }

    fn count(&self, api: i64, service: Service) -> usize {
        self.world.lock().unwrap().log.iter().filter(|(_, s, r)| *s == service && r.header.api_id == api).count()
    }
}

#[test]
fn start_up_stands_up_then_balance_stands_and_walks_then_stops_on_stale_commands() {
    let mut r = Rig::new(cfg(Some("mcf")), "mcf");
    r.run(0.5, Some((0.0, 0.0, 0.0)));
    // StandUp sent, joints locked: not ready yet.
    assert_eq!(r.apis(), vec![API_CHECK_MODE, API_STAND_UP]);
    assert_eq!(r.status().state(), DriverState::Starting);
    r.run(1.5, Some((0.0, 0.0, 0.0)));
    assert_eq!(r.apis(), vec![API_CHECK_MODE, API_STAND_UP, API_BALANCE_STAND]);
    assert!(r.p.ready());
    assert_eq!(r.status().state(), DriverState::Ready);
    // Walk: Move every cycle, noreply, with the ramped speed; the robot obeys (not joint lock).
    let before = r.count(API_MOVE, Service::Sport);
    r.run(3.0, Some((0.4, 0.0, 0.0)));
    let moves = r.count(API_MOVE, Service::Sport) - before;
    assert_eq!(moves, 150, "one Move per 20 ms cycle");
    let w = r.world.lock().unwrap();
    assert!(w.log.iter().filter(|(_, _, q)| q.header.api_id == API_MOVE).all(|(_, _, q)| q.header.noreply));
    assert!(w.robot.plant.truth.vx_m_s > 0.35, "{:?}", w.robot.plant.truth);
    assert_eq!(w.robot.moves_ignored, 0);
    drop(w);
    let o = r.ipc.odom.last().unwrap();
    assert!(o.vx_m_s > 0.3 && o.pose.x_m > 0.5, "{o:?}");
    // Commands stop: StopMove once, on the first stale cycle, answered.
    let t_last_cmd = r.world.lock().unwrap().t_s;
    r.run(1.0, None);
    let w = r.world.lock().unwrap();
    let stops: Vec<f64> = w.log.iter().filter(|(_, _, q)| q.header.api_id == API_STOP_MOVE).map(|(t, _, _)| *t).collect();
    assert_eq!(stops.len(), 1, "{stops:?}");
    let delay = stops[0] - t_last_cmd;
    println!("StopMove {delay:.3} s after the last command (command_timeout_s {})", r.cfg.safety.command_timeout_s);
    assert!(delay >= r.cfg.safety.command_timeout_s - 0.03 && delay < r.cfg.safety.command_timeout_s + 0.1, "{delay}");
    drop(w);
    assert_eq!(r.p.stop_moves_acknowledged, 1);
    assert!(r.status().faults().contains(Faults::COMMAND_STALE));
    // Shut-down: StopMove again, answered; final Off.
    let n = r.count(API_STOP_MOVE, Service::Sport);
    r.p.shutdown(&r.clock);
    assert_eq!(r.count(API_STOP_MOVE, Service::Sport), n + 1);
    assert_eq!(r.p.stop_moves_acknowledged, 2);
    let now = r.clock.now_ns();
    r.lp.finish(&r.p, &mut r.ipc, now);
    assert_eq!(r.status().state(), DriverState::Off);
}

#[test]
fn a_silent_state_stream_is_a_fault_and_stopmove_is_resent_until_answered() {
    let mut r = Rig::new(cfg(Some("mcf")), "mcf");
    r.run(2.0, Some((0.0, 0.0, 0.0)));
    assert!(r.p.ready());
    r.run(1.0, Some((0.3, 0.0, 0.0)));
    r.world.lock().unwrap().silent = true;
    r.run(0.5, Some((0.3, 0.0, 0.0)));
    let st = r.status();
    assert_eq!(st.state(), DriverState::Fault);
    assert!(st.faults().contains(Faults::CONTROLLER_HEARTBEAT_LOST), "{}", st.faults());
    assert_eq!(r.count(API_STOP_MOVE, Service::Sport), 1);
    // No answer: resent after 1 s, up to three times, then reported.
    r.run(3.5, Some((0.3, 0.0, 0.0)));
    assert_eq!(r.count(API_STOP_MOVE, Service::Sport), 3);
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));
    // The robot returns: the faults clear, Move resumes.
    r.world.lock().unwrap().silent = false;
    r.run(2.5, Some((0.3, 0.0, 0.0)));
    assert_eq!(r.status().state(), DriverState::Ready, "{}", r.status().faults());
}

#[test]
fn selects_the_configured_motion_service_when_none_runs() {
    let mut r = Rig::new(cfg(Some("mcf")), "");
    r.run(2.5, Some((0.0, 0.0, 0.0)));
    assert_eq!(r.apis()[..4], [API_CHECK_MODE, API_SELECT_MODE, API_CHECK_MODE, API_STAND_UP]);
    assert!(r.p.ready());
}

#[test]
fn start_up_errors_are_faults_and_are_retried() {
    // No motion service and none configured: start-up fails, CONTROLLER_ERROR.
    let mut r = Rig::new(cfg(None), "");
    r.run(0.5, Some((0.0, 0.0, 0.0)));
    assert_eq!(r.status().state(), DriverState::Fault);
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));
    assert!(!r.p.ready());
    // Someone selects a service: the retry succeeds.
    r.world.lock().unwrap().robot.service = "mcf".into();
    r.run(5.0, Some((0.0, 0.0, 0.0)));
    assert!(r.p.ready());

    // A silent robot: CheckMode three times, then a fault.
    let mut r = Rig::new(cfg(Some("mcf")), "mcf");
    r.world.lock().unwrap().silent = true;
    r.run(3.5, Some((0.0, 0.0, 0.0)));
    assert_eq!(r.count(API_CHECK_MODE, Service::MotionSwitcher), 3);
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));

    // StandUp refused (3203): a fault, no BalanceStand, no Move.
    let mut r = Rig::new(cfg(Some("mcf")), "mcf");
    r.world.lock().unwrap().force_code = Some(CODE_NOT_AVAILABLE);
    r.run(1.0, Some((0.3, 0.0, 0.0)));
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));
    assert_eq!(r.count(API_BALANCE_STAND, Service::Sport), 0);
    assert_eq!(r.count(API_MOVE, Service::Sport), 0);
}

#[test]
fn unexpected_mode_and_error_code_are_faults() {
    let mut r = Rig::new(cfg(Some("mcf")), "mcf");
    r.run(2.0, Some((0.0, 0.0, 0.0)));
    assert!(r.p.ready());
    r.world.lock().unwrap().robot.fault = true;
    r.run(0.1, Some((0.3, 0.0, 0.0)));
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));
    r.world.lock().unwrap().robot.fault = false;
    r.run(0.1, Some((0.0, 0.0, 0.0)));
    assert_eq!(r.status().state(), DriverState::Ready);
    // Someone damps the robot (the remote, an app): mode 7 is not one Move works in.
    r.world.lock().unwrap().robot.mode = MODE_DAMPING;
    r.run(0.1, Some((0.3, 0.0, 0.0)));
    assert_eq!(r.status().state(), DriverState::Fault);
    assert!(r.status().faults().contains(Faults::CONTROLLER_ERROR));
}

#[test]
fn dry_run_decodes_state_and_never_writes() {
    let mut c = cfg(Some("mcf"));
    c.driver.dry_run = true;
    let mut r = Rig::new(c.clone(), "mcf");
    // The robot stands already (someone else stood it up); dry run only listens.
    {
        let mut w = r.world.lock().unwrap();
        w.robot.sport(&Request::new(1, API_STAND_UP, "{}", true), 0.0);
        w.robot.body_height_m = 0.32;
        w.robot.sport(&Request::new(2, API_BALANCE_STAND, "{}", true), 0.0);
        w.log.clear();
    }
    let dry = DrySportLink::new(MemLink(Arc::clone(&r.world)));
    let mut p = Go2Platform::new(&c, dry).unwrap();
    let mut lp = DriverLoop::new(&c);
    for _ in 0..100 {
        r.ipc.next = Some(VelocityCommand {
            seq: 1,
            timestamp_ns: r.clock.now_ns(),
            vx_m_s: 0.3,
            vy_m_s: 0.0,
            yaw_rate_rad_s: 0.0,
            mode: MotionMode::Velocity as u8,
            _reserved: [0; 3],
        });
        r.world.lock().unwrap().t_s += 0.02;
        lp.cycle(&mut p, &mut r.ipc, r.clock.now_ns());
        r.clock.advance(Duration::from_millis(20));
    }
    assert!(r.world.lock().unwrap().log.is_empty(), "dry run wrote nothing");
    assert_eq!(r.status().state(), DriverState::DryRun);
    assert!(!r.ipc.odom.is_empty(), "state is decoded into odometry");
    assert!(p.moves_sent > 50, "Moves are computed and logged: {}", p.moves_sent);
}
