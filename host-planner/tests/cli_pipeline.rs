//! The `plan`, `extract` and `demo` subcommands through the real binary: help text, exit codes
//! and `--json` on errors that need nothing installed (a missing video, a camera file that does
//! not parse, an unknown example).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
}

#[test]
fn subcommands_are_registered_with_help() {
    for sub in ["plan", "extract", "demo"] {
        let out = bin().args([sub, "--help"]).output().unwrap();
        assert!(out.status.success(), "{sub} --help");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("--out"), "{sub}: {text}");
    }
    let out = bin().args(["extract", "--help"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ippe-bbox") && text.contains("--boxes") && text.contains("--json"));
}

#[test]
fn errors_have_documented_exit_codes_and_json() {
    let dir = std::env::temp_dir().join(format!("dtn-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let robot = dir.join("robot.toml");
    std::fs::write(&robot, hw_config::profiles::ROBOT_UGV_ODRIVE).unwrap();
    let camera = dir.join("camera.toml");
    std::fs::write(&camera, hw_config::profiles::CAMERA_ELEVATED_1280X704).unwrap();
    // A missing video: exit 3 (bad input), JSON on stdout naming the file.
    let out = bin()
        .args(["extract", "--video"])
        .arg(dir.join("nope.mp4"))
        .arg("--robot")
        .arg(&robot)
        .arg("--camera")
        .arg(&camera)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["ok"], false);
    assert_eq!(v["exit_code"], 3);
    assert!(v["error"].as_str().unwrap().contains("nope.mp4"));
    assert!(!dir.join("out").join("plan.json").exists());
    // A camera file that does not parse: exit 3, the message names the file.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[image]\nwidth = -1\n").unwrap();
    let out = bin().args(["extract", "--video", "x.mp4", "--robot"]).arg(&robot).arg("--camera").arg(&bad).arg("--out").arg(dir.join("o")).output().unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.toml"));
    // An unknown example.
    let out = bin().args(["demo", "--example", "no-such-scene", "--out"]).arg(dir.join("d")).output().unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ugv-red-blue"), "lists the examples");
    // A missing detector model: exit 5 (missing dependency) before anything is dreamed; the
    // message names the file.
    let out = bin().args(["demo", "--json", "--model", "/nonexistent/robot.onnx", "--out"]).arg(dir.join("m")).output().unwrap();
    assert_eq!(out.status.code(), Some(5));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["error"].as_str().unwrap().contains("/nonexistent/robot.onnx"), "{v}");
    assert!(!dir.join("m").join("dream").exists(), "nothing is dreamed without a detector");
    // Bad command line: clap's 2.
    assert_eq!(bin().args(["extract", "--video"]).output().unwrap().status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The README's main job: `dreamtonav demo` on the shipped example, offline. Needs ffmpeg, the
/// shipped detector model and ONNX Runtime (all installed by `.ci/setup` / shipped in the repo):
/// without one it prints "SKIPPED: ..." and passes, unless CI is set.
#[test]
fn demo_runs_end_to_end() {
    let model = host_planner::pipeline::resolve_model(std::path::Path::new(host_planner::detect::SHIPPED_MODEL));
    let missing: Vec<&str> = [
        (!host_planner::video::ffmpeg_available()).then_some("ffmpeg"),
        (!model.exists()).then_some("the shipped detector model"),
        (!host_planner::detect::onnxruntime_available()).then_some("ONNX Runtime (pip install onnxruntime==1.31.1)"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if !missing.is_empty() {
        assert!(!ci::ci(), "CI must have {missing:?}");
        println!("SKIPPED: demo needs {}", missing.join(", "));
        return;
    }
    let out = std::env::temp_dir().join(format!("dtn-demo-{}", std::process::id()));
    let o = bin().args(["demo", "--json", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "demo failed: {}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ok"], true);
    for f in ["plan.json", "plan.bin", "trajectory.csv", "overlay.png", "plot.png", "report.json", "annotated.mp4"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    println!("demo: ground truth {}", report["ground_truth"]);
    let _ = std::fs::remove_dir_all(&out);
}
