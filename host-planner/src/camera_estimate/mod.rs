//! The camera file from the photo itself: intrinsics from EXIF or a given field of view, and the
//! mount (height, pitch, roll) from what the photo shows — the robot standing on the ground, a
//! printed square marker lying on it, or both.
//!
//! In: the photo ([`Frame`], RGB, and its file's bytes for EXIF), a [`FocalHint`], the robot's
//! body ([`BodyBox`], m) with its detection box (px) when the robot is to be used, a marker side
//! (m) when one lies on the floor, and optionally the known height (m). Out: a [`CameraEstimate`]:
//! the intrinsics (px), the mount (m, degrees; the conventions of `hw-config`'s camera file and
//! [`crate::geometry::plan_frame`]) each with its 1σ, the robot's and marker's ground poses in
//! the estimated plan frame, and the 1σ ground-position error the mount's uncertainty causes at
//! the robot's start and at 1, 2 and 4 m ahead of the camera. [`CameraEstimate::camera_toml`]
//! writes it as a camera file that `plan` and `extract` take.
//!
//! How: the robot's silhouette is cut out of its detection box against the floor colours around
//! it ([`silhouette`]); the marker is the largest dark square outside the robot ([`marker`]);
//! [`fit`] finds the mount and the poses that best explain both by Levenberg–Marquardt, from a
//! grid of starts (robot only) or from IPPE on the marker's corners.
//!
//! Honest refusals ([`CameraEstimateError`]): a robot too small in the image, a silhouette that
//! does not stand out of the floor, no marker where one was announced, a marker seen edge-on, a
//! fit whose residual says the model does not explain the image, and a fit too uncertain to use.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use host_planner::camera_estimate::{estimate_camera, EstimateRequest, FocalHint};
//! let frame = host_planner::video::read_image("scene.png")?;
//! let bytes = std::fs::read("scene.png")?;
//! let robot = hw_config::RobotConfig::load("robot.toml")?;
//! let body = host_planner::geometry::BodyBox::from(&robot.body);
//! let detection = host_planner::geometry::BoundingBox { u_min_px: 530.0, v_min_px: 390.0, u_max_px: 750.0, v_max_px: 600.0 };
//! let est = estimate_camera(&EstimateRequest {
//!     frame: &frame, file_bytes: &bytes, focal: FocalHint::HfovDeg(65.0),
//!     robot: Some((&body, detection)), marker_side_m: None, known_height_m: None,
//! })?;
//! println!("{:.2} m, pitch {:.1}° ± {:.1}°", est.height_m, est.pitch_deg, est.pitch_sigma_deg);
//! std::fs::write("camera.toml", est.camera_toml("dreamtonav camera --image scene.png ..."))?;
//! # Ok(())
//! # }
//! ```

pub mod fit;
pub mod intrinsics;
pub mod marker;
pub mod silhouette;

use nalgebra::{Matrix3, Point2};
use serde::Serialize;

use crate::geometry::{fit_ground_pose, solve_ippe_square, BodyBox, BoundingBox, Camera, GroundFitConfig, GroundPlane, GroundPose};
use crate::video::Frame;

pub use intrinsics::{estimate_intrinsics, FocalHint, FocalSource, IntrinsicsEstimate};

use fit::{ground_sigma_m, MarkerObservation, MountProblem};

/// Smallest side of the robot's silhouette, px.
pub const MIN_ROBOT_SIDE_PX: f64 = 24.0;
/// Largest RMS of the silhouette's support residuals, px.
pub const MAX_ROBOT_RMS_PX: f64 = 4.0;
/// Largest RMS of the marker's corner residuals, px.
pub const MAX_MARKER_RMS_PX: f64 = 2.0;
/// Smallest elevation of the line of sight above the marker's plane, degrees.
pub const MIN_MARKER_ELEVATION_DEG: f64 = 12.0;
/// Largest 1σ of the pitch that is still written, degrees.
pub const MAX_PITCH_SIGMA_DEG: f64 = 3.0;
/// Largest 1σ of the height that is still written, as a fraction of it.
pub const MAX_HEIGHT_SIGMA_REL: f64 = 0.10;
/// Largest offset of the silhouette's box from the detection box, as a fraction of its size.
pub const MAX_SILHOUETTE_OFFSET: f64 = 0.2;

/// Why no camera file could be estimated; each message says what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraEstimateError {
    /// Neither a flag nor EXIF gives the focal length.
    #[error("the photo has no EXIF focal length: give --hfov-deg F (the horizontal field of view) or --focal-mm F --sensor-width-mm W")]
    NoFocalLength,
    /// A focal flag out of its range.
    #[error("{what} must be {expected}, got {value}")]
    BadFocal {
        /// The flag.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A given height or marker size out of range.
    #[error("{what} must be {expected}, got {value}")]
    BadValue {
        /// The flag.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Nothing to fit.
    #[error("nothing to estimate the mount from: the robot was not found in the photo and no marker was given (--marker-size-m)")]
    NoEvidence,
    /// The robot is too small in the image.
    #[error("the robot is only {width_px:.0} x {height_px:.0} px in the photo (at least {min_px:.0} px a side is needed): take the photo closer, or put a marker on the floor (--marker-size-m)")]
    RobotTooSmall {
        /// Silhouette width, px.
        width_px: f64,
        /// Silhouette height, px.
        height_px: f64,
        /// The smallest side accepted, px.
        min_px: f64,
    },
    /// The robot's outline could not be separated from the floor.
    #[error("the robot's outline could not be told from the floor around it ({reason}): photograph it against a plainer floor, give --height-m, or add a marker (--marker-size-m)")]
    NoSilhouette {
        /// What went wrong.
        reason: String,
    },
    /// A marker was announced but none was found.
    #[error("no square marker found in the photo (--marker-size-m {side_m} m): it must be a dark square with a light margin, fully in view, at least 10 px a side")]
    MarkerNotFound {
        /// The given side, m.
        side_m: f64,
    },
    /// The marker is seen at a grazing angle.
    #[error("the marker is seen edge-on ({elevation_deg:.1}° above its plane, at least {min_deg}° needed): put it closer to the camera or use a larger one")]
    MarkerEdgeOn {
        /// The line of sight's elevation above the floor at the marker, degrees.
        elevation_deg: f64,
        /// The smallest accepted, degrees.
        min_deg: f64,
    },
    /// The fit does not explain the image.
    #[error("the fit does not explain the {what}: RMS residual {rms_px:.2} px (at most {max_px} px): {hint}")]
    ResidualTooLarge {
        /// Which evidence.
        what: &'static str,
        /// Its RMS, px.
        rms_px: f64,
        /// The limit, px.
        max_px: f64,
        /// What to do.
        hint: &'static str,
    },
    /// The fit is too uncertain to be worth writing.
    #[error("the photo does not pin the mount down: pitch ±{pitch_sigma_deg:.1}° (at most {max_pitch_deg}°), height ±{height_sigma_pct:.0} % (at most {max_height_pct:.0} %): give --height-m or add a marker (--marker-size-m)")]
    TooUncertain {
        /// 1σ of the pitch, degrees.
        pitch_sigma_deg: f64,
        /// 1σ of the height, %.
        height_sigma_pct: f64,
        /// The limit, degrees.
        max_pitch_deg: f64,
        /// The limit, %.
        max_height_pct: f64,
    },
    /// The fit found a mount outside what a camera file allows.
    #[error("the fit ended at an impossible mount (height {height_m:.2} m, pitch {pitch_deg:.1}°, roll {roll_deg:.1}°): check --hfov-deg and the robot file, or add a marker")]
    OutOfRange {
        /// m.
        height_m: f64,
        /// degrees.
        pitch_deg: f64,
        /// degrees.
        roll_deg: f64,
    },
    /// No start converged.
    #[error("the mount fit did not converge from {starts} starts: check --hfov-deg and the robot file, or add a marker")]
    NoConvergence {
        /// Starts tried.
        starts: usize,
    },
}

/// What [`estimate_camera`] is given.
pub struct EstimateRequest<'a> {
    /// The photo.
    pub frame: &'a Frame,
    /// The photo file's bytes (EXIF); may be empty.
    pub file_bytes: &'a [u8],
    /// What the user said about the lens.
    pub focal: FocalHint,
    /// The robot's shape and its detection box in the photo (px).
    pub robot: Option<(&'a BodyBox, BoundingBox)>,
    /// The side of the square marker on the floor, m.
    pub marker_side_m: Option<f64>,
    /// The camera's height if known, m.
    pub known_height_m: Option<f64>,
}

/// The robot as used by the estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotEvidence {
    /// The detection box, px `[u_min, v_min, u_max, v_max]`.
    pub detection_px: [f64; 4],
    /// The silhouette's box, px.
    pub silhouette_px: [f64; 4],
    /// The fitted ground pose in the estimated plan frame `[x_m, y_m, yaw_rad]`.
    pub pose: [f64; 3],
    /// RMS of the support residuals, px.
    pub rms_px: f64,
}

/// The marker as used by the estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerEvidence {
    /// Detected corners, px.
    pub corners_px: [[f64; 2]; 4],
    /// Its side, m.
    pub side_m: f64,
    /// Its centre on the ground, estimated plan frame, m.
    pub centre_m: [f64; 2],
    /// RMS of the corner residuals, px.
    pub rms_px: f64,
    /// The line of sight's elevation above the floor at the marker, degrees.
    pub elevation_deg: f64,
}

/// The ground-position error the mount's uncertainty causes at one place.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundError {
    /// Which place: `robot start` or `N m ahead`.
    pub at: String,
    /// The place, estimated plan frame, m.
    pub x_m: f64,
    /// The place, estimated plan frame, m.
    pub y_m: f64,
    /// 1σ of the 2-D position, m (`None`: not in view).
    pub sigma_m: Option<f64>,
}

/// The estimated camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraEstimate {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Focal length, px.
    pub f_px: f64,
    /// Principal point, px.
    pub cx: f64,
    /// Principal point, px.
    pub cy: f64,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Where the focal length came from.
    pub focal_source: String,
    /// Height of the optical centre, m.
    pub height_m: f64,
    /// Its 1σ, m.
    pub height_sigma_m: f64,
    /// Whether the height was given rather than estimated.
    pub height_given: bool,
    /// Pitch below horizontal, degrees.
    pub pitch_deg: f64,
    /// Its 1σ, degrees.
    pub pitch_sigma_deg: f64,
    /// Roll, degrees.
    pub roll_deg: f64,
    /// Its 1σ, degrees.
    pub roll_sigma_deg: f64,
    /// The robot, if used.
    pub robot: Option<RobotEvidence>,
    /// The marker, if used.
    pub marker: Option<MarkerEvidence>,
    /// The ground-position errors.
    pub ground_errors: Vec<GroundError>,
    /// What was assumed.
    pub assumptions: Vec<String>,
}

impl CameraEstimate {
    /// What the mount was estimated from, in words.
    pub fn method(&self) -> &'static str {
        match (&self.robot, &self.marker) {
            (Some(_), Some(_)) => "the robot's silhouette and the floor marker (joint fit)",
            (Some(_), None) => "the robot's silhouette",
            (None, Some(_)) => "the floor marker",
            (None, None) => "nothing",
        }
    }

    /// The camera file (TOML) with a comment saying how it was made (`command`: the command line).
    pub fn camera_toml(&self, command: &str) -> String {
        let mut s = String::new();
        s.push_str("# Estimated from the photo by `dreamtonav camera`:\n");
        s.push_str(&format!("#   {command}\n"));
        s.push_str(&format!("# Focal length: {} (horizontal FOV {:.1}°).\n", self.focal_source, self.hfov_deg));
        s.push_str(&format!("# Mount from {}; 1σ: height ±{:.3} m{}, pitch ±{:.2}°, roll ±{:.2}°.\n", self.method(), self.height_sigma_m, if self.height_given { " (given)" } else { "" }, self.pitch_sigma_deg, self.roll_sigma_deg));
        for e in &self.ground_errors {
            match e.sigma_m {
                Some(sg) => s.push_str(&format!("# Ground-position 1σ at {} ({:.2}, {:.2}) m: {:.3} m.\n", e.at, e.x_m, e.y_m, sg)),
                None => s.push_str(&format!("# {} is not in view.\n", e.at)),
            }
        }
        for a in &self.assumptions {
            s.push_str(&format!("# Assumed: {a}.\n"));
        }
        s.push_str(&format!(
            "description = \"Estimated camera, {}x{}, {:.2} m high, {:.1} deg down ({})\"\n\n",
            self.width_px,
            self.height_px,
            self.height_m,
            self.pitch_deg,
            self.method()
        ));
        s.push_str(&format!("[image]\nwidth = {}\nheight = {}\n\n", self.width_px, self.height_px));
        s.push_str(&format!(
            "[intrinsics]\nfx = {:.3}\nfy = {:.3}\ncx = {:.3}\ncy = {:.3}\ndistortion = [0.0, 0.0, 0.0, 0.0, 0.0]\n\n",
            self.f_px, self.f_px, self.cx, self.cy
        ));
        s.push_str(&format!("[mount]\nheight_m = {:.4}\npitch_deg = {:.3}\nroll_deg = {:.3}\n", self.height_m, self.pitch_deg, self.roll_deg));
        s
    }
}

/// The mount `[height, pitch, roll]` (m, rad) of a camera that sees a marker of side `side_m`
/// with the pose `camera_from_model` (model z = the marker's normal), and the elevation of the
/// line of sight above the marker's plane (rad).
fn mount_from_marker_pose(pose: &nalgebra::Isometry3<f64>) -> ([f64; 3], f64) {
    let n = pose.rotation * nalgebra::Vector3::z();
    let t = pose.translation.vector;
    // "Up" in the camera frame points from the plane towards the camera (at the origin).
    let up = if n.dot(&(-t)) >= 0.0 { n } else { -n };
    let height = up.dot(&(-t));
    // up_cam = (−cos p sin r, −cos p cos r, −sin p) (see geometry::plan_frame).
    let pitch = (-up.z).clamp(-1.0, 1.0).asin();
    let roll = (-up.x).atan2(-up.y);
    let elevation = (height / t.norm()).clamp(-1.0, 1.0).asin();
    ([height, pitch, roll], elevation)
}

fn check_range(what: &'static str, v: Option<f64>, lo: f64, hi: f64, expected: &'static str) -> Result<(), CameraEstimateError> {
    match v {
        Some(x) if !(x > lo && x <= hi) => Err(CameraEstimateError::BadValue { what, value: x, expected }),
        _ => Ok(()),
    }
}

/// Estimates the camera of a photo (see the module doc).
pub fn estimate_camera(req: &EstimateRequest<'_>) -> Result<CameraEstimate, CameraEstimateError> {
    check_range("--height-m", req.known_height_m, 0.0, 100.0, "a height above 0 and at most 100 m")?;
    check_range("--marker-size-m", req.marker_side_m, 0.0, 10.0, "a marker side above 0 and at most 10 m")?;
    let frame = req.frame;
    let k = estimate_intrinsics(req.file_bytes, frame.width, frame.height, req.focal)?;
    let camera = k.camera();
    let mut assumptions = k.assumptions.clone();

    // The robot's silhouette.
    let robot = match req.robot {
        Some((body, det)) => {
            let sil = silhouette::silhouette(frame.width, frame.height, &frame.data, &det)
                .ok_or_else(|| CameraEstimateError::NoSilhouette { reason: "nothing in the robot's box differs from the floor around it".into() })?;
            let (sw, sh) = (sil.bbox.u_max_px - sil.bbox.u_min_px, sil.bbox.v_max_px - sil.bbox.v_min_px);
            if sw.min(sh) < MIN_ROBOT_SIDE_PX {
                return Err(CameraEstimateError::RobotTooSmall { width_px: sw, height_px: sh, min_px: MIN_ROBOT_SIDE_PX });
            }
            let size = (det.u_max_px - det.u_min_px).max(det.v_max_px - det.v_min_px);
            let offset = [sil.bbox.u_min_px - det.u_min_px, sil.bbox.v_min_px - det.v_min_px, sil.bbox.u_max_px - det.u_max_px, sil.bbox.v_max_px - det.v_max_px]
                .iter()
                .fold(0.0f64, |a, v| a.max(v.abs()));
            if offset > MAX_SILHOUETTE_OFFSET * size {
                return Err(CameraEstimateError::NoSilhouette {
                    reason: format!("its box is {offset:.0} px off the detection's ({:.0} px allowed)", MAX_SILHOUETTE_OFFSET * size),
                });
            }
            Some((body, det, sil))
        }
        None => None,
    };

    // The marker.
    let marker = match req.marker_side_m {
        Some(side_m) => {
            let exclude = robot.as_ref().map(|(_, d, _)| (d.u_min_px, d.v_min_px, d.u_max_px, d.v_max_px));
            let found = marker::find_squares(frame.width, frame.height, &frame.data, exclude, &marker::MarkerConfig::default());
            let c = found.first().ok_or(CameraEstimateError::MarkerNotFound { side_m })?;
            let ippe = solve_ippe_square(&camera, side_m, &c.corners).map_err(|_| CameraEstimateError::MarkerNotFound { side_m })?;
            let (mount0, elevation) = mount_from_marker_pose(&ippe[0].camera_from_model);
            if elevation.to_degrees() < MIN_MARKER_ELEVATION_DEG {
                return Err(CameraEstimateError::MarkerEdgeOn { elevation_deg: elevation.to_degrees(), min_deg: MIN_MARKER_ELEVATION_DEG });
            }
            Some((c.corners, side_m, mount0))
        }
        None => None,
    };
    if robot.is_none() && marker.is_none() {
        return Err(CameraEstimateError::NoEvidence);
    }

    // Starting mounts.
    let mut mount_starts: Vec<[f64; 3]> = Vec::new();
    if let Some((_, _, m0)) = &marker {
        let mut m = *m0;
        if let Some(h) = req.known_height_m {
            m[0] = h;
        }
        mount_starts.push(m);
    } else {
        let heights: Vec<f64> = match req.known_height_m {
            Some(h) => vec![h],
            None => vec![0.5, 0.8, 1.2, 1.7, 2.4, 3.4, 4.8, 6.8],
        };
        for p in (1..=16).map(|i| f64::from(i) * 5.0) {
            for &h in &heights {
                mount_starts.push([h, p.to_radians(), 0.0]);
            }
        }
    }
    let mut problem = MountProblem {
        camera: &camera,
        robot: robot.as_ref().map(|(b, _, s)| (*b, s.support_px)),
        marker: None,
        known_height_m: req.known_height_m,
        silhouette_sigma_px: fit::SILHOUETTE_SIGMA_PX,
        corner_sigma_px: fit::CORNER_SIGMA_PX,
    };
    let mut starts: Vec<(f64, Vec<f64>)> = Vec::new();
    for m in &mount_starts {
        let Ok(plane) = GroundPlane::from_mount(m[0], m[1], m[2]) else { continue };
        let mut x = m.to_vec();
        if let Some((body, _, sil)) = &robot {
            let Ok(g) = fit_ground_pose(&camera, &plane, body, &sil.bbox, &GroundFitConfig::default()) else { continue };
            x.extend([g.pose.x_m, g.pose.y_m, g.pose.yaw_rad]);
        }
        if let Some((corners, side_m, _)) = &marker {
            let ground: Option<Vec<Point2<f64>>> =
                corners.iter().map(|c| plane.ground_from_pixel(&camera, c).ok().map(|p| Point2::new(p.x, p.y))).collect();
            let Some(ground) = ground else { continue };
            let centre = ground.iter().fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords) / 4.0;
            let area: f64 = (0..4).map(|i| ground[i].x * ground[(i + 1) % 4].y - ground[(i + 1) % 4].x * ground[i].y).sum();
            let winding = if area >= 0.0 { 1.0 } else { -1.0 };
            problem.marker = Some(MarkerObservation { corners: *corners, side_m: *side_m, winding });
            let d = ground[0].coords - centre;
            x.extend([centre.x, centre.y, d.y.atan2(d.x)]);
        }
        // The box fit's heading can be a local minimum of the silhouette's: try it every 45°.
        let turns = if robot.is_some() { 8 } else { 1 };
        for k in 0..turns {
            let mut xk = x.clone();
            if robot.is_some() {
                xk[5] += f64::from(k) * std::f64::consts::FRAC_PI_4;
            }
            let cost = problem.residuals_at(&xk).map_or(f64::INFINITY, |r| r.iter().map(|v| v * v).sum());
            if cost.is_finite() {
                starts.push((cost, xk));
            }
        }
    }
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The best few distinct starts.
    let mut chosen: Vec<Vec<f64>> = Vec::new();
    for (_, x) in &starts {
        if chosen.len() >= 8 {
            break;
        }
        let turned = |c: &[f64]| robot.is_some() && crate::geometry::ground_pose::wrap_angle(c[5] - x[5]).abs() > 0.3;
        if chosen.iter().all(|c| (c[1] - x[1]).abs() > 0.05 || (c[0] / x[0]).ln().abs() > 0.15 || turned(c)) {
            chosen.push(x.clone());
        }
    }
    let n_starts = chosen.len().max(1);
    let result = fit::reweighted_fit(&mut problem, &chosen).ok_or(CameraEstimateError::NoConvergence { starts: n_starts })?;
    let x = &result.params;
    let (height_m, pitch, roll) = (x[0], x[1], x[2]);
    if !(height_m > 0.0 && height_m <= 100.0 && (0.0..=std::f64::consts::FRAC_PI_2).contains(&pitch) && roll.abs() <= std::f64::consts::FRAC_PI_4) {
        return Err(CameraEstimateError::OutOfRange { height_m, pitch_deg: pitch.to_degrees(), roll_deg: roll.to_degrees() });
    }
    let (robot_rms, marker_rms) = problem.group_rms_px(x);
    let (robot_rms, marker_rms) = (robot_rms.unwrap_or(0.0), marker_rms.unwrap_or(0.0));
    if robot.is_some() && robot_rms > MAX_ROBOT_RMS_PX {
        return Err(CameraEstimateError::ResidualTooLarge {
            what: "robot's silhouette",
            rms_px: robot_rms,
            max_px: MAX_ROBOT_RMS_PX,
            hint: if marker.is_some() {
                "the robot and the marker disagree (the robot's box or outline is off, or the marker's size is wrong); check --robot and --marker-size-m, or use the marker alone (--no-robot)"
            } else {
                "the robot file may not describe this robot, the field of view may be wrong, or something overlaps the robot; check --robot and --hfov-deg, or add a marker"
            },
        });
    }
    if marker.is_some() && marker_rms > MAX_MARKER_RMS_PX {
        return Err(CameraEstimateError::ResidualTooLarge {
            what: "marker's corners",
            rms_px: marker_rms,
            max_px: MAX_MARKER_RMS_PX,
            hint: "check --marker-size-m and --hfov-deg; with the robot in view, the two disagree: one of the sizes is wrong",
        });
    }
    let cov = &result.covariance;
    let sd = |i: usize| cov[(i, i)].max(0.0).sqrt();
    let (h_sd, p_sd, r_sd) = (sd(0), sd(1).to_degrees(), sd(2).to_degrees());
    if req.known_height_m.is_none() && (p_sd > MAX_PITCH_SIGMA_DEG || h_sd > MAX_HEIGHT_SIGMA_REL * height_m) {
        return Err(CameraEstimateError::TooUncertain {
            pitch_sigma_deg: p_sd,
            height_sigma_pct: 100.0 * h_sd / height_m,
            max_pitch_deg: MAX_PITCH_SIGMA_DEG,
            max_height_pct: 100.0 * MAX_HEIGHT_SIGMA_REL,
        });
    }
    if robot.is_some() && marker.is_none() {
        assumptions.push(format!("the camera's roll is near 0 (a prior of 0 ± {:.0}°; only the robot was seen)", fit::ROLL_PRIOR_SIGMA_RAD.to_degrees()));
    }
    if robot.is_some() {
        assumptions.push("the robot stands on the same flat floor, upright, and matches its robot file's body".into());
    }

    // Ground errors.
    let mount_cov = Matrix3::from_fn(|i, j| cov[(i, j)]);
    let plane = GroundPlane::from_mount(height_m, pitch, roll).map_err(|_| CameraEstimateError::NoConvergence { starts: n_starts })?;
    let in_view = |p: &Point2<f64>| p.x >= 0.0 && p.y >= 0.0 && p.x <= f64::from(frame.width) - 1.0 && p.y <= f64::from(frame.height) - 1.0;
    let sigma_at = |gx: f64, gy: f64| {
        let px = plane.pixel_from_ground(&camera, gx, gy).ok().filter(in_view)?;
        ground_sigma_m(&camera, [height_m, pitch, roll], &mount_cov, &px)
    };
    let mut ground_errors = Vec::new();
    let robot_ev = robot.as_ref().map(|(_, det, sil)| {
        let pose = GroundPose { x_m: x[3], y_m: x[4], yaw_rad: crate::geometry::ground_pose::wrap_angle(x[5]) };
        ground_errors.push(GroundError { at: "robot start".into(), x_m: pose.x_m, y_m: pose.y_m, sigma_m: sigma_at(pose.x_m, pose.y_m) });
        let b = |bb: &BoundingBox| [bb.u_min_px, bb.v_min_px, bb.u_max_px, bb.v_max_px];
        RobotEvidence { detection_px: b(det), silhouette_px: b(&sil.bbox), pose: [pose.x_m, pose.y_m, pose.yaw_rad], rms_px: robot_rms }
    });
    for d in [1.0, 2.0, 4.0] {
        ground_errors.push(GroundError { at: format!("{d} m ahead"), x_m: d, y_m: 0.0, sigma_m: sigma_at(d, 0.0) });
    }
    let marker_ev = marker.as_ref().map(|(corners, side_m, _)| {
        let o = problem.marker_index();
        let dist = x[o].hypot(x[o + 1]);
        MarkerEvidence {
            corners_px: corners.map(|c| [c.x, c.y]),
            side_m: *side_m,
            centre_m: [x[o], x[o + 1]],
            rms_px: marker_rms,
            elevation_deg: height_m.atan2(dist).to_degrees(),
        }
    });
    if req.known_height_m.is_some() {
        assumptions.push("the camera's height is the one given (--height-m); only pitch and roll were fitted".into());
    }
    let focal_source = match k.source {
        FocalSource::Exif35mm { focal_35mm } => format!("EXIF, {focal_35mm} mm (35 mm equivalent)"),
        FocalSource::ExifFocalPlane { focal_mm, pixels_per_mm } => format!("EXIF, {focal_mm} mm at {pixels_per_mm:.1} px/mm"),
        FocalSource::HfovDeg(d) => format!("given, horizontal FOV {d}°"),
        FocalSource::FocalMm { focal_mm, sensor_width_mm } => format!("given, {focal_mm} mm on a {sensor_width_mm} mm wide sensor"),
    };
    Ok(CameraEstimate {
        width_px: frame.width,
        height_px: frame.height,
        f_px: k.f_px,
        cx: k.cx,
        cy: k.cy,
        hfov_deg: k.hfov_deg(),
        focal_source,
        height_m,
        height_sigma_m: h_sd,
        height_given: req.known_height_m.is_some(),
        pitch_deg: pitch.to_degrees(),
        pitch_sigma_deg: p_sd,
        roll_deg: roll.to_degrees(),
        roll_sigma_deg: r_sd,
        robot: robot_ev,
        marker: marker_ev,
        ground_errors,
        assumptions,
    })
}

/// The camera a [`CameraEstimate`] describes (pinhole).
pub fn camera_of(est: &CameraEstimate) -> Camera {
    Camera::pinhole(est.width_px, est.height_px, est.f_px, est.f_px, est.cx, est.cy)
}

#[cfg(test)]
mod tests;
