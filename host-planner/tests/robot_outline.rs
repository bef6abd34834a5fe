//! The shipped example robots' convex outlines (`body.outline_m`, made from the pybullet models'
//! meshes by `scripts/examples/robot_outline.py`) against the rendered truth: at each example's
//! true pose, the outline's image box must match the robot's box in the render (its
//! segmentation mask, `scene.json`), and do so far better than the body box's corners. A wrong
//! frame, scale or axis in an outline fails here.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::path::PathBuf;

use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::{BodyBox, GroundPose};
use host_planner::geometry::plan_frame::GroundPlane;

fn example(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples").join(name)
}

#[test]
fn example_outlines_match_the_rendered_robot() {
    for name in ["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"] {
        let dir = example(name);
        let camera_cfg = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
        let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json")).unwrap()).unwrap();
        let r = &truth["robot"];
        let pose = GroundPose { x_m: r["x_m"].as_f64().unwrap(), y_m: r["y_m"].as_f64().unwrap(), yaw_rad: r["yaw_rad"].as_f64().unwrap() };
        // The mask's box (x0, y0 inclusive, x1, y1 exclusive), compared as edges the way
        // `robot_outline.py --check` does.
        let mask: Vec<f64> = r["bbox_px"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let camera = Camera::from_config(&camera_cfg);
        let plan = GroundPlane::from_config(&camera_cfg).unwrap();
        let outline = BodyBox::from(&robot.body);
        assert!(outline.outline.as_ref().is_some_and(|o| o.len() == 40), "{name}: the robot file has no 40-point outline");
        let cuboid = BodyBox { outline: None, ..outline.clone() };
        let err = |b: &BodyBox| {
            let ib = b.image_box(&camera, &plan, &pose).unwrap();
            [ib.u_min_px, ib.v_min_px, ib.u_max_px, ib.v_max_px].iter().zip(&mask).map(|(a, m)| (a - m).abs()).fold(0.0, f64::max)
        };
        let (e_outline, e_box) = (err(&outline), err(&cuboid));
        println!("{name}: largest edge error outline {e_outline:.2} px, body box {e_box:.2} px");
        assert!(e_outline < 2.0, "{name}: the outline's box is {e_outline:.2} px off the rendered robot's");
        assert!(e_box > 2.0 * e_outline, "{name}: body box {e_box:.2} px against outline {e_outline:.2} px");
    }
}
