//! `report.json`: one typed [`Report`], built by the extraction's last stage and written by
//! [`Report::write`] (the only writer; `demo --execute` fills [`Report::execution`] and writes
//! the whole report again through it, atomically).
//!
//! In: what the stages measured (inputs, video, timings, detection counts, camera motion, the
//! trajectory's counts and per-frame points, the path, the error against ground truth) and, for
//! a dreamed video, the refined task and the dream. Out: pretty-printed JSON whose keys are in
//! alphabetical order at every level (the report goes through `serde_json::Value`, whose map is
//! sorted, so the bytes do not depend on the field order below). Units as the key names say:
//! m, s, rad, px; positions in the plan frame ([`crate::geometry::plan_frame`]).

use std::path::Path;

use serde::Serialize;

use crate::camera_motion::MotionSummary;
use crate::dream::Dream;
use crate::execute::ExecutionReport;
use crate::refine::RefinedTask;
use crate::report::ReportError;
use crate::trajectory::{PointFlag, TrajectoryStats, TruthErrors};
use crate::camera_motion::MotionStatus;

/// The format version of report.json.
pub const REPORT_VERSION: u32 = 1;

/// Everything in `report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// [`REPORT_VERSION`].
    pub version: u32,
    /// What the run was given.
    pub inputs: Inputs,
    /// The video's size and rate.
    pub video: VideoSummary,
    /// Seconds per stage and in all.
    pub timings_s: Timings,
    /// Peak resident set size of the process, bytes (Linux only).
    pub peak_rss_bytes: Option<u64>,
    /// How often the robot was found.
    pub detection: DetectionSummary,
    /// The camera's motion through the video.
    pub camera_motion: MotionSummary,
    /// The trajectory's counts (detected, bridged, interpolated, rejected, …).
    pub trajectory: TrajectoryStats,
    /// The robot's heading at the start of the clip (the plan's start yaw) and how it was found.
    pub start_heading: Option<crate::trajectory::StartHeading>,
    /// The planned path.
    pub path: PathSummary,
    /// The error against the ground truth, when there is one.
    pub ground_truth: Option<TruthErrors>,
    /// Notes on outputs left out (e.g. annotated.mp4 without ffmpeg).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// Whether annotated.mp4 was written.
    pub annotated_video: bool,
    /// One row per video frame.
    pub per_frame: Vec<FrameRow>,
    /// The refined task (a dreamed video only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task: Option<RefinedTask>,
    /// The dream (a dreamed video only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dream: Option<Dream>,
    /// The scene image the dream started from (a dreamed video only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene_image: Option<String>,
    /// The plan's run on a simulated robot (`demo --execute` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub execution: Option<ExecutionReport>,
    /// The dream check: every check's figure, bound and verdict.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub verification: Option<crate::verify::Verification>,
    /// Every dream candidate of `plan --dreams N` (N > 1, or the run of one) and its verdict.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub candidates: Vec<super::from_scene::Candidate>,
    /// `run.mcap`, when written ([`crate::record`]): its size, messages and topics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<crate::record::Recorded>,
}

/// `inputs`: the files and choices of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Inputs {
    /// The video file or frame folder.
    pub video: String,
    /// The camera file.
    pub camera_file: String,
    /// The robot file.
    pub robot_file: String,
    /// The robot's name.
    pub robot: String,
    /// Its kind (`diff_drive`, `quadruped`).
    pub robot_kind: String,
    /// Where the boxes came from (`model FILE` or `boxes file FILE`).
    pub detections: String,
    /// `ground_fit` or `ippe_bbox`.
    pub pose_method: String,
    /// The ground-truth CSV, when given.
    pub ground_truth: Option<String>,
}

/// `video`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VideoSummary {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// Frames read.
    pub frames: usize,
}

/// `timings_s`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Timings {
    /// Per stage, in the order run (refine and dream first when they ran).
    pub stages: Vec<StageTime>,
    /// The whole run, s.
    pub total: f64,
}

/// One stage's time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageTime {
    /// The stage's name.
    pub stage: String,
    /// Its time, s.
    pub seconds: f64,
}

/// `detection`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectionSummary {
    /// Frames in the video.
    pub frames: usize,
    /// Frames with the robot detected.
    pub detected: usize,
    /// Frames bridged by the tracker.
    pub bridged: usize,
    /// `detected / frames`.
    pub detection_rate: f64,
    /// The detector classes that stand for the robot file's kind.
    pub classes: Vec<String>,
    /// How the frames were searched (crops, whole frames) and how many boxes of the other
    /// robot class were taken as the robot because they fitted its track; absent when every
    /// whole frame was searched (`--whole-frame`) or the boxes came from a file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub search: Option<crate::detect::crop::CropStats>,
}

/// `path`: the planned path.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathSummary {
    /// Length, m.
    pub length_m: f64,
    /// Duration at the speed profile, s.
    pub duration_s: f64,
    /// Waypoints.
    pub waypoints: usize,
    /// The start pose.
    pub start: StartPose,
    /// The goal.
    pub goal: GoalPoint,
    /// The speed cap used, m/s.
    pub max_speed_m_s: f64,
    /// What plan.bin holds.
    pub plan_bin: &'static str,
}

/// The start pose of the path (plan frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StartPose {
    /// m.
    pub x_m: Option<f64>,
    /// m.
    pub y_m: Option<f64>,
    /// rad.
    pub yaw_rad: f64,
}

/// The goal of the path (plan frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GoalPoint {
    /// m.
    pub x_m: Option<f64>,
    /// m.
    pub y_m: Option<f64>,
}

/// What `plan.bin` holds (the `path.plan_bin` entry).
pub const PLAN_BIN_NOTE: &str = "postcard body of the Plan message (kind 0x01; no envelope, sequence number or MAC)";

/// One `per_frame` row: the robot's smoothed pose and the camera of that frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameRow {
    /// Frame index.
    pub frame: usize,
    /// Time, s.
    pub t: f64,
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// rad.
    pub yaw: f64,
    /// Position uncertainty, m.
    pub sigma_m: f64,
    /// How the point was made.
    pub flag: PointFlag,
    /// Where the frame's box came from: `detected`, `bridged` (interpolated by the tracker
    /// across a short gap, not seen) or `missing`.
    #[serde(rename = "box")]
    pub box_source: crate::trajectory::BoxSource,
    /// The per-frame measurement, m.
    pub measured: Option<(f64, f64)>,
    /// The ground fit's RMS, px.
    pub fit_rms_px: Option<f64>,
    /// The ground fit's own yaw and σ (no heading prior; up to a half turn), rad.
    pub fit_yaw: Option<(f64, f64)>,
    /// The camera.
    pub camera: FrameCamera,
}

/// The camera of one frame (its centre in the plan frame, m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameCamera {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// m.
    pub z: f64,
    /// How the pose was found.
    pub status: MotionStatus,
    /// Inliers of its homography.
    pub inliers: usize,
    /// Reprojection RMS, px.
    pub reprojection_rms_px: f64,
    /// Whether the frame is a keyframe.
    pub keyframe: bool,
}

impl Report {
    /// The report as pretty-printed JSON (keys sorted at every level).
    pub fn to_json(&self) -> Result<String, ReportError> {
        let value = serde_json::to_value(self).map_err(|e| ReportError::Encode(e.to_string()))?;
        serde_json::to_string_pretty(&value).map_err(|e| ReportError::Encode(e.to_string()))
    }

    /// Writes the report to `path` (a new file next to it, then renamed over it: a reader never
    /// sees half a report).
    pub fn write(&self, path: &Path) -> Result<(), ReportError> {
        crate::report::replace_file(path, self.to_json()?.as_bytes())
    }
}
