//! `dtn-robot`: the DreamToNav robot runtime binary. See `dtn-robot --help` and the crate docs.

use std::io::Write as _;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use hw_config::RobotConfig;
use robot_runtime::cli::{Cli, Command, Failure};
use robot_runtime::clock::MonotonicClock;
use robot_runtime::ipc::{IoxDriverIpc, IpcContext, IpcSettings, Topic};
use robot_runtime::{follower, gateway, recorder, supervisor};
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry};

fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // journald timestamps lines itself; a terminal user gets them from the formatter.
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal();
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_ansi(ansi).with_writer(std::io::stderr).try_init();
}

/// A flag set by SIGINT or SIGTERM (a small thread waits for them).
fn shutdown_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let rt = tokio::runtime::Builder::new_current_thread().enable_io().build().context("signal runtime")?;
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::Builder::new().name("signals".into()).spawn(move || {
        rt.block_on(async move {
            use tokio::signal::unix::{SignalKind, signal};
            let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
                let _ = ready_tx.send(false);
                return;
            };
            let _ = ready_tx.send(true);
            tokio::select! {
                _ = term.recv() => tracing::info!("SIGTERM received"),
                _ = int.recv() => tracing::info!("SIGINT received"),
            }
            f.store(true, Ordering::SeqCst);
        });
    })?;
    match ready_rx.recv_timeout(Duration::from_secs(5)) {
        Ok(true) => Ok(flag),
        _ => anyhow::bail!("cannot install SIGINT/SIGTERM handlers"),
    }
}

fn load(config: &Path) -> anyhow::Result<RobotConfig> {
    Ok(RobotConfig::load(config)?)
}

fn key_policy(allow_insecure_key: bool) -> hw_config::key::KeyFilePolicy {
    hw_config::key::KeyFilePolicy { allow_shared_permissions: allow_insecure_key }
}

fn keygen(out: &Path, force: bool) -> anyhow::Result<()> {
    if out.exists() && !force {
        anyhow::bail!("{}: exists; pass --force to replace it (the planners holding the old key stop working)", out.display());
    }
    let hex = hw_config::key::random_key_hex().context("reading /dev/urandom")?;
    hw_config::key::write_key_file(out, &hex).with_context(|| format!("writing {}", out.display()))?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{}: new 32-byte key, mode 0600; give the planner a copy (dreamtonav send --key FILE)", out.display())?;
    Ok(())
}

fn check_config(config: &Path, allow_insecure_key: bool) -> anyhow::Result<()> {
    let cfg = load(config)?;
    let key = gateway::load_key(&cfg, key_policy(allow_insecure_key))?;
    // Written, not println!'d: a closed stdout (`| head -1`) is an error to handle, not a panic.
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}: ok", config.display())?;
    writeln!(out, "  robot     : {} ({})", cfg.name, cfg.kind.as_str())?;
    writeln!(out, "  driver    : {}{}", cfg.driver.protocol.as_str(), if cfg.driver.dry_run { " (dry run)" } else { "" })?;
    writeln!(out, "  limits    : {} m/s, {} rad/s", cfg.limits.max_linear_m_s, cfg.limits.max_angular_rad_s)?;
    writeln!(out, "  follower  : {} Hz", cfg.follower.rate_hz)?;
    writeln!(out, "  network   : {} (max {} clients, status {} Hz)", cfg.network.listen, cfg.network.max_clients, cfg.network.status_rate_hz)?;
    writeln!(out, "  key file  : {} ({} bytes)", cfg.network.key_file.display(), key.as_bytes().len())?;
    let age = match cfg.network.clock {
        hw_config::robot::WallClock::Synchronized => format!("plans older or newer than {} s refused", cfg.network.max_plan_age_s),
        hw_config::robot::WallClock::Unsynchronized => "clock unsynchronized: plan age not checked".to_string(),
    };
    writeln!(out, "  replay    : {} ({age})", gateway::replay_store::ReplayStore::path_for(&cfg.network.state_dir, &cfg.name).display())?;
    out.flush()?;
    Ok(())
}

fn status(settings: &IpcSettings, watch: bool) -> anyhow::Result<()> {
    let ctx = IpcContext::open("status_probe", settings)?;
    let fs = ctx.subscriber::<FollowerStatus>(Topic::FollowerStatus)?;
    let ds = ctx.subscriber::<DriverStatus>(Topic::DriverStatus)?;
    let od = ctx.subscriber::<Odometry>(Topic::Odom)?;
    let (mut f, mut d, mut o) = (None, None, None);
    loop {
        std::thread::sleep(Duration::from_millis(300));
        f = fs.take_latest()?.or(f);
        d = ds.take_latest()?.or(d);
        o = od.take_latest()?.or(o);
        let now = robot_runtime::clock::monotonic_now_ns();
        let age = |ts: u64| now.saturating_sub(ts) as f64 * 1e-9;
        let mut out = std::io::stdout().lock();
        writeln!(out, "ipc root {}:", settings.root)?;
        match f {
            Some(f) => writeln!(
                out,
                "  follower : {:?}, plan {:?}, progress {:.0} %, tracking error {:.3} m, {} commands, {} overruns, faults {} ({:.1} s ago)",
                f.state(), f.plan_id().map(|p| p.0), f.progress * 100.0, f.tracking_error_m, f.commands_sent, f.overruns, f.faults(), age(f.timestamp_ns)
            )?,
            None => writeln!(out, "  follower : no status (not running?)")?,
        }
        match d {
            Some(d) => writeln!(
                out,
                "  driver   : {:?}, {} commands, {} watchdog stops, {} io errors, faults {} ({:.1} s ago)",
                d.state(), d.commands_received, d.watchdog_stops, d.io_errors, d.faults(), age(d.timestamp_ns)
            )?,
            None => writeln!(out, "  driver   : no status (not running?)")?,
        }
        match o {
            Some(o) => writeln!(
                out,
                "  odometry : x {:.3} m, y {:.3} m, yaw {:.3} rad, v {:.2} m/s ({:.1} s ago)",
                o.pose.x_m, o.pose.y_m, o.pose.yaw_rad, o.vx_m_s, age(o.timestamp_ns)
            )?,
            None => writeln!(out, "  odometry : none")?,
        }
        out.flush()?;
        drop(out);
        if !watch {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(700));
    }
}

fn record(config: &Path, settings: &IpcSettings, target: recorder::Target, duration: Option<f64>) -> anyhow::Result<()> {
    let cfg = load(config)?;
    let stop = shutdown_flag()?;
    let opts = recorder::RecordOptions { target, duration: duration.map(Duration::from_secs_f64) };
    let summary = recorder::run(&cfg, settings, &opts, &stop)?;
    robot_runtime::cli::write_stdout(&summary.render());
    Ok(())
}

fn up(
    config: &Path,
    start_check: robot_runtime::cli::StartCheckArg,
    allow_insecure_key: bool,
    record: Option<supervisor::RecordArgs>,
    settings: &IpcSettings,
    global_args: Vec<std::ffi::OsString>,
) -> anyhow::Result<i32> {
    let mut gateway_args: Vec<std::ffi::OsString> = vec!["--start-check".into(), start_check.as_arg().into()];
    if allow_insecure_key {
        gateway_args.push("--allow-insecure-key".into());
    }
    let stop = shutdown_flag()?;
    let exe = std::env::current_exe().context("locating this binary to start the processes")?;
    let opts = supervisor::SupervisorOptions {
        exe,
        config: config.to_path_buf(),
        ipc: settings.clone(),
        gateway_args,
        global_args,
        backoff: supervisor::Backoff::default(),
        record,
    };
    let summary = supervisor::run(&opts, &stop)?;
    robot_runtime::cli::write_stderr(&summary.render());
    Ok(if summary.config_failure.is_some() { robot_runtime::cli::EXIT_CONFIG } else { 0 })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
    let settings = cli.ipc_settings();
    let (process, config): (&str, Option<&Path>) = match &cli.command {
        Command::Up { config, .. } => ("supervisor", Some(config)),
        Command::Gateway { config, .. } => ("gateway", Some(config)),
        Command::Follower { config } => ("follower", Some(config)),
        Command::Record { config, .. } => ("recorder", Some(config)),
        #[cfg(feature = "ros2-bridge")]
        Command::Ros2Bridge { config, .. } => ("ros2-bridge", Some(config)),
        Command::Driver { config } => ("driver", Some(config)),
        Command::CheckConfig { config, .. } => ("check-config", Some(config)),
        Command::Keygen { out, .. } => ("keygen", Some(out)),
        Command::Status { .. } => ("status", None),
        Command::Sim(_) => ("sim", None),
    };
    if matches!(cli.command, Command::Gateway { .. } | Command::Follower { .. } | Command::Driver { .. } | Command::Record { .. })
        && !supervisor::follow_supervisor()
    {
        robot_runtime::cli::write_stderr(&format!("dtn-robot: {process}: the supervisor is gone, not starting\n"));
        return ExitCode::FAILURE;
    }
    let result: anyhow::Result<i32> = (|| match &cli.command {
        Command::Up { config, start_check, allow_insecure_key, record, record_max_mb } => {
            let record = record.clone().map(|dir| supervisor::RecordArgs { dir, max_mb: *record_max_mb });
            up(config, *start_check, *allow_insecure_key, record, &settings, cli.realtime_args())
        }
        Command::Record { config, out, dir, max_mb, duration } => {
            let target = match (out, dir) {
                (Some(f), _) => recorder::Target::File(f.clone()),
                (None, Some(d)) => recorder::Target::Dir { dir: d.clone(), max_bytes: max_mb.map(|mb| (mb * 1e6) as u64) },
                (None, None) => anyhow::bail!("record: give --out FILE.mcap or --dir DIR"),
            };
            record(config, &settings, target, *duration).map(|()| 0)
        }
        #[cfg(feature = "ros2-bridge")]
        Command::Ros2Bridge { config, domain_id, interface, tf, duration } => {
            let cfg = load(config)?;
            let stop = shutdown_flag()?;
            let domain_id = match domain_id {
                Some(d) => *d,
                None => match std::env::var("ROS_DOMAIN_ID") {
                    Ok(v) => v.trim().parse::<u16>().ok().filter(|d| *d <= 232).with_context(|| format!("ROS_DOMAIN_ID must be 0..=232, got {v:?}"))?,
                    Err(_) => 0,
                },
            };
            let opts = robot_runtime::ros2_bridge::BridgeOptions { domain_id, interface: interface.clone(), tf: *tf, duration: duration.map(Duration::from_secs_f64) };
            let counts = robot_runtime::ros2_bridge::run(&cfg, &settings, &opts, &stop)?;
            let per: Vec<String> = counts.iter().map(|(t, n)| format!("{t} {n}")).collect();
            robot_runtime::cli::write_stdout(&format!("ros2-bridge published: {}\n", per.join(", ")));
            Ok(0)
        }
        Command::Gateway { config, start_check, allow_insecure_key } => {
            let cfg = load(config)?;
            let stop = shutdown_flag()?;
            let opts = gateway::GatewayOptions { start_check: start_check.override_value(), ..Default::default() };
            gateway::run(&cfg, &settings, opts, key_policy(*allow_insecure_key), &stop)?;
            Ok(0)
        }
        Command::Follower { config } => {
            let cfg = load(config)?;
            let stop = shutdown_flag()?;
            follower::process::run_with(&cfg, &settings, &MonotonicClock, &stop, &cli.realtime_options())?;
            Ok(0)
        }
        Command::Driver { config } => {
            let cfg = load(config)?;
            let stop = shutdown_flag()?;
            let ctx = IpcContext::open("driver", &settings)?;
            let mut ipc = IoxDriverIpc::open(&ctx)?;
            // One step above the follower: a command wakes the driver even on the follower's CPU.
            let rt = cli.realtime_options();
            robot_runtime::realtime::apply_to_current_thread("driver", &rt, rt.priority.saturating_add(1))?;
            // Commands come once per follower period, on its absolute deadlines.
            let follower_period_ns = (1e9 / cfg.follower.rate_hz.max(1.0)) as u64;
            ipc.set_command_spin(follower_period_ns, rt.command_spin);
            robot_runtime::drivers::run(&cfg, &mut ipc, &MonotonicClock, &stop)?;
            tracing::info!(commands = ?ipc.command_counters(), spun_ms = ipc.spun_ns() / 1_000_000, "driver stopped");
            Ok(0)
        }
        Command::CheckConfig { config, allow_insecure_key } => check_config(config, *allow_insecure_key).map(|()| 0),
        Command::Keygen { out, force } => keygen(out, *force).map(|()| 0),
        Command::Status { watch } => status(&settings, *watch).map(|()| 0),
        Command::Sim(cmd) => robot_runtime::sim::run(cmd.clone()).map(|()| 0),
    })();
    match result {
        Ok(code) => ExitCode::from(u8::try_from(code).unwrap_or(1)),
        // The reader of our output went away (`dtn-robot check-config ... | head -1`): not a
        // failure of this program, and nothing is left to tell anyone.
        Err(e) if robot_runtime::cli::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            let f = Failure::new(process, config, &e);
            tracing::error!(process, fields = ?f.fields, error = %robot_runtime::cli::chain_messages(&e).join(": "), "failed");
            robot_runtime::cli::write_stderr(&f.render());
            ExitCode::from(u8::try_from(f.exit_code()).unwrap_or(1))
        }
    }
}
