//! The built-in refiner grounds the right target for every command shipped with every example
//! scene, and a command naming an absent object fails with the clear error.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::detect::DetectorConfig;
use host_planner::refine::builtin::{BuiltinRefiner, BuiltinRefinerConfig, KnownRobotPose};
use host_planner::refine::{CancelToken, ObjectRole, RefineError, RefineRequest, RefinedTask, Refiner};

const SCENES: [&str; 3] = ["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"];

fn examples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples")
}

fn truth(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json")).unwrap()).unwrap()
}

fn known_pose(dir: &Path) -> KnownRobotPose {
    let p = KnownRobotPose::from_scene_json(&dir.join("scene.json")).unwrap();
    let t = truth(dir);
    assert_eq!((p.x_m, p.y_m, p.yaw_rad), (t["robot"]["x_m"].as_f64().unwrap(), t["robot"]["y_m"].as_f64().unwrap(), t["robot"]["yaw_rad"].as_f64().unwrap()));
    p
}

/// The refiner the offline default uses: the shipped detector, falling back to the known pose.
fn refiner(dir: &Path) -> BuiltinRefiner {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/robot-yolo11n.onnx");
    BuiltinRefiner::new(BuiltinRefinerConfig {
        detector: Some(DetectorConfig::new(model)),
        robot_fallback: Some(known_pose(dir)),
        ..BuiltinRefinerConfig::default()
    })
}

fn refine(dir: &Path, command: &str) -> Result<RefinedTask, RefineError> {
    let camera = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
    let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
    let bytes = std::fs::read(dir.join("scene.png")).unwrap();
    let cancel = CancelToken::new();
    let req = RefineRequest { scene_path: &dir.join("scene.png"), scene_bytes: &bytes, command, robot: &robot, camera: &camera, cancel: &cancel };
    refiner(dir).refine(&req)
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

#[test]
fn every_example_command_grounds_the_right_target() {
    for scene in SCENES {
        let dir = examples().join(scene);
        let t = truth(&dir);
        let objects = t["objects"].as_array().unwrap();
        let cmds = commands(&dir);
        assert!(cmds.len() >= 3, "{scene}: too few example commands");
        for cmd in cmds {
            // The expected target: the first object of the truth named in the command.
            let expected = objects
                .iter()
                .filter_map(|o| cmd.find(o["label"].as_str().unwrap()).map(|at| (at, o)))
                .min_by_key(|(at, _)| *at)
                .map(|(_, o)| o)
                .unwrap();
            let task = refine(&dir, &cmd).unwrap_or_else(|e| panic!("{scene}: \"{cmd}\": {e}"));
            println!("{scene}: \"{cmd}\" → {}", task.prompt);
            let target = task.target.as_ref().unwrap();
            assert_eq!(target.label, expected["label"].as_str().unwrap(), "{scene}: \"{cmd}\"");
            let g = target.ground_m.unwrap();
            let err = (g[0] - expected["x_m"].as_f64().unwrap()).hypot(g[1] - expected["y_m"].as_f64().unwrap());
            assert!(err < 0.08, "{scene}: target {g:?} is {err} m from the truth");
            // Grounding lists the robot, the target once, and every object.
            assert_eq!(task.grounding.iter().filter(|g| g.role == ObjectRole::Robot).count(), 1);
            assert_eq!(task.grounding.iter().filter(|g| g.role == ObjectRole::Target).count(), 1);
            assert_eq!(task.grounding.len(), objects.len() + 1);
            let speed = task.speed_m_s.unwrap();
            let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
            assert!(speed > 0.0 && speed <= robot.limits.max_linear_m_s);
            assert!(task.prompt.contains(&format!("in front of the {}", expected["label"].as_str().unwrap())), "{}", task.prompt);
            assert_eq!(task.provenance.backend, "builtin");
            assert!(task.provenance.model.contains("classical stand-in"));
        }
    }
}

#[test]
fn avoid_lists_and_speed_words_are_grounded() {
    let dir = examples().join("quadruped-obstacles");
    let task = refine(&dir, "walk to the red box and avoid the obstacles").unwrap();
    let mut avoid: Vec<_> = task.avoid.iter().map(|o| o.label.as_str()).collect();
    avoid.sort_unstable();
    assert_eq!(avoid, ["green cylinder", "purple box", "yellow cylinder"]);
    assert!(task.prompt.contains("to avoid the yellow cylinder"), "{}", task.prompt);
    let slow = refine(&dir, "walk slowly to the red box and stop 0.4 m before it").unwrap();
    assert_eq!((slow.speed_m_s, slow.stop_distance_m), (Some(0.25), Some(0.4)));
    let dir = examples().join("ugv-cylinder");
    let task = refine(&dir, "drive to the blue box and keep clear of the green cylinder").unwrap();
    assert_eq!(task.avoid.len(), 1);
    assert_eq!(task.avoid[0].label, "green cylinder");
}

#[test]
fn absent_objects_fail_with_what_was_found() {
    let dir = examples().join("ugv-red-blue");
    let e = refine(&dir, "drive to the green box").unwrap_err();
    assert_eq!(e.to_string(), "no green box found in the scene; found: red box, blue box");
    let e = refine(&dir, "go to the yellow one").unwrap_err();
    assert_eq!(e.to_string(), "no yellow object found in the scene; found: red box, blue box");
    let e = refine(&dir, "drive to the blue cylinder").unwrap_err();
    assert!(matches!(e, RefineError::NotGrounded { .. }), "{e}");
    let e = refine(&dir, "drive to the red box and avoid the purple cylinder").unwrap_err();
    assert_eq!(e.to_string(), "no purple cylinder found in the scene; found: red box, blue box");
    let e = refine(&dir, "go to the box").unwrap_err();
    assert!(e.to_string().contains("ambiguous"), "{e}");
}

#[test]
fn without_a_detector_the_default_falls_back_loudly_to_the_scene_metadata_and_only_then() {
    let dir = examples().join("ugv-red-blue");
    let camera = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
    let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
    let bytes = std::fs::read(dir.join("scene.png")).unwrap();
    let cancel = CancelToken::new();
    let missing = DetectorConfig::new(dir.join("no-such-model.onnx"));
    let req = RefineRequest { scene_path: &dir.join("scene.png"), scene_bytes: &bytes, command: "drive to the red box", robot: &robot, camera: &camera, cancel: &cancel };
    let r = BuiltinRefiner::new(BuiltinRefinerConfig { detector: Some(missing.clone()), ..BuiltinRefinerConfig::default() });
    let task = r.refine(&req).unwrap();
    let rob = task.grounding.iter().find(|g| g.role == ObjectRole::Robot).unwrap();
    assert!(rob.object.label.contains("NOT DETECTED"), "{}", rob.object.label);
    assert!(task.provenance.model.contains("WARNING"), "{}", task.provenance.model);
    assert_eq!(rob.object.ground_m, Some([1.6, 0.0]));
    // Not allowed to: a clear error naming the missing model.
    let r = BuiltinRefiner::new(BuiltinRefinerConfig { detector: Some(missing), fallback_to_scene_metadata: false, ..BuiltinRefinerConfig::default() });
    let e = r.refine(&req).unwrap_err();
    assert!(e.to_string().contains("no-such-model.onnx") && e.to_string().contains("cannot locate the robot"), "{e}");
}

#[test]
fn the_robot_is_detected_when_the_detector_can_run() {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/robot-yolo11n.onnx");
    let missing = if !model.is_file() {
        Some(format!("no shipped detector model at {}", model.display()))
    } else if !host_planner::detect::onnxruntime_available() {
        Some("ONNX Runtime not found (pip install onnxruntime==1.31.1)".to_string())
    } else {
        None
    };
    if let Some(reason) = missing {
        if ci::ci() {
            panic!("CI is set but the detector cannot run: {reason}");
        }
        println!("SKIPPED: {reason}");
        return;
    }
    for scene in SCENES {
        let dir = examples().join(scene);
        let camera = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
        let bytes = std::fs::read(dir.join("scene.png")).unwrap();
        let cancel = CancelToken::new();
        // Each scene's own first example command (not every scene has the same objects).
        let commands = std::fs::read_to_string(dir.join("commands.txt")).unwrap();
        let command = commands.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#')).unwrap();
        let req = RefineRequest { scene_path: &dir, scene_bytes: &bytes, command, robot: &robot, camera: &camera, cancel: &cancel };
        let r = BuiltinRefiner::new(BuiltinRefinerConfig { detector: Some(DetectorConfig::new(&model)), robot_fallback: None, fallback_to_scene_metadata: false, ..BuiltinRefinerConfig::default() });
        let task = r.refine(&req).unwrap();
        let rob = task.grounding.iter().find(|g| g.role == ObjectRole::Robot).unwrap();
        assert!(!rob.object.label.contains("NOT DETECTED"));
        let g = rob.object.ground_m.unwrap();
        let t = truth(&dir);
        let err = (g[0] - t["robot"]["x_m"].as_f64().unwrap()).hypot(g[1] - t["robot"]["y_m"].as_f64().unwrap());
        assert!(err < 0.15, "{scene}: robot at {g:?}, {err} m from the truth");
    }
}
