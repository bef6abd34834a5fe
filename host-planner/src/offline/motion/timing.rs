//! The motion of a dream: from a refined task and the objects found in the scene to a timed
//! trajectory (plan frame; s, m, rad). Shared by the built-in refiner (to size its default speed
//! so the motion fits a dream) and the built-in dreamer (which renders it).
//!
//! The goal lies `stop_distance_m` in front of the target's surface on the line from the robot
//! (or the nearest free bearing around the target, in 5° steps); every object is an obstacle
//! inflated by the robot's half width plus a clearance (the task's `clearance_m` for the objects
//! it names to avoid, 5 cm for the others, 2 cm for the target); ground the camera does not see is
//! blocked. The path is cut where it first comes within the stop distance of the target (a path
//! that went around something may get there from another side), and the robot finally turns to
//! face the target. A task without a target drives 1.5 m along the asked turn.


use super::{plan, point_free, time_parametrize, Obstacle, PlanError, PlanRequest, PlannerConfig, TimedPose};
use crate::geometry::{Camera, GroundPlane};
use crate::task::{RefinedTask, TurnDirection};
use crate::offline::scene::{ObstacleShape, GroundObject};

/// Video length and limit margin of a motion.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionConfig {
    /// Number of frames (Cosmos-Predict 2.5: 93).
    pub frames: u32,
    /// Frames per second (16).
    pub fps: f64,
    /// Fraction of each robot limit the motion may use.
    pub limit_fraction: f64,
    /// Planner settings.
    pub planner: PlannerConfig,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self { frames: 93, fps: 16.0, limit_fraction: 0.9, planner: PlannerConfig::default() }
    }
}

/// Why no motion could be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// Every bearing around the target is blocked at the stop distance.
    #[error("no free spot {stop_m:.2} m in front of the target at ({x_m:.2}, {y_m:.2}) m")]
    NoFreeGoal {
        /// Target x, m.
        x_m: f64,
        /// Target y, m.
        y_m: f64,
        /// Stop distance, m.
        stop_m: f64,
    },
    /// The planner found no path.
    #[error("cannot plan the motion: {0}")]
    Plan(#[from] PlanError),
}

/// The planned motion of a dream (what the built-in dreamer, `dream::builtin`, renders).
#[derive(Debug, Clone, PartialEq)]
pub struct DreamMotion {
    /// The smoothed path, plan frame, m.
    pub path: Vec<[f64; 2]>,
    /// The timed trajectory (at the frame interval, until the robot rests).
    pub trajectory: Vec<TimedPose>,
    /// One pose per frame (the last pose held once the robot has stopped).
    pub frames: Vec<TimedPose>,
    /// The obstacles planned around (inflated by `half_width_m + clearance_m`).
    pub obstacles: Vec<Obstacle>,
    /// The goal, m.
    pub goal: [f64; 2],
    /// Whether the motion ends within the video.
    pub completes_in_video: bool,
}


/// Find the target's footprint among the segmented objects (nearest to its ground position).
fn target_footprint(task: &RefinedTask, objects: &[GroundObject], camera: &Camera, plan_frame: &GroundPlane) -> Option<(ObstacleShape, Option<usize>)> {
    let t = task.target.as_ref()?;
    let ground = t.ground_m.or_else(|| {
        let p = t.image_px?;
        plan_frame.ground_from_pixel(camera, &nalgebra::Point2::new(p[0], p[1])).ok().map(|g| [g.x, g.y])
    })?;
    let nearest = objects
        .iter()
        .enumerate()
        .map(|(i, o)| (i, (o.footprint.centre()[0] - ground[0]).hypot(o.footprint.centre()[1] - ground[1])))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match nearest {
        Some((i, d)) if d < 0.25 => Some((objects[i].footprint, Some(i))),
        _ => Some((ObstacleShape::Disc { centre: ground, radius_m: 0.15 }, None)),
    }
}

/// Plan the dream's motion (no rendering): obstacles from the scene, goal from the task, the path
/// and its timing. `frame_camera` is the camera of the image the objects were found in. Over 120
/// lines: obstacles, goal, stand-off and the fallbacks share the scene's objects; split when it
/// next grows.
#[allow(clippy::too_many_arguments)]
pub fn plan_motion(
    task: &RefinedTask,
    objects: &[GroundObject],
    frame_camera: &Camera,
    plan_frame: &GroundPlane,
    robot: &hw_config::RobotConfig,
    start: [f64; 2],
    start_yaw: f64,
    cfg: &MotionConfig,
) -> Result<DreamMotion, MotionError> {
    let half_w = robot.body.width_m / 2.0;
    let half_l = robot.body.length_m / 2.0;
    let clearance = task.clearance_m.unwrap_or(0.15);
    let target = target_footprint(task, objects, frame_camera, plan_frame);
    let avoid_centres: Vec<[f64; 2]> = task.avoid.iter().filter_map(|o| o.ground_m).collect();
    let mut obstacles = Vec::new();
    for (i, o) in objects.iter().enumerate() {
        let c = o.footprint.centre();
        let is_target = target.as_ref().is_some_and(|t| t.1 == Some(i));
        let named = avoid_centres.iter().any(|a| (a[0] - c[0]).hypot(a[1] - c[1]) < 0.25);
        let clearance_m = if is_target { 0.02 } else if named { clearance } else { 0.05 };
        obstacles.push(Obstacle { footprint: o.footprint, clearance_m, label: o.label.clone() });
    }
    if let Some((fp, None)) = &target {
        obstacles.push(Obstacle { footprint: *fp, clearance_m: 0.02, label: "target".into() });
    }
    let (w, h) = (f64::from(frame_camera.width_px), f64::from(frame_camera.height_px));
    let in_view = |p: [f64; 2]| {
        plan_frame
            .pixel_from_ground(frame_camera, p[0], p[1])
            .is_ok_and(|px| px.x >= 0.03 * w && px.x <= 0.97 * w && px.y >= 0.06 * h && px.y <= h + 0.1 * h)
            && p[0].hypot(p[1]) < 15.0
    };
    let side = match task.turn {
        TurnDirection::Left => 1.0,
        TurnDirection::Right => -1.0,
        TurnDirection::Straight => 0.0,
    };
    let probe = PlanRequest { start, goal: start, obstacles: &obstacles, half_width_m: half_w, side, in_bounds: &in_view };
    let (goal, final_yaw) = match &target {
        Some((fp, _)) => {
            let c = fp.centre();
            let stop = task.stop_distance_m.unwrap_or(0.3);
            let base = (c[1] - start[1]).atan2(c[0] - start[0]);
            let mut found = None;
            'search: for k in 0..=36 {
                for sgn in [1.0, -1.0] {
                    let ang = base + sgn * f64::from(k) * 5f64.to_radians();
                    let u = [ang.cos(), ang.sin()];
                    // Centre-to-surface distance along −u, by bisection on the signed distance.
                    let (mut lo, mut hi) = (0.0, fp.bounding_radius_m() + 1e-6);
                    for _ in 0..40 {
                        let m = (lo + hi) / 2.0;
                        if fp.distance([c[0] - m * u[0], c[1] - m * u[1]]) < 0.0 {
                            lo = m;
                        } else {
                            hi = m;
                        }
                    }
                    let d = hi + stop + half_l;
                    let g = [c[0] - d * u[0], c[1] - d * u[1]];
                    if point_free(&probe, g) {
                        found = Some((g, ang));
                        break 'search;
                    }
                    if k == 0 {
                        break;
                    }
                }
            }
            found.ok_or(MotionError::NoFreeGoal { x_m: c[0], y_m: c[1], stop_m: stop })?
        }
        None => {
            let deg = task.turn_deg.unwrap_or(if side == 0.0 { 0.0 } else { 90.0 });
            let heading = start_yaw + side * deg.to_radians();
            let mid = start_yaw + side * deg.to_radians() / 2.0;
            let g = [start[0] + 1.5 * mid.cos(), start[1] + 1.5 * mid.sin()];
            (g, heading)
        }
    };
    let req = PlanRequest { goal, ..probe };
    let mut path = plan(&req, &cfg.planner)?;
    // Stop where the path first comes within the stop distance of the target (a path that went
    // around something may reach that distance before the planned goal, from another side).
    if let Some((fp, _)) = &target {
        let reach = task.stop_distance_m.unwrap_or(0.3) + half_l;
        let gap = |p: [f64; 2]| fp.distance(p) - reach;
        if let Some(k) = (1..path.len()).find(|&k| gap(path[k]) <= 0.0 && gap(path[k - 1]) > 0.0) {
            let (a, b) = (path[k - 1], path[k]);
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..40 {
                let m = (lo + hi) / 2.0;
                if gap([a[0] + m * (b[0] - a[0]), a[1] + m * (b[1] - a[1])]) > 0.0 {
                    lo = m;
                } else {
                    hi = m;
                }
            }
            path.truncate(k);
            path.push([a[0] + hi * (b[0] - a[0]), a[1] + hi * (b[1] - a[1])]);
        }
    }
    let final_yaw = match &target {
        Some((fp, _)) => {
            let (e, c) = (path.last().copied().unwrap_or(goal), fp.centre());
            (c[1] - e[1]).atan2(c[0] - e[0])
        }
        None => final_yaw,
    };
    let speed = task.speed_m_s.unwrap_or(0.4);
    let dt = 1.0 / cfg.fps;
    let trajectory = time_parametrize(&path, start_yaw, Some(final_yaw), speed, &robot.limits, cfg.limit_fraction, dt);
    let n = cfg.frames as usize;
    let completes_in_video = trajectory.len() <= n;
    let last = trajectory.last().copied().unwrap_or(TimedPose { t: 0.0, x: start[0], y: start[1], yaw: start_yaw });
    let frames = (0..n)
        .map(|i| {
            let p = trajectory.get(i).copied().unwrap_or(last);
            TimedPose { t: i as f64 * dt, ..p }
        })
        .collect();
    Ok(DreamMotion { path, trajectory, frames, obstacles, goal, completes_in_video })
}

