//! A child that fails on its robot file (here: the gateway's missing key file) exits 78, is not
//! restarted, and `dtn-robot up` shuts the rest down and exits 78 with both summaries: the
//! child's (process, file, field, cause) and the supervisor's table.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use robot_runtime::ipc::IpcSettings;

const BIN: &str = env!("CARGO_BIN_EXE_dtn-robot");

#[test]
fn config_error_in_a_child_stops_everything_with_exit_78() {
    let dir = std::env::temp_dir().join(format!("dtn-supcfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let robot = loopback_go1_file(&dir, "no-such.key");
    let s = IpcSettings::unique_for_test("supcfg");
    let mut up = Command::new(BIN)
        .args(["--ipc-root", &s.root, "--ipc-prefix", &s.prefix, "up", "--config"])
        .arg(&robot)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = up.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > deadline {
            let _ = up.kill();
            panic!("supervisor did not exit on a configuration error");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    use std::io::Read;
    up.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(78), "{err}");
    assert!(err.contains("the gateway process cannot run"), "{err}");
    assert!(err.contains("field   : network.key_file"), "{err}");
    assert!(err.contains("the gateway process refused the robot file"), "{err}");
    let row = err.lines().find(|l| l.starts_with("gateway ")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!((cols[1], cols[2]), ("1", "0"), "started once, never restarted: {row}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn pids_of(root: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().filter_map(Result::ok) {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        if args.iter().any(|a| a == root) && !args.iter().any(|a| a == "up") {
            out.push(pid);
        }
    }
    out
}

/// `kill -9` of the supervisor leaves no orphans: each child asked the kernel for SIGTERM on
/// its parent's death, and exits through its normal shutdown (the driver stops the platform).
#[test]
fn children_exit_when_the_supervisor_is_killed() {
    let dir = std::env::temp_dir().join(format!("dtn-orphan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    hw_config::key::write_key_file(&dir.join("robot.key"), "00112233445566778899aabbccddeeff").unwrap();
    let robot = loopback_go1_file(&dir, "robot.key");
    let s = IpcSettings::unique_for_test("orphan");
    let mut up = Command::new(BIN)
        .args(["--ipc-root", &s.root, "--ipc-prefix", &s.prefix, "up", "--config"])
        .arg(&robot)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while pids_of(&s.root).len() < 3 {
        assert!(Instant::now() < deadline, "children never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    up.kill().unwrap();
    let _ = up.wait();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !pids_of(&s.root).is_empty() {
        assert!(Instant::now() < deadline, "orphans left: {:?}", pids_of(&s.root));
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped Go1 profile with every address on free loopback ports and `key_file` set, written
/// to `dir/go1.toml`.
fn loopback_go1_file(dir: &std::path::Path, key_file: &str) -> std::path::PathBuf {
    let udp = || std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let tcp = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (a, b) = (udp(), udp());
    let text = hw_config::profiles::ROBOT_GO1
        .lines()
        .map(|l| match l.split('=').next().map(str::trim) {
            Some("local_addr") => format!("local_addr = \"127.0.0.1:{a}\""),
            Some("robot_addr") => format!("robot_addr = \"127.0.0.1:{b}\""),
            Some("listen") => format!("listen = \"127.0.0.1:{tcp}\""),
            Some("key_file") => format!("key_file = \"{key_file}\""),
            Some("state_dir") => "state_dir = \"state\"".to_string(),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let robot = dir.join("go1.toml");
    std::fs::write(&robot, text).unwrap();
    robot
}

/// `dtn-robot check-config ... | head -1`: stdout closed before the report is written is not a
/// panic (Rust's `println!` panics on a broken pipe), and not a failure either.
#[test]
fn check_config_into_a_closed_pipe_does_not_panic() {
    let dir = std::env::temp_dir().join(format!("dtn-epipe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    hw_config::key::write_key_file(&dir.join("robot.key"), "00112233445566778899aabbccddeeff").unwrap();
    let robot = loopback_go1_file(&dir, "robot.key");
    // A pipe whose reading end is closed before the child writes a byte.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(BIN)
        .args(["check-config", "--config"])
        .arg(&robot)
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("exit {:?}, stderr: {err}", out.status.code());
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(0), "{err}");
    // And with a healthy stdout it still prints its report.
    let ok = Command::new(BIN).args(["check-config", "--config"]).arg(&robot).output().unwrap();
    assert!(String::from_utf8_lossy(&ok.stdout).contains(": ok"));
    let _ = std::fs::remove_dir_all(&dir);
}
