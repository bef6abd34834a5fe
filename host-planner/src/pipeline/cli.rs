//! The `plan`, `extract` and `demo` subcommands of `dreamtonav` (argument structs and their run
//! functions; `main.rs` only registers them).
//!
//! Exit codes ([`super::exit_code`]): 0 ok · 2 bad command line · 3 bad input file (config,
//! video, camera not matching the video, robot file of the wrong kind) · 4 extraction failed
//! (robot never found, long gaps, path too short) · 5 missing dependency (ffmpeg, ONNX Runtime,
//! detector model) · 6 refiner/dreamer failed · 7 output folder not writable · 8 `demo --execute`:
//! the simulated robot did not reach the goal or the runtime could not run · 130 cancelled.
//!
//! Progress goes to stderr (a line per stage, updated in place on a terminal); `--json` prints
//! one JSON object with the outcome (or the error and its exit code) on stdout.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use hw_config::{CameraConfig, RobotConfig};
use serde_json::json;

use super::{exit_code, extract, DetectionSource, ExtractOutcome, ExtractRequest, PipelineError};
use crate::camera_motion::CameraMotionConfig;
use crate::cancel::CancelToken;
use crate::detect::{DetectorConfig, ExecutionProvider, SHIPPED_MODEL};
use crate::dream::{Dream, DreamRequest, Dreamer};
use crate::refine::{RefineRequest, Refiner};
use crate::trajectory::{PoseMethod, TrajectoryConfig};

/// The detector's model and runtime (every subcommand that detects, `demo` included).
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// The YOLO ONNX model.
    #[arg(long, value_name = "FILE", default_value = SHIPPED_MODEL)]
    pub model: PathBuf,
    /// The ONNX Runtime library (file or folder); default: ORT_DYLIB_PATH, then pip's onnxruntime.
    #[arg(long, value_name = "PATH")]
    pub onnxruntime: Option<PathBuf>,
    /// The OpenVINO C library (file or folder) for `--provider openvino`; default:
    /// OPENVINO_LIB_PATH, then pip's openvino.
    #[arg(long, value_name = "PATH")]
    pub openvino: Option<PathBuf>,
    /// Execution provider: cpu, cuda[:N], tensorrt[:N], tensorrt-fp16[:N] (ONNX Runtime), or
    /// openvino / openvino-bf16 (the same model through Intel's OpenVINO runtime on the CPU;
    /// `pip install openvino==2026.5.0`).
    #[arg(long, default_value = "cpu")]
    pub provider: String,
}

/// Detector options shared by `plan` and `extract`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// The model and runtime.
    #[command(flatten)]
    pub runtime: ModelArgs,
    /// Pad every frame to the model's full square input even when it accepts any size (the
    /// default for such a model is the smallest stride-aligned rectangle: same pixels, less work).
    #[arg(long)]
    pub square_input: bool,
    /// Take the robot's boxes from a CSV (`frame,x0,y0,x1,y1[,class[,score]]`, pixels) instead of
    /// running the detector.
    #[arg(long, value_name = "CSV")]
    pub boxes: Option<PathBuf>,
}

/// Extraction options shared by the subcommands.
#[derive(Debug, Clone, clap::Args)]
pub struct ExtractionArgs {
    /// How the robot's ground position is measured from its box.
    #[arg(long, value_enum, default_value = "ground-fit")]
    pub method: MethodArg,
    /// Longest run of frames without the robot that is interpolated.
    #[arg(long, default_value_t = 8)]
    pub max_gap_frames: usize,
    /// Goal tolerance written into the plan, m.
    #[arg(long, default_value_t = 0.05)]
    pub goal_tolerance_m: f64,
    /// Speed cap for the plan, m/s (default: the robot's limit, or the task's speed).
    #[arg(long)]
    pub speed_m_s: Option<f64>,
    /// Do not write annotated.mp4.
    #[arg(long)]
    pub no_video: bool,
    /// Print one JSON object with the outcome on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `--method` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// The ground-constrained fit of the body box (default).
    GroundFit,
    /// The paper's IPPE on the detection's corners.
    IppeBbox,
}

impl From<MethodArg> for PoseMethod {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::GroundFit => PoseMethod::GroundFit,
            MethodArg::IppeBbox => PoseMethod::IppeBbox,
        }
    }
}

/// `dreamtonav extract`: a plan from a video made elsewhere.
#[derive(Debug, Clone, clap::Args)]
pub struct ExtractArgs {
    /// The video (MP4/H.264, or a folder of numbered PNG/JPEG frames).
    #[arg(long, value_name = "VIDEO")]
    pub video: PathBuf,
    /// The robot file (TOML).
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: PathBuf,
    /// The camera of the video's first frame, at the video's resolution (TOML).
    #[arg(long, value_name = "CAMERA.toml")]
    pub camera: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Ground-truth CSV of the robot (`frame,t,x,y,yaw`, plan frame), to score the extraction.
    #[arg(long, value_name = "CSV")]
    pub ground_truth: Option<PathBuf>,
    /// Detector.
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Extraction.
    #[command(flatten)]
    pub extraction: ExtractionArgs,
}

/// `dreamtonav plan`: the whole pipeline from a scene photo and a command.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    /// The scene image (PNG/JPEG) with the robot in it.
    #[arg(long, value_name = "SCENE")]
    pub image: PathBuf,
    /// The command, e.g. "drive to the blue box".
    #[arg(long, value_name = "TEXT")]
    pub prompt: String,
    /// The robot file (TOML).
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: PathBuf,
    /// The camera that took the scene image (TOML).
    #[arg(long, value_name = "CAMERA.toml")]
    pub camera: PathBuf,
    /// Refiner backend: builtin (offline) or openai (a VLM server; see --refiner-opt).
    #[arg(long, default_value = "builtin")]
    pub refiner: String,
    /// Refiner setting `key=value` (repeatable), e.g. base_url=http://gpu:8000/v1.
    #[arg(long = "refiner-opt", value_name = "KEY=VALUE")]
    pub refiner_opts: Vec<String>,
    /// Dreamer backend: builtin (offline), cosmos (a local Cosmos-Predict 2.5 checkout) or
    /// cosmos-http (a NIM-style server).
    #[arg(long, default_value = "builtin")]
    pub dreamer: String,
    /// Dreamer setting `key=value` (repeatable).
    #[arg(long = "dreamer-opt", value_name = "KEY=VALUE")]
    pub dreamer_opts: Vec<String>,
    /// Generation seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Generate a new dream even when the cache holds one for the same request.
    #[arg(long)]
    pub no_cache: bool,
    /// Dream cache folder (default: $XDG_CACHE_HOME/dreamtonav/dreams or ~/.cache/dreamtonav/dreams).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Detector.
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Extraction.
    #[command(flatten)]
    pub extraction: ExtractionArgs,
}

/// `dreamtonav demo`: `plan` on a shipped example with the offline backends.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Example: ugv-red-blue, ugv-cylinder or quadruped-obstacles (host-planner/examples/).
    #[arg(long, default_value = "ugv-red-blue")]
    pub example: String,
    /// Which command of the example's commands.txt (0-based).
    #[arg(long, default_value_t = 0)]
    pub command_index: usize,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "dreamtonav-demo")]
    pub out: PathBuf,
    /// Print one JSON object with the outcome on stdout.
    #[arg(long)]
    pub json: bool,
    /// After planning, run the robot runtime (`dtn-robot`, next to this executable or on PATH)
    /// on a simulated robot, send it the plan over TCP and plot the executed path against the
    /// plan (executed.csv, executed_vs_plan.png, report.json's "execution").
    #[arg(long)]
    pub execute: bool,
    /// The detector's model and runtime.
    #[command(flatten)]
    pub runtime: ModelArgs,
}

struct Progress {
    enabled: bool,
    tty: bool,
    last: String,
}

impl Progress {
    fn new(json: bool) -> Self {
        Self { enabled: true, tty: std::io::stderr().is_terminal() && !json, last: String::new() }
    }

    fn stage(&mut self, stage: &str, done: u64, total: u64) {
        if !self.enabled {
            return;
        }
        let mut e = std::io::stderr();
        if self.tty {
            let width = 30usize;
            let filled = if total > 0 { (done as usize * width / total as usize).min(width) } else { 0 };
            let _ = write!(e, "\r{stage:<24} [{}{}] {done}/{total}", "#".repeat(filled), "-".repeat(width - filled));
            if done >= total {
                let _ = writeln!(e);
            }
        } else if self.last != stage || done >= total {
            if done >= total || self.last != stage {
                let _ = writeln!(e, "{stage}: {done}/{total}");
            }
            self.last = stage.to_string();
        }
    }

    fn note(&self, text: &str) {
        if self.enabled {
            let _ = writeln!(std::io::stderr(), "{text}");
        }
    }
}

fn fail(json: bool, code: u8, message: &str) -> ExitCode {
    if json {
        println!("{}", json!({ "ok": false, "exit_code": code, "error": message }));
    }
    eprintln!("dreamtonav: error: {message}");
    ExitCode::from(code)
}

fn load_robot(path: &Path) -> Result<RobotConfig, String> {
    RobotConfig::load(path).map_err(|e| e.to_string())
}

fn load_camera(path: &Path) -> Result<CameraConfig, String> {
    CameraConfig::load(path).map_err(|e| e.to_string())
}

fn detection_source(d: &DetectorArgs) -> Result<DetectionSource, PipelineError> {
    if let Some(b) = &d.boxes {
        return Ok(DetectionSource::BoxesFile(b.clone()));
    }
    Ok(DetectionSource::Model(d.config()?))
}

impl DetectorArgs {
    /// The detector these options describe.
    fn config(&self) -> Result<DetectorConfig, PipelineError> {
        let mut cfg = DetectorConfig::new(super::resolve_model(&self.runtime.model));
        cfg.onnxruntime = self.runtime.onnxruntime.clone();
        cfg.openvino = self.runtime.openvino.clone();
        cfg.execution_provider = ExecutionProvider::parse(&self.runtime.provider)?;
        cfg.square_input = self.square_input;
        Ok(cfg)
    }
}

fn now_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

fn summary(out: &ExtractOutcome, out_dir: &Path) -> serde_json::Value {
    json!({
        "ok": true,
        "out": out_dir.display().to_string(),
        "files": out.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "plan": { "plan_id": out.plan.plan_id.0, "robot": out.plan.robot.as_str(), "waypoints": out.plan.waypoints.len(), "length_m": out.plan.path_length_m(),
                  "start": { "x_m": out.plan.start.x_m(), "y_m": out.plan.start.y_m(), "yaw_rad": out.plan.start.yaw_rad() },
                  "goal": out.plan.waypoints.last().map(|w| json!({ "x_m": w.x_m(), "y_m": w.y_m() })) },
        "trajectory": out.trajectory.stats,
        "ground_truth": out.truth,
        "timings_s": out.timings.iter().map(|(k, v)| json!({ "stage": k, "seconds": v })).collect::<Vec<_>>(),
    })
}

fn print_outcome(out: &ExtractOutcome, out_dir: &Path, json_out: bool) {
    if json_out {
        println!("{}", summary(out, out_dir));
        return;
    }
    let goal = out.plan.waypoints.last();
    println!(
        "plan {} for {}: {} waypoints, {:.2} m, start ({:.3}, {:.3}) m heading {:.1}°, goal ({:.3}, {:.3}) m",
        out.plan.plan_id.0,
        out.plan.robot.as_str(),
        out.plan.waypoints.len(),
        out.plan.path_length_m(),
        out.plan.start.x_m(),
        out.plan.start.y_m(),
        out.plan.start.yaw_rad().to_degrees(),
        goal.map_or(0.0, |w| w.x_m()),
        goal.map_or(0.0, |w| w.y_m()),
    );
    let s = out.trajectory.stats;
    println!("robot seen in {}/{} frames ({} bridged, {} interpolated, {} rejected)", s.detected, s.frames, s.bridged, s.interpolated, s.rejected);
    if let Some(t) = out.truth {
        println!("against ground truth: ATE RMSE {:.3} m, final-position error {:.3} m, max {:.3} m", t.ate_rmse_m, t.final_position_error_m, t.max_error_m);
    }
    let stages: Vec<String> = out.timings.iter().map(|(k, v)| format!("{k} {v:.2}s")).collect();
    println!("timings: {}", stages.join(", "));
    println!("outputs in {}:", out_dir.display());
    for f in &out.files {
        println!("  {}", f.display());
    }
}

struct Common<'a> {
    video: &'a Path,
    camera_file: &'a Path,
    camera: &'a CameraConfig,
    robot_file: &'a Path,
    robot: &'a RobotConfig,
    ground_truth: Option<&'a Path>,
    out: &'a Path,
    requested_speed: Option<f64>,
    extra: serde_json::Map<String, serde_json::Value>,
    extra_timings: Vec<(String, f64)>,
}

/// A token that Ctrl-C (SIGINT) and SIGTERM set: long stages poll it, a Cosmos child process
/// group is stopped, and the run ends with exit code 130 without writing a plan.
fn signal_cancel_token() -> CancelToken {
    let token = CancelToken::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(signal, token.as_flag()) {
            eprintln!("warning: cannot install the handler for signal {signal}: {e} (Ctrl-C will kill the run outright)");
        }
    }
    token
}

fn run_extraction(c: Common<'_>, d: &DetectorArgs, e: &ExtractionArgs, progress: &mut Progress) -> Result<ExtractOutcome, PipelineError> {
    let cancel = signal_cancel_token();
    let trajectory = TrajectoryConfig { method: e.method.into(), max_gap_frames: e.max_gap_frames, ..TrajectoryConfig::default() };
    let mut cb = |stage: &str, done: u64, total: u64| progress.stage(stage, done, total);
    extract(ExtractRequest {
        video: c.video,
        camera_file: c.camera_file,
        camera: c.camera,
        robot_file: c.robot_file,
        robot: c.robot,
        detections: detection_source(d)?,
        trajectory,
        camera_motion: CameraMotionConfig::default(),
        out: c.out,
        ground_truth: c.ground_truth,
        annotate_video: !e.no_video,
        requested_speed_m_s: e.speed_m_s.or(c.requested_speed),
        goal_tolerance_m: e.goal_tolerance_m,
        plan_id: (now_ms() / 1000) as u32,
        created_unix_ms: now_ms(),
        extra_report: c.extra,
        extra_timings: c.extra_timings,
        cancel: &cancel,
        progress: &mut cb,
    })
}

/// Runs `dreamtonav extract`.
pub fn run_extract(a: &ExtractArgs) -> anyhow::Result<ExitCode> {
    let json_out = a.extraction.json;
    let (robot, camera) = match load_robot(&a.robot).and_then(|r| Ok((r, load_camera(&a.camera)?))) {
        Ok(rc) => rc,
        Err(m) => return Ok(fail(json_out, exit_code::BAD_INPUT, &m)),
    };
    let mut progress = Progress::new(json_out);
    let c = Common {
        video: &a.video,
        camera_file: &a.camera,
        camera: &camera,
        robot_file: &a.robot,
        robot: &robot,
        ground_truth: a.ground_truth.as_deref(),
        out: &a.out,
        requested_speed: None,
        extra: serde_json::Map::new(),
        extra_timings: Vec::new(),
    };
    match run_extraction(c, &a.detector, &a.extraction, &mut progress) {
        Ok(out) => {
            print_outcome(&out, &a.out, json_out);
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Ok(fail(json_out, e.exit_code(), &e.to_string())),
    }
}

fn make_refiner(name: &str, opts: &[String], detector: &DetectorArgs) -> Result<Box<dyn Refiner>, String> {
    use crate::refine::builtin::{BuiltinRefiner, BuiltinRefinerConfig};
    use crate::refine::openai::{OpenAiConfig, OpenAiRefiner};
    match name {
        "builtin" => {
            // The built-in refiner finds the robot with the same detector the extraction uses.
            let det = detector.config().map_err(|e| e.to_string())?;
            Ok(Box::new(BuiltinRefiner::new(BuiltinRefinerConfig { detector: Some(det), ..BuiltinRefinerConfig::default() })))
        }
        "openai" => {
            let cfg = OpenAiConfig::default().with_options(opts).map_err(|e| e.to_string())?;
            Ok(Box::new(OpenAiRefiner::new(cfg).map_err(|e| e.to_string())?))
        }
        other => Err(format!("--refiner {other}: unknown backend (builtin or openai)")),
    }
}

fn make_dreamer(name: &str, opts: &[String]) -> Result<Box<dyn Dreamer>, String> {
    use crate::dream::builtin::{BuiltinDreamer, BuiltinDreamerConfig};
    use crate::dream::cosmos::{CosmosCommandConfig, CosmosCommandDreamer, CosmosHttpConfig, CosmosHttpDreamer};
    match name {
        "builtin" => Ok(Box::new(BuiltinDreamer::new(BuiltinDreamerConfig::default()))),
        "cosmos" => {
            let cfg = CosmosCommandConfig::default().with_options(opts).map_err(|e| e.to_string())?;
            Ok(Box::new(CosmosCommandDreamer::new(cfg).map_err(|e| e.to_string())?))
        }
        "cosmos-http" => {
            let cfg = CosmosHttpConfig::default().with_options(opts).map_err(|e| e.to_string())?;
            Ok(Box::new(CosmosHttpDreamer::new(cfg).map_err(|e| e.to_string())?))
        }
        other => Err(format!("--dreamer {other}: unknown backend (builtin, cosmos or cosmos-http)")),
    }
}

/// The camera of the dream's frames: the captured camera after the video model's resize + crop.
fn dream_camera(captured: &CameraConfig, dream: &Dream) -> CameraConfig {
    let cam = crate::geometry::camera::Camera::from_config(captured).after(&dream.transform);
    let mut c = captured.clone();
    c.image.width = cam.width_px;
    c.image.height = cam.height_px;
    c.intrinsics.fx = cam.fx;
    c.intrinsics.fy = cam.fy;
    c.intrinsics.cx = cam.cx;
    c.intrinsics.cy = cam.cy;
    c
}

/// Runs `dreamtonav plan`.
pub fn run_plan(a: &PlanArgs) -> anyhow::Result<ExitCode> {
    let json_out = a.extraction.json;
    let (robot, camera) = match load_robot(&a.robot).and_then(|r| Ok((r, load_camera(&a.camera)?))) {
        Ok(rc) => rc,
        Err(m) => return Ok(fail(json_out, exit_code::BAD_INPUT, &m)),
    };
    let scene_bytes = match std::fs::read(&a.image) {
        Ok(b) => b,
        Err(e) => return Ok(fail(json_out, exit_code::BAD_INPUT, &format!("{}: {e}", a.image.display()))),
    };
    // A missing detector fails before the refiner and the dreamer spend anything.
    let model = super::resolve_model(&a.detector.runtime.model);
    if a.detector.boxes.is_none() && !model.is_file() {
        return Ok(fail(json_out, exit_code::MISSING_DEPENDENCY, &crate::detect::DetectError::ModelNotFound { path: model }.to_string()));
    }
    let refiner = match make_refiner(&a.refiner, &a.refiner_opts, &a.detector) {
        Ok(r) => r,
        Err(m) => return Ok(fail(json_out, exit_code::BAD_INPUT, &m)),
    };
    let dreamer = match make_dreamer(&a.dreamer, &a.dreamer_opts) {
        Ok(d) => d,
        Err(m) => return Ok(fail(json_out, exit_code::BAD_INPUT, &m)),
    };
    // Content-addressed cache: the same scene, prompt, seed, model and settings never pay twice.
    let dreamer: Box<dyn Dreamer> = match a.cache_dir.clone().or_else(crate::dream::cache::DreamCache::default_dir) {
        Some(dir) => Box::new(crate::dream::cache::CachedDreamer::new(dreamer, crate::dream::cache::DreamCache::new(dir), a.no_cache)),
        None => dreamer,
    };
    let mut progress = Progress::new(json_out);
    let cancel = signal_cancel_token();
    progress.note(&format!("refine ({}): {}", refiner.name(), a.prompt));
    let t = Instant::now();
    let task = match refiner.refine(&RefineRequest { scene_path: &a.image, scene_bytes: &scene_bytes, command: &a.prompt, robot: &robot, camera: &camera, cancel: &cancel }) {
        Ok(t) => t,
        Err(crate::refine::RefineError::Cancelled) => return Ok(fail(json_out, exit_code::CANCELLED, "cancelled")),
        Err(e) => return Ok(fail(json_out, exit_code::BACKEND_FAILED, &format!("refine ({}): {e}", refiner.name()))),
    };
    let refine_s = t.elapsed().as_secs_f64();
    progress.note(&format!("refined: {}", task.prompt));
    let dream_dir = a.out.join("dream");
    progress.note(&format!("dream ({}) into {}", dreamer.name(), dream_dir.display()));
    let t = Instant::now();
    let dream = match dreamer.dream(&DreamRequest { scene_path: &a.image, task: &task, camera: &camera, robot: &robot, seed: a.seed, out_dir: &dream_dir, cancel: &cancel }) {
        Ok(d) => d,
        Err(crate::dream::DreamError::Cancelled) => return Ok(fail(json_out, exit_code::CANCELLED, "cancelled")),
        Err(e) => return Ok(fail(json_out, exit_code::BACKEND_FAILED, &format!("dream ({}): {e}", dreamer.name()))),
    };
    let dream_s = t.elapsed().as_secs_f64();
    let frame_camera = dream_camera(&camera, &dream);
    let mut extra = serde_json::Map::new();
    extra.insert("task".into(), serde_json::to_value(&task).unwrap_or_default());
    extra.insert("dream".into(), serde_json::to_value(&dream).unwrap_or_default());
    extra.insert("scene_image".into(), json!(a.image.display().to_string()));
    let c = Common {
        video: &dream.video,
        camera_file: &a.camera,
        camera: &frame_camera,
        robot_file: &a.robot,
        robot: &robot,
        ground_truth: dream.ground_truth.as_deref(),
        out: &a.out,
        requested_speed: task.speed_m_s,
        extra,
        extra_timings: vec![("refine".into(), refine_s), ("dream".into(), dream_s)],
    };
    match run_extraction(c, &a.detector, &a.extraction, &mut progress) {
        Ok(out) => {
            print_outcome(&out, &a.out, json_out);
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Ok(fail(json_out, e.exit_code(), &e.to_string())),
    }
}

/// The shipped examples' folder (host-planner/examples, found from the build's source tree).
pub fn examples_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

/// Runs `dreamtonav demo`.
pub fn run_demo(a: &DemoArgs) -> anyhow::Result<ExitCode> {
    let dir = examples_dir().join(&a.example);
    if !dir.is_dir() {
        let names: Vec<String> = std::fs::read_dir(examples_dir())
            .map(|r| r.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        return Ok(fail(a.json, exit_code::BAD_INPUT, &format!("--example {}: no such example in {} (have: {})", a.example, examples_dir().display(), names.join(", "))));
    }
    let commands: Vec<String> = std::fs::read_to_string(dir.join("commands.txt"))
        .unwrap_or_default()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect();
    let Some(prompt) = commands.get(a.command_index).cloned() else {
        return Ok(fail(a.json, exit_code::BAD_INPUT, &format!("--command-index {}: {} has {} commands", a.command_index, dir.join("commands.txt").display(), commands.len())));
    };
    if !a.json {
        eprintln!("demo: example {} — \"{prompt}\" (offline built-in refiner and dreamer)", a.example);
    }
    let plan = PlanArgs {
        image: dir.join("scene.png"),
        prompt,
        robot: dir.join("robot.toml"),
        camera: dir.join("camera.toml"),
        refiner: "builtin".into(),
        refiner_opts: Vec::new(),
        dreamer: "builtin".into(),
        dreamer_opts: Vec::new(),
        seed: 0,
        // The built-in dreamer is cheap and deterministic: the demo always runs it.
        no_cache: true,
        cache_dir: None,
        out: a.out.clone(),
        detector: DetectorArgs { runtime: a.runtime.clone(), boxes: None, square_input: false },
        extraction: ExtractionArgs { method: MethodArg::GroundFit, max_gap_frames: 8, goal_tolerance_m: 0.05, speed_m_s: None, no_video: false, json: a.json },
    };
    let code = run_plan(&plan)?;
    if code != ExitCode::SUCCESS {
        return Ok(code);
    }
    if a.execute {
        return execute_demo_plan(a, &plan.robot);
    }
    if !a.json {
        println!("demo done: open {}/overlay.png, plot.png and annotated.mp4; send the plan with `dreamtonav send --robot HOST:7450 --key robot.key {}/plan.json`", a.out.display(), a.out.display());
    }
    Ok(code)
}

/// `demo --execute`: the plan just written, on a simulated robot ([`crate::execute`]).
fn execute_demo_plan(a: &DemoArgs, robot_file: &Path) -> anyhow::Result<ExitCode> {
    use crate::execute::{execute_plan, find_dtn_robot, ExecuteConfig};
    let plan_path = a.out.join("plan.json");
    let file = plan_path.display().to_string();
    let plan = match crate::link::plan_file::PlanFile::load(&plan_path).and_then(|p| p.to_plan(&file)) {
        Ok(p) => p,
        Err(e) => return Ok(fail(a.json, exit_code::INTERNAL, &e.to_string())),
    };
    let robot = match load_robot(robot_file) {
        Ok(r) => r,
        Err(m) => return Ok(fail(a.json, exit_code::BAD_INPUT, &m)),
    };
    let bin = match find_dtn_robot() {
        Ok(b) => b,
        Err(e) => return Ok(fail(a.json, exit_code::EXECUTION_FAILED, &e.to_string())),
    };
    let json_out = a.json;
    let mut progress = |m: &str| {
        if !json_out {
            eprintln!("{m}");
        }
    };
    let report = match execute_plan(&plan, robot_file, &robot, &a.out, &ExecuteConfig::new(bin), &mut progress) {
        Ok(r) => r,
        Err(e) => return Ok(fail(a.json, exit_code::EXECUTION_FAILED, &format!("execute: {e}"))),
    };
    // report.json gains the execution.
    let report_path = a.out.join("report.json");
    if let Ok(text) = std::fs::read_to_string(&report_path)
        && let Ok(serde_json::Value::Object(mut m)) = serde_json::from_str::<serde_json::Value>(&text)
    {
        m.insert("execution".into(), serde_json::to_value(&report).unwrap_or_default());
        if let Ok(t) = serde_json::to_string_pretty(&serde_json::Value::Object(m)) {
            let _ = crate::report::write_bytes(&report_path, t.as_bytes());
        }
    }
    let reached = report.end_state == "reached";
    if a.json {
        println!("{}", json!({ "ok": reached, "execution": report }));
    } else {
        println!("executed on {}", report.simulator);
        println!(
            "  {} after {:.1} s: tracking RMS {:.3} m (max {:.3} m) against the plan, final error {:.3} m from the goal (tolerance {:.3} m)",
            report.end_state, report.duration_s, report.tracking_rms_m, report.tracking_max_m, report.final_error_m, report.goal_tolerance_m
        );
        println!("demo done: open {0}/executed_vs_plan.png (executed against planned), {0}/plot.png, overlay.png and annotated.mp4", a.out.display());
    }
    Ok(if reached { ExitCode::SUCCESS } else { ExitCode::from(exit_code::EXECUTION_FAILED) })
}
