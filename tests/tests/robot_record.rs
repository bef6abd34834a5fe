//! The robot's recorder against an independent reader: `dtn-robot up --record DIR` on a
//! simulated Go1 (the Unitree Go1 UDP simulator on loopback) executes a plan sent over TCP,
//! while two more `dtn-robot record` processes listen on the same IPC: one rotating small files
//! (`--dir --max-mb 0.15`), one killed with SIGKILL mid-run. The files are read back by the
//! Python `mcap` reader and `mcap-ros2-support`'s CDR decoder
//! (`robot-runtime/scripts/read_robot_mcap.py`): every schema resolves and every message
//! decodes; the `nav_msgs/Path` equals the plan sent within 1 mm; odometry moves; the file of
//! the SIGTERMed supervisor has its summary; the killed one has none and still reads in
//! streaming mode; every rotated file is finished.
//!
//! Needs the `dtn-robot` binary (`cargo test --workspace` builds it; else `DTN_ROBOT_BIN`) and
//! Python with `mcap` and `mcap-ros2-support` (`.ci/requirements.txt`); without either it prints
//! "SKIPPED: ..." and passes, unless CI is set. Slow (one closed-loop run of ~10 s).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use host_planner::execute::find_dtn_robot;
use host_planner::execute::rig::{Rig, Simulator};
use host_planner::execute::QuadrupedSim;
use host_planner::link::{load_key, RobotLink};
use host_planner::plan_build::{build_path, PathSettings, PlanMeta, SpeedLimits};
use shared_types::names::PlanId;
use shared_types::robot_to_planner::AckResult;
use shared_types::state::FollowState;
use shared_types::wire::SenderId;

fn python_with_mcap() -> Result<String, String> {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    match Command::new(&py).args(["-c", "import mcap, mcap_ros2"]).output() {
        Ok(o) if o.status.success() => Ok(py),
        Ok(o) => Err(format!("`{py} -c 'import mcap, mcap_ros2'` failed: {}; install with `pip install -r .ci/requirements.txt`", String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("cannot run `{py}`: {e}")),
    }
}

/// Children killed (SIGKILL) on drop, whatever happened; the supervisor is stopped by the test.
struct Procs(Vec<(&'static str, Child)>);

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, c) in self.0.iter_mut().rev() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Procs {
    fn check(&mut self) {
        for (name, c) in &mut self.0 {
            if let Ok(Some(st)) = c.try_wait() {
                panic!("{name} exited early: {st}");
            }
        }
    }

    fn take(&mut self, name: &str) -> Child {
        let i = self.0.iter().position(|(n, _)| *n == name).unwrap();
        self.0.remove(i).1
    }
}

fn signal(c: &Child, sig: nix::sys::signal::Signal) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(c.id() as i32), sig).unwrap();
}

fn wait_exit(c: &mut Child, within: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + within;
    loop {
        if let Some(st) = c.try_wait().unwrap() {
            return st;
        }
        assert!(Instant::now() < deadline, "no exit within {within:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn read(py: &str, file: &Path, extra: &[&str]) -> (bool, serde_json::Value) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robot-runtime/scripts/read_robot_mcap.py");
    let o = Command::new(py).arg(script).arg(file).args(extra).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{}: {text}", file.display());
    let v = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{}: {e}: {text} {}", file.display(), String::from_utf8_lossy(&o.stderr)));
    (o.status.success(), v)
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "mcap")).collect();
    v.sort();
    v
}

#[test]
fn robot_recordings_read_back_with_the_python_mcap_readers() {
    let (bin, py) = match (find_dtn_robot(), python_with_mcap()) {
        (Ok(b), Ok(p)) => (b, p),
        (Err(e), _) => {
            assert!(!ci::ci(), "CI is set and {e}");
            println!("SKIPPED: {e}");
            return;
        }
        (_, Err(e)) => {
            assert!(!ci::ci(), "CI is set and {e}");
            println!("SKIPPED: {e}");
            return;
        }
    };
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../host-planner/examples/quadruped-obstacles");
    let robot = hw_config::RobotConfig::load(example.join("robot.toml")).unwrap();
    let camera = hw_config::CameraConfig::load(example.join("camera.toml")).unwrap();
    let out = std::env::temp_dir().join(format!("dtn-robot-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let rig = Rig::build(&example.join("robot.toml"), &robot, &out, QuadrupedSim::Go1).unwrap();
    let Simulator::Go1 { listen } = rig.simulator else { panic!("expected the Go1 simulator, got {:?}", rig.simulator) };

    // The plan: a gentle S-curve 1.2 m ahead of a start at (1.6, 0), as plan.json has it.
    let track: Vec<(f64, f64)> = (0..=60).map(|k| {
        let s = f64::from(k) / 60.0;
        (1.6 + 1.2 * s, 0.15 * (std::f64::consts::PI * s).sin())
    }).collect();
    let path = build_path(&track, &SpeedLimits::from_robot(&robot, Some(0.4)), &PathSettings::default()).unwrap();
    let meta = PlanMeta { plan_id: PlanId(21), robot: robot.name.clone(), created_unix_ms: 0, frame: PlanMeta::frame_from_mount(&camera.mount), goal_tolerance_m: 0.05 };
    let plan = path.to_plan(&meta).unwrap();
    let plan_json = serde_json::json!({
        "start": {"x_m": plan.start.x_m(), "y_m": plan.start.y_m()},
        "waypoints": plan.waypoints.iter().map(|w| serde_json::json!({"x_m": w.x_m(), "y_m": w.y_m()})).collect::<Vec<_>>(),
    });
    let plan_file = out.join("plan.json");
    std::fs::write(&plan_file, plan_json.to_string()).unwrap();

    let log = |name: &str| Stdio::from(std::fs::File::create(out.join(format!("{name}.log"))).unwrap());
    let ipc_root = format!("dtn_rec_{}", std::process::id());
    let ipc = ["--ipc-root".to_string(), ipc_root.clone(), "--ipc-prefix".to_string(), format!("{ipc_root}_")];
    let mut procs = Procs(Vec::new());
    let sim = Command::new(&bin)
        .args(["sim", "go1", "--listen", &listen.to_string(), "--robot"])
        .arg(&rig.robot_file)
        .arg("--truth-csv")
        .arg(&rig.truth_csv)
        .args(["--seed", "1"])
        .stdin(Stdio::null()).stdout(log("sim-stdout")).stderr(log("sim"))
        .spawn().unwrap();
    procs.0.push(("sim", sim));
    let rec_dir = out.join("rec");
    let up = Command::new(&bin).args(&ipc).arg("up").arg("--config").arg(&rig.robot_file).arg("--record").arg(&rec_dir)
        .stdin(Stdio::null()).stdout(log("up-stdout")).stderr(log("up")).spawn().unwrap();
    procs.0.push(("up", up));
    let record = |name: &'static str, args: &[&str]| -> (&'static str, Child) {
        let c = Command::new(&bin).args(&ipc).arg("record").arg("--config").arg(&rig.robot_file).args(args)
            .stdin(Stdio::null()).stdout(log(&format!("{name}-stdout"))).stderr(log(name)).spawn().unwrap();
        (name, c)
    };
    let killed = out.join("killed.mcap");
    let rot_dir = out.join("rot");
    procs.0.push(record("killed", &["--out", killed.to_str().unwrap()]));
    procs.0.push(record("rotating", &["--dir", rot_dir.to_str().unwrap(), "--max-mb", "0.15"]));

    // Send the plan until the runtime accepts it, then watch it to the end.
    let key = load_key(&rig.key_file).unwrap();
    let deadline = Instant::now() + Duration::from_secs(90);
    let mut link = loop {
        procs.check();
        match RobotLink::connect(&rig.listen, key.clone(), SenderId(1), Duration::from_secs(2)) {
            Ok(l) => break l,
            Err(e) => {
                assert!(Instant::now() < deadline, "the gateway did not come up: {e} (logs in {})", out.display());
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    };
    loop {
        procs.check();
        match link.send_plan(&plan, Duration::from_secs(5)).unwrap().result {
            AckResult::Accepted => break,
            AckResult::Refused(r) => {
                assert!(Instant::now() < deadline, "plan refused: {r}");
                std::thread::sleep(Duration::from_millis(500));
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut following_seen = false;
    let end = loop {
        procs.check();
        assert!(Instant::now() < deadline, "the plan did not end in time (logs in {})", out.display());
        let Ok(s) = link.next_status(Duration::from_secs(5)) else { continue };
        let ours = s.plan_id == Some(plan.plan_id);
        following_seen |= ours && s.state == FollowState::Following;
        if ours && following_seen && !matches!(s.state, FollowState::Following | FollowState::Idle) {
            break s.state;
        }
    };
    assert_eq!(end, FollowState::Reached);
    drop(link);

    // SIGKILL one recorder; SIGTERM the supervisor (it stops the platform, then its recorder)
    // and the rotating recorder.
    let mut k = procs.take("killed");
    signal(&k, nix::sys::signal::Signal::SIGKILL);
    wait_exit(&mut k, Duration::from_secs(10));
    let mut up = procs.take("up");
    signal(&up, nix::sys::signal::Signal::SIGTERM);
    let st = wait_exit(&mut up, Duration::from_secs(60));
    assert!(st.success(), "up: {st}");
    let mut r = procs.take("rotating");
    signal(&r, nix::sys::signal::Signal::SIGTERM);
    let st = wait_exit(&mut r, Duration::from_secs(30));
    assert!(st.success(), "record --dir: {st}");
    drop(procs);

    // The supervisor's recording: one finished file, the plan within 1 mm, odometry moving.
    let files = mcap_files(&rec_dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_string_lossy().to_string();
    assert!(name.starts_with(&format!("{}-", robot.name)) && name.ends_with("Z.mcap"), "{name}");
    let (ok, v) = read(&py, &files[0], &["--plan", plan_file.to_str().unwrap()]);
    assert!(ok, "{v}");
    assert_eq!(v["has_summary"], true);
    assert_eq!(v["plan_frame"], "map");
    assert_eq!(v["odom_frames"], serde_json::json!(["odom", "base_link"]));
    assert!(v["plan_max_error_m"].as_f64().unwrap() <= 0.001, "{v}");
    assert!(v["odom_travel_m"].as_f64().unwrap() > 0.8, "{v}");
    assert_eq!(v["schemas"]["/cmd_vel"], "geometry_msgs/msg/TwistStamped");
    assert_eq!(v["schemas"]["/dreamtonav/follower_status"], "dreamtonav_msgs/msg/FollowerStatus");
    assert!(v["counts"]["/odom"].as_u64().unwrap() > 100, "{v}");

    // The killed recorder: no summary (the indexed reader has nothing to index), yet every
    // message up to the last flushed chunk reads in streaming mode.
    let (_, indexed) = read(&py, &killed, &[]);
    assert_eq!(indexed["has_summary"], false, "{indexed}");
    let (ok, v) = read(&py, &killed, &["--stream", "--plan", plan_file.to_str().unwrap()]);
    assert!(ok, "{v}");
    assert!(v["counts"]["/odom"].as_u64().unwrap() > 100 && v["odom_travel_m"].as_f64().unwrap() > 0.8, "{v}");

    // The rotating recorder: several files, each finished, together holding the plan.
    let files = mcap_files(&rot_dir);
    assert!(files.len() >= 3, "{files:?}");
    let mut total = 0;
    for f in &files {
        let (_, v) = read(&py, f, &[]);
        assert_eq!(v["has_summary"], true, "{v}");
        assert!(v["decode_errors"].as_array().unwrap().is_empty(), "{v}");
        assert_eq!(v["summary_messages"].as_u64(), Some(v["counts"].as_object().unwrap().values().map(|n| n.as_u64().unwrap()).sum()), "{v}");
        total += v["counts"]["/dreamtonav/plan"].as_u64().unwrap_or(0);
    }
    assert_eq!(total, 1, "the plan is in exactly one of the rotated files");
    let _ = std::fs::remove_dir_all(&out);
}
