//! Stage 3 of the extraction, the plan: the robot's ground trajectory becomes a resampled,
//! smoothed path with a speed profile within the robot's limits ([`crate::plan_build`]), and the path
//! the wire [`Plan`] (millimetres, plan frame) with the plan's id, robot and goal tolerance.
//!
//! In: the [`Trajectory`] (plan frame, m), the robot file's limits, the speed cap the request
//! asks for (m/s), the camera's mount (the plan frame's definition sent with the plan). Out:
//! [`Routed`] — the [`PlannedPath`] (m, s), the [`SpeedLimits`] used and the [`Plan`]. The
//! plan's start yaw is the trajectory's [`crate::trajectory::Trajectory::start_heading`] where it
//! has one, else the path's initial tangent.

use shared_types::names::PlanId;
use shared_types::planner_to_robot::Plan;

use super::extract::ExtractRequest;
use super::PipelineError;
use crate::plan_build::{build_path, PathSettings, PlanMeta, PlannedPath, SpeedLimits};
use crate::trajectory::Trajectory;

/// What stage 3 built.
pub struct Routed {
    /// The path in metres.
    pub path: PlannedPath,
    /// The limits it was timed with.
    pub limits: SpeedLimits,
    /// The plan to send.
    pub plan: Plan,
}

/// Runs stage 3 (see the module doc).
pub fn route(req: &ExtractRequest<'_>, trajectory: &Trajectory) -> Result<Routed, PipelineError> {
    let limits = SpeedLimits::from_robot(req.robot, req.requested_speed_m_s);
    let mut path = build_path(&trajectory.xy(), &limits, &PathSettings::default())?;
    // The robot's heading at the start, from its first motion and its still frames' fit
    // ([`crate::trajectory::start_heading`]), rather than the smoothed path's first 10 cm.
    if let Some(h) = trajectory.start_heading {
        path.start_yaw_rad = h.yaw_rad;
    }
    let meta = PlanMeta {
        plan_id: PlanId(req.plan_id),
        robot: req.robot.name.clone(),
        created_unix_ms: req.created_unix_ms,
        frame: PlanMeta::frame_from_mount(&req.camera.mount),
        goal_tolerance_m: req.goal_tolerance_m,
    };
    let plan = path.to_plan(&meta)?;
    Ok(Routed { path, limits, plan })
}
