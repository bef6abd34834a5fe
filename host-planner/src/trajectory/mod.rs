//! The robot's trajectory in the plan frame, from its per-frame detection box and the camera of
//! each frame.
//!
//! In: per frame an [`Observation`] (time in s, the robot's detection box in that frame's pixels
//! and whether the detector saw it or the tracker bridged it), the frame's camera pose from
//! [`crate::camera_motion`] (`camera_from_plan`), the camera's intrinsics and the robot's body
//! box. Out: a [`Trajectory`] — one [`TrajectoryPoint`] per frame: position (m) and heading
//! (rad, from plan +x towards +y) in the **plan frame**, velocity, position σ, and a flag saying
//! whether the frame was measured, interpolated across a short gap, or its measurement rejected.
//!
//! Per frame the robot's ground position comes from [`PoseMethod::GroundFit`] (the ground-
//! constrained fit of [`crate::geometry::ground_pose`], default) or [`PoseMethod::IppeBbox`] (the
//! paper's IPPE on the box corners), solved directly against that frame's camera, so camera
//! motion is accounted for exactly. The positions then go through the constant-velocity Kalman
//! filter (forward; χ² gating rejects outliers) and the RTS smoother (backward). Heading is the
//! direction of a chord of the smoothed track where the robot moves (carried over where it
//! stands); a second pass refits the boxes with
//! that heading as a prior (it resolves the box's yaw ambiguity). Missing detections: runs of
//! up to [`TrajectoryConfig::max_gap_frames`] frames are filled by the smoother and flagged;
//! longer runs are a [`TrajectoryError::LongGap`] naming the frames.
//!
//! The start heading ([`start_heading`]) combines the direction of the first
//! [`TrajectoryConfig::start_chord_m`] of motion with the first pass's fitted yaw over the
//! frames where the robot still stands; it is the heading of those frames, their heading prior in
//! the second pass, and [`Trajectory::start_heading`] (the plan's start yaw).

// `!(x > limit)` is deliberate: it rejects NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod start_heading;

pub use start_heading::StartHeading;

use nalgebra::{Matrix2, Matrix4, Point3, Vector2, Vector4};

use crate::camera_motion::CameraPoseEstimate;
use crate::filter::{ConstantVelocityConfig, Ekf2, FilterError, Measurement, MeasurementStatus};
use crate::geometry::camera::Camera;
use crate::geometry::ground_pose::{fit_ground_pose, ippe_bbox_position, wrap_angle, BodyBox, BoundingBox, EdgeProblem, GroundFitConfig, YawPrior};

/// How the robot's position is measured from its box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMethod {
    /// The ground-constrained fit of the body box (default).
    #[default]
    GroundFit,
    /// The paper's IPPE on the detection's corners.
    IppeBbox,
}

impl PoseMethod {
    /// The name used on the command line and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GroundFit => "ground-fit",
            Self::IppeBbox => "ippe-bbox",
        }
    }
}

/// Where a frame's box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxSource {
    /// Detected in this frame.
    Detected,
    /// Interpolated by the tracker across a short gap.
    Bridged,
    /// No box.
    Missing,
}

/// The robot in one frame, as the detector and tracker saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Frame index.
    pub frame: usize,
    /// Time, s.
    pub t_s: f64,
    /// The box, pixels of this frame.
    pub bbox: Option<BoundingBox>,
    /// Where it came from.
    pub source: BoxSource,
}

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryConfig {
    /// Position measurement.
    pub method: PoseMethod,
    /// The ground fit's settings (its yaw prior is set per frame in the second pass).
    pub fit: GroundFitConfig,
    /// Longest run of frames without a usable measurement that is interpolated.
    pub max_gap_frames: usize,
    /// The filter.
    pub filter: ConstantVelocityConfig,
    /// Floor of a measurement's position σ, m.
    pub min_sigma_m: f64,
    /// σ of an IPPE measurement, m.
    pub ippe_sigma_m: f64,
    /// Factor on the σ of a box the tracker bridged.
    pub bridged_sigma_factor: f64,
    /// A ground fit whose edge RMS exceeds this fraction of the box's diagonal is rejected (the
    /// body box is an approximation of the robot's shape, so the residual grows with its size).
    pub max_fit_rms_fraction: f64,
    /// Below this speed the heading is carried from neighbouring frames, m/s.
    pub heading_min_speed_m_s: f64,
    /// Shortest chord of the smoothed track that gives a frame its heading, m.
    pub heading_chord_m: f64,
    /// Farthest a heading chord reaches from its frame, frames on either side.
    pub heading_window_frames: usize,
    /// σ of the heading prior of the second pass, rad (`None`: one pass only).
    pub heading_prior_sigma_rad: Option<f64>,
    /// Per-edge σ factors `[left, top, right, bottom]` of a refinement after the ground fit
    /// (`None`, the default: the ground fit's equal weights). Before robot files had a ground
    /// footprint (see [`BodyBox`]), `[1, 1, 1, 4]` was tried against the quadruped's feet
    /// standing inside its box (ATE 0.080 → 0.056 m on the rendered A1, final error worse; on
    /// the UGV any fixed weighting was worse than equal weights); the footprint model fixes the
    /// cause (0.016 m), so this stays off by default.
    pub edge_sigma_factors: Option<[f64; 4]>,
    /// How far the first motion is followed for the start heading, m.
    pub start_chord_m: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            method: PoseMethod::GroundFit,
            fit: GroundFitConfig::default(),
            max_gap_frames: 8,
            filter: ConstantVelocityConfig { accel_noise_psd: 0.3, measurement_sigma_m: 0.05, gate_chi2: Some(16.0) },
            min_sigma_m: 0.01,
            ippe_sigma_m: 0.05,
            bridged_sigma_factor: 3.0,
            max_fit_rms_fraction: 0.1,
            heading_min_speed_m_s: 0.04,
            heading_chord_m: 0.15,
            heading_window_frames: 16,
            heading_prior_sigma_rad: Some(0.35),
            edge_sigma_factors: None,
            start_chord_m: 0.5,
        }
    }
}

/// What happened to a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PointFlag {
    /// Measured in this frame and used.
    Measured,
    /// No usable measurement (short gap): filled by the smoother.
    Interpolated,
    /// Measured, but the measurement was rejected (fit failed, or an outlier of the filter).
    Rejected,
}

/// The robot in one frame, plan frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrajectoryPoint {
    /// Frame index.
    pub frame: usize,
    /// Time, s.
    pub t_s: f64,
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
    /// Velocity x, m/s.
    pub vx_m_s: f64,
    /// Velocity y, m/s.
    pub vy_m_s: f64,
    /// Position σ (square root of the covariance's largest eigenvalue), m.
    pub sigma_m: f64,
    /// What happened.
    pub flag: PointFlag,
    /// The raw measurement, if any (m).
    pub measured_xy_m: Option<(f64, f64)>,
    /// The fit's edge RMS, px (ground fit only).
    pub fit_rms_px: Option<f64>,
    /// The ground fit's own yaw and σ (the first pass, no heading prior), rad, where the fit
    /// observed it: known up to a half turn (the body box is symmetric).
    pub fit_yaw: Option<(f64, f64)>,
}

/// Counts for the report.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct TrajectoryStats {
    /// Frames.
    pub frames: usize,
    /// Frames with a detected box.
    pub detected: usize,
    /// Frames with a bridged box.
    pub bridged: usize,
    /// Frames interpolated (no usable measurement).
    pub interpolated: usize,
    /// Measurements rejected.
    pub rejected: usize,
    /// Mean edge RMS of the ground fits, px.
    pub mean_fit_rms_px: f64,
    /// Path length of the smoothed track, m.
    pub length_m: f64,
}

/// The whole track.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// One point per frame.
    pub points: Vec<TrajectoryPoint>,
    /// Counts.
    pub stats: TrajectoryStats,
    /// The method used.
    pub method: PoseMethod,
    /// The robot's heading at the start ([`start_heading`]), when the track or the fit gives one.
    pub start_heading: Option<StartHeading>,
}

impl Trajectory {
    /// The smoothed positions `(x_m, y_m)`, in frame order.
    pub fn xy(&self) -> Vec<(f64, f64)> {
        self.points.iter().map(|p| (p.x_m, p.y_m)).collect()
    }
}

/// Why no trajectory could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Not a single frame has a usable robot measurement.
    #[error("the robot was not found in any of the {frames} frames (check that the robot file's kind matches the robot in the video, and the detector model)")]
    RobotNeverFound {
        /// Frames in the video.
        frames: usize,
    },
    /// A run of frames without the robot is too long to interpolate.
    #[error("the robot is missing in frames {first_frame}..={last_frame} ({count} frames; at most {max} are interpolated)")]
    LongGap {
        /// First frame of the gap.
        first_frame: usize,
        /// Last frame of the gap.
        last_frame: usize,
        /// Its length.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// Observations and camera poses differ in number.
    #[error("{observations} observations but {poses} camera poses")]
    LengthMismatch {
        /// Observations.
        observations: usize,
        /// Poses.
        poses: usize,
    },
    /// The filter refused the data.
    #[error("filter: {0}")]
    Filter(#[from] FilterError),
}

struct Meas {
    xy: Vector2<f64>,
    cov: Matrix2<f64>,
    rms_px: Option<f64>,
    /// The fit's yaw and σ, rad, where it observed the yaw.
    yaw: Option<(f64, f64)>,
}

fn measure(
    obs: &Observation,
    pose: &CameraPoseEstimate,
    camera: &Camera,
    body: &BodyBox,
    cfg: &TrajectoryConfig,
    prior: Option<f64>,
) -> Option<Meas> {
    let b = obs.bbox?;
    let plan = pose.plan_frame();
    let factor = if obs.source == BoxSource::Bridged { cfg.bridged_sigma_factor } else { 1.0 };
    let floor = Matrix2::identity() * cfg.min_sigma_m.powi(2);
    match cfg.method {
        PoseMethod::GroundFit => {
            let mut fc = cfg.fit;
            fc.yaw_prior = prior.zip(cfg.heading_prior_sigma_rad).map(|(yaw_rad, sigma_rad)| YawPrior { yaw_rad, sigma_rad });
            let fit = fit_ground_pose(camera, &plan, body, &b, &fc).ok()?;
            let diagonal = (b.u_max_px - b.u_min_px).hypot(b.v_max_px - b.v_min_px);
            if !(fit.rms_px <= cfg.max_fit_rms_fraction * diagonal) {
                return None;
            }
            let (pose, mut cov) = match cfg.edge_sigma_factors {
                Some(f) => refine_weighted(camera, &plan, body, &b, &fc, &fit, f),
                None => ((fit.pose.x_m, fit.pose.y_m), fit.position_covariance()),
            };
            if !cov.iter().all(|v| v.is_finite()) || cov[(0, 0)] > 1e6 {
                return None;
            }
            cov = cov * factor * factor + floor;
            let yaw = (fit.yaw_observable && fit.covariance[(2, 2)] > 0.0).then(|| (fit.pose.yaw_rad, fit.covariance[(2, 2)].sqrt() * factor));
            Some(Meas { xy: Vector2::new(pose.0, pose.1), cov, rms_px: Some(fit.rms_px), yaw })
        }
        PoseMethod::IppeBbox => {
            let rect = 0.5 * (body.length_m + body.width_m);
            let ((x, y), _) = ippe_bbox_position(camera, &plan, body, rect, &b).ok()?;
            if !x.is_finite() || !y.is_finite() {
                return None;
            }
            let cov = Matrix2::identity() * (cfg.ippe_sigma_m * factor).powi(2) + floor;
            Some(Meas { xy: Vector2::new(x, y), cov, rms_px: None, yaw: None })
        }
    }
}

/// Re-fits `(x, y, yaw)` from the ground fit's solution with per-edge weights; returns the
/// position and its covariance (the fit's own where the weighted problem is degenerate).
fn refine_weighted(
    camera: &Camera,
    plan: &crate::geometry::plan_frame::GroundPlane,
    body: &BodyBox,
    b: &BoundingBox,
    fc: &GroundFitConfig,
    fit: &crate::geometry::ground_pose::GroundFit,
    factors: [f64; 4],
) -> ((f64, f64), Matrix2<f64>) {
    use nalgebra::SVector;
    let sigma = fc.edge_sigma_px.max(1e-6);
    let mut problem = EdgeProblem::new(camera, plan, body, b, factors.map(|f| sigma * f), fc.yaw_prior);
    let x0 = SVector::<f64, 3>::new(fit.pose.x_m, fit.pose.y_m, fit.pose.yaw_rad);
    let fallback = ((fit.pose.x_m, fit.pose.y_m), fit.position_covariance());
    let Some(out) = crate::geometry::lm::minimize(&mut problem, x0, &fc.lm) else { return fallback };
    let moved = (out.params[0] - x0[0]).hypot(out.params[1] - x0[1]);
    // A refinement, not a new solution: stay near the fit (a degenerate view could slide away).
    if !(moved < 0.5 * (body.length_m + body.width_m)) {
        return fallback;
    }
    let cov = match out.information.try_inverse() {
        Some(c) if c[(0, 0)].is_finite() && c[(0, 0)] > 0.0 && c[(1, 1)] > 0.0 => c.fixed_view::<2, 2>(0, 0).into_owned(),
        _ => fit.position_covariance(),
    };
    ((out.params[0], out.params[1]), cov)
}

fn check_gaps(usable: &[bool], max: usize) -> Result<(), TrajectoryError> {
    if !usable.iter().any(|&u| u) {
        return Err(TrajectoryError::RobotNeverFound { frames: usable.len() });
    }
    let mut k = 0;
    while k < usable.len() {
        if usable[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < usable.len() && !usable[k] {
            k += 1;
        }
        let count = k - start;
        if count > max {
            return Err(TrajectoryError::LongGap { first_frame: start, last_frame: k - 1, count, max });
        }
    }
    Ok(())
}

/// One filter + smoother pass; returns the points (headings filled later).
fn filter_pass(obs: &[Observation], meas: &[Option<Meas>], cfg: &TrajectoryConfig) -> Result<Vec<TrajectoryPoint>, TrajectoryError> {
    let Some(first) = meas.iter().flatten().next() else {
        return Err(TrajectoryError::RobotNeverFound { frames: obs.len() });
    };
    let x0 = Vector4::new(first.xy.x, first.xy.y, 0.0, 0.0);
    let p0 = Matrix4::from_diagonal(&Vector4::new(first.cov[(0, 0)].max(1e-4), first.cov[(1, 1)].max(1e-4), 1.0, 1.0));
    let ms: Vec<Measurement<2>> = obs
        .iter()
        .zip(meas)
        .map(|(o, m)| match m {
            Some(m) => Measurement { t_s: o.t_s, position: Some(m.xy), covariance: Some(m.cov) },
            None => Measurement::missing(o.t_s),
        })
        .collect();
    let t0 = obs.first().map_or(0.0, |o| o.t_s);
    let run = Ekf2::run(cfg.filter, x0, p0, t0, &ms)?;
    let smoothed = run.smooth()?;
    let mut out = Vec::with_capacity(obs.len());
    for (k, (o, s)) in obs.iter().zip(&smoothed).enumerate() {
        let status = run.steps[k].status;
        let flag = match (status, &meas[k], o.bbox.is_some()) {
            (MeasurementStatus::Accepted { .. }, _, _) => PointFlag::Measured,
            (MeasurementStatus::Rejected { .. }, _, _) => PointFlag::Rejected,
            (MeasurementStatus::Missing, None, true) => PointFlag::Rejected,
            (MeasurementStatus::Missing, _, _) => PointFlag::Interpolated,
        };
        let pos_cov = s.covariance.fixed_view::<2, 2>(0, 0).into_owned();
        let sigma = pos_cov.symmetric_eigen().eigenvalues.max().max(0.0).sqrt();
        out.push(TrajectoryPoint {
            frame: o.frame,
            t_s: o.t_s,
            x_m: s.state[0],
            y_m: s.state[1],
            yaw_rad: 0.0,
            vx_m_s: s.state[2],
            vy_m_s: s.state[3],
            sigma_m: sigma,
            flag,
            measured_xy_m: meas[k].as_ref().map(|m| (m.xy.x, m.xy.y)),
            fit_rms_px: meas[k].as_ref().and_then(|m| m.rms_px),
            fit_yaw: None,
        });
    }
    Ok(out)
}

/// Heading from the direction of travel; returns per frame whether the heading is the frame's
/// own (else carried from the nearest frame that has one, or `fallback` if none has).
///
/// A frame has its own heading where the smoothed speed is at least `min_speed` and a chord of
/// the smoothed track at least `chord_m` long, spanning the frame within `window` frames on
/// either side, exists: the heading is that chord's direction. (The instantaneous velocity's
/// direction, used before, swings wildly as a robot slows to a stop — on the ugv-red-blue demo
/// it was 0.8 rad off over the last moving frames, and the second pass's heading prior then
/// pulled the final position 8 cm off.)
fn fill_headings(points: &mut [TrajectoryPoint], min_speed: f64, chord_m: f64, window: usize, fallback: f64) -> Vec<bool> {
    let n = points.len();
    let own: Vec<Option<f64>> = (0..n)
        .map(|k| {
            if points[k].vx_m_s.hypot(points[k].vy_m_s) < min_speed {
                return None;
            }
            let (mut i, mut j) = (k, k);
            for step in 0..2 * window {
                let chord = (points[j].x_m - points[i].x_m, points[j].y_m - points[i].y_m);
                if chord.0.hypot(chord.1) >= chord_m {
                    return Some(chord.1.atan2(chord.0));
                }
                // Widen on alternate sides, within the window and the track.
                let (can_j, can_i) = (j + 1 < n && j - k < window, i > 0 && k - i < window);
                match (step % 2 == 0, can_j, can_i) {
                    (true, true, _) | (false, true, false) => j += 1,
                    (_, _, true) => i -= 1,
                    _ => break,
                }
            }
            None
        })
        .collect();
    let has_own: Vec<bool> = own.iter().map(Option::is_some).collect();
    if own.iter().all(Option::is_none) {
        for p in points.iter_mut() {
            p.yaw_rad = fallback;
        }
        return has_own;
    }
    for k in 0..n {
        let yaw = own[k].or_else(|| {
            (1..n).find_map(|d| {
                let before = k.checked_sub(d).and_then(|i| own[i]);
                let after = (k + d < n).then(|| own[k + d]).flatten();
                before.or(after)
            })
        });
        points[k].yaw_rad = wrap_angle(yaw.unwrap_or(fallback));
    }
    has_own
}

/// The trajectory of the robot over all frames (see the module doc).
pub fn extract_trajectory(
    observations: &[Observation],
    poses: &[CameraPoseEstimate],
    camera: &Camera,
    body: &BodyBox,
    cfg: &TrajectoryConfig,
) -> Result<Trajectory, TrajectoryError> {
    if observations.len() != poses.len() {
        return Err(TrajectoryError::LengthMismatch { observations: observations.len(), poses: poses.len() });
    }
    let n = observations.len();
    if !observations.iter().any(|o| o.bbox.is_some()) {
        return Err(TrajectoryError::RobotNeverFound { frames: n });
    }
    // Pass 1: no heading prior.
    let meas: Vec<Option<Meas>> = observations.iter().zip(poses).map(|(o, p)| measure(o, p, camera, body, cfg, None)).collect();
    check_gaps(&meas.iter().map(Option::is_some).collect::<Vec<_>>(), cfg.max_gap_frames)?;
    let mut points = filter_pass(observations, &meas, cfg)?;
    let heading = |points: &mut [TrajectoryPoint], fallback: f64| {
        fill_headings(points, cfg.heading_min_speed_m_s, cfg.heading_chord_m, cfg.heading_window_frames, fallback)
    };
    let own = heading(&mut points, 0.0);
    let fit_yaw: Vec<Option<(f64, f64)>> = meas.iter().map(|m| m.as_ref().and_then(|m| m.yaw)).collect();
    let start = |points: &mut [TrajectoryPoint]| {
        let h = start_heading::estimate(points, &fit_yaw, cfg.heading_min_speed_m_s, cfg.start_chord_m);
        if let Some(h) = h {
            for p in points.iter_mut().take(h.still_frames.max(1)) {
                p.yaw_rad = h.yaw_rad;
            }
        }
        h
    };
    let mut start_heading = start(&mut points);
    // Pass 2: the direction of travel as the fit's yaw prior; where the robot stands, the
    // heading carried from where it last moved (a robot that never moves gets none).
    if cfg.method == PoseMethod::GroundFit && cfg.heading_prior_sigma_rad.is_some() && own.iter().any(|&o| o) {
        let meas2: Vec<Option<Meas>> = observations
            .iter()
            .zip(poses)
            .zip(&points)
            .zip(&own)
            .enumerate()
            .map(|(k, (((o, p), tp), &own))| {
                let mut c = *cfg;
                match start_heading {
                    // Where it stands at the start: the start heading, as sure as it is.
                    Some(h) if k < h.still_frames => c.heading_prior_sigma_rad = c.heading_prior_sigma_rad.map(|s| s.max(h.sigma_rad)),
                    _ if !own => c.heading_prior_sigma_rad = c.heading_prior_sigma_rad.map(|s| 2.0 * s),
                    _ => {}
                }
                measure(o, p, camera, body, &c, Some(tp.yaw_rad))
            })
            .collect();
        if check_gaps(&meas2.iter().map(Option::is_some).collect::<Vec<_>>(), cfg.max_gap_frames).is_ok() {
            let fallback = points.first().map_or(0.0, |p| p.yaw_rad);
            points = filter_pass(observations, &meas2, cfg)?;
            heading(&mut points, fallback);
            start_heading = start(&mut points);
        }
    }
    for (p, y) in points.iter_mut().zip(&fit_yaw) {
        p.fit_yaw = *y;
    }
    let rms: Vec<f64> = points.iter().filter_map(|p| p.fit_rms_px).collect();
    let length_m = points.windows(2).map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m)).sum();
    let stats = TrajectoryStats {
        frames: n,
        detected: observations.iter().filter(|o| o.source == BoxSource::Detected).count(),
        bridged: observations.iter().filter(|o| o.source == BoxSource::Bridged).count(),
        interpolated: points.iter().filter(|p| p.flag == PointFlag::Interpolated).count(),
        rejected: points.iter().filter(|p| p.flag == PointFlag::Rejected).count(),
        mean_fit_rms_px: if rms.is_empty() { 0.0 } else { rms.iter().sum::<f64>() / rms.len() as f64 },
        length_m,
    };
    Ok(Trajectory { points, stats, method: cfg.method, start_heading })
}

/// Where a plan-frame ground point appears in a frame (for overlays), px.
pub fn pixel_in_frame(camera: &Camera, pose: &CameraPoseEstimate, x_m: f64, y_m: f64) -> Option<(f64, f64)> {
    let c = pose.camera_from_plan * Point3::new(x_m, y_m, 0.0);
    camera.project(&c).ok().map(|p| (p.x, p.y))
}

/// Errors against a ground-truth track (same frames, plan frame).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TruthErrors {
    /// Frames compared.
    pub frames: usize,
    /// Absolute trajectory error, RMS over frames (no alignment: both are in the plan frame), m.
    pub ate_rmse_m: f64,
    /// Largest per-frame error, m.
    pub max_error_m: f64,
    /// Error at the last compared frame, m.
    pub final_position_error_m: f64,
}

/// Compares `points` with truth `(frame, x_m, y_m)` (frames matched by index).
pub fn compare_with_truth(points: &[TrajectoryPoint], truth: &[(usize, f64, f64)]) -> Option<TruthErrors> {
    let mut errs = Vec::new();
    for &(f, x, y) in truth {
        if let Some(p) = points.iter().find(|p| p.frame == f) {
            errs.push((p.x_m - x).hypot(p.y_m - y));
        }
    }
    let last = *errs.last()?;
    Some(TruthErrors {
        frames: errs.len(),
        ate_rmse_m: (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt(),
        max_error_m: errs.iter().copied().fold(0.0, f64::max),
        final_position_error_m: last,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_checked() {
        assert_eq!(check_gaps(&[false, false], 3), Err(TrajectoryError::RobotNeverFound { frames: 2 }));
        assert!(check_gaps(&[false, true, false, false, true], 2).is_ok());
        assert_eq!(
            check_gaps(&[true, false, false, false, true], 2),
            Err(TrajectoryError::LongGap { first_frame: 1, last_frame: 3, count: 3, max: 2 })
        );
    }
}
