//! The extraction as a street of stages (see the table in [`super`]): [`extract`] checks the
//! inputs, then runs [`observe`](super::observe), [`locate`](super::locate),
//! [`route`](super::route), [`outputs`](super::outputs) and builds the [`Report`], and commits
//! the output folder with the plan last.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use hw_config::{CameraConfig, RobotConfig};
use shared_types::planner_to_robot::Plan;

use super::check::check;
use super::locate::{locate, Located};
use super::observe::{observe, Inputs, Observed};
use super::outputs::{write_outputs, Staged};
use super::report::{DetectionSummary, FrameCamera, FrameRow, GoalPoint, PathSummary, Report, StageTime, StartPose, Timings, VideoSummary, PLAN_BIN_NOTE, REPORT_VERSION};
use super::route::{route, Routed};
use super::{peak_rss_bytes, resolve_model, DetectionSource, PipelineError};
use crate::camera_motion::{summarize, CameraMotionConfig, CameraPoseEstimate};
use crate::cancel::CancelToken;
use crate::dream::Dream;
use crate::geometry::camera::Camera;
use crate::link::plan_file::PlanFile;
use crate::refine::RefinedTask;
use crate::report::write_bytes;
use crate::trajectory::{compare_with_truth, Observation, Trajectory, TrajectoryConfig, TruthErrors};
use crate::verify::{Expectation, Verification};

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
    /// Write `run.mcap` ([`crate::record`]).
    pub record_mcap: bool,
    /// A speed cap from the task, m/s.
    pub requested_speed_m_s: Option<f64>,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f64,
    /// Plan id.
    pub plan_id: u32,
    /// Creation time, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// The refine and dream stages that made the video, when it was dreamed (report.json's
    /// `task`, `dream`, `scene_image` and their timings).
    pub dreamed: Option<Dreamed>,
    /// What the dream check holds the video to (goal region, objects, bounds).
    pub expect: Expectation,
    /// The optional VLM judge of a dream (`plan --judge`): asked when the dream's task is known.
    pub judge: Option<&'a dyn crate::verify::judge::DreamJudge>,
    /// Ctrl-C.
    pub cancel: &'a CancelToken,
    /// Progress: `(stage, done, total)`.
    pub progress: &'a mut dyn FnMut(&str, u64, u64),
}

/// How a dreamed video came about: what goes into report.json beside the extraction.
#[derive(Debug, Clone, PartialEq)]
pub struct Dreamed {
    /// The scene photo.
    pub scene_image: PathBuf,
    /// The refined task.
    pub task: RefinedTask,
    /// The dream.
    pub dream: Dream,
    /// The refine stage's time, s.
    pub refine_s: f64,
    /// The dream stage's time, s.
    pub dream_s: f64,
}

impl Dreamed {
    fn timings(&self) -> [(String, f64); 2] {
        [("refine".to_string(), self.refine_s), ("dream".to_string(), self.dream_s)]
    }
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
    pub report: Report,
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
    /// The dream check (passed: an outcome is returned only for an accepted video).
    pub verification: Verification,
}

/// Seconds per stage, summed over the calls of each stage, in the stages' alphabetical order.
#[derive(Debug, Default)]
pub struct Timer {
    rows: BTreeMap<&'static str, f64>,
}

impl Timer {
    /// Starts timing a piece of a stage.
    pub fn start(&self) -> Instant {
        Instant::now()
    }

    /// Adds the time since `t` to `stage`.
    pub fn add(&mut self, stage: &'static str, t: Instant) {
        self.add_seconds(stage, t.elapsed().as_secs_f64());
    }

    /// Adds `seconds` (timed elsewhere, e.g. on another thread) to `stage`.
    pub fn add_seconds(&mut self, stage: &'static str, seconds: f64) {
        *self.rows.entry(stage).or_insert(0.0) += seconds;
    }
}

/// Runs the extraction (see the module doc).
pub fn extract(mut req: ExtractRequest<'_>) -> Result<ExtractOutcome, PipelineError> {
    let started = Instant::now();
    let mut timer = Timer::default();
    // An earlier run's plan goes first: whatever fails below, no plan is left that looks current.
    crate::report::remove_plan_files(req.out)?;
    // Inputs next: fail before any work on what the user can fix.
    let t = timer.start();
    let inputs = Inputs::check(&req)?;
    timer.add("probe", t);
    let mut seen = observe(&mut req, &inputs, &mut timer)?;
    let t = timer.start();
    let found = locate(&req, &inputs, &seen)?;
    timer.add("trajectory", t);
    let t = timer.start();
    let routed = route(&req, &found.trajectory)?;
    timer.add("path", t);
    let t = timer.start();
    let mut verification = check(&req, &inputs, &seen, &found);
    timer.add("verify", t);
    if let (Some(judge), Some(d), true) = (req.judge, req.dreamed.as_ref(), verification.passed) {
        let t = timer.start();
        let verdict = judge.judge(req.video, &d.task.command, &d.task.prompt, req.cancel);
        verification.add(Verification::judge_check(&judge.describe(), verdict));
        timer.add("judge", t);
    }
    let rejected = !verification.passed;
    let truth = inputs.truth.as_ref().and_then(|tr| compare_with_truth(&found.trajectory.points, tr));
    let mut staged = write_outputs(&mut req, &inputs, &mut seen, &found, &routed, rejected, &mut timer)?;
    let recording = staged.recording.take();
    // report.json and the plan, last.
    let mut timings: Vec<(String, f64)> = req.dreamed.as_ref().map(|d| d.timings().to_vec()).unwrap_or_default();
    let upstream_s: f64 = timings.iter().map(|(_, s)| s).sum();
    timings.extend(timer.rows.iter().map(|(k, v)| ((*k).to_string(), *v)));
    let total_s = started.elapsed().as_secs_f64() + upstream_s;
    let mut report = build_report(&req, &inputs, &seen, &found, &routed, truth, &staged, &timings, total_s);
    report.verification = Some(verification.clone());
    report.recording = recording.map(|mut r| {
        r.path = req.out.join(RUN_MCAP);
        r
    });
    let Staged { staging, .. } = staged;
    write_bytes(&staging.path("report.json"), report.to_json()?.as_bytes())?;
    let mut plan_file = PlanFile::from_plan(&routed.plan);
    if rejected {
        plan_file.rejected = Some(verification.summary());
    }
    write_bytes(&staging.plan_path("plan.json", rejected)?, plan_file.to_json().as_bytes())?;
    let mut files = staging.commit()?;
    // The review page reads the committed folder (a rejected run's page shows why).
    files.push(crate::report::html::write_run(req.out)?);
    if rejected {
        return Err(PipelineError::DreamRejected { out: req.out.to_path_buf(), verification: Box::new(verification) });
    }
    let Located { observations, trajectory, .. } = found;
    Ok(ExtractOutcome { plan: routed.plan, trajectory, files, report, truth, timings, camera_poses: seen.poses, observations, camera: inputs.camera, verification })
}

/// Stage 5: the report of the run.
#[allow(clippy::too_many_arguments)] // one argument per stage's result
fn build_report(
    req: &ExtractRequest<'_>,
    inputs: &Inputs,
    seen: &Observed,
    found: &Located,
    routed: &Routed,
    truth: Option<TruthErrors>,
    staged: &Staged,
    timings: &[(String, f64)],
    total_s: f64,
) -> Report {
    let n = seen.per_frame.len();
    let trajectory = &found.trajectory;
    let path = &routed.path;
    let dreamed = req.dreamed.clone();
    Report {
        version: REPORT_VERSION,
        inputs: super::report::Inputs {
            video: req.video.display().to_string(),
            camera_file: req.camera_file.display().to_string(),
            robot_file: req.robot_file.display().to_string(),
            robot: req.robot.name.as_str().to_string(),
            robot_kind: req.robot.kind.as_str().to_string(),
            detections: match &req.detections {
                DetectionSource::Model(c) => format!("model {}", resolve_model(&c.model).display()),
                DetectionSource::BoxesFile(p) => format!("boxes file {}", p.display()),
            },
            pose_method: trajectory.method.as_str().to_string(),
            ground_truth: req.ground_truth.map(|p| p.display().to_string()),
        },
        video: VideoSummary { width: inputs.info.width, height: inputs.info.height, fps: inputs.fps(), frames: n },
        timings_s: Timings { stages: timings.iter().map(|(k, v)| StageTime { stage: k.clone(), seconds: *v }).collect(), total: total_s },
        peak_rss_bytes: peak_rss_bytes(),
        detection: DetectionSummary { frames: n, detected: found.detected, bridged: found.bridged, detection_rate: found.detected as f64 / n as f64, classes: inputs.classes.clone(), search: seen.crop },
        camera_motion: summarize(&seen.poses),
        trajectory: trajectory.stats,
        start_heading: trajectory.start_heading,
        path: PathSummary {
            length_m: path.length_m(),
            duration_s: path.duration_s(),
            waypoints: path.points.len(),
            start: StartPose { x_m: path.points.first().map(|p| p.x_m), y_m: path.points.first().map(|p| p.y_m), yaw_rad: path.start_yaw_rad },
            goal: GoalPoint { x_m: path.points.last().map(|p| p.x_m), y_m: path.points.last().map(|p| p.y_m) },
            max_speed_m_s: routed.limits.max_speed_m_s,
            plan_bin: PLAN_BIN_NOTE,
        },
        ground_truth: truth,
        notes: staged.note.iter().map(|n| n.to_string()).collect(),
        annotated_video: staged.annotated,
        per_frame: trajectory
            .points
            .iter()
            .zip(&seen.poses)
            .zip(&found.observations)
            .map(|((p, c), o)| {
                let cc = c.camera_position();
                FrameRow {
                    frame: p.frame,
                    t: p.t_s,
                    x: p.x_m,
                    y: p.y_m,
                    yaw: p.yaw_rad,
                    sigma_m: p.sigma_m,
                    flag: p.flag,
                    box_source: o.source,
                    measured: p.measured_xy_m,
                    fit_rms_px: p.fit_rms_px,
                    fit_yaw: p.fit_yaw,
                    camera: FrameCamera { x: cc.x, y: cc.y, z: cc.z, status: c.status, inliers: c.inliers, reprojection_rms_px: c.reprojection_rms_px, keyframe: c.is_keyframe },
                }
            })
            .collect(),
        scene_image: dreamed.as_ref().map(|d| d.scene_image.display().to_string()),
        task: dreamed.as_ref().map(|d| d.task.clone()),
        dream: dreamed.map(|d| d.dream),
        execution: None,
        recording: None,
        verification: None,
        candidates: Vec::new(),
    }
}

/// The run recording's file name.
pub const RUN_MCAP: &str = "run.mcap";

/// What `run.mcap` is made of ([`crate::record::RunRecord`] borrows it): per frame the camera
/// pose, the smoothed and measured robot positions and its box; the plan with headings; the
/// time origin.
pub(super) struct RecordData {
    pub frames: Vec<crate::record::FrameRecord>,
    pub plan: Vec<(f64, f64, f64)>,
    pub start_unix_ns: u64,
}

pub(super) fn record_data(req: &ExtractRequest<'_>, seen: &Observed, found: &Located, routed: &super::route::Routed) -> RecordData {
    use crate::record::FrameRecord;
    let frames: Vec<FrameRecord> = found
        .trajectory
        .points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| {
            let pose = seen.poses.get(i)?;
            let bbox_px = found.observations.get(i).and_then(|o| o.bbox).map(|b| [b.u_min_px, b.v_min_px, b.u_max_px, b.v_max_px]);
            Some(FrameRecord { t_s: p.t_s, camera_from_plan: pose.camera_from_plan, robot: (p.x_m, p.y_m, p.yaw_rad), measured_xy_m: p.measured_xy_m, bbox_px })
        })
        .collect();
    let plan = &routed.plan;
    let mut points: Vec<(f64, f64)> = vec![(f64::from(plan.start.x_mm) / 1000.0, f64::from(plan.start.y_mm) / 1000.0)];
    points.extend(plan.waypoints.iter().map(|w| (f64::from(w.x_mm) / 1000.0, f64::from(w.y_mm) / 1000.0)));
    let mut headed: Vec<(f64, f64, f64)> = Vec::with_capacity(points.len());
    let mut yaw = f64::from(plan.start.yaw_mrad) / 1000.0;
    for (k, &(x, y)) in points.iter().enumerate() {
        if k > 0 {
            let (px, py) = points[k - 1];
            if (x - px).hypot(y - py) > 1e-6 {
                yaw = (y - py).atan2(x - px);
            }
        }
        headed.push((x, y, yaw));
    }
    RecordData { frames, plan: headed, start_unix_ns: req.created_unix_ms.saturating_mul(1_000_000) }
}
