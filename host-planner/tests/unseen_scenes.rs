//! The built-in refiner and dreamer held to the unseen-style scene set
//! (`host-planner/eval/unseen-scenes/`, made by `scripts/unseen/make_scenes.py`: another renderer,
//! other floors, lights, cameras, layouts and real-size robots than the shipped examples).
//!
//! * `grounding_matches_the_truth_on_every_scene` — the segmentation and the solid fit
//!   ([`host_planner::offline::scene`]) find every object with its colour and shape and place its
//!   footprint on the ground (the robot's true box left out, as the refiner leaves out its detection).
//! * `refined_motion_stops_where_the_command_says` — per scene, the built-in refiner (the shipped
//!   detector finding the robot) and the built-in dreamer's motion (`plan_motion`, what the dream
//!   shows and the plan follows) from the scene's image and plain command: a motion is planned in
//!   at least 95 % of the scenes, its end lies within 0.10 m of the truth's intended stopping
//!   point (median at most 0.05 m), and no path crosses a true footprint.
//! * `stop_sides_and_coming_back` — "behind", "next to", "right at" and "come back towards the
//!   camera" on every other scene: the motion ends on the asked side at the asked gap.
//! * `plan_makes_plans_on_a_slice` — `dreamtonav plan` end to end (dream, extraction, dream check)
//!   on a few scenes.
//!
//! Each prints its table, so a failure shows every scene's figures.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::geometry::{Camera, GroundPlane};
use host_planner::offline::scene::{find_objects, ObstacleShape, SegmentConfig};

fn scenes_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("eval/unseen-scenes")
}

fn scenes() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenes_dir()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.join("truth.json").is_file()).collect();
    v.sort();
    assert!(v.len() >= 30, "the unseen-style set has {} scenes", v.len());
    v
}

fn truth(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap()
}

/// The true footprint of a truth object.
fn true_footprint(o: &serde_json::Value) -> ObstacleShape {
    let c = [f(&o["x_m"]), f(&o["y_m"])];
    if o["shape"] == "box" {
        ObstacleShape::Rect { centre: c, half_depth_m: f(&o["size_m"][0]) / 2.0, half_width_m: f(&o["size_m"][1]) / 2.0, yaw_rad: f(&o["yaw_rad"]) }
    } else {
        ObstacleShape::Disc { centre: c, radius_m: f(&o["radius_m"]) }
    }
}

/// Area of `a` ∩ `b` / area of `a` ∪ `b`, by sampling on a 1 cm grid.
fn footprint_iou(a: &ObstacleShape, b: &ObstacleShape) -> f64 {
    let r = a.bounding_radius_m().max(b.bounding_radius_m()) + 0.05;
    let c = a.centre();
    let (mut inter, mut uni) = (0usize, 0usize);
    let n = (2.0 * r / 0.01).ceil() as i64;
    for i in 0..n {
        for j in 0..n {
            let p = [c[0] - r + (i as f64 + 0.5) * 0.01, c[1] - r + (j as f64 + 0.5) * 0.01];
            let (ia, ib) = (a.distance(p) <= 0.0, b.distance(p) <= 0.0);
            inter += usize::from(ia && ib);
            uni += usize::from(ia || ib);
        }
    }
    inter as f64 / uni.max(1) as f64
}

fn image_of(dir: &Path, t: &serde_json::Value) -> PathBuf {
    dir.join(t["image"].as_str().unwrap())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn grounding_matches_the_truth_on_every_scene() {
    let (mut total, mut named, mut centre_err, mut height_err, mut ious) = (0, 0, Vec::new(), Vec::new(), Vec::new());
    let mut failures = Vec::new();
    for dir in scenes() {
        let t = truth(&dir);
        let name = t["scene"].as_str().unwrap().to_string();
        let cam_cfg = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
        let camera = Camera::from_config(&cam_cfg);
        let plan = GroundPlane::from_config(&cam_cfg).unwrap();
        let img = image::open(image_of(&dir, &t)).unwrap().to_rgb8();
        let rb: Vec<f64> = t["robot"]["bbox_px"].as_array().unwrap().iter().map(f).collect();
        let cfg = SegmentConfig { exclude_px: vec![[rb[0] - 6.0, rb[1] - 6.0, rb[2] + 6.0, rb[3] + 6.0]], ..SegmentConfig::default() };
        let (gx, gy) = ((rb[2] - rb[0]) / 6.0, (rb[3] - rb[1]) / 6.0);
        let w = img.width();
        let found: Vec<_> = find_objects(&img, &camera, &plan, &cfg)
            .into_iter()
            .filter(|o| {
                let inside = o.blob.pixels.iter().filter(|&&i| {
                    let (x, y) = (f64::from(i % w), f64::from(i / w));
                    x >= rb[0] - gx && x < rb[2] + gx && y >= rb[1] - gy && y < rb[3] + gy
                });
                inside.count() * 2 < o.blob.area_px
            })
            .collect();
        for o in t["objects"].as_array().unwrap() {
            total += 1;
            let tf = true_footprint(o);
            let tc = tf.centre();
            let label = o["label"].as_str().unwrap();
            let near = found.iter().min_by(|a, b| {
                let da = (a.footprint.centre()[0] - tc[0]).hypot(a.footprint.centre()[1] - tc[1]);
                let db = (b.footprint.centre()[0] - tc[0]).hypot(b.footprint.centre()[1] - tc[1]);
                da.total_cmp(&db)
            });
            let Some(g) = near else {
                failures.push(format!("{name}: {label} not found (found nothing)"));
                continue;
            };
            let c = g.footprint.centre();
            let err = (c[0] - tc[0]).hypot(c[1] - tc[1]);
            let iou = footprint_iou(&tf, &g.footprint);
            let herr = (g.height_m - f(&o["height_m"])).abs();
            println!(
                "{name:26} {label:16} → {:16} centre error {err:.3} m, footprint IoU {iou:.2}, height {:.2} vs {:.2}; costs {}",
                g.label,
                g.height_m,
                f(&o["height_m"]),
                g.shape_costs.iter().map(|(s, c)| format!("{} {c:.3}", s.as_str())).collect::<Vec<_>>().join(", ")
            );
            if g.label == label {
                named += 1;
            } else {
                failures.push(format!("{name}: {label} grounded as {}", g.label));
            }
            if err > 0.08 {
                failures.push(format!("{name}: {label} centre {err:.3} m off"));
            }
            centre_err.push(err);
            height_err.push(herr);
            ious.push(iou);
        }
    }
    let (mc, mh, mi) = (median(&mut centre_err), median(&mut height_err), median(&mut ious));
    println!(
        "objects {total}: named right {named} ({:.0} %); centre error median {mc:.3} m, max {:.3} m; footprint IoU median {mi:.2}, min {:.2}; height error median {mh:.3} m",
        100.0 * f64::from(named) / f64::from(total),
        centre_err.last().unwrap(),
        ious[0]
    );
    for l in &failures {
        println!("FAIL {l}");
    }
    assert!(f64::from(named) >= 0.95 * f64::from(total), "{} of {total} objects named right", named);
    assert!(mc <= 0.03 && mi >= 0.7, "centre error median {mc:.3} m, footprint IoU median {mi:.2}");
}

/// Whether the detector can run; prints SKIPPED (and fails under CI) when it cannot.
fn detector_ready(what: &str, also_ffmpeg: bool) -> bool {
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/robot-yolo11n.onnx");
    let missing: Vec<&str> = [
        (!model.is_file()).then_some("the detector model"),
        (!host_planner::detect::onnxruntime_available()).then_some("ONNX Runtime (pip install onnxruntime==1.31.1)"),
        (also_ffmpeg && !host_planner::video::ffmpeg_available()).then_some("ffmpeg"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if missing.is_empty() {
        return true;
    }
    if ci::ci() {
        panic!("CI is set but {what} needs {}", missing.join(", "));
    }
    println!("SKIPPED: {what} needs {}", missing.join(", "));
    false
}

/// Densely sampled closest approach of a polyline to a footprint (negative: it crosses it), m.
fn closest_approach(path: &[[f64; 2]], fp: &ObstacleShape) -> f64 {
    let mut best = f64::INFINITY;
    for w in path.windows(2) {
        let n = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / 0.01).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            best = best.min(fp.distance([w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1])]));
        }
    }
    best
}

/// What the built-in refiner makes of `command` on the scene in `dir` and the motion the built-in
/// dreamer plans for it (its objects found the same way): the task, the motion and the start.
fn refine_and_move(
    refiner: &host_planner::refine::builtin::BuiltinRefiner,
    dir: &Path,
    command: &str,
) -> Result<(host_planner::refine::RefinedTask, host_planner::offline::motion::timing::DreamMotion, [f64; 2]), String> {
    use host_planner::offline::motion::timing::{plan_motion, MotionConfig};
    use host_planner::refine::{CancelToken, ObjectRole, RefineRequest, Refiner};
    let t = truth(dir);
    let camera_cfg = hw_config::CameraConfig::load(dir.join("camera.toml")).unwrap();
    let robot = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap();
    let image = image_of(dir, &t);
    let bytes = std::fs::read(&image).unwrap();
    let cancel = CancelToken::new();
    let req = RefineRequest { scene_path: &image, scene_bytes: &bytes, command, robot: &robot, camera: &camera_cfg, cancel: &cancel };
    let task = refiner.refine(&req).map_err(|e| format!("refine: {e}"))?;
    let camera = Camera::from_config(&camera_cfg);
    let plan = GroundPlane::from_config(&camera_cfg).unwrap();
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let r = task.grounding.iter().find(|g| g.role == ObjectRole::Robot).unwrap();
    let b = r.object.bbox_px.unwrap();
    let seg = SegmentConfig { exclude_px: vec![[b[0] - 6.0, b[1] - 6.0, b[2] + 6.0, b[3] + 6.0]], ..SegmentConfig::default() };
    let (gx, gy) = ((b[2] - b[0]) / 6.0, (b[3] - b[1]) / 6.0);
    let w = img.width();
    let objects: Vec<_> = find_objects(&img, &camera, &plan, &seg)
        .into_iter()
        .filter(|o| {
            let inside = o.blob.pixels.iter().filter(|&&i| {
                let (x, y) = (f64::from(i % w), f64::from(i / w));
                x >= b[0] - gx && x < b[2] + gx && y >= b[1] - gy && y < b[3] + gy
            });
            inside.count() * 2 < o.blob.area_px
        })
        .collect();
    let start = r.object.ground_m.unwrap();
    let motion = plan_motion(&task, &objects, &camera, &plan, &robot, start, r.object.heading_rad.unwrap_or(0.0), &MotionConfig::default())
        .map_err(|e| format!("motion: {e}"))?;
    Ok((task, motion, start))
}

/// The closest approach of `path` to any true footprint of the scene: (label, gap m).
fn closest_true(t: &serde_json::Value, path: &[[f64; 2]]) -> (String, f64) {
    t["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| (o["label"].as_str().unwrap().to_string(), closest_approach(path, &true_footprint(o))))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

#[test]
fn refined_motion_stops_where_the_command_says() {
    use host_planner::refine::builtin::{BuiltinRefiner, BuiltinRefinerConfig};
    if !detector_ready("the refiner + motion check", false) {
        return;
    }
    let refiner = BuiltinRefiner::new(BuiltinRefinerConfig { fallback_to_scene_metadata: false, ..BuiltinRefinerConfig::default() });
    let (mut made, mut total, mut errors, mut crossings) = (0, 0, Vec::new(), Vec::new());
    let mut failures = Vec::new();
    for dir in scenes() {
        total += 1;
        let t = truth(&dir);
        let name = t["scene"].as_str().unwrap().to_string();
        let command = t["command"].as_str().unwrap();
        let (task, motion, start) = match refine_and_move(&refiner, &dir, command) {
            Ok(m) => m,
            Err(e) => {
                println!("{name:26} FAIL {e}");
                failures.push(format!("{name}: {e}"));
                continue;
            }
        };
        made += 1;
        let end = *motion.path.last().unwrap();
        let goal = [f(&t["stop"]["point_m"][0]), f(&t["stop"]["point_m"][1])];
        let err = (end[0] - goal[0]).hypot(end[1] - goal[1]);
        let start_err = (start[0] - f(&t["robot"]["x_m"])).hypot(start[1] - f(&t["robot"]["y_m"]));
        let target_ok = task.target.as_ref().map(|x| x.label.as_str()) == t["target"].as_str();
        let closest = closest_true(&t, &motion.path);
        println!(
            "{name:26} end error {err:.3} m (start error {start_err:.3} m), target {}, closest to a true footprint {:+.3} m ({}); \"{command}\"",
            task.target.as_ref().map_or("none", |x| x.label.as_str()),
            closest.1,
            closest.0
        );
        if !target_ok {
            failures.push(format!("{name}: target {:?}, truth {}", task.target.as_ref().map(|x| &x.label), t["target"]));
        }
        if err > 0.10 {
            failures.push(format!("{name}: ends {err:.3} m from the stopping point"));
        }
        if closest.1 < 0.0 {
            crossings.push(format!("{name}: the path crosses the {} by {:.3} m", closest.0, -closest.1));
        }
        errors.push(err);
    }
    let within = errors.iter().filter(|&&e| e <= 0.10).count();
    let med = median(&mut errors);
    println!(
        "motion planned in {made} of {total} scenes ({:.0} %); end error median {med:.3} m, max {:.3} m, within 0.10 m {within} of {made}; crossings {}",
        100.0 * f64::from(made) / f64::from(total),
        errors.last().unwrap(),
        crossings.len()
    );
    for l in failures.iter().chain(&crossings) {
        println!("FAIL {l}");
    }
    assert!(f64::from(made) >= 0.95 * f64::from(total), "motion planned in {made} of {total} scenes");
    assert!(within == errors.len() && med <= 0.05, "end error median {med:.3} m, {within} of {} within 0.10 m", errors.len());
    assert!(crossings.is_empty(), "{crossings:?}");
}

/// "Behind", "next to", "right at" and "come back" on every other scene (s01, s03, …), with the scene's own
/// target: the built-in refiner's task and the dreamer's motion end on the asked side of the true
/// footprint, at the asked gap (0.30 m, "at": 0.05 m; ± 0.12 m between the robot's true body box
/// and the footprint), never crossing a true footprint; coming back ends at least 0.3 m nearer
/// the camera. At least 85 % of the cases must be planned and every planned one right.
#[test]
fn stop_sides_and_coming_back() {
    use host_planner::refine::builtin::{BuiltinRefiner, BuiltinRefinerConfig};
    if !detector_ready("the stop-side check", false) {
        return;
    }
    let refiner = BuiltinRefiner::new(BuiltinRefinerConfig { fallback_to_scene_metadata: false, ..BuiltinRefinerConfig::default() });
    let (mut cases, mut planned, mut wrong) = (0usize, 0usize, Vec::new());
    for dir in scenes().into_iter().skip(1).step_by(2) {
        let t = truth(&dir);
        let name = t["scene"].as_str().unwrap().to_string();
        let target = t["target"].as_str().unwrap();
        let fp = t["objects"].as_array().unwrap().iter().find(|o| o["label"] == target).map(true_footprint).unwrap();
        let half_l = f(&t["robot"]["body_measured_m"]["length_m"]) / 2.0;
        let robot0 = [f(&t["robot"]["x_m"]), f(&t["robot"]["y_m"])];
        let kind = hw_config::RobotConfig::load(dir.join("robot.toml")).unwrap().kind;
        let verb = if kind == hw_config::robot::RobotKind::Quadruped { "walk" } else { "drive" };
        let commands = [
            ("behind", format!("{verb} behind the {target}")),
            ("beside", format!("stop next to the {target}")),
            ("at", format!("{verb} to the {target} and stop right at it")),
            ("back", "come back towards the camera".to_string()),
        ];
        for (side, command) in commands {
            cases += 1;
            let (task, motion, start) = match refine_and_move(&refiner, &dir, &command) {
                Ok(m) => m,
                Err(e) => {
                    println!("{name:26} {side:7} not planned: {e}");
                    continue;
                }
            };
            planned += 1;
            let end = *motion.path.last().unwrap();
            let c = fp.centre();
            // The end's bearing about the target, against the direction from the robot to it.
            let toward = (c[1] - robot0[1]).atan2(c[0] - robot0[0]);
            let bearing = shared_types::geometry::wrap_angle_rad((end[1] - c[1]).atan2(end[0] - c[0]) - (toward + std::f64::consts::PI));
            let gap = fp.distance(end) - half_l;
            let closest = closest_true(&t, &motion.path);
            let (ok, what) = match side {
                "behind" => (bearing.abs() > 2.3 && (gap - 0.30).abs() <= 0.12, format!("bearing {:.0}°, gap {gap:.3} m", bearing.to_degrees())),
                "beside" => ((bearing.abs() - 1.571).abs() < 0.6 && (gap - 0.30).abs() <= 0.12, format!("bearing {:.0}°, gap {gap:.3} m", bearing.to_degrees())),
                "at" => (bearing.abs() < 0.6 && (gap - 0.05).abs() <= 0.12, format!("bearing {:.0}°, gap {gap:.3} m", bearing.to_degrees())),
                _ => {
                    let nearer = start[0].hypot(start[1]) - end[0].hypot(end[1]);
                    (task.come_back && nearer >= 0.3, format!("{nearer:.2} m nearer the camera"))
                }
            };
            let ok = ok && closest.1 >= 0.0;
            println!("{name:26} {side:7} {} {what}, closest to a true footprint {:+.3} m ({}); \"{command}\"", if ok { "ok  " } else { "FAIL" }, closest.1, closest.0);
            if !ok {
                wrong.push(format!("{name} {side}: {what}, closest {:+.3} m", closest.1));
            }
        }
    }
    println!("stop sides: planned {planned} of {cases}, wrong {}", wrong.len());
    assert!(planned as f64 >= 0.85 * cases as f64, "planned {planned} of {cases}");
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// `dreamtonav plan` end to end on every 12th scene (s00, s12, s24): the built-in refiner and
/// dreamer must succeed (no exit 6), and a plan that is made must end within 0.10 m of the
/// stopping point without crossing a footprint. The dream check may still reject a dream (exit
/// 11) or the extraction lose the robot (exit 4): those belong to the extraction and the detector
/// (they are counted and printed, not failed here; `scripts/unseen/score.py` runs the whole set).
#[test]
fn plan_makes_plans_on_a_slice() {
    if !detector_ready("plan on the unseen slice", true) {
        return;
    }
    let mut made = 0;
    for dir in scenes().into_iter().step_by(12) {
        let t = truth(&dir);
        let name = t["scene"].as_str().unwrap();
        let out = std::env::temp_dir().join(format!("dtn-unseen-{}-{name}", std::process::id()));
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
            .args(["plan", "--image"])
            .arg(image_of(&dir, &t))
            .args(["--prompt", t["command"].as_str().unwrap(), "--robot"])
            .arg(dir.join("robot.toml"))
            .arg("--camera")
            .arg(dir.join("camera.toml"))
            .arg("--out")
            .arg(&out)
            .arg("--no-cache")
            .current_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".."))
            .output()
            .unwrap();
        let code = run.status.code().unwrap_or(-1);
        let stderr = String::from_utf8_lossy(&run.stderr);
        let last = stderr.lines().rfind(|l| l.contains("error")).unwrap_or("").to_string();
        assert!(code != 6 && code != 3 && code != 5, "{name}: exit {code}: {stderr}");
        if code == 0 {
            made += 1;
            let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
            let path: Vec<[f64; 2]> = plan["waypoints"].as_array().unwrap().iter().map(|w| [f(&w["x_m"]), f(&w["y_m"])]).collect();
            let end = *path.last().unwrap();
            let err = (end[0] - f(&t["stop"]["point_m"][0])).hypot(end[1] - f(&t["stop"]["point_m"][1]));
            println!("{name}: plan made, end {err:.3} m from the stopping point");
            assert!(err <= 0.10, "{name}: the plan ends {err:.3} m from the stopping point");
            for o in t["objects"].as_array().unwrap() {
                let d = closest_approach(&path, &true_footprint(o));
                assert!(d >= 0.0, "{name}: the plan's path crosses the {} by {:.3} m", o["label"], -d);
            }
        } else {
            println!("{name}: exit {code}: {last}");
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    println!("plans made on the slice: {made} of 3");
}
