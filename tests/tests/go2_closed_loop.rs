//! The Go2 closed loop over DDS with the real processes: `dtn-robot sim go2` on loopback (its
//! own DDS domain) and `dtn-robot up` (gateway, follower, driver) with the `go2` profile; plans
//! sent with the host library, judged by the simulator's true path. Then kill -9 of the
//! follower mid-plan: the driver's watchdog must send StopMove, seen on the wire by the
//! simulator's request log; and SIGTERM to the runtime, whose shut-down sends StopMove too.
//!
//! Figures (printed as `GO2-FIGURE:` lines, never asserted as maxima but for the issue's
//! tracking bounds): tracking RMS and final error, the Move rate and its jitter at the robot,
//! and the time from the kill to StopMove on the wire.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[allow(dead_code)]
mod hil_support;

use std::f64::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use hil_support::{KEY_HEX, bins, path_points, read_truth, run_dir, tracking, unix_now, wait_until};
use host_planner::link::RobotLink;
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PoseMm, Waypoint};
use shared_types::robot_to_planner::{AckResult, RefusalReason, Status};
use shared_types::state::{DriverState, FollowState};
use shared_types::wire::{AuthKey, SenderId};

const CASE: &str = "go2_closed_loop";

fn figure(name: &str, value: impl std::fmt::Display) {
    println!("GO2-FIGURE: {name} = {value}");
}

struct Rig {
    dir: PathBuf,
    port: u16,
    ipc_root: String,
    key: AuthKey,
    sim: Option<Child>,
    up: Option<Child>,
}

impl Drop for Rig {
    fn drop(&mut self) {
        let failed = std::thread::panicking();
        for c in [self.up.as_mut(), self.sim.as_mut()].into_iter().flatten() {
            let _ = Command::new("kill").args(["-INT", &c.id().to_string()]).status();
            std::thread::sleep(Duration::from_millis(500));
            let _ = c.kill();
            let _ = c.wait();
        }
        if failed {
            for f in ["up.log", "sim.log"] {
                let text = std::fs::read_to_string(self.dir.join(f)).unwrap_or_default();
                let lines: Vec<&str> = text.lines().collect();
                eprintln!("--- {f} (tail)\n{}", lines[lines.len().saturating_sub(40)..].join("\n"));
            }
            eprintln!("--- kept {}", self.dir.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

impl Rig {
    fn start(domain: u16) -> Rig {
        let bins = bins().unwrap();
        let dir = run_dir().join(CASE);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        hw_config::key::write_key_file(&dir.join("robot.key"), KEY_HEX).unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let text = hw_config::profiles::ROBOT_GO2.replace("domain_id = 0", &format!("domain_id = {domain}"));
        let mut e = hw_config::edit::TomlEdit::parse(&text).unwrap();
        e.set_str("driver.interface", "lo").unwrap();
        e.set_str("network.listen", &format!("127.0.0.1:{port}")).unwrap();
        e.set_str("network.key_file", &dir.join("robot.key").display().to_string()).unwrap();
        e.set_str("network.state_dir", &dir.join("state").display().to_string()).unwrap();
        let robot = dir.join("robot.toml");
        std::fs::write(&robot, e.finish()).unwrap();
        let sim = Command::new(&bins.robot)
            .args(["sim", "go2", "--interface", "lo", "--domain-id", &domain.to_string(), "--robot"])
            .arg(&robot)
            .arg("--truth-csv")
            .arg(dir.join("truth.csv"))
            .arg("--requests-csv")
            .arg(dir.join("requests.csv"))
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("sim.log")).unwrap())
            .spawn()
            .unwrap();
        let ipc_root = format!("go2cl{}", std::process::id());
        let up = Command::new(&bins.robot)
            .args(["--ipc-root", &ipc_root, "--ipc-prefix", &format!("iox2go2cl{}_", std::process::id()), "up", "--config"])
            .arg(&robot)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("up.log")).unwrap())
            .spawn()
            .unwrap();
        let rig = Rig { dir, port, ipc_root, key: AuthKey::from_hex(KEY_HEX).unwrap(), sim: Some(sim), up: Some(up) };
        let mut link = rig.link();
        wait_until("the Go2 standing, driver stopped, no faults", Duration::from_secs(120), || {
            let s = link.next_status(Duration::from_secs(2)).ok()?;
            (s.faults.is_empty() && s.driver == DriverState::Stopped).then_some(())
        });
        rig
    }

    fn link(&self) -> RobotLink {
        wait_until("the gateway to accept a connection", Duration::from_secs(120), || {
            RobotLink::connect(&format!("127.0.0.1:{}", self.port), self.key.clone(), SenderId(1), Duration::from_secs(5)).ok()
        })
    }

    fn send_plan(&self, plan: &Plan) -> (RobotLink, f64) {
        loop {
            let mut link = self.link();
            match link.send_plan(plan, Duration::from_secs(10)).unwrap().result {
                AckResult::Accepted => return (link, unix_now()),
                AckResult::Refused(RefusalReason::NotReady { .. }) => std::thread::sleep(Duration::from_millis(300)),
                other => panic!("plan refused: {other:?}"),
            }
        }
    }

    fn watch_until(&self, link: &mut RobotLink, what: &str, mut pred: impl FnMut(&Status) -> bool) -> Status {
        wait_until(what, Duration::from_secs(90), || link.next_status(Duration::from_secs(3)).ok().filter(|s| pred(s)))
    }

    /// The pid of a supervised process (`follower`, `driver`, `gateway`).
    fn pid(&self, role: &str) -> Option<u32> {
        for e in std::fs::read_dir("/proc").unwrap().filter_map(Result::ok) {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
            let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
            let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
            if args.contains(&self.ipc_root) && args.iter().any(|a| a == role) && !args.iter().any(|a| a == "up") {
                return Some(pid);
            }
        }
        None
    }
}

fn plan(id: u32, pts: &[(f64, f64)], max_speed_m_s: f64) -> Plan {
    Plan {
        plan_id: PlanId(id),
        robot: RobotName::try_from("go2").unwrap(),
        created_unix_ms: (unix_now() * 1000.0) as u64,
        frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1500, camera_pitch_mrad: 600, camera_roll_mrad: 0 },
        start: PoseMm::default(),
        waypoints: pts.iter().map(|&(x, y)| Waypoint::from_metres(x, y, None).unwrap()).collect(),
        goal_tolerance_mm: 20,
        max_speed_mm_s: (max_speed_m_s * 1000.0).round() as u16,
    }
}

/// The simulator's request log: (unix_s, api_id).
fn requests(path: &Path) -> Vec<(f64, i64)> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let mut c = l.split(',');
            Some((c.next()?.parse().ok()?, c.next()?.parse().ok()?))
        })
        .collect()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn go2_closed_loop_over_dds_and_stopmove_after_a_killed_follower() {
    let domain = (std::process::id() % 50) as u16 * 2 + 121;
    let rig = Rig::start(domain);

    // 1. The plan: 1 m straight, then a quarter circle of 0.6 m to the left, at 0.4 m/s.
    let pts = path_points(1.0, 0.6, FRAC_PI_2);
    let (mut link, accepted) = rig.send_plan(&plan(21, &pts, 0.4));
    let st = rig.watch_until(&mut link, "plan 21 to end", |s| {
        s.plan_id == Some(PlanId(21)) && matches!(s.state, FollowState::Reached | FollowState::Aborted | FollowState::Stopped | FollowState::Fault)
    });
    let ended = unix_now();
    assert_eq!(st.state, FollowState::Reached, "{st:?}");
    std::thread::sleep(Duration::from_millis(2500)); // settle; the truth log flushes once a second
    let settled = unix_now();
    let truth = read_truth(&rig.dir.join("truth.csv"));
    let (rms, fin) = tracking(&truth, &pts, accepted, ended, settled);
    figure("plan duration (s)", format!("{:.2}", ended - accepted));
    figure("tracking RMS, true path vs plan (m)", format!("{rms:.4}"));
    figure("final error, true pose vs goal (m)", format!("{fin:.4}"));
    assert!(rms <= 0.15, "tracking RMS {rms:.4} m");
    assert!(fin <= 0.10, "final error {fin:.4} m");

    // Move on the wire, at the robot: rate and jitter while the plan ran.
    let reqs = requests(&rig.dir.join("requests.csv"));
    let moves: Vec<f64> = reqs.iter().filter(|(t, a)| *a == 1008 && *t >= accepted && *t <= ended).map(|(t, _)| *t).collect();
    assert!(moves.len() > 50, "{} Moves while the plan ran", moves.len());
    let rate = (moves.len() - 1) as f64 / (moves[moves.len() - 1] - moves[0]);
    let mut gaps: Vec<f64> = moves.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    figure("Move rate at the robot (Hz)", format!("{rate:.1} (driver period 20 ms)"));
    figure(
        "Move interval p50 / p99 / max (ms)",
        format!("{:.1} / {:.1} / {:.1}", percentile(&gaps, 0.5) * 1e3, percentile(&gaps, 0.99) * 1e3, gaps[gaps.len() - 1] * 1e3),
    );
    assert!(rate > 25.0, "Moves at {rate:.1} Hz");
    assert!(gaps[gaps.len() - 1] < 1.0, "a gap of {:.3} s would let the robot's 1 s hold expire", gaps[gaps.len() - 1]);
    let stop_after_plan = reqs.iter().any(|(t, a)| *a == 1003 && *t >= ended - 0.5);
    assert!(stop_after_plan, "StopMove when the plan ended");

    // 2. kill -9 of the follower while walking: StopMove on the wire.
    let (mut link, _) = rig.send_plan(&plan(22, &path_points(3.0, 0.0, 0.0), 0.4));
    rig.watch_until(&mut link, "plan 22 cruising", |s| s.plan_id == Some(PlanId(22)) && s.state == FollowState::Following && s.speed_m_s > 0.3);
    let follower = rig.pid("follower").expect("the follower's pid");
    let killed = unix_now();
    assert!(Command::new("kill").args(["-KILL", &follower.to_string()]).status().unwrap().success());
    let stop = wait_until("StopMove after the kill", Duration::from_secs(10), || {
        std::thread::sleep(Duration::from_millis(1100)); // the request log flushes once a second
        requests(&rig.dir.join("requests.csv")).iter().find(|(t, a)| *a == 1003 && *t >= killed).map(|(t, _)| *t)
    });
    figure("kill -9 follower -> StopMove on the wire (s)", format!("{:.3} (command_timeout_s 0.2)", stop - killed));
    let last_move = requests(&rig.dir.join("requests.csv")).iter().filter(|(t, a)| *a == 1008 && *t <= stop).map(|(t, _)| *t).fold(0.0, f64::max);
    figure("last Move before StopMove, after the kill (s)", format!("{:.3}", last_move - killed));
    assert!(stop - killed < 2.0, "StopMove {:.3} s after the kill", stop - killed);
    drop(link);

    // 3. SIGTERM to the runtime (what systemd sends): the driver's shut-down sends StopMove.
    let mut rig = rig;
    let mut up = rig.up.take().unwrap();
    let termed = unix_now();
    assert!(Command::new("kill").args(["-TERM", &up.id().to_string()]).status().unwrap().success());
    wait_until("dtn-robot up to exit on SIGTERM", Duration::from_secs(30), || up.try_wait().ok().flatten());
    let stop = wait_until("StopMove after SIGTERM", Duration::from_secs(10), || {
        std::thread::sleep(Duration::from_millis(1100));
        requests(&rig.dir.join("requests.csv")).iter().find(|(t, a)| *a == 1003 && *t >= termed).map(|(t, _)| *t)
    });
    figure("SIGTERM to dtn-robot up -> StopMove on the wire (s)", format!("{:.3}", stop - termed));
}
