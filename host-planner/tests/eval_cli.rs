//! `dreamtonav eval` end to end on one trial of one of the paper's scenarios (CI's slice of the
//! full table): the table, the trial grid and eval.json are produced, the trial ran the whole
//! chain on the real runtime, and a broken scenario file is a clear error (exit 3) naming the
//! field. `dreamtonav execute` runs a plan file on a simulated robot.
//!
//! Needs ONNX Runtime, ffmpeg and the `dtn-robot` binary (`cargo test --workspace` builds it):
//! without them the test prints "SKIPPED: ..." and passes, unless CI is set.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};
use std::process::Command;

fn paper(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("eval").join("paper").join(name)
}

fn missing() -> Option<String> {
    if let Err(e) = host_planner::detect::runtime::find_onnxruntime(None) {
        return Some(e.to_string());
    }
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        return Some("ffmpeg is not installed".into());
    }
    host_planner::execute::find_dtn_robot().err().map(|e| e.to_string())
}

#[test]
fn one_trial_produces_the_table_and_a_broken_scenario_is_named() {
    if let Some(why) = missing() {
        assert!(!ci::ci(), "{why}");
        println!("SKIPPED: {why}");
        return;
    }
    let bin = host_planner::execute::find_dtn_robot().unwrap();
    let out = std::env::temp_dir().join(format!("dtn-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .env("DTN_ROBOT_BIN", &bin)
        .args(["eval", "--no-video", "--trials-per-scenario", "1", "--scenarios"])
        .arg(paper("quadruped-course"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    println!("{stdout}");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(table.contains("| quadruped-course |") && table.contains("| overall |") && table.contains("23/30"), "{table}");
    assert!(out.join("grid.png").is_file());
    // The eval's review page: the table and the trial grid, each trial linking to its own page.
    let page = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(page.contains("\"kind\":\"eval\"") && page.contains("\"name\":\"quadruped-course\""), "the table's rows are on the page");
    assert!(page.contains("\"plan_path\":[["), "the trial grid's paths are on the page");
    assert!(!page.contains("src=\"http") && !page.contains("href=\"http"), "nothing from the network");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    let t = &v["trials"][0];
    println!("EVAL-FIGURE quadruped-course trial 0: {t}");
    // The chain ran to the simulated robot (whatever its verdict, it is recorded).
    assert!(t["end_state"].is_string() || t["failed_stage"].is_string(), "{t}");
    assert!(t["success"].is_boolean());
    // A scenario whose target names no object: exit 3, the file and field named.
    let bad = out.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    for f in ["scene.png", "camera.toml", "robot.toml"] {
        std::fs::copy(paper("quadruped-course").join(f), bad.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(paper("quadruped-course").join("scenario.toml")).unwrap();
    std::fs::write(bad.join("scenario.toml"), text.replace("target = \"red box\"", "target = \"blue box\"")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav")).args(["eval", "--scenarios"]).arg(&bad).arg("--out").arg(out.join("o2")).output().unwrap();
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("goal.target") && err.contains("scenario.toml"), "{err}");
    // execute: the trial's plan on the simulated robot again.
    let plan = out.join("quadruped-course").join("trial-0").join("plan.json");
    if plan.is_file() {
        // With --start (the scenario's true start), the executed path begins there.
        let scenario = hw_config::scenario::Scenario::load(paper("quadruped-course").join("scenario.toml")).unwrap();
        let st = scenario.robot_start;
        let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
            .env("DTN_ROBOT_BIN", &bin)
            .args(["execute", "--plan"])
            .arg(&plan)
            .arg("--robot")
            .arg(paper("quadruped-course").join("robot.toml"))
            .arg("--start")
            .arg(format!("{},{},{}", st.x_m, st.y_m, st.yaw_rad))
            .arg("--out")
            .arg(out.join("exec"))
            .output()
            .unwrap();
        println!("{}", String::from_utf8_lossy(&o.stdout));
        let csv = std::fs::read_to_string(out.join("exec").join("executed.csv")).unwrap_or_else(|e| panic!("executed.csv: {e}; {}", String::from_utf8_lossy(&o.stderr)));
        let first: Vec<f64> = csv.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        assert!((first[1] - st.x_m).hypot(first[2] - st.y_m) < 0.02, "executed.csv starts at {first:?}, --start was {st:?}");
        // A malformed --start is refused by the argument parser.
        let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav")).args(["execute", "--plan"]).arg(&plan).args(["--robot", "r.toml", "--start", "1,2", "--out"]).arg(out.join("x")).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stderr).contains("X_M,Y_M,YAW_RAD"));
    }
    let _ = std::fs::remove_dir_all(&out);
}
