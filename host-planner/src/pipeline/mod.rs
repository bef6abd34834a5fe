//! The pipeline, in stages: refine → dream → extract, where the extraction of a video (a
//! dream, or one made elsewhere) is its own street of stages:
//!
//! | stage | module | in | out |
//! |---|---|---|---|
//! | detect + camera motion | [`observe`] | the video, the detector (or a box file), the first frame's camera | per-frame detections, per-frame camera poses, the first frame |
//! | robot trajectory | [`locate`] | detections, camera poses, the robot file's body box | the tracked boxes ([`Observation`]s) and the filtered ground [`Trajectory`] (plan frame, m, s, rad) |
//! | plan | [`route`] | the trajectory, the robot's limits, the camera's mount | the resampled path with its speed profile and the wire [`Plan`] |
//! | dream check | [`check`] | detections, camera poses, trajectory, the robot's limits, the expected goal and objects | the [`crate::verify::Verification`]: every check's figure, bound and verdict; a rejected video's plan goes under `rejected/` and the run ends with [`PipelineError::DreamRejected`] |
//! | outputs | [`outputs`] | all of the above | trajectory.csv, plan.bin, overlay.png, plot.png, annotated.mp4 in the staging folder |
//! | report | [`report`] | all of the above | the typed [`report::Report`] (report.json), then plan.json, committed last |
//!
//! [`extract()`] runs the extraction on an [`ExtractRequest`] and returns an [`ExtractOutcome`]
//! (the plan, the trajectory, the files written, the report) or a [`PipelineError`] that says
//! what to fix; a failed run leaves no plan in the output folder (see [`crate::report`]).
//! [`from_scene::plan_from_scene`] runs the whole pipeline on a [`from_scene::PlanRequest`]:
//! the scene photo and command through the refiner and dreamer named in the request
//! ([`crate::refine::backend_by_name`], [`crate::dream::backend_by_name`]), then the extraction.
//! The `dreamtonav` binary's `cli/` only turns command lines into these requests.
//!
//! Frames are streamed: the decoded frame (and a few read ahead: two in the decoder's queue, two
//! between the detector's thread and the camera motion), the camera-motion keyframe pyramid and
//! per-frame boxes and poses are all that is kept, so memory does not grow with the video's length
//! beyond a few hundred bytes per frame. A second pass over the video draws `annotated.mp4`.

pub mod check;
mod extract;
pub mod from_scene;
mod io;
pub mod locate;
pub mod observe;
pub mod outputs;
pub mod report;
pub mod route;

use std::path::{Path, PathBuf};

use crate::detect::{BoxXyxy, DetectError, DetectorConfig};
use crate::plan_build::PathError;
use crate::geometry::ground_pose::BoundingBox;
use crate::report::ReportError;
use crate::trajectory::TrajectoryError;
use crate::video::VideoError;

pub use extract::{extract, ExtractOutcome, ExtractRequest, Dreamed};
pub use io::{read_boxes_csv, read_truth_csv};
#[cfg(doc)]
use {crate::trajectory::{Observation, Trajectory}, shared_types::planner_to_robot::Plan};

/// Exit codes of `dreamtonav` (also in `dreamtonav --help` and the README).
pub mod exit_code {
    /// Success.
    pub const OK: u8 = 0;
    /// An unexpected internal error.
    pub const INTERNAL: u8 = 1;
    /// Bad command line (clap's own code), including a flag's value out of its range.
    pub const USAGE: u8 = 2;
    /// An input file is wrong: a config, the video, the scene image, a camera that does not
    /// match the video, a robot file of the wrong kind, a plan or key file.
    pub const BAD_INPUT: u8 = 3;
    /// The robot's path could not be extracted (robot never found, long gaps, path too short).
    pub const EXTRACTION_FAILED: u8 = 4;
    /// Something the machine lacks: ffmpeg, ONNX Runtime, the detector model.
    pub const MISSING_DEPENDENCY: u8 = 5;
    /// The refiner or dreamer backend failed.
    pub const BACKEND_FAILED: u8 = 6;
    /// The output folder could not be written.
    pub const OUTPUT_FAILED: u8 = 7;
    /// The plan did not reach its goal: `demo --execute` (the simulated robot did not reach it,
    /// or the runtime could not be run: `dtn-robot` missing, a child process failed), `send
    /// --watch` and `watch --until-done` (the plan ended aborted, stopped or faulted).
    pub const EXECUTION_FAILED: u8 = 8;
    /// The robot refused the request (`send`, `stop`, `cancel`, `ping`); the refusal reason is
    /// printed.
    pub const ROBOT_REFUSED: u8 = 9;
    /// The robot could not be reached or did not answer in time (`send`, `watch`, `stop`,
    /// `cancel`, `ping`).
    pub const LINK_FAILED: u8 = 10;
    /// The dream check rejected the video (`plan`, `extract`, `demo`): report.json's
    /// `verification` says which check failed; the plan files are under `rejected/` and `send`
    /// refuses them.
    pub const DREAM_REJECTED: u8 = 11;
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
    /// The dream check rejected the video; the outputs are in `out` (the plan under `rejected/`).
    #[error("dream {}; outputs in {}, the plan (not sendable) under {}/rejected/", verification.summary(), out.display(), out.display())]
    DreamRejected {
        /// The output folder.
        out: PathBuf,
        /// The checks.
        verification: Box<crate::verify::Verification>,
    },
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
            Self::Detect(DetectError::BadConfig { .. }) => exit_code::BAD_INPUT,
            Self::Detect(_) => exit_code::INTERNAL,
            Self::Trajectory { .. } | Self::Path(_) | Self::CameraMotion(_) => exit_code::EXTRACTION_FAILED,
            Self::Report(_) => exit_code::OUTPUT_FAILED,
            Self::Cancelled => exit_code::CANCELLED,
            Self::DreamRejected { .. } => exit_code::DREAM_REJECTED,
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

/// Peak resident set size of this process, bytes (Linux `VmHWM`; `None` elsewhere).
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub(crate) fn to_bbox(b: &BoxXyxy) -> BoundingBox {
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

