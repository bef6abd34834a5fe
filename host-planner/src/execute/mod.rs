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
//! the `dtn-robot` binary. [`execute_plan`] is three steps:
//!
//! 1. [`rig`]: the run's folder, key, ports and the loopback copy of the robot file (a typed
//!    driver through hw-config's `edit`); [`ExecutionReport::simulator`] says which simulator;
//! 2. [`run`]: `dtn-robot sim … --truth-csv` (the simulator's true pose, the stand-in for
//!    motion capture) and `dtn-robot up`, the plan sent, Status watched until the plan ends
//!    ([`run::EndState`]) or a deadline passes; both children stopped whatever happens;
//! 3. [`score`]: the true pose in the plan frame against the planned path ([`score::Score`]).

pub mod rig;
pub mod run;
pub mod score;

use std::path::{Path, PathBuf};

use hw_config::RobotConfig;
use shared_types::planner_to_robot::Plan;

use crate::link::LinkError;
use crate::report::plot::{render_plot, Series};
pub use run::EndState;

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

pub(crate) fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> ExecuteError {
    let what = what.into();
    move |source| ExecuteError::Io { what, source }
}

/// What the execution did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExecutionReport {
    /// The simulator that ran, and why that one.
    pub simulator: String,
    /// The plan's end state (`reached`, `aborted`, `stopped`, `fault`, or `timeout`).
    pub end_state: EndState,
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
    /// Which simulator a quadruped runs on (a robot file with the Go2 driver always runs Go2).
    pub quadruped: QuadrupedSim,
    /// The robot's true start pose in the plan frame `(x m, y m, yaw rad)`, when known
    /// (`execute --start`): the executed path is placed from it instead of from the plan's start
    /// ([`score`]).
    pub true_start: Option<(f64, f64, f64)>,
}

/// The simulated quadruped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QuadrupedSim {
    /// Unitree Go1 high-level UDP (`dtn-robot sim go1`).
    #[default]
    Go1,
    /// Unitree Go2 sport service over DDS on loopback (`dtn-robot sim go2`).
    Go2,
}

impl ExecuteConfig {
    /// Defaults for `dtn_robot`: generous timeouts (a loaded machine must not make it fail).
    pub fn new(dtn_robot: PathBuf) -> Self {
        Self { dtn_robot, startup_timeout_s: 60.0, min_run_s: 60.0, run_factor: 4.0, seed: 1, quadruped: QuadrupedSim::Go1, true_start: None }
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

impl ExecutionReport {
    /// Whether the robot reached the goal.
    pub fn reached(&self) -> bool {
        self.end_state == EndState::Reached
    }
}

/// A simulated robot that stays up for plans sent to it over the link ([`run::Hosted`]): the
/// simulator of `robot_file`'s kind and `dtn-robot up` with a loopback gateway and a fresh key
/// in `out` (see [`rig`]). Its address and key file are [`rig::Rig::listen`] and
/// [`rig::Rig::key_file`]; the children stop when it is dropped.
pub struct SimulatedRobot {
    /// The rig: gateway address, key file, logs.
    pub rig: rig::Rig,
    /// The running children.
    pub hosted: run::Hosted,
}

impl SimulatedRobot {
    /// Starts it and waits until its gateway answers with the driver ready.
    pub fn start(robot_file: &Path, robot: &RobotConfig, out: &Path, cfg: &ExecuteConfig, progress: &mut dyn FnMut(&str)) -> Result<Self, ExecuteError> {
        let rig = rig::Rig::build(robot_file, robot, out, cfg.quadruped)?;
        let hosted = run::Hosted::start(&rig, cfg, progress)?;
        Ok(Self { rig, hosted })
    }
}

/// Runs `plan` on a simulated robot (see the module doc); writes into `out`.
pub fn execute_plan(plan: &Plan, robot_file: &Path, robot: &RobotConfig, out: &Path, cfg: &ExecuteConfig, progress: &mut dyn FnMut(&str)) -> Result<ExecutionReport, ExecuteError> {
    let rig = rig::Rig::build(robot_file, robot, out, cfg.quadruped)?;
    let ran = run::run(&rig, plan, cfg, progress)?;
    let scored = score::score(plan, &ran, &rig.truth_csv, cfg.true_start)?;
    let simulator = rig.simulator.describe().to_string();
    let files = write_outputs(plan, &ran, &scored, &simulator, out)?;
    let files = files.into_iter().chain(std::iter::once(rig.dir.display().to_string())).collect();
    Ok(ExecutionReport {
        simulator,
        end_state: ran.end_state,
        faults: ran.statuses.last().map_or_else(String::new, |s| s.faults.to_string()),
        duration_s: ran.ended_unix_s - ran.accepted_unix_s,
        tracking_rms_m: scored.tracking_rms_m,
        tracking_max_m: scored.tracking_max_m,
        final_error_m: scored.final_error_m,
        goal_tolerance_m: f64::from(plan.goal_tolerance_mm) / 1000.0,
        samples: scored.executed.len(),
        status_messages: ran.statuses.len(),
        files,
    })
}

/// `executed.csv` and `executed_vs_plan.png`; their paths.
fn write_outputs(plan: &Plan, ran: &run::Run, scored: &score::Score, simulator: &str, out: &Path) -> Result<Vec<String>, ExecuteError> {
    let csv_path = out.join("executed.csv");
    let mut csv = String::from("t,x,y,yaw\n");
    for p in &scored.executed {
        csv.push_str(&format!("{:.3},{:.4},{:.4},{:.4}\n", p.t_s, p.x_m, p.y_m, p.yaw_rad));
    }
    std::fs::write(&csv_path, csv).map_err(|e| ExecuteError::Output(format!("{}: {e}", csv_path.display())))?;
    let planned = score::planned_path(plan);
    let executed: Vec<(f64, f64)> = scored.executed.iter().map(|p| (p.x_m, p.y_m)).collect();
    let title = format!(
        "{}: executed on {} — {}; tracking RMS {:.3} m, final error {:.3} m",
        plan.robot.as_str(),
        simulator.split(':').next().unwrap_or("sim"),
        ran.end_state,
        scored.tracking_rms_m,
        scored.final_error_m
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
    Ok(vec![csv_path.display().to_string(), png_path.display().to_string()])
}
