//! What only the offline stand-ins use (the built-in refiner and dreamer, `refine::builtin` and
//! `dream::builtin`): nothing after the dream reads these.
//!
//! * [`scene`] — colour segmentation of the scene image and the objects it finds, fitted as
//!   solids on the ground (in: the photo, its camera; out: objects with colour, shape, pixel
//!   boxes, plan-frame footprints and heights, m);
//! * [`motion`] — the robot's motion for the built-in dreamer: grid A* + smoothing around the
//!   inflated footprints on the ground plane ([`motion`], with the objects that close the way when
//!   there is none), and the goal, approach and timing within the robot's limits
//!   ([`motion::timing`]) (in: start, goal, obstacles in the plan frame, m; out: a timed path, s,
//!   m, rad);
//! * [`body_box_px`] — where the robot's body box appears in the photo at a ground pose (the
//!   built-in refiner's fallback pose, the built-in dreamer's drawing).

pub mod motion;
pub mod scene;

use hw_config::RobotConfig;

use crate::geometry::ground_pose::{BodyBox, GroundPose};
use crate::geometry::{Camera, GroundPlane};

/// The body box's image box at a ground pose (its 8 corners projected), px.
pub fn body_box_px(camera: &Camera, plan: &GroundPlane, robot: &RobotConfig, x_m: f64, y_m: f64, yaw_rad: f64) -> Option<[f64; 4]> {
    // The same visible-shape model as the extraction's ground fit (with the robot file's ground
    // footprint, if any), so a dream's robot is drawn the way the extraction measures it.
    let b = BodyBox::from(&robot.body).image_box(camera, plan, &GroundPose { x_m, y_m, yaw_rad })?;
    Some([b.u_min_px, b.v_min_px, b.u_max_px, b.v_max_px])
}
