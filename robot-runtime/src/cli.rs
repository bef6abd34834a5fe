//! The `dtn-robot` command line: what each subcommand takes, and the one-screen failure
//! summary every subcommand prints when it cannot run.

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

use crate::gateway::StartCheck;
use crate::realtime::{RealtimeMode, RealtimeOptions};

/// The DreamToNav robot runtime.
#[derive(Debug, Parser)]
#[command(name = "dtn-robot", version, about, propagate_version = true)]
pub struct Cli {
    /// IPC service-name root (all processes of one robot must agree) [env DTN_IPC_ROOT;
    /// default dtn].
    #[arg(long, global = true)]
    pub ipc_root: Option<String>,
    /// iceoryx2 file prefix (files under /dev/shm and /tmp/iceoryx2) [env DTN_IPC_PREFIX;
    /// default iox2_].
    #[arg(long, global = true)]
    pub ipc_prefix: Option<String>,
    /// Real-time scheduling of the follower and driver loops: `try` asks for SCHED_FIFO and
    /// locked memory and warns when not permitted, `require` refuses to start without them
    /// (`up` passes it on; the gateway and the supervisor always stay SCHED_OTHER).
    #[arg(long, global = true, value_enum, default_value_t = RealtimeMode::Off)]
    pub realtime: RealtimeMode,
    /// SCHED_FIFO priority of the follower's loop, 1..=98 (the driver runs at one above).
    #[arg(long, global = true, default_value_t = crate::realtime::DEFAULT_PRIORITY,
          value_parser = clap::value_parser!(u8).range(1..=98))]
    pub rt_priority: u8,
    /// Busy-wait this many microseconds before each follower deadline (0..=2000; costs
    /// spin / period of one core, hides the wake-up latency of an idle CPU).
    #[arg(long, global = true, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=2000))]
    pub spin_us: u32,
    /// The driver polls `dtn/cmd` from this many microseconds before to as many after the next
    /// command is due (0..=2000; at most 2 × this per follower period of one core). Meant for
    /// use with `--realtime`: a SCHED_OTHER spinner is what a busy machine's scheduler punishes.
    #[arg(long, global = true, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=2000))]
    pub cmd_spin_us: u32,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The start check option on the command line (overrides `safety.start_check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StartCheckArg {
    /// As the robot file says (`safety.start_check`).
    Config,
    /// Compare the plan's start with the external pose (refuse while it is stale).
    ExternalPose,
    /// Compare the plan's start with the odometry pose.
    Odometry,
    /// Do not compare (the follower still aligns the plan).
    Off,
}

impl StartCheckArg {
    /// The override, if any.
    pub fn override_value(self) -> Option<StartCheck> {
        match self {
            Self::Config => None,
            Self::ExternalPose => Some(StartCheck::ExternalPose),
            Self::Odometry => Some(StartCheck::Odometry),
            Self::Off => Some(StartCheck::Off),
        }
    }

    /// The value as written on the command line.
    pub fn as_arg(self) -> &'static str {
        match self {
            Self::Config => "config",
            Self::ExternalPose => "external-pose",
            Self::Odometry => "odometry",
            Self::Off => "off",
        }
    }
}

impl Cli {
    /// The real-time options of the follower and driver.
    pub fn realtime_options(&self) -> RealtimeOptions {
        RealtimeOptions {
            mode: self.realtime,
            priority: self.rt_priority,
            spin: std::time::Duration::from_micros(u64::from(self.spin_us)),
            command_spin: std::time::Duration::from_micros(u64::from(self.cmd_spin_us)),
        }
    }

    /// The real-time flags as the supervisor passes them on to its children.
    pub fn realtime_args(&self) -> Vec<std::ffi::OsString> {
        vec![
            "--realtime".into(),
            self.realtime.as_arg().into(),
            "--rt-priority".into(),
            self.rt_priority.to_string().into(),
            "--spin-us".into(),
            self.spin_us.to_string().into(),
            "--cmd-spin-us".into(),
            self.cmd_spin_us.to_string().into(),
        ]
    }

    /// The IPC settings: flags, else the environment, else the defaults.
    pub fn ipc_settings(&self) -> crate::ipc::IpcSettings {
        let env = crate::ipc::IpcSettings::from_env();
        crate::ipc::IpcSettings {
            root: self.ipc_root.clone().unwrap_or(env.root),
            prefix: self.ipc_prefix.clone().unwrap_or(env.prefix),
        }
    }
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Supervise gateway, follower and driver as separate processes (what systemd runs).
    Up {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
        /// Gateway start check (passed on to the gateway).
        #[arg(long, value_enum, default_value_t = StartCheckArg::Config)]
        start_check: StartCheckArg,
        /// Accept a key file that its group or others can read or write (warns; passed on to
        /// the gateway). Without it such a key file is refused.
        #[arg(long)]
        allow_insecure_key: bool,
        /// Also run the recorder as a process (`dtn-robot record --dir DIR`): MCAP files in DIR
        /// named by their start time (UTC), rotated by size.
        #[arg(long, value_name = "DIR")]
        record: Option<PathBuf>,
        /// With --record: start a new file once one holds about this many MB.
        #[arg(long, value_name = "MB", default_value_t = 256.0, requires = "record", value_parser = positive_f64)]
        record_max_mb: f64,
    },
    /// Record the IPC services (plan, commands, odometry, external pose, driver and follower
    /// status) to MCAP as ROS 2 messages, until SIGINT / SIGTERM or --duration.
    Record {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
        /// The file to write.
        #[arg(long, value_name = "FILE.mcap", required_unless_present = "dir", conflicts_with = "dir")]
        out: Option<PathBuf>,
        /// Write files into this folder instead, named by their start time (UTC).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
        /// With --dir: start a new file once one holds about this many MB.
        #[arg(long, value_name = "MB", requires = "dir", conflicts_with = "out", value_parser = positive_f64, allow_negative_numbers = true)]
        max_mb: Option<f64>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S", value_parser = positive_f64, allow_negative_numbers = true)]
        duration: Option<f64>,
    },
    /// Publish the IPC services as ROS 2 topics over DDS (RustDDS; no ROS installation):
    /// /dreamtonav/plan, /odom, /cmd_vel, /dreamtonav/driver_status, /dreamtonav/follower_status,
    /// and /tf with --tf.
    #[cfg(feature = "ros2-bridge")]
    Ros2Bridge {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
        /// DDS domain [env ROS_DOMAIN_ID; default 0].
        #[arg(long, value_parser = clap::value_parser!(u16).range(0..=232))]
        domain_id: Option<u16>,
        /// Use only this network interface (e.g. lo, eth0); default: RustDDS's choice.
        #[arg(long)]
        interface: Option<String>,
        /// Also publish odom -> base_link on /tf.
        #[arg(long)]
        tf: bool,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S", value_parser = positive_f64, allow_negative_numbers = true)]
        duration: Option<f64>,
    },
    /// The gateway process: TCP for planners ↔ IPC.
    Gateway {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
        /// Which pose a plan's start is checked against.
        #[arg(long, value_enum, default_value_t = StartCheckArg::Config)]
        start_check: StartCheckArg,
        /// Accept a key file that its group or others can read or write (warns).
        #[arg(long)]
        allow_insecure_key: bool,
    },
    /// The follower process: plan + odometry → velocity commands.
    Follower {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
    },
    /// The driver process: velocity commands → the platform's protocol, odometry back.
    Driver {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
    },
    /// Validate a robot file (and its key file) and print what it describes.
    CheckConfig {
        /// The robot file.
        #[arg(long, short)]
        config: PathBuf,
        /// Accept a key file that its group or others can read or write (warns).
        #[arg(long)]
        allow_insecure_key: bool,
    },
    /// Write a new random pre-shared key (32 bytes, hex) readable by its owner only (0600).
    Keygen {
        /// The key file to write (the robot file's network.key_file; the planner gets a copy).
        #[arg(long, short)]
        out: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        force: bool,
    },
    /// Print the state of the running processes (from IPC).
    Status {
        /// Keep printing, once a second.
        #[arg(long)]
        watch: bool,
    },
    /// Run a platform simulator that speaks the hardware protocol.
    #[command(subcommand)]
    Sim(crate::sim::SimCommand),
}

/// A finite number > 0 (`--duration`, `--max-mb`).
fn positive_f64(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!("must be a number > 0, got {v}")),
        Err(e) => Err(format!("must be a number > 0, got {s:?} ({e})")),
    }
}

/// Exit code for a configuration error (sysexits EX_CONFIG): the supervisor does not restart
/// a process that exits with it.
pub const EXIT_CONFIG: i32 = 78;
/// Exit code for any other failure.
pub const EXIT_FAILURE: i32 = 1;

/// A failure, as the one-screen summary shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Failure {
    /// The process (`gateway`, `follower`, …).
    pub process: String,
    /// The robot file, if one is involved.
    pub config: Option<PathBuf>,
    /// The config fields at fault (`network.key_file`), if known.
    pub fields: Vec<String>,
    /// What went wrong.
    pub cause: String,
    /// Whether it is a configuration problem (exit 78, not restarted).
    pub is_config: bool,
}

/// The messages of an error chain, each once: an error whose message already ends with its
/// source's (thiserror's `{source}` in the format string) does not repeat it on the next line.
pub fn chain_messages(err: &anyhow::Error) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for cause in err.chain() {
        let m = cause.to_string();
        if !out.last().is_some_and(|prev| prev.ends_with(&m)) {
            out.push(m);
        }
    }
    out
}

impl Failure {
    /// A failure of `process` from an error (the chain is kept in `cause`).
    pub fn new(process: &str, config: Option<&Path>, err: &anyhow::Error) -> Self {
        let mut fields = Vec::new();
        let mut is_config = false;
        for cause in err.chain() {
            if let Some(ce) = cause.downcast_ref::<hw_config::ConfigError>() {
                is_config = true;
                fields.extend(ce.field_errors().iter().map(|f| f.field.clone()));
            }
            if let Some(ge) = cause.downcast_ref::<crate::gateway::GatewayError>() {
                use crate::gateway::GatewayError as G;
                match ge {
                    G::KeyFile(_) => {
                        is_config = true;
                        fields.push("network.key_file".into());
                    }
                    // A state file that cannot be read or written does not heal by restarting.
                    G::ReplayState(_) => {
                        is_config = true;
                        fields.push("network.state_dir".into());
                    }
                    G::Bind { .. } => fields.push("network.listen".into()),
                    _ => {}
                }
            }
            let realtime = cause.downcast_ref::<crate::realtime::RealtimeError>().or_else(|| {
                match cause.downcast_ref::<crate::follower::process::FollowerRunError>() {
                    Some(crate::follower::process::FollowerRunError::Realtime(r)) => Some(r),
                    _ => None,
                }
            });
            // A refused SCHED_FIFO / mlockall does not go away by restarting: fix the unit.
            if let Some(crate::realtime::RealtimeError::Scheduler { .. } | crate::realtime::RealtimeError::LockMemory { .. }) =
                realtime
            {
                is_config = true;
                fields.push("--realtime".into());
            }
            if let Some(de) = cause.downcast_ref::<crate::drivers::DriverError>() {
                match de {
                    crate::drivers::DriverError::Config(_) => {
                        is_config = true;
                        fields.push("driver".into());
                    }
                    crate::drivers::DriverError::Link(_) => fields.push("driver".into()),
                    _ => {}
                }
            }
        }
        fields.dedup();
        let cause = chain_messages(err).join("\n            ");
        Self { process: process.into(), config: config.map(Path::to_path_buf), fields, cause, is_config }
    }

    /// The summary text.
    pub fn render(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("dtn-robot: the {} process cannot run\n", self.process));
        s.push_str(&format!("  process : {} (pid {})\n", self.process, std::process::id()));
        if let Some(c) = &self.config {
            s.push_str(&format!("  config  : {}\n", c.display()));
        }
        if !self.fields.is_empty() {
            s.push_str(&format!("  field   : {}\n", self.fields.join(", ")));
        }
        s.push_str(&format!("  cause   : {}\n", self.cause));
        s.push_str(if self.is_config {
            "  fix the robot file (dtn-robot check-config --config FILE), then restart\n"
        } else {
            "  see the log above for details\n"
        });
        s
    }

    /// The exit code.
    pub fn exit_code(&self) -> i32 {
        if self.is_config { EXIT_CONFIG } else { EXIT_FAILURE }
    }
}

/// Whether `e` is (or was caused by) a write to a closed pipe: the reader of the output went
/// away (`dtn-robot check-config ... | head -1`). Not a failure of this program.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// Writes `text` to stdout and flushes; a closed or broken stdout is ignored (`print!` would
/// panic on it).
pub fn write_stdout(text: &str) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

/// Writes `text` to stderr; a closed or broken stderr is ignored (`eprint!` would panic on it).
pub fn write_stderr(text: &str) {
    use std::io::Write as _;
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("robot.key: cannot read network.key_file: {source}")]
    struct Embeds {
        source: std::io::Error,
    }

    #[test]
    fn realtime_flags_parse_anywhere_and_are_passed_on_by_up() {
        let cli = Cli::try_parse_from(["dtn-robot", "up", "--config", "r.toml", "--realtime", "try", "--spin-us", "150"]).unwrap();
        let rt = cli.realtime_options();
        assert_eq!((rt.mode, rt.priority, rt.spin), (RealtimeMode::Try, 40, std::time::Duration::from_micros(150)));
        let args: Vec<String> = cli.realtime_args().iter().map(|a| a.to_string_lossy().into_owned()).collect();
        assert_eq!(args, ["--realtime", "try", "--rt-priority", "40", "--spin-us", "150", "--cmd-spin-us", "0"]);
        let child = Cli::try_parse_from(["dtn-robot", "--realtime", "require", "--rt-priority", "60", "follower", "--config", "r.toml"]).unwrap();
        assert_eq!((child.realtime, child.rt_priority, child.spin_us), (RealtimeMode::Require, 60, 0));
        assert!(Cli::try_parse_from(["dtn-robot", "follower", "-c", "r", "--rt-priority", "99"]).is_err());
        assert!(Cli::try_parse_from(["dtn-robot", "follower", "-c", "r", "--spin-us", "5000"]).is_err());
    }

    #[test]
    fn record_takes_one_target_and_positive_numbers() {
        let ok = Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml", "--out", "a.mcap", "--duration", "2.5"]).unwrap();
        assert!(matches!(ok.command, Command::Record { out: Some(_), dir: None, duration: Some(d), .. } if d == 2.5));
        assert!(Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml", "--dir", "d", "--max-mb", "8"]).is_ok());
        // Neither, both, rotation of a single file, a bad number: refused with a message.
        assert!(Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml"]).is_err());
        assert!(Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml", "--out", "a", "--dir", "d"]).is_err());
        assert!(Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml", "--out", "a", "--max-mb", "8"]).is_err());
        let e = Cli::try_parse_from(["dtn-robot", "record", "-c", "r.toml", "--out", "a", "--duration", "-1"]).unwrap_err().to_string();
        assert!(e.contains("must be a number > 0"), "{e}");
        assert!(Cli::try_parse_from(["dtn-robot", "up", "-c", "r.toml", "--record-max-mb", "8"]).is_err());
        let up = Cli::try_parse_from(["dtn-robot", "up", "-c", "r.toml", "--record", "rec"]).unwrap();
        assert!(matches!(up.command, Command::Up { record: Some(_), record_max_mb, .. } if record_max_mb == 256.0));
    }

    #[test]
    fn chain_messages_do_not_repeat_an_embedded_source() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let err = anyhow::Error::new(Embeds { source: io }).context("starting the gateway");
        assert_eq!(
            chain_messages(&err),
            vec!["starting the gateway".to_string(), "robot.key: cannot read network.key_file: no such file".to_string()]
        );
    }
}

