//! `run.mcap` read back by independent implementations: the Python `mcap` reader and
//! `mcap-ros2-support`'s CDR decoder (`scripts/crosscheck/read_mcap.py`) resolve every schema,
//! decode every message, and find the plan's Path equal to plan.json within 1 mm; and Rerun's own
//! MCAP importer (`scripts/crosscheck/rerun_import.py`, the `rerun-sdk` wheel's CLI) makes the
//! archetypes its viewer draws of it (images, pinholes, transforms, the plan's points).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod python_common;

use python_common::ci;

use std::path::Path;
use std::process::Command;

/// `dir/run.mcap` read back by `scripts/crosscheck/read_mcap.py` against `dir/plan.json`: its
/// JSON summary (message counts per topic, the plan check); the test fails if the readers refuse it.
fn read_back(py: &str, dir: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/crosscheck/read_mcap.py");
    let r = Command::new(py).arg(script).arg(dir.join("run.mcap")).arg(dir.join("plan.json")).output().unwrap();
    let text = String::from_utf8_lossy(&r.stdout);
    println!("{text}");
    assert!(r.status.success(), "the Python readers refused {}: {text} {}", dir.join("run.mcap").display(), String::from_utf8_lossy(&r.stderr));
    serde_json::from_str(text.trim()).unwrap()
}

/// `file` imported by Rerun (`scripts/crosscheck/rerun_import.py`): per entity, the archetypes;
/// the test fails if one the viewer needs is missing.
fn rerun_import(py: &str, file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/crosscheck/rerun_import.py");
    let r = Command::new(py).arg(script).arg(file).output().unwrap();
    let text = String::from_utf8_lossy(&r.stdout);
    println!("{text}");
    assert!(r.status.success(), "Rerun's importer did not make what its viewer draws of {}: {text} {}", file.display(), String::from_utf8_lossy(&r.stderr));
    serde_json::from_str(text.trim()).unwrap()
}

#[test]
fn run_mcap_decodes_with_the_python_readers_and_holds_the_plan() {
    let Some(py) = python_common::python_with("mcap, mcap_ros2") else { return };
    if host_planner::detect::runtime::find_onnxruntime(None).is_err() || Command::new("ffmpeg").arg("-version").output().is_err() {
        let why = "ONNX Runtime or ffmpeg is missing";
        assert!(!ci::ci(), "CI is set and {why}");
        println!("SKIPPED: {why}");
        return;
    }
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join("ugv-red-blue");
    let out = std::env::temp_dir().join(format!("dtn-run-mcap-{}", std::process::id()));
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .args(["plan", "--no-video", "--no-cache", "--prompt", "drive to the blue box", "--image"])
        .arg(d.join("scene.png"))
        .arg("--robot")
        .arg(d.join("robot.toml"))
        .arg("--camera")
        .arg(d.join("camera.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rec = &report["recording"];
    let mcap_s = report["timings_s"]["stages"].as_array().unwrap().iter().find(|s| s["stage"] == "mcap").map(|s| s["seconds"].as_f64().unwrap());
    println!("MCAP-FIGURE {} bytes, {} messages, written in {mcap_s:?} s of {} s (debug build)", rec["bytes"], rec["messages"], report["timings_s"]["total"]);
    let v = read_back(&py, &out);
    assert_eq!(v["counts"]["/dreamtonav/dream/compressed"], report["video"]["frames"]);
    assert_eq!(v["counts"]["/dreamtonav/scene/compressed"], 1, "the photo: {v}");
    // The photo's camera info is the camera file's, at the photo's own size.
    let cfg = hw_config::CameraConfig::load(d.join("camera.toml")).unwrap();
    let sc: Vec<f64> = v["scene_camera"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(v["scene_png_size"], serde_json::json!([cfg.image.width, cfg.image.height]), "{v}");
    let want = [f64::from(cfg.image.width), f64::from(cfg.image.height), cfg.intrinsics.fx, cfg.intrinsics.fy, cfg.intrinsics.cx, cfg.intrinsics.cy];
    assert!(sc.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{sc:?} against {want:?}");
    if let Some(py_rerun) = python_common::python_with("rerun") {
        let r = rerun_import(&py_rerun, &out.join("run.mcap"));
        assert!(r["entities"]["/dreamtonav/scene/compressed"].as_array().unwrap().iter().any(|a| a == "EncodedImage"), "{r}");
    }
    // `extract` of the plan's dream into `dir` with `flags`.
    let extract = |dir: &Path, flags: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
            .arg("extract")
            .args(flags)
            .arg("--video")
            .arg(out.join("dream").join("dream.mp4"))
            .arg("--robot")
            .arg(d.join("robot.toml"))
            .arg("--camera")
            .arg(d.join("camera.toml"))
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    // With annotated.mp4 (the default) the pictures come from that pass's decode instead: the
    // same frames, readable the same way.
    let out3 = out.join("annotated");
    extract(&out3, &[]);
    assert!(out3.join("annotated.mp4").is_file());
    let v3 = read_back(&py, &out3);
    assert_eq!(v3["counts"]["/dreamtonav/dream/compressed"], report["video"]["frames"], "{v3}");
    assert_eq!(v3["counts"]["/dreamtonav/detections"], v["counts"]["/dreamtonav/detections"], "{v3}");
    // --no-mcap leaves it out.
    let out2 = out.join("no-mcap");
    extract(&out2, &["--no-video", "--no-mcap"]);
    assert!(out2.join("plan.json").is_file() && !out2.join("run.mcap").exists());
    let _ = std::fs::remove_dir_all(&out);
}
