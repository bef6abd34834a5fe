//! The built-in dreamer on every shipped example: the planned motion is collision-free with at
//! least the robot's half width to every object of the rendered truth, stays within the robot's
//! limits and stops in front of the target; the video decodes to 93 frames of 1280x704 and the
//! ground truth has a row per frame.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::dream::builtin::{BuiltinDreamer, BuiltinDreamerConfig, Degradation};
use host_planner::offline::motion::timing::{plan_motion, MotionConfig};
use host_planner::dream::{DreamRequest, Dreamer};
use host_planner::geometry::{Camera, GroundPlane};
use host_planner::offline::body_box_px;
use host_planner::refine::builtin::{BuiltinRefiner, BuiltinRefinerConfig, KnownRobotPose};
use host_planner::refine::{CancelToken, ObjectRole, RefineRequest, RefinedTask, Refiner};
use host_planner::offline::scene::{find_objects, ObstacleShape, SegmentConfig};

const SCENES: [&str; 3] = ["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"];

fn examples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples")
}

fn truth(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json")).unwrap()).unwrap()
}

fn truth_footprints(t: &serde_json::Value) -> Vec<(String, ObstacleShape)> {
    t["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            let c = [o["x_m"].as_f64().unwrap(), o["y_m"].as_f64().unwrap()];
            let f = o["footprint_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect::<Vec<_>>();
            let fp = if o["shape"] == "cylinder" {
                ObstacleShape::Disc { centre: c, radius_m: f[0] / 2.0 }
            } else {
                ObstacleShape::Rect { centre: c, half_depth_m: f[0] / 2.0, half_width_m: f[1] / 2.0, yaw_rad: o["yaw_rad"].as_f64().unwrap() }
            };
            (o["label"].as_str().unwrap().to_string(), fp)
        })
        .collect()
}

fn refine(dir: &Path, command: &str) -> RefinedTask {
    let t = truth(dir);
    let pose = KnownRobotPose {
        x_m: t["robot"]["x_m"].as_f64().unwrap(),
        y_m: t["robot"]["y_m"].as_f64().unwrap(),
        yaw_rad: t["robot"]["yaw_rad"].as_f64().unwrap(),
        source: dir.join("scene.json").display().to_string(),
    };
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/robot-yolo11n.onnx");
    let r = BuiltinRefiner::new(BuiltinRefinerConfig {
        detector: Some(host_planner::detect::DetectorConfig::new(model)),
        robot_fallback: Some(pose),
        ..BuiltinRefinerConfig::default()
    });
    let camera = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
    let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
    let bytes = std::fs::read(dir.join("scene.png")).unwrap();
    let cancel = CancelToken::new();
    r.refine(&RefineRequest { scene_path: &dir.join("scene.png"), scene_bytes: &bytes, command, robot: &robot, camera: &camera, cancel: &cancel }).unwrap()
}

fn commands(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("commands.txt"))
        .unwrap()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(String::from)
        .collect()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

#[test]
fn every_example_motion_is_collision_free_within_limits_and_stops_at_the_target() {
    for scene in SCENES {
        let dir = examples().join(scene);
        let t = truth(&dir);
        let cam_cfg = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
        let camera = Camera::from_config(&cam_cfg);
        let plan_frame = GroundPlane::from_config(&cam_cfg).unwrap();
        let img = image::open(dir.join("scene.png")).unwrap().to_rgb8();
        let truth_objects = truth_footprints(&t);
        let half_w = robot.body.width_m / 2.0;
        for cmd in commands(&dir) {
            let task = refine(&dir, &cmd);
            let rg = task.grounding.iter().find(|g| g.role == ObjectRole::Robot).unwrap();
            let b = rg.object.bbox_px.unwrap();
            let seg = SegmentConfig { exclude_px: vec![[b[0] - 6.0, b[1] - 6.0, b[2] + 6.0, b[3] + 6.0]], ..SegmentConfig::default() };
            let objects: Vec<_> = find_objects(&img, &camera, &plan_frame, &seg).into_iter().filter(|o| truth_objects.iter().any(|(l, _)| *l == o.label)).collect();
            let start = rg.object.ground_m.unwrap();
            let started = std::time::Instant::now();
            let m = plan_motion(&task, &objects, &camera, &plan_frame, &robot, start, 0.0, &MotionConfig::default()).unwrap();
            let plan_ms = started.elapsed().as_secs_f64() * 1000.0;
            assert_eq!(m.frames.len(), 93);
            // Clearance against the rendered truth, not only the planner's own estimate.
            for p in &m.trajectory {
                for (label, fp) in &truth_objects {
                    let d = fp.distance([p.x, p.y]);
                    assert!(d >= half_w, "{scene} \"{cmd}\": {d:.3} m from the {label} at t = {:.2} s (half width {half_w})", p.t);
                }
            }
            // Within the robot's limits, frame to frame.
            for w in m.trajectory.windows(2) {
                let dt = w[1].t - w[0].t;
                let v = (w[1].x - w[0].x).hypot(w[1].y - w[0].y) / dt;
                let om = wrap(w[1].yaw - w[0].yaw).abs() / dt;
                assert!(v <= robot.limits.max_linear_m_s + 1e-6, "{scene} \"{cmd}\": {v} m/s");
                assert!(om <= robot.limits.max_angular_rad_s + 1e-6, "{scene} \"{cmd}\": {om} rad/s");
            }
            // Heading along the motion: no sideways driving for a differential drive; a quadruped's
            // sideways speed within its max_lateral_m_s.
            for w in m.trajectory.windows(2) {
                let (dx, dy) = (w[1].x - w[0].x, w[1].y - w[0].y);
                let lateral = (-dx * w[0].yaw.sin() + dy * w[0].yaw.cos()).abs();
                match robot.kind {
                    hw_config::robot::RobotKind::DiffDrive if dx.hypot(dy) > 0.005 => {
                        assert!(lateral / dx.hypot(dy) < 0.35, "{scene} \"{cmd}\": sideways motion {}", lateral / dx.hypot(dy));
                    }
                    hw_config::robot::RobotKind::Quadruped => {
                        let vmax = robot.limits.max_lateral_m_s.unwrap_or(0.0);
                        assert!(lateral / (w[1].t - w[0].t) <= vmax + 1e-6, "{scene} \"{cmd}\": lateral {lateral}");
                    }
                    _ => {}
                }
            }

            // Stops the asked distance in front of the target (robot front to target surface).
            let target = task.target.as_ref().unwrap();
            let (_, fp) = truth_objects.iter().find(|(l, _)| *l == target.label).unwrap();
            let end = m.trajectory.last().unwrap();
            let gap = fp.distance([end.x, end.y]) - robot.body.length_m / 2.0;
            let stop = task.stop_distance_m.unwrap();
            assert!((gap - stop).abs() < 0.1, "{scene} \"{cmd}\": stopped {gap:.3} m from the {}, asked {stop}", target.label);
            println!("{scene} \"{cmd}\": planned in {plan_ms:.0} ms, {} poses, {:.2} s at {:?} m/s, gap {gap:.2} m, in video: {}", m.trajectory.len(), end.t, task.speed_m_s, m.completes_in_video);
            if !cmd.contains("slowly") {
                assert!(m.completes_in_video, "{scene} \"{cmd}\": the motion does not fit the 93-frame dream");
            }
        }
    }
}

#[test]
fn the_dream_video_decodes_to_93_frames_of_1280x704_with_its_ground_truth() {
    if !host_planner::video::ffmpeg_available() {
        if ci::ci() {
            panic!("CI is set but ffmpeg/ffprobe are missing (apt-get install ffmpeg)");
        }
        println!("SKIPPED: ffmpeg/ffprobe not found (apt-get install ffmpeg)");
        return;
    }
    for (scene, degraded) in [("ugv-red-blue", false), ("quadruped-obstacles", true)] {
        let dir = examples().join(scene);
        let cmd = commands(&dir).remove(0);
        let task = refine(&dir, &cmd);
        let out = std::env::temp_dir().join(format!("dtn-builtin-dream-{scene}-{}", std::process::id()));
        let camera = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
        let cancel = CancelToken::new();
        let cfg = if degraded {
            BuiltinDreamerConfig { drift_px: 4.0, degradation: Some(Degradation::default()), ..BuiltinDreamerConfig::default() }
        } else {
            BuiltinDreamerConfig::default()
        };
        let req = DreamRequest { scene_path: &dir.join("scene.png"), task: &task, camera: &camera, robot: &robot, seed: 7, out_dir: &out, cancel: &cancel };
        let started = std::time::Instant::now();
        let dream = BuiltinDreamer::new(cfg).dream(&req).unwrap();
        let took = started.elapsed().as_secs_f64();
        println!("{scene} (degraded: {degraded}): dream in {took:.1} s, {:.0} ms per frame (this build's profile)", took * 1000.0 / 93.0);
        assert_eq!((dream.width, dream.height, dream.frame_count, dream.fps), (1280, 704, 93, 16.0));
        assert_eq!(dream.backend, "builtin");
        assert!(dream.model.contains("classical stand-in for Cosmos"));
        assert_eq!((dream.transform.scale_x, dream.transform.crop_x_px), (1.0, 0));
        let info = host_planner::video::probe(&dream.video).unwrap();
        assert_eq!((info.width, info.height, info.frame_count), (1280, 704, 93));
        let mut frames = 0;
        let mut first = None;
        let mut last = None;
        for f in host_planner::video::open(&dream.video).unwrap() {
            let f = f.unwrap();
            assert_eq!((f.width, f.height), (1280, 704));
            if first.is_none() {
                first = Some(f.clone());
            }
            last = Some(f);
            frames += 1;
        }
        assert_eq!(frames, 93);
        // The first frame shows the scene as captured (robot re-composited where it stood).
        let scene_img = image::open(dir.join("scene.png")).unwrap().to_rgb8();
        let f0 = first.unwrap();
        let mad = f0.data.iter().zip(scene_img.as_raw()).map(|(a, b)| f64::from((i16::from(*a) - i16::from(*b)).unsigned_abs())).sum::<f64>() / f0.data.len() as f64;
        assert!(mad < if degraded { 8.0 } else { 3.0 }, "{scene}: first frame differs from the scene by {mad} levels on average");
        let gt = std::fs::read_to_string(dream.ground_truth.as_ref().unwrap()).unwrap();
        let mut lines = gt.lines();
        assert_eq!(lines.next(), Some("frame,t,x,y,yaw"));
        let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
        assert_eq!(rows.len(), 93);
        assert!((rows[92][1] - 92.0 / 16.0).abs() < 1e-9);
        let moved = (rows[92][2] - rows[0][2]).hypot(rows[92][3] - rows[0][3]);
        assert!(moved > 1.0, "{scene}: the robot moved only {moved} m");
        assert_eq!(out.join("camera_drift.csv").exists(), degraded);
        // The robot is drawn where the ground truth says: the yellow Husky leaves its start box
        // and fills the box of its final pose.
        if scene == "ugv-red-blue" {
            let cam = Camera::from_config(&camera);
            let pf = GroundPlane::from_config(&camera).unwrap();
            let yellow = |f: &host_planner::video::Frame, b: [f64; 4]| {
                let (mut n, mut hit) = (0, 0);
                for y in b[1].max(0.0) as u32..b[3].min(703.0) as u32 {
                    for x in b[0].max(0.0) as u32..b[2].min(1279.0) as u32 {
                        let (h, sat, v) = host_planner::offline::scene::hsv(f.pixel(x, y).unwrap());
                        n += 1;
                        hit += usize::from((40.0..70.0).contains(&h) && sat > 0.45 && v > 0.3);
                    }
                }
                hit as f64 / n.max(1) as f64
            };
            let start_box = body_box_px(&cam, &pf, &robot, rows[0][2], rows[0][3], rows[0][4]).unwrap();
            let end_box = body_box_px(&cam, &pf, &robot, rows[92][2], rows[92][3], rows[92][4]).unwrap();
            let last = last.unwrap();
            let f0 = host_planner::video::read_image(dir.join("scene.png")).unwrap();
            let (a, b, c) = (yellow(&f0, start_box), yellow(&last, start_box), yellow(&last, end_box));
            println!("yellow fraction: start box {a:.2} → {b:.2} at the end; end box {c:.2}");
            assert!(a > 0.2 && b < 0.02 && c > 0.2, "start {a}, start at the end {b}, end {c}");
        }
        std::fs::remove_dir_all(&out).unwrap();
    }
}
