//! The run of a simulated execution: the simulator and `dtn-robot up` as child processes, the
//! plan sent over TCP with [`RobotLink`] exactly as to a real robot (retried while the driver
//! has not yet seen the platform), Status watched until the plan ends, and the simulator's
//! true-pose log read back.
//!
//! In: a [`Rig`], the [`Plan`], the [`ExecuteConfig`]. Out: a [`Run`] — the [`EndState`], the
//! Status messages, the acceptance and end times (Unix s) and the true-pose rows. Both children
//! are stopped (SIGTERM, then SIGKILL) whatever happens.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use shared_types::planner_to_robot::Plan;
use shared_types::robot_to_planner::{AckResult, Status};
use shared_types::state::FollowState;
use shared_types::wire::SenderId;

use super::rig::{Rig, Simulator};
use super::{io, ExecuteConfig, ExecuteError};
use crate::link::{load_key, RobotLink};

/// How a plan's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EndState {
    /// The robot reached the goal.
    Reached,
    /// The follower gave up (off the path, blocked).
    Aborted,
    /// Stopped (a Stop or Cancel).
    Stopped,
    /// A fault stopped it.
    Fault,
    /// The run's deadline passed first.
    Timeout,
}

impl EndState {
    /// The end state a Status reports, if the plan has ended.
    pub fn from_follow(state: FollowState) -> Option<Self> {
        match state {
            FollowState::Reached => Some(Self::Reached),
            FollowState::Aborted => Some(Self::Aborted),
            FollowState::Stopped => Some(Self::Stopped),
            FollowState::Fault => Some(Self::Fault),
            _ => None,
        }
    }

    /// Its name in report.json and on the terminal.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Reached => "reached",
            Self::Aborted => "aborted",
            Self::Stopped => "stopped",
            Self::Fault => "fault",
            Self::Timeout => "timeout",
        }
    }
}

impl PartialEq<&str> for EndState {
    fn eq(&self, name: &&str) -> bool {
        self.as_str() == *name
    }
}

impl std::fmt::Display for EndState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One true-pose row of the simulator: Unix time (s), x, y (m), yaw (rad), in its world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruePose {
    /// Unix time, s.
    pub unix_s: f64,
    /// m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// rad.
    pub yaw_rad: f64,
}

/// What the run saw.
#[derive(Debug, Clone)]
pub struct Run {
    /// How it ended.
    pub end_state: EndState,
    /// Every Status received.
    pub statuses: Vec<Status>,
    /// When the plan was accepted, Unix s.
    pub accepted_unix_s: f64,
    /// When the run ended, Unix s.
    pub ended_unix_s: f64,
    /// The simulator's true pose.
    pub truth: Vec<TruePose>,
}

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

/// The true-pose log's rows.
fn read_truth(path: &Path) -> Result<Vec<TruePose>, ExecuteError> {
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
        if let (Some(&x_m), Some(&y_m), Some(&yaw_rad), Some(&unix_s)) = (v.get(ix), v.get(iy), v.get(iyaw), v.get(iu)) {
            out.push(TruePose { unix_s, x_m, y_m, yaw_rad });
        }
    }
    Ok(out)
}

fn unix_now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// Starts the simulator and the runtime of `rig`.
fn start(rig: &Rig, cfg: &ExecuteConfig, start_deadline: Instant, progress: &mut dyn FnMut(&str)) -> Result<Children, ExecuteError> {
    let log = |name: &str| -> Result<Stdio, ExecuteError> {
        let p = rig.dir.join(format!("{name}.log"));
        Ok(Stdio::from(std::fs::File::create(&p).map_err(io(format!("creating {}", p.display())))?))
    };
    let mut children = Children { list: Vec::new() };
    // The simulator first (the driver's link must exist when it starts).
    let mut sim_cmd = Command::new(&cfg.dtn_robot);
    sim_cmd.arg("sim");
    match &rig.simulator {
        Simulator::Go1 { listen } => sim_cmd.args(["go1", "--listen", &listen.to_string()]),
        Simulator::Go2 { domain_id } => sim_cmd.args(["go2", "--interface", "lo", "--domain-id", &domain_id.to_string()]),
        Simulator::OdriveSerial { link } => sim_cmd.args(["odrive-serial", "--link"]).arg(link),
    };
    sim_cmd.arg("--robot").arg(&rig.robot_file).arg("--truth-csv").arg(&rig.truth_csv).args(["--seed", &cfg.seed.to_string()]);
    let child = sim_cmd.stdin(Stdio::null()).stdout(log("sim-stdout")?).stderr(log("sim")?).spawn().map_err(io(format!("starting {} sim", cfg.dtn_robot.display())))?;
    children.list.push(("sim", child));
    progress(&format!("execute: simulator started ({})", rig.simulator.describe()));
    if let Simulator::OdriveSerial { link } = &rig.simulator {
        while !link.exists() {
            children.check(&rig.dir)?;
            if Instant::now() > start_deadline {
                return Err(ExecuteError::Io { what: format!("waiting for the simulator's link {}", link.display()), source: std::io::ErrorKind::TimedOut.into() });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let ipc_root = format!("dtn_demo_{}", std::process::id());
    let child = Command::new(&cfg.dtn_robot)
        .args(["--ipc-root", &ipc_root, "--ipc-prefix", &format!("{ipc_root}_"), "up", "--config"])
        .arg(&rig.robot_file)
        .stdin(Stdio::null())
        .stdout(log("up-stdout")?)
        .stderr(log("up")?)
        .spawn()
        .map_err(io(format!("starting {} up", cfg.dtn_robot.display())))?;
    children.list.push(("up", child));
    progress(&format!("execute: robot runtime started (dtn-robot up, gateway on {})", rig.listen));
    Ok(children)
}

/// Connects to the gateway and sends the plan until it is accepted (the driver needs a moment
/// to see the platform's state; a refusal for a stale pose is retried); the link and the
/// acceptance time, Unix s.
fn deliver(rig: &Rig, plan: &Plan, cfg: &ExecuteConfig, children: &mut Children, start_deadline: Instant, progress: &mut dyn FnMut(&str)) -> Result<(RobotLink, f64), ExecuteError> {
    let key = load_key(&rig.key_file)?;
    let link_timeout = Duration::from_secs(5);
    let mut link = loop {
        children.check(&rig.dir)?;
        match RobotLink::connect(&rig.listen, key.clone(), SenderId(1), Duration::from_secs(2)) {
            Ok(l) => break l,
            Err(_) if Instant::now() < start_deadline => std::thread::sleep(Duration::from_millis(200)),
            Err(_) => return Err(ExecuteError::GatewayTimeout { addr: rig.listen.clone(), seconds: cfg.startup_timeout_s as u64, dir: rig.dir.clone() }),
        }
    };
    loop {
        children.check(&rig.dir)?;
        let ack = link.send_plan(plan, link_timeout)?;
        match ack.result {
            AckResult::Accepted => return Ok((link, unix_now_s())),
            AckResult::Refused(reason) if Instant::now() < start_deadline => {
                progress(&format!("execute: plan refused ({reason}); retrying"));
                std::thread::sleep(Duration::from_millis(500));
            }
            AckResult::Refused(reason) => return Err(ExecuteError::Refused(format!("{reason}"))),
        }
    }
}

/// Watches Status until the plan ends or `deadline` passes.
fn watch(link: &mut RobotLink, plan: &Plan, children: &mut Children, logs: &Path, deadline: Instant) -> Result<(EndState, Vec<Status>), ExecuteError> {
    let mut statuses: Vec<Status> = Vec::new();
    let mut following_seen = false;
    loop {
        children.check(logs)?;
        if Instant::now() > deadline {
            return Ok((EndState::Timeout, statuses));
        }
        let Ok(s) = link.next_status(Duration::from_secs(5)) else { continue };
        let ours = s.plan_id == Some(plan.plan_id);
        following_seen |= ours && s.state == FollowState::Following;
        let ended = EndState::from_follow(s.state);
        statuses.push(s);
        if let Some(end) = ended
            && ours
            && (following_seen || statuses.len() > 5)
        {
            return Ok((end, statuses));
        }
    }
}

/// A simulated robot kept running for a caller that sends it plans itself (`serve`'s tests, a
/// person trying `serve --robot`): the simulator and `dtn-robot up` of a [`Rig`], up until this
/// is dropped (both children stopped then, as after a [`run`]).
pub struct Hosted {
    children: Children,
    logs: std::path::PathBuf,
}

impl Hosted {
    /// Starts the rig's children and waits (up to `cfg.startup_timeout_s`) until the gateway
    /// accepts an authenticated connection and reports a driver that sees the platform (ready, or
    /// holding zero velocity as an idle driver does).
    pub fn start(rig: &Rig, cfg: &ExecuteConfig, progress: &mut dyn FnMut(&str)) -> Result<Self, ExecuteError> {
        let start_deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
        let mut children = start(rig, cfg, start_deadline, progress)?;
        let key = load_key(&rig.key_file)?;
        loop {
            children.check(&rig.dir)?;
            if let Ok(mut link) = RobotLink::connect(&rig.listen, key.clone(), SenderId(9), Duration::from_secs(2))
                && let Ok(s) = link.next_status(Duration::from_secs(2))
                && matches!(s.driver, shared_types::state::DriverState::Ready | shared_types::state::DriverState::Stopped)
            {
                return Ok(Self { children, logs: rig.dir.clone() });
            }
            if Instant::now() > start_deadline {
                return Err(ExecuteError::GatewayTimeout { addr: rig.listen.clone(), seconds: cfg.startup_timeout_s as u64, dir: rig.dir.clone() });
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Whether both children are still running (an error naming the one that exited).
    pub fn check(&mut self) -> Result<(), ExecuteError> {
        self.children.check(&self.logs)
    }
}

/// Runs `plan` on the rig (see the module doc).
pub fn run(rig: &Rig, plan: &Plan, cfg: &ExecuteConfig, progress: &mut dyn FnMut(&str)) -> Result<Run, ExecuteError> {
    let start_deadline = Instant::now() + Duration::from_secs_f64(cfg.startup_timeout_s);
    let mut children = start(rig, cfg, start_deadline, progress)?;
    let (mut link, accepted_unix_s) = deliver(rig, plan, cfg, &mut children, start_deadline, progress)?;
    progress(&format!("execute: plan {} accepted; following", plan.plan_id));
    let run_deadline = Instant::now() + Duration::from_secs_f64((cfg.run_factor * super::score::plan_duration_s(plan)).max(cfg.min_run_s));
    let (end_state, statuses) = watch(&mut link, plan, &mut children, &rig.dir, run_deadline)?;
    let ended_unix_s = unix_now_s();
    // The simulator flushes its log once a second of its time: wait for the rows up to the end.
    let flush_deadline = Instant::now() + Duration::from_secs(10);
    let truth = loop {
        let rows = read_truth(&rig.truth_csv).unwrap_or_default();
        if rows.last().is_some_and(|r| r.unix_s >= ended_unix_s) || Instant::now() > flush_deadline {
            break rows;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(link);
    drop(children);
    Ok(Run { end_state, statuses, accepted_unix_s, ended_unix_s, truth })
}
