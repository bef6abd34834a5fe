//! The simulator entry points as the CLI runs them: `SimCommand` parses the documented
//! command lines, and `sim::run` serves a driver (ODrive ASCII on a pty behind a symlink; Go1
//! on UDP) while writing the true pose as CSV.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test harness code outside #[test] fns

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Parser;
use hw_config::RobotConfig;
use hw_config::profiles;
use hw_config::robot::DriverProtocol;
use robot_runtime::clock::{Clock, MonotonicClock};
use robot_runtime::drivers::{self, DriverIpc, DriverIpcError};
use robot_runtime::sim::{self, SimCommand};
use shared_types::ipc::{DriverStatus, MotionMode, Odometry, VelocityCommand};

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: SimCommand,
}

#[test]
fn sim_command_lines_parse() {
    let c = Cli::try_parse_from(["sim", "odrive-can", "--interface", "vcan1", "--seed", "4"]).unwrap();
    assert!(matches!(c.cmd, SimCommand::OdriveCan { ref interface, ref opts, .. } if interface == "vcan1" && opts.seed == 4));
    let c = Cli::try_parse_from(["sim", "agilex-can"]).unwrap();
    assert!(matches!(c.cmd, SimCommand::AgilexCan { ref interface, .. } if interface == "vcan0"));
    let c = Cli::try_parse_from(["sim", "odrive-serial", "--link", "/tmp/x", "--truth-csv", "t.csv", "--duration-s", "2"]).unwrap();
    assert!(matches!(c.cmd, SimCommand::OdriveSerial { ref opts, .. } if opts.duration_s == Some(2.0)));
    let c = Cli::try_parse_from(["sim", "go1", "--listen", "127.0.0.1:9000", "--state-crc", "plain"]).unwrap();
    assert!(matches!(c.cmd, SimCommand::Go1 { ref state_crc, .. } if state_crc == "plain"));
    let c = Cli::try_parse_from(["sim", "go2", "--domain-id", "42", "--service", "", "--state-rate-hz", "100"]).unwrap();
    assert!(matches!(c.cmd, SimCommand::Go2 { domain_id: 42, ref interface, ref service, state_rate_hz, .. } if interface == "lo" && service.is_empty() && state_rate_hz == 100.0));
    assert!(Cli::try_parse_from(["sim", "roomba"]).is_err());
}

#[derive(Clone, Default)]
struct Ipc(Arc<Mutex<(u64, Vec<DriverStatus>)>>);

impl DriverIpc for Ipc {
    fn take_command(&mut self) -> Option<VelocityCommand> {
        let mut g = self.0.lock().unwrap();
        g.0 += 1;
        Some(VelocityCommand {
            seq: g.0,
            timestamp_ns: MonotonicClock.now_ns(),
            vx_m_s: 0.4,
            mode: MotionMode::Velocity as u8,
            ..Default::default()
        })
    }
    fn publish_odometry(&mut self, _: &Odometry) -> Result<(), DriverIpcError> {
        Ok(())
    }
    fn publish_status(&mut self, s: &DriverStatus) -> Result<(), DriverIpcError> {
        self.0.lock().unwrap().1.push(*s);
        Ok(())
    }
    fn wait(&mut self, ns: u64) {
        std::thread::sleep(Duration::from_nanos(ns));
    }
}

/// Runs `cmd` for its duration while the driver for `cfg` drives at 0.4 m/s; returns the CSV.
fn drive(cmd: SimCommand, cfg: RobotConfig, csv: &std::path::Path, wait_for: Option<&std::path::Path>) -> String {
    let sim_thread = std::thread::spawn(move || sim::run(cmd));
    if let Some(p) = wait_for {
        for _ in 0..200 {
            if p.exists() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let shutdown = Arc::new(AtomicBool::new(false));
    let (sd, mut ipc) = (Arc::clone(&shutdown), Ipc::default());
    let drv = std::thread::spawn(move || drivers::run(&cfg, &mut ipc, &MonotonicClock, &sd));
    sim_thread.join().unwrap().unwrap();
    shutdown.store(true, Ordering::SeqCst);
    drv.join().unwrap().unwrap();
    std::fs::read_to_string(csv).unwrap()
}

fn last_x(csv: &str) -> f64 {
    let last = csv.lines().last().unwrap();
    last.split(',').nth(1).unwrap().parse().unwrap()
}

#[test]
fn odrive_serial_sim_serves_the_driver_through_its_symlink_and_logs_truth() {
    let dir = std::env::temp_dir().join(format!("dtn-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (link, csv) = (dir.join("odrive-tty"), dir.join("truth.csv"));
    let cmd = Cli::try_parse_from([
        "sim",
        "odrive-serial",
        "--link",
        link.to_str().unwrap(),
        "--truth-csv",
        csv.to_str().unwrap(),
        "--duration-s",
        "3",
    ])
    .unwrap()
    .cmd;
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml").unwrap();
    let DriverProtocol::OdriveSerial(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.device = link.clone();
    let text = drive(cmd, cfg, &csv, Some(&link));
    assert!(text.starts_with("t_s,x_m,y_m,yaw_rad,vx_m_s,vy_m_s,yaw_rate_rad_s,unix_s\n"));
    let rows = text.lines().count() - 1;
    let x = last_x(&text);
    println!("odrive-serial sim: {rows} truth rows, final x {x:.3} m");
    assert!(rows > 200, "{rows} rows");
    assert!(x > 0.3, "the robot drove {x} m");
    assert!(!link.exists(), "the sim removes its symlink");
}

#[test]
fn go1_sim_serves_the_driver_over_udp_and_logs_truth() {
    let dir = std::env::temp_dir().join(format!("dtn-sim-cli-go1-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("truth.csv");
    // A free port for the simulator.
    let port = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let listen = format!("127.0.0.1:{port}");
    let cmd = Cli::try_parse_from(["sim", "go1", "--listen", &listen, "--truth-csv", csv.to_str().unwrap(), "--duration-s", "3"]).unwrap().cmd;
    let mut cfg = RobotConfig::from_toml_str(profiles::ROBOT_GO1, "go1.toml").unwrap();
    let DriverProtocol::UnitreeGo1Udp(c) = &mut cfg.driver.protocol else { unreachable!() };
    c.robot_addr = listen.parse().unwrap();
    c.local_addr = "127.0.0.1:0".parse().unwrap();
    let text = drive(cmd, cfg, &csv, None);
    let x = last_x(&text);
    println!("go1 sim: {} truth rows, final x {x:.3} m", text.lines().count() - 1);
    assert!(x > 0.3, "the robot walked {x} m");
}
