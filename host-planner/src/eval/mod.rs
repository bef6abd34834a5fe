//! `dreamtonav eval`: the paper's closed-loop table for this system, on any set of scenarios.
//!
//! * In: scenario folders (`scene.png` or `scene.jpg`, `camera.toml`, `robot.toml`, `scenario.toml`:
//!   [`hw_config::scenario::Scenario`]), trials per scenario, the backends and extraction
//!   settings of `plan`, and the `dtn-robot` binary.
//! * Out: per trial, the plan's folder and an [`Trial`] row; for the run, [`EvalReport`] —
//!   `eval.json` (every trial), `table.md` (this system beside the paper's Table I) and
//!   `grid.png` (one top-down panel per trial: objects, plan, true path) and `report.html` (the
//!   table and the trial grid as a self-contained page, [`crate::report::html::write_eval`]).
//!
//! A trial is the whole chain: refine → dream → dream check → extract → plan
//! ([`crate::pipeline::from_scene::plan_from_scene`], seed = the trial's index), then the plan
//! sent over TCP to the real `dtn-robot` processes on the simulator of the robot file's kind
//! ([`crate::execute`]: the Go1 UDP simulator for a quadruped, the ODrive serial simulator on a
//! pseudo-terminal for a differential drive), which runs with its slip, lag and drift; the runtime
//! sees only odometry. The simulator's true pose is mapped into the plan frame from the
//! scenario's **true** start (`robot_start`), not from the start the planner recovered: an error
//! in the recovered start shows up where the robot really ends.
//!
//! A trial **succeeds** when the runtime reported the plan reached, the robot's body box never
//! overlapped an object's footprint along the true path, and its final gap to the target's
//! footprint is within `goal.clearance_m ± goal.tolerance_m`. Each trial also records the final
//! position error against the plan's goal (true end vs the goal, plan frame), the tracking error
//! (the true path against the plan as the follower aligned it: RMS and max), the stage that
//! failed when one did, and timings.

pub mod geometry;
pub mod table;

use std::path::{Path, PathBuf};
use std::time::Instant;

use hw_config::scenario::Scenario;
use hw_config::{CameraConfig, RobotConfig};
use serde::Serialize;

use crate::cancel::CancelToken;
use crate::detect::DetectorConfig;
use crate::execute::{rig, run, score, ExecuteConfig};
use crate::pipeline::from_scene::{plan_from_scene, BackendChoice, ExtractSettings, PlanError, PlanRequest};
use crate::pipeline::PipelineError;
use geometry::{body_polygon, gap, overlaps};

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A scenario folder or file is wrong.
    #[error("{}: {message}", path.display())]
    Scenario {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No scenario found.
    #[error("{}: no scenario folders (a folder with scene.png or scene.jpg, camera.toml, robot.toml and scenario.toml, or folders of them)", dir.display())]
    NoScenarios {
        /// The folder.
        dir: PathBuf,
    },
    /// The outputs could not be written.
    #[error("{}: {message}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// One scenario, loaded.
#[derive(Debug, Clone)]
pub struct ScenarioDir {
    /// Its folder.
    pub dir: PathBuf,
    /// Its name (the folder's).
    pub name: String,
    /// `scenario.toml`.
    pub scenario: Scenario,
    /// `robot.toml`.
    pub robot: RobotConfig,
    /// `camera.toml`.
    pub camera: CameraConfig,
    /// The scene photo: `scene.png`, `scene.jpg` or `scene.jpeg`.
    pub scene: PathBuf,
}

/// The scene photo names a scenario folder may use, in the order they are looked for.
pub const SCENE_FILES: [&str; 3] = ["scene.png", "scene.jpg", "scene.jpeg"];

impl ScenarioDir {
    /// Loads the four files of one scenario folder.
    pub fn load(dir: &Path) -> Result<Self, EvalError> {
        let bad = |m: String| EvalError::Scenario { path: dir.to_path_buf(), message: m };
        let Some(scene) = SCENE_FILES.iter().map(|f| dir.join(f)).find(|p| p.is_file()) else {
            return Err(bad("the scene photo is missing (scene.png, scene.jpg or scene.jpeg)".into()));
        };
        let scenario = Scenario::load(dir.join("scenario.toml")).map_err(|e| bad(e.to_string()))?;
        let robot = RobotConfig::load(dir.join("robot.toml")).map_err(|e| bad(e.to_string()))?;
        let camera = CameraConfig::load(dir.join("camera.toml")).map_err(|e| bad(e.to_string()))?;
        let name = dir.file_name().map_or_else(|| "scenario".to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Self { dir: dir.to_path_buf(), name, scenario, robot, camera, scene })
    }
}

/// The scenario folders under `dir` (itself, if it is one), sorted by name.
pub fn load_scenarios(dir: &Path) -> Result<Vec<ScenarioDir>, EvalError> {
    if dir.join("scenario.toml").is_file() {
        return Ok(vec![ScenarioDir::load(dir)?]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| EvalError::Scenario { path: dir.to_path_buf(), message: e.to_string() })?;
    let mut dirs: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join("scenario.toml").is_file()).collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(EvalError::NoScenarios { dir: dir.to_path_buf() });
    }
    dirs.iter().map(|d| ScenarioDir::load(d)).collect()
}

/// Everything an evaluation needs.
pub struct EvalRequest<'a> {
    /// The scenarios.
    pub scenarios: &'a [ScenarioDir],
    /// Trials per scenario (trial `t` dreams with seed `t`).
    pub trials: u32,
    /// The refiner.
    pub refiner: BackendChoice<'a>,
    /// The dreamer.
    pub dreamer: BackendChoice<'a>,
    /// Dream candidates per trial (`plan --dreams`).
    pub dreams: u32,
    /// Dream servers for the candidates (as `plan --dream-server`).
    pub dream_servers: &'a [String],
    /// The optional VLM judge (as `plan --judge`).
    pub judge: Option<&'a dyn crate::verify::judge::DreamJudge>,
    /// The detector.
    pub detector: DetectorConfig,
    /// The extraction's settings.
    pub settings: ExtractSettings,
    /// The dream check's bounds.
    pub thresholds: crate::verify::Thresholds,
    /// The simulated execution.
    pub execute: ExecuteConfig,
    /// The output folder.
    pub out: &'a Path,
    /// Ctrl-C.
    pub cancel: &'a CancelToken,
    /// A line per trial started or finished.
    pub note: &'a mut dyn FnMut(&str),
}

/// One trial's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    /// The scenario's name.
    pub scenario: String,
    /// 0-based.
    pub trial: u32,
    /// The dream seed.
    pub seed: u64,
    /// Reached, no collision, final gap within clearance ± tolerance.
    pub success: bool,
    /// The stage that failed (`input`, `refine`, `dream`, `verify`, `extract`, `execute`), if any.
    pub failed_stage: Option<String>,
    /// What failed, or why it did not succeed.
    pub message: Option<String>,
    /// The runtime's end state (`reached`, `aborted`, …), when it ran.
    pub end_state: Option<String>,
    /// Final gap between the robot's body box and the target's footprint, m.
    pub final_gap_m: Option<f64>,
    /// `|final gap − clearance|`, m.
    pub gap_error_m: Option<f64>,
    /// True end against the plan's goal, plan frame, m.
    pub final_error_m: Option<f64>,
    /// The true path against the aligned plan, RMS, m.
    pub tracking_rms_m: Option<f64>,
    /// ... max, m.
    pub tracking_max_m: Option<f64>,
    /// The object the body box overlapped, if any.
    pub collision: Option<String>,
    /// Refine + dream + extract, s.
    pub plan_s: f64,
    /// The simulated run, s.
    pub execute_s: f64,
    /// The trial's folder.
    pub folder: String,
    /// The plan's path (start and waypoints), plan frame, m (for grid.png).
    #[serde(skip)]
    pub plan_path: Vec<(f64, f64)>,
    /// The true path, plan frame, m.
    #[serde(skip)]
    pub true_path: Vec<(f64, f64)>,
}

/// Everything the evaluation measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Every trial.
    pub trials: Vec<Trial>,
    /// Per scenario and overall.
    pub rows: Vec<table::Row>,
}

/// Runs the evaluation (see the module doc) and writes eval.json, table.md and grid.png.
pub fn run_eval(req: EvalRequest<'_>) -> Result<EvalReport, EvalError> {
    let out_err = |p: &Path, e: &dyn std::fmt::Display| EvalError::Output { path: p.to_path_buf(), message: e.to_string() };
    std::fs::create_dir_all(req.out).map_err(|e| out_err(req.out, &e))?;
    let mut trials = Vec::new();
    let n = req.scenarios.len() as u32 * req.trials;
    for s in req.scenarios {
        for t in 0..req.trials {
            if req.cancel.is_cancelled() {
                return Err(EvalError::Cancelled);
            }
            (req.note)(&format!("eval: trial {}/{n}: {} #{t}", trials.len() + 1, s.name));
            let trial = run_trial(&req, s, t)?;
            (req.note)(&format!(
                "eval: {} #{t}: {}{}",
                s.name,
                if trial.success { "success" } else { "failure" },
                trial.message.as_ref().map_or(String::new(), |m| format!(" ({m})"))
            ));
            trials.push(trial);
        }
    }
    let rows = table::rows(&trials);
    let report = EvalReport { trials, rows };
    let json = serde_json::to_string_pretty(&report).map_err(|e| out_err(req.out, &e))?;
    std::fs::write(req.out.join("eval.json"), json).map_err(|e| out_err(&req.out.join("eval.json"), &e))?;
    std::fs::write(req.out.join("table.md"), table::markdown(&report.rows)).map_err(|e| out_err(&req.out.join("table.md"), &e))?;
    table::grid(&report.trials, req.scenarios, &req.out.join("grid.png")).map_err(|e| out_err(&req.out.join("grid.png"), &e))?;
    crate::report::html::write_eval(req.out, &report).map_err(|e| out_err(&req.out.join(crate::report::html::REPORT_HTML), &e))?;
    Ok(report)
}

fn stage_of(e: &PlanError) -> &'static str {
    match e {
        PlanError::Scene { .. } | PlanError::RefinerSetup(_) | PlanError::DreamerSetup(_) => "input",
        PlanError::Refine { .. } => "refine",
        PlanError::Dream { .. } => "dream",
        PlanError::Extract(PipelineError::DreamRejected { .. }) => "verify",
        PlanError::Extract(_) => "extract",
        PlanError::Output(_) => "output",
        PlanError::Cancelled => "cancelled",
    }
}

fn run_trial(req: &EvalRequest<'_>, s: &ScenarioDir, t: u32) -> Result<Trial, EvalError> {
    let folder = req.out.join(&s.name).join(format!("trial-{t}"));
    let mut trial = Trial {
        scenario: s.name.clone(),
        trial: t,
        seed: u64::from(t),
        success: false,
        failed_stage: None,
        message: None,
        end_state: None,
        final_gap_m: None,
        gap_error_m: None,
        final_error_m: None,
        tracking_rms_m: None,
        tracking_max_m: None,
        collision: None,
        plan_s: 0.0,
        execute_s: 0.0,
        folder: folder.display().to_string(),
        plan_path: Vec::new(),
        true_path: Vec::new(),
    };
    let t0 = Instant::now();
    let mut quiet = |_: &str, _: u64, _: u64| {};
    let mut lines = |_: &str| {};
    let planned = plan_from_scene(PlanRequest {
        scene_image: &s.scene,
        prompt: &s.scenario.prompt,
        robot_file: &s.dir.join("robot.toml"),
        robot: &s.robot,
        camera_file: &s.dir.join("camera.toml"),
        camera: &s.camera,
        refiner: req.refiner,
        dreamer: req.dreamer,
        dream_cache: None,
        refresh_cache: true,
        seed: u64::from(t),
        dreams: req.dreams,
        score_all_dreams: false,
        dream_servers: req.dream_servers,
        judge: req.judge,
        thresholds: req.thresholds,
        detector: req.detector.clone(),
        boxes: None,
        settings: req.settings.clone(),
        out: &folder,
        cancel: req.cancel,
        progress: &mut quiet,
        note: &mut lines,
    });
    trial.plan_s = t0.elapsed().as_secs_f64();
    let outcome = match planned {
        Ok(o) => o,
        Err(PlanError::Cancelled) => return Err(EvalError::Cancelled),
        Err(e) => {
            trial.failed_stage = Some(stage_of(&e).into());
            trial.message = Some(e.to_string());
            return Ok(trial);
        }
    };
    let plan = outcome.plan;
    trial.plan_path = score::planned_path(&plan);
    let t1 = Instant::now();
    let st = s.scenario.robot_start;
    let executed = (|| {
        let rig = rig::Rig::build(&s.dir.join("robot.toml"), &s.robot, &folder, req.execute.quadruped)?;
        let ran = run::run(&rig, &plan, &req.execute, &mut |_| {})?;
        // How well it followed the plan (the plan's start tied to the robot), and where it really
        // went (the scenario's true start tied to it).
        let followed = score::score(&plan, &ran, &rig.truth_csv, None)?;
        let world = score::score(&plan, &ran, &rig.truth_csv, Some((st.x_m, st.y_m, st.yaw_rad)))?;
        Ok::<_, crate::execute::ExecuteError>((ran, followed, world))
    })();
    trial.execute_s = t1.elapsed().as_secs_f64();
    let (ran, scored, world) = match executed {
        Ok(r) => r,
        Err(e) => {
            trial.failed_stage = Some("execute".into());
            trial.message = Some(e.to_string());
            return Ok(trial);
        }
    };
    trial.end_state = Some(ran.end_state.as_str().to_string());
    trial.tracking_rms_m = Some(scored.tracking_rms_m);
    trial.tracking_max_m = Some(scored.tracking_max_m);
    let poses: Vec<(f64, f64, f64)> = world.executed.iter().map(|p| (p.x_m, p.y_m, p.yaw_rad)).collect();
    trial.true_path = poses.iter().map(|p| (p.0, p.1)).collect();
    let body = &s.robot.body;
    let footprints: Vec<(String, Vec<(f64, f64)>)> = s.scenario.objects.iter().map(|o| (o.name.clone(), o.footprint())).collect();
    trial.collision = poses.iter().find_map(|p| {
        let b = body_polygon(p.0, p.1, p.2, body.length_m, body.width_m);
        footprints.iter().find(|(_, f)| overlaps(&b, f)).map(|(n, _)| n.clone())
    });
    let end = poses.last().copied().unwrap_or((st.x_m, st.y_m, st.yaw_rad));
    if let Some(goal) = plan.waypoints.last() {
        trial.final_error_m = Some((end.0 - goal.x_m()).hypot(end.1 - goal.y_m()));
    }
    let target = s.scenario.target().map(|o| o.footprint());
    if let Some(tf) = target {
        let g = gap(&body_polygon(end.0, end.1, end.2, body.length_m, body.width_m), &tf);
        trial.final_gap_m = Some(g);
        trial.gap_error_m = Some((g - s.scenario.goal.clearance_m).abs());
    }
    let reached = ran.end_state == run::EndState::Reached;
    let within = trial.gap_error_m.is_some_and(|e| e <= s.scenario.goal.tolerance_m);
    trial.success = reached && trial.collision.is_none() && within;
    if !trial.success {
        let mut why = Vec::new();
        if !reached {
            why.push(format!("the runtime reported {}", ran.end_state));
        }
        if let Some(c) = &trial.collision {
            why.push(format!("the body box overlapped {c}"));
        }
        if !within {
            why.push(format!(
                "final gap {:.2} m to the target, wanted {:.2} ± {:.2} m",
                trial.final_gap_m.unwrap_or(f64::NAN),
                s.scenario.goal.clearance_m,
                s.scenario.goal.tolerance_m
            ));
        }
        trial.message = Some(why.join("; "));
    }
    Ok(trial)
}
