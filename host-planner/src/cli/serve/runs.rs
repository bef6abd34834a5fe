//! The server's state: the runs (each a `plan` into its own folder), the uploads, and the
//! request of a new run checked before any work starts.
//!
//! A run's folder is `RUNS/run-NNNN/` (the number one above the largest already there, so a
//! restarted server never reuses a folder); its inputs (`robot.toml`, `camera.toml` when
//! uploaded) and every output live there, so runs planned at the same time never share a file.
//! Runs found in `RUNS` at start-up are listed as finished (reopenable).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use host_planner::cancel::CancelToken;
use host_planner::pipeline::exit_code;
use hw_config::{CameraConfig, RobotConfig};
use serde::{Deserialize, Serialize};

use super::robot::{Live, RobotTarget};
use super::ServeArgs;
use crate::cli::camera::EstimateArgs;
use crate::cli::args::{BackendArgs, DetectorArgs, ExtractionArgs, MethodArg, ModelArgs};
use crate::cli::demo::examples_dir;
use crate::cli::plan::{plan_with, PlanArgs};

/// Where a run is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RunState {
    /// Waiting for a free planning slot.
    Queued,
    /// Planning.
    Running,
    /// Planned; the dream check passed (the plan can be sent).
    Done,
    /// Planned, but the dream check rejected the video (the review page says why; not sendable).
    Rejected,
    /// Failed (the error says why).
    Failed,
}

/// One stage's progress.
#[derive(Debug, Clone, Serialize)]
pub struct StageProgress {
    /// The stage's name, as the pipeline reports it.
    pub stage: String,
    /// Done so far.
    pub done: u64,
    /// Of this many.
    pub total: u64,
}

/// One run, as the API shows it.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// Its number.
    pub id: u64,
    /// The command.
    pub command: String,
    /// The scene: `example NAME` or `upload NAME`.
    pub source: String,
    /// When it was asked for, Unix ms.
    pub created_unix_ms: u64,
    /// Where it is.
    pub state: RunState,
    /// Each stage's progress, in the order the stages started.
    pub stages: Vec<StageProgress>,
    /// The pipeline's notes.
    pub notes: Vec<String>,
    /// Why it failed.
    pub error: Option<String>,
    /// The exit code `plan` would have ended with.
    pub exit_code: Option<u8>,
    /// The plan's id, once planned.
    pub plan_id: Option<u32>,
    /// Whether plan.json is there and the dream check passed.
    pub sendable: bool,
    /// Its folder.
    #[serde(skip)]
    pub dir: PathBuf,
}

/// What `POST /api/runs` takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRequest {
    /// A shipped example's scene (its robot and camera files are the defaults).
    pub example: Option<String>,
    /// Or an uploaded photo's id (`POST /api/uploads`).
    pub upload: Option<String>,
    /// The command.
    pub command: String,
    /// The robot file: a shipped example's (by name) …
    pub robot_example: Option<String>,
    /// … or the text of one.
    pub robot_toml: Option<String>,
    /// The camera file: a shipped example's (by name), `auto` (estimated from the photo) …
    pub camera_example: Option<String>,
    /// … or the text of one.
    pub camera_toml: Option<String>,
    /// With `camera_example = "auto"`: the photo's horizontal field of view, degrees (else its
    /// EXIF focal length is needed).
    pub camera_hfov_deg: Option<f64>,
    /// With `camera_example = "auto"`: the camera's height above the floor, m, when known.
    pub camera_height_m: Option<f64>,
    /// Generation seed.
    #[serde(default)]
    pub seed: u64,
    /// Dream candidates (1 to 16).
    pub dreams: Option<u32>,
}

/// A request the server refuses: the HTTP status and the message.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    /// 400, 404, 409, 413, 502, 503.
    pub status: u16,
    /// What is wrong.
    pub message: String,
}

impl Refusal {
    /// A 400 Bad Request.
    pub fn bad(message: impl Into<String>) -> Self {
        Self { status: 400, message: message.into() }
    }
}

/// The server's state, shared by every request.
pub struct AppState {
    /// Runs folder.
    pub runs_dir: PathBuf,
    /// The access token, if any.
    pub token: Option<String>,
    /// Where approved plans go.
    pub robot: Option<RobotTarget>,
    /// The backends, as `plan` takes them.
    pub backends: BackendArgs,
    /// The detector.
    pub runtime: ModelArgs,
    /// Largest upload, bytes.
    pub max_upload_bytes: usize,
    /// Every run by id.
    runs: Mutex<BTreeMap<u64, Run>>,
    /// Uploaded photos: id → file.
    uploads: Mutex<BTreeMap<String, PathBuf>>,
    next_run: AtomicU64,
    next_upload: AtomicU64,
    /// Planning slots.
    pub slots: Arc<tokio::sync::Semaphore>,
    /// The robot session (the last sent plan and its status).
    pub live: Live,
    /// The last plan id given out.
    last_plan_id: Mutex<u32>,
}

/// A lock that survives a panicked holder (the state is plain data; a panic mid-update leaves
/// at worst a stale field).
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The number of a `run-NNNN` folder.
fn run_number(name: &str) -> Option<u64> {
    name.strip_prefix("run-")?.parse().ok()
}

/// A run found on disk at start-up (finished; its outcome read from its files).
fn found_run(id: u64, dir: &Path) -> Run {
    let report: serde_json::Value = std::fs::read_to_string(dir.join("report.json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
    let plan: Option<serde_json::Value> = std::fs::read_to_string(dir.join("plan.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let rejected = dir.join(host_planner::report::REJECTED_DIR).join("plan.json").is_file();
    let state = if plan.is_some() { RunState::Done } else if rejected { RunState::Rejected } else { RunState::Failed };
    Run {
        id,
        command: report.pointer("/task/command").and_then(|v| v.as_str()).unwrap_or("").to_string(),
        source: "an earlier server".into(),
        created_unix_ms: 0,
        state,
        stages: Vec::new(),
        notes: Vec::new(),
        error: (state == RunState::Failed).then(|| "no plan in its folder (failed, or stopped by a restart)".to_string()),
        exit_code: None,
        plan_id: plan.as_ref().and_then(|p| p.get("plan_id")).and_then(|v| v.as_u64()).and_then(|v| u32::try_from(v).ok()),
        sendable: plan.is_some(),
        dir: dir.to_path_buf(),
    }
}

impl AppState {
    /// The state for `a`, with the runs already in its runs folder.
    pub fn new(a: &ServeArgs, token: Option<String>, robot: Option<RobotTarget>) -> Result<Self, String> {
        let mut runs = BTreeMap::new();
        let entries = std::fs::read_dir(&a.runs).map_err(|e| format!("--runs {}: {e}", a.runs.display()))?;
        for e in entries.filter_map(Result::ok) {
            if let Some(id) = run_number(&e.file_name().to_string_lossy())
                && e.path().is_dir()
            {
                runs.insert(id, found_run(id, &e.path()));
            }
        }
        let next = runs.keys().next_back().map_or(1, |k| k + 1);
        Ok(Self {
            runs_dir: a.runs.clone(),
            token,
            robot,
            backends: a.backends.clone(),
            runtime: a.runtime.clone(),
            max_upload_bytes: usize::try_from(a.max_upload_mb * 1_000_000).unwrap_or(usize::MAX),
            runs: Mutex::new(runs),
            uploads: Mutex::new(BTreeMap::new()),
            next_run: AtomicU64::new(next),
            next_upload: AtomicU64::new(1),
            slots: Arc::new(tokio::sync::Semaphore::new(usize::try_from(a.max_concurrent).unwrap_or(1))),
            live: Live::default(),
            last_plan_id: Mutex::new(0),
        })
    }

    /// A plan id no other run of this server has: the time in seconds, or one above the last.
    fn next_plan_id(&self) -> u32 {
        let now = (crate::cli::output::now_ms() / 1000) as u32;
        let mut last = lock(&self.last_plan_id);
        *last = now.max(last.wrapping_add(1));
        *last
    }

    /// Every run, newest first.
    pub fn list(&self) -> Vec<Run> {
        lock(&self.runs).values().rev().cloned().collect()
    }

    /// One run.
    pub fn get(&self, id: u64) -> Option<Run> {
        lock(&self.runs).get(&id).cloned()
    }

    fn update(&self, id: u64, f: impl FnOnce(&mut Run)) {
        if let Some(r) = lock(&self.runs).get_mut(&id) {
            f(r);
        }
    }

    /// Keeps an uploaded photo (already checked to be an image) as `uploads/N.EXT`; its id.
    pub fn add_upload(&self, bytes: &[u8], ext: &str) -> Result<String, Refusal> {
        let n = self.next_upload.fetch_add(1, Ordering::SeqCst);
        let dir = self.runs_dir.join("uploads");
        std::fs::create_dir_all(&dir).map_err(|e| Refusal { status: 500, message: format!("{}: {e}", dir.display()) })?;
        let id = format!("u{n}-{}", crate::cli::output::now_ms());
        let path = dir.join(format!("{id}.{ext}"));
        std::fs::write(&path, bytes).map_err(|e| Refusal { status: 500, message: format!("{}: {e}", path.display()) })?;
        lock(&self.uploads).insert(id.clone(), path);
        Ok(id)
    }

    /// Checks `req` and makes the run's folder and `plan` arguments; the new run's id. Nothing
    /// is planned yet ([`start`] does that).
    pub fn prepare(&self, req: &RunRequest) -> Result<(u64, PlanArgs), Refusal> {
        let command = req.command.trim();
        if command.is_empty() {
            return Err(Refusal::bad("command: empty; type what the robot should do, e.g. \"drive to the blue box\""));
        }
        if command.chars().count() > 500 {
            return Err(Refusal::bad(format!("command: at most 500 characters, got {}", command.chars().count())));
        }
        let dreams = req.dreams.unwrap_or(1);
        if !(1..=16).contains(&dreams) {
            return Err(Refusal::bad(format!("dreams: 1 to 16, got {dreams}")));
        }
        let auto = req.camera_example.as_deref() == Some("auto") && req.camera_toml.is_none();
        if !auto && (req.camera_hfov_deg.is_some() || req.camera_height_m.is_some()) {
            return Err(Refusal::bad("camera_hfov_deg / camera_height_m: only with camera_example \"auto\" (a camera file already says both)"));
        }
        if let Some(f) = req.camera_hfov_deg.filter(|f| !(10.0..=170.0).contains(f)) {
            return Err(Refusal::bad(format!("camera_hfov_deg: 10 to 170 degrees, got {f}")));
        }
        if let Some(h) = req.camera_height_m.filter(|h| !(0.1..=20.0).contains(h)) {
            return Err(Refusal::bad(format!("camera_height_m: 0.1 to 20 m, got {h}")));
        }
        let camera_estimate = Box::new(EstimateArgs { hfov_deg: req.camera_hfov_deg, height_m: req.camera_height_m, ..Default::default() });
        let example_dir = |name: &str, field: &str| -> Result<PathBuf, Refusal> {
            let known = list_examples();
            if known.iter().any(|e| e.name == name) {
                Ok(examples_dir().join(name))
            } else {
                Err(Refusal::bad(format!("{field}: no example {name:?} (have: {})", known.iter().map(|e| e.name.as_str()).collect::<Vec<_>>().join(", "))))
            }
        };
        let (image, source, default_example) = match (&req.example, &req.upload) {
            (Some(e), None) => (example_dir(e, "example")?.join("scene.png"), format!("example {e}"), Some(e.clone())),
            (None, Some(u)) => match lock(&self.uploads).get(u) {
                Some(p) => (p.clone(), format!("upload {u}"), None),
                None => return Err(Refusal { status: 404, message: format!("upload: no upload {u:?} (upload the photo first)") }),
            },
            _ => return Err(Refusal::bad("give exactly one of example and upload")),
        };
        let id = self.next_run.fetch_add(1, Ordering::SeqCst);
        let dir = self.runs_dir.join(format!("run-{id:04}"));
        std::fs::create_dir_all(&dir).map_err(|e| Refusal { status: 500, message: format!("{}: {e}", dir.display()) })?;
        let pick = |example: &Option<String>, toml: &Option<String>, file: &str| -> Result<PathBuf, Refusal> {
            match (example, toml) {
                (_, Some(text)) => {
                    let p = dir.join(file);
                    std::fs::write(&p, text).map_err(|e| Refusal { status: 500, message: format!("{}: {e}", p.display()) })?;
                    Ok(p)
                }
                (Some(a), None) if a == "auto" && file == "camera.toml" => Ok(PathBuf::from("auto")),
                (Some(name), None) => Ok(example_dir(name, &format!("{}_example", file.trim_end_matches(".toml")))?.join(file)),
                (None, None) => match &default_example {
                    Some(name) => Ok(examples_dir().join(name).join(file)),
                    None => Err(Refusal::bad(format!("{}: an uploaded photo needs a {file} (an example's, an uploaded one{})", file.trim_end_matches(".toml"), if file == "camera.toml" { ", or auto" } else { "" }))),
                },
            }
        };
        let prepared = (|| {
            let robot = pick(&req.robot_example, &req.robot_toml, "robot.toml")?;
            let camera = pick(&req.camera_example, &req.camera_toml, "camera.toml")?;
            // The files checked now, so that a bad one is the request's error naming the field.
            RobotConfig::load(&robot).map_err(|e| Refusal::bad(format!("robot file: {e}")))?;
            if camera.as_os_str() != "auto" {
                CameraConfig::load(&camera).map_err(|e| Refusal::bad(format!("camera file: {e}")))?;
            }
            Ok::<_, Refusal>((robot, camera))
        })();
        let (robot, camera) = match prepared {
            Ok(rc) => rc,
            Err(r) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(r);
            }
        };
        let builtin = self.backends.dreamer == "builtin";
        let args = PlanArgs {
            image,
            prompt: command.to_string(),
            robot,
            camera,
            camera_estimate,
            backends: self.backends.clone(),
            seed: req.seed,
            dreams,
            score_all_dreams: false,
            // The built-in dreamer is cheap and deterministic (as for `demo`); others use the cache.
            no_cache: builtin,
            cache_dir: None,
            out: dir.clone(),
            detector: DetectorArgs { runtime: self.runtime.clone(), boxes: None, square_input: false, whole_frame: false },
            extraction: ExtractionArgs { method: MethodArg::GroundFit, max_gap_frames: 8, goal_tolerance_m: 0.05, speed_m_s: None, no_video: false, no_mcap: false, json: true },
            plan_id: Some(self.next_plan_id()),
        };
        let run = Run {
            id,
            command: command.to_string(),
            source,
            created_unix_ms: crate::cli::output::now_ms(),
            state: RunState::Queued,
            stages: Vec::new(),
            notes: Vec::new(),
            error: None,
            exit_code: None,
            plan_id: None,
            sendable: false,
            dir,
        };
        lock(&self.runs).insert(id, run);
        Ok((id, args))
    }
}

/// Plans run `id` with `args` in a blocking task once a slot is free, recording its progress.
pub fn start(state: Arc<AppState>, id: u64, args: PlanArgs) {
    tokio::spawn(async move {
        let Ok(_permit) = state.slots.clone().acquire_owned().await else { return };
        state.update(id, |r| r.state = RunState::Running);
        let s = state.clone();
        let joined = tokio::task::spawn_blocking(move || {
            let cancel = CancelToken::new();
            let mut progress = |stage: &str, done: u64, total: u64| {
                s.update(id, |r| match r.stages.iter_mut().find(|p| p.stage == stage) {
                    Some(p) => {
                        p.done = done;
                        p.total = total;
                    }
                    None => r.stages.push(StageProgress { stage: stage.to_string(), done, total }),
                })
            };
            let mut note = |text: &str| s.update(id, |r| r.notes.push(text.to_string()));
            plan_with(&args, &cancel, &mut progress, &mut note)
        })
        .await;
        let outcome = joined.unwrap_or_else(|e| Err((exit_code::INTERNAL, format!("the planning task failed: {e}"))));
        state.update(id, |r| match outcome {
            Ok(out) => {
                r.state = RunState::Done;
                r.plan_id = Some(out.plan.plan_id.0);
                r.sendable = r.dir.join("plan.json").is_file();
                r.exit_code = Some(exit_code::OK);
            }
            Err((code, message)) => {
                r.state = if code == exit_code::DREAM_REJECTED { RunState::Rejected } else { RunState::Failed };
                r.error = Some(message);
                r.exit_code = Some(code);
            }
        });
    });
}

/// A shipped example.
#[derive(Debug, Clone, Serialize)]
pub struct Example {
    /// Its folder's name.
    pub name: String,
    /// Its commands.txt.
    pub commands: Vec<String>,
}

/// The shipped examples (folders with a scene.png), by name.
pub fn list_examples() -> Vec<Example> {
    let mut out: Vec<Example> = std::fs::read_dir(examples_dir())
        .map(|r| r.filter_map(Result::ok).filter(|e| e.path().join("scene.png").is_file()).collect::<Vec<_>>())
        .unwrap_or_default()
        .into_iter()
        .map(|e| {
            let commands = std::fs::read_to_string(e.path().join("commands.txt"))
                .unwrap_or_default()
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with('#'))
                .map(str::to_string)
                .collect();
            Example { name: e.file_name().to_string_lossy().into_owned(), commands }
        })
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}
