//! The extraction pipeline end to end on a synthetic video (a frame folder: a textured ground
//! plane and a dark body box driving an arc, seen by a static camera), with the boxes from a CSV:
//! every output is written and consistent; and the bad inputs — robot never found, a camera that
//! does not match the video, a robot file of the wrong kind — are clear errors that leave no plan.
//!
//! `annotated.mp4` needs ffmpeg: without it that check prints "SKIPPED: ..." (and fails when the
//! environment variable CI is set).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::cancel::CancelToken;
use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::{BodyBox, GroundPose};
use host_planner::geometry::plan_frame::GroundPlane;
use host_planner::link::plan_file::PlanFile;
use host_planner::pipeline::{exit_code, extract, DetectionSource, ExtractRequest, PipelineError};
use host_planner::trajectory::{TrajectoryConfig, TrajectoryError};
use shared_types::planner_to_robot::{PlannerMessage, KIND_PLAN};
use shared_types::wire::Message;

const W: u32 = 640;
const H: u32 = 352;
const FRAMES: usize = 24;

const CAMERA_TOML: &str = "[image]\nwidth = 640\nheight = 352\n\n[intrinsics]\nfx = 502.5\nfy = 502.5\ncx = 320.0\ncy = 176.0\ndistortion = [0.0, 0.0, 0.0, 0.0, 0.0]\n\n[mount]\nheight_m = 1.6\npitch_deg = 35.0\nroll_deg = 0.0\n";

fn hash(ix: i64, iy: i64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (iy as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    h ^= h >> 31;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn texture(x: f64, y: f64) -> f64 {
    let cell = 0.08;
    let (gx, gy) = (x / cell, y / cell);
    let (ix, iy) = (gx.floor() as i64, gy.floor() as i64);
    let (fx, fy) = (gx - gx.floor(), gy - gy.floor());
    let (a, b, c, d) = (hash(ix, iy), hash(ix + 1, iy), hash(ix, iy + 1), hash(ix + 1, iy + 1));
    60.0 + 150.0 * ((a + fx * (b - a)) + fy * ((c + fx * (d - c)) - (a + fx * (b - a))))
}

struct Fixture {
    dir: PathBuf,
    truth: Vec<GroundPose>,
}

/// Writes the frames, camera.toml, robot.toml (the shipped ugv-odrive with a known body box),
/// boxes.csv and truth.csv into a fresh folder.
fn fixture(name: &str) -> Fixture {
    let dir = std::env::temp_dir().join(format!("dtn-pipeline-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    std::fs::write(dir.join("camera.toml"), CAMERA_TOML).unwrap();
    let robot = hw_config::profiles::ROBOT_UGV_ODRIVE;
    std::fs::write(dir.join("robot.toml"), robot).unwrap();
    let cfg = hw_config::RobotConfig::from_toml_str(robot, "robot.toml").unwrap();
    let body = BodyBox::from(&cfg.body);
    let cam = Camera::pinhole(W, H, 502.5, 502.5, 320.0, 176.0);
    let plan = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
    let (mut boxes, mut truth_csv, mut truth) = (String::from("frame,x0,y0,x1,y1\n"), String::from("frame,t,x,y,yaw\n"), Vec::new());
    for k in 0..FRAMES {
        let s = k as f64 / (FRAMES - 1) as f64;
        let pose = GroundPose { x_m: 2.0 + 1.0 * s, y_m: 0.3 * s * s, yaw_rad: (0.6 * s).atan2(1.0) };
        let b = body.image_box(&cam, &plan, &pose).unwrap();
        let mut rgb = vec![0u8; (W * H * 3) as usize];
        let o = plan.plan_from_camera.translation.vector;
        for v in 0..H {
            for u in 0..W {
                let ray = nalgebra::Vector3::new((f64::from(u) - 320.0) / 502.5, (f64::from(v) - 176.0) / 502.5, 1.0);
                let d = plan.plan_from_camera.rotation * ray;
                let mut val = if d.z < -1e-6 {
                    let g = o + d * (-o.z / d.z);
                    texture(g.x, g.y)
                } else {
                    210.0
                };
                if f64::from(u) >= b.u_min_px && f64::from(u) <= b.u_max_px && f64::from(v) >= b.v_min_px && f64::from(v) <= b.v_max_px {
                    val = 30.0;
                }
                let i = ((v * W + u) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&[val as u8, val as u8, (val * 0.9) as u8]);
            }
        }
        image::save_buffer(dir.join("frames").join(format!("{k:06}.png")), &rgb, W, H, image::ExtendedColorType::Rgb8).unwrap();
        boxes.push_str(&format!("{k},{:.2},{:.2},{:.2},{:.2}\n", b.u_min_px, b.v_min_px, b.u_max_px, b.v_max_px));
        truth_csv.push_str(&format!("{k},{:.4},{:.6},{:.6},{:.6}\n", k as f64 / 16.0, pose.x_m, pose.y_m, pose.yaw_rad));
        truth.push(pose);
    }
    std::fs::write(dir.join("boxes.csv"), boxes).unwrap();
    std::fs::write(dir.join("truth.csv"), truth_csv).unwrap();
    Fixture { dir, truth }
}

fn run(dir: &Path, camera_file: &Path, robot_file: &Path, boxes: &Path, out: &Path, annotate: bool) -> Result<host_planner::pipeline::ExtractOutcome, PipelineError> {
    let camera = hw_config::CameraConfig::load(camera_file).unwrap();
    let robot = hw_config::RobotConfig::load(robot_file).unwrap();
    let cancel = CancelToken::new();
    let mut progress = |_: &str, _: u64, _: u64| {};
    let truth = dir.join("truth.csv");
    extract(ExtractRequest {
        video: &dir.join("frames"),
        camera_file,
        camera: &camera,
        robot_file,
        robot: &robot,
        detections: DetectionSource::BoxesFile(boxes.to_path_buf()),
        trajectory: TrajectoryConfig::default(),
        camera_motion: Default::default(),
        out,
        ground_truth: Some(&truth),
        annotate_video: annotate,
        record_mcap: annotate,
        requested_speed_m_s: None,
        goal_tolerance_m: 0.05,
        plan_id: 7,
        created_unix_ms: 1_765_000_000_000,
        dreamed: None,
        expect: Default::default(),
        judge: None,
        cancel: &cancel,
        progress: &mut progress,
    })
}

fn no_plan_in(out: &Path) {
    assert!(!out.join("plan.json").exists() && !out.join("plan.bin").exists(), "a failed run must not leave a plan in {}", out.display());
    if out.exists() {
        for e in std::fs::read_dir(out).unwrap() {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(!n.starts_with(".dreamtonav-partial"), "staging folder {n} left behind");
        }
    }
}

#[test]
fn extract_writes_every_output_and_the_plan_matches_the_truth() {
    let fx = fixture("ok");
    let out = fx.dir.join("out");
    let ffmpeg = host_planner::video::ffmpeg_available();
    if !ffmpeg {
        assert!(!ci::ci(), "ffmpeg is required in CI (apt-get install ffmpeg)");
        println!("SKIPPED: annotated.mp4 (ffmpeg not installed); the other outputs are checked");
    }
    let o = run(&fx.dir, &fx.dir.join("camera.toml"), &fx.dir.join("robot.toml"), &fx.dir.join("boxes.csv"), &out, ffmpeg).unwrap();
    let mut names = vec!["plan.json", "plan.bin", "trajectory.csv", "overlay.png", "plot.png", "report.json"];
    if ffmpeg {
        names.push("annotated.mp4");
    }
    for n in &names {
        assert!(out.join(n).is_file(), "{n} missing");
    }
    // trajectory.csv: exact header, one row per frame.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("frame,t,x,y,yaw"));
    assert_eq!(lines.count(), FRAMES);
    // plan.json is a plan file `send` accepts, equal to the plan; plan.bin decodes to it.
    let pf = PlanFile::load(&out.join("plan.json")).unwrap();
    let mut back = pf.to_plan("plan.json").unwrap();
    back.created_unix_ms = o.plan.created_unix_ms; // not part of the plan file
    assert_eq!(back, o.plan);
    let bin = std::fs::read(out.join("plan.bin")).unwrap();
    assert_eq!(<PlannerMessage as Message>::decode_body(KIND_PLAN, &bin).unwrap(), PlannerMessage::Plan(o.plan.clone()));
    // Accuracy against the truth.
    let t = o.truth.unwrap();
    println!("synthetic static camera: ATE RMSE {:.4} m, final {:.4} m", t.ate_rmse_m, t.final_position_error_m);
    assert!(t.ate_rmse_m < 0.05 && t.final_position_error_m < 0.05, "{t:?}");
    let goal = o.plan.waypoints.last().unwrap();
    let end = fx.truth.last().unwrap();
    assert!((goal.x_m() - end.x_m).hypot(goal.y_m() - end.y_m) < 0.05);
    // report.json has the stage timings and the detection rate.
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["detection"]["detection_rate"], serde_json::json!(1.0));
    assert!(report["timings_s"]["stages"].as_array().unwrap().iter().any(|s| s["stage"] == "camera_motion"));
    assert!(report["camera_motion"]["camera_travel_m"].as_f64().unwrap() < 0.01, "static camera");
    let _ = std::fs::remove_dir_all(&fx.dir);
}

#[test]
fn bad_inputs_are_clear_errors_and_leave_no_plan() {
    let fx = fixture("bad");
    let (cam, robot, boxes) = (fx.dir.join("camera.toml"), fx.dir.join("robot.toml"), fx.dir.join("boxes.csv"));
    // A plan from an earlier run in the folder must not survive a failed run.
    let out = fx.dir.join("out-never");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("plan.json"), "{}").unwrap();
    // 1. The robot is never found.
    let empty = fx.dir.join("empty.csv");
    std::fs::write(&empty, "frame,x0,y0,x1,y1\n").unwrap();
    let e = run(&fx.dir, &cam, &robot, &empty, &out, false).unwrap_err();
    assert!(matches!(e, PipelineError::Trajectory { source: TrajectoryError::RobotNeverFound { frames: FRAMES }, .. }), "{e}");
    assert_eq!(e.exit_code(), exit_code::EXTRACTION_FAILED);
    assert!(e.to_string().contains("not found in any of the 24 frames"), "{e}");
    no_plan_in(&out);
    // 2. A camera file for another resolution.
    let out = fx.dir.join("out-camera");
    let wrong = fx.dir.join("camera-1280.toml");
    std::fs::write(&wrong, CAMERA_TOML.replace("width = 640", "width = 1280").replace("height = 352", "height = 704")).unwrap();
    let e = run(&fx.dir, &wrong, &robot, &boxes, &out, false).unwrap_err();
    assert!(matches!(e, PipelineError::CameraMismatch { camera_width: 1280, video_width: 640, .. }), "{e}");
    assert_eq!(e.exit_code(), exit_code::BAD_INPUT);
    assert!(e.to_string().contains("1280x704") && e.to_string().contains("640x352"), "{e}");
    no_plan_in(&out);
    // 3. A quadruped's robot file for a video of a UGV.
    let out = fx.dir.join("out-kind");
    let go1 = fx.dir.join("go1.toml");
    std::fs::write(&go1, hw_config::profiles::ROBOT_GO1).unwrap();
    let ugv_boxes = fx.dir.join("boxes-ugv.csv");
    let text = std::fs::read_to_string(&boxes).unwrap();
    let mut with_class = String::from("frame,x0,y0,x1,y1,class\n");
    for l in text.lines().skip(1) {
        with_class.push_str(&format!("{l},ugv\n"));
    }
    std::fs::write(&ugv_boxes, with_class).unwrap();
    let e = run(&fx.dir, &cam, &go1, &ugv_boxes, &out, false).unwrap_err();
    assert!(matches!(&e, PipelineError::WrongRobotKind { found, frames: FRAMES, .. } if found == "ugv"), "{e}");
    assert_eq!(e.exit_code(), exit_code::BAD_INPUT);
    no_plan_in(&out);
    let _ = std::fs::remove_dir_all(&fx.dir);
}
