//! The detector through OpenVINO (`ExecutionProvider::OpenVino`): a clear error without the
//! library, and the same detections as ONNX Runtime on the same models — the hand-built fixture
//! models (exact boxes, dynamic input sizes, a change of frame size) and the shipped model on the
//! rendered scenes (FP32 within 0.05 px of ONNX Runtime; BF16 the same robot, IoU ≥ 0.9).
//!
//! Tests that need ONNX Runtime (it reads the model's metadata) and OpenVINO print
//! `SKIPPED: ...` and pass when one is missing, except under CI (`CI` set, and not empty, `0` or `false`), where it is a failure.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::io::Write;
use std::path::PathBuf;

use host_planner::detect::openvino::{openvino_available, PIP_PACKAGE as OPENVINO_PIP};
use host_planner::detect::{onnxruntime_available, Detection, DetectError, Detector, DetectorConfig, ExecutionProvider, PIP_PACKAGE};
use host_planner::video::{read_image, Frame};

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn fixture(name: &str) -> PathBuf {
    crate_dir().join("tests").join("fixtures").join(name)
}

fn in_ci() -> bool {
    ci::ci()
}

fn need_runtimes(test: &str) -> bool {
    let missing: Vec<String> = [
        (!onnxruntime_available()).then(|| format!("ONNX Runtime (pip install {PIP_PACKAGE})")),
        (!openvino_available()).then(|| format!("OpenVINO (pip install {OPENVINO_PIP})")),
    ]
    .into_iter()
    .flatten()
    .collect();
    if missing.is_empty() {
        return true;
    }
    let reason = format!("{test}: not found: {}", missing.join(", "));
    assert!(!in_ci(), "{reason} (CI is set, so this is a failure)");
    let _ = writeln!(std::io::stderr(), "SKIPPED: {reason}");
    false
}

fn openvino(model: PathBuf, bf16: bool) -> DetectorConfig {
    let mut cfg = DetectorConfig::new(model);
    cfg.execution_provider = ExecutionProvider::OpenVino { bf16 };
    cfg
}

fn assert_same(what: &str, ort: &[Detection], ov: &[Detection], tol_px: f32, tol_score: f32) {
    assert_eq!(ort.len(), ov.len(), "{what}: ONNX Runtime {ort:?}\nOpenVINO {ov:?}");
    for (a, b) in ort.iter().zip(ov) {
        assert_eq!(a.class_name, b.class_name, "{what}");
        assert!((a.score - b.score).abs() <= tol_score, "{what}: scores {} vs {}", a.score, b.score);
        for (x, y) in [(a.bbox.x0, b.bbox.x0), (a.bbox.y0, b.bbox.y0), (a.bbox.x1, b.bbox.x1), (a.bbox.y1, b.bbox.y1)] {
            assert!((x - y).abs() <= tol_px, "{what}: boxes {:?} vs {:?}", a.bbox, b.bbox);
        }
    }
}

#[test]
fn a_missing_openvino_library_says_how_to_install_it() {
    let mut cfg = openvino(fixture("yolo-raw-layout.onnx"), false);
    cfg.openvino = Some(PathBuf::from("/nonexistent/libopenvino_c.so.2650"));
    let err = Detector::new(&cfg).unwrap_err();
    assert!(matches!(err, DetectError::OpenVinoMissing { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("pip install openvino==2026.5.0") && msg.contains("/nonexistent/libopenvino_c.so.2650"), "{msg}");
}

#[test]
fn provider_names_parse() {
    assert_eq!(ExecutionProvider::parse("openvino").unwrap(), ExecutionProvider::OpenVino { bf16: false });
    assert_eq!(ExecutionProvider::parse("OpenVINO-BF16").unwrap(), ExecutionProvider::OpenVino { bf16: true });
    let err = ExecutionProvider::parse("openvino:1").unwrap_err();
    assert!(err.to_string().contains("openvino-bf16"), "{err}");
}

#[test]
fn fixture_models_give_onnxruntimes_boxes() {
    if !need_runtimes("fixture_models_give_onnxruntimes_boxes") {
        return;
    }
    for (model, frames) in [
        ("yolo-raw-layout.onnx", vec![Frame::filled(0, 640, 480, [10, 20, 30])]),
        ("yolo-nms-layout.onnx", vec![Frame::filled(0, 640, 480, [10, 20, 30])]),
        // Dynamic sizes: 1280x704 runs as 320x192, then a 640x480 frame makes OpenVINO recompile
        // for 320x256, then back.
        (
            "yolo-nms-dynamic.onnx",
            vec![Frame::filled(0, 1280, 704, [90, 90, 90]), Frame::filled(1, 640, 480, [0, 0, 0]), Frame::filled(2, 1280, 704, [5, 5, 5])],
        ),
    ] {
        let mut ort = Detector::new(&DetectorConfig::new(fixture(model))).unwrap();
        let mut ov = Detector::new(&openvino(fixture(model), false)).unwrap();
        assert_eq!(ov.class_names(), ort.class_names());
        assert_eq!((ov.input_size(), ov.dynamic_size()), (ort.input_size(), ort.dynamic_size()));
        for f in &frames {
            let a = ort.detect(f).unwrap();
            assert!(!a.is_empty(), "{model}: the fixture always has boxes");
            let b = ov.detect(f).unwrap();
            assert_same(&format!("{model} frame {}", f.index), &a, &b, 1e-3, 1e-5);
        }
    }
}

#[test]
fn the_shipped_model_finds_the_same_robots() {
    if !need_runtimes("the_shipped_model_finds_the_same_robots") {
        return;
    }
    let model = crate_dir().join("models").join("robot-yolo11n.onnx");
    let mut ort = Detector::new(&DetectorConfig::new(&model)).unwrap();
    let mut f32_ = Detector::new(&openvino(model.clone(), false)).unwrap();
    let mut bf16 = Detector::new(&openvino(model, true)).unwrap();
    let mut scenes: Vec<PathBuf> =
        ["scene-husky.png", "scene-racecar.png", "scene-a1.png", "scene-laikago.png"].iter().map(|n| fixture(n)).collect();
    scenes.extend(["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"].iter().map(|e| crate_dir().join("examples").join(e).join("scene.png")));
    for png in &scenes {
        let frame = read_image(png).unwrap();
        let a = ort.detect(&frame).unwrap();
        assert!(!a.is_empty(), "{}: ONNX Runtime finds nothing", png.display());
        // FP32: the same detections; only the kernels' rounding differs.
        let b = f32_.detect(&frame).unwrap();
        let confident = |d: &[Detection]| d.iter().filter(|d| d.score > 0.3).cloned().collect::<Vec<_>>();
        assert_same(&png.display().to_string(), &confident(&a), &confident(&b), 0.05, 1e-3);
        // BF16: the same best robot.
        let c = bf16.detect(&frame).unwrap();
        let (best_a, best_c) = (&a[0], c.first().unwrap_or_else(|| panic!("{}: BF16 finds nothing", png.display())));
        assert_eq!(best_a.class_name, best_c.class_name, "{}", png.display());
        let iou = best_a.bbox.iou(&best_c.bbox);
        assert!(iou >= 0.9, "{}: BF16 box {:?} vs {:?} (IoU {iou:.3})", png.display(), best_c.bbox, best_a.bbox);
    }
}
