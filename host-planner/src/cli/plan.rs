//! `dreamtonav plan`: the whole pipeline from a scene photo and a command.
//!
//! In: the photo, the command, the robot and camera files, the backends by name with their
//! options, the detector and extraction options. Out: the output folder of
//! [`host_planner::pipeline::from_scene::plan_from_scene`] and the outcome on stdout; exit codes
//! as [`host_planner::pipeline::exit_code`].

use std::path::PathBuf;
use std::process::ExitCode;

use host_planner::cancel::CancelToken;
use host_planner::dream::cache::DreamCache;
use host_planner::pipeline::from_scene::{plan_from_scene, PlanRequest};
use host_planner::pipeline::{exit_code, ExtractOutcome};

use super::args::{BackendArgs, DetectorArgs, ExtractionArgs};
use super::camera::{command_line, estimate_to_file, EstimateArgs};
use super::extract::load_robot_and_camera;
use super::output::{fail, note, now_ms, print_outcome, signal_cancel_token, Progress};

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
    /// The camera that took the scene image (TOML), or `auto`: estimate it from the photo first
    /// (as `dreamtonav camera` does, with the flags under "Camera estimate"), write it to
    /// OUT/camera.toml and record the estimate in report.json's `camera_estimate`.
    #[arg(long, value_name = "CAMERA.toml|auto")]
    pub camera: PathBuf,
    /// What is known of the camera, for `--camera auto` (boxed: `Command`'s variants stay small).
    #[command(flatten, next_help_heading = "Camera estimate (with --camera auto)")]
    pub camera_estimate: Box<EstimateArgs>,
    /// The refiner and dreamer.
    #[command(flatten)]
    pub backends: BackendArgs,
    /// Generation seed (candidate k of --dreams uses SEED + k).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Dream up to N candidates, stopping at the first the dream check accepts (1..=16); every
    /// candidate's verdict is in report.json's `candidates` (the others under OUT/candidates/).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub dreams: u32,
    /// With --dreams N: dream all N and keep the pass whose path ends nearest the goal, instead of
    /// stopping at the first pass.
    #[arg(long)]
    pub score_all_dreams: bool,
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
    /// The plan's id; `None` (the command line's case): from the creation time, in seconds.
    /// `serve` gives each run its own, so that runs started in the same second differ.
    #[arg(skip)]
    pub plan_id: Option<u32>,
}

/// Runs the pipeline for `a` with progress on stderr and Ctrl-C as the cancel: the outcome, or
/// the exit code and message of the failure.
pub fn plan(a: &PlanArgs) -> Result<ExtractOutcome, (u8, String)> {
    let mut progress = Progress::new(a.extraction.json);
    let cancel = signal_cancel_token();
    plan_with(a, &cancel, &mut |stage, done, total| progress.stage(stage, done, total), &mut |text| note(text))
}

/// Runs the pipeline for `a`, reporting each stage's progress (`stage, done, total`) and notes
/// to the callers' closures (the terminal's, or `serve`'s per-run state), stopping when `cancel`
/// is set.
pub fn plan_with(a: &PlanArgs, cancel: &CancelToken, progress: &mut dyn FnMut(&str, u64, u64), note: &mut dyn FnMut(&str)) -> Result<ExtractOutcome, (u8, String)> {
    let auto = a.camera.as_os_str() == "auto";
    let camera_file = if auto { a.out.join("camera.toml") } else { a.camera.clone() };
    let estimate = if auto {
        let est = estimate_to_file(&a.image, &a.robot, &a.camera_estimate, &a.detector.runtime, &camera_file, &command_line())?;
        note(&format!(
            "camera: estimated from {}: height {:.2} ± {:.2} m, pitch {:.1} ± {:.1}°, roll {:.1} ± {:.1}° ({})",
            est.method(),
            est.height_m,
            est.height_sigma_m,
            est.pitch_deg,
            est.pitch_sigma_deg,
            est.roll_deg,
            est.roll_sigma_deg,
            camera_file.display()
        ));
        Some(est)
    } else {
        None
    };
    let (robot, camera) = load_robot_and_camera(&a.robot, &camera_file).map_err(|m| (exit_code::BAD_INPUT, m))?;
    let detector = a.detector.config().map_err(|e| (exit_code::BAD_INPUT, e.to_string()))?;
    let judge = a.backends.judge().map_err(|m| (exit_code::BAD_INPUT, m))?;
    let e = &a.extraction;
    let created_unix_ms = now_ms();
    let request = PlanRequest {
        scene_image: &a.image,
        prompt: &a.prompt,
        robot_file: &a.robot,
        robot: &robot,
        camera_file: &camera_file,
        camera: &camera,
        refiner: a.backends.refiner(),
        dreamer: a.backends.dreamer(),
        dream_cache: a.cache_dir.clone().or_else(DreamCache::default_dir),
        refresh_cache: a.no_cache,
        seed: a.seed,
        dreams: a.dreams,
        score_all_dreams: a.score_all_dreams,
        dream_servers: &a.backends.dream_servers,
        judge: judge.as_deref(),
        thresholds: host_planner::verify::Thresholds::default(),
        detector,
        boxes: a.detector.boxes.clone(),
        settings: {
            let mut settings = e.settings(created_unix_ms);
            if let Some(id) = a.plan_id {
                settings.plan_id = id;
            }
            settings
        },
        out: &a.out,
        cancel,
        progress,
        note,
    };
    let outcome = plan_from_scene(request).map_err(|e| (e.exit_code(), e.to_string()))?;
    if let Some(est) = estimate {
        record_estimate(&a.out.join("report.json"), &camera_file, &est)?;
    }
    Ok(outcome)
}

/// Adds `camera_estimate` (the estimate and the file it wrote) to a written report.json.
fn record_estimate(report: &std::path::Path, camera_file: &std::path::Path, est: &host_planner::camera_estimate::CameraEstimate) -> Result<(), (u8, String)> {
    let bad = |e: String| (exit_code::OUTPUT_FAILED, format!("{}: {e}", report.display()));
    let text = std::fs::read_to_string(report).map_err(|e| bad(e.to_string()))?;
    let mut value: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let mut entry = serde_json::to_value(est).map_err(|e| bad(e.to_string()))?;
    if let Some(map) = entry.as_object_mut() {
        map.insert("camera_file".into(), serde_json::Value::String(camera_file.display().to_string()));
        map.insert("method".into(), serde_json::Value::String(est.method().into()));
    }
    let Some(obj) = value.as_object_mut() else { return Err(bad("not a JSON object".into())) };
    obj.insert("camera_estimate".into(), entry);
    let out = serde_json::to_string_pretty(&value).map_err(|e| bad(e.to_string()))?;
    host_planner::report::write_bytes(report, out.as_bytes()).map_err(|e| bad(e.to_string()))?;
    let folder = report.parent().unwrap_or(std::path::Path::new("."));
    host_planner::report::html::write_run(folder).map(drop).map_err(|e| (exit_code::OUTPUT_FAILED, e.to_string()))
}

/// Runs `dreamtonav plan`.
pub fn run(a: &PlanArgs) -> ExitCode {
    match plan(a) {
        Ok(out) => {
            print_outcome(&out, &a.out, a.extraction.json);
            ExitCode::SUCCESS
        }
        Err((code, message)) => fail(a.extraction.json, code, &message),
    }
}
