//! Geometry: the camera model, the plan frame, homographies and RANSAC, IPPE PnP and the
//! ground-constrained robot pose. Pure code over nalgebra, no I/O.
//!
//! In: pixels of a (generated) frame, the camera file and the robot's body box. Out: poses in the
//! camera frame (OpenCV axes, metres) and ground poses in the **plan frame** (the README's "Frames and units", [`plan_frame`]: ground
//! under the first camera, +x along the optical axis projected on the ground, +y left, +z up).
//!
//! * [`camera`] — pinhole + Brown–Conrady projection/unprojection, intrinsics after resize + crop;
//! * [`plan_frame`] — `camera_from_plan` from the mount, ray–ground intersection;
//! * [`ransac`] — the one seeded RANSAC loop ([`ransac::Estimator`]);
//! * [`homography`] — normalised DLT, LM refinement, RANSAC estimator;
//! * [`ippe`] — IPPE planar PnP (Collins & Bartoli 2014), refinement, RANSAC variant;
//! * [`ground_pose`] — (x, y, yaw) of a box-shaped robot on the ground from its detection box;
//! * [`lm`] — the small Levenberg–Marquardt solver the refinements share.

// `!(x > limit)` is deliberate throughout: it rejects NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod camera;
pub mod ground_pose;
pub mod homography;
pub mod ippe;
pub mod lm;
pub mod plan_frame;
pub mod polyline;
pub mod ransac;

pub use camera::{Camera, CameraError, Distortion, ResizeCrop};
pub use ground_pose::{fit_ground_pose, BodyBox, BoundingBox, GroundFit, GroundFitConfig, GroundPose, GroundPoseError, YawPrior};
pub use homography::{find_homography_ransac, homography_dlt, HomographyError, HomographyEstimator, HomographyFit};
pub use ippe::{solve_ippe, solve_ippe_ransac, solve_ippe_square, IppeCandidates, IppeError, PlanarPose};
pub use plan_frame::{GroundPlane, PlanFrameError};
pub use ransac::{Estimator, Ransac, RansacConfig, RansacError, RansacOutcome};
