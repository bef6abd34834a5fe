//! The supervisor (`dtn-robot up`): starts driver, follower and gateway as separate processes
//! (re-executions of this binary) — and, with `--record DIR`, the recorder before them —
//! restarts one that dies, and shuts down in a safe order.
//!
//! * In: the robot file, the IPC settings, SIGINT / SIGTERM (as a flag), systemd's
//!   `NOTIFY_SOCKET` / `WATCHDOG_USEC`.
//! * Out: three child processes in their own process groups (so a terminal's Ctrl-C reaches
//!   only the supervisor, which then orders the shutdown), `READY=1`, `WATCHDOG=1` and `STATUS=`
//!   notifications, logs, and a [`Summary`] of starts, restarts and exits.
//!
//! Restart policy: a child that exits is restarted after a [`Backoff`] delay (250 ms doubling
//! to 8 s, reset once a child has run for 30 s); every restart is counted and logged. A child
//! that exits with [`EXIT_CONFIG`](crate::cli::EXIT_CONFIG) is not restarted: its robot file is
//! wrong, so the supervisor shuts everything down and exits with the same code.
//!
//! Shutdown: (1) a `Stop` on `dtn/control` so the follower commands zero velocity and the driver
//! brings the platform to rest (waiting until the driver reports it stopped, at most the
//! deceleration time plus a second); (2) SIGTERM to gateway and follower; (3) SIGTERM to the
//! driver, which stops / stands the platform and exits; (4) SIGTERM to the recorder, which has
//! seen the stop and finishes its file; SIGKILL for any child that outlives its grace period.

mod notify;

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hw_config::RobotConfig;
use shared_types::ipc::{Control, ControlRequest, DriverStatus, Odometry};
use shared_types::state::DriverState;

use crate::clock::monotonic_now_ns;
use crate::ipc::{IpcContext, IpcSettings, Topic};

pub use notify::{SdNotify, watchdog_interval};

/// Environment variable telling a child its supervisor's pid (see [`follow_supervisor`]).
pub const ENV_SUPERVISOR_PID: &str = "DTN_SUPERVISOR_PID";

/// In a supervised child: ask the kernel for SIGTERM when the supervisor dies (even by
/// SIGKILL), so no orphan keeps driving the platform; returns false if the supervisor is
/// already gone (the caller should exit). Unsupervised processes are left alone.
pub fn follow_supervisor() -> bool {
    let Some(pid) = std::env::var(ENV_SUPERVISOR_PID).ok().and_then(|v| v.parse::<i32>().ok()) else {
        return true;
    };
    if let Err(e) = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM)) {
        tracing::warn!(error = %e, "cannot ask for SIGTERM on the supervisor's death");
    }
    // The supervisor may have died before the request took effect.
    rustix::process::getppid().map(|p| p.as_raw_nonzero().get()) == Some(pid)
}

/// The supervised processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The platform driver.
    Driver,
    /// The path follower.
    Follower,
    /// The network gateway.
    Gateway,
    /// The recorder (`up --record`).
    Recorder,
}

impl Role {
    /// Start order.
    pub const START_ORDER: [Role; 3] = [Role::Driver, Role::Follower, Role::Gateway];

    /// The subcommand name.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Driver => "driver",
            Role::Follower => "follower",
            Role::Gateway => "gateway",
            Role::Recorder => "record",
        }
    }
}

/// Restart delays: `initial` doubling to `max`; a child that ran at least `reset_after`
/// starts again from `initial`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// First delay.
    pub initial: Duration,
    /// Largest delay.
    pub max: Duration,
    /// Uptime after which the delay resets.
    pub reset_after: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self { initial: Duration::from_millis(250), max: Duration::from_secs(8), reset_after: Duration::from_secs(30) }
    }
}

impl Backoff {
    /// The delay before the next start, given the previous delay (`None` for the first
    /// restart) and how long the child ran.
    pub fn next(&self, previous: Option<Duration>, uptime: Duration) -> Duration {
        match previous {
            Some(p) if uptime < self.reset_after => (p * 2).min(self.max).max(self.initial),
            _ => self.initial,
        }
    }
}

/// What `up` needs.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    /// The binary to re-execute (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    /// The robot file.
    pub config: PathBuf,
    /// IPC settings passed to the children.
    pub ipc: IpcSettings,
    /// Extra arguments per role (e.g. `--start-check off` for the gateway).
    pub gateway_args: Vec<OsString>,
    /// Global arguments placed before the subcommand (e.g. `--log-format json`).
    pub global_args: Vec<OsString>,
    /// Restart policy.
    pub backoff: Backoff,
    /// Run the recorder too.
    pub record: Option<RecordArgs>,
}

/// The recorder's settings under `up --record`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordArgs {
    /// The folder of the files.
    pub dir: PathBuf,
    /// Rotate at about this many MB.
    pub max_mb: f64,
}

/// Per-process record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProcessRecord {
    /// Which process.
    pub role: Role,
    /// Times started.
    pub starts: u32,
    /// Times restarted after an exit.
    pub restarts: u32,
    /// Last exit, as text.
    pub last_exit: Option<String>,
}

/// The outcome of a supervisor run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Summary {
    /// One record per process.
    pub processes: Vec<ProcessRecord>,
    /// Set when a child failed with a configuration error.
    pub config_failure: Option<Role>,
}

impl Summary {
    /// A one-screen table.
    pub fn render(&self) -> String {
        let mut s = String::from("process   starts  restarts  last exit\n");
        for p in &self.processes {
            s.push_str(&format!(
                "{:<9} {:>6}  {:>8}  {}\n",
                p.role.as_str(),
                p.starts,
                p.restarts,
                p.last_exit.as_deref().unwrap_or("-")
            ));
        }
        if let Some(r) = self.config_failure {
            s.push_str(&format!(
                "the {} process refused the robot file (exit {}); its own summary above names the field\n",
                r.as_str(),
                crate::cli::EXIT_CONFIG
            ));
        }
        s
    }
}

struct Slot {
    role: Role,
    child: Option<Child>,
    started_at: Instant,
    next_start: Option<Instant>,
    last_delay: Option<Duration>,
    record: ProcessRecord,
}

/// Why the supervisor could not run.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// The robot file is invalid.
    #[error(transparent)]
    Config(#[from] hw_config::ConfigError),
    /// A child could not be spawned.
    #[error("cannot start the {role} process ({exe}): {source}")]
    Spawn {
        /// Which.
        role: &'static str,
        /// The binary.
        exe: String,
        /// The error.
        source: std::io::Error,
    },
    /// IPC failed.
    #[error(transparent)]
    Ipc(#[from] crate::ipc::IpcError),
    /// `--record DIR` cannot be created.
    #[error("--record {dir}: cannot create the recording folder: {source}", dir = dir.display())]
    RecordDir {
        /// The folder.
        dir: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "unknown".into(),
    }
}

fn spawn(opts: &SupervisorOptions, role: Role) -> Result<Child, SupervisorError> {
    let mut cmd = Command::new(&opts.exe);
    cmd.args(&opts.global_args)
        .arg("--ipc-root")
        .arg(&opts.ipc.root)
        .arg("--ipc-prefix")
        .arg(&opts.ipc.prefix)
        .arg(role.as_str())
        .arg("--config")
        .arg(&opts.config);
    if role == Role::Gateway {
        cmd.args(&opts.gateway_args);
    }
    if role == Role::Recorder
        && let Some(r) = &opts.record
    {
        cmd.arg("--dir").arg(&r.dir).arg("--max-mb").arg(r.max_mb.to_string());
    }
    // Own process group: a terminal's SIGINT reaches the supervisor only, which orders the
    // shutdown. Children must not inherit systemd's notify socket (only we talk to it).
    cmd.process_group(0)
        .stdin(Stdio::null())
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .env(ENV_SUPERVISOR_PID, std::process::id().to_string());
    cmd.spawn().map_err(|source| SupervisorError::Spawn {
        role: role.as_str(),
        exe: opts.exe.display().to_string(),
        source,
    })
}

fn terminate(child: &mut Child, grace: Duration, role: Role) -> Option<ExitStatus> {
    let pid = rustix::process::Pid::from_child(child);
    if let Err(e) = rustix::process::kill_process(pid, rustix::process::Signal::TERM) {
        tracing::debug!(role = role.as_str(), error = %e, "supervisor: SIGTERM failed (already gone?)");
    }
    let deadline = Instant::now() + grace;
    loop {
        match child.try_wait() {
            Ok(Some(st)) => return Some(st),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            _ => break,
        }
    }
    tracing::warn!(role = role.as_str(), "supervisor: no exit within the grace period, sending SIGKILL");
    let _ = child.kill();
    child.wait().ok()
}

/// Runs the supervisor until `stop` is set (or a child fails with a configuration error).
pub fn run(opts: &SupervisorOptions, stop: &AtomicBool) -> Result<Summary, SupervisorError> {
    let cfg = RobotConfig::load(&opts.config)?;
    let ctx = IpcContext::open("supervisor", &opts.ipc)?;
    let mut control = ctx.publisher::<Control>(Topic::Control)?;
    let driver_status = ctx.subscriber::<DriverStatus>(Topic::DriverStatus)?;
    let odom = ctx.subscriber::<Odometry>(Topic::Odom)?;
    let sd = SdNotify::from_env();
    let watchdog = watchdog_interval();

    if let Some(r) = &opts.record {
        std::fs::create_dir_all(&r.dir).map_err(|source| SupervisorError::RecordDir { dir: r.dir.clone(), source })?;
    }
    let mut slots: Vec<Slot> = Vec::new();
    // The recorder first, so that it sees everything from the driver's first sample on.
    let roles = opts.record.as_ref().map(|_| Role::Recorder).into_iter().chain(Role::START_ORDER);
    for role in roles {
        let child = spawn(opts, role)?;
        tracing::info!(role = role.as_str(), pid = child.id(), "supervisor: started");
        slots.push(Slot {
            role,
            child: Some(child),
            started_at: Instant::now(),
            next_start: None,
            last_delay: None,
            record: ProcessRecord { role, starts: 1, restarts: 0, last_exit: None },
        });
    }
    sd.notify(if opts.record.is_some() { "READY=1\nSTATUS=gateway, follower, driver and recorder started" } else { "READY=1\nSTATUS=gateway, follower and driver started" });
    let mut last_watchdog = Instant::now();
    let mut config_failure = None;

    while !stop.load(Ordering::Relaxed) && config_failure.is_none() {
        for slot in &mut slots {
            if let Some(child) = slot.child.as_mut()
                && let Ok(Some(status)) = child.try_wait()
            {
                let uptime = slot.started_at.elapsed();
                let text = describe(status);
                slot.record.last_exit = Some(text.clone());
                slot.child = None;
                if status.code() == Some(crate::cli::EXIT_CONFIG) {
                    tracing::error!(role = slot.role.as_str(), "supervisor: configuration error, not restarting");
                    config_failure = Some(slot.role);
                    continue;
                }
                let delay = opts.backoff.next(slot.last_delay, uptime);
                slot.last_delay = Some(delay);
                slot.next_start = Some(Instant::now() + delay);
                tracing::error!(
                    role = slot.role.as_str(),
                    exit = %text,
                    uptime_s = uptime.as_secs_f64(),
                    restart_in_ms = delay.as_millis() as u64,
                    restarts = slot.record.restarts,
                    "supervisor: process died"
                );
            }
            if slot.child.is_none() && slot.next_start.is_some_and(|t| Instant::now() >= t) && config_failure.is_none() {
                match spawn(opts, slot.role) {
                    Ok(child) => {
                        slot.record.starts += 1;
                        slot.record.restarts += 1;
                        tracing::warn!(
                            role = slot.role.as_str(),
                            pid = child.id(),
                            restarts = slot.record.restarts,
                            "supervisor: restarted"
                        );
                        slot.child = Some(child);
                        slot.started_at = Instant::now();
                        slot.next_start = None;
                    }
                    Err(e) => {
                        tracing::error!(role = slot.role.as_str(), error = %e, "supervisor: restart failed");
                        let delay = opts.backoff.next(slot.last_delay, Duration::ZERO);
                        slot.last_delay = Some(delay);
                        slot.next_start = Some(Instant::now() + delay);
                    }
                }
            }
        }
        // Keep our own view of the driver fresh (for the shutdown order).
        let _ = odom.take_latest();
        let _ = driver_status.take_latest();
        if let Some(iv) = watchdog
            && last_watchdog.elapsed() >= iv
        {
            let restarts: u32 = slots.iter().map(|s| s.record.restarts).sum();
            sd.notify(&format!("WATCHDOG=1\nSTATUS=running, {restarts} restarts"));
            last_watchdog = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    sd.notify("STOPPING=1\nSTATUS=stopping the platform");
    tracing::info!("supervisor: stopping the platform");
    // (1) Stop the platform.
    let stop_req = Control { request: ControlRequest::Stop as u8, ..Control::default() };
    if let Err(e) = control.publish(stop_req, monotonic_now_ns()) {
        tracing::warn!(error = ?e, "supervisor: the shutdown Stop could not be published; the driver's command watchdog stops the platform");
    }
    let max_v = cfg.limits.max_linear_m_s.max(cfg.limits.max_angular_rad_s * 0.5);
    let decel_s = max_v / cfg.limits.max_decel_m_s2.max(0.1);
    let deadline = Instant::now() + Duration::from_secs_f64(decel_s + 1.0);
    let driver_alive = slots.iter().any(|s| s.role == Role::Driver && s.child.is_some());
    let mut confirmed = false;
    while driver_alive && Instant::now() < deadline {
        let at_rest = odom
            .take_latest()
            .ok()
            .flatten()
            .map(|o| o.vx_m_s.abs() < 0.01 && o.vy_m_s.abs() < 0.01 && o.yaw_rate_rad_s.abs() < 0.02);
        let stopped = driver_status
            .take_latest()
            .ok()
            .flatten()
            .map(|d| matches!(d.state(), DriverState::Stopped | DriverState::Off | DriverState::Fault));
        if at_rest == Some(true) || stopped == Some(true) {
            confirmed = true;
            break;
        }
        let _ = control.publish(stop_req, monotonic_now_ns()); // a failure was logged above
        std::thread::sleep(Duration::from_millis(20));
    }
    if driver_alive && !confirmed {
        tracing::warn!(
            wait_s = decel_s + 1.0,
            "supervisor: the platform was not confirmed at rest before the driver is stopped"
        );
    }
    // (2) Gateway and follower, then (3) the driver, then (4) the recorder.
    for roles in [[Role::Gateway, Role::Follower].as_slice(), [Role::Driver].as_slice(), [Role::Recorder].as_slice()] {
        for slot in slots.iter_mut().filter(|s| roles.contains(&s.role)) {
            if let Some(mut child) = slot.child.take() {
                let grace = if slot.role == Role::Driver { Duration::from_secs(5) } else { Duration::from_secs(3) };
                if let Some(st) = terminate(&mut child, grace, slot.role) {
                    slot.record.last_exit = Some(describe(st));
                }
                tracing::info!(role = slot.role.as_str(), "supervisor: stopped");
            }
        }
    }
    drop(ctx);
    Ok(Summary { processes: slots.into_iter().map(|s| s.record).collect(), config_failure })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_caps_and_resets() {
        let b = Backoff::default();
        let short = Duration::from_secs(1);
        let d1 = b.next(None, short);
        let d2 = b.next(Some(d1), short);
        let d3 = b.next(Some(d2), short);
        assert_eq!((d1, d2, d3), (Duration::from_millis(250), Duration::from_millis(500), Duration::from_secs(1)));
        let mut d = d3;
        for _ in 0..10 {
            d = b.next(Some(d), short);
        }
        assert_eq!(d, Duration::from_secs(8));
        assert_eq!(b.next(Some(d), Duration::from_secs(31)), Duration::from_millis(250));
    }
}
