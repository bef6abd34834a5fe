//! The README's main job with the robot attached, through the real command line:
//! `dreamtonav demo --execute` plans on the shipped ugv-red-blue example with the offline
//! built-in backends, then starts `dtn-robot up` on a simulated UGV, sends the plan over TCP and
//! records the executed path. Checks the exit code, the `--json` outcome, the files written and
//! report.json's `execution`; then that a missing robot runtime is exit code 8 with an error
//! naming it, and the plan is still written whole.
//!
//! Needs both binaries next to this test (`cargo test --workspace` builds them). Without them
//! the test prints "SKIPPED: ..." and passes, unless the environment variable CI is set.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_path_buf()
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// `(dreamtonav, dtn-robot)`, or `None` (skip) where they are not built.
fn bins() -> Option<(PathBuf, PathBuf)> {
    let (planner, robot) = (bin_dir().join("dreamtonav"), bin_dir().join("dtn-robot"));
    if planner.exists() && robot.exists() {
        return Some((planner, robot));
    }
    let why = format!("{} or {} not built (cargo test --workspace builds both)", planner.display(), robot.display());
    assert!(!ci::ci(), "CI is set but {why}");
    println!("SKIPPED: {why}");
    None
}

fn last_json(stdout: &[u8]) -> serde_json::Value {
    let text = String::from_utf8_lossy(stdout);
    let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or_else(|| panic!("no JSON on stdout:\n{text}"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

/// `dreamtonav demo --example ugv-red-blue --execute --json --out OUT` from the workspace root,
/// with `DTN_ROBOT_BIN` set to `robot`.
fn demo_execute(planner: &Path, robot: &Path, out: &Path) -> Output {
    Command::new(planner)
        .current_dir(workspace_root())
        .env("DTN_ROBOT_BIN", robot)
        .args(["demo", "--example", "ugv-red-blue", "--execute", "--json", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn demo_execute_plans_drives_the_simulated_robot_and_reports_it() {
    let Some((planner, robot)) = bins() else { return };
    let out = std::env::temp_dir().join(format!("dtn-demo-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = demo_execute(&planner, &robot, &out);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "exit {:?}\nstdout: {}\nstderr: {stderr}", run.status, String::from_utf8_lossy(&run.stdout));
    let v = last_json(&run.stdout);
    assert_eq!(v["ok"], true, "{v}");
    let e = &v["execution"];
    assert_eq!(e["end_state"], "reached", "{e}");
    let (rms, fin) = (e["tracking_rms_m"].as_f64().unwrap(), e["final_error_m"].as_f64().unwrap());
    println!("demo --execute: tracking RMS {rms:.3} m, final error {fin:.3} m, on {}", e["simulator"]);
    // Generous bounds (a simulated plant with lag and slip; debug build on a small machine):
    // the follower's own figures live in robot-runtime's tests.
    assert!(rms < 0.10 && fin < 0.20, "{e}");
    for f in ["plan.json", "plan.bin", "trajectory.csv", "report.json", "executed.csv", "executed_vs_plan.png"] {
        assert!(out.join(f).is_file(), "{f} missing in {}", out.display());
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["execution"]["end_state"], "reached", "report.json: {}", report["execution"]);
    let executed = std::fs::read_to_string(out.join("executed.csv")).unwrap();
    assert!(executed.starts_with("t,x,y,yaw\n") && executed.lines().count() > 50, "{}", &executed[..executed.len().min(200)]);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn demo_execute_without_the_robot_runtime_is_exit_8_and_keeps_the_plan() {
    let Some((planner, _)) = bins() else { return };
    let out = std::env::temp_dir().join(format!("dtn-demo-cli-norobot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let missing = out.join("no-such-dtn-robot");
    let run = demo_execute(&planner, &missing, &out);
    assert_eq!(run.status.code(), Some(8), "stderr: {}", String::from_utf8_lossy(&run.stderr));
    let v = last_json(&run.stdout);
    assert_eq!(v["ok"], false, "{v}");
    let msg = v["error"].as_str().unwrap();
    assert!(msg.contains("dtn-robot"), "the error names what is missing: {msg}");
    // Planning finished before the execution failed: its plan is whole and loads.
    let plan = host_planner::link::plan_file::PlanFile::load(&out.join("plan.json")).unwrap();
    assert!(plan.to_plan("plan.json").is_ok());
    let _ = std::fs::remove_dir_all(&out);
}
