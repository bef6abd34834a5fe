//! Extraction on footage built unlike the examples and the detector's training set: the CI slice
//! of the unseen-style clips (`tests/fixtures/unseen-clips/`, made by
//! `host-planner/scripts/unseen/make_clips.py --ci`: Mesa OpenGL renders at 640×352, real-size
//! robots, tape-measured robot files without outlines) — a Husky that an occluder hides for part
//! of a static shot, an A1 under an orbiting camera, and a Laikago under a dolly, re-encoded at
//! 100 kbit/s.
//!
//! With the shipped detector and crop tracking (the default), every clip must give a trajectory
//! (no extraction error; the dream check may still reject a clip, and that is reported, not
//! failed), crops must have found the robot in most frames, and the ground fit's ATE, final error
//! and start-heading error must stay within the bounds below (1.5× what was measured when they
//! were set; see `host-planner/VIDEO_AND_DETECTION.md`).
//!
//! Needs ffmpeg, ONNX Runtime and the shipped model: without them it prints "SKIPPED: ..." and
//! passes, unless the environment variable CI is set.
//!
//! `cargo test -p host-planner --release --test unseen_clips -- --nocapture`

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::cancel::CancelToken;
use host_planner::detect::{onnxruntime_available, DetectorConfig, SHIPPED_MODEL};
use host_planner::pipeline::{extract, resolve_model, DetectionSource, ExtractRequest, PipelineError};
use host_planner::trajectory::TrajectoryConfig;

fn clips_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join("fixtures").join("unseen-clips")
}

/// `(ATE, final, |start yaw error|)` of the ground fit, the crop frames and the report's notes.
struct Row {
    ate_m: f64,
    final_m: f64,
    start_yaw_err_rad: f64,
    crop_frames: usize,
    frames: usize,
    rejected: Option<String>,
}

fn run(case: &Path, model: &Path) -> Row {
    let camera_file = case.join("camera.toml");
    let robot_file = case.join("robot.toml");
    let camera = hw_config::CameraConfig::load(&camera_file).unwrap();
    let robot = hw_config::RobotConfig::load(&robot_file).unwrap();
    let out = std::env::temp_dir().join(format!("dtn-unseen-{}-{}", case.file_name().unwrap().to_string_lossy(), std::process::id()));
    let cancel = CancelToken::new();
    let mut progress = |_: &str, _: u64, _: u64| {};
    let truth = case.join("truth.csv");
    let result = extract(ExtractRequest {
        video: &case.join("video.mp4"),
        camera_file: &camera_file,
        camera: &camera,
        robot_file: &robot_file,
        robot: &robot,
        detections: DetectionSource::Model(DetectorConfig::new(model)),
        trajectory: TrajectoryConfig::default(),
        camera_motion: Default::default(),
        out: &out,
        ground_truth: Some(&truth),
        annotate_video: false,
        record_mcap: false,
        requested_speed_m_s: None,
        goal_tolerance_m: 0.05,
        plan_id: 1,
        created_unix_ms: 0,
        dreamed: None,
        expect: Default::default(),
        judge: None,
        cancel: &cancel,
        progress: &mut progress,
    });
    let rejected = match &result {
        Ok(_) => None,
        Err(PipelineError::DreamRejected { verification, .. }) => Some(verification.summary()),
        Err(e) => panic!("{}: extraction failed: {e}", case.display()),
    };
    // report.json is written either way (a rejected plan goes under rejected/).
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    let truth_yaw0: f64 = std::fs::read_to_string(&truth).unwrap().lines().nth(1).unwrap().split(',').nth(4).unwrap().parse().unwrap();
    let g = &report["ground_truth"];
    let start_yaw = report["path"]["start"]["yaw_rad"].as_f64().unwrap();
    Row {
        ate_m: g["ate_rmse_m"].as_f64().unwrap(),
        final_m: g["final_position_error_m"].as_f64().unwrap(),
        start_yaw_err_rad: host_planner::geometry::ground_pose::wrap_angle(start_yaw - truth_yaw0).abs(),
        crop_frames: report["detection"]["search"]["crop_frames"].as_u64().unwrap() as usize,
        frames: report["video"]["frames"].as_u64().unwrap() as usize,
        rejected,
    }
}

#[test]
fn unseen_clips_give_a_trajectory_within_bounds() {
    if !host_planner::video::ffmpeg_available() {
        assert!(!ci::ci(), "ffmpeg is required in CI (apt-get install ffmpeg)");
        println!("SKIPPED: ffmpeg not installed (apt-get install ffmpeg)");
        return;
    }
    let model = resolve_model(Path::new(SHIPPED_MODEL));
    if !(model.exists() && onnxruntime_available()) {
        assert!(!ci::ci(), "{} or ONNX Runtime missing (CI is set; pip install onnxruntime==1.31.1)", model.display());
        println!("SKIPPED: {} or ONNX Runtime missing (pip install onnxruntime==1.31.1)", model.display());
        return;
    }
    // (clip, ATE bound, final bound, start-yaw bound), m and rad: 1.5x what was measured on
    // 24 Dec 2026 (ATE 0.070 / 0.033 / 0.061 m, final 0.050 / 0.037 / 0.067 m); the start yaw
    // about 1.5x the 25 Dec figures (0.158 / 0.131 / 0.017 rad, with the motion's curve pinned to
    // the first 5 frames' mean; 0.37 / 0.20 / 0.13 before), at least 0.1 rad.
    let cases = [
        ("husky-occluded-tiles", 0.105, 0.075, 0.25),
        ("a1-orbit-grass", 0.05, 0.056, 0.20),
        ("laikago-dolly-concrete-lowbr", 0.09, 0.10, 0.10),
    ];
    let mut failures = Vec::new();
    println!("{:<30} {:>8} {:>8} {:>10} {:>6}  dream check", "clip", "ATE", "final", "yaw0 err", "crops");
    for (name, ate, fin, yaw) in cases {
        let case = clips_dir().join(name);
        assert!(case.join("video.mp4").is_file(), "{} missing (make_clips.py --ci)", case.display());
        let r = run(&case, &model);
        println!(
            "{name:<30} {:>7.3}m {:>7.3}m {:>9.3}r {:>3}/{}  {}",
            r.ate_m,
            r.final_m,
            r.start_yaw_err_rad,
            r.crop_frames,
            r.frames,
            r.rejected.as_deref().unwrap_or("passed")
        );
        if !(r.ate_m <= ate && r.final_m <= fin && r.start_yaw_err_rad <= yaw) {
            failures.push(format!("{name}: ATE {:.3} (≤ {ate}), final {:.3} (≤ {fin}), start yaw {:.3} (≤ {yaw})", r.ate_m, r.final_m, r.start_yaw_err_rad));
        }
        if r.crop_frames * 2 < r.frames {
            failures.push(format!("{name}: the crop found the robot in only {} of {} frames", r.crop_frames, r.frames));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
