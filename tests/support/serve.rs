//! Shared by the `serve` tests (tests/tests/serve_api.rs, tests/tests/serve_browser.rs): the
//! binaries, a running `dreamtonav serve` on a free loopback port, and a simulated robot to
//! send plans to. Included by path (`#[path = "../support/serve.rs"] mod serve;`).
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use host_planner::execute::{ExecuteConfig, SimulatedRobot};

/// The folder of the built binaries (a test binary lives in `target/<profile>/deps`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

/// The shipped examples.
pub fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().join("host-planner/examples")
}

/// `(dreamtonav, dtn-robot)` when both are built, else the reason.
pub fn bins() -> Result<(PathBuf, PathBuf), String> {
    let (planner, robot) = (bin_dir().join("dreamtonav"), bin_dir().join("dtn-robot"));
    if planner.is_file() && robot.is_file() {
        Ok((planner, robot))
    } else {
        Err(format!("{} or {} not built (cargo test --workspace builds both)", planner.display(), robot.display()))
    }
}

/// A fresh temporary folder for one test.
pub fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dtn-serve-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A running `dreamtonav serve`; stopped when dropped.
pub struct Server {
    child: Child,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
}

impl Server {
    /// Starts `dreamtonav serve --listen 127.0.0.1:0 --runs RUNS ARGS…` and reads its address
    /// from its first line.
    pub fn start(planner: &Path, runs: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(planner)
            .args(["serve", "--listen", "127.0.0.1:0", "--runs"])
            .arg(runs)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut lines = BufReader::new(stdout).lines();
            if let Some(Ok(first)) = lines.next() {
                let _ = tx.send(first);
            }
            for _ in lines {}
        });
        let first = rx.recv_timeout(Duration::from_secs(120)).unwrap_or_else(|_| panic!("serve printed nothing in 120 s"));
        let url = first.split("listening on ").nth(1).and_then(|r| r.split_whitespace().next()).unwrap_or_else(|| panic!("no address in {first:?}"));
        Self { child, base: url.trim_end_matches('/').to_string() }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A simulated robot of `example`'s robot file (the real `dtn-robot up` over loopback); its
/// gateway address and key file.
pub fn simulated_robot(dtn_robot: &Path, example: &str, dir: &Path) -> SimulatedRobot {
    let robot_file = examples().join(example).join("robot.toml");
    let robot = hw_config::RobotConfig::load(&robot_file).unwrap();
    let cfg = ExecuteConfig::new(dtn_robot.to_path_buf());
    SimulatedRobot::start(&robot_file, &robot, dir, &cfg, &mut |m| eprintln!("{m}")).unwrap()
}
