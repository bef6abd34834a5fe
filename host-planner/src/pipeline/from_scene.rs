//! The whole pipeline from a scene photo and a command: refine → dream → extract.
//!
//! In: a [`PlanRequest`] — the scene image (PNG/JPEG/WebP), the command, the robot and camera
//! files (the camera that took the photo), the refiner and dreamer by name with their options
//! ([`crate::refine::backend_by_name`], [`crate::dream::backend_by_name`]), the dream cache,
//! the detector, the extraction's settings and the output folder. Out: the
//! [`ExtractOutcome`] of the dream's extraction, with the refined task and the dream in its
//! report, or a [`PlanError`] with its exit code.
//!
//! Everything the user can fix is checked before a backend spends anything: the scene image
//! must be an image, the output folder writable, the detector model present, the backends'
//! names and options valid. The dream's frames are extracted with the captured camera after the
//! video model's resize and crop ([`dream_camera`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use hw_config::{CameraConfig, RobotConfig};

use super::{exit_code, extract, DetectionSource, Dreamed, ExtractOutcome, ExtractRequest, PipelineError};
use crate::camera_motion::CameraMotionConfig;
use crate::cancel::CancelToken;
use crate::detect::{DetectError, DetectorConfig};
use crate::dream::cache::{CachedDreamer, DreamCache};
use crate::dream::{Dream, DreamError, DreamRequest, Dreamer};
use crate::refine::{RefineError, RefineRequest, Refiner};
use crate::report::ReportError;
use crate::trajectory::TrajectoryConfig;

/// A backend by name, with its `key=value` options.
#[derive(Debug, Clone, Copy)]
pub struct BackendChoice<'a> {
    /// The backend's name (`builtin`, `openai`, `cosmos`, `cosmos-http`).
    pub name: &'a str,
    /// Its options, in order.
    pub options: &'a [String],
}

/// The extraction's settings, shared by `plan` and `extract`.
#[derive(Debug, Clone)]
pub struct ExtractSettings {
    /// Trajectory settings (pose method, gaps).
    pub trajectory: TrajectoryConfig,
    /// Camera-motion settings.
    pub camera_motion: CameraMotionConfig,
    /// Write `annotated.mp4`.
    pub annotate_video: bool,
    /// Write `run.mcap` ([`crate::record`]).
    pub record_mcap: bool,
    /// The user's speed cap, m/s (before the task's; the robot's limit caps both).
    pub speed_m_s: Option<f64>,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f64,
    /// Plan id.
    pub plan_id: u32,
    /// Creation time, ms since the Unix epoch.
    pub created_unix_ms: u64,
}

/// Everything `dreamtonav plan` does, as one request.
pub struct PlanRequest<'a> {
    /// The scene image with the robot in it.
    pub scene_image: &'a Path,
    /// The command, e.g. "drive to the blue box".
    pub prompt: &'a str,
    /// The robot file.
    pub robot_file: &'a Path,
    /// Its contents.
    pub robot: &'a RobotConfig,
    /// The camera file of the scene image.
    pub camera_file: &'a Path,
    /// Its contents.
    pub camera: &'a CameraConfig,
    /// The refiner.
    pub refiner: BackendChoice<'a>,
    /// The dreamer.
    pub dreamer: BackendChoice<'a>,
    /// The dream cache's folder (`None`: no cache).
    pub dream_cache: Option<PathBuf>,
    /// Dream anew even when the cache holds a dream for the request (and store the new one).
    pub refresh_cache: bool,
    /// Generation seed (candidate `k` of `dreams` uses `seed + k`).
    pub seed: u64,
    /// Dream up to this many candidates (at least 1), stopping at the first the dream check
    /// accepts (unless `score_all_dreams`); each candidate's verdict is in report.json's
    /// `candidates`.
    pub dreams: u32,
    /// Dream every candidate and keep the best that passes (the one whose path ends nearest the
    /// goal; on a tie, the lowest index) instead of stopping at the first pass.
    pub score_all_dreams: bool,
    /// Dream servers to run candidates on in parallel, each `LABEL[:KEY=VALUE,...]`: the label
    /// names it in the report, the options are added to the dreamer's for that server (e.g.
    /// `gpu1:base_url=http://gpu1:8000`). Empty: one dreamer with the dreamer's options.
    pub dream_servers: &'a [String],
    /// The optional VLM judge of each dream ([`crate::verify::judge`]), beside the geometric checks.
    pub judge: Option<&'a dyn crate::verify::judge::DreamJudge>,
    /// The dream check's bounds.
    pub thresholds: crate::verify::Thresholds,
    /// The detector (the built-in refiner finds the robot with it too).
    pub detector: DetectorConfig,
    /// A box CSV to take the robot's boxes from instead of the detector.
    pub boxes: Option<PathBuf>,
    /// The extraction's settings.
    pub settings: ExtractSettings,
    /// The output folder (the dream goes into its `dream/`).
    pub out: &'a Path,
    /// Ctrl-C.
    pub cancel: &'a CancelToken,
    /// Progress of the extraction: `(stage, done, total)`.
    pub progress: &'a mut dyn FnMut(&str, u64, u64),
    /// A line per stage started or finished (refine, dream).
    pub note: &'a mut dyn FnMut(&str),
}

/// Why [`plan_from_scene`] failed.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The scene image cannot be read or is not an image.
    #[error("{path}: {reason}", path = path.display())]
    Scene {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The output folder cannot be written.
    #[error(transparent)]
    Output(#[from] ReportError),
    /// The refiner's name or options are wrong.
    #[error(transparent)]
    RefinerSetup(#[from] crate::refine::BackendError),
    /// The dreamer's name or options are wrong.
    #[error(transparent)]
    DreamerSetup(#[from] crate::dream::BackendError),
    /// The refiner failed.
    #[error("refine ({backend}): {source}")]
    Refine {
        /// The backend's name.
        backend: String,
        /// Why.
        source: RefineError,
    },
    /// The dreamer failed.
    #[error("dream ({backend}): {source}")]
    Dream {
        /// The backend's name.
        backend: String,
        /// Why.
        source: DreamError,
    },
    /// The user cancelled during refine or dream.
    #[error("cancelled")]
    Cancelled,
    /// The extraction failed (a missing detector model included).
    #[error(transparent)]
    Extract(#[from] PipelineError),
}

impl PlanError {
    /// The process exit code for this error ([`exit_code`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Scene { .. } | Self::RefinerSetup(_) | Self::DreamerSetup(_) => exit_code::BAD_INPUT,
            Self::Output(_) => exit_code::OUTPUT_FAILED,
            Self::Refine { .. } | Self::Dream { .. } => exit_code::BACKEND_FAILED,
            Self::Cancelled => exit_code::CANCELLED,
            Self::Extract(e) => e.exit_code(),
        }
    }
}

/// Reads the scene image and checks that it is a PNG, JPEG or WebP image.
fn read_scene(path: &Path) -> Result<Vec<u8>, PlanError> {
    let bytes = std::fs::read(path).map_err(|e| PlanError::Scene { path: path.to_path_buf(), reason: e.to_string() })?;
    crate::backend::image::read_header(&bytes).map_err(|e| PlanError::Scene { path: path.to_path_buf(), reason: format!("not a usable scene image: {e}") })?;
    Ok(bytes)
}

/// The camera of the dream's frames: the captured camera after the video model's resize + crop.
pub fn dream_camera(captured: &CameraConfig, dream: &Dream) -> CameraConfig {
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

/// Runs refine → dream → extract (see the module doc).
pub fn plan_from_scene(mut req: PlanRequest<'_>) -> Result<ExtractOutcome, PlanError> {
    let scene_bytes = read_scene(req.scene_image)?;
    crate::report::check_writable(req.out)?;
    // A missing detector fails before the refiner and the dreamer spend anything.
    let model = super::resolve_model(&req.detector.model);
    if req.boxes.is_none() && !model.is_file() {
        return Err(PipelineError::Detect(DetectError::ModelNotFound { path: model }).into());
    }
    let refiner = crate::refine::backend_by_name(req.refiner.name, req.refiner.options, &req.detector)?;
    let servers = dream_servers(&req)?;
    (req.note)(&format!("refine ({}): {}", refiner.name(), req.prompt));
    let t = Instant::now();
    let refine_req = RefineRequest { scene_path: req.scene_image, scene_bytes: &scene_bytes, command: req.prompt, robot: req.robot, camera: req.camera, cancel: req.cancel };
    let task = match refiner.refine(&refine_req) {
        Ok(t) => t,
        Err(RefineError::Cancelled) => return Err(PlanError::Cancelled),
        Err(source) => return Err(PlanError::Refine { backend: refiner.name().to_string(), source }),
    };
    let refine_s = t.elapsed().as_secs_f64();
    (req.note)(&format!("refined: {}", task.prompt));
    dream_candidates(&mut req, &servers, &task, refine_s)
}

/// A dreamer on one server.
struct Server {
    label: String,
    dreamer: Box<dyn Dreamer>,
}

/// The dreamers: one per `--dream-server`, or one (`local`) with the dreamer's options. Each is
/// wrapped in the dream cache when there is one.
fn dream_servers(req: &PlanRequest<'_>) -> Result<Vec<Server>, PlanError> {
    let specs: Vec<(String, Vec<String>)> = if req.dream_servers.is_empty() {
        vec![("local".to_string(), Vec::new())]
    } else {
        req.dream_servers
            .iter()
            .map(|spec| {
                let (label, opts) = spec.split_once(':').unwrap_or((spec.as_str(), ""));
                let label = label.trim();
                if label.is_empty() {
                    return Err(PlanError::DreamerSetup(crate::dream::BackendError::Setup(DreamError::Config {
                        field: "--dream-server".into(),
                        reason: format!("{spec:?} has no label (want LABEL[:KEY=VALUE,...])"),
                    })));
                }
                Ok((label.to_string(), opts.split(',').map(str::trim).filter(|o| !o.is_empty()).map(String::from).collect()))
            })
            .collect::<Result<_, _>>()?
    };
    let mut seen = std::collections::BTreeSet::new();
    let mut servers = Vec::new();
    for (label, extra) in specs {
        if !seen.insert(label.clone()) {
            return Err(PlanError::DreamerSetup(crate::dream::BackendError::Setup(DreamError::Config {
                field: "--dream-server".into(),
                reason: format!("the label {label:?} is given twice"),
            })));
        }
        let options: Vec<String> = req.dreamer.options.iter().cloned().chain(extra).collect();
        let dreamer = crate::dream::backend_by_name(req.dreamer.name, &options)?;
        // Content-addressed cache: the same scene, prompt, seed, model and settings never pay twice.
        let dreamer: Box<dyn Dreamer> = match req.dream_cache.clone() {
            Some(dir) => Box::new(CachedDreamer::new(dreamer, DreamCache::new(dir), req.refresh_cache)),
            None => dreamer,
        };
        servers.push(Server { label, dreamer });
    }
    Ok(servers)
}

/// What a worker hands back: the candidate, its server, the dream (or why it failed), seconds.
type Dreamt = (u32, String, Result<Dream, PlanError>, f64);

/// Dreams the candidates on the servers in parallel (each server one dream at a time, candidates
/// handed out in index order) and checks each on this thread as it arrives. Without
/// `score_all_dreams`, no new dream starts once one passes; the dreams in flight are finished and
/// checked too, and the accepted candidate with the lowest index wins, so the choice does not
/// depend on which server was faster. With it, every candidate is dreamt and the pass whose path
/// ends nearest the goal wins (ties: the lowest index).
fn dream_candidates(req: &mut PlanRequest<'_>, servers: &[Server], task: &crate::refine::RefinedTask, refine_s: f64) -> Result<ExtractOutcome, PlanError> {
    use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
    let n = req.dreams.max(1);
    let folder = |k: u32| if n == 1 { req.out.to_path_buf() } else { req.out.join("candidates").join(k.to_string()) };
    let folders: Vec<PathBuf> = (0..n).map(folder).collect();
    let next = AtomicU32::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<Dreamt>();
    let (scene_image, camera, robot, cancel, seed0, score_all) = (req.scene_image, req.camera, req.robot, req.cancel, req.seed, req.score_all_dreams);
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut accepted: Vec<(u32, ExtractOutcome)> = Vec::new();
    let mut first_error: Option<(u32, PlanError)> = None;
    let mut last_rejection: Option<(PathBuf, Box<crate::verify::Verification>)> = None;
    std::thread::scope(|scope| {
        for server in servers {
            let (tx, next, stop, folders) = (tx.clone(), &next, &stop, &folders);
            scope.spawn(move || loop {
                if stop.load(Ordering::SeqCst) || cancel.is_cancelled() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= n {
                    break;
                }
                let seed = seed0.wrapping_add(u64::from(k));
                let t = Instant::now();
                let dream_dir = folders[k as usize].join("dream");
                let dream_req = DreamRequest { scene_path: scene_image, task, camera, robot, seed, out_dir: &dream_dir, cancel };
                let result = match server.dreamer.dream(&dream_req) {
                    Ok(d) => Ok(d),
                    Err(DreamError::Cancelled) => Err(PlanError::Cancelled),
                    Err(source) => Err(PlanError::Dream { backend: server.dreamer.name().to_string(), source }),
                };
                if tx.send((k, server.label.clone(), result, t.elapsed().as_secs_f64())).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for (k, label, result, dream_s) in rx {
            let seed = seed0.wrapping_add(u64::from(k));
            let out = &folders[k as usize];
            (req.note)(&format!("dream {}/{n} (seed {seed}) on {label}: {dream_s:.1} s", k + 1));
            let t = Instant::now();
            let checked = result.and_then(|dream| extract_candidate(req, task, dream, refine_s, dream_s, out));
            let seconds = dream_s + t.elapsed().as_secs_f64();
            let mut c = Candidate { index: k, seed, server: label, accepted: false, reason: None, dream_s, seconds, folder: out.display().to_string() };
            match checked {
                Ok(outcome) => {
                    (req.note)(&format!("dream {}/{n} (seed {seed}) accepted", k + 1));
                    c.accepted = true;
                    accepted.push((k, outcome));
                    if !score_all {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
                Err(PlanError::Extract(PipelineError::DreamRejected { out: o, verification })) => {
                    (req.note)(&format!("dream {}/{n} (seed {seed}) {}", k + 1, verification.summary()));
                    c.reason = Some(verification.summary());
                    c.folder = o.display().to_string();
                    last_rejection = Some((o, verification));
                }
                Err(e) => {
                    // A failed dream or extraction stops the run (as it would with one dream).
                    c.reason = Some(e.to_string());
                    stop.store(true, Ordering::SeqCst);
                    if first_error.as_ref().is_none_or(|(i, _)| k < *i) {
                        first_error = Some((k, e));
                    }
                }
            }
            candidates.push(c);
        }
    });
    candidates.sort_by_key(|c| c.index);
    if let Some((_, e)) = first_error {
        write_candidates(req.out, &candidates)?;
        return Err(e);
    }
    let best = if score_all {
        let end_error = |o: &ExtractOutcome| {
            o.report.verification.as_ref().and_then(|v| v.checks.iter().find(|c| c.check == crate::verify::CheckKind::EndsAtGoal).map(|c| c.figure)).unwrap_or(f64::INFINITY)
        };
        accepted.iter().enumerate().min_by(|a, b| end_error(&a.1 .1).total_cmp(&end_error(&b.1 .1)).then(a.1 .0.cmp(&b.1 .0))).map(|(i, _)| i)
    } else {
        accepted.iter().enumerate().min_by_key(|(_, (k, _))| *k).map(|(i, _)| i)
    };
    let Some(best) = best else {
        write_candidates(req.out, &candidates)?;
        return Err(match last_rejection {
            Some((out, verification)) => PipelineError::DreamRejected { out, verification }.into(),
            None => PlanError::Cancelled,
        });
    };
    let (k, mut outcome) = accepted.swap_remove(best);
    if n > 1 {
        outcome.files = promote(&folders[k as usize], req.out)?;
        for c in &mut candidates {
            if c.index == k {
                c.folder = req.out.display().to_string();
            }
        }
    }
    outcome.report.candidates = candidates;
    crate::report::write_bytes(&req.out.join("report.json"), outcome.report.to_json().map_err(PipelineError::from)?.as_bytes()).map_err(PipelineError::from)?;
    crate::report::html::write_run(req.out).map_err(PipelineError::from)?;
    Ok(outcome)
}

/// One dream candidate's verdict (report.json's `candidates`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Candidate {
    /// 0-based.
    pub index: u32,
    /// Its seed.
    pub seed: u64,
    /// The dream server it ran on (`local` without `--dream-server`).
    pub server: String,
    /// Whether the dream check accepted it.
    pub accepted: bool,
    /// Why it was rejected.
    pub reason: Option<String>,
    /// Dream time, s.
    pub dream_s: f64,
    /// Dream and extraction time, s.
    pub seconds: f64,
    /// Where its outputs are.
    pub folder: String,
}

fn write_candidates(out: &Path, c: &[Candidate]) -> Result<(), PlanError> {
    let text = serde_json::to_string_pretty(c).unwrap_or_default();
    crate::report::write_bytes(&out.join("candidates.json"), text.as_bytes()).map_err(|e| PlanError::Extract(PipelineError::from(e)))
}

/// Moves an accepted candidate's files up into `out` (replacing an earlier run's); the paths.
fn promote(from: &Path, out: &Path) -> Result<Vec<PathBuf>, PlanError> {
    let io = |p: &Path, e: std::io::Error| PlanError::Output(ReportError::Io { path: p.to_path_buf(), message: e.to_string() });
    let mut files = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(from).map_err(|e| io(from, e))?.filter_map(|e| e.ok().map(|e| e.file_name())).collect();
    // The plan files last, as everywhere.
    names.sort_by_key(|n| (crate::report::PLAN_FILES.iter().any(|p| std::ffi::OsStr::new(p) == n.as_os_str()), n.clone()));
    for name in names {
        let (src, dst) = (from.join(&name), out.join(&name));
        if dst.is_dir() {
            std::fs::remove_dir_all(&dst).map_err(|e| io(&dst, e))?;
        }
        std::fs::rename(&src, &dst).map_err(|e| io(&dst, e))?;
        files.push(dst);
    }
    Ok(files)
}

/// Extracts one candidate's dream into `out` (the dream is in `out/dream`) and checks it.
fn extract_candidate(req: &mut PlanRequest<'_>, task: &crate::refine::RefinedTask, dream: Dream, refine_s: f64, dream_s: f64, out: &Path) -> Result<ExtractOutcome, PlanError> {
    let frame_camera = dream_camera(req.camera, &dream);
    let s = req.settings.clone();
    let video = dream.video.clone();
    let ground_truth = dream.ground_truth.clone();
    let requested_speed_m_s = s.speed_m_s.or(task.speed_m_s);
    // The task's objects are grounded in the captured photo's plan frame: the first camera's.
    let expect = match crate::geometry::GroundPlane::from_config(req.camera) {
        Ok(plan) => crate::verify::expectation_from_task(task, &crate::geometry::Camera::from_config(req.camera), &plan, req.robot.body.length_m, req.thresholds),
        Err(_) => crate::verify::Expectation { require_rest: true, thresholds: req.thresholds, ..Default::default() },
    };
    Ok(extract(ExtractRequest {
        video: &video,
        camera_file: req.camera_file,
        camera: &frame_camera,
        robot_file: req.robot_file,
        robot: req.robot,
        detections: match &req.boxes {
            Some(b) => DetectionSource::BoxesFile(b.clone()),
            None => DetectionSource::Model(req.detector.clone()),
        },
        trajectory: s.trajectory,
        camera_motion: s.camera_motion,
        out,
        ground_truth: ground_truth.as_deref(),
        annotate_video: s.annotate_video,
        record_mcap: s.record_mcap,
        requested_speed_m_s,
        goal_tolerance_m: s.goal_tolerance_m,
        plan_id: s.plan_id,
        created_unix_ms: s.created_unix_ms,
        dreamed: Some(Dreamed { scene_image: req.scene_image.to_path_buf(), task: task.clone(), dream, refine_s, dream_s }),
        expect,
        judge: req.judge,
        cancel: req.cancel,
        progress: &mut *req.progress,
    })?)
}
