//! The rig behind the HIL cases: the real `dtn-robot` processes (`up`: gateway, follower,
//! driver), a CAN simulator on `vcan0` writing its true pose, `candump` logging the bus, and the
//! host library ([`host_planner::link::RobotLink`]) on the gateway's TCP port.
//!
//! Every rig has its own directory, robot file, key, TCP port and IPC root, so cases never
//! meet. Figures go to stdout as `HIL-FIGURE: <case>: <name> = <value>` lines.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use host_planner::geometry::polyline;
use host_planner::link::RobotLink;
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PlannerMessage, PoseMm, Waypoint};
use shared_types::robot_to_planner::{Ack, AckResult, RefusalReason, RobotMessage, Status};
use shared_types::state::{DriverState, FollowState};
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, frame_len_from_header};

pub const IFACE: &str = "vcan0";
pub const KEY_HEX: &str = "8f1e2d3c4b5a69788796a5b4c3d2e1f00f1e2d3c4b5a69788796a5b4c3d2e1f0";

/// The binary under test, next to this test binary's `deps/` folder (cargo puts every
/// workspace binary in `target/<profile>/`). The planner side is the host library itself.
#[derive(Debug, Clone)]
pub struct Bins {
    pub robot: PathBuf,
}

pub fn bins() -> Result<Bins, String> {
    let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
    let dir = exe.parent().and_then(Path::parent).ok_or("test binary has no target dir")?;
    let b = Bins { robot: dir.join("dtn-robot") };
    if b.robot.exists() {
        Ok(b)
    } else {
        Err(format!(
            "the HIL suite runs the real binary and {} does not exist: build it first with \
             `cargo build -p robot-runtime --bins` (same CARGO_TARGET_DIR), or run `cargo test --workspace`, which builds it",
            b.robot.display()
        ))
    }
}

/// Where the rigs keep their files: `target/<profile>/hil-runs/` (inside the VM that is the
/// host's directory, mounted read-write), kept when a case fails.
pub fn run_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().join("hil-runs")
}

/// Whether the cases run inside the emulated VM (`tests/hil/vcan-vm.sh` sets this).
pub fn in_vm() -> bool {
    std::env::var_os("DTN_IN_VCAN_VM").is_some()
}

/// Newest modification time of the files under `dir`.
fn newest(dir: &Path) -> Option<SystemTime> {
    let mut best = None;
    for e in std::fs::read_dir(dir).ok()?.filter_map(Result::ok) {
        let p = e.path();
        let t = if p.is_dir() { newest(&p) } else { e.metadata().ok().and_then(|m| m.modified().ok()) };
        best = best.max(t);
    }
    best
}

/// A warning when the binary is older than its crate's sources (`cargo test -p dtn-tests` does
/// not rebuild other packages' binaries; `cargo test --workspace` does).
pub fn staleness(b: &Bins) -> Vec<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    [(&b.robot, "robot-runtime")]
        .into_iter()
        .filter_map(|(bin, krate)| {
            let built = std::fs::metadata(bin).ok()?.modified().ok()?;
            let src = newest(&root.join(krate).join("src"))?;
            (src > built).then(|| {
                format!("WARNING: {} is older than {krate}/src: the suite tests the old build (cargo build -p {krate} --bins)", bin.display())
            })
        })
        .collect()
}

pub fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_secs_f64()
}

pub fn figure(case: &str, name: &str, value: impl std::fmt::Display) {
    println!("HIL-FIGURE: {case}: {name} = {value}");
}

pub fn wait_until<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The two CAN bases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Base {
    /// ODrive CAN Simple, the `ugv-odrive` profile.
    Odrive,
    /// AgileX CAN v2, the `scout-mini` profile.
    Agilex,
}

impl Base {
    pub fn robot_name(self) -> &'static str {
        match self {
            Self::Odrive => "ugv-odrive",
            Self::Agilex => "scout-mini",
        }
    }
    fn sim(self) -> &'static str {
        match self {
            Self::Odrive => "odrive-can",
            Self::Agilex => "agilex-can",
        }
    }
    fn profile(self) -> &'static str {
        match self {
            Self::Odrive => hw_config::profiles::ROBOT_UGV_ODRIVE,
            Self::Agilex => hw_config::profiles::ROBOT_SCOUT_MINI,
        }
    }
    pub fn dbc(self) -> PathBuf {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robot-runtime/dbc");
        root.join(match self {
            Self::Odrive => "odrive_can.dbc",
            Self::Agilex => "agilex_v2.dbc",
        })
    }
    pub fn config(self) -> hw_config::RobotConfig {
        hw_config::RobotConfig::from_toml_str(self.profile(), "profile.toml").unwrap()
    }
}

/// A path: a straight run, then (when `arc_rad` ≠ 0) a left arc, from the origin heading +x.
pub fn path_points(straight_m: f64, arc_radius_m: f64, arc_rad: f64) -> Vec<(f64, f64)> {
    let step = 0.02;
    let mut pts: Vec<(f64, f64)> = (1..=(straight_m / step).round() as usize).map(|i| (i as f64 * step, 0.0)).collect();
    if arc_rad != 0.0 {
        let n = (arc_radius_m * arc_rad.abs() / step).ceil() as usize;
        for i in 1..=n {
            let a = arc_rad * i as f64 / n as f64;
            pts.push((straight_m + arc_radius_m * a.abs().sin(), arc_radius_m * (1.0 - a.cos()) * a.signum()));
        }
    }
    pts
}

pub fn plan(base: Base, id: u32, pts: &[(f64, f64)], max_speed_m_s: f64) -> Plan {
    Plan {
        plan_id: PlanId(id),
        robot: RobotName::try_from(base.robot_name()).unwrap(),
        created_unix_ms: (unix_now() * 1000.0) as u64,
        frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1500, camera_pitch_mrad: 600, camera_roll_mrad: 0 },
        start: PoseMm::default(),
        waypoints: pts.iter().map(|&(x, y)| Waypoint::from_metres(x, y, None).unwrap()).collect(),
        goal_tolerance_mm: 20,
        max_speed_mm_s: (max_speed_m_s * 1000.0).round() as u16,
    }
}

/// One row of the simulator's truth log.
#[derive(Debug, Clone, Copy)]
pub struct TruthRow {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub vx_m_s: f64,
    pub yaw_rate_rad_s: f64,
    pub unix_s: f64,
}

pub fn read_truth(path: &Path) -> Vec<TruthRow> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap_or_else(|| panic!("truth log has no {n}: {header:?}"));
    let (x, y, yaw, vx, w, t) = (col("x_m"), col("y_m"), col("yaw_rad"), col("vx_m_s"), col("yaw_rate_rad_s"), col("unix_s"));
    lines
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').map(|c| c.parse().unwrap_or(f64::NAN)).collect();
            (v.len() == header.len() && v.iter().all(|x| x.is_finite()))
                .then(|| TruthRow { x_m: v[x], y_m: v[y], yaw_rad: v[yaw], vx_m_s: v[vx], yaw_rate_rad_s: v[w], unix_s: v[t] })
        })
        .collect()
}

/// The truth row at (or just before) `t`.
pub fn truth_at(rows: &[TruthRow], t: f64) -> TruthRow {
    *rows.iter().rev().find(|r| r.unix_s <= t).or(rows.first()).expect("empty truth log")
}

/// `p` (truth frame) in the frame whose origin is `origin` (a truth pose).
pub fn relative_to(origin: &TruthRow, x: f64, y: f64) -> (f64, f64) {
    let (dx, dy) = (x - origin.x_m, y - origin.y_m);
    let (s, c) = origin.yaw_rad.sin_cos();
    (c * dx + s * dy, -s * dx + c * dy)
}

/// Tracking figures of the true path against the plan: (RMS distance to the path while the
/// plan ran, final distance to the goal after the robot stopped).
pub fn tracking(rows: &[TruthRow], pts: &[(f64, f64)], accepted_unix: f64, ended_unix: f64, settled_unix: f64) -> (f64, f64) {
    let origin = truth_at(rows, accepted_unix);
    // The plan's points start after the robot's own position, the origin of the plan.
    let path: Vec<(f64, f64)> = std::iter::once((0.0, 0.0)).chain(pts.iter().copied()).collect();
    let d: Vec<f64> = rows
        .iter()
        .filter(|r| r.unix_s >= accepted_unix && r.unix_s <= ended_unix)
        .map(|r| polyline::distance_to(relative_to(&origin, r.x_m, r.y_m), &path))
        .collect();
    assert!(d.len() > 50, "truth log covers the run: {} rows", d.len());
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let end = truth_at(rows, settled_unix);
    let (ex, ey) = relative_to(&origin, end.x_m, end.y_m);
    let goal = *pts.last().unwrap();
    (rms, (ex - goal.0).hypot(ey - goal.1))
}

/// A frame decoded by cantools from the candump log.
#[derive(Debug, Clone)]
pub struct BusFrame {
    pub t: f64,
    pub id: u16,
    pub sig: HashMap<String, f64>,
}

impl BusFrame {
    pub fn get(&self, name: &str) -> f64 {
        *self.sig.get(name).unwrap_or_else(|| panic!("frame {:03X} has no {name}: {:?}", self.id, self.sig))
    }
}

/// Decodes `log` with cantools and `dbc`, keeping the frames with the given ids.
pub fn decode_bus(dbc: &Path, log: &Path, ids: &[u16]) -> Vec<BusFrame> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("hil/candump_decode.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(dbc)
        .arg(log)
        .args(ids.iter().map(|i| format!("{i:X}")))
        .output()
        .expect("python3 (cantools from .ci/requirements.txt)");
    assert!(out.status.success(), "{} failed: {}", script.display(), String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines()
        .map(|l| {
            let mut it = l.split_whitespace();
            let t: f64 = it.next().unwrap().parse().unwrap();
            let id = u16::from_str_radix(it.next().unwrap(), 16).unwrap();
            let name = it.next().unwrap();
            assert_ne!(name, "ERROR", "cantools could not decode a frame: {l}");
            let sig = it
                .map(|kv| {
                    let (k, v) = kv.split_once('=').unwrap();
                    (k.to_string(), v.parse::<f64>().unwrap())
                })
                .collect();
            BusFrame { t, id, sig }
        })
        .collect()
}

/// Frames per second and the longest gap of `frames` between `t0` and `t1`.
pub fn rate(frames: &[&BusFrame], t0: f64, t1: f64) -> (f64, f64) {
    let t: Vec<f64> = frames.iter().map(|f| f.t).filter(|t| *t >= t0 && *t <= t1).collect();
    assert!(t.len() > 10, "{} frames between {t0} and {t1}", t.len());
    let hz = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    let gap = t.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    (hz, gap)
}

/// The process tree under test and its observers.
pub struct Rig {
    pub case: &'static str,
    pub base: Base,
    pub dir: PathBuf,
    pub port: u16,
    pub ipc_root: String,
    ipc_prefix: String,
    pub key: AuthKey,
    sim: Option<Child>,
    up: Option<Child>,
    candump: Option<Child>,
    pub truth_csv: PathBuf,
    pub candump_log: PathBuf,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn signal(pid: u32, sig: &str) {
    let _ = Command::new("kill").args([sig, &pid.to_string()]).stderr(Stdio::null()).status();
}

fn wait_exit(child: &mut Child, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if child.try_wait().ok().flatten().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

fn spawn_up(bin: &Path, ipc_root: &str, prefix: &str, robot: &Path, log: &Path) -> Child {
    Command::new(bin)
        .args(["--ipc-root", ipc_root, "--ipc-prefix", prefix, "up", "--config"])
        .arg(robot)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

impl Rig {
    /// Starts candump, the simulator and `dtn-robot up` for `base`, and waits until the
    /// gateway reports the robot idle with no faults.
    pub fn start(case: &'static str, base: Base) -> Rig {
        let bins = bins().unwrap();
        let dir = run_dir().join(case);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        hw_config::key::write_key_file(&dir.join("robot.key"), KEY_HEX).unwrap();
        let port = free_port();
        let mut e = hw_config::edit::TomlEdit::parse(base.profile()).unwrap();
        e.set_str("driver.interface", IFACE).unwrap();
        e.set_str("network.listen", &format!("127.0.0.1:{port}")).unwrap();
        e.set_str("network.key_file", &dir.join("robot.key").display().to_string()).unwrap();
        e.set_str("network.state_dir", &dir.join("state").display().to_string()).unwrap();
        if in_vm() {
            // The emulated VM stalls processes for a few hundred ms now and then; a
            // stale-odometry blip would fault a plan that is tracking fine. The command
            // and heartbeat timeouts (which the cases measure) stay as shipped.
            e.set_f64("safety.odometry_timeout_s", 0.5).unwrap();
        }
        let text = e.finish();
        let robot = dir.join("robot.toml");
        std::fs::write(&robot, text).unwrap();
        let ipc_root = format!("hil{}{}", std::process::id(), case.chars().filter(char::is_ascii_alphanumeric).take(16).collect::<String>());
        let prefix = format!("iox2hil{}_", std::process::id());
        let (truth_csv, candump_log) = (dir.join("truth.csv"), dir.join("candump.log"));
        // candump: -L log format on stdout, -D survive the interface going down; the flood
        // case's id is left out of the log.
        let candump = Command::new("candump")
            .args(["-L", "-D", &format!("{IFACE},{FLOOD_ID:03X}~7FF")])
            .stdout(std::fs::File::create(&candump_log).unwrap())
            .stderr(Stdio::null())
            .spawn()
            .expect("candump (can-utils, installed by .ci/setup)");
        let sim = Command::new(&bins.robot)
            .args(["sim", base.sim(), "--interface", IFACE, "--robot"])
            .arg(&robot)
            .arg("--truth-csv")
            .arg(&truth_csv)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join("sim.log")).unwrap())
            .spawn()
            .unwrap();
        let up = spawn_up(&bins.robot, &ipc_root, &prefix, &robot, &dir.join("up.log"));
        let rig = Rig {
            case,
            base,
            dir,
            port,
            ipc_root,
            ipc_prefix: prefix,
            key: AuthKey::from_hex(KEY_HEX).unwrap(),
            sim: Some(sim),
            up: Some(up),
            candump: Some(candump),
            truth_csv,
            candump_log,
        };
        let t0 = Instant::now();
        rig.wait_idle(Duration::from_secs(120));
        figure(case, "stack up (s)", format!("{:.1}", t0.elapsed().as_secs_f64()));
        rig
    }

    /// Stops the whole runtime (`dtn-robot up`, SIGINT) and starts it again on the same robot
    /// file and state folder; waits until the robot is idle again.
    pub fn restart_runtime(&mut self) {
        if let Some(mut up) = self.up.take() {
            signal(up.id(), "-INT");
            if !wait_exit(&mut up, Duration::from_secs(30)) {
                let _ = up.kill();
                let _ = up.wait();
            }
        }
        // Let the old processes' IPC resources go before the new ones open them (an immediate
        // restart can meet services still being torn down; the supervisor retries, but slowly
        // in the emulated VM).
        std::thread::sleep(Duration::from_secs(2));
        let bins = bins().unwrap();
        let log = self.dir.join("up-restarted.log");
        self.up = Some(spawn_up(&bins.robot, &self.ipc_root, &self.ipc_prefix, &self.dir.join("robot.toml"), &log));
        wait_until("the restarted gateway to accept a connection", Duration::from_secs(300), || {
            RobotLink::connect(&self.addr(), self.key.clone(), SenderId(1), Duration::from_secs(5)).ok()
        });
        self.wait_idle(Duration::from_secs(240));
    }

    pub fn addr(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    /// A host-library connection (retried while the gateway is not listening yet).
    pub fn link(&self) -> RobotLink {
        wait_until("the gateway to accept a connection", Duration::from_secs(120), || {
            RobotLink::connect(&self.addr(), self.key.clone(), SenderId(1), Duration::from_secs(5)).ok()
        })
    }

    /// Waits for a status: follower idle (or the state `follow`), driver stopped, no faults.
    pub fn wait_idle(&self, timeout: Duration) -> Status {
        let mut link = self.link();
        wait_until("the robot idle, driver stopped, no faults", timeout, || {
            let s = link.next_status(Duration::from_secs(2)).ok()?;
            (s.faults.is_empty() && s.driver == DriverState::Stopped && matches!(s.state, FollowState::Idle | FollowState::Reached | FollowState::Fault | FollowState::Aborted | FollowState::Stopped)).then_some(s)
        })
    }

    /// Sends a plan with the host library (retrying `NotReady` while the processes come up);
    /// returns the link (to watch it) and the Unix time of the acceptance.
    pub fn send_plan(&self, plan: &Plan) -> (RobotLink, f64) {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let mut link = self.link();
            let ack = link.send_plan(plan, Duration::from_secs(10)).unwrap();
            match ack.result {
                AckResult::Accepted => return (link, unix_now()),
                AckResult::Refused(RefusalReason::NotReady { .. }) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(300));
                }
                other => panic!("plan {:?} refused: {other:?}", plan.plan_id),
            }
        }
    }

    /// Reads status until `pred` holds; returns every status read.
    pub fn watch_until(&self, link: &mut RobotLink, what: &str, timeout: Duration, mut pred: impl FnMut(&Status) -> bool) -> Vec<Status> {
        let mut seen = Vec::new();
        let deadline = Instant::now() + timeout;
        loop {
            assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}; last status {:?}", seen.last());
            match link.next_status(Duration::from_secs(3)) {
                Ok(s) => {
                    let done = pred(&s);
                    seen.push(s);
                    if done {
                        return seen;
                    }
                }
                Err(e) => panic!("status stream ended while waiting for {what}: {e}"),
            }
        }
    }

    /// Follows plan `id` until it ends; returns the final status and the Unix time.
    pub fn run_to_end(&self, link: &mut RobotLink, id: u32, timeout: Duration) -> (Status, f64) {
        let seen = self.watch_until(link, &format!("plan {id} to end"), timeout, |s| {
            s.plan_id == Some(PlanId(id)) && matches!(s.state, FollowState::Reached | FollowState::Aborted | FollowState::Stopped | FollowState::Fault)
        });
        (*seen.last().unwrap(), unix_now())
    }

    /// The pid of one of the supervised processes (`gateway`, `follower`, `driver`).
    pub fn pid(&self, role: &str) -> Option<u32> {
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

    pub fn sim_pid(&self) -> u32 {
        self.sim.as_ref().unwrap().id()
    }

    /// The latest truth rows (the simulator flushes its log once a second).
    pub fn truth(&self) -> Vec<TruthRow> {
        read_truth(&self.truth_csv)
    }

    /// Stops everything in order (supervisor, simulator, candump) and returns the truth log.
    pub fn finish(&mut self) -> Vec<TruthRow> {
        if let Some(mut up) = self.up.take() {
            signal(up.id(), "-INT");
            if !wait_exit(&mut up, Duration::from_secs(30)) {
                let _ = up.kill();
            }
            let _ = up.wait();
        }
        for child in [self.sim.take(), self.candump.take()].into_iter().flatten() {
            let mut c = child;
            signal(c.id(), "-INT");
            if !wait_exit(&mut c, Duration::from_secs(10)) {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        self.truth()
    }

    pub fn tail(&self, file: &str, n: usize) -> String {
        let text = std::fs::read_to_string(self.dir.join(file)).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        let failed = std::thread::panicking();
        for c in [self.up.as_mut(), self.sim.as_mut(), self.candump.as_mut()].into_iter().flatten() {
            let _ = c.kill();
            let _ = c.wait();
        }
        if failed {
            eprintln!("--- {}: up.log (tail)\n{}\n--- sim.log (tail)\n{}", self.case, self.tail("up.log", 60), self.tail("sim.log", 20));
            eprintln!("--- {}: logs, truth and candump kept in {}", self.case, self.dir.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The id the flooding node uses (no platform here uses it; candump leaves it out).
pub const FLOOD_ID: u16 = 0x555;

/// Sends raw bytes on a fresh connection and returns the first Ack (the gateway's answer).
pub fn raw_request(addr: &str, bytes: &[u8], key: &AuthKey) -> Ack {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    s.write_all(bytes).unwrap();
    let mut guard = ReplayGuard::new();
    loop {
        let mut h = [0u8; HEADER_LEN];
        s.read_exact(&mut h).unwrap();
        let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
        buf[..HEADER_LEN].copy_from_slice(&h);
        s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
        if let RobotMessage::Ack(a) = RobotMessage::decode(&buf, key, &mut guard).unwrap().message {
            return a;
        }
    }
}

/// Encodes a plan frame with `key` and sequence number `seq` from sender `sender`.
pub fn plan_frame(plan: &Plan, key: &AuthKey, sender: u32, seq: u64) -> Vec<u8> {
    let mut counter = shared_types::wire::SequenceCounter::new(SenderId(sender), seq);
    PlannerMessage::Plan(plan.clone()).encode(&mut counter, key).unwrap()
}
