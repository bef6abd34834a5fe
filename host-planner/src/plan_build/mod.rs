//! From a recovered ground trajectory to the [`Plan`] the robot follows.
//!
//! In: the robot's positions on the ground, in the plan frame (m), in the order it visited them
//! (typically the smoothed per-frame track of the dream). Out: a [`PlannedPath`] — waypoints
//! resampled by arc length, smoothed with the endpoints kept, a speed at every waypoint within
//! the robot's limits, and the start pose — and from it the wire [`Plan`].
//!
//! Steps ([`build_path`]):
//! 1. drop points closer than a tenth of the spacing to their predecessor (a standing robot
//!    at the start or end of a dream), and refuse a path shorter than [`PathSettings::min_length_m`];
//! 2. resample every `spacing_m` of arc length (linear interpolation), endpoints exact;
//! 3. smooth: the gradient-descent smoother of nav2 (data weight `α`, smoothness weight `β`)
//!    with both endpoints pinned, iterated to convergence;
//! 4. resample again (smoothing moves points along the path);
//! 5. speed profile: at each waypoint `v ≤ min(v_max, ω_max / |κ|)` (the angular-rate limit
//!    along curvature, κ from the circle through three neighbours), then a forward pass
//!    `v_i² ≤ v_{i-1}² + 2·a·Δs` from rest and a backward pass `v_i² ≤ v_{i+1}² + 2·d·Δs` to
//!    rest, floored at `min_speed_m_s` so every cap stays positive (the follower's approach
//!    regulation brings the robot to rest at the goal);
//! 6. start pose: the first waypoint, heading along the initial direction of travel.
//!
//! Everything is in SI units; [`PlannedPath::to_plan`] quantises to the wire's millimetres.

use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PoseMm, Waypoint};
use shared_types::wire::ValidationError;
use crate::geometry::polyline;

/// Limits the speed profile respects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimits {
    /// Largest speed along the path, m/s.
    pub max_speed_m_s: f64,
    /// Largest acceleration, m/s².
    pub max_accel_m_s2: f64,
    /// Largest deceleration (positive), m/s².
    pub max_decel_m_s2: f64,
    /// Largest yaw rate, rad/s (bounds speed on curves: `v ≤ ω_max / |κ|`).
    pub max_yaw_rate_rad_s: f64,
}

impl SpeedLimits {
    /// The limits of a robot file, optionally capped by a requested speed (e.g. "slowly").
    pub fn from_robot(robot: &hw_config::RobotConfig, requested_speed_m_s: Option<f64>) -> Self {
        let l = &robot.limits;
        let max = requested_speed_m_s.map_or(l.max_linear_m_s, |v| v.min(l.max_linear_m_s));
        Self {
            max_speed_m_s: max,
            max_accel_m_s2: l.max_accel_m_s2,
            max_decel_m_s2: l.max_decel_m_s2,
            max_yaw_rate_rad_s: l.max_angular_rad_s,
        }
    }
}

/// How the path is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSettings {
    /// Waypoint spacing, m.
    pub spacing_m: f64,
    /// Smoother's data weight α (pull towards the input).
    pub smooth_data_weight: f64,
    /// Smoother's smoothness weight β.
    pub smooth_weight: f64,
    /// Smoother's convergence tolerance (largest point move in one iteration), m.
    pub smooth_tolerance_m: f64,
    /// Smoother's iteration cap.
    pub smooth_max_iterations: usize,
    /// Slowest speed cap emitted, m/s (> 0).
    pub min_speed_m_s: f64,
    /// Shortest path accepted, m.
    pub min_length_m: f64,
}

impl Default for PathSettings {
    fn default() -> Self {
        Self {
            spacing_m: 0.02,
            smooth_data_weight: 0.2,
            smooth_weight: 0.3,
            smooth_tolerance_m: 1e-6,
            smooth_max_iterations: 2000,
            min_speed_m_s: 0.05,
            min_length_m: 0.05,
        }
    }
}

/// Why a path could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    /// Fewer than two distinct points.
    #[error("a path needs at least 2 distinct points, got {actual}")]
    TooFewPoints {
        /// Distinct points found.
        actual: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("trajectory point {index} is not finite")]
    NonFinite {
        /// Its index in the input.
        index: usize,
    },
    /// The path is too short to be worth sending.
    #[error("path is {length_m:.3} m long, shorter than the {min_m:.3} m minimum")]
    TooShort {
        /// Its length, m.
        length_m: f64,
        /// The minimum, m.
        min_m: f64,
    },
    /// A setting or limit is not positive and finite.
    #[error("{name} must be > 0 and finite, got {value}")]
    BadSetting {
        /// Which one.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The path has more waypoints than a plan may carry.
    #[error("path of {length_m:.1} m at {spacing_m} m spacing needs {needed} waypoints, at most {max} allowed")]
    TooManyWaypoints {
        /// Its length, m.
        length_m: f64,
        /// The spacing, m.
        spacing_m: f64,
        /// Waypoints needed.
        needed: usize,
        /// The protocol's limit.
        max: usize,
    },
    /// The plan does not pass the protocol's validation.
    #[error("plan refused by the protocol: {0}")]
    Protocol(#[from] ValidationError),
}

/// A waypoint with its speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedPoint {
    /// x in the plan frame, m.
    pub x_m: f64,
    /// y in the plan frame, m.
    pub y_m: f64,
    /// Arc length from the start, m.
    pub s_m: f64,
    /// Signed curvature, 1/m (positive = turning left).
    pub curvature_per_m: f64,
    /// Speed at this waypoint, m/s.
    pub speed_m_s: f64,
}

/// A path ready to send.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// The waypoints, first = start position, last = goal.
    pub points: Vec<PlannedPoint>,
    /// Start heading, rad, counter-clockwise from +x of the plan frame.
    pub start_yaw_rad: f64,
    /// The limits the speeds respect.
    pub limits: SpeedLimits,
}

impl PlannedPath {
    /// Total length, m.
    pub fn length_m(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.s_m)
    }

    /// Time to drive it at the planned speeds, s (trapezoidal integration of ds / v).
    pub fn duration_s(&self) -> f64 {
        self.points
            .windows(2)
            .map(|w| {
                let v = 0.5 * (w[0].speed_m_s + w[1].speed_m_s);
                (w[1].s_m - w[0].s_m) / v.max(1e-6)
            })
            .sum()
    }

    /// The wire plan: waypoints in millimetres with their speed as the per-waypoint cap.
    pub fn to_plan(&self, meta: &PlanMeta) -> Result<Plan, PathError> {
        let first = self.points.first().ok_or(PathError::TooFewPoints { actual: 0 })?;
        let start = PoseMm::from_metres(first.x_m, first.y_m, self.start_yaw_rad)?;
        let waypoints = self
            .points
            .iter()
            .map(|p| Waypoint::from_metres(p.x_m, p.y_m, Some(p.speed_m_s)))
            .collect::<Result<Vec<_>, _>>()?;
        let max_speed = shared_types::planner_to_robot::quantise_speed(
            self.limits.max_speed_m_s,
            shared_types::wire::FieldPath::field("max_speed"),
        )?;
        let tol_mm = (meta.goal_tolerance_m * 1000.0).round().clamp(1.0, 5000.0) as u16;
        let plan = Plan {
            plan_id: meta.plan_id,
            robot: meta.robot.clone(),
            created_unix_ms: meta.created_unix_ms,
            frame: meta.frame,
            start,
            waypoints,
            goal_tolerance_mm: tol_mm,
            max_speed_mm_s: max_speed.get(),
        };
        plan.validate()?;
        Ok(plan)
    }
}

/// What a plan carries besides the path.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanMeta {
    /// Plan id.
    pub plan_id: PlanId,
    /// The robot it is for.
    pub robot: RobotName,
    /// Creation time, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// The plan frame and the camera mount behind it.
    pub frame: PlanFrame,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f64,
}

impl PlanMeta {
    /// The plan frame of a camera file's mount (ground under that camera).
    pub fn frame_from_mount(mount: &hw_config::camera::Mount) -> PlanFrame {
        let mrad = |deg: f64| (deg.to_radians() * 1000.0).round().clamp(-3142.0, 3142.0) as i16;
        PlanFrame {
            kind: PlanFrameKind::GroundUnderFirstCamera,
            camera_height_mm: (mount.height_m * 1000.0).round().clamp(0.0, f64::from(u16::MAX)) as u16,
            camera_pitch_mrad: mrad(mount.pitch_deg),
            camera_roll_mrad: mrad(mount.roll_deg),
        }
    }
}

/// Builds the path from trajectory points `(x_m, y_m)` in the plan frame.
pub fn build_path(trajectory: &[(f64, f64)], limits: &SpeedLimits, settings: &PathSettings) -> Result<PlannedPath, PathError> {
    for (name, value) in [
        ("spacing_m", settings.spacing_m),
        ("min_speed_m_s", settings.min_speed_m_s),
        ("max_speed_m_s", limits.max_speed_m_s),
        ("max_accel_m_s2", limits.max_accel_m_s2),
        ("max_decel_m_s2", limits.max_decel_m_s2),
        ("max_yaw_rate_rad_s", limits.max_yaw_rate_rad_s),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(PathError::BadSetting { name, value });
        }
    }
    if let Some(index) = trajectory.iter().position(|(x, y)| !(x.is_finite() && y.is_finite())) {
        return Err(PathError::NonFinite { index });
    }
    let min_step = settings.spacing_m * 0.1;
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(trajectory.len());
    for &p in trajectory {
        if pts.last().is_none_or(|q| dist(*q, p) >= min_step) {
            pts.push(p);
        }
    }
    if pts.len() < 2 {
        return Err(PathError::TooFewPoints { actual: pts.len() });
    }
    let length = polyline::length(pts.iter().copied());
    if length < settings.min_length_m {
        return Err(PathError::TooShort { length_m: length, min_m: settings.min_length_m });
    }
    let max = shared_types::planner_to_robot::MAX_WAYPOINTS;
    let needed = (length / settings.spacing_m).ceil() as usize + 1;
    if needed > max {
        return Err(PathError::TooManyWaypoints { length_m: length, spacing_m: settings.spacing_m, needed, max });
    }

    let resampled = resample(&pts, settings.spacing_m);
    let smoothed = smooth(&resampled, settings);
    let pts = resample(&smoothed, settings.spacing_m);

    let s = cumulative(&pts);
    let kappa = curvatures(&pts);
    let floor = settings.min_speed_m_s.min(limits.max_speed_m_s);
    let mut v: Vec<f64> = kappa
        .iter()
        .map(|k| {
            let curve = if k.abs() > 1e-9 { limits.max_yaw_rate_rad_s / k.abs() } else { f64::INFINITY };
            limits.max_speed_m_s.min(curve).max(floor)
        })
        .collect();
    // From rest, to rest.
    v[0] = floor;
    let n = v.len();
    v[n - 1] = floor;
    for i in 1..n {
        let ds = s[i] - s[i - 1];
        v[i] = v[i].min((v[i - 1].powi(2) + 2.0 * limits.max_accel_m_s2 * ds).sqrt());
    }
    for i in (0..n - 1).rev() {
        let ds = s[i + 1] - s[i];
        v[i] = v[i].min((v[i + 1].powi(2) + 2.0 * limits.max_decel_m_s2 * ds).sqrt());
    }
    let points = (0..n)
        .map(|i| PlannedPoint { x_m: pts[i].0, y_m: pts[i].1, s_m: s[i], curvature_per_m: kappa[i], speed_m_s: v[i].max(floor) })
        .collect();
    let start_yaw_rad = initial_heading(&pts, settings.spacing_m * 5.0);
    Ok(PlannedPath { points, start_yaw_rad, limits: *limits })
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

fn cumulative(p: &[(f64, f64)]) -> Vec<f64> {
    let mut s = Vec::with_capacity(p.len());
    let mut acc = 0.0;
    s.push(0.0);
    for w in p.windows(2) {
        acc += dist(w[0], w[1]);
        s.push(acc);
    }
    s
}

/// Points every `spacing` of arc length along the polyline; the last point is the polyline's
/// end (the final interval may be shorter).
pub fn resample(p: &[(f64, f64)], spacing: f64) -> Vec<(f64, f64)> {
    let s = cumulative(p);
    let total = *s.last().unwrap_or(&0.0);
    let mut out = Vec::with_capacity((total / spacing) as usize + 2);
    let mut seg = 0;
    let mut k = 0usize;
    loop {
        let target = k as f64 * spacing;
        if target >= total - spacing * 1e-3 {
            break;
        }
        while seg + 1 < s.len() - 1 && s[seg + 1] < target {
            seg += 1;
        }
        let len = s[seg + 1] - s[seg];
        let t = if len > 0.0 { ((target - s[seg]) / len).clamp(0.0, 1.0) } else { 0.0 };
        out.push((p[seg].0 + t * (p[seg + 1].0 - p[seg].0), p[seg].1 + t * (p[seg + 1].1 - p[seg].1)));
        k += 1;
    }
    if let Some(&last) = p.last() {
        out.push(last);
    }
    out
}

/// nav2's gradient-descent smoother with pinned endpoints.
fn smooth(p: &[(f64, f64)], settings: &PathSettings) -> Vec<(f64, f64)> {
    let mut x = p.to_vec();
    if x.len() < 3 {
        return x;
    }
    let (a, b) = (settings.smooth_data_weight, settings.smooth_weight);
    for _ in 0..settings.smooth_max_iterations {
        let mut change: f64 = 0.0;
        for i in 1..x.len() - 1 {
            let old = x[i];
            let nx = old.0 + a * (p[i].0 - old.0) + b * (x[i - 1].0 + x[i + 1].0 - 2.0 * old.0);
            let ny = old.1 + a * (p[i].1 - old.1) + b * (x[i - 1].1 + x[i + 1].1 - 2.0 * old.1);
            x[i] = (nx, ny);
            change = change.max(dist(old, x[i]));
        }
        if change < settings.smooth_tolerance_m {
            break;
        }
    }
    x
}

/// Signed curvature at each point from the circle through it and its neighbours (Menger);
/// endpoints copy their neighbour.
fn curvatures(p: &[(f64, f64)]) -> Vec<f64> {
    let n = p.len();
    let mut k = vec![0.0; n];
    for i in 1..n.saturating_sub(1) {
        let (a, b, c) = (p[i - 1], p[i], p[i + 1]);
        let cross = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        let d = dist(a, b) * dist(b, c) * dist(a, c);
        k[i] = if d > 1e-15 { 2.0 * cross / d } else { 0.0 };
    }
    if n >= 3 {
        k[0] = k[1];
        k[n - 1] = k[n - 2];
    }
    k
}

fn initial_heading(p: &[(f64, f64)], over_m: f64) -> f64 {
    let start = p[0];
    let far = p.iter().skip(1).find(|q| dist(start, **q) >= over_m).or_else(|| p.last()).copied().unwrap_or(start);
    (far.1 - start.1).atan2(far.0 - start.0)
}

#[cfg(test)]
mod tests;
