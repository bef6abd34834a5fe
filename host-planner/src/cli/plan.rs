//! `dreamtonav plan`: the whole pipeline from a scene photo and a command.
//!
//! In: the photo, the command, the robot and camera files, the backends by name with their
//! options, the detector and extraction options. Out: the output folder of
//! [`host_planner::pipeline::from_scene::plan_from_scene`] and the outcome on stdout; exit codes
//! as [`host_planner::pipeline::exit_code`].

use std::path::PathBuf;
use std::process::ExitCode;

use host_planner::dream::cache::DreamCache;
use host_planner::pipeline::from_scene::{plan_from_scene, PlanRequest};
use host_planner::pipeline::{exit_code, ExtractOutcome};

use super::args::{BackendArgs, DetectorArgs, ExtractionArgs};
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
    /// The camera that took the scene image (TOML).
    #[arg(long, value_name = "CAMERA.toml")]
    pub camera: PathBuf,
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
}

/// Runs the pipeline for `a`: the outcome, or the exit code and message of the failure.
pub fn plan(a: &PlanArgs) -> Result<ExtractOutcome, (u8, String)> {
    let (robot, camera) = load_robot_and_camera(&a.robot, &a.camera).map_err(|m| (exit_code::BAD_INPUT, m))?;
    let detector = a.detector.config().map_err(|e| (exit_code::BAD_INPUT, e.to_string()))?;
    let judge = a.backends.judge().map_err(|m| (exit_code::BAD_INPUT, m))?;
    let e = &a.extraction;
    let mut progress = Progress::new(e.json);
    let cancel = signal_cancel_token();
    let created_unix_ms = now_ms();
    let request = PlanRequest {
        scene_image: &a.image,
        prompt: &a.prompt,
        robot_file: &a.robot,
        robot: &robot,
        camera_file: &a.camera,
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
        settings: e.settings(created_unix_ms),
        out: &a.out,
        cancel: &cancel,
        progress: &mut |stage, done, total| progress.stage(stage, done, total),
        note: &mut |text| note(text),
    };
    plan_from_scene(request).map_err(|e| (e.exit_code(), e.to_string()))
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
