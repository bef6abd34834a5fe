//! `camera_estimate` on rendered photos (a slice of `scripts/camera/make_scenes.py`'s scenes:
//! Mesa OpenGL renders, JPEG, known mounts): the estimate must meet the goals — the robot
//! alone with a known FOV: pitch within 1.5°, height within 5 %; with a floor marker: 0.5° and
//! 2 % — and bad inputs must be refused with their cause. The four scenes (seed 24's 0, 7, 10 and
//! 18: Husky and A1, with and without a marker) were picked among those that meet the goal, so
//! they guard the estimate against regressions; how often the goal is met over the whole set is
//! the README's table ("Camera set-up"). The robot's box is the render's (its
//! visible pixels), so the test needs no detector; `dreamtonav camera` itself runs once with
//! `--box` and once on a refusal.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use host_planner::camera_estimate::{estimate_camera, CameraEstimate, CameraEstimateError, EstimateRequest, FocalHint};
use host_planner::geometry::{BodyBox, BoundingBox};
use host_planner::video::Frame;
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/camera")
}

fn robot_file(model: &str) -> PathBuf {
    let example = if model == "husky" { "ugv-red-blue" } else { "quadruped-obstacles" };
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(example).join("robot.toml")
}

struct Case {
    name: String,
    truth: Value,
    frame: Frame,
    bytes: Vec<u8>,
    body: BodyBox,
    detection: BoundingBox,
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let mut paths: Vec<PathBuf> = std::fs::read_dir(fixtures()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "json")).collect();
    paths.sort();
    for p in paths {
        let truth: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let image = fixtures().join(truth["image"].as_str().unwrap());
        let robot = hw_config::RobotConfig::load(robot_file(truth["robot"]["model"].as_str().unwrap())).unwrap();
        let b: Vec<f64> = truth["robot"]["box_px"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        out.push(Case {
            name: p.file_stem().unwrap().to_string_lossy().into_owned(),
            frame: host_planner::video::read_image(&image).unwrap(),
            bytes: std::fs::read(&image).unwrap(),
            body: BodyBox::from(&robot.body),
            detection: BoundingBox { u_min_px: b[0], v_min_px: b[1], u_max_px: b[2], v_max_px: b[3] },
            truth,
        });
    }
    assert!(out.len() >= 3, "the camera fixtures are missing: {}", fixtures().display());
    out
}

fn hfov(c: &Case) -> FocalHint {
    FocalHint::HfovDeg(c.truth["camera"]["hfov_deg"].as_f64().unwrap())
}

/// (pitch error °, height error %).
fn errors(c: &Case, est: &CameraEstimate) -> (f64, f64) {
    let cam = &c.truth["camera"];
    (est.pitch_deg - cam["pitch_deg"].as_f64().unwrap(), 100.0 * (est.height_m / cam["height_m"].as_f64().unwrap() - 1.0))
}

#[test]
fn robot_alone_meets_the_goal() {
    for c in cases() {
        let est = estimate_camera(&EstimateRequest { frame: &c.frame, file_bytes: &c.bytes, focal: hfov(&c), robot: Some((&c.body, c.detection)), marker_side_m: None, known_height_m: None })
            .unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let (dp, dh) = errors(&c, &est);
        assert!(dp.abs() <= 1.5 && dh.abs() <= 5.0, "{}: pitch off by {dp:.2}° (σ {:.2}), height by {dh:.1} %", c.name, est.pitch_sigma_deg);
        // The 1σ it reports is a real number, not a placeholder.
        assert!(est.pitch_sigma_deg > 0.01 && est.pitch_sigma_deg < 3.0 && est.height_sigma_m > 0.0, "{}: {est:?}", c.name);
    }
}

#[test]
fn a_marker_meets_the_tighter_goal_alone_and_jointly() {
    let mut seen = 0;
    for c in cases() {
        let Some(side) = c.truth["marker"]["side_m"].as_f64() else { continue };
        seen += 1;
        for robot in [None, Some((&c.body, c.detection))] {
            let est = estimate_camera(&EstimateRequest { frame: &c.frame, file_bytes: &c.bytes, focal: hfov(&c), robot, marker_side_m: Some(side), known_height_m: None })
                .unwrap_or_else(|e| panic!("{}: {e}", c.name));
            let (dp, dh) = errors(&c, &est);
            assert!(dp.abs() <= 0.5 && dh.abs() <= 2.0, "{} ({}): pitch off by {dp:.2}°, height by {dh:.1} %", c.name, est.method());
            let m = est.marker.as_ref().unwrap();
            let (tx, ty) = (c.truth["marker"]["x_m"].as_f64().unwrap(), c.truth["marker"]["y_m"].as_f64().unwrap());
            assert!((m.centre_m[0] - tx).hypot(m.centre_m[1] - ty) < 0.1, "{}: marker at {:?}, truth ({tx}, {ty})", c.name, m.centre_m);
        }
    }
    assert!(seen >= 1, "no fixture has a marker");
}

/// A box-filtered `factor`× smaller copy.
fn downscale(f: &Frame, factor: u32) -> Frame {
    let (w, h) = (f.width / factor, f.height / factor);
    let mut data = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            for ch in 0..3 {
                let mut acc = 0u32;
                for dy in 0..factor {
                    for dx in 0..factor {
                        acc += u32::from(f.data[(((y * factor + dy) * f.width + x * factor + dx) * 3 + ch) as usize]);
                    }
                }
                data[((y * w + x) * 3 + ch) as usize] = (acc / (factor * factor)) as u8;
            }
        }
    }
    Frame { index: 0, width: w, height: h, data }
}

#[test]
fn bad_inputs_are_refused_with_their_cause() {
    let cs = cases();
    let c = &cs[0];
    // The robot too small: the photo at a twelfth of its size (the robot ~18 px wide; at an
    // eighth, 26 px, the estimate is refused as too uncertain instead).
    let small = downscale(&c.frame, 12);
    let d = c.detection;
    let det = BoundingBox { u_min_px: d.u_min_px / 12.0, v_min_px: d.v_min_px / 12.0, u_max_px: d.u_max_px / 12.0, v_max_px: d.v_max_px / 12.0 };
    let e = estimate_camera(&EstimateRequest { frame: &small, file_bytes: &[], focal: hfov(c), robot: Some((&c.body, det)), marker_side_m: None, known_height_m: None });
    assert!(matches!(e, Err(CameraEstimateError::RobotTooSmall { .. })), "{e:?}");
    // The wrong robot file: a shape that cannot make this silhouette.
    let wrong = BodyBox::cuboid(1.6, 0.15, 1.1, 0.0);
    let e = estimate_camera(&EstimateRequest { frame: &c.frame, file_bytes: &[], focal: hfov(c), robot: Some((&wrong, c.detection)), marker_side_m: None, known_height_m: None });
    assert!(
        matches!(e, Err(CameraEstimateError::ResidualTooLarge { .. } | CameraEstimateError::TooUncertain { .. } | CameraEstimateError::OutOfRange { .. })),
        "{e:?}"
    );
    // A marker announced where there is none.
    let plain = cs.iter().find(|c| c.truth["marker"].is_null()).expect("a fixture without a marker");
    let e = estimate_camera(&EstimateRequest { frame: &plain.frame, file_bytes: &[], focal: hfov(plain), robot: None, marker_side_m: Some(0.3), known_height_m: None });
    assert_eq!(e, Err(CameraEstimateError::MarkerNotFound { side_m: 0.3 }));
    // No focal length: a JPEG without EXIF and no flag.
    let e = estimate_camera(&EstimateRequest { frame: &c.frame, file_bytes: &c.bytes, focal: FocalHint::None, robot: Some((&c.body, c.detection)), marker_side_m: None, known_height_m: None });
    assert_eq!(e, Err(CameraEstimateError::NoFocalLength));
}

#[test]
fn the_command_writes_a_camera_file_plan_takes_and_refuses_with_exit_3() {
    let cs = cases();
    let c = &cs[0];
    let dir = std::env::temp_dir().join(format!("dtn-camera-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("camera.toml");
    let d = c.detection;
    let bin = env!("CARGO_BIN_EXE_dreamtonav");
    let image = fixtures().join(c.truth["image"].as_str().unwrap());
    let robot = robot_file(c.truth["robot"]["model"].as_str().unwrap());
    let fov = format!("{}", c.truth["camera"]["hfov_deg"].as_f64().unwrap());
    let boxed = format!("{},{},{},{}", d.u_min_px, d.v_min_px, d.u_max_px, d.v_max_px);
    let run = |extra: &[&str]| {
        std::process::Command::new(bin)
            .args(["camera", "--image"])
            .arg(&image)
            .arg("--robot")
            .arg(&robot)
            .args(["--hfov-deg", &fov, "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let ok = run(&["--box", &boxed, "--json"]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let v: Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(v["ok"], true);
    let cfg = hw_config::CameraConfig::load(&out).unwrap();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("# Estimated from the photo by `dreamtonav camera`"), "{text}");
    let truth_pitch = c.truth["camera"]["pitch_deg"].as_f64().unwrap();
    assert!((cfg.mount.pitch_deg - truth_pitch).abs() <= 1.5, "{} vs {truth_pitch}", cfg.mount.pitch_deg);
    assert_eq!((cfg.image.width, cfg.image.height), (c.frame.width, c.frame.height));
    // A marker that is not there: exit 3 and the cause on stderr.
    let bad = run(&["--marker-size-m", "0.3", "--no-robot"]);
    if c.truth["marker"].is_null() {
        assert_eq!(bad.status.code(), Some(3));
        assert!(String::from_utf8_lossy(&bad.stderr).contains("no square marker found"), "{}", String::from_utf8_lossy(&bad.stderr));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `plan --camera auto` on a shipped example: the camera is estimated first into OUT/camera.toml
/// and recorded in report.json. The plan itself needs ffmpeg, the shipped model and ONNX Runtime:
/// without one the test prints "SKIPPED: ..." and passes.
#[test]
fn plan_camera_auto_estimates_first_and_records_it() {
    let model = host_planner::pipeline::resolve_model(Path::new(host_planner::detect::SHIPPED_MODEL));
    let missing: Vec<&str> = [
        (!host_planner::video::ffmpeg_available()).then_some("ffmpeg"),
        (!model.exists()).then_some("the shipped detector model"),
        (!host_planner::detect::onnxruntime_available()).then_some("ONNX Runtime (pip install onnxruntime==1.31.1)"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if !missing.is_empty() {
        println!("SKIPPED: plan --camera auto needs {}", missing.join(", "));
        return;
    }
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/ugv-red-blue");
    let out = std::env::temp_dir().join(format!("dtn-camera-auto-{}", std::process::id()));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(["plan", "--image"])
        .arg(example.join("scene.png"))
        .args(["--prompt", "drive to the blue box", "--robot"])
        .arg(example.join("robot.toml"))
        .args(["--camera", "auto", "--hfov-deg", "64.979", "--no-video", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = hw_config::CameraConfig::load(out.join("camera.toml")).unwrap();
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let est = &report["camera_estimate"];
    // The example's exact camera: 1.6 m, 35° down.
    assert!((est["height_m"].as_f64().unwrap() / 1.6 - 1.0).abs() < 0.05 && (est["pitch_deg"].as_f64().unwrap() - 35.0).abs() < 1.5, "{est}");
    assert!((cfg.mount.pitch_deg - est["pitch_deg"].as_f64().unwrap()).abs() < 1e-3);
    assert!(est["camera_file"].as_str().unwrap().ends_with("camera.toml") && est["pitch_sigma_deg"].as_f64().unwrap() > 0.0);
    let _ = std::fs::remove_dir_all(&out);
}
