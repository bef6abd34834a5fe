//! The detector through ONNX Runtime: loading errors, both output layouts from tiny fixture
//! models, and the shipped model on rendered scenes.
//!
//! Tests that need the ONNX Runtime library print `SKIPPED: ...` and pass when it is missing,
//! except under CI (`CI` set, and not empty, `0` or `false`), where a missing library is a failure.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::io::Write;
use std::path::{Path, PathBuf};

use host_planner::detect::{onnxruntime_available, DetectError, Detector, DetectorConfig, ExecutionProvider, PIP_PACKAGE};
use host_planner::video::{read_image, Frame};

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixture(name: &str) -> PathBuf {
    crate_dir().join("tests").join("fixtures").join(name)
}

fn shipped_model() -> PathBuf {
    crate_dir().join("models").join("robot-yolo11n.onnx")
}

fn in_ci() -> bool {
    ci::ci()
}

/// True when ONNX Runtime is there; otherwise prints SKIPPED (and fails under CI).
fn need_onnxruntime(test: &str) -> bool {
    if onnxruntime_available() {
        return true;
    }
    let reason = format!("{test}: ONNX Runtime library not found; install it with `pip install {PIP_PACKAGE}`");
    assert!(!in_ci(), "{reason} (CI is set, so this is a failure)");
    let _ = writeln!(std::io::stderr(), "SKIPPED: {reason}");
    false
}

#[test]
fn missing_model_is_a_clear_error() {
    let cfg = DetectorConfig::new("/nonexistent/robot.onnx");
    let err = Detector::new(&cfg).unwrap_err();
    assert_eq!(err, DetectError::ModelNotFound { path: PathBuf::from("/nonexistent/robot.onnx") });
    let msg = err.to_string();
    assert!(msg.contains("/nonexistent/robot.onnx") && msg.contains("robot-yolo11n.onnx"), "{msg}");
}

#[test]
fn missing_onnxruntime_says_how_to_install_it() {
    let mut cfg = DetectorConfig::new(fixture("yolo-nms-layout.onnx"));
    cfg.onnxruntime = Some(PathBuf::from("/nonexistent/libonnxruntime.so.1.31.1"));
    let err = Detector::new(&cfg).unwrap_err();
    assert!(matches!(err, DetectError::OnnxRuntimeMissing { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("pip install onnxruntime==1.31.1"), "{msg}");
    assert!(msg.contains("/nonexistent/libonnxruntime.so.1.31.1"), "{msg}");
}

#[test]
fn bad_thresholds_are_refused() {
    let mut cfg = DetectorConfig::new(fixture("yolo-nms-layout.onnx"));
    cfg.confidence = 1.5;
    assert!(matches!(Detector::new(&cfg), Err(DetectError::BadConfig { ref field, .. }) if field == "confidence"));
}

#[test]
fn nms_layout_model_through_onnxruntime() {
    if !need_onnxruntime("nms_layout_model_through_onnxruntime") {
        return;
    }
    let mut det = Detector::new(&DetectorConfig::new(fixture("yolo-nms-layout.onnx"))).unwrap();
    assert_eq!(det.class_names(), &["ugv".to_string(), "quadruped".to_string()]);
    assert_eq!(det.input_size(), (320, 320));
    assert!(!det.dynamic_size());
    // 640x480 frame: scale 0.5, pad top 40. Row 0 (100,120)-(180,200) -> (200,160)-(360,320).
    let frame = Frame::filled(0, 640, 480, [10, 20, 30]);
    let d = det.detect(&frame).unwrap();
    assert_eq!(d.len(), 2, "{d:?}");
    assert_eq!(d[0].class_name, "ugv");
    assert!((d[0].score - 0.91).abs() < 1e-6);
    let b = d[0].bbox;
    for (got, want) in [(b.x0, 200.0), (b.y0, 160.0), (b.x1, 360.0), (b.y1, 320.0)] {
        assert!((got - want).abs() < 1e-3, "{b:?}");
    }
    assert_eq!(d[1].class_name, "quadruped");
    // A higher threshold drops the 0.40 box.
    let mut cfg = DetectorConfig::new(fixture("yolo-nms-layout.onnx"));
    cfg.confidence = 0.5;
    assert_eq!(Detector::new(&cfg).unwrap().detect(&frame).unwrap().len(), 1);
}

#[test]
fn dynamic_size_model_gets_the_minimal_rectangle() {
    if !need_onnxruntime("dynamic_size_model_gets_the_minimal_rectangle") {
        return;
    }
    // The fixture's boxes follow the input size it is given: a centred box, and one 10 px in from
    // the input's bottom-right corner.
    let mut det = Detector::new(&DetectorConfig::new(fixture("yolo-nms-dynamic.onnx"))).unwrap();
    assert!(det.dynamic_size());
    assert_eq!(det.input_size(), (320, 320));
    let lb = det.letterbox_for(1280, 704);
    assert_eq!((lb.input_w, lb.input_h, lb.pad_top), (320, 192, 8));
    let frame = Frame::filled(0, 1280, 704, [90, 90, 90]);
    let d = det.detect(&frame).unwrap();
    assert_eq!(d.len(), 2, "{d:?}");
    // Centred: (140, 86)-(180, 106) in the 320x192 input -> (560, 312)-(720, 392).
    let b = d[0].bbox;
    for (got, want) in [(b.x0, 560.0), (b.y0, 312.0), (b.x1, 720.0), (b.y1, 392.0)] {
        assert!((got - want).abs() < 1e-3, "{b:?}");
    }
    // Corner: (290, 162)-(310, 182) -> (1160, 616)-(1240, 696), inside the frame.
    let b = d[1].bbox;
    for (got, want) in [(b.x0, 1160.0), (b.y0, 616.0), (b.x1, 1240.0), (b.y1, 696.0)] {
        assert!((got - want).abs() < 1e-3, "{b:?}");
    }

    // square_input: the full 320x320 letterbox; the centred box still maps to the frame's
    // centre, the corner box now falls in the bottom padding and is dropped.
    let mut cfg = DetectorConfig::new(fixture("yolo-nms-dynamic.onnx"));
    cfg.square_input = true;
    let mut det = Detector::new(&cfg).unwrap();
    assert_eq!(det.letterbox_for(1280, 704).input_h, 320);
    let d = det.detect(&frame).unwrap();
    assert_eq!(d.len(), 1, "{d:?}");
    let b = d[0].bbox;
    assert!(((b.x0 + b.x1) / 2.0 - 640.0).abs() < 1e-3 && ((b.y0 + b.y1) / 2.0 - 352.0).abs() < 1e-3, "{b:?}");

    // A frame of another shape reuses the detector: 640x480 -> 320x256.
    let mut det = Detector::new(&DetectorConfig::new(fixture("yolo-nms-dynamic.onnx"))).unwrap();
    let d = det.detect(&Frame::filled(1, 640, 480, [0, 0, 0])).unwrap();
    assert_eq!(d.len(), 2, "{d:?}");
    let b = d[0].bbox;
    assert!(((b.x0 + b.x1) / 2.0 - 320.0).abs() < 1e-3 && ((b.y0 + b.y1) / 2.0 - 240.0).abs() < 1e-3, "{b:?}");
}

#[test]
fn raw_layout_model_through_onnxruntime() {
    if !need_onnxruntime("raw_layout_model_through_onnxruntime") {
        return;
    }
    let mut det = Detector::new(&DetectorConfig::new(fixture("yolo-raw-layout.onnx"))).unwrap();
    // 1280x704 frame: scale 0.25, pad top 72. Anchor 7: (140,150)-(180,170) in input px.
    let frame = Frame::filled(0, 1280, 704, [0, 0, 0]);
    let d = det.detect(&frame).unwrap();
    assert_eq!(d.len(), 2, "anchor 8 is suppressed by anchor 7: {d:?}");
    let b = d[0].bbox;
    assert_eq!(d[0].class_name, "ugv");
    for (got, want) in [(b.x0, 560.0), (b.y0, 312.0), (b.x1, 720.0), (b.y1, 392.0)] {
        assert!((got - want).abs() < 1e-3, "{b:?}");
    }
    assert_eq!(d[1].class_name, "quadruped");
    let t = det.last_times();
    assert!(t.inference > std::time::Duration::ZERO);
    // A frame whose buffer does not match its size is refused.
    let bad = Frame { index: 3, width: 10, height: 10, data: vec![0; 5] };
    assert!(matches!(det.detect(&bad), Err(DetectError::BadFrame { frame: 3, .. })));
}

#[test]
fn cuda_without_a_gpu_build_is_an_error_not_a_panic() {
    if !need_onnxruntime("cuda_without_a_gpu_build_is_an_error_not_a_panic") {
        return;
    }
    let mut cfg = DetectorConfig::new(fixture("yolo-raw-layout.onnx"));
    cfg.execution_provider = ExecutionProvider::Cuda { device_id: 0 };
    // The CPU wheel has no CUDA provider: creating the detector must fail cleanly. (With
    // onnxruntime-gpu and a GPU it succeeds, which is fine too.)
    match Detector::new(&cfg) {
        Ok(_) => {}
        Err(e) => assert!(matches!(e, DetectError::Runtime { .. }), "{e:?}"),
    }
}

/// The shipped example scenes (host-planner/examples/*/scene.png) with the robot's class and
/// box read from their `scene.json` truth.
fn example_scenes() -> Vec<(PathBuf, String, [f32; 4])> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(crate_dir().join("examples")) else { return out };
    let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    dirs.sort();
    for d in dirs {
        let (png, json) = (d.join("scene.png"), d.join("scene.json"));
        let Ok(text) = std::fs::read_to_string(&json) else { continue };
        if !png.is_file() {
            continue;
        }
        // Minimal reading of {"robot": {"detector_class": "ugv", ..., "bbox_px": [x0, y0, x1, y1]}}.
        let robot = &text[text.find("\"robot\"").unwrap()..];
        let cls = robot.split("\"detector_class\"").nth(1).unwrap().split('"').nth(1).unwrap().to_string();
        let nums = robot.split("\"bbox_px\"").nth(1).unwrap();
        let nums = &nums[nums.find('[').unwrap() + 1..nums.find(']').unwrap()];
        let v: Vec<f32> = nums.split(',').map(|s| s.trim().parse().unwrap()).collect();
        out.push((png, cls, [v[0], v[1], v[2], v[3]]));
    }
    out
}

/// `(file, expected class)` for the rendered scenes in tests/fixtures (see scripts/detector/make_fixtures.py).
const SCENES: &[(&str, &str)] = &[
    ("scene-husky.png", "ugv"),
    ("scene-racecar.png", "ugv"),
    ("scene-a1.png", "quadruped"),
    ("scene-laikago.png", "quadruped"),
];

fn expected_box(png: &Path) -> [f32; 4] {
    let txt = std::fs::read_to_string(png.with_extension("box.txt")).unwrap();
    let v: Vec<f32> = txt.split_whitespace().skip(1).map(|s| s.parse().unwrap()).collect();
    [v[0], v[1], v[2], v[3]]
}

#[test]
fn shipped_model_finds_the_robot_in_rendered_scenes() {
    if !need_onnxruntime("shipped_model_finds_the_robot_in_rendered_scenes") {
        return;
    }
    let model = shipped_model();
    assert!(model.is_file(), "{} is missing: it is committed with the crate", model.display());
    let mut det = Detector::new(&DetectorConfig::new(&model)).unwrap();
    assert_eq!(det.class_names(), &["ugv".to_string(), "quadruped".to_string()]);
    let mut scenes: Vec<(PathBuf, String, [f32; 4])> =
        SCENES.iter().map(|(n, c)| (fixture(n), c.to_string(), expected_box(&fixture(n)))).collect();
    let examples = example_scenes();
    assert!(!examples.is_empty(), "no example scenes under host-planner/examples");
    scenes.extend(examples);
    for (png, class, want) in &scenes {
        let name = png.display();
        let frame = read_image(png).unwrap();
        let gt = host_planner::detect::BoxXyxy { x0: want[0], y0: want[1], x1: want[2], y1: want[3] };
        let dets = det.detect(&frame).unwrap();
        let best = dets.iter().filter(|d| d.class_name == *class).max_by(|a, b| a.score.total_cmp(&b.score));
        let best = best.unwrap_or_else(|| panic!("{name}: no {class} found; detections: {dets:?}"));
        let iou = best.bbox.iou(&gt);
        assert!(iou >= 0.5, "{name}: best {class} box {:?} (score {:.2}) has IoU {iou:.2} with {gt:?}", best.bbox, best.score);
        // No confident detection of the other class on top of the robot.
        let wrong = dets.iter().any(|d| d.class_name != *class && d.score > 0.5 && d.bbox.iou(&gt) > 0.5);
        assert!(!wrong, "{name}: wrong class on the robot: {dets:?}");
    }
}

/// The shipped model's recorded held-out metrics meet the floor the data card claims, and the
/// file fits the size budget (a re-install of a weaker stage fails here).
#[test]
fn shipped_model_metrics_meet_the_floor() {
    let size = std::fs::metadata(shipped_model()).unwrap().len();
    assert!(size <= 12 * 1024 * 1024, "{} is {size} bytes (budget 12 MiB)", shipped_model().display());
    let path = crate_dir().join("models").join("robot-yolo11n.metrics.json");
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for class in ["ugv", "quadruped"] {
        let map50 = m["test_heldout_onnx"][class]["mAP50"].as_f64().unwrap_or_else(|| panic!("{}: no test_heldout_onnx.{class}.mAP50", path.display()));
        assert!(map50 >= 0.9, "{class}: held-out mAP50 {map50} < 0.9 ({})", path.display());
    }
    assert_eq!(m["imgsz"].as_u64(), Some(320));
}
