//! Resident memory per process: `dtn-robot up` with the Go1 driver against the Go1 UDP
//! simulator on loopback, idle for 5 s; VmRSS / VmHWM of the supervisor and each child from
//! /proc. Also prints the binary's size and the time `check-config` takes (start-up).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

#[path = "../tests/support/go1_loopback.rs"]
mod go1_loopback;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_dtn-robot");

fn field(pid: u32, name: &str) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(name))
        .map(|l| l[name.len()..].trim().to_string())
        .unwrap_or_else(|| "?".into())
}

fn children_of(parent: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().filter_map(Result::ok) {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        let ppid = stat.rsplit(')').next().and_then(|r| r.split_whitespace().nth(1)).and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) {
            let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            let args: Vec<String> = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
            let role = ["driver", "follower", "gateway"].iter().find(|r| args.iter().any(|a| a == *r)).unwrap_or(&"?");
            out.push((pid, role.to_string()));
        }
    }
    out
}

fn main() {
    let dir = std::env::temp_dir().join(format!("dtn-rss-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    hw_config::key::write_key_file(&dir.join("robot.key"), "00112233445566778899aabbccddeeff").unwrap();
    let port = |udp: bool| {
        if udp {
            std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
        } else {
            std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
        }
    };
    let (sim, local, listen) = (port(true), port(true), port(false));
    let text = go1_loopback::go1_loopback_text(sim, local, listen);
    let robot = dir.join("go1.toml");
    std::fs::write(&robot, text).unwrap();

    let size = std::fs::metadata(BIN).map(|m| m.len()).unwrap_or(0);
    let mut times = Vec::new();
    for _ in 0..20 {
        let t = Instant::now();
        let ok = Command::new(BIN).args(["check-config", "--config"]).arg(&robot).stdout(Stdio::null()).status().unwrap();
        assert!(ok.success());
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    println!("binary {BIN}: {:.1} MiB; check-config start-up median {:.1} ms", size as f64 / 1048576.0, times[times.len() / 2]);

    let mut simp = Command::new(BIN)
        .args(["sim", "go1", "--listen", &format!("127.0.0.1:{sim}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let root = format!("rss{}", std::process::id());
    let t_up = Instant::now();
    let mut up = Command::new(BIN)
        .args(["--ipc-root", &root, "up", "--config"])
        .arg(&robot)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Start-up: until the gateway accepts a connection (the last process started).
    while std::net::TcpStream::connect(("127.0.0.1", listen)).is_err() && t_up.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(5));
    }
    println!("up: gateway listening {:.0} ms after `dtn-robot up` started", t_up.elapsed().as_secs_f64() * 1e3);
    std::thread::sleep(Duration::from_secs(5));
    println!("rss supervisor pid {}: VmRSS {} VmHWM {}", up.id(), field(up.id(), "VmRSS:"), field(up.id(), "VmHWM:"));
    for (pid, role) in children_of(up.id()) {
        println!("rss {role} pid {pid}: VmRSS {} VmHWM {}", field(pid, "VmRSS:"), field(pid, "VmHWM:"));
    }
    let _ = Command::new("kill").args(["-INT", &up.id().to_string()]).status();
    let _ = up.wait();
    let _ = simp.kill();
    let _ = simp.wait();
    let _ = std::fs::remove_dir_all(&dir);
}
