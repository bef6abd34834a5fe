//! Executing a plan on a simulated robot (`dreamtonav demo --execute`): the robot runtime and a
//! platform simulator run as child processes on this machine, the plan goes to the runtime's
//! gateway over TCP exactly as to a real robot, and the simulator's true pose is compared with
//! the plan.
//!
//! In: a [`Plan`] (plan frame), the robot file it was made for, an output folder, the
//! `dtn-robot` binary ([`find_dtn_robot`]: next to this executable, else on `PATH`). Out:
//! `executed.csv` (`t,x,y,yaw`: the simulator's true pose in the plan frame, s since the plan
//! was accepted, m, rad), `executed_vs_plan.png` (top-down, planned path against executed), and
//! an [`ExecutionReport`] (end state, tracking RMS and max against the planned path, final error
//! against the plan's goal, m).
//!
//! host-planner does not link the runtime (the dependency direction is fixed); it only starts
//! the `dtn-robot` binary:
//!
//! 1. a loopback copy of the robot file (`execute/robot.toml`: body, limits and follower as
//!    given; gateway on a free loopback port with a fresh key; IPC names private to this run;
//!    the watchdog timeouts raised to at least 1 s, since a shared desktop is not the robot's
//!    computer and a scheduling hiccup must not fault the run);
//!    its driver talks to the simulator over a link that needs no CAN interface: a quadruped
//!    keeps its Unitree Go1 high-level UDP driver (`dtn-robot sim go1` on a loopback port); a
//!    differential drive gets the closest such option, the same ODrive controller over its
//!    serial ASCII protocol on a pseudo-terminal (`dtn-robot sim odrive-serial`) — its CAN
//!    driver would need vcan. [`ExecutionReport::simulator`] says which ran;
//! 2. `dtn-robot sim … --truth-csv` (the simulator's true pose, the stand-in for motion
//!    capture) and `dtn-robot up` (gateway, follower, driver as separate processes);
//! 3. the plan is sent with [`RobotLink`], Status is watched until the plan ends (Reached,
//!    Aborted, Stopped, Fault) or a deadline passes;
//! 4. the true pose is mapped into the plan frame the way the follower aligns the plan: the
//!    plan's start pose `S` is tied to the robot's pose `T₀` when the plan was accepted,
//!    `plan_from_truth = S ∘ T₀⁻¹` (the robot files' `safety.start_check = "off"`: the photo
//!    shows the robot where it stands).
//!
//! Both children are stopped (SIGTERM, then SIGKILL) whatever happens.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use hw_config::robot::RobotKind;
use hw_config::RobotConfig;
use shared_types::planner_to_robot::Plan;
use shared_types::robot_to_planner::{AckResult, Status};
use shared_types::state::FollowState;
use shared_types::wire::SenderId;

use crate::geometry::polyline;
use crate::link::{load_key, LinkError, RobotLink};
use crate::report::plot::{render_plot, Series};

/// Why a plan could not be executed.
#[derive(Debug, thiserror::Error)]
pub enum ExecuteError {
    /// `DTN_ROBOT_BIN` names a file that is not there (no other binary is tried in its place).
    #[error("DTN_ROBOT_BIN names {path}, which is not a file (the dtn-robot binary to run); fix or unset it", path = path.display())]
    RuntimeBinMissing {
        /// What `DTN_ROBOT_BIN` says.
        path: PathBuf,
    },
    /// `dtn-robot` was not found.
    #[error(
        "dtn-robot (the robot runtime) was not found (DTN_ROBOT_BIN, next to {exe}, or on PATH); build it with \
         `cargo build --release -p robot-runtime` (it lands next to dreamtonav) or install it on PATH",
        exe = exe.display()
    )]
    RuntimeNotFound {
        /// This executable.
        exe: PathBuf,
    },
    /// Setting up the run (files, ports, processes) failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// Why it failed.
        source: std::io::Error,
    },
    /// The loopback robot file does not validate.
    #[error("the loopback robot file {path}: {message}", path = path.display())]
    RobotFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A child process exited early.
    #[error("{process} exited early ({status}); its log: {log}", log = log.display())]
    ChildExited {
        /// `sim` or `up`.
        process: &'static str,
        /// Its exit status.
        status: String,
        /// Its stderr log.
        log: PathBuf,
    },
    /// The gateway did not accept a connection in time.
    #[error("the robot runtime's gateway did not answer on {addr} within {seconds} s (logs in {dir})", dir = dir.display())]
    GatewayTimeout {
        /// Its address.
        addr: String,
        /// The wait, s.
        seconds: u64,
        /// The run folder.
        dir: PathBuf,
    },
    /// Talking to the gateway failed.
    #[error("robot link: {0}")]
    Link(#[from] LinkError),
    /// The gateway refused the plan.
    #[error("the robot refused the plan: {0}")]
    Refused(String),
    /// The simulator's true-pose log is missing or holds no pose after the plan was accepted.
    #[error("{path}: {message}", path = path.display())]
    Truth {
        /// The CSV.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Writing the outputs failed.
    #[error("{0}")]
    Output(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> ExecuteError {
    let what = what.into();
    move |source| ExecuteError::Io { what, source }
}

/// What the execution did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExecutionReport {
    /// The simulator that ran, and why that one.
    pub simulator: String,
    /// The plan's end state (`reached`, `aborted`, `stopped`, `fault`, or `timeout`).
    pub end_state: String,
    /// The faults of the last status.
    pub faults: String,
    /// Seconds from acceptance to the end.
    pub duration_s: f64,
    /// RMS distance of the executed path from the planned path, m.
    pub tracking_rms_m: f64,
    /// Largest distance from the planned path, m.
    pub tracking_max_m: f64,
    /// Distance of the executed end position from the plan's goal, m.
    pub final_error_m: f64,
    /// The plan's goal tolerance, m.
    pub goal_tolerance_m: f64,
    /// True-pose samples compared.
    pub samples: usize,
    /// Status messages received.
    pub status_messages: usize,
    /// Files written (executed.csv, executed_vs_plan.png) and the run's folder with the logs.
    pub files: Vec<String>,
}

/// Settings of [`execute_plan`].
#[derive(Debug, Clone)]
pub struct ExecuteConfig {
    /// The `dtn-robot` binary.
    pub dtn_robot: PathBuf,
    /// Longest wait for the gateway to come up, s.
    pub startup_timeout_s: f64,
    /// Longest run: `max(min_run_s, run_factor × plan duration)`.
    pub min_run_s: f64,
    /// See `min_run_s`.
    pub run_factor: f64,
    /// Seed of the simulator's noise.
    pub seed: u64,
}

impl ExecuteConfig {
    /// Defaults for `dtn_robot`: generous timeouts (a loaded machine must not make it fail).
    pub fn new(dtn_robot: PathBuf) -> Self {
        Self { dtn_robot, startup_timeout_s: 60.0, min_run_s: 60.0, run_factor: 4.0, seed: 1 }
    }
}

/// `dtn-robot`: the file named by the environment variable `DTN_ROBOT_BIN` (only that one when
/// it is set: a missing file is an error, not a reason to run another binary), else next to
/// this executable (or, for a test binary in `target/*/deps`, one folder up), else on `PATH`.
pub fn find_dtn_robot() -> Result<PathBuf, ExecuteError> {
    if let Some(named) = std::env::var_os("DTN_ROBOT_BIN").filter(|v| !v.is_empty()).map(PathBuf::from) {
        return if named.is_file() { Ok(named) } else { Err(ExecuteError::RuntimeBinMissing { path: named }) };
    }
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("dreamtonav"));
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(dir) = exe.parent() {
        candidates.push(dir.join("dtn-robot"));
        if let Some(up) = dir.parent() {
            candidates.push(up.join("dtn-robot"));
        }
    }
    if let Some(path) = std::env::var_os("PATH") {
        candidates.extend(std::env::split_paths(&path).map(|d| d.join("dtn-robot")));
    }
    candidates.into_iter().find(|p| p.is_file()).ok_or(ExecuteError::RuntimeNotFound { exe })
}

fn free_tcp_port() -> Result<u16, ExecuteError> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(io("finding a free TCP port"))?.port())
}

fn free_udp_port() -> Result<u16, ExecuteError> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map_err(io("finding a free UDP port"))?.port())
}

/// Which simulator runs the robot, and the `[driver]` section that talks to it.
enum SimPlan {
    Go1 { listen: String },
    OdriveSerial { link: PathBuf },
}

/// The robot file's text with its `[driver]` section replaced, the gateway on `listen` with
/// `key_file`, and the watchdog timeouts raised to at least [`MIN_SIM_TIMEOUT_S`] (this machine
/// is a desktop sharing its cores, not the robot's computer: a few hundred ms of scheduling
/// delay must not fault the simulated run). Everything else stays as written.
fn loopback_text(original: &str, driver: &str, listen: &str, key_file: &Path) -> Result<String, hw_config::edit::EditError> {
    let mut e = hw_config::edit::TomlEdit::parse(original)?;
    e.replace_section("driver", driver)?;
    for key in RELAXED_TIMEOUTS {
        let path = format!("safety.{key}");
        if let Some(v) = e.get_f64(&path) {
            e.set_f64(&path, v.max(MIN_SIM_TIMEOUT_S))?;
        }
    }
    e.set_str("network.listen", listen)?;
    e.set_str("network.key_file", &key_file.display().to_string())?;
    // The run's own replay guard, beside its key.
    if let Some(dir) = key_file.parent() {
        e.set_str("network.state_dir", &dir.join("state").display().to_string())?;
    }
    Ok(e.finish())
}

/// The robot file's watchdog timeouts that the loopback copy raises to at least
/// [`MIN_SIM_TIMEOUT_S`].
const RELAXED_TIMEOUTS: [&str; 3] = ["command_timeout_s", "odometry_timeout_s", "heartbeat_timeout_s"];
/// See [`RELAXED_TIMEOUTS`], s.
const MIN_SIM_TIMEOUT_S: f64 = 1.0;

struct Children {
    list: Vec<(&'static str, Child)>,
}

impl Children {
    fn check(&mut self, logs: &Path) -> Result<(), ExecuteError> {
        for (name, c) in &mut self.list {
            if let Ok(Some(st)) = c.try_wait() {
                return Err(ExecuteError::ChildExited { process: name, status: st.to_string(), log: logs.join(format!("{name}.log")) });
            }
        }
        Ok(())
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        // The supervisor first (its children get SIGTERM from it, and the driver stops the
        // platform), then the simulator.
        for (_, c) in self.list.iter_mut().rev() {
            if let Ok(pid) = i32::try_from(c.id()) {
                let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), nix::sys::signal::Signal::SIGTERM);
            }
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline {
                if matches!(c.try_wait(), Ok(Some(_))) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn random_key_hex() -> Result<String, ExecuteError> {
    hw_config::key::random_key_hex().map_err(io("reading /dev/urandom for the run's key"))
}

/// One true-pose row: (unix s, x, y, yaw).
fn read_truth(path: &Path) -> Result<Vec<(f64, f64, f64, f64)>, ExecuteError> {
    let text = std::fs::read_to_string(path).map_err(|e| ExecuteError::Truth { path: path.to_path_buf(), message: e.to_string() })?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(ix), Some(iy), Some(iyaw), Some(iu)) = (col("x_m"), col("y_m"), col("yaw_rad"), col("unix_s")) else {
        return Err(ExecuteError::Truth { path: path.to_path_buf(), message: format!("expected columns x_m,y_m,yaw_rad,unix_s, got {header:?}") });
    };
    let mut out = Vec::new();
    for line in lines {
        let v: Vec<f64> = line.split(',').filter_map(|s| s.trim().parse().ok()).collect();
        if let (Some(&x), Some(&y), Some(&yaw), Some(&u)) = (v.get(ix), v.get(iy), v.get(iyaw), v.get(iu)) {
            out.push((u, x, y, yaw));
        }
    }
    Ok(out)
}

fn unix_now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Runs `plan` on a simulated robot (see the module doc); writes into `out`.
pub fn execute_plan(plan: &Plan, robot_file: &Path, robot: &RobotConfig, out: &Path, cfg: &ExecuteConfig, progress: &mut dyn FnMut(&str)) -> Result<ExecutionReport, ExecuteError> {
    let run = out.join("execute");
    std::fs::create_dir_all(&run).map_err(io(format!("creating {}", run.display())))?;
    let run = run.canonicalize().map_err(io(format!("resolving {}", run.display())))?;
    let original = std::fs::read_to_string(robot_file).map_err(io(format!("reading {}", robot_file.display())))?;
    let key_file = run.join("robot.key");
    hw_config::key::write_key_file(&key_file, &random_key_hex()?).map_err(io(format!("writing {}", key_file.display())))?;
    let listen = format!("127.0.0.1:{}", free_tcp_port()?);
    let (sim, driver, simulator) = match robot.kind {
        RobotKind::Quadruped => {
            let (sim_port, local_port) = (free_udp_port()?, free_udp_port()?);
            let listen_sim = format!("127.0.0.1:{sim_port}");
            let driver = format!(
                "[driver]\nprotocol = \"unitree-go1-udp\"\ndry_run = false\nlocal_addr = \"127.0.0.1:{local_port}\"\nrobot_addr = \"{listen_sim}\"\nstate_crc = \"sdk\"\n"
            );
            (SimPlan::Go1 { listen: listen_sim }, driver, "go1: the Unitree Go1 high-level UDP simulator on loopback (the quadruped's own protocol)".to_string())
        }
        RobotKind::DiffDrive => {
            let link = run.join("odrive-tty");
            let driver = format!(
                "[driver]\nprotocol = \"odrive-serial\"\ndry_run = false\ndevice = \"{}\"\nbaud = 115200\nleft_axis = 0\nright_axis = 1\nchecksum = true\n",
                link.display()
            );
            (
                SimPlan::OdriveSerial { link },
                driver,
                "odrive-serial: the ODrive ASCII-protocol simulator on a pseudo-terminal (the closest option without a CAN interface; the robot file's \
                 ODrive CAN driver would need vcan)"
                    .to_string(),
            )
        }
    };
    let robot_copy = run.join("robot.toml");
    let text = loopback_text(&original, &driver, &listen, &key_file)
        .map_err(|e| ExecuteError::RobotFile { path: robot_copy.clone(), message: e.to_string() })?;
    std::fs::write(&robot_copy, &text).map_err(io(format!("writing {}", robot_copy.display())))?;
    RobotConfig::load(&robot_copy).map_err(|e| ExecuteError::RobotFile { path: robot_copy.clone(), message: e.to_string() })?;
    let truth_csv = run.join("truth.csv");
    let _ = std::fs::remove_file(&truth_csv);
    let log = |name: &str| -> Result<Stdio, ExecuteError> {
        let p = run.join(format!("{name}.log"));
        Ok(Stdio::from(std::fs::File::create(&p).map_err(io(format!("creating {}", p.display())))?))
    };
    let mut children = Children { list: Vec::new() };
    // The simulator first (the driver's link must exist when it starts).
    let mut sim_cmd = Command::new(&cfg.dtn_robot);
    sim_cmd.arg("sim");
    match &sim {
        SimPlan::Go1 { listen } => sim_cmd.args(["go1", "--listen", listen]),
        SimPlan::OdriveSerial { link } => sim_cmd.args(["odrive-serial", "--link"]).arg(link),
    };
    sim_cmd.arg("--robot").arg(&robot_copy).arg("--truth-csv").arg(&truth_csv).args(["--seed", &cfg.seed.to_string()]);
    let child = sim_cmd.stdin(Stdio::null()).stdout(log("sim-stdout")?).stderr(log("sim")?).spawn().map_err(io(format!("starting {} sim", cfg.dtn_robot.display())))?;
    children.list.push(("sim", child));
    progress(&format!("execute: simulator started ({simulator})"));
    let start_deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    if let SimPlan::OdriveSerial { link } = &sim {
        while !link.exists() {
            children.check(&run)?;
            if Instant::now() > start_deadline {
                return Err(ExecuteError::Io { what: format!("waiting for the simulator's link {}", link.display()), source: std::io::ErrorKind::TimedOut.into() });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let ipc_root = format!("dtn_demo_{}", std::process::id());
    let child = Command::new(&cfg.dtn_robot)
        .args(["--ipc-root", &ipc_root, "--ipc-prefix", &format!("{ipc_root}_"), "up", "--config"])
        .arg(&robot_copy)
        .stdin(Stdio::null())
        .stdout(log("up-stdout")?)
        .stderr(log("up")?)
        .spawn()
        .map_err(io(format!("starting {} up", cfg.dtn_robot.display())))?;
    children.list.push(("up", child));
    progress(&format!("execute: robot runtime started (dtn-robot up, gateway on {listen})"));
    let key = load_key(&key_file)?;
    let link_timeout = Duration::from_secs(5);
    let mut link = loop {
        children.check(&run)?;
        match RobotLink::connect(&listen, key.clone(), SenderId(1), Duration::from_secs(2)) {
            Ok(l) => break l,
            Err(_) if Instant::now() < start_deadline => std::thread::sleep(Duration::from_millis(200)),
            Err(_) => return Err(ExecuteError::GatewayTimeout { addr: listen, seconds: cfg.startup_timeout_s as u64, dir: run }),
        }
    };
    // The driver needs a moment to see the platform's state; a refusal for a stale pose is retried.
    let accepted_unix_s = loop {
        children.check(&run)?;
        let ack = link.send_plan(plan, link_timeout)?;
        match ack.result {
            AckResult::Accepted => break unix_now_s(),
            AckResult::Refused(reason) if Instant::now() < start_deadline => {
                progress(&format!("execute: plan refused ({reason}); retrying"));
                std::thread::sleep(Duration::from_millis(500));
            }
            AckResult::Refused(reason) => return Err(ExecuteError::Refused(format!("{reason}"))),
        }
    };
    progress(&format!("execute: plan {} accepted; following", plan.plan_id));
    let duration_s = plan_duration_s(plan);
    let run_deadline = Instant::now() + Duration::from_secs_f64((cfg.run_factor * duration_s).max(cfg.min_run_s));
    let mut statuses: Vec<Status> = Vec::new();
    let mut following_seen = false;
    let end_state = loop {
        children.check(&run)?;
        if Instant::now() > run_deadline {
            break "timeout".to_string();
        }
        let Ok(s) = link.next_status(Duration::from_secs(5)) else { continue };
        let ours = s.plan_id == Some(plan.plan_id);
        following_seen |= ours && s.state == FollowState::Following;
        let ended = matches!(s.state, FollowState::Reached | FollowState::Aborted | FollowState::Stopped | FollowState::Fault);
        statuses.push(s);
        if ours && ended && (following_seen || statuses.len() > 5) {
            break format!("{:?}", s.state).to_lowercase();
        }
    };
    let ended_unix_s = unix_now_s();
    // The simulator flushes its log once a second of its time: wait for the rows up to the end.
    let flush_deadline = Instant::now() + Duration::from_secs(10);
    let rows = loop {
        let rows = read_truth(&truth_csv).unwrap_or_default();
        if rows.last().is_some_and(|r| r.0 >= ended_unix_s) || Instant::now() > flush_deadline {
            break rows;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(link);
    drop(children);
    let (report_rows, report) = compare(plan, &rows, accepted_unix_s, ended_unix_s, &truth_csv)?;
    let csv_path = out.join("executed.csv");
    let mut csv = String::from("t,x,y,yaw\n");
    for (t, x, y, yaw) in &report_rows {
        csv.push_str(&format!("{t:.3},{x:.4},{y:.4},{yaw:.4}\n"));
    }
    std::fs::write(&csv_path, csv).map_err(|e| ExecuteError::Output(format!("{}: {e}", csv_path.display())))?;
    let planned = planned_path(plan);
    let executed: Vec<(f64, f64)> = report_rows.iter().map(|r| (r.1, r.2)).collect();
    let title = format!(
        "{}: executed on {} — {}; tracking RMS {:.3} m, final error {:.3} m",
        plan.robot.as_str(),
        simulator.split(':').next().unwrap_or("sim"),
        end_state,
        report.0,
        report.2
    );
    let png = render_plot(
        1000,
        720,
        &title,
        &[
            Series { label: "planned path", points: &planned, rgb: (255, 140, 0), line: true },
            Series { label: "executed (simulator's true pose)", points: &executed, rgb: (20, 120, 220), line: true },
        ],
        &[],
    )
    .map_err(|e| ExecuteError::Output(format!("executed_vs_plan.png: {e}")))?;
    let png_path = out.join("executed_vs_plan.png");
    crate::report::save_png(&png_path, 1000, 720, &png).map_err(|e| ExecuteError::Output(e.to_string()))?;
    let files = vec![csv_path.display().to_string(), png_path.display().to_string(), run.display().to_string()];
    Ok(ExecutionReport {
        simulator,
        end_state,
        faults: statuses.last().map_or_else(String::new, |s| s.faults.to_string()),
        duration_s: ended_unix_s - accepted_unix_s,
        tracking_rms_m: report.0,
        tracking_max_m: report.1,
        final_error_m: report.2,
        goal_tolerance_m: f64::from(plan.goal_tolerance_mm) / 1000.0,
        samples: report_rows.len(),
        status_messages: statuses.len(),
        files,
    })
}

/// The plan's start and waypoints, m.
fn planned_path(plan: &Plan) -> Vec<(f64, f64)> {
    std::iter::once((f64::from(plan.start.x_mm) / 1000.0, f64::from(plan.start.y_mm) / 1000.0))
        .chain(plan.waypoints.iter().map(|w| (f64::from(w.x_mm) / 1000.0, f64::from(w.y_mm) / 1000.0)))
        .collect()
}

/// The plan's length over its speed limit, s (a floor for the run's deadline).
fn plan_duration_s(plan: &Plan) -> f64 {
    let p = planned_path(plan);
    let length: f64 = p.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
    length / (f64::from(plan.max_speed_mm_s) / 1000.0).max(0.05)
}

type Compared = (Vec<(f64, f64, f64, f64)>, (f64, f64, f64));

/// The true pose from acceptance to the end in the plan frame, and (tracking RMS, max, final
/// error).
fn compare(plan: &Plan, rows: &[(f64, f64, f64, f64)], accepted_unix_s: f64, ended_unix_s: f64, path: &Path) -> Result<Compared, ExecuteError> {
    let bad = |m: &str| ExecuteError::Truth { path: path.to_path_buf(), message: m.to_string() };
    // T₀: the last pose at or before the acceptance (the robot stands until then).
    let t0 = rows.iter().rev().find(|r| r.0 <= accepted_unix_s).or(rows.first()).ok_or_else(|| bad("no true pose logged"))?;
    let (sx, sy, syaw) = (f64::from(plan.start.x_mm) / 1000.0, f64::from(plan.start.y_mm) / 1000.0, f64::from(plan.start.yaw_mrad) / 1000.0);
    // plan_from_truth = S ∘ T₀⁻¹.
    let rot = syaw - t0.3;
    let (s, c) = rot.sin_cos();
    let map = |x: f64, y: f64| {
        let (dx, dy) = (x - t0.1, y - t0.2);
        (sx + c * dx - s * dy, sy + s * dx + c * dy)
    };
    let out: Vec<(f64, f64, f64, f64)> = rows
        .iter()
        .filter(|r| r.0 >= t0.0 && r.0 <= ended_unix_s + 0.05)
        .map(|r| {
            let (x, y) = map(r.1, r.2);
            (r.0 - accepted_unix_s, x, y, shared_types::geometry::wrap_angle_rad(r.3 + rot))
        })
        .collect();
    let Some(last) = out.last() else { return Err(bad("no true pose after the plan was accepted")) };
    let planned = planned_path(plan);
    let d: Vec<f64> = out.iter().map(|r| polyline::distance_to((r.1, r.2), &planned)).collect();
    let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    let max = d.iter().copied().fold(0.0, f64::max);
    let goal = planned.last().copied().unwrap_or((sx, sy));
    let final_error = (last.1 - goal.0).hypot(last.2 - goal.1);
    Ok((out, (rms, max, final_error)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_file_replaces_the_driver_and_the_gateway() {
        let original = "name = \"x\"\n[driver]\nprotocol = \"odrive-can\"\ninterface = \"can0\"\n\n[network]\nlisten = \"0.0.0.0:7450\"\nkey_file = \"/etc/k\"\nmax_clients = 4\n";
        let t = loopback_text(original, "[driver]\nprotocol = \"odrive-serial\"\n", "127.0.0.1:9", Path::new("/tmp/k")).unwrap();
        assert!(!t.contains("can0") && t.contains("odrive-serial"));
        assert!(t.contains("listen = \"127.0.0.1:9\"") && t.contains("key_file = \"/tmp/k\"") && t.contains("max_clients = 4"));
        // The watchdog timeouts are raised, never lowered; a driver text without [driver] is an error.
        let t = loopback_text(&format!("{original}[safety]\ncommand_timeout_s = 0.2\nheartbeat_timeout_s = 3.0\n"), "[driver]\n", "x", Path::new("k")).unwrap();
        assert!(t.contains("command_timeout_s = 1.0") && t.contains("heartbeat_timeout_s = 3.0"), "{t}");
        assert!(loopback_text(original, "protocol = 1\n", "x", Path::new("k")).is_err());
    }
}
