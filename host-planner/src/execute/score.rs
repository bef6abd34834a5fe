//! The score of a simulated execution: the simulator's true pose mapped into the plan frame and
//! compared with the planned path.
//!
//! In: the [`Plan`] (plan frame, mm), the [`Run`]'s true-pose rows (the simulator's world
//! frame, Unix s, m, rad) and its acceptance and end times. Out: the [`Score`] — the executed
//! rows in the plan frame (s since acceptance, m, rad), tracking RMS and max against the planned
//! path and the final error against the plan's goal (m).
//!
//! The true pose is mapped into the plan frame by tying a start pose `S` to the robot's pose `T₀`
//! when the plan was accepted, `plan_from_truth = S ∘ T₀⁻¹`. By default `S` is the plan's start
//! (the way the follower aligns the plan; the robot files' `safety.start_check = "off"`: the photo
//! shows the robot where it stands), which scores how well the robot followed the plan. Given the
//! robot's **true** start in the plan frame (`execute --start`, a scenario's `robot_start`), `S` is
//! that, and an error in the start the planner recovered shows up where the robot really ends.

use std::path::Path;

use shared_types::planner_to_robot::Plan;

use super::run::{Run, TruePose};
use super::ExecuteError;
use crate::geometry::polyline;

/// One executed pose in the plan frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecutedPose {
    /// Seconds since the plan was accepted.
    pub t_s: f64,
    /// m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// rad, in (−π, π].
    pub yaw_rad: f64,
}

/// How well the run followed the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// The executed path, plan frame.
    pub executed: Vec<ExecutedPose>,
    /// RMS distance of the executed path from the planned path, m.
    pub tracking_rms_m: f64,
    /// Largest distance from the planned path, m.
    pub tracking_max_m: f64,
    /// Distance of the executed end position from the plan's goal, m.
    pub final_error_m: f64,
}

/// The plan's start and waypoints, m.
pub fn planned_path(plan: &Plan) -> Vec<(f64, f64)> {
    std::iter::once((f64::from(plan.start.x_mm) / 1000.0, f64::from(plan.start.y_mm) / 1000.0))
        .chain(plan.waypoints.iter().map(|w| (f64::from(w.x_mm) / 1000.0, f64::from(w.y_mm) / 1000.0)))
        .collect()
}

/// The plan's length over its speed limit, s (a floor for the run's deadline).
pub fn plan_duration_s(plan: &Plan) -> f64 {
    let p = planned_path(plan);
    let length: f64 = p.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum();
    length / (f64::from(plan.max_speed_mm_s) / 1000.0).max(0.05)
}

/// Scores the run (see the module doc): `true_start` is the robot's true start pose in the plan
/// frame `(x m, y m, yaw rad)` when known, else the plan's start is used; `truth_csv` names the
/// log in errors.
pub fn score(plan: &Plan, run: &Run, truth_csv: &Path, true_start: Option<(f64, f64, f64)>) -> Result<Score, ExecuteError> {
    let bad = |m: &str| ExecuteError::Truth { path: truth_csv.to_path_buf(), message: m.to_string() };
    let rows = &run.truth;
    // T₀: the last pose at or before the acceptance (the robot stands until then).
    let t0: &TruePose = rows.iter().rev().find(|r| r.unix_s <= run.accepted_unix_s).or(rows.first()).ok_or_else(|| bad("no true pose logged"))?;
    let planned_start = (f64::from(plan.start.x_mm) / 1000.0, f64::from(plan.start.y_mm) / 1000.0, f64::from(plan.start.yaw_mrad) / 1000.0);
    let (sx, sy, syaw) = true_start.unwrap_or(planned_start);
    // plan_from_truth = S ∘ T₀⁻¹.
    let rot = syaw - t0.yaw_rad;
    let (s, c) = rot.sin_cos();
    let map = |x: f64, y: f64| {
        let (dx, dy) = (x - t0.x_m, y - t0.y_m);
        (sx + c * dx - s * dy, sy + s * dx + c * dy)
    };
    let executed: Vec<ExecutedPose> = rows
        .iter()
        .filter(|r| r.unix_s >= t0.unix_s && r.unix_s <= run.ended_unix_s + 0.05)
        .map(|r| {
            let (x_m, y_m) = map(r.x_m, r.y_m);
            ExecutedPose { t_s: r.unix_s - run.accepted_unix_s, x_m, y_m, yaw_rad: shared_types::geometry::wrap_angle_rad(r.yaw_rad + rot) }
        })
        .collect();
    let Some(last) = executed.last() else { return Err(bad("no true pose after the plan was accepted")) };
    let planned = planned_path(plan);
    let d: Vec<f64> = executed.iter().map(|r| polyline::distance_to((r.x_m, r.y_m), &planned)).collect();
    let tracking_rms_m = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    let tracking_max_m = d.iter().copied().fold(0.0, f64::max);
    let goal = planned.last().copied().unwrap_or((sx, sy));
    let final_error_m = (last.x_m - goal.0).hypot(last.y_m - goal.1);
    Ok(Score { executed, tracking_rms_m, tracking_max_m, final_error_m })
}
