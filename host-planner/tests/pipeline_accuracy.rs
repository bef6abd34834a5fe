//! Accuracy of the whole extraction on rendered videos with ground truth
//! (`host-planner/assets/eval/`, made by `host-planner/benches/pipeline/render_eval.py`: pybullet
//! renders of a Husky-type UGV and an A1 quadruped, static and moving camera, 93 frames,
//! 1280×704, 16 fps, H.264). Prints a table of both pose methods side by side — the paper's
//! IPPE on the box corners and the ground-constrained fit — and asserts bounds for the ground
//! fit, for both robot kinds:
//! - with the renderer's boxes (its segmentation, `boxes.csv`: everything after detection),
//!   ATE RMSE ≤ 0.02 m and final position error ≤ 0.03 m. The robot files give the robots'
//!   convex outlines (`body.outline_m`, from the models' meshes by
//!   `scripts/examples/robot_outline.py`, not fitted to these videos); with the body box alone
//!   the same fit gave ATE 0.013–0.030 m, and before the A1's feet rectangle it placed the A1
//!   ~10 cm too far;
//! - with the shipped detector (when it and ONNX Runtime are present; under CI their absence is
//!   a failure), the bounds: ATE ≤ 0.05 m with a static camera, ≤ 0.08 m with a moving
//!   one, final ≤ 0.05 m.
//!
//! Needs ffmpeg to decode: without it the test prints "SKIPPED: ..." and passes, unless the
//! environment variable CI is set.
//!
//! The camera centre recovered by [`host_planner::camera_motion`] must stay within 2 cm of the
//! renderer's in every frame.
//!
//! `cargo test -p host-planner --release --test pipeline_accuracy -- --nocapture`

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::cancel::CancelToken;
use host_planner::detect::{onnxruntime_available, DetectorConfig, SHIPPED_MODEL};
use host_planner::geometry::ground_pose::BodyBox;
use host_planner::pipeline::{extract, read_truth_csv, resolve_model, DetectionSource, ExtractOutcome, ExtractRequest};
use host_planner::trajectory::{compare_with_truth, extract_trajectory, PoseMethod, TrajectoryConfig, TruthErrors};

fn eval_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join("eval")
}

fn run(case: &Path, detections: DetectionSource) -> ExtractOutcome {
    let camera_file = case.join("camera.toml");
    let robot_file = case.join("robot.toml");
    let camera = hw_config::CameraConfig::load(&camera_file).unwrap();
    let robot = hw_config::RobotConfig::load(&robot_file).unwrap();
    let out = std::env::temp_dir().join(format!("dtn-accuracy-{}-{}", case.file_name().unwrap().to_string_lossy(), std::process::id()));
    let cancel = CancelToken::new();
    let mut progress = |_: &str, _: u64, _: u64| {};
    let truth = case.join("truth.csv");
    let o = extract(ExtractRequest {
        video: &case.join("video.mp4"),
        camera_file: &camera_file,
        camera: &camera,
        robot_file: &robot_file,
        robot: &robot,
        detections,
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
    })
    .unwrap_or_else(|e| panic!("{}: {e}", case.display()));
    let _ = std::fs::remove_dir_all(&out);
    o
}

fn ippe_errors(case: &Path, o: &ExtractOutcome) -> Option<TruthErrors> {
    let robot = hw_config::RobotConfig::load(case.join("robot.toml")).unwrap();
    let cfg = TrajectoryConfig { method: PoseMethod::IppeBbox, ..TrajectoryConfig::default() };
    let tr = extract_trajectory(&o.observations, &o.camera_poses, &o.camera, &BodyBox::from(&robot.body), &cfg).ok()?;
    compare_with_truth(&tr.points, &read_truth_csv(&case.join("truth.csv")).unwrap())
}

fn camera_error_m(case: &Path, o: &ExtractOutcome) -> f64 {
    let text = std::fs::read_to_string(case.join("camera_truth.csv")).unwrap();
    let mut worst: f64 = 0.0;
    for (line, pose) in text.lines().skip(1).zip(&o.camera_poses) {
        let v: Vec<f64> = line.split(',').map(|s| s.parse().unwrap()).collect();
        let c = pose.camera_position();
        worst = worst.max(((c.x - v[1]).powi(2) + (c.y - v[2]).powi(2) + (c.z - v[3]).powi(2)).sqrt());
    }
    worst
}

#[test]
fn rendered_videos_meet_the_accuracy_bounds() {
    if !host_planner::video::ffmpeg_available() {
        assert!(!ci::ci(), "ffmpeg is required in CI (apt-get install ffmpeg)");
        println!("SKIPPED: ffmpeg not installed (apt-get install ffmpeg); the rendered MP4s cannot be decoded");
        return;
    }
    let model = resolve_model(Path::new(SHIPPED_MODEL));
    let detector = model.exists() && onnxruntime_available();
    if !detector {
        // The detector rows are asserted too: in CI a missing model or runtime is a failure.
        assert!(!ci::ci(), "{} or ONNX Runtime missing (CI is set; pip install onnxruntime==1.31.1)", model.display());
        println!("SKIPPED: detector rows ({} or ONNX Runtime missing); rows below use the renderer's boxes", model.display());
    }
    println!("{:<11} {:<7} {:<10} {:<11} {:>9} {:>9} {:>9} {:>11}", "video", "camera", "boxes", "method", "ATE RMSE", "final", "max", "camera err");
    // (case, moving camera); bounds in metres.
    let cases = [("ugv-static", false), ("ugv-dolly", true), ("a1-static", false), ("a1-orbit", true)];
    let mut failures = Vec::new();
    for (name, moving) in cases {
        let case = eval_dir().join(name);
        assert!(case.join("video.mp4").is_file(), "{} missing (render it with benches/pipeline/render_eval.py)", case.display());
        let mut sources = vec![("renderer", DetectionSource::BoxesFile(case.join("boxes.csv")))];
        if detector {
            sources.push(("detector", DetectionSource::Model(DetectorConfig::new(&model))));
        }
        for (src_name, src) in sources {
            let o = run(&case, src);
            let cam_err = camera_error_m(&case, &o);
            let gf = o.truth.unwrap();
            let ippe = ippe_errors(&case, &o);
            let cam = if moving { "moving" } else { "static" };
            for (method, e) in [("ippe-bbox", ippe), ("ground-fit", Some(gf))] {
                match e {
                    Some(e) => println!("{name:<11} {cam:<7} {src_name:<10} {method:<11} {:>8.3}m {:>8.3}m {:>8.3}m {:>10.3}m", e.ate_rmse_m, e.final_position_error_m, e.max_error_m, cam_err),
                    None => println!("{name:<11} {cam:<7} {src_name:<10} {method:<11} {:>9}", "failed"),
                }
            }
            let (ate_bound, final_bound) = match src_name {
                "renderer" => (0.02, 0.03),
                _ if moving => (0.08, 0.05),
                _ => (0.05, 0.05),
            };
            if gf.ate_rmse_m.is_nan() || gf.ate_rmse_m > ate_bound || gf.final_position_error_m > final_bound {
                failures.push(format!(
                    "{name} ({src_name} boxes): ground fit ATE {:.3} m (bound {ate_bound}), final {:.3} m (bound {final_bound})",
                    gf.ate_rmse_m, gf.final_position_error_m
                ));
            }
            if cam_err.is_nan() || cam_err > 0.02 {
                failures.push(format!("{name}: camera centre off by up to {cam_err:.3} m (bound 0.02 m)"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
