//! A collision-free path on the ground plane and its timing within the robot's limits — the
//! motion the built-in dreamer (`dream::builtin`) renders.
//!
//! In: the start pose and a goal point in the **plan frame** (m, rad), obstacle footprints
//! ([`crate::offline::scene::ObstacleShape`]: the fitted box rectangles and discs) each with its
//! clearance, the robot's half width, and a test for the ground points the camera sees. Out: a
//! smoothed polyline ([`plan`], or [`way`] + [`smooth`] for a polyline joined from pieces) and a
//! trajectory of timed poses ([`time_parametrize`]; s, m, rad); or why there is none.
//!
//! Method: an occupancy grid ([`PlannerConfig::resolution_m`]) in which a cell is blocked when it
//! lies within `half_width + clearance` of an obstacle's footprint (the obstacles inflated by the
//! robot's footprint) or outside the camera's view; 8-connected A* (Euclidean heuristic, an
//! optional penalty for the side the command did not ask for); string pulling by line of sight on
//! the grid; then Chaikin corner cutting, each cut kept only if the curve stays clear of the exact
//! inflation (checked every 2 cm), so the curvature is finite and no smoothed path enters an
//! inflated footprint. Both kinds of robot in this project can turn in place, so the trajectory
//! is: turn in place to the path's first heading (none when the path starts along the robot's
//! heading, as the built-in dreamer's do), follow the path with the heading along its tangent
//! (what a differential drive can do), turn in place to face the target. Speeds are limited by the
//! cruise speed, by `ω_max / |κ|` on curves, and by the acceleration and deceleration limits (a
//! forward–backward pass); angular rates by `max_angular_rad_s` with trapezoidal ramps.
//!
//! **When there is no way**: a goal inside an inflation names the object and how much too close
//! the goal is ([`PlanError::GoalBlocked`]); a start and goal that are not connected name the
//! objects that close the way and the room each lacks ([`PlanError::NoPath`], [`explain_no_path`]:
//! every obstacle's required distance is scaled down until a way exists, and along that way each
//! obstacle it passes closer than the full distance is reported with the shortfall), e.g. (the
//! unit test's two posts 0.5 m apart, a 0.6 m wide robot, 5 cm clearance) "no collision-free path
//! from (0.00, 0.00) to (4.00, 0.00) m: the way is closed by the green cylinder (0.11 m short of
//! the 0.35 m the robot's centre must keep from it) and the blue cylinder (0.09 m short of the
//! 0.35 m …)" (the gap lacks 0.2 m in all; the grid's 4 cm cells share it unevenly).

pub mod timing;

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use hw_config::robot::Limits;

use crate::geometry::polyline;
use crate::offline::scene::ObstacleShape;
use shared_types::geometry::wrap_angle_rad as wrap;

/// An obstacle for the planner.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Its footprint on the ground.
    pub footprint: ObstacleShape,
    /// Required gap between the robot's side and the obstacle, m.
    pub clearance_m: f64,
    /// For messages.
    pub label: String,
}

/// Planner settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerConfig {
    /// Grid cell size, m.
    pub resolution_m: f64,
    /// Extra room around the start, goal and obstacles, m.
    pub margin_m: f64,
    /// Cost per metre per metre of lateral offset on the side the command did not ask for.
    pub side_penalty: f64,
    /// Chaikin rounds at most.
    pub smoothing_rounds: usize,
    /// Extra inflation for the grid search only, m: room for the smoothing to cut corners
    /// (smoothed curves are checked against the exact inflation). The way found with it is
    /// taken unless it is more than 1.25x as long as the way with the exact inflation (a
    /// detour round a gap the margin closes) or there is none.
    pub search_margin_m: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self { resolution_m: 0.04, margin_m: 1.0, side_penalty: 4.0, smoothing_rounds: 5, search_margin_m: 0.08 }
    }
}

/// What to plan.
pub struct PlanRequest<'a> {
    /// Start, plan frame, m.
    pub start: [f64; 2],
    /// Goal, plan frame, m.
    pub goal: [f64; 2],
    /// Obstacles.
    pub obstacles: &'a [Obstacle],
    /// Half the robot's width, m.
    pub half_width_m: f64,
    /// +1 to prefer passing on the left of the start→goal line, −1 the right, 0 no preference.
    pub side: f64,
    /// Whether a ground point is usable (e.g. in the camera's view).
    pub in_bounds: &'a dyn Fn([f64; 2]) -> bool,
}

/// An obstacle that closes the way, and by how much.
#[derive(Debug, Clone, PartialEq)]
pub struct Blocker {
    /// Its label.
    pub label: String,
    /// How much closer than allowed the best way would come to it, m (the room it lacks).
    pub short_by_m: f64,
    /// The distance from its footprint the robot's centre must keep, m (half width + clearance).
    pub needs_m: f64,
}

fn blockers_text(b: &[Blocker]) -> String {
    if b.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = b.iter().map(|b| format!("the {} ({:.2} m short of the {:.2} m the robot's centre must keep from it)", b.label, b.short_by_m, b.needs_m)).collect();
    format!(": the way is closed by {}", parts.join(" and "))
}

/// Why no path was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The goal is inside an inflated obstacle or out of bounds.
    #[error("the goal ({x_m:.2}, {y_m:.2}) m is {}", match (near, short_by_m) {
        (Some(n), Some(d)) => format!("blocked by the {n} ({d:.2} m too close to it)"),
        (Some(n), None) => format!("blocked by the {n}"),
        _ => "outside the ground the camera sees".to_string(),
    })]
    GoalBlocked {
        /// Goal x, m.
        x_m: f64,
        /// Goal y, m.
        y_m: f64,
        /// The obstacle in the way, if any.
        near: Option<String>,
        /// How much too close to it the goal is, m.
        short_by_m: Option<f64>,
    },
    /// Start and goal are not connected.
    #[error("no collision-free path from ({sx:.2}, {sy:.2}) to ({gx:.2}, {gy:.2}) m{}", blockers_text(blocked_by))]
    NoPath {
        /// Start x.
        sx: f64,
        /// Start y.
        sy: f64,
        /// Goal x.
        gx: f64,
        /// Goal y.
        gy: f64,
        /// What closes the way: along the way that needs the least extra room, every obstacle it
        /// comes closer to than allowed ([`explain_no_path`]).
        blocked_by: Vec<Blocker>,
    },
}

/// A pose at a time: plan frame, s, m, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    /// Time since the start, s.
    pub t: f64,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub yaw: f64,
}

struct Grid<'a> {
    extra: f64,
    x0: f64,
    y0: f64,
    res: f64,
    nx: usize,
    ny: usize,
    blocked: Vec<bool>,
    req: &'a PlanRequest<'a>,
}

impl Grid<'_> {
    fn centre(&self, ix: usize, iy: usize) -> [f64; 2] {
        [self.x0 + (ix as f64 + 0.5) * self.res, self.y0 + (iy as f64 + 0.5) * self.res]
    }
    fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let ix = ((p[0] - self.x0) / self.res).floor();
        let iy = ((p[1] - self.y0) / self.res).floor();
        (ix >= 0.0 && iy >= 0.0 && (ix as usize) < self.nx && (iy as usize) < self.ny).then_some((ix as usize, iy as usize))
    }
    fn free_point(&self, p: [f64; 2]) -> bool {
        point_free_with(self.req, p, self.extra)
    }
    fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / (self.res * 0.5)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let t = k as f64 / n as f64;
            self.free_point([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
        })
    }
}

/// Whether the robot's centre may be at `p`: every obstacle at least `half_width + clearance` away
/// and `p` in bounds.
pub fn point_free(req: &PlanRequest<'_>, p: [f64; 2]) -> bool {
    point_free_with(req, p, 0.0)
}

fn point_free_with(req: &PlanRequest<'_>, p: [f64; 2], extra: f64) -> bool {
    (req.in_bounds)(p) && req.obstacles.iter().all(|o| o.footprint.distance(p) >= req.half_width_m + o.clearance_m + extra)
}

/// The obstacle that `p` is deepest inside the required distance of, and by how much, if any.
fn blocking(req: &PlanRequest<'_>, p: [f64; 2]) -> Option<(String, f64)> {
    req.obstacles
        .iter()
        .map(|o| (o, req.half_width_m + o.clearance_m - o.footprint.distance(p)))
        .filter(|(_, short)| *short > 0.0)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(o, short)| (o.label.clone(), short))
}

#[derive(PartialEq)]
struct Open(f64, usize);
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

/// How much longer than the way with the exact inflation the way with the search margin may be.
const DETOUR_RATIO: f64 = 1.25;

fn polyline_length(p: &[[f64; 2]]) -> f64 {
    polyline::length(p.iter().map(|q| (q[0], q[1])))
}

fn grid<'a>(req: &'a PlanRequest<'a>, cfg: &PlannerConfig) -> Grid<'a> {
    let (s, g) = (req.start, req.goal);
    let mut lo = [s[0].min(g[0]), s[1].min(g[1])];
    let mut hi = [s[0].max(g[0]), s[1].max(g[1])];
    for o in req.obstacles {
        let c = o.footprint.centre();
        lo = [lo[0].min(c[0]), lo[1].min(c[1])];
        hi = [hi[0].max(c[0]), hi[1].max(c[1])];
    }
    let res = cfg.resolution_m;
    let (x0, y0) = (lo[0] - cfg.margin_m, lo[1] - cfg.margin_m);
    let nx = (((hi[0] - lo[0]) + 2.0 * cfg.margin_m) / res).ceil() as usize + 1;
    let ny = (((hi[1] - lo[1]) + 2.0 * cfg.margin_m) / res).ceil() as usize + 1;
    Grid { extra: 0.0, x0, y0, res, nx, ny, blocked: vec![false; nx * ny], req }
}

/// The raw grid way from `req.start` to `req.goal` (string-pulled, not smoothed), or why not.
fn search_way(req: &PlanRequest<'_>, cfg: &PlannerConfig) -> Result<Vec<[f64; 2]>, PlanError> {
    let (s, g) = (req.start, req.goal);
    if !point_free(req, g) {
        let b = blocking(req, g);
        return Err(PlanError::GoalBlocked { x_m: g[0], y_m: g[1], short_by_m: b.as_ref().map(|b| b.1), near: b.map(|b| b.0) });
    }
    // Search with the extra margin and with the exact inflation: the roomier way unless it is a
    // detour (longer than DETOUR_RATIO times the tight way), the tight way if the margin closes it.
    let mut grid = grid(req, cfg);
    let Some(tight) = search(&mut grid, s, g, cfg.side_penalty) else {
        return Err(PlanError::NoPath { sx: s[0], sy: s[1], gx: g[0], gy: g[1], blocked_by: explain_no_path(req, cfg) });
    };
    grid.extra = cfg.search_margin_m;
    let raw = match search(&mut grid, s, g, cfg.side_penalty) {
        Some(roomy) if polyline_length(&roomy) <= DETOUR_RATIO * polyline_length(&tight) => roomy,
        _ => {
            grid.extra = 0.0;
            tight
        }
    };
    // String pulling: keep a point only when the straight segment past it would collide.
    let mut pulled = vec![raw[0]];
    let mut k = 0;
    while k + 1 < raw.len() {
        let mut far = k + 1;
        for j in (k + 1..raw.len()).rev() {
            if grid.segment_free(raw[k], raw[j]) || j == k + 1 {
                far = j;
                break;
            }
        }
        pulled.push(raw[far]);
        k = far;
    }
    Ok(pulled)
}

/// Chaikin corner cutting of `path`, corner by corner, each cut kept only if the curve stays
/// collision-free against the exact inflation of `req`; the ends stay where they are.
pub fn smooth(req: &PlanRequest<'_>, path: Vec<[f64; 2]>, cfg: &PlannerConfig) -> Vec<[f64; 2]> {
    let grid = grid(req, cfg);
    let mut path = path;
    for _ in 0..cfg.smoothing_rounds {
        if path.len() < 3 {
            break;
        }
        let mut next = vec![path[0]];
        for i in 1..path.len() - 1 {
            let (a, b, c) = (path[i - 1], path[i], path[i + 1]);
            // The two cut points, a quarter of each side away from the corner (Chaikin).
            let p = [0.75 * b[0] + 0.25 * a[0], 0.75 * b[1] + 0.25 * a[1]];
            let q = [0.75 * b[0] + 0.25 * c[0], 0.75 * b[1] + 0.25 * c[1]];
            let prev = *next.last().unwrap_or(&a);
            if grid.segment_free(prev, p) && grid.segment_free(p, q) && grid.segment_free(q, c) {
                next.push(p);
                next.push(q);
            } else {
                next.push(b);
            }
        }
        next.push(path[path.len() - 1]);
        next.dedup();
        path = next;
    }
    path
}

/// Whether the straight segment `a`–`b` keeps every obstacle's required distance (sampled every
/// 2 cm) and stays in bounds.
pub fn segment_free(req: &PlanRequest<'_>, a: [f64; 2], b: [f64; 2]) -> bool {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (len / 0.02).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        point_free(req, [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
    })
}

/// Plan a smoothed collision-free polyline from `req.start` to `req.goal` (both included).
pub fn plan(req: &PlanRequest<'_>, cfg: &PlannerConfig) -> Result<Vec<[f64; 2]>, PlanError> {
    let pulled = search_way(req, cfg)?;
    Ok(smooth(req, pulled, cfg))
}

/// The raw way (not smoothed) from `req.start` to `req.goal`, for callers that join ways before
/// smoothing them once ([`smooth`]).
pub fn way(req: &PlanRequest<'_>, cfg: &PlannerConfig) -> Result<Vec<[f64; 2]>, PlanError> {
    search_way(req, cfg)
}

/// What closes the way from `req.start` to `req.goal`: the largest fraction of every obstacle's
/// required distance for which a way exists (bisection), and along that way each obstacle it comes
/// closer to than the full distance, with the room it lacks; the worst first.
pub fn explain_no_path(req: &PlanRequest<'_>, cfg: &PlannerConfig) -> Vec<Blocker> {
    let shrunk = |alpha: f64| -> Vec<Obstacle> {
        req.obstacles.iter().map(|o| Obstacle { clearance_m: alpha * o.clearance_m, ..o.clone() }).collect()
    };
    let try_alpha = |alpha: f64| -> Option<Vec<[f64; 2]>> {
        let obstacles = shrunk(alpha);
        let r = PlanRequest { obstacles: &obstacles, half_width_m: req.half_width_m * alpha, ..*req };
        let mut g = grid(&r, cfg);
        search(&mut g, r.start, r.goal, 0.0)
    };
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut way = try_alpha(0.0);
    if way.is_none() {
        return Vec::new(); // closed even with no room at all (out of view)
    }
    for _ in 0..7 {
        let mid = (lo + hi) / 2.0;
        match try_alpha(mid) {
            Some(w) => {
                lo = mid;
                way = Some(w);
            }
            None => hi = mid,
        }
    }
    let way = way.unwrap_or_default();
    let mut out: Vec<Blocker> = req
        .obstacles
        .iter()
        .filter_map(|o| {
            let needs = req.half_width_m + o.clearance_m;
            let closest = way.iter().map(|p| o.footprint.distance(*p)).fold(f64::INFINITY, f64::min);
            (closest < needs - 0.01).then(|| Blocker { label: o.label.clone(), short_by_m: needs - closest.max(0.0), needs_m: needs })
        })
        .collect();
    out.sort_by(|a, b| b.short_by_m.total_cmp(&a.short_by_m));
    out.truncate(3);
    out
}

/// A* over the grid's free cells; the cell centres from start to goal (ends replaced by `s`, `g`).
fn search(grid: &mut Grid<'_>, s: [f64; 2], g: [f64; 2], side_penalty: f64) -> Option<Vec<[f64; 2]>> {
    let (nx, ny, req) = (grid.nx, grid.ny, grid.req);
    let res = grid.res;
    for iy in 0..ny {
        for ix in 0..nx {
            let p = grid.centre(ix, iy);
            grid.blocked[iy * nx + ix] = !grid.free_point(p);
        }
    }
    let (sc, gc) = (grid.cell(s)?, grid.cell(g)?);
    // The start may sit inside an inflation (a robot parked close to something): free its cell.
    grid.blocked[sc.1 * nx + sc.0] = false;
    grid.blocked[gc.1 * nx + gc.0] = false;
    let (ux, uy) = {
        let d = (g[0] - s[0]).hypot(g[1] - s[1]).max(1e-9);
        ((g[0] - s[0]) / d, (g[1] - s[1]) / d)
    };
    let idx = |c: (usize, usize)| c.1 * nx + c.0;
    let mut cost = vec![f64::INFINITY; nx * ny];
    let mut parent = vec![usize::MAX; nx * ny];
    let mut heap = BinaryHeap::new();
    cost[idx(sc)] = 0.0;
    let h = |i: usize| {
        let p = grid.centre(i % nx, i / nx);
        (p[0] - g[0]).hypot(p[1] - g[1])
    };
    heap.push(Open(h(idx(sc)), idx(sc)));
    let goal_i = idx(gc);
    while let Some(Open(_, i)) = heap.pop() {
        if i == goal_i {
            break;
        }
        let (ix, iy) = (i % nx, i / nx);
        for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
            let (jx, jy) = (ix as i64 + dx, iy as i64 + dy);
            if jx < 0 || jy < 0 || jx >= nx as i64 || jy >= ny as i64 {
                continue;
            }
            let j = jy as usize * nx + jx as usize;
            if grid.blocked[j] {
                continue;
            }
            let step = res * ((dx * dx + dy * dy) as f64).sqrt();
            let p = grid.centre(jx as usize, jy as usize);
            let lateral = -(p[0] - s[0]) * uy + (p[1] - s[1]) * ux;
            let wrong_side = (-req.side * lateral).max(0.0);
            let c = cost[i] + step * (1.0 + side_penalty * wrong_side);
            if c < cost[j] {
                cost[j] = c;
                parent[j] = i;
                heap.push(Open(c + h(j), j));
            }
        }
    }
    if !cost[goal_i].is_finite() {
        return None;
    }
    let mut cells = vec![goal_i];
    while let Some(&last) = cells.last() {
        if last == idx(sc) {
            break;
        }
        let p = parent[last];
        if p == usize::MAX {
            return None;
        }
        cells.push(p);
    }
    cells.reverse();
    let mut raw: Vec<[f64; 2]> = cells.iter().map(|&i| grid.centre(i % nx, i / nx)).collect();
    raw[0] = s;
    if let Some(last) = raw.last_mut() {
        *last = g;
    }
    Some(raw)
}


/// Time (s) and angle-at-time of a rest-to-rest turn by `delta` (rad) with trapezoidal ramps.
fn turn_profile(delta: f64, w_max: f64, alpha: f64) -> (f64, impl Fn(f64) -> f64) {
    let d = delta.abs();
    let t_ramp = w_max / alpha;
    let (t_total, w_peak, t_acc) = if d >= w_max * t_ramp {
        (t_ramp * 2.0 + (d - w_max * t_ramp) / w_max, w_max, t_ramp)
    } else {
        let ta = (d / alpha).sqrt();
        (2.0 * ta, alpha * ta, ta)
    };
    let sign = delta.signum();
    let f = move |t: f64| {
        let t = t.clamp(0.0, t_total);
        let a = if t < t_acc {
            0.5 * alpha * t * t
        } else if t <= t_total - t_acc {
            0.5 * alpha * t_acc * t_acc + w_peak * (t - t_acc)
        } else {
            let tr = t_total - t;
            d - 0.5 * alpha * tr * tr
        };
        sign * a
    };
    (t_total, f)
}

/// One phase of a trajectory: time since its start (s) → (x, y, yaw).
type Segment = Box<dyn Fn(f64) -> (f64, f64, f64)>;

/// Time a path within the robot's limits (using `fraction` of each limit for margin), sampled
/// every `dt_s`: turn in place to the first heading, follow the path along its tangent at up to
/// `speed_m_s`, turn in place to `final_yaw` (if given). Ends at rest. Over 120 lines: the three
/// phases share the sampling clock and the limits; split when it next grows.
pub fn time_parametrize(
    path: &[[f64; 2]],
    start_yaw: f64,
    final_yaw: Option<f64>,
    speed_m_s: f64,
    limits: &Limits,
    fraction: f64,
    dt_s: f64,
) -> Vec<TimedPose> {
    let w_max = limits.max_angular_rad_s * fraction;
    let alpha = limits.max_angular_accel_rad_s2 * fraction;
    let acc = limits.max_accel_m_s2 * fraction;
    let dec = limits.max_decel_m_s2 * fraction;
    let v_cruise = speed_m_s.min(limits.max_linear_m_s * fraction);
    // Dense resampling of the path (2 cm) with tangent headings.
    let mut pts: Vec<[f64; 2]> = Vec::new();
    for w in path.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / 0.02).ceil().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            pts.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    if let Some(&last) = path.last() {
        pts.push(last);
    }
    let mut segments: Vec<Segment> = Vec::new();
    let mut durations = Vec::new();
    let mut yaw = start_yaw;
    if pts.len() >= 2 {
        let n = pts.len();
        let mut s = vec![0.0; n];
        for i in 1..n {
            s[i] = s[i - 1] + (pts[i][0] - pts[i - 1][0]).hypot(pts[i][1] - pts[i - 1][1]);
        }
        // Headings (central differences over ±3 samples, unwrapped) and curvature.
        let mut head = vec![0.0; n];
        for i in 0..n {
            let (a, b) = (pts[i.saturating_sub(3)], pts[(i + 3).min(n - 1)]);
            head[i] = (b[1] - a[1]).atan2(b[0] - a[0]);
            if i > 0 {
                head[i] = head[i - 1] + wrap(head[i] - head[i - 1]);
            }
        }
        let first = head[0];
        let d0 = wrap(first - yaw);
        if d0.abs() > 1e-3 {
            let (t, f) = turn_profile(d0, w_max, alpha);
            let (x, y, y0) = (pts[0][0], pts[0][1], yaw);
            segments.push(Box::new(move |tt| (x, y, y0 + f(tt))));
            durations.push(t);
        }
        let mut v = vec![v_cruise; n];
        for (i, vi) in v.iter_mut().enumerate() {
            let (a, b) = (i.saturating_sub(3), (i + 3).min(n - 1));
            let ds = s[b] - s[a];
            let k = if ds > 1e-9 { (head[b] - head[a]).abs() / ds } else { 0.0 };
            if k > 1e-9 {
                *vi = vi.min(w_max / k);
            }
        }
        v[0] = 0.0;
        v[n - 1] = 0.0;
        for i in 1..n {
            let ds = s[i] - s[i - 1];
            v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * acc * ds).sqrt());
        }
        for i in (0..n - 1).rev() {
            let ds = s[i + 1] - s[i];
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * dec * ds).sqrt());
        }
        // Time at each sample (trapezoid rule on 1/v with the average speed per step).
        let mut t = vec![0.0; n];
        for i in 1..n {
            let vm = ((v[i] + v[i - 1]) / 2.0).max(1e-3);
            // Never faster than the angular limit, whatever the curvature estimate said.
            t[i] = t[i - 1] + ((s[i] - s[i - 1]) / vm).max((head[i] - head[i - 1]).abs() / w_max);
        }
        let total = t[n - 1];
        let follow = move |tt: f64| {
            let tt = tt.clamp(0.0, total);
            let i = t.partition_point(|&x| x <= tt).clamp(1, n - 1);
            let span = (t[i] - t[i - 1]).max(1e-12);
            let u = ((tt - t[i - 1]) / span).clamp(0.0, 1.0);
            (
                pts[i - 1][0] + u * (pts[i][0] - pts[i - 1][0]),
                pts[i - 1][1] + u * (pts[i][1] - pts[i - 1][1]),
                head[i - 1] + u * (head[i] - head[i - 1]),
            )
        };
        let end = follow(total);
        segments.push(Box::new(follow));
        durations.push(total);
        yaw = end.2;
        if let Some(fy) = final_yaw {
            let d1 = wrap(fy - yaw);
            if d1.abs() > 1e-3 {
                let (t, f) = turn_profile(d1, w_max, alpha);
                let (x, y, y0) = (end.0, end.1, yaw);
                segments.push(Box::new(move |tt| (x, y, y0 + f(tt))));
                durations.push(t);
            }
        }
    }
    let total: f64 = durations.iter().sum();
    let n = (total / dt_s).ceil() as usize + 1;
    let start = path.first().copied().unwrap_or([0.0, 0.0]);
    (0..n)
        .map(|k| {
            let t = k as f64 * dt_s;
            let mut rem = t;
            let mut pose = (start[0], start[1], start_yaw);
            for (seg, &d) in segments.iter().zip(&durations) {
                pose = seg(rem.min(d));
                if rem <= d {
                    break;
                }
                rem -= d;
            }
            TimedPose { t, x: pose.0, y: pose.1, yaw: wrap(pose.2) }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            max_linear_m_s: 1.0,
            max_angular_rad_s: 2.0,
            max_accel_m_s2: 0.8,
            max_decel_m_s2: 1.5,
            max_angular_accel_rad_s2: 3.0,
            max_lateral_m_s: None,
        }
    }

    #[test]
    fn goes_around_a_disc_with_clearance_and_prefers_the_asked_side() {
        let obstacles = [Obstacle { footprint: ObstacleShape::Disc { centre: [2.0, 0.0], radius_m: 0.3 }, clearance_m: 0.1, label: "disc".into() }];
        let all = |_: [f64; 2]| true;
        for side in [1.0, -1.0] {
            let req = PlanRequest { start: [0.0, 0.0], goal: [4.0, 0.0], obstacles: &obstacles, half_width_m: 0.2, side, in_bounds: &all };
            let path = plan(&req, &PlannerConfig::default()).unwrap();
            assert_eq!(path[0], [0.0, 0.0]);
            assert_eq!(*path.last().unwrap(), [4.0, 0.0]);
            let traj = time_parametrize(&path, 0.0, Some(0.0), 0.5, &limits(), 0.9, 1.0 / 16.0);
            let mut max_side: f64 = 0.0;
            for p in &traj {
                assert!(obstacles[0].footprint.distance([p.x, p.y]) >= 0.2 + 0.1 - 1e-6, "{p:?}");
                max_side = if side > 0.0 { max_side.max(p.y) } else { max_side.min(p.y) };
            }
            assert!(max_side * side > 0.5, "passed on the wrong side ({max_side})");
            for w in traj.windows(2) {
                let v = (w[1].x - w[0].x).hypot(w[1].y - w[0].y) / (w[1].t - w[0].t);
                let om = wrap(w[1].yaw - w[0].yaw).abs() / (w[1].t - w[0].t);
                assert!(v <= 0.5 + 1e-6 && om <= 2.0, "{v} {om}");
            }
            let last = traj.last().unwrap();
            assert!((last.x - 4.0).abs() < 1e-9 && last.yaw.abs() < 1e-6);
        }
    }

    #[test]
    fn takes_a_narrow_gap_rather_than_a_long_way_round_that_keeps_the_search_margin() {
        // Two walls leave a 0.1 m corridor for the robot's centre: open with the exact
        // inflation, closed by the search margin, whose way round the walls is 1.6x as long.
        let wall = |y: f64| Obstacle { footprint: ObstacleShape::Rect { centre: [2.0, y], half_depth_m: 0.1, half_width_m: 1.0, yaw_rad: 0.0 }, clearance_m: 0.0, label: "wall".into() };
        let obstacles = [wall(1.25), wall(-1.25)];
        let all = |_: [f64; 2]| true;
        let req = PlanRequest { start: [0.0, 0.0], goal: [4.0, 0.0], obstacles: &obstacles, half_width_m: 0.2, side: 0.0, in_bounds: &all };
        let path = plan(&req, &PlannerConfig { margin_m: 2.0, ..PlannerConfig::default() }).unwrap();
        let widest = path.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
        assert!(widest < 0.05 + 1e-9, "went the long way round (|y| up to {widest:.2} m): {path:?}");
        assert!(polyline_length(&path) < 4.01);
    }

    #[test]
    fn blocked_goals_and_walls_are_reported() {
        let obstacles = [Obstacle { footprint: ObstacleShape::Rect { centre: [2.0, 0.0], half_depth_m: 0.1, half_width_m: 5.0, yaw_rad: 0.0 }, clearance_m: 0.0, label: "wall".into() }];
        let all = |_: [f64; 2]| true;
        let req = PlanRequest { start: [0.0, 0.0], goal: [4.0, 0.0], obstacles: &obstacles, half_width_m: 0.2, side: 0.0, in_bounds: &all };
        let err = plan(&req, &PlannerConfig { margin_m: 0.5, ..PlannerConfig::default() }).unwrap_err();
        assert!(matches!(err, PlanError::NoPath { .. }), "{err}");
        let req = PlanRequest { goal: [2.05, 0.0], ..req };
        let err = plan(&req, &PlannerConfig::default()).unwrap_err();
        assert!(matches!(&err, PlanError::GoalBlocked { near: Some(n), short_by_m: Some(d), .. } if n == "wall" && (d - 0.25).abs() < 1e-9), "{err:?}");
        assert_eq!(err.to_string(), "the goal (2.05, 0.00) m is blocked by the wall (0.25 m too close to it)");
    }

    #[test]
    fn a_closed_gap_names_the_objects_that_close_it_and_by_how_much() {
        // Two discs 0.5 m apart (edge to edge) across the way, the robot 0.6 m wide with 0.05 m
        // clearance: the gap lacks 0.6 + 0.1 - 0.5 = 0.2 m, 0.1 m on each side; a wall closes the rest.
        let disc = |y: f64, l: &str| Obstacle { footprint: ObstacleShape::Disc { centre: [2.0, y], radius_m: 0.2 }, clearance_m: 0.05, label: l.into() };
        let wall = |y: f64| Obstacle { footprint: ObstacleShape::Rect { centre: [2.0, y], half_depth_m: 0.1, half_width_m: 2.0, yaw_rad: 0.0 }, clearance_m: 0.0, label: "wall".into() };
        let obstacles = [disc(0.45, "green cylinder"), disc(-0.45, "blue cylinder"), wall(2.65 + 0.2), wall(-2.65 - 0.2)];
        let all = |_: [f64; 2]| true;
        let req = PlanRequest { start: [0.0, 0.0], goal: [4.0, 0.0], obstacles: &obstacles, half_width_m: 0.3, side: 0.0, in_bounds: &all };
        let err = plan(&req, &PlannerConfig::default()).unwrap_err();
        let PlanError::NoPath { blocked_by, .. } = &err else { panic!("{err}") };
        let names: Vec<&str> = blocked_by.iter().map(|b| b.label.as_str()).collect();
        assert!(names.contains(&"green cylinder") && names.contains(&"blue cylinder"), "{err}");
        for b in blocked_by.iter().filter(|b| b.label.ends_with("cylinder")) {
            assert!((b.short_by_m - 0.1).abs() < 0.03 && (b.needs_m - 0.35).abs() < 1e-9, "{err}");
        }
        assert!(err.to_string().contains("the way is closed by the"), "{err}");
    }
}
