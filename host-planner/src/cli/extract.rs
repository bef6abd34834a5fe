//! `dreamtonav extract`: a plan from a video made elsewhere (e.g. by Cosmos on a GPU server).
//!
//! In: the video, the robot file, the camera of the video's first frame, the detector and
//! extraction options. Out: the output folder of [`host_planner::pipeline::extract`] and the
//! outcome on stdout; exit codes as [`host_planner::pipeline::exit_code`].

use std::path::PathBuf;
use std::process::ExitCode;

use host_planner::camera_motion::CameraMotionConfig;
use host_planner::pipeline::{exit_code, extract, DetectionSource, ExtractRequest, PipelineError};
use host_planner::trajectory::TrajectoryConfig;
use hw_config::{CameraConfig, RobotConfig};

use super::args::{DetectorArgs, ExtractionArgs};
use super::output::{fail, now_ms, print_outcome, signal_cancel_token, Progress};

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
    /// Where the robot's path must end, plan frame: `X,Y` or `X,Y,RADIUS` in metres (radius
    /// 0.3 m unless given); the dream check rejects a video whose path ends farther away, or
    /// whose robot is still moving at the end.
    #[arg(long, value_name = "X,Y[,RADIUS]", value_parser = parse_goal)]
    pub expect_goal: Option<host_planner::verify::GoalRegion>,
    /// Detector.
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Extraction.
    #[command(flatten)]
    pub extraction: ExtractionArgs,
}

/// `X,Y[,RADIUS]` in metres.
fn parse_goal(s: &str) -> Result<host_planner::verify::GoalRegion, String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| format!("{p:?} is not a number"))).collect::<Result<_, _>>()?;
    let (x, y, r) = match v.as_slice() {
        [x, y] => (*x, *y, 0.3),
        [x, y, r] => (*x, *y, *r),
        _ => return Err(format!("expected X,Y or X,Y,RADIUS in metres, got {s:?}")),
    };
    if !(x.is_finite() && y.is_finite() && x.abs() <= 1000.0 && y.abs() <= 1000.0) {
        return Err(format!("X and Y must be finite and within ±1000 m, got {x}, {y}"));
    }
    if !(r.is_finite() && r > 0.0 && r <= 100.0) {
        return Err(format!("RADIUS must be > 0 and <= 100 m, got {r}"));
    }
    Ok(host_planner::verify::GoalRegion { x_m: x, y_m: y, radius_m: r })
}

/// The robot and camera files, or the message naming the file and field at fault.
pub fn load_robot_and_camera(robot: &std::path::Path, camera: &std::path::Path) -> Result<(RobotConfig, CameraConfig), String> {
    let r = RobotConfig::load(robot).map_err(|e| e.to_string())?;
    let c = CameraConfig::load(camera).map_err(|e| e.to_string())?;
    Ok((r, c))
}

/// Runs `dreamtonav extract`.
pub fn run(a: &ExtractArgs) -> ExitCode {
    let json_out = a.extraction.json;
    let (robot, camera) = match load_robot_and_camera(&a.robot, &a.camera) {
        Ok(rc) => rc,
        Err(m) => return fail(json_out, exit_code::BAD_INPUT, &m),
    };
    let detections = match &a.detector.boxes {
        Some(b) => DetectionSource::BoxesFile(b.clone()),
        None => match a.detector.config() {
            Ok(cfg) => DetectionSource::Model(cfg),
            Err(e) => {
                let e = PipelineError::Detect(e);
                return fail(json_out, e.exit_code(), &e.to_string());
            }
        },
    };
    let mut progress = Progress::new(json_out);
    let cancel = signal_cancel_token();
    let e = &a.extraction;
    let created_unix_ms = now_ms();
    let outcome = extract(ExtractRequest {
        video: &a.video,
        camera_file: &a.camera,
        camera: &camera,
        robot_file: &a.robot,
        robot: &robot,
        detections,
        trajectory: TrajectoryConfig { method: e.method.into(), max_gap_frames: e.max_gap_frames, ..TrajectoryConfig::default() },
        camera_motion: CameraMotionConfig::default(),
        out: &a.out,
        ground_truth: a.ground_truth.as_deref(),
        annotate_video: !e.no_video,
        record_mcap: !e.no_mcap,
        requested_speed_m_s: e.speed_m_s,
        goal_tolerance_m: e.goal_tolerance_m,
        plan_id: (created_unix_ms / 1000) as u32,
        created_unix_ms,
        dreamed: None,
        expect: host_planner::verify::Expectation { goal: a.expect_goal, require_rest: a.expect_goal.is_some(), ..Default::default() },
        judge: None,
        cancel: &cancel,
        progress: &mut |stage, done, total| progress.stage(stage, done, total),
    });
    match outcome {
        Ok(out) => {
            print_outcome(&out, &a.out, json_out);
            ExitCode::SUCCESS
        }
        Err(e) => fail(json_out, e.exit_code(), &e.to_string()),
    }
}
