//! Checks on a dream before its plan can be sent: is the robot tracked through the clip, could
//! this robot move like that, does the scene hold still, and does the path do what was asked?
//!
//! * In: [`Evidence`] — what the extraction measured in every frame (the smoothed trajectory in
//!   the plan frame: m, s, rad; the raw measurement; whether the box was detected; the pose fit's
//!   residual and the detected-to-predicted box-size ratio; the camera-motion fit), the robot's
//!   [`Limits`] and half width, and optionally the goal region and the objects' footprints (plan
//!   frame, m). [`Thresholds`] states every bound and its margin.
//! * Out: a [`Verification`]: one [`Check`] per rule with its figure, its threshold and a pass or
//!   fail, and the verdict (every check passes). Checks whose evidence is missing (no goal given,
//!   no objects known) are left out, not passed silently.
//!
//! Pure: no I/O, no clock. The pipeline builds the [`Evidence`] from its own outputs, so the
//! checks run on any video — built-in, Cosmos, or a file.

use serde::Serialize;

pub mod judge;

/// What was measured in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameEvidence {
    /// Time, s.
    pub t_s: f64,
    /// Smoothed position, m (plan frame).
    pub x_m: f64,
    /// Smoothed position, m (plan frame).
    pub y_m: f64,
    /// Smoothed heading, rad.
    pub yaw_rad: f64,
    /// The raw ground measurement of this frame, m, if there was one.
    pub measured_xy_m: Option<(f64, f64)>,
    /// Whether the detector found the robot in this frame (not bridged, not missing).
    pub detected: bool,
    /// Whether this frame's measurement was used by the trajectory (detected, its pose fit
    /// accepted, not an outlier of the filter).
    pub measured: bool,
    /// The pose fit's edge RMS, px.
    pub fit_rms_px: Option<f64>,
    /// The detected box's diagonal, px (the residual's bound grows with the robot's image size).
    pub box_diag_px: Option<f64>,
    /// The detected box's height over the height of the robot's body box projected at the
    /// fitted pose (1 for a robot of the robot file's size).
    pub size_ratio: Option<f64>,
    /// Whether the camera-motion fit held in this frame (tracked, or the reference frame; a
    /// scene too bare to show motion counts as holding).
    pub camera_held: bool,
    /// The camera-motion fit's reprojection RMS, px, when it tracked this frame.
    pub camera_rms_px: Option<f64>,
}

/// The robot's limits (the robot file's `[limits]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// m/s.
    pub max_linear_m_s: f64,
    /// rad/s.
    pub max_angular_rad_s: f64,
    /// m/s².
    pub max_accel_m_s2: f64,
}

/// Where the path must end, plan frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GoalRegion {
    /// m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// m.
    pub radius_m: f64,
}

/// An object's footprint on the ground, plan frame, m.
#[derive(Debug, Clone, PartialEq)]
pub enum Footprint {
    /// A circle.
    Circle {
        /// Name, for messages.
        name: String,
        /// Centre x, m.
        x_m: f64,
        /// Centre y, m.
        y_m: f64,
        /// Radius, m.
        radius_m: f64,
    },
    /// A convex polygon (corners in order).
    Polygon {
        /// Name, for messages.
        name: String,
        /// Corners, m.
        corners: Vec<(f64, f64)>,
    },
}

impl Footprint {
    /// The object's name.
    pub fn name(&self) -> &str {
        match self {
            Self::Circle { name, .. } | Self::Polygon { name, .. } => name,
        }
    }

    /// Signed distance from a point to the footprint's boundary, m (negative inside).
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        match self {
            Self::Circle { x_m, y_m, radius_m, .. } => (x - x_m).hypot(y - y_m) - radius_m,
            Self::Polygon { corners, .. } => polygon_signed_distance(corners, x, y),
        }
    }
}

fn polygon_signed_distance(corners: &[(f64, f64)], x: f64, y: f64) -> f64 {
    let n = corners.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let mut best = f64::INFINITY;
    let mut inside = false;
    for i in 0..n {
        let (ax, ay) = corners[i];
        let (bx, by) = corners[(i + 1) % n];
        let (dx, dy) = (bx - ax, by - ay);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 { (((x - ax) * dx + (y - ay) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
        best = best.min((x - ax - t * dx).hypot(y - ay - t * dy));
        if (ay > y) != (by > y) && x < ax + (y - ay) * dx / dy {
            inside = !inside;
        }
    }
    if inside { -best } else { best }
}

/// Every bound the checks use. The defaults are stated in the field docs; they are margins
/// around what a real robot and a faithful video do, not figures fitted to any one video.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Thresholds {
    /// Smallest fraction of frames with the robot detected (default 0.6).
    pub min_detected_fraction: f64,
    /// Longest run of frames without a detection, s (default 1.0 s).
    pub max_gap_s: f64,
    /// Largest 90th-percentile pose-fit residual, px: at least this (default 12 px) …
    pub max_fit_rms_p90_px: f64,
    /// … or this fraction of the median detected box diagonal when the robot file has an
    /// outline (default 0.05) …
    pub max_fit_rms_fraction_outline: f64,
    /// … or this fraction when it has only a body box (default 0.10: a tape-measured box is not
    /// the robot's silhouette, and the mismatch grows with the robot's size in the image; set
    /// from the unseen-style clip set of #25, 4–10 % there for real-size robots, so those clips
    /// are not held out for this bound).
    pub max_fit_rms_fraction_box: f64,
    /// Speed, yaw rate and acceleration may exceed the robot's limits by this factor (default
    /// 1.5: the extraction is noisy, and the speed profile caps the plan to the limits anyway).
    pub limit_margin: f64,
    /// Acceleration is differentiated twice from a noisy track: its own, larger factor (default 3).
    pub accel_margin: f64,
    /// The window the speed, yaw rate and acceleration are measured over, s (default 0.5 s).
    pub rate_window_s: f64,
    /// The yaw rate is judged only over windows in which the robot moved at least this far, m
    /// (default 0.10 m): the heading judged is the direction it travels, which a robot at rest
    /// or turning in place does not show (its measured position wanders by a few cm as its
    /// outline turns, and the direction of that wander is noise, not a heading).
    pub yaw_min_travel_m: f64,
    /// The direction of travel at a frame is the chord over this much path centred on it, m
    /// (default 0.3 m): long enough that a legged robot's gait sway (a few cm, about one sway
    /// per stride) averages out, short enough that a real spin shows — on a circle the chord
    /// turns as fast as the tangent. Where the chord is under half that path (wander back and
    /// forth) there is no direction of travel.
    pub heading_arc_m: f64,
    /// A lasting jump — between the medians of the [`TELEPORT_WINDOW`] raw measurements before a
    /// frame and of that frame's and the next ones — beyond `max(teleport_speed_factor ×
    /// max_linear_m_s × Δt, teleport_min_m)`, Δt between the windows' middle frames, is a
    /// teleport (defaults 3 and 0.25 m). One wild measurement moves neither median.
    pub teleport_speed_factor: f64,
    /// See `teleport_speed_factor`, m.
    pub teleport_min_m: f64,
    /// Largest spread of the apparent size along the clip: the ratio of the 90th to the 10th
    /// percentile of the size ratio (default 1.35); and its median must lie within
    /// `1 / max_size_median_error ..= max_size_median_error` (default 1.5).
    pub max_size_spread: f64,
    /// See `max_size_spread`.
    pub max_size_median_error: f64,
    /// Smallest fraction of frames in which the camera-motion fit held (default 0.8).
    pub min_camera_held_fraction: f64,
    /// Largest median camera-motion reprojection RMS, px (default 3 px).
    pub max_camera_rms_px: f64,
    /// At rest at the end: the mean speed over the last `rate_window_s` at most
    /// `max(rest_speed_fraction × max_linear_m_s, rest_speed_min_m_s)` (defaults 0.15 and 0.05 m/s).
    pub rest_speed_fraction: f64,
    /// See `rest_speed_fraction`, m/s.
    pub rest_speed_min_m_s: f64,
    /// The robot's centre may come this close to an object's footprint, in units of its half
    /// width (default 0.5: the body overlaps the footprint by at most half its width before
    /// it counts as driving through it; the recovered centre is uncertain by a few cm).
    pub min_clearance_half_widths: f64,
    /// A known object (from the task's grounding) may appear this far from where the photo shows
    /// it in the clip's last frame, m (default 0.25 m: the objects' ground positions from
    /// segmentation are good to a few cm; a world model that moves or melts an object moves it
    /// further).
    pub max_object_shift_m: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            min_detected_fraction: 0.6,
            max_gap_s: 1.0,
            max_fit_rms_p90_px: 12.0,
            max_fit_rms_fraction_outline: 0.05,
            max_fit_rms_fraction_box: 0.10,
            limit_margin: 1.5,
            accel_margin: 3.0,
            rate_window_s: 0.5,
            yaw_min_travel_m: 0.10,
            heading_arc_m: 0.3,
            teleport_speed_factor: 3.0,
            teleport_min_m: 0.25,
            max_size_spread: 1.35,
            max_size_median_error: 1.5,
            min_camera_held_fraction: 0.8,
            max_camera_rms_px: 3.0,
            rest_speed_fraction: 0.15,
            rest_speed_min_m_s: 0.05,
            min_clearance_half_widths: 0.5,
            max_object_shift_m: 0.25,
        }
    }
}

/// What a run expects of its video, beside the robot file: the goal region and the objects'
/// footprints when the task or the user gives them, and the bounds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Expectation {
    /// Where the path must end.
    pub goal: Option<GoalRegion>,
    /// The objects on the ground.
    pub obstacles: Vec<Footprint>,
    /// Whether the robot must be at rest at the end (a dream of a task, or a video with an
    /// expected goal: a clip that ends mid-motion did not finish the action).
    pub require_rest: bool,
    /// The objects the photo shows (colour and ground position), to find again in the clip.
    pub objects: Vec<KnownObject>,
    /// The bounds.
    pub thresholds: Thresholds,
}

/// An object the scene photo shows, plan frame.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownObject {
    /// Its label, e.g. "blue box".
    pub name: String,
    /// Its colour name, e.g. "blue".
    pub colour: String,
    /// Ground position, m.
    pub x_m: f64,
    /// Ground position, m.
    pub y_m: f64,
}

/// Where a known object was found again in the clip's last frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectEvidence {
    /// Its label.
    pub name: String,
    /// Distance from where the photo shows it to the nearest object of its colour found in the
    /// last frame, m; `None`: no object of its colour was found there.
    pub shift_m: Option<f64>,
    /// It cannot be seen in the last frame (out of view, or behind the robot): not judged.
    pub hidden: bool,
}

/// Everything the checks look at.
#[derive(Debug, Clone)]
pub struct Evidence<'a> {
    /// One entry per frame, in order.
    pub frames: &'a [FrameEvidence],
    /// The robot's limits.
    pub limits: Limits,
    /// Half the robot's body width, m.
    pub half_width_m: f64,
    /// Where the path must end, if known.
    pub goal: Option<GoalRegion>,
    /// The objects on the ground, if known.
    pub obstacles: &'a [Footprint],
    /// Whether to check that the robot is at rest at the end.
    pub require_rest: bool,
    /// The known objects found again in the last frame (empty: not checked).
    pub objects: &'a [ObjectEvidence],
    /// Whether the pose fit used the robot's outline (else its body box only).
    pub has_outline: bool,
}

/// Which rule a check applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckKind {
    /// The robot is detected in enough frames.
    Coverage,
    /// No long run of frames without the robot.
    LongestGap,
    /// The pose fit explains the boxes.
    FitResidual,
    /// Speed within the robot's limit.
    Speed,
    /// Yaw rate within the robot's limit.
    YawRate,
    /// Acceleration within the robot's limit.
    Acceleration,
    /// No jump between frames.
    Teleport,
    /// The robot keeps its size along the clip.
    ApparentSize,
    /// The camera-motion fit explains the background.
    SceneStill,
    /// The path ends in the goal region.
    EndsAtGoal,
    /// The robot is at rest at the end.
    AtRest,
    /// The path does not run through an object.
    NoCollision,
    /// The objects stay where the photo shows them.
    StaticObjects,
    /// The optional VLM judge ([`judge`]) says the video shows the command carried out.
    Judge,
}

/// One check's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// The rule.
    pub check: CheckKind,
    /// What was measured.
    pub figure: f64,
    /// The bound it was held to.
    pub threshold: f64,
    /// The unit of both.
    pub unit: &'static str,
    /// Whether it passed.
    pub passed: bool,
    /// In words: what was measured, where, and the bound.
    pub detail: String,
}

/// All checks and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    /// Whether every check passed.
    pub passed: bool,
    /// The checks, in the order of [`CheckKind`].
    pub checks: Vec<Check>,
    /// The bounds used.
    pub thresholds: Thresholds,
}

impl Verification {
    /// Adds a check (e.g. the judge's) and updates the verdict.
    pub fn add(&mut self, c: Check) {
        self.checks.push(c);
        self.passed = self.checks.iter().all(|c| c.passed);
    }

    /// The judge's check: its verdict, or a failure naming why there is none (a dream nobody
    /// could judge is not accepted when a judge was asked for).
    pub fn judge_check(judge: &str, result: Result<judge::JudgeVerdict, judge::JudgeError>) -> Check {
        match result {
            Ok(v) => check(
                CheckKind::Judge,
                if v.passed { 1.0 } else { 0.0 },
                1.0,
                "verdict",
                v.passed,
                format!("the VLM judge {judge} says the video {} the command: {}", if v.passed { "shows" } else { "does not show" }, v.reason),
            ),
            Err(e) => check(CheckKind::Judge, 0.0, 1.0, "verdict", false, format!("the VLM judge {judge} gave no verdict: {e}")),
        }
    }

    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }

    /// One line: "accepted (12 checks)" or the failed checks' details.
    pub fn summary(&self) -> String {
        if self.passed {
            format!("accepted ({} checks passed)", self.checks.len())
        } else {
            let f: Vec<String> = self.failures().map(|c| c.detail.clone()).collect();
            format!("rejected: {}", f.join("; "))
        }
    }
}

fn check(kind: CheckKind, figure: f64, threshold: f64, unit: &'static str, passed: bool, detail: String) -> Check {
    Check { check: kind, figure, threshold, unit, passed: passed && figure.is_finite(), detail }
}

fn percentile(values: &mut [f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    values.get(i).copied()
}

/// Index of the first frame at or after `t` (frames are in time order).
fn index_at(frames: &[FrameEvidence], t: f64) -> usize {
    frames.partition_point(|f| f.t_s < t)
}

/// Runs every check whose evidence is there.
pub fn verify(e: &Evidence<'_>, th: &Thresholds) -> Verification {
    let f = e.frames;
    let mut checks = Vec::new();
    if f.len() < 2 {
        checks.push(check(CheckKind::Coverage, 0.0, th.min_detected_fraction, "fraction", false, format!("{} frames: too short to check", f.len())));
        return Verification { passed: false, checks, thresholds: *th };
    }
    let dt = ((f[f.len() - 1].t_s - f[0].t_s) / (f.len() - 1) as f64).max(1e-6);

    // Tracked through the clip.
    let detected = f.iter().filter(|x| x.detected).count();
    let frac = detected as f64 / f.len() as f64;
    checks.push(check(
        CheckKind::Coverage,
        frac,
        th.min_detected_fraction,
        "fraction",
        frac >= th.min_detected_fraction,
        format!("robot detected in {detected} of {} frames ({:.0} %, at least {:.0} %)", f.len(), frac * 100.0, th.min_detected_fraction * 100.0),
    ));
    let (mut gap, mut longest, mut longest_end) = (0usize, 0usize, 0usize);
    for (i, x) in f.iter().enumerate() {
        gap = if x.measured { 0 } else { gap + 1 };
        if gap > longest {
            longest = gap;
            longest_end = i;
        }
    }
    let gap_s = longest as f64 * dt;
    checks.push(check(
        CheckKind::LongestGap,
        gap_s,
        th.max_gap_s,
        "s",
        gap_s <= th.max_gap_s,
        if longest == 0 {
            "no frame without the robot".to_string()
        } else {
            {
                let run = &f[longest_end + 1 - longest..=longest_end];
                let seen = run.iter().filter(|x| x.detected).count();
                let why = if seen * 2 > run.len() {
                    format!(" (detected in {seen} of them, but its box did not fit the robot file's body: its size or shape changed)")
                } else {
                    String::new()
                };
                format!(
                    "longest run without a usable measurement of the robot: frames {}..={} ({gap_s:.2} s, at most {:.2} s){why}",
                    longest_end + 1 - longest,
                    longest_end,
                    th.max_gap_s
                )
            }
        },
    ));
    let mut fits: Vec<f64> = f.iter().filter_map(|x| x.fit_rms_px).filter(|v| v.is_finite()).collect();
    if let Some(p90) = percentile(&mut fits, 0.9) {
        let mut diags: Vec<f64> = f.iter().filter(|x| x.detected).filter_map(|x| x.box_diag_px).filter(|v| v.is_finite() && *v > 0.0).collect();
        let (fraction, model) = if e.has_outline { (th.max_fit_rms_fraction_outline, "outline") } else { (th.max_fit_rms_fraction_box, "body box") };
        let (bound, why) = match percentile(&mut diags, 0.5) {
            Some(d) if fraction * d > th.max_fit_rms_p90_px => (fraction * d, format!("{:.0} % of the {d:.0} px box diagonal, the robot file's {model}", fraction * 100.0)),
            _ => (th.max_fit_rms_p90_px, "the floor".to_string()),
        };
        checks.push(check(
            CheckKind::FitResidual,
            p90,
            bound,
            "px",
            p90 <= bound,
            format!("pose-fit residual, 90th percentile {p90:.1} px (at most {bound:.1} px: {why})"),
        ));
    }

    // Physically possible: rates over a window, on the smoothed track.
    let w = ((th.rate_window_s / dt).round() as usize).max(1);
    let travel_heading = travel_headings(f, th.heading_arc_m);
    let (mut vmax, mut vmax_t, mut wmax, mut wmax_t) = (0.0f64, 0.0, 0.0f64, 0.0);
    let (mut yaw_windows, mut yaw_judged) = (0usize, 0usize);
    let mut speeds = Vec::with_capacity(f.len());
    for i in 0..f.len().saturating_sub(w) {
        let (a, b) = (&f[i], &f[i + w]);
        let span = (b.t_s - a.t_s).max(1e-6);
        let travel = (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
        let v = travel / span;
        let yaw = match (travel_heading[i], travel_heading[i + w]) {
            (Some(ha), Some(hb)) => Some(shared_types::geometry::wrap_angle_rad(hb - ha).abs() / span),
            _ => None,
        };
        speeds.push((0.5 * (a.t_s + b.t_s), v));
        if v > vmax {
            (vmax, vmax_t) = (v, a.t_s);
        }
        yaw_windows += 1;
        if let Some(yaw) = yaw
            && travel >= th.yaw_min_travel_m
        {
            yaw_judged += 1;
            if yaw > wmax {
                (wmax, wmax_t) = (yaw, a.t_s);
            }
        }
    }
    let vlim = e.limits.max_linear_m_s * th.limit_margin;
    checks.push(check(
        CheckKind::Speed,
        vmax,
        vlim,
        "m/s",
        vmax <= vlim,
        format!("top speed {vmax:.2} m/s at t = {vmax_t:.2} s (limit {:.2} m/s × {:.1})", e.limits.max_linear_m_s, th.limit_margin),
    ));
    let wlim = e.limits.max_angular_rad_s * th.limit_margin;
    checks.push(check(
        CheckKind::YawRate,
        wmax,
        wlim,
        "rad/s",
        wmax <= wlim,
        format!(
            "top yaw rate {wmax:.2} rad/s at t = {wmax_t:.2} s (limit {:.2} rad/s × {:.1}; over the {yaw_judged} of {yaw_windows} windows in which the robot moved {:.2} m or more)",
            e.limits.max_angular_rad_s, th.limit_margin, th.yaw_min_travel_m
        ),
    ));
    let (mut amax, mut amax_t) = (0.0f64, 0.0);
    for i in 0..speeds.len().saturating_sub(w) {
        let ((ta, va), (tb, vb)) = (speeds[i], speeds[i + w]);
        let a = (vb - va).abs() / (tb - ta).max(1e-6);
        if a > amax {
            (amax, amax_t) = (a, ta);
        }
    }
    let alim = e.limits.max_accel_m_s2 * th.accel_margin;
    checks.push(check(
        CheckKind::Acceleration,
        amax,
        alim,
        "m/s2",
        amax <= alim,
        format!("top acceleration {amax:.2} m/s² at t = {amax_t:.2} s (limit {:.2} m/s² × {:.1})", e.limits.max_accel_m_s2, th.accel_margin),
    ));
    // Teleports: a jump that lasts. The median of the TELEPORT_WINDOW raw measurements before each
    // one against the median of it and the next ones: a robot that jumps stays where it jumped
    // to, while one wild detection (a glitch the filter rejects) moves neither median.
    let raw: Vec<(usize, (f64, f64))> = f.iter().enumerate().filter_map(|(i, x)| x.measured_xy_m.map(|m| (i, m))).collect();
    let mut jump = (0.0f64, 0usize, 0.0f64);
    for k in 1..raw.len() {
        let before = &raw[k.saturating_sub(TELEPORT_WINDOW)..k];
        let after = &raw[k..(k + TELEPORT_WINDOW).min(raw.len())];
        let (b, a) = (median_xy(before), median_xy(after));
        let frames = after[after.len() / 2].0 - before[before.len() / 2].0;
        let d = (a.0 - b.0).hypot(a.1 - b.1);
        let allowed = (th.teleport_speed_factor * e.limits.max_linear_m_s * frames as f64 * dt).max(th.teleport_min_m);
        let excess = d / allowed;
        if excess > jump.0 {
            jump = (excess, raw[k].0, d);
        }
    }
    checks.push(check(
        CheckKind::Teleport,
        jump.0,
        1.0,
        "× allowed jump",
        jump.0 <= 1.0,
        format!(
            "largest lasting jump {:.2} m into frame {} (median of {TELEPORT_WINDOW} measurements on each side; {:.2} × the allowed max(3 × top speed × Δt, {:.2} m))",
            jump.2, jump.1, jump.0, th.teleport_min_m
        ),
    ));
    let mut sizes: Vec<f64> = f.iter().filter(|x| x.detected).filter_map(|x| x.size_ratio).filter(|v| v.is_finite() && *v > 0.0).collect();
    if sizes.len() >= 4 {
        let med = percentile(&mut sizes, 0.5).unwrap_or(1.0);
        let spread = percentile(&mut sizes, 0.9).unwrap_or(1.0) / percentile(&mut sizes, 0.1).unwrap_or(1.0).max(1e-6);
        let med_err = med.max(1.0 / med.max(1e-6));
        let ok = spread <= th.max_size_spread && med_err <= th.max_size_median_error;
        checks.push(check(
            CheckKind::ApparentSize,
            spread,
            th.max_size_spread,
            "ratio",
            ok,
            format!(
                "apparent size against the body box: median {med:.2} (within 1/{m:.2}..{m:.2}), 90th/10th percentile {spread:.2} (at most {:.2})",
                th.max_size_spread,
                m = th.max_size_median_error
            ),
        ));
    }

    // The scene holds still.
    let held = f.iter().filter(|x| x.camera_held).count() as f64 / f.len() as f64;
    let mut rms: Vec<f64> = f.iter().filter_map(|x| x.camera_rms_px).filter(|v| v.is_finite() && *v > 0.0).collect();
    let med_rms = percentile(&mut rms, 0.5).unwrap_or(0.0);
    checks.push(check(
        CheckKind::SceneStill,
        held,
        th.min_camera_held_fraction,
        "fraction",
        held >= th.min_camera_held_fraction && med_rms <= th.max_camera_rms_px,
        format!(
            "camera-motion fit held in {:.0} % of frames (at least {:.0} %), median reprojection {med_rms:.2} px (at most {:.1} px)",
            held * 100.0,
            th.min_camera_held_fraction * 100.0,
            th.max_camera_rms_px
        ),
    ));

    // It does what was asked.
    let last = f[f.len() - 1];
    if let Some(g) = e.goal {
        let d = (last.x_m - g.x_m).hypot(last.y_m - g.y_m);
        checks.push(check(
            CheckKind::EndsAtGoal,
            d,
            g.radius_m,
            "m",
            d <= g.radius_m,
            format!("path ends {d:.2} m from the goal region's centre ({:.2}, {:.2}) (within {:.2} m)", g.x_m, g.y_m, g.radius_m),
        ));
    }
    if e.require_rest {
        let from = index_at(f, last.t_s - th.rate_window_s).min(f.len() - 2);
        let tail = &f[from..];
        let span = (last.t_s - tail[0].t_s).max(dt);
        let end_speed = (last.x_m - tail[0].x_m).hypot(last.y_m - tail[0].y_m) / span;
        let rest = (th.rest_speed_fraction * e.limits.max_linear_m_s).max(th.rest_speed_min_m_s);
        checks.push(check(
            CheckKind::AtRest,
            end_speed,
            rest,
            "m/s",
            end_speed <= rest,
            format!("mean speed over the last {:.1} s: {end_speed:.2} m/s (at most {rest:.2} m/s): the clip ends before the robot stops", th.rate_window_s),
        ));
    }
    if !e.obstacles.is_empty() {
        let mut worst = (f64::INFINITY, "", 0usize);
        for (i, x) in f.iter().enumerate() {
            for o in e.obstacles {
                let d = o.signed_distance(x.x_m, x.y_m);
                if d < worst.0 {
                    worst = (d, o.name(), i);
                }
            }
        }
        let need = th.min_clearance_half_widths * e.half_width_m;
        checks.push(check(
            CheckKind::NoCollision,
            worst.0,
            need,
            "m",
            worst.0 >= need,
            format!(
                "closest approach of the robot's centre to an object: {:.2} m from {} at frame {} (at least {need:.2} m: {:.1} × half width)",
                worst.0, worst.1, worst.2, th.min_clearance_half_widths
            ),
        ));
    }
    let judged: Vec<&ObjectEvidence> = e.objects.iter().filter(|o| !o.hidden).collect();
    if !judged.is_empty() {
        let vanished: Vec<&str> = judged.iter().filter(|o| o.shift_m.is_none()).map(|o| o.name.as_str()).collect();
        let worst = judged.iter().filter_map(|o| o.shift_m.map(|d| (d, o.name.as_str()))).max_by(|a, b| a.0.total_cmp(&b.0));
        let figure = worst.map_or(0.0, |w| w.0);
        let mut detail = match worst {
            Some((d, name)) => format!("the objects stay where the photo shows them: largest shift {d:.2} m ({name}) in the last frame (at most {:.2} m)", th.max_object_shift_m),
            None => "no object of the photo was found again in the last frame".to_string(),
        };
        if !vanished.is_empty() {
            detail.push_str(&format!("; not found in the last frame: {}", vanished.join(", ")));
        }
        let hidden = e.objects.len() - judged.len();
        if hidden > 0 {
            detail.push_str(&format!("; {hidden} out of view or behind the robot, not judged"));
        }
        checks.push(check(CheckKind::StaticObjects, figure, th.max_object_shift_m, "m", vanished.is_empty() && figure <= th.max_object_shift_m, detail));
    }
    let passed = checks.iter().all(|c| c.passed);
    Verification { passed, checks, thresholds: *th }
}

/// What a refined task expects of its dream: the goal region around the target (its ground
/// position, widened by its footprint, the robot's half length, the stop distance — 0.3 m when
/// the task states none — and [`TARGET_SLACK_M`]) and every grounded object's footprint as a
/// circle (its centre on the ground; its radius half the ground width under its image box's
/// bottom edge, at least [`MIN_OBJECT_RADIUS_M`]). Objects without a ground position are left
/// out; so is the robot.
pub fn expectation_from_task(
    task: &crate::refine::RefinedTask,
    camera: &crate::geometry::Camera,
    plan: &crate::geometry::GroundPlane,
    robot_length_m: f64,
    thresholds: Thresholds,
) -> Expectation {
    use crate::refine::ObjectRole;
    let radius = |o: &crate::refine::SceneObject| -> f64 {
        let r = o.bbox_px.and_then(|b| {
            let l = plan.ground_from_pixel(camera, &nalgebra::Point2::new(b[0], b[3])).ok()?;
            let r = plan.ground_from_pixel(camera, &nalgebra::Point2::new(b[2], b[3])).ok()?;
            Some(0.5 * (l - r).norm())
        });
        r.filter(|v: &f64| v.is_finite()).unwrap_or(MIN_OBJECT_RADIUS_M).max(MIN_OBJECT_RADIUS_M)
    };
    let obstacles = task
        .grounding
        .iter()
        .filter(|g| g.role != ObjectRole::Robot)
        .filter_map(|g| {
            let [x, y] = g.object.ground_m?;
            Some(Footprint::Circle { name: g.object.label.clone(), x_m: x, y_m: y, radius_m: radius(&g.object) })
        })
        .collect();
    let goal = task.target.as_ref().and_then(|t| {
        let [x, y] = t.ground_m?;
        let reach = radius(t) + 0.5 * robot_length_m + task.stop_distance_m.unwrap_or(0.3) + TARGET_SLACK_M;
        Some(GoalRegion { x_m: x, y_m: y, radius_m: reach })
    });
    let objects = task
        .grounding
        .iter()
        .filter(|g| g.role != ObjectRole::Robot)
        .filter_map(|g| {
            let [x, y] = g.object.ground_m?;
            Some(KnownObject { name: g.object.label.clone(), colour: g.object.colour.clone()?, x_m: x, y_m: y })
        })
        .collect();
    Expectation { goal, obstacles, require_rest: true, objects, thresholds }
}

/// See [`expectation_from_task`], m.
pub const TARGET_SLACK_M: f64 = 0.3;
/// Raw measurements on each side of a frame whose medians the teleport check compares.
pub const TELEPORT_WINDOW: usize = 3;

/// Each frame's direction of travel: the chord between the track's points `arc_m / 2` of path
/// before and after it (`None` within that much of either end, and where the chord is under half
/// the path between its ends).
fn travel_headings(f: &[FrameEvidence], arc_m: f64) -> Vec<Option<f64>> {
    let mut s = Vec::with_capacity(f.len());
    let mut total = 0.0;
    for (i, x) in f.iter().enumerate() {
        if i > 0 {
            total += (x.x_m - f[i - 1].x_m).hypot(x.y_m - f[i - 1].y_m);
        }
        s.push(total);
    }
    let half = 0.5 * arc_m;
    (0..f.len())
        .map(|i| {
            let back = s[..=i].iter().rposition(|&v| v <= s[i] - half)?;
            let ahead = i + s[i..].iter().position(|&v| v >= s[i] + half)?;
            let (a, b) = (&f[back], &f[ahead]);
            // Wander back and forth (a robot at rest, measured a few cm off each frame) makes
            // path without a chord: no direction of travel there.
            let chord = (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
            (chord >= 0.5 * (s[ahead] - s[back])).then(|| (b.y_m - a.y_m).atan2(b.x_m - a.x_m))
        })
        .collect()
}

/// The component-wise median of some points (the upper middle for an even count).
fn median_xy(points: &[(usize, (f64, f64))]) -> (f64, f64) {
    let mut xs: Vec<f64> = points.iter().map(|p| p.1 .0).collect();
    let mut ys: Vec<f64> = points.iter().map(|p| p.1 .1).collect();
    xs.sort_by(f64::total_cmp);
    ys.sort_by(f64::total_cmp);
    (xs[xs.len() / 2], ys[ys.len() / 2])
}
/// See [`expectation_from_task`], m.
pub const MIN_OBJECT_RADIUS_M: f64 = 0.05;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    const LIMITS: Limits = Limits { max_linear_m_s: 1.0, max_angular_rad_s: 2.0, max_accel_m_s2: 0.8 };

    /// A clean straight drive: 2 m in 4 s with smooth ramps, then rest, at 16 fps.
    fn good() -> Vec<FrameEvidence> {
        (0..93)
            .map(|i| {
                let t = i as f64 / 16.0;
                let s = (t / 4.5).min(1.0);
                let x = 2.0 * (3.0 * s * s - 2.0 * s * s * s);
                FrameEvidence {
                    t_s: t,
                    x_m: x,
                    y_m: 0.0,
                    yaw_rad: 0.0,
                    measured_xy_m: Some((x + 0.005 * ((i * 7) % 3) as f64, 0.0)),
                    detected: true,
                    measured: true,
                    fit_rms_px: Some(2.0),
                    box_diag_px: Some(120.0),
                    size_ratio: Some(1.0 + 0.02 * ((i % 5) as f64 - 2.0)),
                    camera_held: true,
                    camera_rms_px: Some(0.8),
                }
            })
            .collect()
    }

    fn run(frames: &[FrameEvidence], goal: Option<GoalRegion>, obstacles: &[Footprint]) -> Verification {
        verify(&Evidence { frames, limits: LIMITS, half_width_m: 0.22, goal, obstacles, require_rest: true, objects: &[], has_outline: true }, &Thresholds::default())
    }

    #[test]
    fn the_fit_residual_bound_grows_with_the_box_and_more_for_a_body_box_only() {
        let mut frames = good();
        for f in &mut frames {
            f.fit_rms_px = Some(25.0);
            f.box_diag_px = Some(300.0);
        }
        let run_with = |frames: &[FrameEvidence], has_outline: bool| {
            verify(&Evidence { frames, limits: LIMITS, half_width_m: 0.22, goal: None, obstacles: &[], require_rest: true, objects: &[], has_outline }, &Thresholds::default())
        };
        // A body box only: 10 % of 300 px = 30 px ≥ 25 px.
        assert!(run_with(&frames, false).passed, "{}", run_with(&frames, false).summary());
        // With an outline: 5 % of 300 px = 15 px < 25 px.
        assert_eq!(failed(&run_with(&frames, true)), [CheckKind::FitResidual]);
        // A small robot: the 12 px floor.
        for f in &mut frames {
            f.fit_rms_px = Some(13.0);
            f.box_diag_px = Some(60.0);
        }
        assert_eq!(failed(&run_with(&frames, false)), [CheckKind::FitResidual]);
    }

    #[test]
    fn objects_that_move_or_vanish_fail_and_hidden_ones_are_not_judged() {
        let frames = good();
        let ev = |name: &str, shift_m: Option<f64>, hidden: bool| ObjectEvidence { name: name.into(), shift_m, hidden };
        let judge = |objects: &[ObjectEvidence]| {
            verify(&Evidence { frames: &frames, limits: LIMITS, half_width_m: 0.22, goal: None, obstacles: &[], require_rest: true, objects, has_outline: true }, &Thresholds::default())
        };
        let v = judge(&[ev("red box", Some(0.04), false), ev("blue box", None, true)]);
        assert!(v.passed, "{}", v.summary());
        let c = v.checks.iter().find(|c| c.check == CheckKind::StaticObjects).unwrap();
        assert!(c.detail.contains("1 out of view"), "{}", c.detail);
        let v = judge(&[ev("red box", Some(0.6), false)]);
        assert_eq!(failed(&v), [CheckKind::StaticObjects]);
        let v = judge(&[ev("red box", Some(0.02), false), ev("green cylinder", None, false)]);
        assert_eq!(failed(&v), [CheckKind::StaticObjects]);
        assert!(v.summary().contains("not found in the last frame: green cylinder"), "{}", v.summary());
        // Nothing to judge: no check.
        let v = judge(&[ev("red box", None, true)]);
        assert!(v.checks.iter().all(|c| c.check != CheckKind::StaticObjects));
    }

    fn failed(v: &Verification) -> Vec<CheckKind> {
        v.failures().map(|c| c.check).collect()
    }

    const GOAL: GoalRegion = GoalRegion { x_m: 2.0, y_m: 0.0, radius_m: 0.15 };

    #[test]
    fn a_good_dream_passes_every_check() {
        let box_far = Footprint::Polygon { name: "red box".into(), corners: vec![(1.0, 1.0), (1.4, 1.0), (1.4, 1.4), (1.0, 1.4)] };
        let v = run(&good(), Some(GOAL), &[box_far]);
        assert!(v.passed, "{}", v.summary());
        assert_eq!(v.checks.len(), 12);
    }

    #[test]
    fn the_yaw_rate_is_the_turn_of_the_direction_of_travel() {
        // At rest after 4.5 s: 3 cm of wander in changing directions is not judged.
        let mut f = good();
        for (i, x) in f.iter_mut().enumerate().skip(76) {
            x.y_m += 0.03 * ((i as f64) * 1.7).sin();
            x.yaw_rad = if (i / 3) % 2 == 0 { 2.8 } else { -0.3 };
        }
        assert!(!failed(&run(&f, Some(GOAL), &[])).contains(&CheckKind::YawRate));
        // A legged robot's sway while it drives (4 cm, one per 0.3 m of path) is not a turn.
        let mut f = good();
        f.iter_mut().for_each(|x| x.y_m += 0.04 * (x.x_m / 0.3 * std::f64::consts::TAU).sin());
        let v = run(&f, Some(GOAL), &[]);
        assert!(!failed(&v).contains(&CheckKind::YawRate), "{}", v.summary());
        // A spin while driving: a 0.1 m circle at 0.6 m/s (6 rad/s) between t = 1 and 2 s.
        let mut f = good();
        let (cx, cy) = (f[16].x_m, f[16].y_m + 0.1);
        for (i, x) in f.iter_mut().enumerate().take(32).skip(16) {
            let a = 0.6 / 0.1 * (i - 16) as f64 / 16.0 - std::f64::consts::FRAC_PI_2;
            (x.x_m, x.y_m) = (cx + 0.1 * a.cos(), cy + 0.1 * a.sin());
        }
        let v = run(&f, Some(GOAL), &[]);
        assert!(failed(&v).contains(&CheckKind::YawRate), "{}", v.summary());
    }

    #[test]
    fn each_fault_fails_the_check_meant_for_it() {
        // Stops short.
        let mut f = good();
        f.iter_mut().for_each(|x| x.x_m *= 0.5);
        assert_eq!(failed(&run(&f, Some(GOAL), &[])), [CheckKind::EndsAtGoal]);
        // Teleports: the measurement jumps 0.8 m at frame 40 and stays.
        let mut f = good();
        for x in &mut f[40..] {
            if let Some(m) = x.measured_xy_m.as_mut() {
                m.1 += 0.8;
            }
        }
        assert!(failed(&run(&f, None, &[])).contains(&CheckKind::Teleport));
        // One wild measurement (0.8 m off for a frame, a detection glitch) is not a teleport; a
        // jump that lasts four frames is.
        let mut f = good();
        f[40].measured_xy_m.as_mut().unwrap().1 += 0.8;
        assert!(!failed(&run(&f, None, &[])).contains(&CheckKind::Teleport));
        f[41].measured_xy_m.as_mut().unwrap().1 += 0.8;
        f[42].measured_xy_m.as_mut().unwrap().1 += 0.8;
        f[43].measured_xy_m.as_mut().unwrap().1 += 0.8;
        assert!(failed(&run(&f, None, &[])).contains(&CheckKind::Teleport));
        // Grows: the size ratio climbs to 1.6 along the clip.
        let mut f = good();
        f.iter_mut().enumerate().for_each(|(i, x)| x.size_ratio = Some(1.0 + 0.6 * i as f64 / 92.0));
        assert_eq!(failed(&run(&f, None, &[])), [CheckKind::ApparentSize]);
        // Vanishes for 2 s.
        let mut f = good();
        for x in &mut f[30..62] {
            x.detected = false;
            x.measured = false;
        }
        assert!(failed(&run(&f, None, &[])).contains(&CheckKind::LongestGap));
        // Camera shake: the camera-motion fit loses half the frames.
        let mut f = good();
        f.iter_mut().step_by(2).for_each(|x| x.camera_held = false);
        assert_eq!(failed(&run(&f, None, &[])), [CheckKind::SceneStill]);
        // Drives through an obstacle on the way.
        let through = Footprint::Circle { name: "green cylinder".into(), x_m: 1.0, y_m: 0.05, radius_m: 0.2 };
        let v = run(&good(), Some(GOAL), &[through]);
        assert_eq!(failed(&v), [CheckKind::NoCollision]);
        assert!(v.summary().contains("green cylinder"), "{}", v.summary());
        // Too fast for this robot: the same path in a quarter of the time.
        let mut f = good();
        f.iter_mut().for_each(|x| x.t_s /= 4.0);
        assert!(failed(&run(&f, None, &[])).contains(&CheckKind::Speed));
        // Still moving at the end.
        let mut f = good();
        f.iter_mut().enumerate().for_each(|(i, x)| x.x_m = 0.025 * i as f64);
        assert!(failed(&run(&f, None, &[])).contains(&CheckKind::AtRest));
    }

    #[test]
    fn signed_distance_to_footprints() {
        let sq = Footprint::Polygon { name: "b".into(), corners: vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] };
        assert!((sq.signed_distance(0.5, 0.5) + 0.5).abs() < 1e-12);
        assert!((sq.signed_distance(2.0, 0.5) - 1.0).abs() < 1e-12);
        let c = Footprint::Circle { name: "c".into(), x_m: 0.0, y_m: 0.0, radius_m: 1.0 };
        assert!((c.signed_distance(3.0, 4.0) - 4.0).abs() < 1e-12);
    }
}

