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
    for f in ["plan.json", "plan.bin", "trajectory.csv", "report.json", "report.html", "executed.csv", "executed_vs_plan.png"] {
        assert!(out.join(f).is_file(), "{f} missing in {}", out.display());
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["execution"]["end_state"], "reached", "report.json: {}", report["execution"]);
    check_report_html(&out, &report);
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

/// The demo's report.html: self-contained (nothing loaded from the network), a few hundred KB at
/// most, and carrying this run's plan, checks and execution.
fn check_report_html(out: &Path, report: &serde_json::Value) {
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    println!("report.html: {} bytes (annotated.mp4 beside it: {} bytes)", html.len(), std::fs::metadata(out.join("annotated.mp4")).map_or(0, |m| m.len()));
    assert!(html.len() < 400_000, "report.html is {} bytes", html.len());
    let lower = html.to_ascii_lowercase();
    for attr in ["src=", "href=", "url(", "@import"] {
        for (i, _) in lower.match_indices(attr) {
            let after = lower[i + attr.len()..].trim_start_matches(['"', '\'', ' ']);
            assert!(!after.starts_with("http:") && !after.starts_with("https:") && !after.starts_with("//"), "report.html loads from the network: {}", &html[i..(i + 80).min(html.len())]);
        }
    }
    assert!(lower.contains("src: d.video") || html.contains("\"video\":\"annotated.mp4\""), "the video is referenced beside the page");
    assert!(html.contains("data:image/png;base64,"), "the scene is embedded");
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    assert!(html.contains(&format!("\"plan_id\":{}", plan["plan_id"])), "the page carries the plan");
    let waypoints = plan["waypoints"].as_array().unwrap();
    let last = &waypoints[waypoints.len() - 1];
    assert!(html.contains(&format!("\"x_m\":{}", last["x_m"])), "the page carries the plan's waypoints");
    assert!(html.contains("\"check\":\"coverage\""), "the dream checks are on the page");
    assert!(html.contains(&format!("\"end_state\":\"{}\"", report["execution"]["end_state"].as_str().unwrap())), "and the execution");
}
