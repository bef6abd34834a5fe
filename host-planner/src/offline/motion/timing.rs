//! The motion of a dream: from a refined task and the objects found in the scene to a timed
//! trajectory (plan frame; s, m, rad). Shared by the built-in refiner (to size its default speed
//! so the motion fits a dream) and the built-in dreamer (which renders it).
//!
//! **Where it stops.** The goal is the robot's body-box centre on the straight line from its
//! start to the centre of the target's footprint, where the robot's front (half its length ahead
//! of the centre) is `stop_distance_m` from the footprint (the refiner's default: 0.30 m); when
//! that spot is taken, the nearest free bearing around the target (5° steps). The task's
//! `stop_side` turns that line about the target: `behind` puts the spot on the far side (the way
//! comes round the target), `beside` a quarter turn to the side nearer the robot's heading (or
//! the asked turn's side); `at` is the near side with the stop distance it was given (5 cm by
//! default). A task that comes back (`come_back`) stops on the line from the start to the ground
//! under the camera, at the farthest free point that keeps the robot in view. **How it gets
//! there.** Every object is an obstacle: its footprint ([`crate::offline::scene::GroundObject`])
//! inflated by the robot's half width plus a clearance (the task's `clearance_m` for the objects
//! it names to avoid, 5 cm for the others, 2 cm for the target); ground the camera does not see is
//! blocked. The way is planned from a short lead-in along the robot's start heading (0.3 m, or
//! less when closer; so the robot drives off instead of spinning on the spot, which is also what
//! lets the extraction tell its heading) to a point 0.4 m before the goal on the approach line,
//! then straight in: the robot ends on the line, facing the target, and the whole polyline is
//! smoothed once ([`super::smooth`]). The way first tried keeps the stop distance from the target
//! all along (so a way round an obstacle comes round to the goal); failing that, one that may come
//! closer is cut where it first reaches the stop distance (in front of or at the target only).
//! A task without a target drives 1.5 m along the asked turn. When no way exists the error names the objects that close it and by how much
//! ([`super::explain_no_path`]).


use super::{point_free, segment_free, smooth, time_parametrize, way, Obstacle, PlanError, PlanRequest, PlannerConfig, TimedPose};
use crate::geometry::{Camera, GroundPlane};
use crate::task::{RefinedTask, StopSide, TurnDirection};
use shared_types::geometry::wrap_angle_rad;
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
    #[error("no free spot {stop_m:.2} m in front of the {target} at ({x_m:.2}, {y_m:.2}) m{}", match (blocked_by, short_by_m) {
        (Some(b), Some(d)) => format!(": the {b} is in the way on the approach from the robot ({d:.2} m too close), and every other side is blocked too"),
        _ => ": every side is blocked or out of the camera's view".to_string(),
    })]
    NoFreeGoal {
        /// The target's label.
        target: String,
        /// Target x, m.
        x_m: f64,
        /// Target y, m.
        y_m: f64,
        /// Stop distance, m.
        stop_m: f64,
        /// What takes the spot on the direct approach.
        blocked_by: Option<String>,
        /// How much too close to it that spot is, m.
        short_by_m: Option<f64>,
    },
    /// Coming back towards the camera: too little free ground in view between the robot and it.
    #[error("cannot come back towards the camera: only {room_m:.2} m of free ground in view lies between the robot and the camera (at least {needed_m:.2} m needed)")]
    NoRoomToComeBack {
        /// The free way in view, m.
        room_m: f64,
        /// The least, m.
        needed_m: f64,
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
    /// Whether the motion ends within the video with at least 0.5 s at rest after it.
    pub completes_in_video: bool,
}


/// Lead-in length along the start heading, m.
const LEAD_IN_M: f64 = 0.3;
/// How far before the goal the straight final approach begins, m.
const APPROACH_M: f64 = 0.4;

/// The smoothed way from `start` (heading `start_yaw`) to `goal`: a lead-in along the heading,
/// the planned way, and a straight final approach towards `aim` (the target's centre), each
/// kept only where it is free (see the module doc).
fn approach_way(probe: &PlanRequest<'_>, start: [f64; 2], start_yaw: f64, goal: [f64; 2], aim: Option<[f64; 2]>, cfg: &PlannerConfig) -> Result<Vec<[f64; 2]>, PlanError> {
    let dist = (goal[0] - start[0]).hypot(goal[1] - start[1]);
    let lead_len = LEAD_IN_M.min(0.35 * dist);
    let lead = [start[0] + lead_len * start_yaw.cos(), start[1] + lead_len * start_yaw.sin()];
    let first = (lead_len > 0.05 && segment_free(probe, start, lead)).then_some(lead);
    let from = first.unwrap_or(start);
    let pre = aim.and_then(|c| {
        let (dx, dy) = (c[0] - goal[0], c[1] - goal[1]);
        let n = dx.hypot(dy).max(1e-9);
        let back = APPROACH_M.min(0.35 * dist);
        let p = [goal[0] - back * dx / n, goal[1] - back * dy / n];
        (back > 0.05 && segment_free(probe, p, goal) && (p[0] - from[0]).hypot(p[1] - from[1]) > 0.05).then_some(p)
    });
    let to = pre.unwrap_or(goal);
    let middle = match way(&PlanRequest { start: from, goal: to, ..*probe }, cfg) {
        Ok(w) => w,
        // Without the lead-in or the approach if they make it impossible.
        Err(_) if first.is_some() || pre.is_some() => way(&PlanRequest { start, goal, ..*probe }, cfg)?,
        Err(e) => return Err(e),
    };
    let mut path = Vec::with_capacity(middle.len() + 2);
    if middle.first() != Some(&start) {
        path.push(start);
    }
    path.extend(middle);
    if path.last() != Some(&goal) {
        path.push(goal);
    }
    path.dedup();
    Ok(smooth(&PlanRequest { start, goal, ..*probe }, path, cfg))
}

/// How far from the edge of the camera's view the robot's centre stops when it comes back, m
/// (beyond half its length).
const COME_BACK_MARGIN_M: f64 = 0.3;
/// The least distance worth coming back, m.
const COME_BACK_MIN_M: f64 = 0.3;

/// Where "come back towards the camera" stops: on the line from the start to the ground under
/// the camera (the plan frame's origin), the farthest free point whose neighbourhood (half the
/// robot's length and a margin, [`COME_BACK_MARGIN_M`]) is still in view; facing the camera.
fn come_back_goal(probe: &PlanRequest<'_>, start: [f64; 2], half_l: f64) -> Result<([f64; 2], f64), MotionError> {
    let dist = start[0].hypot(start[1]);
    let u = [-start[0] / dist.max(1e-9), -start[1] / dist.max(1e-9)];
    let keep = half_l + COME_BACK_MARGIN_M;
    let at = |s: f64| [start[0] + s * u[0], start[1] + s * u[1]];
    let ok = |s: f64| (probe.in_bounds)(at(s + keep)) && point_free(probe, at(s));
    let step = 0.05;
    let mut best = None;
    let mut s = step;
    while s < dist - keep {
        if !(probe.in_bounds)(at(s + keep)) {
            break;
        }
        if ok(s) {
            best = Some(s);
        }
        s += step;
    }
    match best {
        Some(s) if s >= COME_BACK_MIN_M => Ok((at(s), u[1].atan2(u[0]))),
        _ => Err(MotionError::NoRoomToComeBack { room_m: best.unwrap_or(0.0), needed_m: COME_BACK_MIN_M }),
    }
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
    let target_label = task.target.as_ref().map_or_else(|| "target".to_string(), |t| t.label.clone());
    let (goal, final_yaw) = match &target {
        Some((fp, _)) => {
            let c = fp.centre();
            let stop = task.stop_distance_m.unwrap_or(0.3);
            let toward = (c[1] - start[1]).atan2(c[0] - start[0]);
            // The spot's direction from the robot's side of the target: the near side, the far
            // side, or beside it (the asked turn's side, else the nearer of the two).
            let base = match task.stop_side {
                StopSide::Front | StopSide::At => toward,
                StopSide::Behind => toward + std::f64::consts::PI,
                StopSide::Beside => {
                    let half = std::f64::consts::FRAC_PI_2;
                    match task.turn {
                        TurnDirection::Left => toward - half,
                        TurnDirection::Right => toward + half,
                        TurnDirection::Straight => {
                            // Both sides are as far from the start; the one nearer the robot's
                            // heading (a target to its left: the target's right side).
                            let target_left_of_heading = wrap_angle_rad(toward - start_yaw) > 0.0;
                            if target_left_of_heading { toward + half } else { toward - half }
                        }
                    }
                }
            };
            let spot = |ang: f64| {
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
                [c[0] - d * u[0], c[1] - d * u[1]]
            };
            let mut found = None;
            'search: for k in 0..=36 {
                for sgn in [1.0, -1.0] {
                    let ang = base + sgn * f64::from(k) * 5f64.to_radians();
                    let g = spot(ang);
                    if point_free(&probe, g) {
                        found = Some((g, ang));
                        break 'search;
                    }
                    if k == 0 {
                        break;
                    }
                }
            }
            match found {
                Some(f) => f,
                None => {
                    let direct = spot(base);
                    let worst = obstacles
                        .iter()
                        .map(|o| (o, half_w + o.clearance_m - o.footprint.distance(direct)))
                        .filter(|(_, d)| *d > 0.0)
                        .max_by(|a, b| a.1.total_cmp(&b.1));
                    return Err(MotionError::NoFreeGoal {
                        target: target_label,
                        x_m: c[0],
                        y_m: c[1],
                        stop_m: stop,
                        blocked_by: worst.map(|w| w.0.label.clone()),
                        short_by_m: worst.map(|w| w.1),
                    });
                }
            }
        }
        None if task.come_back => come_back_goal(&probe, start, half_l)?,
        None => {
            let deg = task.turn_deg.unwrap_or(if side == 0.0 { 0.0 } else { 90.0 });
            let heading = start_yaw + side * deg.to_radians();
            let mid = start_yaw + side * deg.to_radians() / 2.0;
            let g = [start[0] + 1.5 * mid.cos(), start[1] + 1.5 * mid.sin()];
            (g, heading)
        }
    };
    // First a way that keeps the stop distance from the target all along (the target inflated to
    // the goal's distance, less 2 cm): it comes round to the goal on the approach line instead of
    // reaching the stop distance earlier from another side; else one that may, cut below.
    let aim = target.as_ref().map(|t| t.0.centre());
    let ringed: Option<Vec<Obstacle>> = target.as_ref().map(|(fp, _)| {
        let reach = task.stop_distance_m.unwrap_or(0.3) + half_l - 0.02;
        obstacles
            .iter()
            .map(|o| if o.footprint == *fp { Obstacle { clearance_m: (reach - half_w).max(o.clearance_m), ..o.clone() } } else { o.clone() })
            .collect()
    });
    let kept = ringed.as_ref().and_then(|r| approach_way(&PlanRequest { obstacles: r, ..probe }, start, start_yaw, goal, aim, &cfg.planner).ok());
    let mut path = match kept {
        Some(p) => p,
        None => approach_way(&probe, start, start_yaw, goal, aim, &cfg.planner)?,
    };
    // Stop where the path first comes within the stop distance of the target (a path that went
    // around something may reach that distance before the planned goal, from another side).
    // Not beside or behind it: those come round the target on purpose.
    let cut_at_first_reach = matches!(task.stop_side, StopSide::Front | StopSide::At);
    if let (Some((fp, _)), true) = (&target, cut_at_first_reach) {
        let reach = task.stop_distance_m.unwrap_or(0.3) + half_l;
        let gap = |p: [f64; 2]| fp.distance(p) - reach;
        // A centimetre of slack: the goal itself lies on the stop distance.
        if let Some(k) = (1..path.len().saturating_sub(1)).find(|&k| gap(path[k]) <= -0.01 && gap(path[k - 1]) > -0.01) {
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
    // Done with half a second at rest before the clip ends (the dream check's `at_rest` looks at
    // the last 0.5 s of the track).
    let rest = (0.5 * cfg.fps).round() as usize;
    let completes_in_video = trajectory.len() + rest <= n;
    let last = trajectory.last().copied().unwrap_or(TimedPose { t: 0.0, x: start[0], y: start[1], yaw: start_yaw });
    let frames = (0..n)
        .map(|i| {
            let p = trajectory.get(i).copied().unwrap_or(last);
            TimedPose { t: i as f64 * dt, ..p }
        })
        .collect();
    Ok(DreamMotion { path, trajectory, frames, obstacles, goal, completes_in_video })
}

