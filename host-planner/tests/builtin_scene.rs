//! The colour segmentation finds every object of the shipped example scenes, with the right
//! colour and shape, and places it on the ground within a few centimetres of the rendered truth.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use host_planner::geometry::{Camera, GroundPlane};
use host_planner::offline::scene::{find_objects, SegmentConfig};

fn examples() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("examples")
}

#[test]
fn segmentation_matches_the_rendered_truth_on_every_example() {
    for scene in ["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"] {
        let dir = examples().join(scene);
        let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("scene.json")).unwrap()).unwrap();
        let cam_cfg = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let camera = Camera::from_config(&cam_cfg);
        let plan = GroundPlane::from_config(&cam_cfg).unwrap();
        let img = image::open(dir.join("scene.png")).unwrap().to_rgb8();
        let rb = truth["robot"]["bbox_px"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect::<Vec<_>>();
        let cfg = SegmentConfig { exclude_px: vec![[rb[0] - 4.0, rb[1] - 4.0, rb[2] + 4.0, rb[3] + 4.0]], ..SegmentConfig::default() };
        let found = find_objects(&img, &camera, &plan, &cfg);
        let objects = truth["objects"].as_array().unwrap();
        for o in &found {
            println!("{scene}: {} at {:?} flat {:.2} h {:.2} area {}", o.label, o.footprint.centre(), o.blob.flat_bottom_fraction(), o.height_m, o.blob.area_px);
        }
        assert_eq!(found.len(), objects.len(), "{scene}: {:?}", found.iter().map(|o| &o.label).collect::<Vec<_>>());
        for t in objects {
            let label = t["label"].as_str().unwrap();
            let o = found.iter().find(|o| o.label == label).unwrap_or_else(|| panic!("{scene}: {label} not found"));
            let (x, y) = (t["x_m"].as_f64().unwrap(), t["y_m"].as_f64().unwrap());
            let c = o.footprint.centre();
            let err = (c[0] - x).hypot(c[1] - y);
            println!("{scene}: {label} error {err:.3} m, height {:.2} vs {}", o.height_m, t["height_m"]);
            assert!(err < 0.08, "{scene}: {label} at {c:?}, truth ({x}, {y})");
            assert!((o.height_m - t["height_m"].as_f64().unwrap()).abs() < 0.1, "{scene}: {label} height {}", o.height_m);
        }
    }
}
