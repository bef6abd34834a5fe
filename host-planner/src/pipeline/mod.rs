//! The extraction pipeline end to end: a video (a dream, or one made elsewhere) → detections →
//! camera motion → robot trajectory → path → Plan → the output folder.
//!
//! In: an [`ExtractRequest`] — the video, the camera file of its first frame (at the video's
//! resolution), the robot file, where detections come from (the ONNX detector, or a box file),
//! the pose method and the output folder. Out: an [`ExtractOutcome`] (the plan, the trajectory,
//! the files written, the report) or a [`PipelineError`] that says what to fix; a failed run
//! leaves no plan in the output folder (see [`crate::report`]).
//!
//! Frames are streamed: the decoded frame (and two read ahead), the camera-motion keyframe
//! pyramid and per-frame boxes and poses are all that is kept, so memory does not grow with the
//! video's length beyond a few hundred bytes per frame. A second pass over the video draws `annotated.mp4`.
//!
//! [`cli`] holds the `plan`, `extract` and `demo` subcommands of `dreamtonav`.

pub mod cli;
mod io;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hw_config::{CameraConfig, RobotConfig};
use serde_json::json;
use shared_types::names::PlanId;
use shared_types::planner_to_robot::Plan;

use crate::camera_motion::{summarize, CameraMotionConfig, CameraMotionEstimator, CameraPoseEstimate};
use crate::cancel::CancelToken;
use crate::detect::track::{classes_for_kind, track_robot, TrackConfig, TrackState};
use crate::detect::{BoxXyxy, DetectError, Detection, Detector, DetectorConfig};
use crate::geometry::camera::Camera;
use crate::geometry::ground_pose::{BodyBox, BoundingBox};
use crate::geometry::plan_frame::PlanFrame;
use crate::path::{build_path, PathError, PathSettings, PlanMeta, SpeedLimits};
use crate::report::draw::Canvas;
use crate::report::plot::{render_plot, Series};
use crate::link::plan_file::PlanFile;
use crate::report::{plan_body, save_png, trajectory_csv, write_bytes, ReportError, Staging};
use crate::trajectory::{compare_with_truth, extract_trajectory, pixel_in_frame, BoxSource, Observation, Trajectory, TrajectoryConfig, TrajectoryError, TruthErrors};
use crate::video::{self, VideoError, VideoWriter, WriterOptions};

pub use io::{read_boxes_csv, read_truth_csv};

/// Exit codes of the pipeline subcommands (also in `dreamtonav --help`).
pub mod exit_code {
    /// Success.
    pub const OK: u8 = 0;
    /// An unexpected internal error.
    pub const INTERNAL: u8 = 1;
    /// Bad command line (clap's own code).
    pub const USAGE: u8 = 2;
    /// An input file is wrong: a config, the video, a camera that does not match the video, a
    /// robot file of the wrong kind.
    pub const BAD_INPUT: u8 = 3;
    /// The robot's path could not be extracted (robot never found, long gaps, path too short).
    pub const EXTRACTION_FAILED: u8 = 4;
    /// Something the machine lacks: ffmpeg, ONNX Runtime, the detector model.
    pub const MISSING_DEPENDENCY: u8 = 5;
    /// The refiner or dreamer backend failed.
    pub const BACKEND_FAILED: u8 = 6;
    /// The output folder could not be written.
    pub const OUTPUT_FAILED: u8 = 7;
    /// `demo --execute`: the simulated robot did not reach the goal, or the runtime could not
    /// be run (`dtn-robot` missing, a child process failed).
    pub const EXECUTION_FAILED: u8 = 8;
    /// Cancelled (Ctrl-C).
    pub const CANCELLED: u8 = 130;
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Reading the video failed.
    #[error(transparent)]
    Video(#[from] VideoError),
    /// The camera file does not describe the video's frames.
    #[error(
        "{camera_file}: the camera file describes {camera_width}x{camera_height} px images but {video} is {video_width}x{video_height} px; \
         give the camera of the video's first frame (for a dream: the captured camera after the video model's resize and crop)",
        camera_file = camera_file.display(), video = video.display()
    )]
    CameraMismatch {
        /// The camera file.
        camera_file: PathBuf,
        /// Its width, px.
        camera_width: u32,
        /// Its height, px.
        camera_height: u32,
        /// The video.
        video: PathBuf,
        /// Its width, px.
        video_width: u32,
        /// Its height, px.
        video_height: u32,
    },
    /// The robot in the video is of another kind than the robot file says.
    #[error(
        "{robot_file}: the robot file is a {kind} robot (detector classes {expected:?}) but the video shows a `{found}` in {frames} of {total} frames; \
         use the robot file of the robot in the video",
        robot_file = robot_file.display()
    )]
    WrongRobotKind {
        /// The robot file.
        robot_file: PathBuf,
        /// Its kind.
        kind: String,
        /// The classes that kind stands for.
        expected: Vec<String>,
        /// The class seen instead.
        found: String,
        /// Frames it was seen in.
        frames: usize,
        /// Frames in the video.
        total: usize,
    },
    /// The detector could not run.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// The trajectory could not be extracted.
    #[error("{video}: {source}", video = video.display())]
    Trajectory {
        /// The video.
        video: PathBuf,
        /// Why.
        source: TrajectoryError,
    },
    /// The camera motion could not be estimated.
    #[error(transparent)]
    CameraMotion(#[from] crate::camera_motion::CameraMotionError),
    /// The path could not be built.
    #[error("path: {0}")]
    Path(#[from] PathError),
    /// A side file (boxes, ground truth) is malformed.
    #[error("{path}:{line}: {message}", path = path.display())]
    BadFile {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The video has no frames.
    #[error("{video}: the video has no frames", video = video.display())]
    EmptyVideo {
        /// The video.
        video: PathBuf,
    },
    /// Writing outputs failed.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The user cancelled.
    #[error("cancelled")]
    Cancelled,
}

impl PipelineError {
    /// The process exit code for this error ([`exit_code`]).
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Video(VideoError::FfmpegMissing { .. }) => exit_code::MISSING_DEPENDENCY,
            Self::Detect(
                DetectError::ModelNotFound { .. }
                | DetectError::OnnxRuntimeMissing { .. }
                | DetectError::OnnxRuntimeLoad { .. }
                | DetectError::OpenVinoMissing { .. }
                | DetectError::OpenVinoLoad { .. },
            ) => {
                exit_code::MISSING_DEPENDENCY
            }
            Self::Video(_) | Self::CameraMismatch { .. } | Self::WrongRobotKind { .. } | Self::BadFile { .. } | Self::EmptyVideo { .. } => exit_code::BAD_INPUT,
            Self::Detect(_) => exit_code::INTERNAL,
            Self::Trajectory { .. } | Self::Path(_) | Self::CameraMotion(_) => exit_code::EXTRACTION_FAILED,
            Self::Report(_) => exit_code::OUTPUT_FAILED,
            Self::Cancelled => exit_code::CANCELLED,
        }
    }
}

/// Where the robot's boxes come from.
#[derive(Debug, Clone, PartialEq)]
pub enum DetectionSource {
    /// The YOLO ONNX detector.
    Model(DetectorConfig),
    /// A CSV of boxes (`frame,x0,y0,x1,y1[,class[,score]]`, pixels): detections made elsewhere,
    /// or the renderer's true boxes for evaluating the rest of the pipeline.
    BoxesFile(PathBuf),
}

/// Everything an extraction needs.
pub struct ExtractRequest<'a> {
    /// The video file or frame folder.
    pub video: &'a Path,
    /// The camera file (first frame, at the video's resolution).
    pub camera_file: &'a Path,
    /// Its contents.
    pub camera: &'a CameraConfig,
    /// The robot file.
    pub robot_file: &'a Path,
    /// Its contents.
    pub robot: &'a RobotConfig,
    /// Detections.
    pub detections: DetectionSource,
    /// Trajectory settings (pose method etc.).
    pub trajectory: TrajectoryConfig,
    /// Camera-motion settings.
    pub camera_motion: CameraMotionConfig,
    /// The output folder.
    pub out: &'a Path,
    /// A ground-truth CSV (`frame,t,x,y,yaw` or with `x_m`, `y_m`), plan frame.
    pub ground_truth: Option<&'a Path>,
    /// Write `annotated.mp4` (needs ffmpeg).
    pub annotate_video: bool,
    /// A speed cap from the task, m/s.
    pub requested_speed_m_s: Option<f64>,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f64,
    /// Plan id.
    pub plan_id: u32,
    /// Creation time, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// Extra entries for report.json (the refined task, the dream, …).
    pub extra_report: serde_json::Map<String, serde_json::Value>,
    /// Extra stage timings measured by the caller (refine, dream), s.
    pub extra_timings: Vec<(String, f64)>,
    /// Ctrl-C.
    pub cancel: &'a CancelToken,
    /// Progress: `(stage, done, total)`.
    pub progress: &'a mut dyn FnMut(&str, u64, u64),
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct ExtractOutcome {
    /// The plan.
    pub plan: Plan,
    /// The trajectory.
    pub trajectory: Trajectory,
    /// Files written (final paths).
    pub files: Vec<PathBuf>,
    /// The contents of report.json.
    pub report: serde_json::Value,
    /// The error against ground truth, when given.
    pub truth: Option<TruthErrors>,
    /// Seconds per stage.
    pub timings: Vec<(String, f64)>,
    /// The camera of every frame.
    pub camera_poses: Vec<CameraPoseEstimate>,
    /// The robot's box in every frame (what the trajectory was made from).
    pub observations: Vec<Observation>,
    /// The camera of the video's frames.
    pub camera: Camera,
}

/// Peak resident set size of this process, bytes (Linux `VmHWM`; `None` elsewhere).
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn to_bbox(b: &BoxXyxy) -> BoundingBox {
    BoundingBox { u_min_px: f64::from(b.x0), v_min_px: f64::from(b.y0), u_max_px: f64::from(b.x1), v_max_px: f64::from(b.y1) }
}

/// Resolves the detector model: as given, else relative to the workspace this binary was built
/// from (so the shipped model is found from any working directory).
pub fn resolve_model(path: &Path) -> PathBuf {
    if path.exists() || path.is_absolute() {
        return path.to_path_buf();
    }
    let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    if ws.exists() { ws } else { path.to_path_buf() }
}

struct Timer {
    rows: BTreeMap<&'static str, f64>,
}

impl Timer {
    fn add(&mut self, stage: &'static str, t: Instant) {
        *self.rows.entry(stage).or_insert(0.0) += t.elapsed().as_secs_f64();
    }
}

/// Runs the extraction (see the module doc).
pub fn extract(req: ExtractRequest<'_>) -> Result<ExtractOutcome, PipelineError> {
    let started = Instant::now();
    let mut timer = Timer { rows: BTreeMap::new() };
    // An earlier run's plan goes first: whatever fails below, no plan is left that looks current.
    crate::report::remove_plan_files(req.out)?;
    // Inputs next: fail before any work on what the user can fix.
    let t = Instant::now();
    let info = video::probe(req.video)?;
    if info.width != req.camera.image.width || info.height != req.camera.image.height {
        return Err(PipelineError::CameraMismatch {
            camera_file: req.camera_file.to_path_buf(),
            camera_width: req.camera.image.width,
            camera_height: req.camera.image.height,
            video: req.video.to_path_buf(),
            video_width: info.width,
            video_height: info.height,
        });
    }
    let camera = Camera::from_config(req.camera);
    let first = PlanFrame::from_config(req.camera).map_err(|e| PipelineError::BadFile { path: req.camera_file.to_path_buf(), line: 0, message: e.to_string() })?;
    let body = BodyBox::from(&req.robot.body);
    let classes: Vec<String> = classes_for_kind(req.robot.kind).iter().map(|s| s.to_string()).collect();
    let truth = match req.ground_truth {
        Some(p) => Some(read_truth_csv(p)?),
        None => None,
    };
    let mut boxes_file = None;
    timer.add("probe", t);
    // Decoded two frames ahead on a thread of its own, overlapping detection (the "decode"
    // stage is then the time spent waiting for a frame; four were no better). Started before the model loads, so
    // ffmpeg's start-up and the first frames overlap the load instead of waiting after it.
    let t = Instant::now();
    let mut reader = video::Prefetch::new(video::open(req.video)?, 2);
    timer.add("decode", t);
    // Loading the model and making the ONNX Runtime session is detection's own cost.
    let t = Instant::now();
    let mut detector = match &req.detections {
        DetectionSource::Model(cfg) => {
            let mut cfg = cfg.clone();
            cfg.model = resolve_model(&cfg.model);
            Some(Detector::new(&cfg)?)
        }
        DetectionSource::BoxesFile(p) => {
            boxes_file = Some(read_boxes_csv(p, classes.first().map_or("robot", |s| s.as_str()))?);
            None
        }
    };
    timer.add("detector_load", t);
    // Pass 1: decode, detect, camera motion.
    let t = Instant::now();
    let total = info.frame_count;
    let mut motion = CameraMotionEstimator::new(&camera, &first, req.camera_motion);
    let mut per_frame: Vec<Vec<Detection>> = Vec::new();
    let mut poses: Vec<CameraPoseEstimate> = Vec::new();
    let mut first_rgb: Option<Vec<u8>> = None;
    // The decoder was opened above; this is the estimator's set-up.
    timer.add("camera_motion", t);
    loop {
        if req.cancel.is_cancelled() {
            return Err(PipelineError::Cancelled);
        }
        let t = Instant::now();
        let Some(frame) = reader.next() else { break };
        let frame = frame?;
        timer.add("decode", t);
        let t = Instant::now();
        let k = per_frame.len();
        let dets = match (&mut detector, &boxes_file) {
            (Some(d), _) => d.detect(&frame)?,
            (None, Some(map)) => map.get(&k).cloned().unwrap_or_default(),
            (None, None) => Vec::new(),
        };
        timer.add("detect", t);
        let t = Instant::now();
        let masks: Vec<BoundingBox> = dets.iter().filter(|d| d.score >= 0.25).map(|d| to_bbox(&d.bbox)).collect();
        let pose = motion.push_rgb(frame.width as usize, frame.height as usize, &frame.data, &masks)?;
        timer.add("camera_motion", t);
        if first_rgb.is_none() {
            first_rgb = Some(frame.data);
        }
        per_frame.push(dets);
        poses.push(pose);
        (req.progress)("detect + camera motion", per_frame.len() as u64, total);
    }
    let n = per_frame.len();
    if n == 0 {
        return Err(PipelineError::EmptyVideo { video: req.video.to_path_buf() });
    }
    // Track and trajectory.
    let t = Instant::now();
    let track = track_robot(&per_frame, &TrackConfig::for_kind(req.robot.kind));
    let (detected, bridged, _missing) = track.counts();
    if detected == 0 {
        // Another robot kind in view is the likely reason.
        let mut other: BTreeMap<String, usize> = BTreeMap::new();
        for dets in &per_frame {
            let mut seen: Vec<&str> = dets.iter().filter(|d| d.score >= 0.25 && !classes.contains(&d.class_name)).map(|d| d.class_name.as_str()).collect();
            seen.dedup();
            for c in seen {
                *other.entry(c.to_string()).or_insert(0) += 1;
            }
        }
        if let Some((found, frames)) = other.into_iter().max_by_key(|(_, c)| *c)
            && frames * 4 >= n
        {
            return Err(PipelineError::WrongRobotKind {
                robot_file: req.robot_file.to_path_buf(),
                kind: req.robot.kind.as_str().to_string(),
                expected: classes,
                found,
                frames,
                total: n,
            });
        }
    }
    let fps = if info.fps > 0.0 { info.fps } else { video::DEFAULT_FOLDER_FPS };
    let observations: Vec<Observation> = track
        .points
        .iter()
        .map(|p| Observation {
            frame: p.frame,
            t_s: p.frame as f64 / fps,
            bbox: p.bbox.as_ref().map(to_bbox),
            source: match p.state {
                TrackState::Detected { .. } => BoxSource::Detected,
                TrackState::Bridged => BoxSource::Bridged,
                TrackState::Missing => BoxSource::Missing,
            },
        })
        .collect();
    let trajectory = extract_trajectory(&observations, &poses, &camera, &body, &req.trajectory)
        .map_err(|source| PipelineError::Trajectory { video: req.video.to_path_buf(), source })?;
    timer.add("trajectory", t);
    // Path and plan.
    let t = Instant::now();
    let limits = SpeedLimits::from_robot(req.robot, req.requested_speed_m_s);
    let path = build_path(&trajectory.xy(), &limits, &PathSettings::default())?;
    let meta = PlanMeta {
        plan_id: PlanId(req.plan_id),
        robot: req.robot.name.clone(),
        created_unix_ms: req.created_unix_ms,
        frame: PlanMeta::frame_from_mount(&req.camera.mount),
        goal_tolerance_m: req.goal_tolerance_m,
    };
    let plan = path.to_plan(&meta)?;
    timer.add("path", t);
    let truth_errors = truth.as_ref().and_then(|tr| compare_with_truth(&trajectory.points, tr));
    // Outputs.
    let t = Instant::now();
    let staging = Staging::new(req.out)?;
    write_bytes(&staging.path("trajectory.csv"), trajectory_csv(&trajectory.points).as_bytes())?;
    let plan_text = PlanFile::from_plan(&plan).to_json();
    write_bytes(&staging.path("plan.bin"), &plan_body(&plan)?)?;
    let path_xy: Vec<(f64, f64)> = path.points.iter().map(|p| (p.x_m, p.y_m)).collect();
    let traj_xy = trajectory.xy();
    let (w, h) = (info.width, info.height);
    if let Some(mut rgb) = first_rgb {
        let mut c = Canvas { width: w, height: h, data: &mut rgb };
        let project = |xy: &[(f64, f64)]| -> Vec<(f64, f64)> { xy.iter().filter_map(|&(x, y)| pixel_in_frame(&camera, &poses[0], x, y)).collect() };
        c.polyline(&project(&traj_xy), 2.0, [40, 120, 255]);
        c.polyline(&project(&path_xy), 4.0, [255, 140, 0]);
        if let (Some(s), Some(g)) = (project(&path_xy).first().copied(), project(&path_xy).last().copied()) {
            c.disc(s.0, s.1, 7.0, [30, 200, 60]);
            c.disc(g.0, g.1, 7.0, [230, 30, 30]);
        }
        save_png(&staging.path("overlay.png"), w, h, &rgb)?;
    }
    let measured: Vec<(f64, f64)> = trajectory.points.iter().filter_map(|p| p.measured_xy_m).collect();
    let truth_xy: Vec<(f64, f64)> = truth.as_ref().map(|t| t.iter().map(|&(_, x, y)| (x, y)).collect()).unwrap_or_default();
    let camera_xy: Vec<(f64, f64)> = poses.iter().map(|p| {
        let c = p.camera_position();
        (c.x, c.y)
    }).collect();
    let mut series = vec![
        Series { label: "planned path", points: &path_xy, rgb: (255, 140, 0), line: true },
        Series { label: "smoothed trajectory", points: &traj_xy, rgb: (40, 120, 255), line: true },
        Series { label: "per-frame measurement", points: &measured, rgb: (120, 120, 120), line: false },
    ];
    if !truth_xy.is_empty() {
        series.push(Series { label: "ground truth", points: &truth_xy, rgb: (20, 160, 60), line: true });
    }
    let plot = render_plot(1000, 720, &format!("{} — {} ({})", req.robot.name.as_str(), req.video.file_name().map_or_else(String::new, |f| f.to_string_lossy().into_owned()), trajectory.method.as_str()), &series, &camera_xy)
        .map_err(|message| ReportError::Render { file: "plot.png", message })?;
    save_png(&staging.path("plot.png"), 1000, 720, &plot)?;
    timer.add("outputs", t);
    // Pass 2: annotated video.
    let mut annotated = false;
    let mut annotate_note = None;
    if req.annotate_video {
        let t = Instant::now();
        if video::ffmpeg_available() {
            // x264 "ultrafast": half veryfast's encode time here (a bigger file; a
            // visualisation, not the product).
            let mut writer = VideoWriter::create(staging.path("annotated.mp4"), w, h, &WriterOptions { fps, preset: "ultrafast".into(), ..WriterOptions::default() })?;
            timer.add("annotate_encode", t);
            let mut reader = video::Prefetch::new(video::open(req.video)?, 2);
            for k in 0.. {
                if req.cancel.is_cancelled() {
                    return Err(PipelineError::Cancelled);
                }
                // The video is decoded a second time here rather than kept from pass 1 (that
                // would hold every frame in memory); the decode is timed on its own.
                let t = Instant::now();
                let Some(frame) = reader.next() else { break };
                let mut frame = frame?;
                timer.add("annotate_decode", t);
                if k >= n {
                    break;
                }
                let t = Instant::now();
                let mut c = Canvas { width: frame.width, height: frame.height, data: &mut frame.data };
                if let Some(o) = observations.get(k)
                    && let Some(b) = o.bbox
                {
                    let col = if o.source == BoxSource::Detected { [40, 220, 60] } else { [250, 220, 0] };
                    c.rect(b.u_min_px, b.v_min_px, b.u_max_px, b.v_max_px, 2.0, col);
                }
                let so_far: Vec<(f64, f64)> = traj_xy[..=k].iter().filter_map(|&(x, y)| pixel_in_frame(&camera, &poses[k], x, y)).collect();
                c.polyline(&so_far, 3.0, [40, 120, 255]);
                if let Some((u, v)) = pixel_in_frame(&camera, &poses[k], traj_xy[k].0, traj_xy[k].1) {
                    c.disc(u, v, 6.0, [230, 30, 30]);
                }
                timer.add("annotate_draw", t);
                let t = Instant::now();
                writer.write(&frame)?;
                timer.add("annotate_encode", t);
                (req.progress)("annotated video", k as u64 + 1, n as u64);
            }
            let t = Instant::now();
            writer.finish()?;
            timer.add("annotate_encode", t);
            annotated = true;
        } else {
            annotate_note = Some("annotated.mp4 not written: ffmpeg is not installed (apt-get install ffmpeg)");
            timer.add("annotate_encode", t);
        }
    }
    // report.json and the plan, last.
    let motion_summary = summarize(&poses);
    let mut timings: Vec<(String, f64)> = req.extra_timings.clone();
    timings.extend(timer.rows.iter().map(|(k, v)| ((*k).to_string(), *v)));
    let total_s = started.elapsed().as_secs_f64() + req.extra_timings.iter().map(|(_, s)| s).sum::<f64>();
    let mut report = serde_json::Map::new();
    report.insert("version".into(), json!(1));
    report.insert("inputs".into(), json!({
        "video": req.video.display().to_string(),
        "camera_file": req.camera_file.display().to_string(),
        "robot_file": req.robot_file.display().to_string(),
        "robot": req.robot.name.as_str(),
        "robot_kind": req.robot.kind.as_str(),
        "detections": match &req.detections { DetectionSource::Model(c) => format!("model {}", resolve_model(&c.model).display()), DetectionSource::BoxesFile(p) => format!("boxes file {}", p.display()) },
        "pose_method": trajectory.method.as_str(),
        "ground_truth": req.ground_truth.map(|p| p.display().to_string()),
    }));
    report.insert("video".into(), json!({ "width": w, "height": h, "fps": fps, "frames": n }));
    report.insert("timings_s".into(), json!({ "stages": timings.iter().map(|(k, v)| json!({"stage": k, "seconds": v})).collect::<Vec<_>>(), "total": total_s }));
    report.insert("peak_rss_bytes".into(), json!(peak_rss_bytes()));
    report.insert("detection".into(), json!({
        "frames": n,
        "detected": detected,
        "bridged": bridged,
        "detection_rate": detected as f64 / n as f64,
        "classes": classes,
    }));
    report.insert("camera_motion".into(), serde_json::to_value(&motion_summary).unwrap_or_default());
    report.insert("trajectory".into(), serde_json::to_value(trajectory.stats).unwrap_or_default());
    report.insert("path".into(), json!({
        "length_m": path.length_m(),
        "duration_s": path.duration_s(),
        "waypoints": path.points.len(),
        "start": { "x_m": path.points.first().map(|p| p.x_m), "y_m": path.points.first().map(|p| p.y_m), "yaw_rad": path.start_yaw_rad },
        "goal": { "x_m": path.points.last().map(|p| p.x_m), "y_m": path.points.last().map(|p| p.y_m) },
        "max_speed_m_s": limits.max_speed_m_s,
        "plan_bin": "postcard body of the Plan message (kind 0x01; no envelope, sequence number or MAC)",
    }));
    report.insert("ground_truth".into(), serde_json::to_value(truth_errors).unwrap_or_default());
    if let Some(note) = annotate_note {
        report.insert("notes".into(), json!([note]));
    }
    report.insert("annotated_video".into(), json!(annotated));
    report.insert("per_frame".into(), json!(trajectory.points.iter().zip(&poses).map(|(p, c)| {
        let cc = c.camera_position();
        json!({
            "frame": p.frame, "t": p.t_s, "x": p.x_m, "y": p.y_m, "yaw": p.yaw_rad, "sigma_m": p.sigma_m,
            "flag": p.flag, "measured": p.measured_xy_m, "fit_rms_px": p.fit_rms_px,
            "camera": { "x": cc.x, "y": cc.y, "z": cc.z, "status": c.status, "inliers": c.inliers, "reprojection_rms_px": c.reprojection_rms_px, "keyframe": c.is_keyframe },
        })
    }).collect::<Vec<_>>()));
    for (k, v) in req.extra_report {
        report.insert(k, v);
    }
    let report = serde_json::Value::Object(report);
    let text = serde_json::to_string_pretty(&report).map_err(|e| ReportError::Encode(e.to_string()))?;
    write_bytes(&staging.path("report.json"), text.as_bytes())?;
    write_bytes(&staging.path("plan.json"), plan_text.as_bytes())?;
    let files = staging.commit()?;
    Ok(ExtractOutcome { plan, trajectory, files, report, truth: truth_errors, timings, camera_poses: poses, observations, camera })
}
