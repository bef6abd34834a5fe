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
//!   slowly / quickly / at N m/s; stop N m (or cm) before / in front of / short of X; keep N m
//!   clearance; turn / curve / keep left or right. Objects are named by colour and/or shape
//!   ("the blue box", "the green one", "the cylinder").
//! * **Grounding**: objects by colour segmentation ([`crate::offline::scene`]) placed on the ground with
//!   the camera file; the robot by the YOLO detector ([`crate::detect`]). If the detector cannot
//!   run (no model file, no ONNX Runtime) and a [`KnownRobotPose`] was given — or, by default,
//!   a `scene.json` lies beside the scene image (the shipped examples' metadata, of which only
//!   the robot's pose is read) — that pose is used instead and a `WARNING` says so on stderr and
//!   in the task's provenance and robot label — never silently.
//! * **Robot heading**: a detection box does not tell which way the robot faces; the built-in
//!   assumes it faces away from the camera (plan +x), as in the paper's third-person setups and
//!   every shipped example. A known pose carries its own heading. Either way the robot's
//!   grounding carries it in [`SceneObject::heading_rad`] (what `dream::builtin` starts the
//!   robot with), and its label states it for people (`"(heading N°)"`).
//!
//! A command it cannot ground fails with [`RefineError::NotGrounded`], naming what is missing and
//! what was found: "no blue object found in the scene; found: red box, green cylinder".


use hw_config::robot::RobotKind;
use hw_config::RobotConfig;
use image::RgbImage;

use super::{GroundedObject, ObjectRole, Provenance, RefineError, RefineRequest, RefinedTask, Refiner, SceneObject, TurnDirection};
use crate::detect::track::classes_for_kind;
use crate::detect::{DetectError, Detector, DetectorConfig};
use crate::geometry::{Camera, GroundPlane};
use crate::geometry::ground_pose::{fit_ground_pose, BodyBox, BoundingBox, GroundFitConfig, YawPrior};
use crate::offline::body_box_px;
use crate::offline::scene::{find_objects, ColourName, GroundObject, SegmentConfig, ShapeName};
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

/// How an object is named in a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectRef {
    /// Colour word, if any.
    pub colour: Option<ColourName>,
    /// Shape word, if any.
    pub shape: Option<ShapeName>,
}

impl ObjectRef {
    /// "blue box", "blue object", "box".
    pub fn describe(&self) -> String {
        match (self.colour, self.shape) {
            (Some(c), Some(s)) => format!("{} {}", c.as_str(), s.as_str()),
            (Some(c), None) => format!("{} object", c.as_str()),
            (None, Some(s)) => s.as_str().to_string(),
            (None, None) => "object".to_string(),
        }
    }

    fn matches(&self, o: &GroundObject) -> bool {
        self.colour.is_none_or(|c| c == o.colour) && self.shape.is_none_or(|s| s == o.shape)
    }
}

/// Speed words.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedWord {
    /// None given.
    Default,
    /// "slowly", "carefully".
    Slow,
    /// "quickly", "fast".
    Fast,
    /// "at N m/s".
    Exact(f64),
}

/// What a command asks for, before grounding.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedCommand {
    /// The destination, if named.
    pub target: Option<ObjectRef>,
    /// Whether the verb was "follow".
    pub follow: bool,
    /// Objects to keep clear of.
    pub avoid: Vec<ObjectRef>,
    /// "avoid the obstacles / everything": every object but the target.
    pub avoid_all: bool,
    /// Speed.
    pub speed: SpeedWord,
    /// Stop distance, m.
    pub stop_m: Option<f64>,
    /// Clearance, m.
    pub clearance_m: Option<f64>,
    /// Turn preference.
    pub turn: Option<TurnDirection>,
    /// Turn magnitude, degrees.
    pub turn_deg: Option<f64>,
}

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    None,
    Target,
    Avoid,
}

const MOTION_VERBS: &[&str] = &[
    "go", "drive", "navigate", "move", "walk", "head", "proceed", "travel", "approach", "reach", "get", "come", "run",
    "trot", "roll", "return", "continue",
];
const AVOID_WORDS: &[&str] = &["avoid", "avoiding", "dodge", "dodging", "around", "past", "bypass", "circumvent", "evade"];
const ALL_WORDS: &[&str] = &["obstacles", "obstacle", "everything", "objects", "things", "others", "rest"];
const GENERIC_NOUNS: &[&str] = &["object", "one", "thing", "target", "goal", "marker", "item"];

fn tokenize(command: &str) -> Vec<String> {
    let mut s = String::with_capacity(command.len() + 16);
    for ch in command.to_lowercase().chars() {
        match ch {
            ',' | ';' | '!' | '?' => s.push_str(" , "),
            '.' => s.push('.'),
            '°' => s.push_str(" deg "),
            c if c.is_alphanumeric() || c == '/' || c == '-' => s.push(c),
            _ => s.push(' '),
        }
    }
    let mut out = Vec::new();
    for t in s.split_whitespace() {
        let t = t.trim_end_matches('.');
        if t.is_empty() {
            out.push(",".to_string());
            continue;
        }
        // Split "0.5m", "30cm", "0.4m/s", "30deg".
        let digits: String = t.chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
        if !digits.is_empty() && digits.len() < t.len() && digits.parse::<f64>().is_ok() {
            out.push(digits.clone());
            out.push(t[digits.len()..].to_string());
        } else {
            out.push(t.to_string());
        }
    }
    out
}

fn unit_scale(unit: &str) -> Option<f64> {
    match unit {
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Some(0.01),
        "mm" => Some(0.001),
        _ => None,
    }
}

/// Parse a navigation command (see the module doc for what is understood).
pub fn parse_command(command: &str) -> ParsedCommand {
    let t = tokenize(command);
    let mut p = ParsedCommand {
        target: None,
        follow: false,
        avoid: Vec::new(),
        avoid_all: false,
        speed: SpeedWord::Default,
        stop_m: None,
        clearance_m: None,
        turn: None,
        turn_deg: None,
    };
    let mut mode = Mode::None;
    let mut clause_start = 0;
    let word = |i: usize| t.get(i).map(String::as_str).unwrap_or("");
    let mut i = 0;
    while i < t.len() {
        let w = word(i);
        if w == "," || w == "then" {
            clause_start = i + 1;
        }
        // Numbers with units.
        if let Ok(v) = w.parse::<f64>() {
            let u = word(i + 1);
            let clause: Vec<&str> = t[clause_start..i].iter().map(String::as_str).collect();
            if u == "m/s" || (u == "m" && word(i + 2) == "/s") || (unit_scale(u).is_some() && word(i + 2) == "per" && word(i + 3).starts_with("sec")) {
                p.speed = SpeedWord::Exact(v);
                i += 2;
                continue;
            }
            if u == "deg" || u == "degrees" || u == "degree" {
                p.turn_deg = Some(v);
                i += 2;
                continue;
            }
            if let Some(scale) = unit_scale(u) {
                let d = v * scale;
                let after = [word(i + 2), word(i + 3)];
                let clearance_word = |c: &str| c.starts_with("clear") || c == "distance" || c == "margin" || c == "away";
                if (clause.iter().any(|c| clearance_word(c)) || after.iter().any(|c| clearance_word(c))) && !clause.contains(&"stop") {
                    p.clearance_m = Some(d);
                } else {
                    p.stop_m = Some(d);
                }
                i += 2;
                continue;
            }
        }
        match w {
            "slowly" | "slow" | "carefully" | "gently" | "cautiously" => p.speed = SpeedWord::Slow,
            "quickly" | "fast" | "quick" | "rapidly" | "hurry" | "swiftly" => p.speed = SpeedWord::Fast,
            "left" => p.turn = Some(TurnDirection::Left),
            "right" => p.turn = Some(TurnDirection::Right),
            "follow" | "following" => {
                p.follow = true;
                mode = Mode::Target;
            }
            // "stop ... before X" names the target again (or "it").
            "stop" | "stopping" | "halt" | "park" if p.target.is_some() => mode = Mode::None,
            "clear" if word(i + 1) == "of" => {
                mode = Mode::Avoid;
                i += 1;
            }
            "away" if word(i + 1) == "from" => {
                mode = Mode::Avoid;
                i += 1;
            }
            "without" => mode = Mode::Avoid,
            "to" | "towards" | "toward" | "at" if mode != Mode::Avoid => mode = Mode::Target,
            "and" | "," if mode == Mode::Avoid => {}
            _ if MOTION_VERBS.contains(&w) => mode = Mode::Target,
            _ if AVOID_WORDS.contains(&w) => mode = Mode::Avoid,
            _ => {}
        }
        if mode == Mode::Avoid && ALL_WORDS.contains(&w) {
            p.avoid_all = true;
        }
        // Object phrases: [colour] [shape | generic noun].
        let colour = ColourName::parse(w);
        let shape_here = ShapeName::parse(w);
        if colour.is_some() || shape_here.is_some() {
            let mut shape = shape_here;
            let mut used = 1;
            if colour.is_some() {
                let next = word(i + 1);
                if let Some(s) = ShapeName::parse(next) {
                    shape = Some(s);
                    used = 2;
                } else if GENERIC_NOUNS.contains(&next) {
                    used = 2;
                }
            }
            let r = ObjectRef { colour, shape };
            match mode {
                Mode::Avoid => {
                    if !p.avoid.contains(&r) {
                        p.avoid.push(r);
                    }
                }
                Mode::Target | Mode::None => {
                    if p.target.is_none() {
                        p.target = Some(r);
                    }
                }
            }
            i += used;
            continue;
        }
        i += 1;
    }
    p
}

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
    let best = dets.iter().filter(|d| classes.contains(&d.class_name.as_str())).max_by(|a, b| a.score.total_cmp(&b.score));
    let Some(d) = best else {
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

        // Ground the target.
        let target_idx = match &parsed.target {
            Some(r) => {
                let hits: Vec<usize> = (0..objects.len()).filter(|&i| r.matches(&objects[i])).collect();
                match hits.len() {
                    0 => return Err(not_found(r, &objects)),
                    1 => Some(hits[0]),
                    n => {
                        return Err(RefineError::NotGrounded {
                            missing: format!("\"the {}\" is ambiguous: {n} of them are in the scene (name the colour and shape)", r.describe()),
                            found: objects.iter().map(|o| o.label.clone()).collect(),
                        })
                    }
                }
            }
            None => None,
        };
        if target_idx.is_none() && parsed.turn.is_none() {
            return Err(RefineError::NotGrounded {
                missing: "the command names no destination the built-in refiner understands (try \"drive to the blue box\")".into(),
                found: objects.iter().map(|o| o.label.clone()).collect(),
            });
        }
        // Ground the objects to avoid.
        let mut avoid_idx: Vec<usize> = Vec::new();
        for r in &parsed.avoid {
            let hits: Vec<usize> = (0..objects.len()).filter(|&i| Some(i) != target_idx && r.matches(&objects[i])).collect();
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
        let stop_m = parsed.stop_m.unwrap_or(if parsed.follow { 0.5 } else { cfg.default_stop_m });
        let clearance_m = parsed.clearance_m.unwrap_or(cfg.default_clearance_m);
        let start = robot_fix.ground_m;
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
        let mut prompt = format!("The robot {verb} forward at {speed:.2} m/s");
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
            Some(ti) => prompt.push_str(&format!(", then stops {stop_m:.2} m in front of the {}.", objects[ti].label)),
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
            turn,
            turn_deg: (turn != TurnDirection::Straight).then_some(turn_deg),
            grounding,
            provenance: Provenance { backend: "builtin".into(), model },
        };
        if parsed.speed == SpeedWord::Default {
            fit_speed_to_dream(&mut task, &objects, &camera, &plan, req.robot, start, yaw0);
        }
        Ok(task)
    }
}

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

    fn r(c: Option<ColourName>, s: Option<ShapeName>) -> ObjectRef {
        ObjectRef { colour: c, shape: s }
    }

    #[test]
    fn parses_targets_avoid_lists_speeds_and_distances() {
        let p = parse_command("Go to the red box slowly and stop 0.5 m before it");
        assert_eq!(p.target, Some(r(Some(ColourName::Red), Some(ShapeName::Box))));
        assert_eq!((p.speed, p.stop_m), (SpeedWord::Slow, Some(0.5)));
        let p = parse_command("go to the red box, keep clear of the yellow cylinder, the purple box and the green cylinder");
        assert_eq!(p.avoid.len(), 3);
        assert_eq!(p.avoid[1], r(Some(ColourName::Purple), Some(ShapeName::Box)));
        let p = parse_command("walk to the red box and avoid the obstacles");
        assert!(p.avoid_all && p.avoid.is_empty());
        let p = parse_command("turn left and drive to the blue one at 0.3 m/s, stop 30cm in front of it");
        assert_eq!(p.target, Some(r(Some(ColourName::Blue), None)));
        assert_eq!((p.turn, p.speed, p.stop_m), (Some(TurnDirection::Left), SpeedWord::Exact(0.3), Some(0.3)));
        let p = parse_command("navigate quickly to the cylinder keeping 0.4 m clearance from the green box");
        assert_eq!(p.target, Some(r(None, Some(ShapeName::Cylinder))));
        assert_eq!((p.speed, p.clearance_m, p.stop_m), (SpeedWord::Fast, Some(0.4), None));
        let p = parse_command("follow the orange cube");
        assert!(p.follow);
        assert_eq!(p.target, Some(r(Some(ColourName::Orange), Some(ShapeName::Box))));
        let p = parse_command("drive to the blue box and keep away from the green cylinder, keep a distance of 0.4 m");
        assert_eq!(p.avoid, vec![r(Some(ColourName::Green), Some(ShapeName::Cylinder))]);
        assert_eq!(p.clearance_m, Some(0.4));
    }

    #[test]
    fn the_stated_heading_is_the_labels() {
        let l = robot_label(RobotKind::Quadruped, 0.5);
        assert!((stated_heading_rad(0.5) - 0.5).abs() < 1e-3, "{l}");
        assert!(l.ends_with(&format!("(heading {:.1}°)", stated_heading_rad(0.5).to_degrees())), "{l}");
    }
}
