//! The offline built-in refiner: deterministic command parsing and colour grounding — a
//! **classical stand-in** for the paper's Qwen2.5-VL-7B, so the pipeline runs without a GPU.
//!
//! In: a [`RefineRequest`] (scene image, command, robot and camera files). Out: a
//! [`RefinedTask`] whose prompt reads like the paper's ("The robot drives forward at 0.4 m/s,
//! curving left by 30° to avoid the green cylinder, then stops 0.3 m in front of the blue box"),
//! with the target, the objects to avoid, speed, stop distance, clearance and the grounding filled
//! in — pixels of the captured image and ground positions in the plan frame (m).
//!
//! * **Parsing** ([`parse_command`]) understands: go / drive / navigate / move / walk / head /
//!   approach / reach (to) X; follow X; avoid / keep clear of / stay away from / go around /
//!   steer clear of Y (lists with commas and "and"; "the obstacles" means every other object);
//!   slowly / quickly / at N m/s; stop N m (or cm) before / in front of / short of X; stop
//!   behind / next to / at X (the task's `stop_side`); come back / towards the camera
//!   (`come_back`); keep N m clearance; turn / curve / keep left or right
//!   ([`super::command`] has the whole grammar). Objects are named by colour and/or shape
//!   ("the blue box", "the green one", "the cylinder").
//! * **Grounding**: objects by colour segmentation and a fit of four solids (box, cylinder,
//!   sphere, cone; "object" when none fits) standing on the ground plane the camera file defines
//!   ([`crate::offline::scene`]: colour, shape, footprint and height in metres); the robot by the
//!   YOLO detector ([`crate::detect`]), looked for again in 20 overlapping crops of 0.6 × the
//!   photo (seen 1.7× larger) when the whole photo shows none. If the detector cannot
//!   run (no model file, no ONNX Runtime) and a [`KnownRobotPose`] was given — or, by default,
//!   a `scene.json` lies beside the scene image (the shipped examples' metadata, of which only
//!   the robot's pose is read) — that pose is used instead and a `WARNING` says so on stderr and
//!   in the task's provenance and robot label — never silently.
//! * **Robot heading**: a detection box does not tell which way the robot faces; the built-in
//!   assumes it faces away from the camera (plan +x), as in the paper's third-person setups and
//!   every shipped example; the unseen-style scenes (`host-planner/eval/unseen-scenes/`) hold
//!   it to robots turned up to ±20° from that. A known pose carries its own heading. Either way the robot's
//!   grounding carries it in [`SceneObject::heading_rad`] (what `dream::builtin` starts the
//!   robot with), and its label states it for people (`"(heading N°)"`).
//!
//! A command it cannot ground fails with [`RefineError::NotGrounded`], naming what is missing and
//! what was found: "no blue object found in the scene; found: red box, green cylinder". A target
//! the built-in dreamer's motion cannot reach ([`crate::offline::motion::timing::plan_motion`])
//! fails here too, with what is in the way and by how much: "builtin refiner: the red box cannot
//! be reached: no collision-free path … the way is closed by the green cylinder (0.11 m short of
//! the 0.35 m the robot's centre must keep from it) …".


use hw_config::robot::RobotKind;
use hw_config::RobotConfig;
use image::RgbImage;

use super::{GroundedObject, ObjectRole, Provenance, RefineError, RefineRequest, RefinedTask, Refiner, SceneObject, TurnDirection};
use crate::detect::track::classes_for_kind;
use crate::detect::{DetectError, Detector, DetectorConfig};
use crate::geometry::{Camera, GroundPlane};
use crate::geometry::ground_pose::{fit_ground_pose, BodyBox, BoundingBox, GroundFitConfig, YawPrior};
use crate::offline::body_box_px;
use crate::offline::scene::{find_objects, GroundObject, SegmentConfig};
use shared_types::geometry::wrap_angle_rad as wrap;

/// The model name the built-in reports (so every record says what produced it).
pub const MODEL: &str = "builtin-rules (classical stand-in for Qwen2.5-VL-7B: command parsing + colour segmentation)";

/// A robot pose known from elsewhere (e.g. an example scene's metadata), used only when the
/// detector cannot run.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownRobotPose {
    /// Body-box centre on the ground, plan frame, m.
    pub x_m: f64,
    /// Body-box centre on the ground, plan frame, m.
    pub y_m: f64,
    /// Heading, plan frame, rad.
    pub yaw_rad: f64,
    /// Where it came from (for the warning), e.g. `examples/ugv-red-blue/scene.json`.
    pub source: String,
}

impl KnownRobotPose {
    /// The robot's pose from an example scene's `scene.json` (its `robot.x_m`, `robot.y_m`,
    /// `robot.yaw_rad`; nothing else of the file is read). For `dreamtonav demo` on a machine
    /// without the detector model or ONNX Runtime.
    pub fn from_scene_json(path: &std::path::Path) -> Result<Self, RefineError> {
        let bad = |reason: String| RefineError::Config { field: format!("{}: robot", path.display()), reason };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let num = |k: &str| v["robot"][k].as_f64().ok_or_else(|| bad(format!("needs a number `robot.{k}`")));
        Ok(Self { x_m: num("x_m")?, y_m: num("y_m")?, yaw_rad: num("yaw_rad")?, source: path.display().to_string() })
    }
}

/// Settings of the built-in refiner.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltinRefinerConfig {
    /// The robot detector; `None` uses `robot_fallback` directly (with a warning).
    pub detector: Option<DetectorConfig>,
    /// The robot's pose when the detector is unavailable.
    pub robot_fallback: Option<KnownRobotPose>,
    /// When the detector is unavailable and `robot_fallback` is `None`, take the robot's pose
    /// from a `scene.json` beside the scene image (the shipped examples' metadata; only its
    /// `robot` pose is read), with a warning.
    pub fallback_to_scene_metadata: bool,
    /// Cruise speed without a speed word, m/s (raised so the path fits a 5.8 s dream, see
    /// [`BuiltinRefinerConfig::fit_time_s`]).
    pub default_speed_m_s: f64,
    /// "slowly", m/s.
    pub slow_speed_m_s: f64,
    /// "quickly", as a fraction of the robot's `limits.max_linear_m_s`.
    pub fast_fraction_of_max: f64,
    /// Stop distance without one in the command (gap between the robot's front and the target), m.
    pub default_stop_m: f64,
    /// Clearance to obstacles without one in the command (gap beside the robot), m.
    pub default_clearance_m: f64,
    /// The default speed is raised until the straight-line approach takes at most this long, s
    /// (Cosmos-Predict 2.5 dreams last 93 / 16 = 5.8 s).
    pub fit_time_s: f64,
}

impl Default for BuiltinRefinerConfig {
    fn default() -> Self {
        Self {
            detector: Some(DetectorConfig::new(shipped_model())),
            robot_fallback: None,
            fallback_to_scene_metadata: true,
            default_speed_m_s: 0.4,
            slow_speed_m_s: 0.25,
            fast_fraction_of_max: 0.8,
            default_stop_m: 0.3,
            default_clearance_m: 0.15,
            fit_time_s: 4.5,
        }
    }
}

/// The shipped detector model: [`crate::detect::SHIPPED_MODEL`] relative to the working directory
/// (the workspace root), else inside this crate's source tree.
pub fn shipped_model() -> std::path::PathBuf {
    let relative = std::path::PathBuf::from(crate::detect::SHIPPED_MODEL);
    if relative.is_file() {
        return relative;
    }
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join("robot-yolo11n.onnx")
}

/// The built-in refiner (`"builtin"`).
#[derive(Debug, Clone, Default)]
pub struct BuiltinRefiner {
    config: BuiltinRefinerConfig,
}

impl BuiltinRefiner {
    /// A refiner with these settings.
    pub fn new(config: BuiltinRefinerConfig) -> Self {
        Self { config }
    }

    /// Its settings.
    pub fn config(&self) -> &BuiltinRefinerConfig {
        &self.config
    }
}

pub use super::command::{parse_command, ObjectRef, ParsedCommand, Qualifier, SpeedWord, StopSide};
use super::command::{self, select, SelectError};

/// Where the robot is, and how that was found out.
#[derive(Debug, Clone, PartialEq)]
struct RobotFix {
    bbox_px: [f64; 4],
    ground_m: [f64; 2],
    yaw_rad: f64,
    how: String,
    warning: Option<String>,
}

fn detector_unavailable(e: &DetectError) -> bool {
    matches!(
        e,
        DetectError::ModelNotFound { .. }
            | DetectError::OnnxRuntimeMissing { .. }
            | DetectError::OnnxRuntimeLoad { .. }
            | DetectError::OpenVinoMissing { .. }
            | DetectError::OpenVinoLoad { .. }
    )
}

fn fallback_fix(pose: &KnownRobotPose, camera: &Camera, plan: &GroundPlane, robot: &RobotConfig, why: &str) -> Result<RobotFix, RefineError> {
    let bbox_px = body_box_px(camera, plan, robot, pose.x_m, pose.y_m, pose.yaw_rad).ok_or_else(|| RefineError::Backend {
        backend: "builtin".into(),
        message: format!("the known robot pose from {} is not in front of the camera", pose.source),
    })?;
    Ok(RobotFix {
        bbox_px,
        ground_m: [pose.x_m, pose.y_m],
        yaw_rad: pose.yaw_rad,
        how: format!("known pose from {}", pose.source),
        warning: Some(format!(
            "robot detector unavailable ({why}); using the robot's known pose from {} instead of detecting it",
            pose.source
        )),
    })
}

fn locate_robot(cfg: &BuiltinRefinerConfig, scene_path: &std::path::Path, img: &RgbImage, camera: &Camera, plan: &GroundPlane, robot: &RobotConfig) -> Result<RobotFix, RefineError> {
    // The explicit fallback, else the scene's metadata beside the image (if allowed and there).
    let metadata = scene_path.parent().map(|d| d.join("scene.json")).filter(|p| p.is_file());
    let fallback = cfg.robot_fallback.clone().or_else(|| {
        if cfg.fallback_to_scene_metadata {
            metadata.as_deref().and_then(|p| KnownRobotPose::from_scene_json(p).ok())
        } else {
            None
        }
    });
    let Some(det_cfg) = &cfg.detector else {
        return match &fallback {
            Some(pose) => fallback_fix(pose, camera, plan, robot, "no detector configured"),
            None => Err(RefineError::Config { field: "detector".into(), reason: "is not set and no known robot pose was given".into() }),
        };
    };
    let mut detector = match Detector::new(det_cfg) {
        Ok(d) => d,
        Err(e) if detector_unavailable(&e) => {
            return match &fallback {
                Some(pose) => fallback_fix(pose, camera, plan, robot, &e.to_string()),
                None => Err(RefineError::Backend { backend: "builtin".into(), message: format!("cannot locate the robot: {e}") }),
            };
        }
        Err(e) => return Err(RefineError::Backend { backend: "builtin".into(), message: format!("robot detector: {e}") }),
    };
    let (w, h) = img.dimensions();
    let dets = detector
        .detect_rgb(0, w, h, img.as_raw())
        .map_err(|e| RefineError::Backend { backend: "builtin".into(), message: format!("robot detector: {e}") })?;
    let classes = classes_for_kind(robot.kind);
    let best = dets.iter().filter(|d| classes.contains(&d.class_name.as_str())).max_by(|a, b| a.score.total_cmp(&b.score)).cloned();
    // Missed in the whole photo (a robot small in a wide view): look again in overlapping crops,
    // each seen 1.7x larger by the detector.
    let best = match best {
        Some(d) => Some(d),
        None => detect_in_crops(&mut detector, img, classes)?,
    };
    let Some(d) = best.as_ref() else {
        let seen: Vec<String> = dets.iter().map(|d| format!("{} ({:.2})", d.class_name, d.score)).collect();
        return Err(RefineError::NotGrounded {
            missing: format!("no robot of class {} detected in the scene", classes.join("/")),
            found: seen,
        });
    };
    // The ground-constrained fit of the robot's body (the extraction's own estimator), facing
    // away from the camera. (The box's bottom centre pushed back by half a length, used before,
    // put the ugv-red-blue robot 7 cm too far; the built-in dreamer anchors its ground truth on
    // this start while the robot's pixels stay where the photo has them, so that error grew to
    // 0.11 m between the dream's truth and the extracted goal.)
    let bbox = BoundingBox { u_min_px: f64::from(d.bbox.x0), v_min_px: f64::from(d.bbox.y0), u_max_px: f64::from(d.bbox.x1), v_max_px: f64::from(d.bbox.y1) };
    let fit_cfg = GroundFitConfig { yaw_prior: Some(YawPrior { yaw_rad: 0.0, sigma_rad: 0.35 }), ..GroundFitConfig::default() };
    let ground_m = match fit_ground_pose(camera, plan, &BodyBox::from(&robot.body), &bbox, &fit_cfg) {
        Ok(fit) => [fit.pose.x_m, fit.pose.y_m],
        Err(_) => {
            // The box's bottom edge is the robot's rear on the floor; the body-box centre lies
            // half a length further along +x.
            let (bx, by) = d.bbox.bottom_center();
            let rear = plan
                .ground_from_pixel(camera, &nalgebra::Point2::new(f64::from(bx), f64::from(by)))
                .map_err(|e| RefineError::Backend { backend: "builtin".into(), message: format!("robot box cannot be placed on the ground: {e}") })?;
            [rear.x + robot.body.length_m / 2.0, rear.y]
        }
    };
    Ok(RobotFix {
        bbox_px: [f64::from(d.bbox.x0), f64::from(d.bbox.y0), f64::from(d.bbox.x1), f64::from(d.bbox.y1)],
        ground_m,
        yaw_rad: 0.0,
        how: format!("detected as {} (score {:.2}), assumed facing away from the camera", d.class_name, d.score),
        warning: None,
    })
}

/// The best detection of one of `classes` in 20 overlapping crops of 0.6 × the image (a 5 × 4
/// grid), in image pixels.
fn detect_in_crops(detector: &mut Detector, img: &RgbImage, classes: &[&str]) -> Result<Option<crate::detect::Detection>, RefineError> {
    let (w, h) = img.dimensions();
    let (cw, ch) = ((f64::from(w) * 0.6) as u32, (f64::from(h) * 0.6) as u32);
    let mut best: Option<crate::detect::Detection> = None;
    let grid = (0..4).flat_map(|j| (0..5).map(move |i| (0.1 * f64::from(i), 0.4 * f64::from(j) / 3.0)));
    for (fx, fy) in grid {
        let (x0, y0) = ((f64::from(w) * fx) as u32, (f64::from(h) * fy) as u32);
        let crop = image::imageops::crop_imm(img, x0, y0, cw.min(w - x0), ch.min(h - y0)).to_image();
        let dets = detector
            .detect_rgb(0, crop.width(), crop.height(), crop.as_raw())
            .map_err(|e| RefineError::Backend { backend: "builtin".into(), message: format!("robot detector: {e}") })?;
        for mut d in dets.into_iter().filter(|d| classes.contains(&d.class_name.as_str())) {
            // A box cut by the crop's edge is not the whole robot.
            let cut = d.bbox.x0 <= 1.0 || d.bbox.y0 <= 1.0 || d.bbox.x1 >= crop.width() as f32 - 1.0 || d.bbox.y1 >= crop.height() as f32 - 1.0;
            if cut || best.as_ref().is_some_and(|b| b.score >= d.score) {
                continue;
            }
            let (ox, oy) = (x0 as f32, y0 as f32);
            d.bbox = crate::detect::BoxXyxy { x0: d.bbox.x0 + ox, y0: d.bbox.y0 + oy, x1: d.bbox.x1 + ox, y1: d.bbox.y1 + oy };
            best = Some(d);
        }
    }
    Ok(best)
}

fn scene_object(o: &GroundObject) -> SceneObject {
    SceneObject {
        label: o.label.clone(),
        colour: Some(o.colour.as_str().to_string()),
        shape: Some(o.shape.as_str().to_string()),
        image_px: Some(o.image_px),
        bbox_px: Some(o.bbox_px),
        ground_m: Some(o.footprint.centre()),
        heading_rad: None,
    }
}

/// "the box is ambiguous: 2 match (the red box at (2.1, 0.6) m, the blue box at (2.4, -0.5) m);
/// say which, e.g. \"the box on the left\", \"the nearer box\" or its colour".
fn select_error(r: &ObjectRef, e: SelectError, objects: &[GroundObject]) -> RefineError {
    match e {
        SelectError::NotFound => not_found(r, objects),
        SelectError::Ambiguous(hits) => {
            let candidates: Vec<String> = hits
                .iter()
                .map(|&i| {
                    let c = objects[i].footprint.centre();
                    format!("the {} at ({:.1}, {:.1}) m", objects[i].label, c[0], c[1])
                })
                .collect();
            let noun = r.shape.map_or("one", |s| s.as_str());
            RefineError::NotGrounded {
                missing: format!(
                    "\"the {}\" is ambiguous: {} match ({}); say which, e.g. \"the {noun} on the left\", \"the nearer {noun}\", \"the big {noun}\"{}",
                    r.describe(),
                    hits.len(),
                    candidates.join(", "),
                    if r.colour.is_none() { " or its colour" } else { "" }
                ),
                found: objects.iter().map(|o| o.label.clone()).collect(),
            }
        }
    }
}

fn not_found(r: &ObjectRef, objects: &[GroundObject]) -> RefineError {
    RefineError::NotGrounded {
        missing: format!("no {} found in the scene", r.describe()),
        found: objects.iter().map(|o| o.label.clone()).collect(),
    }
}

/// The robot's label: its kind and the heading it starts with, for people.
pub fn robot_label(kind: RobotKind, yaw_rad: f64) -> String {
    let noun = match kind {
        RobotKind::DiffDrive => "robot (UGV)",
        RobotKind::Quadruped => "robot (quadruped)",
    };
    format!("{noun} (heading {:.1}°)", yaw_rad.to_degrees())
}

/// The start heading the robot's grounding carries ([`SceneObject::heading_rad`]), rad: `yaw_rad`
/// to the 0.1° its label states, so that a dream starts the robot exactly where the label says
/// (and the shipped demos' dreams stay the ones they were).
pub fn stated_heading_rad(yaw_rad: f64) -> f64 {
    format!("{:.1}", yaw_rad.to_degrees()).parse::<f64>().map_or(0.0, f64::to_radians)
}


fn list(labels: &[String]) -> String {
    match labels.len() {
        0 => String::new(),
        1 => format!("the {}", labels[0]),
        n => format!("the {} and the {}", labels[..n - 1].join(", the "), labels[n - 1]),
    }
}

impl Refiner for BuiltinRefiner {
    fn name(&self) -> &str {
        "builtin"
    }

    /// Over 120 lines: one pass of parse → ground → robot pose → motion check → prompt → grounding,
    /// whose steps share the parsed command and the grounded objects; split when it next grows.
    fn refine(&self, req: &RefineRequest<'_>) -> Result<RefinedTask, RefineError> {
        if req.cancel.is_cancelled() {
            return Err(RefineError::Cancelled);
        }
        let cfg = &self.config;
        let scene_err = |reason: String| RefineError::Scene { path: req.scene_path.to_path_buf(), reason };
        let img = image::load_from_memory(req.scene_bytes).map_err(|e| scene_err(e.to_string()))?.to_rgb8();
        let (w, h) = img.dimensions();
        if (w, h) != (req.camera.image.width, req.camera.image.height) {
            return Err(scene_err(format!(
                "is {w}x{h} but the camera file {} describes {}x{} images",
                req.camera.source.display(),
                req.camera.image.width,
                req.camera.image.height
            )));
        }
        let camera = Camera::from_config(req.camera);
        let plan = GroundPlane::from_config(req.camera)
            .map_err(|e| RefineError::Config { field: "camera mount".into(), reason: e.to_string() })?;
        let parsed = parse_command(req.command);

        let robot_fix = locate_robot(cfg, req.scene_path, &img, &camera, &plan, req.robot)?;
        if let Some(w) = &robot_fix.warning {
            eprintln!("WARNING: {w}");
        }
        let b = robot_fix.bbox_px;
        let seg = SegmentConfig { exclude_px: vec![[b[0] - 6.0, b[1] - 6.0, b[2] + 6.0, b[3] + 6.0]], ..SegmentConfig::default() };
        // Pieces of the robot outside its box (legs, masts) are blobs mostly inside the box grown
        // by a sixth of its size: drop those.
        let (gx, gy) = ((b[2] - b[0]) / 6.0, (b[3] - b[1]) / 6.0);
        let grown = [b[0] - gx, b[1] - gy, b[2] + gx, b[3] + gy];
        let objects: Vec<GroundObject> = find_objects(&img, &camera, &plan, &seg)
            .into_iter()
            .filter(|o| {
                let inside = o.blob.pixels.iter().filter(|&&i| {
                    let (x, y) = (f64::from(i % w), f64::from(i / w));
                    x >= grown[0] && x < grown[2] && y >= grown[1] && y < grown[3]
                });
                inside.count() * 2 < o.blob.area_px
            })
            .collect();
        if req.cancel.is_cancelled() {
            return Err(RefineError::Cancelled);
        }

        // Ground the target (a qualifier picks one of several: "the box on the left").
        let start = robot_fix.ground_m;
        let target_idx = match &parsed.target {
            Some(r) => Some(select(r, &objects, start, None).map_err(|e| select_error(r, e, &objects))?),
            None => None,
        };
        if !parsed.is_navigation() {
            return Err(RefineError::NotGrounded {
                missing: command::not_understood(req.command, &parsed),
                found: objects.iter().map(|o| o.label.clone()).collect(),
            });
        }
        // No target: a turn, or coming back towards the camera.
        let come_back = target_idx.is_none() && parsed.home;
        // Ground the objects to avoid: each named one (every match), those to pass between, or all.
        let mut avoid_idx: Vec<usize> = Vec::new();
        for r in parsed.avoid.iter().chain(&parsed.between) {
            let hits: Vec<usize> = match r.qualifier {
                Some(_) => select(r, &objects, start, target_idx).map(|i| vec![i]).map_err(|e| select_error(r, e, &objects))?,
                None => (0..objects.len()).filter(|&i| Some(i) != target_idx && r.matches(&objects[i])).collect(),
            };
            if hits.is_empty() {
                return Err(not_found(r, &objects));
            }
            avoid_idx.extend(hits);
        }
        if parsed.avoid_all {
            avoid_idx.extend((0..objects.len()).filter(|&i| Some(i) != target_idx));
        }
        avoid_idx.sort_unstable();
        avoid_idx.dedup();

        // Speeds and distances.
        let vmax = req.robot.limits.max_linear_m_s;
        let stop_side = if target_idx.is_some() && !parsed.follow { parsed.stop_side } else { StopSide::Front };
        let stop_m = parsed.stop_m.unwrap_or(if parsed.follow {
            0.5
        } else if stop_side == StopSide::At {
            AT_STOP_M
        } else {
            cfg.default_stop_m
        });
        let clearance_m = parsed.clearance_m.unwrap_or(cfg.default_clearance_m);
        let yaw0 = robot_fix.yaw_rad;
        let approach_m = target_idx.map_or(1.5, |i| {
            let c = objects[i].footprint.centre();
            ((c[0] - start[0]).hypot(c[1] - start[1]) - objects[i].footprint.bounding_radius_m() - stop_m - req.robot.body.length_m / 2.0).max(0.0)
        });
        let speed = match parsed.speed {
            SpeedWord::Default => cfg.default_speed_m_s.max(1.15 * approach_m / cfg.fit_time_s),
            SpeedWord::Slow => cfg.slow_speed_m_s,
            SpeedWord::Fast => cfg.fast_fraction_of_max * vmax,
            SpeedWord::Exact(v) => v,
        }
        .min(vmax);
        if speed.is_nan() || speed <= 0.0 {
            return Err(RefineError::Config { field: "speed".into(), reason: format!("must be > 0 m/s, got {speed}") });
        }

        // Turn: the bearing to the target, or around the first obstacle in the corridor.
        let half_w = req.robot.body.width_m / 2.0;
        let (mut turn, mut turn_deg, mut curve_around) = (TurnDirection::Straight, 0.0_f64, Vec::<String>::new());
        if let Some(ti) = target_idx {
            let c = objects[ti].footprint.centre();
            let (dx, dy) = (c[0] - start[0], c[1] - start[1]);
            let dist = dx.hypot(dy).max(1e-6);
            let bearing = wrap(dy.atan2(dx) - yaw0);
            let (ux, uy) = (dx / dist, dy / dist);
            let mut blockers: Vec<(f64, f64, String, f64)> = objects
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != ti)
                .filter_map(|(i, o)| {
                    let oc = o.footprint.centre();
                    let along = (oc[0] - start[0]) * ux + (oc[1] - start[1]) * uy;
                    let lateral = -(oc[0] - start[0]) * uy + (oc[1] - start[1]) * ux;
                    let margin = if avoid_idx.contains(&i) { clearance_m } else { 0.05 };
                    let need = o.footprint.bounding_radius_m() + half_w + margin;
                    (along > 0.0 && along < dist && lateral.abs() < need).then(|| (along, lateral, o.label.clone(), need))
                })
                .collect();
            blockers.sort_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((along, lateral, _, need)) = blockers.first().cloned() {
                let side_left = match parsed.turn {
                    Some(TurnDirection::Left) => true,
                    Some(TurnDirection::Right) => false,
                    _ => lateral < 0.0, // obstacle to the right of the line: pass it on the left
                };
                let offset = if side_left { need - lateral } else { need + lateral };
                let angle = wrap(bearing + if side_left { 1.0 } else { -1.0 } * offset.atan2(along));
                turn = if angle >= 0.0 { TurnDirection::Left } else { TurnDirection::Right };
                turn_deg = (angle.abs().to_degrees() / 5.0).round() * 5.0;
                curve_around = blockers.iter().map(|b| b.2.clone()).collect();
            } else if bearing.abs().to_degrees() >= 5.0 {
                turn = if bearing > 0.0 { TurnDirection::Left } else { TurnDirection::Right };
                turn_deg = (bearing.abs().to_degrees() / 5.0).round() * 5.0;
            }
        } else if let Some(t) = parsed.turn {
            turn = t;
            turn_deg = parsed.turn_deg.unwrap_or(90.0);
        }

        // The prompt, in the paper's style.
        let verb = match req.robot.kind {
            RobotKind::DiffDrive => "drives",
            RobotKind::Quadruped => "walks",
        };
        let mut prompt = if come_back {
            format!("The robot turns and {verb} back towards the camera at {speed:.2} m/s")
        } else {
            format!("The robot {verb} forward at {speed:.2} m/s")
        };
        if !curve_around.is_empty() && turn != TurnDirection::Straight {
            prompt.push_str(&format!(", curving {} by {turn_deg:.0}° to avoid {}", turn.as_str(), list(&curve_around)));
        } else if turn != TurnDirection::Straight {
            prompt.push_str(&format!(", turning {} by {turn_deg:.0}°", turn.as_str()));
        }
        let avoid_labels: Vec<String> = avoid_idx.iter().map(|&i| objects[i].label.clone()).filter(|l| !curve_around.contains(l)).collect();
        if !avoid_labels.is_empty() {
            prompt.push_str(&format!(", keeping at least {clearance_m:.2} m clear of {}", list(&avoid_labels)));
        }
        match target_idx {
            Some(ti) if parsed.follow => prompt.push_str(&format!(", following the {} and stopping {stop_m:.2} m behind it.", objects[ti].label)),
            Some(ti) => {
                let l = &objects[ti].label;
                prompt.push_str(&match stop_side {
                    StopSide::Front => format!(", then stops {stop_m:.2} m in front of the {l}."),
                    StopSide::Beside => format!(", then stops {stop_m:.2} m beside the {l}, facing it."),
                    StopSide::Behind => format!(", goes round the {l} and stops {stop_m:.2} m behind it, on its far side."),
                    StopSide::At => format!(", then stops right at the {l}."),
                })
            }
            None => prompt.push_str(", then stops."),
        }
        prompt.push_str(" The camera is static; the scene is otherwise unchanged.");

        // Grounding: robot, target, obstacles, others.
        let robot_image = plan.pixel_from_ground(&camera, start[0], start[1]).ok().map(|p| [p.x, p.y]);
        let mut robot_label_text = robot_label(req.robot.kind, yaw0);
        if robot_fix.warning.is_some() {
            robot_label_text = format!("{robot_label_text} [NOT DETECTED: {}]", robot_fix.how);
        }
        let mut grounding = vec![GroundedObject {
            role: ObjectRole::Robot,
            object: SceneObject {
                label: robot_label_text,
                colour: None,
                shape: None,
                image_px: robot_image,
                bbox_px: Some(robot_fix.bbox_px),
                ground_m: Some(start),
                heading_rad: Some(stated_heading_rad(yaw0)),
            },
        }];
        for (i, o) in objects.iter().enumerate() {
            let role = if Some(i) == target_idx {
                ObjectRole::Target
            } else if avoid_idx.contains(&i) {
                ObjectRole::Obstacle
            } else {
                ObjectRole::Other
            };
            grounding.push(GroundedObject { role, object: scene_object(o) });
        }
        let model = match &robot_fix.warning {
            Some(w) => format!("{MODEL}; WARNING: {w}"),
            None => format!("{MODEL}; robot {}", robot_fix.how),
        };
        let mut task = RefinedTask {
            command: req.command.to_string(),
            prompt,
            target: target_idx.map(|i| scene_object(&objects[i])),
            avoid: avoid_idx.iter().map(|&i| scene_object(&objects[i])).collect(),
            clearance_m: Some(clearance_m),
            speed_m_s: Some(speed),
            stop_distance_m: target_idx.map(|_| stop_m),
            stop_side,
            come_back,
            turn,
            turn_deg: (turn != TurnDirection::Straight).then_some(turn_deg),
            grounding,
            provenance: Provenance { backend: "builtin".into(), model, ..Provenance::default() },
        };
        if parsed.speed == SpeedWord::Default {
            fit_speed_to_dream(&mut task, &objects, &camera, &plan, req.robot, start, yaw0);
        }
        // A target the robot cannot reach fails here, naming what is in the way.
        let motion = crate::offline::motion::timing::MotionConfig::default();
        if let Err(e) = crate::offline::motion::timing::plan_motion(&task, &objects, &camera, &plan, req.robot, start, yaw0, &motion) {
            let what = task.target.as_ref().map_or_else(|| "the asked motion".to_string(), |t| format!("the {}", t.label));
            return Err(RefineError::Backend { backend: "builtin".into(), message: format!("{what} cannot be reached: {e}") });
        }
        Ok(task)
    }
}

/// The stop distance of "stop at X" when none is given, m: close, not touching.
pub const AT_STOP_M: f64 = 0.05;

/// Raise a default speed (never an asked one) until the built-in dreamer's motion fits in a
/// Cosmos-length dream (93 frames at 16 fps), within 90 % of the robot's speed limit; the prompt
/// is rewritten with the new speed.
fn fit_speed_to_dream(task: &mut RefinedTask, objects: &[GroundObject], camera: &Camera, plan: &GroundPlane, robot: &RobotConfig, start: [f64; 2], yaw0: f64) {
    let cfg = crate::offline::motion::timing::MotionConfig::default();
    let cap = robot.limits.max_linear_m_s * cfg.limit_fraction;
    let Some(old) = task.speed_m_s else { return };
    let mut speed = old;
    for _ in 0..12 {
        task.speed_m_s = Some(speed);
        match crate::offline::motion::timing::plan_motion(task, objects, camera, plan, robot, start, yaw0, &cfg) {
            Ok(m) if !m.completes_in_video && speed < cap => speed = (speed * 1.2).min(cap),
            _ => break,
        }
    }
    task.speed_m_s = Some(speed);
    if speed != old {
        task.prompt = task.prompt.replacen(&format!("at {old:.2} m/s"), &format!("at {speed:.2} m/s"), 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stated_heading_is_the_labels() {
        let l = robot_label(RobotKind::Quadruped, 0.5);
        assert!((stated_heading_rad(0.5) - 0.5).abs() < 1e-3, "{l}");
        assert!(l.ends_with(&format!("(heading {:.1}°)", stated_heading_rad(0.5).to_degrees())), "{l}");
    }
}
