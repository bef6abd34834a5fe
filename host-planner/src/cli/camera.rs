//! `dreamtonav camera`: the camera file from the photo itself
//! ([`host_planner::camera_estimate::estimate_camera`]), and the same estimate for
//! `plan --camera auto`.
//!
//! In: the scene photo, the robot file, what is known of the lens (EXIF, `--hfov-deg`, or
//! `--focal-mm` with `--sensor-width-mm`), optionally the height and a floor marker's side, and
//! the detector (or `--box`). Out: a camera file (TOML) with a comment saying how it was made,
//! and the estimate on stdout (text, or one JSON object with `--json`). Exit codes: 3 when the
//! photo cannot give a camera (the message names the cause and what to do), 5 when the detector
//! cannot run, 7 when the file cannot be written.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use host_planner::camera_estimate::marker::{box_holds_marker, find_squares, MarkerConfig};
use host_planner::camera_estimate::{estimate_camera, CameraEstimate, EstimateRequest, FocalHint};
use host_planner::detect::track::classes_for_kind;
use host_planner::detect::{Detector, DetectorConfig, ExecutionProvider};
use host_planner::geometry::{BodyBox, BoundingBox};
use host_planner::pipeline::{exit_code, resolve_model};
use hw_config::RobotConfig;

use super::args::ModelArgs;
use super::output::fail;

/// What is known of the camera besides the photo (`camera`, and `plan --camera auto`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct EstimateArgs {
    /// Horizontal field of view of the photo, degrees (default: from the photo's EXIF).
    #[arg(long, value_name = "DEG", conflicts_with = "focal_mm")]
    pub hfov_deg: Option<f64>,
    /// Focal length, mm (with --sensor-width-mm; default: from the photo's EXIF).
    #[arg(long, value_name = "MM", requires = "sensor_width_mm")]
    pub focal_mm: Option<f64>,
    /// Sensor width, mm (with --focal-mm).
    #[arg(long, value_name = "MM", requires = "focal_mm")]
    pub sensor_width_mm: Option<f64>,
    /// The camera's height above the floor, m, when known: then only pitch and roll are fitted.
    #[arg(long, value_name = "M")]
    pub height_m: Option<f64>,
    /// Side of a square marker (e.g. a printed ArUco/AprilTag's black square) lying on the
    /// floor, m: its corners then constrain the mount too.
    #[arg(long, value_name = "M")]
    pub marker_size_m: Option<f64>,
    /// The robot's box in the photo, `X0,Y0,X1,Y1` px, instead of running the detector.
    #[arg(long = "box", value_name = "X0,Y0,X1,Y1", value_parser = parse_box)]
    pub robot_box: Option<BoundingBox>,
    /// Estimate from the marker alone (the robot is not looked for; needs --marker-size-m).
    #[arg(long, requires = "marker_size_m", conflicts_with = "robot_box")]
    pub no_robot: bool,
}

impl EstimateArgs {
    fn focal(&self) -> FocalHint {
        match (self.hfov_deg, self.focal_mm, self.sensor_width_mm) {
            (Some(d), _, _) => FocalHint::HfovDeg(d),
            (None, Some(focal_mm), Some(sensor_width_mm)) => FocalHint::FocalMm { focal_mm, sensor_width_mm },
            _ => FocalHint::None,
        }
    }
}

/// `X0,Y0,X1,Y1` in pixels.
fn parse_box(s: &str) -> Result<BoundingBox, String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| format!("{p:?} is not a number"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x0, y0, x1, y1] if v.iter().all(|c| c.is_finite()) && x1 > x0 && y1 > y0 => Ok(BoundingBox { u_min_px: *x0, v_min_px: *y0, u_max_px: *x1, v_max_px: *y1 }),
        _ => Err(format!("expected X0,Y0,X1,Y1 in pixels with X1 > X0 and Y1 > Y0, got {s:?}")),
    }
}

/// `dreamtonav camera`: the camera file from the photo itself.
#[derive(Debug, Clone, clap::Args)]
pub struct CameraArgs {
    /// The scene photo (PNG/JPEG) with the robot, and optionally a square marker, on the floor.
    #[arg(long, value_name = "SCENE")]
    pub image: PathBuf,
    /// The robot file (TOML): its body box or outline is what the photo is fitted to.
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: PathBuf,
    /// What is known of the camera.
    #[command(flatten)]
    pub known: EstimateArgs,
    /// The camera file to write.
    #[arg(long, value_name = "CAMERA.toml")]
    pub out: PathBuf,
    /// Print one JSON object with the estimate on stdout.
    #[arg(long)]
    pub json: bool,
    /// The detector's model and runtime.
    #[command(flatten)]
    pub model: ModelArgs,
}

/// The robot's best detection of its class in the photo that is not a floor marker (a detector
/// trained on robots can take a printed marker for one).
fn detect_robot(frame: &host_planner::video::Frame, robot: &RobotConfig, model: &ModelArgs) -> Result<Option<BoundingBox>, (u8, String)> {
    let mut cfg = DetectorConfig::new(resolve_model(&model.model));
    cfg.onnxruntime = model.onnxruntime.clone();
    cfg.openvino = model.openvino.clone();
    cfg.execution_provider = ExecutionProvider::parse(&model.provider).map_err(|e| (exit_code::USAGE, e.to_string()))?;
    let mut detector = Detector::new(&cfg).map_err(|e| (exit_code::MISSING_DEPENDENCY, format!("{e} (or give the robot's box with --box X0,Y0,X1,Y1)")))?;
    let found = detector.detect(frame).map_err(|e| (exit_code::INTERNAL, e.to_string()))?;
    let classes = classes_for_kind(robot.kind);
    let squares = find_squares(frame.width, frame.height, &frame.data, None, &MarkerConfig::default());
    Ok(found
        .iter()
        .filter(|d| classes.contains(&d.class_name.as_str()))
        .filter(|d| !box_holds_marker((f64::from(d.bbox.x0), f64::from(d.bbox.y0), f64::from(d.bbox.x1), f64::from(d.bbox.y1)), &squares))
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .map(|d| BoundingBox { u_min_px: f64::from(d.bbox.x0), v_min_px: f64::from(d.bbox.y0), u_max_px: f64::from(d.bbox.x1), v_max_px: f64::from(d.bbox.y1) }))
}

/// Estimates the camera of `image` and writes it to `out`; the estimate, or the exit code and
/// message. `command` goes into the file's comment.
pub fn estimate_to_file(image: &Path, robot_file: &Path, known: &EstimateArgs, model: &ModelArgs, out: &Path, command: &str) -> Result<CameraEstimate, (u8, String)> {
    let robot = RobotConfig::load(robot_file).map_err(|e| (exit_code::BAD_INPUT, e.to_string()))?;
    let frame = host_planner::video::read_image(image).map_err(|e| (exit_code::BAD_INPUT, e.to_string()))?;
    let bytes = std::fs::read(image).map_err(|e| (exit_code::BAD_INPUT, format!("{}: {e}", image.display())))?;
    let robot_box = match known.robot_box {
        _ if known.no_robot => None,
        Some(b) => Some(b),
        None => detect_robot(&frame, &robot, model)?,
    };
    if robot_box.is_none() && !known.no_robot && known.marker_size_m.is_some() {
        super::output::note(&format!("camera: the detector found no {} in {}: the marker alone is used", classes_for_kind(robot.kind).join("/"), image.display()));
    }
    if robot_box.is_none() && known.marker_size_m.is_none() {
        return Err((
            exit_code::BAD_INPUT,
            format!("{}: the detector found no {} in the photo, and no marker was given: give the robot's box with --box X0,Y0,X1,Y1, or put a marker on the floor (--marker-size-m)", image.display(), classes_for_kind(robot.kind).join("/")),
        ));
    }
    let body = BodyBox::from(&robot.body);
    let est = estimate_camera(&EstimateRequest {
        frame: &frame,
        file_bytes: &bytes,
        focal: known.focal(),
        robot: robot_box.map(|b| (&body, b)),
        marker_side_m: known.marker_size_m,
        known_height_m: known.height_m,
    })
    .map_err(|e| (exit_code::BAD_INPUT, format!("{}: {e}", image.display())))?;
    let text = est.camera_toml(command);
    // The file must be one that `plan` and `extract` take.
    hw_config::CameraConfig::from_toml_str(&text, out).map_err(|e| (exit_code::INTERNAL, format!("the estimated camera file does not validate: {e}")))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| (exit_code::OUTPUT_FAILED, format!("{}: {e}", dir.display())))?;
    }
    std::fs::write(out, text).map_err(|e| (exit_code::OUTPUT_FAILED, format!("{}: {e}", out.display())))?;
    Ok(est)
}

/// The estimate in a few lines.
pub fn summary(est: &CameraEstimate, out: &Path) -> String {
    let mut s = format!(
        "camera: {} written ({}x{} px, f = {:.1} px, horizontal FOV {:.1}°: {})\n  mount from {}:\n    height {:.3} ± {:.3} m{}\n    pitch  {:.2} ± {:.2}°\n    roll   {:.2} ± {:.2}°\n  ground-position error (1σ) it causes:\n",
        out.display(),
        est.width_px,
        est.height_px,
        est.f_px,
        est.hfov_deg,
        est.focal_source,
        est.method(),
        est.height_m,
        est.height_sigma_m,
        if est.height_given { " (given)" } else { "" },
        est.pitch_deg,
        est.pitch_sigma_deg,
        est.roll_deg,
        est.roll_sigma_deg
    );
    for e in &est.ground_errors {
        match e.sigma_m {
            Some(v) => s.push_str(&format!("    {:<12} ({:5.2}, {:5.2}) m: {:.3} m\n", e.at, e.x_m, e.y_m, v)),
            None => s.push_str(&format!("    {:<12} not in view\n", e.at)),
        }
    }
    for a in &est.assumptions {
        s.push_str(&format!("  assumed: {a}\n"));
    }
    s
}

/// The command line, for the file's comment.
pub fn command_line() -> String {
    std::env::args().map(|a| if a.contains(' ') { format!("'{a}'") } else { a }).collect::<Vec<_>>().join(" ")
}

/// Runs `dreamtonav camera`.
pub fn run(a: &CameraArgs) -> ExitCode {
    match estimate_to_file(&a.image, &a.robot, &a.known, &a.model, &a.out, &command_line()) {
        Ok(est) => {
            if a.json {
                println!("{}", serde_json::json!({ "ok": true, "camera_file": a.out.display().to_string(), "estimate": est }));
            } else {
                print!("{}", summary(&est, &a.out));
            }
            ExitCode::SUCCESS
        }
        Err((code, message)) => fail(a.json, code, &message),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_flag_is_checked() {
        assert_eq!(parse_box("1,2,30,40"), Ok(BoundingBox { u_min_px: 1.0, v_min_px: 2.0, u_max_px: 30.0, v_max_px: 40.0 }));
        for bad in ["1,2,3", "5,5,1,9", "a,b,c,d", "nan,0,1,1"] {
            assert!(parse_box(bad).is_err(), "{bad}");
        }
    }
}
