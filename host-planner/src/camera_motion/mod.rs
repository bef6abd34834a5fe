//! Camera motion: the virtual camera's pose in every frame of a dream, relative to the first.
//!
//! In: the frames of a video (8-bit RGB, in order), the first frame's camera ([`Camera`],
//! intrinsics at the video's resolution) and [`GroundPlane`] (from the mount), and per frame the
//! robot's box (pixels, to keep features off the moving robot). Out: per frame a
//! [`CameraPoseEstimate`] — `camera_from_plan` (plan frame → that frame's camera, metres, OpenCV
//! camera axes), how it was obtained, and its fit quality (tracked points, inliers, reprojection
//! RMS in pixels).
//!
//! Why not monocular SLAM (the paper used ORB-SLAM3): a dream's camera looks at a mostly planar
//! scene, and the first camera's height and tilt are known. The ground plane's homography
//! between frames is therefore the whole motion, and the mount fixes its metric scale, which
//! monocular SLAM cannot know. Per frame:
//!
//! 1. grayscale + pyramid ([`image`]);
//! 2. on a **keyframe**, Shi–Tomasi corners ([`features::detect_corners`], on the half-resolution
//!    level) on the ground (pixels
//!    whose ray meets the ground within [`CameraMotionConfig::max_ground_range_m`]), away from the
//!    robot's box; each gets its ground point `(x, y)` in the plan frame through the keyframe's
//!    pose;
//! 3. on every other frame, pyramidal Lucas–Kanade from the keyframe's image (guess: the last
//!    frame's position; each point's keyframe windows are made once, so a frame costs only its
//!    own samples) with a forward–backward check on the finest level; points inside the robot's
//!    box are dropped;
//! 4. RANSAC ground homography keyframe → frame ([`crate::geometry::find_homography_ransac`], in
//!    undistorted pixels), composed with the keyframe's `H_pixel_from_plan`, decomposed into a
//!    metric pose ([`decompose`]) and refined on the inliers' reprojection error;
//! 5. re-anchoring: when the inliers fall below [`CameraMotionConfig::reanchor_ratio`] of the
//!    keyframe's corners, or the keyframe is [`CameraMotionConfig::max_keyframe_age`] frames old,
//!    this frame becomes the next keyframe. Tracking is always keyframe → frame, so drift grows
//!    with the number of keyframes, not of frames.
//!
//! A frame where tracking fails keeps the previous pose and is flagged
//! [`MotionStatus::Lost`] (and re-anchors); a first frame without texture makes the motion
//! [`MotionStatus::Unobservable`] (the camera is taken as static and the report says so).

// `!(x > limit)` is deliberate: it rejects NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod decompose;
pub mod features;
pub mod image;

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector3};

use crate::geometry::camera::Camera;
use crate::geometry::ground_pose::BoundingBox;
use crate::geometry::homography::{find_homography_ransac, HomographyRansacConfig};
use crate::geometry::lm::LmConfig;
use crate::geometry::plan_frame::GroundPlane;
use crate::geometry::ransac::RansacConfig;

use self::decompose::{ground_homography, pose_from_ground_homography, refine_pose, reprojection_rms};
use self::features::{detect_corners, CornerConfig, LkConfig, LkTracker, PointTemplate};
use self::image::{GrayImage, Pyramid};

/// Errors of the camera-motion stage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraMotionError {
    /// A frame's size differs from the camera's.
    #[error("frame {frame} is {width}x{height} px but the camera file describes {expected_width}x{expected_height} px")]
    FrameSize {
        /// Frame index.
        frame: usize,
        /// Its width, px.
        width: usize,
        /// Its height, px.
        height: usize,
        /// The camera's width, px.
        expected_width: u32,
        /// The camera's height, px.
        expected_height: u32,
    },
}

/// Settings of the camera-motion stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMotionConfig {
    /// Corner detection on keyframes.
    pub corners: CornerConfig,
    /// Pyramid level the keyframe corners are detected on (0 = full resolution; 1 = half, four
    /// times cheaper; tracking is on the full pyramid either way). Their spacing and border in
    /// [`CameraMotionConfig::corners`] are full-resolution pixels.
    pub corner_level: usize,
    /// Lucas–Kanade tracking.
    pub lk: LkConfig,
    /// Largest forward–backward tracking disagreement kept, px (`None`: no check).
    pub forward_backward_px: Option<f32>,
    /// RANSAC inlier threshold on the homography's transfer error, px.
    pub ransac_threshold_px: f64,
    /// Fewest inliers for a pose.
    pub min_inliers: usize,
    /// Re-anchor when the inliers fall below this fraction of the keyframe's corners.
    pub reanchor_ratio: f64,
    /// Re-anchor at the latest after this many frames.
    pub max_keyframe_age: usize,
    /// Margin around the robot's box kept free of features, px.
    pub robot_margin_px: f64,
    /// Farthest ground point used, m from the camera.
    pub max_ground_range_m: f64,
    /// Refine each pose on the inliers' reprojection error.
    pub refine: bool,
    /// Seed of the RANSAC sampler (the frame index is mixed in).
    pub seed: u64,
}

impl Default for CameraMotionConfig {
    fn default() -> Self {
        Self {
            corners: CornerConfig::default(),
            corner_level: 1,
            lk: LkConfig::default(),
            forward_backward_px: Some(0.7),
            ransac_threshold_px: 1.5,
            min_inliers: 16,
            reanchor_ratio: 0.6,
            max_keyframe_age: 30,
            robot_margin_px: 12.0,
            max_ground_range_m: 15.0,
            refine: true,
            seed: 0x00ca_3e7a,
        }
    }
}

/// How a frame's pose was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionStatus {
    /// The first frame: the mount's pose by definition.
    Reference,
    /// Tracked from a keyframe.
    Tracked,
    /// Tracking failed in this frame: the previous pose is kept.
    Lost,
    /// The scene has too little ground texture to see camera motion: the previous pose is kept
    /// (a static camera is assumed).
    Unobservable,
}

/// The camera of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPoseEstimate {
    /// Frame index.
    pub frame: usize,
    /// Plan frame → this frame's camera (m).
    pub camera_from_plan: Isometry3<f64>,
    /// How it was obtained.
    pub status: MotionStatus,
    /// The keyframe it was tracked from.
    pub keyframe: usize,
    /// Points tracked from the keyframe.
    pub tracked: usize,
    /// RANSAC inliers among them.
    pub inliers: usize,
    /// RMS reprojection error of the inliers' ground points, px (0 for the reference frame).
    pub reprojection_rms_px: f64,
    /// Whether this frame became a keyframe.
    pub is_keyframe: bool,
}

impl CameraPoseEstimate {
    /// The frame's camera as a [`GroundPlane`] (ground fits and ray casts for this frame).
    pub fn plan_frame(&self) -> GroundPlane {
        let plan_from_camera = self.camera_from_plan.inverse();
        GroundPlane { camera_from_plan: self.camera_from_plan, plan_from_camera, height_m: plan_from_camera.translation.vector.z }
    }

    /// The optical centre in the plan frame, m.
    pub fn camera_position(&self) -> Point3<f64> {
        self.camera_from_plan.inverse() * Point3::origin()
    }
}

struct Keyframe {
    index: usize,
    pyramid: Pyramid,
    camera_from_plan: Isometry3<f64>,
    /// Corner positions in the keyframe (distorted pixels, as tracked).
    points: Vec<(f32, f32)>,
    /// The same, undistorted.
    undistorted: Vec<Point2<f64>>,
    /// Their ground points in the plan frame.
    ground: Vec<Point2<f64>>,
    /// Last tracked position per point, `None` once lost.
    last: Vec<Option<(f32, f32)>>,
    /// Each point's windows on every level (made once; every frame tracks from them).
    templates: Vec<PointTemplate>,
}

/// The streaming estimator: feed frames in order with [`CameraMotionEstimator::push_rgb`].
pub struct CameraMotionEstimator {
    camera: Camera,
    k: Matrix3<f64>,
    first: GroundPlane,
    cfg: CameraMotionConfig,
    tracker: LkTracker,
    keyframe: Option<Keyframe>,
    previous: Option<CameraPoseEstimate>,
    next_frame: usize,
    unobservable: bool,
    /// Image buffers to reuse for the next frame.
    spare: Option<Pyramid>,
    pyr_tmp: Vec<f32>,
}

impl CameraMotionEstimator {
    /// An estimator for a video whose first frame is seen by `camera` mounted as `first`.
    pub fn new(camera: &Camera, first: &GroundPlane, cfg: CameraMotionConfig) -> Self {
        Self {
            camera: *camera,
            k: camera.k_matrix(),
            first: *first,
            cfg,
            tracker: LkTracker::new(cfg.lk),
            keyframe: None,
            previous: None,
            next_frame: 0,
            unobservable: false,
            spare: None,
            pyr_tmp: Vec::new(),
        }
    }

    /// Processes the next frame (8-bit RGB, `width * height * 3` bytes) with the boxes of moving
    /// things in it (the robot's detections), where no features are taken.
    pub fn push_rgb(&mut self, width: usize, height: usize, rgb: &[u8], masks: &[BoundingBox]) -> Result<CameraPoseEstimate, CameraMotionError> {
        let frame = self.next_frame;
        let size_error = CameraMotionError::FrameSize {
            frame,
            width,
            height,
            expected_width: self.camera.width_px,
            expected_height: self.camera.height_px,
        };
        if width != self.camera.width_px as usize || height != self.camera.height_px as usize {
            return Err(size_error);
        }
        // The buffers of a pyramid no longer needed (the last non-key frame, or the keyframe
        // before the current one) are refilled: no per-frame allocation of image memory.
        let mut pyramid = self.spare.take().unwrap_or(Pyramid { levels: Vec::new() });
        let min_size = 2 * self.cfg.lk.window_radius + 2;
        if !pyramid.set_from_rgb(width, height, rgb, self.cfg.lk.levels, min_size, &mut self.pyr_tmp) {
            return Err(size_error);
        }
        Ok(self.push_pyramid(pyramid, masks))
    }

    /// Processes the next frame given as grayscale.
    pub fn push_gray(&mut self, gray: GrayImage, masks: &[BoundingBox]) -> Result<CameraPoseEstimate, CameraMotionError> {
        let frame = self.next_frame;
        if gray.width != self.camera.width_px as usize || gray.height != self.camera.height_px as usize {
            return Err(CameraMotionError::FrameSize {
                frame,
                width: gray.width,
                height: gray.height,
                expected_width: self.camera.width_px,
                expected_height: self.camera.height_px,
            });
        }
        let min_size = 2 * self.cfg.lk.window_radius + 2;
        let pyramid = Pyramid::new(gray, self.cfg.lk.levels, min_size);
        Ok(self.push_pyramid(pyramid, masks))
    }

    fn push_pyramid(&mut self, pyramid: Pyramid, masks: &[BoundingBox]) -> CameraPoseEstimate {
        let frame = self.next_frame;
        self.next_frame += 1;
        let est = match (self.previous, self.keyframe.is_some()) {
            (None, _) => {
                let pose = self.first.camera_from_plan;
                let est = CameraPoseEstimate {
                    frame,
                    camera_from_plan: pose,
                    status: MotionStatus::Reference,
                    keyframe: frame,
                    tracked: 0,
                    inliers: 0,
                    reprojection_rms_px: 0.0,
                    is_keyframe: true,
                };
                self.make_keyframe(frame, pyramid, pose, masks);
                self.unobservable = self.keyframe.is_none();
                est
            }
            (Some(prev), false) => {
                // No usable keyframe (too little texture): hold and try again on this frame.
                let status = if self.unobservable { MotionStatus::Unobservable } else { MotionStatus::Lost };
                let mut est = CameraPoseEstimate { frame, status, tracked: 0, inliers: 0, reprojection_rms_px: 0.0, is_keyframe: false, ..prev };
                est.is_keyframe = self.make_keyframe(frame, pyramid, prev.camera_from_plan, masks);
                est
            }
            (Some(prev), true) => self.track(frame, pyramid, prev, masks),
        };
        self.previous = Some(est);
        est
    }

    fn track(&mut self, frame: usize, pyramid: Pyramid, prev: CameraPoseEstimate, masks: &[BoundingBox]) -> CameraPoseEstimate {
        let margin = self.cfg.robot_margin_px;
        let inside_robot = |x: f64, y: f64| {
            masks.iter().any(|b| x >= b.u_min_px - margin && x <= b.u_max_px + margin && y >= b.v_min_px - margin && y <= b.v_max_px + margin)
        };
        let Some(kf) = self.keyframe.as_mut() else {
            return CameraPoseEstimate { frame, status: MotionStatus::Lost, ..prev };
        };
        let (mut src, mut dst, mut ground, mut idx) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in 0..kf.points.len() {
            let Some(guess) = kf.last[i] else { continue };
            let p = kf.points[i];
            let Some(fwd) = self.tracker.track_template(&kf.templates[i], &pyramid, guess) else {
                kf.last[i] = None;
                continue;
            };
            if let Some(fb) = self.cfg.forward_backward_px {
                // Backward on the finest level from the start itself: if the frame's window at
                // `fwd` is the keyframe's at `p`, it stays there (a coarse-to-fine search from
                // the known answer would add nothing but cost).
                match self.tracker.track_finest(&pyramid, &kf.pyramid, fwd, p) {
                    Some(back) if (back.0 - p.0).hypot(back.1 - p.1) <= fb => {}
                    _ => {
                        kf.last[i] = None;
                        continue;
                    }
                }
            }
            kf.last[i] = Some(fwd);
            if inside_robot(f64::from(fwd.0), f64::from(fwd.1)) {
                // Occluded by (or on) the robot in this frame: not used, but kept for later frames.
                continue;
            }
            let Ok(u) = self.camera.undistort_pixel(&Point2::new(f64::from(fwd.0), f64::from(fwd.1))) else { continue };
            src.push(kf.undistorted[i]);
            dst.push(u);
            ground.push(kf.ground[i]);
            idx.push(i);
        }
        let tracked = src.len();
        let kf_index = kf.index;
        let kf_count = kf.points.len();
        let h_kf_from_plan = ground_homography(&self.k, &kf.camera_from_plan);
        let lost = CameraPoseEstimate { frame, status: MotionStatus::Lost, keyframe: kf_index, tracked, inliers: 0, reprojection_rms_px: 0.0, is_keyframe: false, ..prev };
        if tracked < self.cfg.min_inliers.max(4) {
            let mut est = lost;
            est.is_keyframe = self.make_keyframe(frame, pyramid, prev.camera_from_plan, masks);
            return est;
        }
        let rcfg = HomographyRansacConfig {
            ransac: RansacConfig { threshold: self.cfg.ransac_threshold_px, seed: self.cfg.seed ^ (frame as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15), ..RansacConfig::default() },
            refine: Some(LmConfig { max_iterations: 10, ..LmConfig::default() }),
        };
        let fit = match find_homography_ransac(&src, &dst, &rcfg) {
            Ok(f) if f.inlier_count >= self.cfg.min_inliers => f,
            _ => {
                let mut est = lost;
                est.is_keyframe = self.make_keyframe(frame, pyramid, prev.camera_from_plan, masks);
                return est;
            }
        };
        let h_cur_from_plan = fit.h * h_kf_from_plan;
        let (mut g_in, mut d_in) = (Vec::with_capacity(fit.inlier_count), Vec::with_capacity(fit.inlier_count));
        for (j, &ok) in fit.inliers.iter().enumerate() {
            if ok {
                g_in.push(ground[j]);
                d_in.push(dst[j]);
            } else if let Some(kf) = self.keyframe.as_mut() {
                // An outlier of the ground motion (off the ground, or mistracked): stop tracking it.
                kf.last[idx[j]] = None;
            }
        }
        let n = g_in.len() as f64;
        let centroid = g_in.iter().fold(Point2::origin(), |a: Point2<f64>, g| Point2::new(a.x + g.x / n, a.y + g.y / n));
        let Some(mut pose) = pose_from_ground_homography(&self.k, &h_cur_from_plan, &centroid) else {
            let mut est = lost;
            est.is_keyframe = self.make_keyframe(frame, pyramid, prev.camera_from_plan, masks);
            return est;
        };
        if self.cfg.refine {
            pose = refine_pose(&self.k, &pose, &g_in, &d_in, &LmConfig { max_iterations: 15, ..LmConfig::default() });
        }
        let rms = reprojection_rms(&self.k, &pose, &g_in, &d_in);
        let inliers = g_in.len();
        let mut est = CameraPoseEstimate {
            frame,
            camera_from_plan: pose,
            status: MotionStatus::Tracked,
            keyframe: kf_index,
            tracked,
            inliers,
            reprojection_rms_px: rms,
            is_keyframe: false,
        };
        let age = frame - kf_index;
        if (inliers as f64) < self.cfg.reanchor_ratio * kf_count as f64 || age >= self.cfg.max_keyframe_age {
            est.is_keyframe = self.make_keyframe(frame, pyramid, pose, masks);
        } else {
            self.spare = Some(pyramid);
        }
        est
    }

    /// Detects corners on this frame and makes it the keyframe; `false` (and no keyframe) when
    /// there are too few.
    fn make_keyframe(&mut self, index: usize, pyramid: Pyramid, camera_from_plan: Isometry3<f64>, masks: &[BoundingBox]) -> bool {
        let plan_from_camera = camera_from_plan.inverse();
        let (cam, range) = (self.camera, self.cfg.max_ground_range_m);
        let ground_of = |x: f64, y: f64| -> Option<Point2<f64>> {
            let n = cam.normalized_from_pixel(&Point2::new(x, y)).ok()?;
            let d = plan_from_camera.rotation * Vector3::new(n.x, n.y, 1.0);
            let o = plan_from_camera.translation.vector;
            if !(d.z < -1e-9) {
                return None;
            }
            let s = -o.z / d.z;
            let g = o + d * s;
            if (g - o).norm() > range {
                return None;
            }
            Some(Point2::new(g.x, g.y))
        };
        let margin = self.cfg.robot_margin_px;
        let level = self.cfg.corner_level.min(pyramid.levels.len().saturating_sub(1));
        let scale = (1u32 << level) as f32;
        let allowed = |x: usize, y: usize| {
            let (xf, yf) = (x as f64 * f64::from(scale), y as f64 * f64::from(scale));
            if masks.iter().any(|b| xf >= b.u_min_px - margin && xf <= b.u_max_px + margin && yf >= b.v_min_px - margin && yf <= b.v_max_px + margin) {
                return false;
            }
            ground_of(xf, yf).is_some()
        };
        let ccfg = CornerConfig {
            min_distance_px: self.cfg.corners.min_distance_px / scale,
            border_px: (self.cfg.corners.border_px as f32 / scale).ceil() as usize,
            ..self.cfg.corners
        };
        let corners = detect_corners(&pyramid.levels[level], &ccfg, allowed);
        let (mut points, mut undistorted, mut ground) = (Vec::new(), Vec::new(), Vec::new());
        for c in corners {
            let c = features::Corner { x: c.x * scale, y: c.y * scale, score: c.score };
            let (x, y) = (f64::from(c.x), f64::from(c.y));
            let (Some(g), Ok(u)) = (ground_of(x, y), self.camera.undistort_pixel(&Point2::new(x, y))) else { continue };
            points.push((c.x, c.y));
            undistorted.push(u);
            ground.push(g);
        }
        if points.len() < self.cfg.min_inliers.max(4) {
            self.spare = self.keyframe.take().map(|k| k.pyramid).or(Some(pyramid));
            return false;
        }
        if let Some(old) = self.keyframe.take() {
            self.spare = Some(old.pyramid);
        }
        let last = points.iter().map(|&p| Some(p)).collect();
        let templates = points.iter().map(|&p| self.tracker.template(&pyramid, p)).collect();
        self.keyframe = Some(Keyframe { index, pyramid, camera_from_plan, points, undistorted, ground, last, templates });
        true
    }
}

/// Summary of a video's camera motion (for the report).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MotionSummary {
    /// Frames.
    pub frames: usize,
    /// Keyframes (including the first).
    pub keyframes: usize,
    /// Frames flagged lost.
    pub lost_frames: usize,
    /// Whether the motion was unobservable (camera taken as static).
    pub unobservable: bool,
    /// Mean inliers per tracked frame.
    pub mean_inliers: f64,
    /// Mean reprojection RMS of tracked frames, px.
    pub mean_reprojection_rms_px: f64,
    /// Largest reprojection RMS, px.
    pub max_reprojection_rms_px: f64,
    /// Camera centre's travel from the first frame to the last, m.
    pub camera_travel_m: f64,
    /// Largest rotation from the first camera, rad.
    pub max_rotation_rad: f64,
}

/// Summarises per-frame poses.
pub fn summarize(poses: &[CameraPoseEstimate]) -> MotionSummary {
    let tracked: Vec<&CameraPoseEstimate> = poses.iter().filter(|p| p.status == MotionStatus::Tracked).collect();
    let nt = tracked.len().max(1) as f64;
    let first = poses.first().map(|p| p.camera_from_plan);
    let travel = match (poses.first(), poses.last()) {
        (Some(a), Some(b)) => (b.camera_position() - a.camera_position()).norm(),
        _ => 0.0,
    };
    MotionSummary {
        frames: poses.len(),
        keyframes: poses.iter().filter(|p| p.is_keyframe).count(),
        lost_frames: poses.iter().filter(|p| p.status == MotionStatus::Lost).count(),
        unobservable: poses.iter().any(|p| p.status == MotionStatus::Unobservable),
        mean_inliers: tracked.iter().map(|p| p.inliers as f64).sum::<f64>() / nt,
        mean_reprojection_rms_px: tracked.iter().map(|p| p.reprojection_rms_px).sum::<f64>() / nt,
        max_reprojection_rms_px: tracked.iter().map(|p| p.reprojection_rms_px).fold(0.0, f64::max),
        camera_travel_m: travel,
        max_rotation_rad: first.map_or(0.0, |f| poses.iter().map(|p| p.camera_from_plan.rotation.angle_to(&f.rotation)).fold(0.0, f64::max)),
    }
}
